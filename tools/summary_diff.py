"""The physics unchanged? Run the reference scenes and compare every summary.json key of two runs.

    python tools/summary_diff.py run OUT_A [--device cpu] [--only NAME ...]   # writes OUT_A/<case>/summary.json
    python tools/summary_diff.py compare OUT_A OUT_B [--json]                 # every key side by side

`compare` prints one row per number that differs (key path, A, B, relative difference) and a last line
`identical: N, within 1e-12: M, differ: K` (with --json: one JSON document). Timings, the version and the
output paths are not compared. Issue 14 asks for this before and after the restructuring of the code.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# (case, scene file, overrides): the scenes issue 14 names
CASES = [
    ("taylor_sph_252", "taylor_steel.toml", []),
    ("taylor_sph_402", "taylor_steel.toml", ["body.bar.velocity=[-402,0]"]),
    ("taylor_wilkins_252", "taylor_steel.toml", ["body.bar.method=wilkins"]),
    ("taylor_wilkins_402", "taylor_steel.toml", ["body.bar.method=wilkins", "body.bar.velocity=[-402,0]"]),
    ("cylinders", "cylinders_sph_wilkins.toml", []),
    ("hot_nanoparticle", "hot_nanoparticle.toml", []),
    ("composite_on_substrate", "composite_on_substrate.toml", []),
]
SKIP = {"timings", "version", "wall_time", "wall_time_s", "throughput", "out_dir", "dir", "source", "started",
        "finished", "device_name", "host"}  # wall-clock figures and paths of the checkout


def run(out: Path, device: str, only) -> None:
    from warp_impact.runner import run_scene
    from warp_impact.scene import load_scene, scene_to_dict

    for case, path, sets in CASES:
        if only and case not in only:
            continue
        scene = load_scene(ROOT / "scenarios" / path, sets + ["output.every=0"])
        print(f"{case} ...", file=sys.stderr, flush=True)
        run_scene(scene, out / case, device=device, force=True, progress=False, scene_dict=scene_to_dict(scene))


def _flat(d, prefix=""):
    if isinstance(d, dict):
        for k, v in d.items():
            if k not in SKIP:
                yield from _flat(v, f"{prefix}{k}.")
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from _flat(v, f"{prefix}{i}.")
    else:
        yield prefix[:-1], d


def compare(a: Path, b: Path) -> dict:
    rows, same, close, missing = [], 0, 0, []
    for case_dir in sorted(p for p in a.iterdir() if (p / "summary.json").exists()):
        fa = dict(_flat(json.loads((case_dir / "summary.json").read_text())))
        other = b / case_dir.name / "summary.json"
        if not other.exists():
            missing.append(case_dir.name)
            continue
        fb = dict(_flat(json.loads(other.read_text())))
        for key in sorted(set(fa) | set(fb)):
            va, vb = fa.get(key, "<absent>"), fb.get(key, "<absent>")
            if va == vb:
                same += 1
                continue
            num = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (va, vb))
            rel = abs(va - vb) / max(abs(va), abs(vb)) if num and max(abs(va), abs(vb)) > 0 else math.inf
            close += rel <= 1e-12
            rows.append({"case": case_dir.name, "key": key, "a": va, "b": vb, "rel": rel})
    return {"identical": same, "within_1e-12": close, "differ": len(rows) - close, "missing_in_b": missing,
            "rows": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("out", type=Path)
    r.add_argument("--device", default="cpu")
    r.add_argument("--only", nargs="*", default=[])
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    c.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.cmd == "run":
        run(args.out, args.device, args.only)
        return 0
    res = compare(args.a, args.b)
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        for row in res["rows"]:
            print(f"{row['case']:24s} {row['key']:50s} {row['a']!s:>24s} {row['b']!s:>24s} {row['rel']:.3g}")
        print(f"identical: {res['identical']}, within 1e-12: {res['within_1e-12']}, differ: {res['differ']}, "
              f"cases missing in B: {', '.join(res['missing_in_b']) or 'none'}")
    return 0 if res["differ"] == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
