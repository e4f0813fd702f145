"""The kinematic contact's loss of the copper case sorted by touch: first touches, touches again after parting,
and impulses in a run of contact steps (the kick's approach of particles held in contact).

    python tools/contact_touches.py [--across 8] [--end 4e-9] [--device cpu]

Runs scenarios/hard_cu_on_cu.toml with plain launches and, in every contact pass, reads each penetrating slave's
impulse J and its row-sum inverse mass (kernels/contact.py: slave_impulse); the kinetic energy an impulse removes
from its pair is (J.J) inv / 2 (the normal approach, frictionless). A slave's impulse is a first touch when it is
its first ever, a touch again when it had none in the step before, else one of a run. Prints one JSON row: each
share of E0 (the sphere's initial kinetic energy), the counts, and the total energy error at the end.
"""

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _bench_common  # noqa: E402,F401

import numpy as np  # noqa: E402

SCENE = Path(__file__).resolve().parent.parent / "scenarios" / "hard_cu_on_cu.toml"


def run(across=8, end=4e-9, device="cpu"):
    import warp as wp
    from warp_impact.kernels import clock as kc
    from warp_impact.scene import parse_scene_text
    from warp_impact.solver import Solver

    sp = 2.5e-6 / across
    sc = parse_scene_text(SCENE.read_text(), str(SCENE), [f"scene.end_time={end}", f"body.p.spacing={sp}",
                                                         f"body.s.spacing={sp}"])
    s = Solver(sc, device=device, use_graph=False)
    c = s.contact
    K = c.K
    n = c.n
    touched = np.zeros(n, dtype=bool)      # ever had an impulse
    last = np.full(n, -10, dtype=np.int64)  # the step of its last impulse
    loss = {"first": 0.0, "again": 0.0, "run": 0.0}
    count = {"first": 0, "again": 0, "run": 0}
    step = [0]

    def launch():  # ContactSet.launch with the passes read back (no heat, no penalty in this scene)
        x, v, d = c.x, c.v, c.device
        c._gather_points()
        c.grid.build(c.x3, c.r_slave)
        if c.smooth_on:
            wp.launch(K.surface_normals, c.n_sph, inputs=[c.grid.id, int(c.axisym), c.kind, c.body, c.radius,
                                                          c.active, x[0], c.x3, c.scene, c.nrm, c.nrm_valid], device=d)
            wp.launch(K.surface_planes, c.n_sph, inputs=[c.grid.id, c.kind, c.body, c.radius, x[0], c.x3, c.scene,
                                                         c.nrm, c.nrm_valid, c.plane], device=d)
        cur = 0
        hit = np.zeros(n, dtype=bool)
        for k in c.passes:
            wp.launch(K.find_features, n, inputs=[c.grid.id, c.r_slave, c.n_bodies, c.depth_max, c.role[k], c.corner,
                                                  c.kind, c.body, c.radius, c.prev, c.next, x[cur], c.x3,
                                                  c.nrm, c.plane, c.smooth, c.scene, c.s_a, c.s_b, c.s_w, c.s_n, c.s_gap,
                                                  c.s_fbody], device=d)
            wp.launch(K.feature_load, n, inputs=[c.grid.id, c.r_gather, c.x3, c.scene, c.s_a, c.s_b, c.s_w,
                                               c.load], device=d)
            wp.launch(K.slave_impulse, n, inputs=[c.n_bodies, c.friction, c.body, v[cur], c.mass, c.load, c.s_a,
                                                  c.s_b, c.s_w, c.s_n, c.s_gap, c.s_fbody, c.s_j, c.s_dx], device=d)
            a, b, w = c.s_a.numpy(), c.s_b.numpy(), c.s_w.numpy().astype(np.float64)
            j = c.s_j.numpy().astype(np.float64)
            m, load = c.mass.numpy().astype(np.float64), c.load.numpy().astype(np.float64)
            sl = np.flatnonzero((a >= 0) & ((j * j).sum(1) > 0))
            inv = 1.0 / m[sl] + (1.0 - w[sl]) * load[a[sl]] / m[a[sl]]
            seg = b[sl] >= 0
            inv[seg] += w[sl][seg] * load[b[sl][seg]] / m[b[sl][seg]]
            de = 0.5 * (j[sl] * j[sl]).sum(1) * inv
            for i, e in zip(sl, de):
                kind = "first" if not touched[i] else ("run" if last[i] >= step[0] - 1 else "again")
                loss[kind] += e
                count[kind] += 1
            hit[sl] = True
            wp.launch(K.apply_pass, n, inputs=[c.grid.id, c.r_gather, c.x3, c.scene, c.mass, c.s_a, c.s_b, c.s_w, c.s_j,
                                               c.s_dx, x[cur], v[cur], x[1 - cur], v[1 - cur]], device=d)
            cur = 1 - cur
        touched[hit] = True
        last[hit] = step[0]
        step[0] += 1
        p = s.p
        wp.launch(K.scatter_particles, p.n, inputs=[int(c.axisym), x[cur], v[cur], c.scene, c.clock, c.counters,
                                                    p.x, p.v], device=d)

    c.launch = launch
    s.prime()
    t0 = s.body_totals()
    e0 = float((t0[:, kc.TOT_KE] + t0[:, kc.TOT_IE]).sum())
    s.advance_to(end)
    t = s.body_totals()
    return {"across": across, "end": end, **{f"{k}_share": round(v / e0, 5) for k, v in loss.items()},
            **{f"{k}_count": v for k, v in count.items()},
            "energy_error": round(float((t[:, kc.TOT_KE] + t[:, kc.TOT_IE]).sum()) / e0 - 1, 5)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--across", type=int, default=8)
    ap.add_argument("--end", type=float, default=4e-9)
    ap.add_argument("--device", default="cpu")
    a = ap.parse_args(argv)
    print(json.dumps(run(a.across, a.end, a.device)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
