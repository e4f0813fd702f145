"""The crater lip's cells in the steps before a fault: a restart from a checkpoint, stepped stage by stage.

    python tools/lip_probe.py SCENE CHECKPOINT [--set K=V ...] [--steps N] [--keep 60] [--watch CELL]

Restores CHECKPOINT (a checkpoint.h5 of SCENE with the same --set values, written with --checkpoint-every;
--numerics K=V: a numerics change to try on top, not checked against the checkpoint), then steps the solver stage by stage (no graph) until it faults or N steps
pass, keeping the last --keep steps of: node positions and velocities before and after the contact passes
(the contact correction of each node), the cells' pressure, viscosity q, deviator, temperature, plastic work,
their corner forces and hourglass forces, and dt. At the end it prints, for the fault's cell (or --watch) and
its neighbours, step by step: area, aspect ratio (longest edge / smallest height), the smallest interior
angle, its stable step against the run's, p, q, T and its heat sources (plastic work, viscous work -q dV), and
per node the stress / hourglass / contact parts of the node's velocity change. Numbers only, for the note.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
from pathlib import Path

import numpy as np


def cell_geometry(x, nodes):
    """(area, aspect = longest edge^2 / (2 area), smallest and largest interior angle (degrees), lmin of the
    kernel's stable step: twice the smallest centroid-edge distance)."""
    p = x[nodes]
    q = np.roll(p, -1, axis=0)
    cr = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
    area = 0.5 * cr.sum()
    c = ((p + q) * cr[:, None]).sum(0) / (6.0 * area) if area != 0 else p.mean(0)
    e = q - p
    le = np.linalg.norm(e, axis=1)
    lmin = (2.0 * np.abs((c[0] - p[:, 0]) * e[:, 1] - (c[1] - p[:, 1]) * e[:, 0]) / le).min()
    u, w = q - p, np.roll(p, 1, axis=0) - p  # to the next and the previous node
    ang = np.degrees(np.arctan2(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0], (u * w).sum(1))) % 360.0  # > 180: reflex
    return area, le.max() ** 2 / (2.0 * abs(area)) if area else np.inf, ang.min(), ang.max(), lmin


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("checkpoint")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--keep", type=int, default=60)
    ap.add_argument("--watch", type=int, default=-1, help="a cell to report (default: the fault's)")
    ap.add_argument("--show", type=int, default=25, help="steps to print before the fault")
    ap.add_argument("--out", default="")
    ap.add_argument("--set", dest="overrides", action="append", default=[], help="the run's --set values")
    ap.add_argument("--numerics", action="append", default=[], help="a change to try, not checked")
    a = ap.parse_args(argv)

    import warp as wp

    from warp_impact import checkpoint
    from warp_impact.kernels import clock as kc
    from warp_impact.scene import load_scene
    from warp_impact.solver import Solver

    wp.config.quiet = True
    ck = checkpoint.read(a.checkpoint)
    checkpoint.check_scene(ck, load_scene(a.scene, a.overrides))
    scene = load_scene(a.scene, a.overrides + a.numerics)
    s = Solver(scene, device="cpu", use_graph=False)
    checkpoint.restore(ck, s)
    m, c = s.mesh, s.contact
    cs, cn = m.connectivity
    # the run's stops (history rows, frames): its steps are clamped to end on them (Solver.advance_to)
    every = [e for e in (scene.output.history_every, scene.output.every) if e > 0]

    def next_stop(t):
        return min([(np.floor(t / e + 1e-9) + 1) * e for e in every] + [scene.scene.end_time])

    c_np = s.clock.numpy().copy()
    c_np[kc.T_STOP] = next_stop(ck.time)
    s.clock.assign(c_np)
    ring = collections.deque(maxlen=a.keep)
    fault = None
    for it in range(a.steps):
        rec = {"t": s.time(), "step": s.steps()}
        for stage in s.stages:
            if stage.inside is not None:
                continue
            if stage.name == "wilkins_nodes":
                rec["x0"], rec["v0"] = m.x.numpy().copy(), m.v.numpy().copy()
            if stage.name == "contact_passes":
                rec["x1"], rec["v1"] = m.x.numpy().copy(), m.v.numpy().copy()
            stage.launch()
            if stage.name == "wilkins_cells":
                for k in ("pres", "visc", "temp", "dev", "w_plastic", "vol", "energy", "eps_p"):
                    rec[k] = getattr(m, k).numpy().copy()
                rec["cf"], rec["chg"] = m.corner_force.numpy().copy(), m.corner_hg.numpy().copy()
            if stage.name == "contact_penalty" and c.node_force is not None:
                rec["pen"] = c.node_force.numpy().copy()
        rec["x2"], rec["v2"] = m.x.numpy().copy(), m.v.numpy().copy()
        cl, co = s.clock_values()
        rec["dt"] = cl[kc.DT_HALF]
        if s.p:  # the particles' stable steps, 2 h / (c + |v|) (stages/sph.py: smallest_step_particle)
            pdt = 2.0 * s.p.half_spacing.numpy() / np.maximum(s.p.sound.numpy() + np.linalg.norm(s.p.v.numpy(), axis=1),
                                                              1e-30)
            rec["p_arg"] = int(np.argmin(pdt))
            rec["p_dt"] = float(pdt[rec["p_arg"]])
            rec["p_v"] = s.p.v.numpy()[rec["p_arg"]].copy()
            rec["p_c"] = float(s.p.sound.numpy()[rec["p_arg"]])
            rec["p_x"] = s.p.x.numpy()[rec["p_arg"]].copy()
        ring.append(rec)
        if co[kc.FAULT] != kc.FAULT_NONE:
            fault = s.fault_message(cl, co)
            break
        if cl[kc.T_NOW] >= cl[kc.T_STOP] and cl[kc.DT_HALF] == 0.0:
            if cl[kc.T_NOW] >= scene.scene.end_time:
                break
            cl[kc.T_STOP] = next_stop(cl[kc.T_NOW])
            s.clock.assign(cl)
    print("fault:", fault, flush=True)
    cl, co = s.clock_values()
    cell = a.watch if a.watch >= 0 else int(co[kc.FAULT_CELL])
    if fault and co[kc.FAULT] == kc.FAULT_DT_COLLAPSE and a.watch < 0:
        s._smallest_step_element(co)
        cell = int(co[kc.FAULT_CELL])
    nodes = cn[cs[cell]:cs[cell + 1]]
    # neighbours: cells sharing a node
    owner = np.repeat(np.arange(len(cs) - 1), np.diff(cs))
    nb = sorted(set(owner[np.isin(cn, nodes)].tolist()))
    print(f"cell {cell}: nodes {nodes.tolist()}, neighbour cells {nb}")
    mass = m.node_mass.numpy().copy()
    cm = m.cell_mass.numpy().copy()
    pts = s.p.x.numpy() if s.p else None
    hist = list(ring)[-a.show:]
    cfl = scene.scene.cfl
    if s.p:
        print("\nstep: run dt | cfl x the smallest particle step (particle, its c, |v|, x)")
        for r in hist:
            print(f" {r['step']}: {r['dt']:.3e} | {cfl * r['p_dt']:.3e} (p{r['p_arg']}, c {r['p_c']:.4g}, "
                  f"|v| {np.linalg.norm(r['p_v']):.4g}, x {r['p_x']})")
    for cc in [cell] + [k for k in nb if k != cell]:
        nn = cn[cs[cc]:cs[cc + 1]]
        print(f"\n== cell {cc} nodes {nn.tolist()} at x0 {hist[-1]['x0'][nn].mean(0)}")
        print(" step        t         dt      area/A0  aspect  minang  maxang  lmin(nm)  p(GPa)  q(GPa)  T(K)  "
              "dWp(J/kg)  dWq(J/kg)")
        a0 = None
        for r, rn in zip(hist[:-1], hist[1:]):
            ar, asp, amin, amax, lmin = cell_geometry(r["x0"], nn)
            a0 = a0 or abs(ar)
            # the viscous work per unit mass of this step, -q dV / m (as the kernel heats)
            dwq = -rn["visc"][cc] * (rn["vol"][cc] - r["vol"][cc]) / cm[cc]
            dwp = rn["w_plastic"][cc] - r["w_plastic"][cc]
            print(f" {r['step']:6d} {r['t']:.5e} {r['dt']:.3e} {ar / a0:7.3f} {asp:7.2f} {amin:7.1f} {amax:7.1f} "
                  f"{lmin * 1e9:7.3f} {r['pres'][cc] / 1e9:7.2f} {r['visc'][cc] / 1e9:7.2f} {r['temp'][cc]:7.1f} {dwp:9.3g} "
                  f"{dwq:9.3g}")
        if cc != cell:
            continue
        print(" per node: dv stress+hg (kick) | dv of which hourglass | dv contact  (m/s), last steps")
        for r in hist[-8:]:
            row = []
            for k in nn:
                corners = np.nonzero(cn == k)[0]
                f = r["cf"][corners].sum(0)
                fh = r["chg"][corners].sum(0)
                dvk = (r["v1"][k] - r["v0"][k])
                dvc = (r["v2"][k] - r["v1"][k])
                dxc = (r["x2"][k] - r["x1"][k])
                row.append(f"n{k}: kick {np.linalg.norm(dvk):.3g} hg {np.linalg.norm(fh / mass[k] * r['dt']):.3g} "
                           f"contact dv {np.linalg.norm(dvc):.3g} dx {np.linalg.norm(dxc) * 1e9:.3g} nm")
            print(f" {r['step']}: " + "; ".join(row))
    if a.out:
        np.savez_compressed(a.out, **{f"{i}_{k}": v for i, r in enumerate(ring) for k, v in r.items()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
