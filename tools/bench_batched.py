"""Throughput of a sweep's cases run one by one against the same cases batched (warp_impact/batch.py).

    python tools/bench_batched.py [--device cpu|cuda:0] [--particles N] [--cases M] [--batch B]
                                  [--precision float32|float64] [--end-time T] [--out FILE]

The cases: a copper particle (copper_ofhc, Johnson-Cook, plastic heating and
conduction on) hitting a rigid wall, axisymmetric corrected SPH (the sweeps'
coating case, scenarios/coating_particle.toml), radius 5 um, the spacing
chosen for about N particles (N = pi (R / dx)^2 / 2 on the half disk), M
cases of speeds 200-600 m/s and temperatures 300-900 K (values only: one
structure), end time T (2 ns), a history row every T / 10. Defaults: N =
20000 on CUDA, 1000 on CPU; M = 16; B = 8; float32 on CUDA, float64 on CPU.

Both ways run ``run_scene`` / ``run_scenes`` (summary.json and history.csv of
every case into a temporary folder, as a sweep does) after one warm-up
case of each way, so kernel compilation is not counted. Reported per way:
``stepping_s`` (the stepping loops, as summary.json's wall_time_s: the
batches' whole wall), ``total_s`` (solver construction, priming, stepping and
writing, per case or per batch, summed), ``particle_steps`` (sum over cases of
particles x steps), ``particle_steps_per_s`` (over stepping_s) and
``cases_per_hour`` (over total_s); ``speedup`` the batched over the one-by-one
figures; ``identical``: whether every case's summary (timings aside) is the
same both ways, ``max_relative_difference`` the largest relative difference of their numbers (on CUDA the
reported totals are float atomics in no fixed order: expect about 1e-15 there rather than 0);
``batched_step_captured_as_graph``: whether every batch's step ran as a captured graph.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import tempfile
import time
from pathlib import Path

import _bench_common as bc  # noqa: F401  (makes warp_impact importable, quiets Warp)

# batches are refused on CUDA for users until they reproduce one-by-one runs there (warp_impact/batch.py);
# this benchmark times them anyway
os.environ.setdefault("WARP_IMPACT_CUDA_BATCH", "1")


def particle_builder(end, precision, device, hist, spacing):
    """The cases' scene (a warp_impact.Scene): a hot copper disk moving onto a rigid wall at x = 0 (axisymmetric:
    a sphere)."""
    import warp_impact as wi

    s = wi.Scene("bench_batched", geometry="axisymmetric", end_time=end, precision=precision, device=device)
    s.physics(thermal=True)
    s.output(history_every=hist)
    s.material(library="copper_ofhc")
    s.body("p", material="copper_ofhc", method="sph", spacing=spacing, velocity=[-400.0, 0.0], temperature=600.0,
           shape={"type": "disk", "center": [5.0e-6, 0.0], "radius": 5.0e-6})
    return s.boundary("rigid_wall", point=[0.0, 0.0], normal=[1.0, 0.0])


def cases(args, device):
    from warp_impact.scene import parse_scene_dict

    spacing = 5.0e-6 / math.sqrt(2.0 * args.particles / math.pi)
    base = particle_builder(args.end_time, args.precision, device, args.end_time / 10, spacing).to_dict()
    out = []
    for k in range(args.cases):
        speed = 200.0 + 400.0 * k / max(1, args.cases - 1)
        temp = 300.0 + 600.0 * ((k * 7) % args.cases) / max(1, args.cases - 1)
        out.append(parse_scene_dict(base, f"case {k}", [f"body.p.velocity=[{-speed}, 0.0]",
                                                        f"body.p.temperature={temp}"]))
    return out


def physics(summary):
    return json.dumps({k: v for k, v in summary.items() if k not in ("wall_time_s", "throughput", "batch")},
                      sort_keys=True, default=float)


def leaves(x):
    """The numbers of a summary, in order."""
    if isinstance(x, dict):
        return [v for k in sorted(x) for v in leaves(x[k])]
    if isinstance(x, (list, tuple)):
        return [v for e in x for v in leaves(e)]
    return [float(x)] if isinstance(x, (int, float)) and not isinstance(x, bool) else []


def max_relative_difference(a, b):
    """Largest |x - y| / max(|x|, |y|) over the numbers of two summaries (timings aside); 0 when identical."""
    xa, xb = (leaves(json.loads(physics(s))) for s in (a, b))
    if len(xa) != len(xb):
        return math.inf
    d = 0.0
    for x, y in zip(xa, xb):
        if x != y and not (math.isnan(x) and math.isnan(y)):
            d = max(d, abs(x - y) / max(abs(x), abs(y)))
    return d


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--particles", type=int, default=None, help="particles per case (20000 on CUDA, 1000 on CPU)")
    ap.add_argument("--cases", type=int, default=16)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--precision", default=None, choices=["float32", "float64"])
    ap.add_argument("--end-time", type=float, default=2e-9)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    device = bc.resolve_device(args.device)
    cuda = device.startswith("cuda")
    args.particles = args.particles or (20000 if cuda else 1000)
    args.precision = args.precision or ("float32" if cuda else "float64")
    if args.cases < 1 or args.batch < 1 or args.particles < 16:
        raise SystemExit("--cases, --batch: expected positive numbers; --particles: at least 16")
    from warp_impact.runner import run_scenes
    from warp_impact.runner import run_scene

    scs = cases(args, device)
    tmp = Path(tempfile.mkdtemp(prefix="bench_batched-"))
    try:
        with bc.quiet_stdout():
            bc.log("warm-up")
            run_scene(scs[0], tmp / "warm0", progress=False)
            run_scenes(scs[:min(2, len(scs))], [tmp / f"warm1-{k}" for k in range(min(2, len(scs)))])
            one, t_one = [], 0.0
            for k, sc in enumerate(scs):
                bc.log(f"one by one: case {k}")
                t = time.perf_counter()
                one.append(run_scene(sc, tmp / f"one{k}", progress=False))
                t_one += time.perf_counter() - t
            bat, t_bat, step_bat = [], 0.0, 0.0
            for g in range(0, len(scs), args.batch):
                group = scs[g:g + args.batch]
                bc.log(f"batched: cases {g}-{g + len(group) - 1}")
                t = time.perf_counter()
                res = run_scenes(group, [tmp / f"bat{g + k}" for k in range(len(group))])
                t_bat += time.perf_counter() - t
                step_bat += res[0]["batch"]["wall_time_s"] if len(group) > 1 else res[0]["wall_time_s"]
                bat += res
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    work = sum(s["counts"]["particles"] * s["steps"] for s in one)

    def way(stepping, total):
        return {"stepping_s": stepping, "total_s": total, "particle_steps": work,
                "particle_steps_per_s": work / stepping, "cases_per_hour": 3600.0 * len(scs) / total}

    a = way(sum(s["wall_time_s"] for s in one), t_one)
    b = way(step_bat, t_bat)
    doc = {"tool": "bench_batched", "device": bc.device_label(device), "precision": args.precision,
           "particles_per_case": [s["counts"]["particles"] for s in one][0], "cases": len(scs),
           "batch": args.batch, "end_time": args.end_time,
           "steps_per_case": [s["steps"] for s in one], "one_by_one": a, "batched": b,
           "speedup": {"particle_steps_per_s": b["particle_steps_per_s"] / a["particle_steps_per_s"],
                       "cases_per_hour": b["cases_per_hour"] / a["cases_per_hour"]},
           "identical": all(physics(x) == physics(y) for x, y in zip(one, bat)),
           "max_relative_difference": max(max_relative_difference(x, y) for x, y in zip(one, bat)),
           "batched_step_captured_as_graph": all(s["batch"]["graph"] for s in bat if "batch" in s)}
    bc.emit(doc, args.out)


if __name__ == "__main__":
    main()
