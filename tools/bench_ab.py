"""Two source trees of warp_impact side by side: the same benchmarks, interleaved A B A B (a shared or
loaded machine drifts; interleaving spreads the drift over both).

    python tools/bench_ab.py TREE_A TREE_B [--rounds 2] [--device cpu] [--sizes 1e4] [--precision float64]

Runs tools/bench_sph.py and tools/bench_wilkins.py of TREE_B (the benchmark code is the newer tree's,
the package under test each tree's own, by PYTHONPATH) and prints one JSON document: per benchmark and
size, each tree's rates per round and the ratio of the medians B / A. Also times plain launches
(no graph) of one step, where the Python side of the step (argument binding, stage objects) shows.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

PLAIN = r"""
import json, sys, time
import warp as wp
wp.config.quiet = True
if hasattr(wp, "LOG_WARNING"):
    wp.config.log_level = wp.LOG_WARNING
sys.path.insert(0, sys.argv[1] + "/tests")
from sph_scenes import block_scene
from warp_impact.solver import Solver
from warp_impact.kernels import sph as ks
out = {}
for method in ("sph", "wilkins"):
    s = Solver(block_scene(method=method, spacing=1e-3), device=sys.argv[2], use_graph=False)
    s.prime()
    c = s.clock.numpy(); c[ks.T_STOP] = 1.0; s.clock.assign(c)  # the stop far ahead
    for _ in range(20):
        s.step()
    wp.synchronize_device(sys.argv[2])
    t = time.perf_counter()
    for _ in range(400):
        s.step()
    wp.synchronize_device(sys.argv[2])
    out[method] = (time.perf_counter() - t) / 400
print(json.dumps(out))
"""


def _run(tree: Path, args: list, bench_dir: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    with tempfile.NamedTemporaryFile(suffix=".json") as f:
        subprocess.run([sys.executable, *args, "--out", f.name], cwd=bench_dir, env=env, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return json.loads(Path(f.name).read_text())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--sizes", default="1e4")
    ap.add_argument("--precision", default="float64")
    a = ap.parse_args(argv)
    tools = Path(__file__).resolve().parent
    common = ["--device", a.device, "--sizes", a.sizes, "--precision", a.precision, "--min-time", "2"]
    rates = {}
    for _ in range(a.rounds):
        for tag, tree in (("a", a.a), ("b", a.b)):
            for bench, key in (("bench_sph.py", "particle_steps_per_s"), ("bench_wilkins.py", "cell_steps_per_s")):
                res = _run(tree.resolve(), [str(tools / bench), *common], tools)
                for r in res["results"]:
                    n = r.get("particles", r.get("cells"))
                    rates.setdefault(f"{bench[:-3]} n={n}", {"a": [], "b": []})[tag].append(r[key])
            env = {**os.environ, "PYTHONPATH": str(tree.resolve())}
            plain = json.loads(subprocess.run([sys.executable, "-c", PLAIN, str(tree.resolve()), a.device], env=env,
                                              check=True, capture_output=True, text=True).stdout.splitlines()[-1])
            for method, sec in plain.items():
                rates.setdefault(f"plain_launch_{method} s/step", {"a": [], "b": []})[tag].append(sec)
    out = {"a": str(a.a), "b": str(a.b), "device": a.device, "rounds": a.rounds,
           "results": {k: {**v, "b_over_a": statistics.median(v["b"]) / statistics.median(v["a"])}
                       for k, v in rates.items()}}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
