"""The sphere on a wall in 3D against axisymmetry (issue 19): scenarios/sphere_wall_3d.toml (a quarter model on two
symmetry planes) and its twin scenarios/sphere_wall_axi.toml at the same spacing, their sweep metrics
(warp_impact/metrics.py) side by side, the 3D / axisymmetric ratios, and the particle's final height (the
summary's x extent) as the bulk figure beside the extreme-value ones.

    python tools/sphere_wall_3d.py --across 12 --markdown          # docs/validation/sphere_wall_3d.md's table
    python tools/sphere_wall_3d.py --across 6,8,10,12,24 --json out.json
    python tools/sphere_wall_3d.py --across 12 --speed 500 --set numerics.singular_guard=0.1

--speed and --temperature set the particle's (both scenes); --set KEY=VALUE is applied to both scenes (keys
without vectors)."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RADIUS = 5.0e-6  # m: the scenes' sphere
COMPARED = ("flattening_ratio", "flattening_ratio_across", "temperature_p99_particle", "peak_temperature_particle",
            "temperature_p95", "temperature_p90", "temperature_mean", "top_percent_elements", "jet_length",
            "rebound_velocity", "energy_error", "height")


def run_one(geometry: str, across: int, device: str, speed: float | None, temperature: float | None,
            sets: list) -> dict:
    """One scene (geometry "3d" or "axi") at `across` particles across the radius: its metrics and costs."""
    import numpy as np

    from warp_impact.metrics import coating_metrics, mass_percentile, snapshot
    from warp_impact.runner import run_scenes
    from warp_impact.scene import load_scene

    over = [f"scene.device={device}", "output.every=0", f"body.p.spacing={RADIUS / across!r}"] + list(sets)
    if speed is not None:
        over.append(f"body.p.velocity=[{-speed!r}, 0.0" + (", 0.0]" if geometry == "3d" else "]"))
    if temperature is not None:
        over.append(f"body.p.temperature={temperature!r}")
    scene = load_scene(str(ROOT / "scenarios" / f"sphere_wall_{geometry}.toml"), over)
    snaps = {}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        s = run_scenes([scene], [Path(tmp) / "run"], device,  # a failed run too: its metrics where it stopped
                       probes=[lambda solver, when: snaps.update({when: snapshot(solver)})])[0]
    m = coating_metrics(scene, snaps["start"], snaps["end"], s, "p")
    b, e = s["bodies"]["p"], snaps["end"]
    t, w = e.hot_t, e.hot_m  # diagnostics beside the metric: lower percentiles, the mass mean, and how many
    # elements hold the hottest 1 % of the mass (in axisymmetry a few rim rings)
    hottest = np.cumsum(w[np.argsort(t)[::-1]]) / w.sum()
    m.update(temperature_p95=mass_percentile(t, w, 0.95), temperature_p90=mass_percentile(t, w, 0.90),
             temperature_mean=float(np.dot(t, w) / w.sum()),
             top_percent_elements=int(np.searchsorted(hottest, 0.01) + 1))
    m.update(height=b["x_max"] - b["x_min"], particles=s["counts"]["particles"], steps=s["steps"],
             status=s["status"], error=s.get("error", ""), case_time_s=time.perf_counter() - t0, device=s["device"])
    return m


def compare(across: int, device: str = "cpu", speed: float | None = None, temperature: float | None = None,
            sets: list = ()) -> dict:
    """Both scenes at one spacing; ``ratio``: 3D / axisymmetric of the COMPARED figures (temperatures as rises
    above the initial one too: ``rise_ratio``)."""
    axi = run_one("axi", across, device, speed, temperature, sets)
    d3 = run_one("3d", across, device, speed, temperature, sets)
    out = {"across": across, "spacing": RADIUS / across, "axi": axi, "3d": d3}
    if d3["status"] == "completed" and axi["status"] == "completed":
        out["ratio"] = {k: d3[k] / axi[k] if axi[k] else float("nan") for k in COMPARED}
        t0 = temperature if temperature is not None else 300.0
        out["rise_ratio"] = {k: (d3[k] - t0) / (axi[k] - t0) for k in ("temperature_p99_particle",
                                                                         "peak_temperature_particle")}
    return out


def markdown(rows: list) -> str:
    head = ("| across R | model | particles | steps | wall (s) | flattening | across | p99 T (K) | peak T (K) | "
            "p95 T (K) | mean T (K) | hottest 1 % in | jet (um) | height / R | rebound (m/s) | energy error |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        for name in ("axi", "3d"):
            m = r[name]
            if m["status"] != "completed":
                lines.append(f"| {r['across']} | {name} | {m['particles']} | {m['steps']} | {m['wall_time_s']:.1f} | "
                             f"failed: {m['error'].split(';')[0]} |")
                continue
            lines.append(f"| {r['across']} | {'axisymmetric' if name == 'axi' else '3D quarter'} | {m['particles']} | "
                         f"{m['steps']} | {m['wall_time_s']:.1f} | {m['flattening_ratio']:.4f} | "
                         f"{m['flattening_ratio_across']:.4f} | {m['temperature_p99_particle']:.1f} | "
                         f"{m['peak_temperature_particle']:.1f} | {m['temperature_p95']:.1f} | "
                         f"{m['temperature_mean']:.1f} | {m['top_percent_elements']} | {m['jet_length'] * 1e6:.3f} | "
                         f"{m['height'] / RADIUS:.4f} | {m['rebound_velocity']:.2f} | {m['energy_error']:+.4f} |")
        if "ratio" in r:
            q = r["ratio"]
            lines.append(f"| {r['across']} | 3D / axi | | | | {q['flattening_ratio'] - 1:+.2%} | "
                         f"{q['flattening_ratio_across'] - 1:+.2%} | {q['temperature_p99_particle'] - 1:+.2%} | "
                         f"{q['peak_temperature_particle'] - 1:+.2%} | {q['temperature_p95'] - 1:+.2%} | "
                         f"{q['temperature_mean'] - 1:+.2%} | | {q['jet_length'] - 1:+.1%} | "
                         f"{q['height'] - 1:+.2%} | | |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--across", default="12", help="particles across the radius, a comma list (default 12)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--speed", type=float, default=None, help="m/s (default: the scenes' 300)")
    ap.add_argument("--temperature", type=float, default=None, help="K (default: the scenes' 300)")
    ap.add_argument("--set", action="append", default=[], dest="sets", help="KEY=VALUE for both scenes")
    ap.add_argument("--json", default=None, help="write the rows here")
    ap.add_argument("--markdown", action="store_true", help="print the table")
    a = ap.parse_args(argv)
    from warp_impact.sweep import _quiet_warp

    _quiet_warp()
    rows = []
    for n in (int(x) for x in a.across.split(",")):
        r = compare(n, a.device, a.speed, a.temperature, a.sets)
        rows.append(r)
        print(json.dumps(r), file=sys.stderr, flush=True)
        if a.json:
            Path(a.json).write_text(json.dumps(rows, indent=1))
    if a.markdown:
        print(markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
