"""What heat conduction costs per mechanical step, sub-cycled or not (JSON on stdout).

    python tools/bench_conduction.py [--n 1e4] [--device cpu|cuda:0] [--precision float64] [--steps 100]
                                     [--repeat 2] [--out FILE]

A square steel block of ~N particles (SPH) or quad cells (Wilkins), spacing
0.1 um, hits a rigid wall at 400 m/s (plastic heating on). Cases, each timed
over the same simulated time (``--steps`` mechanical steps of the run
without conduction, after a warm-up; the fastest of --repeat runs), the
step a captured graph:
- ``mechanical``: thermal off;
- ``heating``: thermal on, conductivity 0 (no conduction stage);
- ``conduction_r``: the conductivity scaled so that the explicit conduction
  limit is r times smaller than the mechanical step (r = 0.5: one substep
  per step, the steel of a 0.1 um particle needs less; r = 4), sub-cycled
  with the default cap of 8 substeps;
- ``conduction_4_cap1``: r = 4 without sub-cycling (cap 1): the conduction
  limit sets the mechanical step;
- ``conduction_0.5_cap1``: r = 0.5 with cap 1: against ``conduction_0.5``,
  the cost of the 7 substep launches that return at once.
Reported: wall time, mechanical steps, wall per step, substeps of a full
step, and the cost relative to ``mechanical`` for the same simulated time.
"""

import argparse
import math
import time

import _bench_common as bc  # noqa: F401  (makes warp_impact importable, quiets Warp)
import warp as wp

import warp_impact as wi
from warp_impact.kernels import clock as kc
from warp_impact.kernels import thermal as kt
from warp_impact.solver import Solver

SPACING = 1.0e-7


def block_builder(method, n, precision, device, thermal, k, cap):
    """The benchmark's scene (a warp_impact.Scene): a hot square block of ~n particles or cells moving onto a
    rigid wall; thermal: "true" / "false"; k: the conductivity; cap: [numerics] conduction_substeps."""
    side = math.sqrt(n) * SPACING
    s = wi.Scene("bench_conduction", geometry="plane_strain", end_time=1.0, precision=precision, device=device)
    s.physics(thermal=thermal == "true")
    s.numerics(conduction_substeps=cap)
    s.output(dir="out/bench_conduction")
    s.material("steel", source="the study's Taylor steel; thermal constants of a carbon steel, conductivity scaled by "
               "the benchmark", **bc.TAYLOR_STEEL, strength={"type": "perfectly_plastic", "yield_stress": 1.2e9},
               thermal={"specific_heat": 477.0, "conductivity": k, "taylor_quinney": 0.9})
    s.body("block", material="steel", method=method, shape=bc.rect(0.0, 0.0, side, side), spacing=SPACING,
           velocity=[-400.0, 0.0], temperature=800.0)
    return s.boundary("rigid_wall", point=[0.0, 0.0], normal=[1.0, 0.0])


def conductivity_for_ratio(r, method):
    """k such that the conduction limit is r times below the first mechanical step (estimates of both)."""
    c = math.sqrt((7860.0 * 4570.0**2 + 4.0 / 3.0 * 81.4e9) / 7860.0)
    dt_mech = 0.3 * SPACING / (c + 400.0)
    dt_th_alpha = kt.SPH_STABILITY * (1.3 * SPACING) ** 2 if method == "sph" else 0.25 * SPACING**2  # dt_th * alpha
    return r * dt_th_alpha / dt_mech * 7860.0 * 477.0


def best(repeat, *args, **kw):
    runs = [run(*args, **kw) for _ in range(repeat)]
    return min(runs, key=lambda r: r[0]["wall_s"])


def run(method, n, precision, device, thermal, k, cap, t_span=None, steps=100):
    s = Solver(block_builder(method, n, precision, device, thermal, k, cap).resolved(), device)
    s.prime()
    dt0 = float(s.clock.numpy()[1]) or s.dt_estimate
    s.advance_to(5 * dt0)  # warm-up: graph captured, kernels loaded
    t0 = s.time()
    if t_span is None:
        t_span = steps * dt0
    k0 = s.steps()
    wp.synchronize_device(device)
    w0 = time.perf_counter()
    s.advance_to(t0 + t_span)
    wp.synchronize_device(device)
    wall = time.perf_counter() - w0
    steps = s.steps() - k0
    nsub = 0
    if s.conduction:  # the substeps of a full step (the last one before a stop is shortened)
        c = s.clock.numpy()
        c[kc.DT_CAND] = 1e30
        c[kc.T_STOP] = 1.0  # far away
        s.clock.assign(c)
        s.step()
        s.step()
        nsub = int(s.conduction.a.th_clock.numpy()[kt.TH_N_SUB])
    count = s.counts["particles"] or s.counts["cells"]
    return {"elements": count, "wall_s": wall, "steps": steps, "ms_per_step": 1e3 * wall / max(1, steps),
            "substeps_per_step": nsub, "conductivity": k}, t_span


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=float, default=1e4)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--precision", default="float64")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=2, help="each case is run this many times; the fastest counts")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    wp.init()
    out = {"device": bc.device_label(a.device), "precision": a.precision, "spacing_m": SPACING,
           "warp": wp.config.version, "methods": {}}
    with bc.quiet_stdout():
        for method in ("sph", "wilkins"):
            res = {}
            res["mechanical"], span = best(a.repeat, method, a.n, a.precision, a.device, "false", 50.0, 8,
                                           steps=a.steps)
            res["heating"], _ = best(a.repeat, method, a.n, a.precision, a.device, "true", 0.0, 8, span)
            for r, cap, name in ((0.5, 8, "conduction_0.5"), (0.5, 1, "conduction_0.5_cap1"), (4.0, 8, "conduction_4"),
                                 (4.0, 1, "conduction_4_cap1")):
                res[name], _ = best(a.repeat, method, a.n, a.precision, a.device, "true",
                                    conductivity_for_ratio(r, method), cap, span)
            base = res["mechanical"]["wall_s"]
            for v in res.values():
                v["wall_vs_mechanical"] = v["wall_s"] / base
            res["simulated_time_s"] = span
            out["methods"][method] = res
            bc.log(f"{method}: done")
    bc.emit(out, a.out)

if __name__ == "__main__":
    main()
