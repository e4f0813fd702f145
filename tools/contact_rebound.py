"""Elastic rebound of two identical bars for each pair type, against the rigid-wall case it equals by symmetry.

    python tools/contact_rebound.py [--device cpu] [--cells 32,128] [--markdown]

Runs scenarios/bars_rebound.toml for the pairs mesh-mesh, SPH-SPH and SPH-mesh, with `cells` cells
(or particles) along each bar (128: the bars 8 mm x 0.5 mm), and the same bar against a rigid wall.
Prints JSON rows: rebound speed / impact speed (the right bar's mean velocity), total energy after /
before, momentum imbalance, steps and wall time; --markdown adds the table of docs/validation/contact.md.
"""

import argparse
import copy
import json
import sys
import time
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SCENE = Path(__file__).resolve().parent.parent / "scenarios" / "bars_rebound.toml"
PAIRS = [("wilkins", "wilkins"), ("sph", "sph"), ("sph", "wilkins")]


def geometry(doc, cells):
    length, width = (4e-3, 1e-3) if cells <= 32 else (8e-3, 0.5e-3)
    sp = length / cells
    doc["scene"]["end_time"] = 2.6e-6 * length / 4e-3
    for b in doc["body"]:
        x0 = -length if b["name"] == "left" else 0.0
        b["shape"] = {"type": "rectangle", "origin": [x0, 0.0], "size": [length, width]}
        b["spacing"] = sp
    return doc


def measure(scene, device, body):
    from warp_impact.kernels import clock as kc
    from warp_impact.solver import Solver

    s = Solver(scene, device=device)
    s.prime()
    t0 = s.body_totals()
    w0 = time.perf_counter()
    s.advance_to(scene.scene.end_time)
    wall = time.perf_counter() - w0
    t = s.body_totals()
    e = lambda tt: float((tt[:, kc.TOT_KE] + tt[:, kc.TOT_IE]).sum())
    v0 = abs(t0[body, kc.TOT_PX] / t0[body, kc.TOT_MASS])
    return {"rebound": float(t[body, kc.TOT_PX] / t[body, kc.TOT_MASS]) / v0, "energy": e(t) / e(t0),
            "momentum_imbalance": float(abs((t[:, kc.TOT_PX] + t[:, kc.TOT_JX]).sum()) / (len(t) * v0 *
                                                                                        t0[0, kc.TOT_MASS])),
            "steps": s.steps(), "wall_s": wall}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="auto")
    ap.add_argument("--cells", default="32,128")
    ap.add_argument("--markdown", action="store_true")
    a = ap.parse_args(argv)
    import warp as wp
    wp.config.log_level = wp.LOG_WARNING
    from warp_impact.scene import parse_scene_dict

    base = tomllib.loads(SCENE.read_text())
    rows = []
    for cells in [int(c) for c in a.cells.split(",")]:
        for pair in PAIRS:
            doc = geometry(copy.deepcopy(base), cells)
            doc["body"][0]["method"], doc["body"][1]["method"] = pair
            rows.append({"case": "-".join(pair), "cells": cells,
                         **measure(parse_scene_dict(doc, str(SCENE)), a.device, 1)})
        for method in ("wilkins", "sph"):
            doc = geometry(copy.deepcopy(base), cells)
            bar = doc["body"][1]
            bar["method"] = method
            doc["body"] = [bar]
            doc["boundary"] = [{"type": "rigid_wall", "point": [0.0, 0.0], "normal": [1.0, 0.0]}]
            rows.append({"case": f"{method} on a rigid wall", "cells": cells,
                         **measure(parse_scene_dict(doc, str(SCENE)), a.device, 0)})
    print(json.dumps({"device": a.device, "rows": rows}, indent=1))
    if a.markdown:
        print("\n| cells along a bar | case | rebound / impact speed | energy after / before | steps | wall (s) |")
        print("|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['cells']} | {r['case']} | {r['rebound']:.4f} | {r['energy']:.4f} | {r['steps']} | "
                  f"{r['wall_s']:.1f} |")


if __name__ == "__main__":
    main()
