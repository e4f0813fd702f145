"""Energy budget of an SPH run per particle group over time: where total energy is made or lost.

    python tools/energy_budget.py SCENE.toml [--set K=V ...] [--device cpu] [--rows 20]

Steps the scene exactly as `warp-impact run` does (the same stops), and for every step splits the change of
each particle's kinetic + internal energy into the contact passes' share (kinetic energy before and after
`ContactSet.launch`) and the rest (stress, forces, viscosity, walls). Groups: body x {surface, interior}
(surface: Shepard sum < 0.95 at the step, the contact module's surface particles, where jets live).
Prints JSON rows at --rows evenly spaced stops: time, total energy / E0 - 1, and per group the cumulative
bulk and contact changes / E0, and the largest single-step gain of one particle / E0 since the last row.
With ``[[contact]] normal = "penalty"`` the springs' energy is in no particle's sums (the solver's totals count
it: tools/contact_energy.py), and their forces are part of the bulk's share.
"""

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _bench_common  # noqa: E402,F401  (quiet Warp; the package from this checkout)

import numpy as np  # noqa: E402


def budget(scene, sets=(), device="cpu", rows=20):
    """Yields (solver, row) at `rows` evenly spaced stops (row: the dict printed by main); a fault ends it with
    a row holding "fault"."""
    from warp_impact.contact import SURFACE_BELOW
    from warp_impact.kernels import clock as kc
    from warp_impact.runner import stop_times
    from warp_impact.scene import load_scene
    from warp_impact.solver import Solver

    sc = load_scene(scene, sets)
    s = Solver(sc, device=device, use_graph=False)
    p = s.p
    m = p.mass.numpy().astype(np.float64)
    body = p.body.numpy()
    names = s.body_names

    def kinetic():
        v = p.v.numpy().astype(np.float64)
        return 0.5 * m * (v * v).sum(1)

    def total():
        return kinetic() + m * p.energy.numpy()

    contact_de = np.zeros(p.n)
    if s.contact is not None:
        launch = s.contact.launch

        def traced():
            k0 = kinetic()
            launch()
            contact_de[:] = kinetic() - k0
        s.contact.launch = traced
    s.prime()
    s.body_totals()
    e0 = float(total().sum())
    groups = [(f"{n}.{g}", b, g) for b, n in enumerate(names) for g in ("surface", "interior")]
    cum = {k: [0.0, 0.0] for k, _, _ in groups}
    stops = stop_times(sc.scene.end_time, sc.output.every, sc.output.history_every)
    every = max(1, len(stops) // rows)
    peak = 0.0
    for k, (t, _, _) in enumerate(stops):
        c = s.clock.numpy()
        c[kc.T_STOP] = t
        s.clock.assign(c)
        while True:
            c, cnt = s.clock_values()
            if cnt[kc.FAULT] != kc.FAULT_NONE or (c[kc.T_NOW] >= t and c[kc.DT_HALF] == 0.0):
                break
            before = total()
            contact_de[:] = 0.0
            s.step()
            de = total() - before
            surf = p.shepard.numpy() < SURFACE_BELOW
            peak = max(peak, float(de.max()) / e0)
            for key, b, g in groups:
                sel = (body == b) & (surf if g == "surface" else ~surf)
                cum[key][0] += float((de - contact_de)[sel].sum()) / e0
                cum[key][1] += float(contact_de[sel].sum()) / e0
        s.body_totals()
        if cnt[kc.FAULT] != kc.FAULT_NONE:
            yield s, {"time": float(c[kc.T_NOW]), "fault": int(cnt[kc.FAULT])}
            return
        if (k + 1) % every == 0 or k == len(stops) - 1:
            row = {"time": t, "energy_error": float(total().sum()) / e0 - 1, "peak_particle_step_gain": peak,
                   "fallbacks": s.singular_fallbacks()}
            row.update({f"{key}.{w}": round(cum[key][i], 6) for key in cum for i, w in enumerate(("bulk", "contact"))})
            yield s, row
            peak = 0.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--rows", type=int, default=20)
    a = ap.parse_args(argv)
    for _, row in budget(a.scene, a.set, a.device, a.rows):
        print(json.dumps(row))
        if "fault" in row:
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
