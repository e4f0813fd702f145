"""The study's results like for like (SEED_DIGEST section 6): each figure at each rung, against the study.

    python tools/study_table.py --run ROW [--across 16,32] [--device cpu] [--record out/study.json]
    python tools/study_table.py --markdown out/study.json      # the table of docs/validation/study.md

ROW is one of ROWS below (taylor_sph_252, ..., hot_nanoparticle_400, two_particles, size_effect, and the
Taylor-Quinney 0.9 variants *_tq09). --run measures the row at each rung (particles / cells across the
radius) and adds its figures to the record (JSON, one entry per row and rung). --markdown prints the table
from a record. tests/test_study.py asserts the same figures (FIGURES) through the same measure(); run with
STUDY_RECORD=FILE it records what it measured, so one slow-test run regenerates the table.

The scenes are the study's as it made them (SEED_DIGEST section 6): the steel Taylor bar of
scenarios/taylor_steel.toml (SPH, and the study's modified Wilkins method: quads with local time steps),
the aluminium cylinders of scenarios/cylinders_sph_wilkins.toml, and the coating scenes of
scenarios/hot_nanoparticle.toml, two_particles.toml and size_effect.py with the study's Taylor-Quinney 1
(all plastic work becomes heat); the *_tq09 rows use the library's customary 0.9 beside them. The study
does not state the hot nanoparticle's speed: rows at 300, 400 and 500 m/s show the spread.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import re
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SC = ROOT / "scenarios"
sys.path.insert(0, str(ROOT / "tools"))

RUNGS = (16, 32)
TQ09 = "material.st45.thermal.taylor_quinney=0.9"  # the library's customary factor, beside the study's 1


def _script(name: str, folder: Path = SC):
    spec = importlib.util.spec_from_file_location(name, folder / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ---- one measurement per (row, rung) ------------------------------------------------------------------------

def taylor(method: str, speed: float, across: int, device: str) -> dict:
    """The study's steel bar (scenarios/taylor_steel.toml) at speed: final length at 80 us. Wilkins: quads with
    local time steps, the study's modified Wilkins method (with one global step it is Wilkins' own)."""
    tl = _script("taylor_ladder", ROOT / "tools")
    ov = tl.bar_overrides(speed, tl.RADIUS / across, "float64", method, "quad")
    if method == "wilkins":
        ov.append('scene.time_stepping="local"')
    s = tl.run_bar(ov, device)
    return {"final_length_mm": 1e3 * s["bodies"]["bar"]["length"], "status": s["status"], "steps": s["steps"],
            "wall_time_s": s["wall_time_s"], "elements": s["counts"]["particles"] + s["counts"]["cells"],
            "energy_error": s["energy_error"], "device": s["device"]}


def cylinders(across: int, device: str) -> dict:
    """The study's aluminium cylinders (scenarios/cylinders_sph_wilkins.toml), SPH left, Wilkins right, at 180 us:
    energy error, momentum imbalance, and how far the two bodies' lengths and radii differ (the study: the
    solution stays symmetric about the impact plane)."""
    from warp_impact.runner import run_scene
    from warp_impact.scene import load_scene

    sp = 0.2 / across  # radius 20 cm
    scene = load_scene(SC / "cylinders_sph_wilkins.toml",
                       [f"body.left.spacing={sp}", f"body.right.spacing={sp}", "output.every=0"])
    with tempfile.TemporaryDirectory() as out:
        s = run_scene(scene, out, device, force=True, progress=False)
    b = s["bodies"]
    ll, lr = b["left"]["length"], b["right"]["length"]
    rl, rr = b["left"]["y_max"], b["right"]["y_max"]
    return {"length_left_mm": 1e3 * ll, "length_right_mm": 1e3 * lr, "radius_left_mm": 1e3 * rl,
            "radius_right_mm": 1e3 * rr, "length_difference": abs(ll - lr) / (0.5 * (ll + lr)),
            "radius_difference": abs(rl - rr) / (0.5 * (rl + rr)), "energy_error": s["energy_error"],
            "momentum_error": s["momentum_error"], "status": s["status"], "steps": s["steps"],
            "wall_time_s": s["wall_time_s"], "elements": s["counts"]["particles"] + s["counts"]["cells"],
            "device": s["device"]}


def detached(x: np.ndarray, spacing: float) -> int:
    """Particles with no neighbour of their body within two spacings: torn-off jet tips ("whiskers")."""
    from warp_impact.metrics import _nearest

    if len(x) < 2:
        return 0
    d = np.array([_nearest(x[i:i + 1], np.delete(x, i, axis=0))[0] for i in range(len(x))])
    return int((d > 2.0 * spacing).sum())


def hot_nanoparticle(speed: float, across: int, device: str, overrides=(), scene_file=None) -> dict:
    """scenarios/hot_nanoparticle.toml at speed (the study gives none), across particles / cells across the
    particle's radius: crater depth / D, the contact patch's reach past the initial width / D, flattening,
    detached particles, the hottest particle / substrate element and the hottest element at 0.67 ns."""
    from warp_impact.scene import load_scene

    cs = _script("coating_scenes")
    r = 0.2e-6
    sp = r / across
    scene = load_scene(scene_file or SC / "hot_nanoparticle.toml",
                       [f"body.particle.spacing={sp}", f"body.substrate.spacing={sp}",
                        f"body.particle.velocity=[{-speed},0.0]", "output.every=0", *overrides])
    with tempfile.TemporaryDirectory() as out:
        summary, start, end = cs.run(scene, Path(out), device)
        doc = cs.measures("hot_nanoparticle", scene, summary, start, end)
        h = cs.history(Path(out), "max_temperature")
    p = end["particles"]
    m = doc["metrics"]
    return {"crater_depth_over_diameter": doc["crater_depth_over_diameter"],
            "jet_length_over_diameter": doc["jet_length_over_diameter"], "flattening": m["flattening_ratio"],
            "detached_particles": detached(p["x"], sp), "peak_particle_K": m["peak_temperature_particle"],
            "peak_substrate_K": m["peak_temperature_substrate"], "hottest_at_end_K": float(h["max_temperature"][-1]),
            "status": summary["status"], "error": summary.get("error", ""), "steps": summary["steps"],
            "wall_time_s": summary["wall_time_s"], "elements": summary["counts"]["particles"]
            + summary["counts"]["cells"], "energy_error": summary["energy_error"], "device": summary["device"]}


def two_particles(across: int, device: str, overrides=(), scene_file=None) -> dict:
    """scenarios/two_particles.toml at across particles / cells across the radius (the particles one spacing
    above the substrate, as in the scene): Tmax, whether it lies between the particles, the substrate's
    hottest and the heating where the particles touch each other."""
    from warp_impact.scene import load_scene

    cs = _script("coating_scenes")
    r = 5e-6
    sp = r / across
    ov = [f"body.{b}.spacing={sp}" for b in ("left", "right", "substrate")]
    ov += [f"body.left.shape.center=[{-r},{r + sp}]", f"body.right.shape.center=[{r},{r + sp}]", "output.every=0"]
    scene = load_scene(scene_file or SC / "two_particles.toml", ov + list(overrides))
    with tempfile.TemporaryDirectory() as out:
        summary, start, end = cs.run(scene, Path(out), device)
        doc = cs.measures("two_particles", scene, summary, start, end)
    hot = doc["hottest"]
    return {"tmax_K": hot["peak_temperature"], "hottest_between_particles": hot["between_particles"],
            "hottest_body": hot["body"], "hottest_offset_over_radius": hot["offset_from_midline_over_radius"],
            "substrate_peak_K": doc["peak_temperature"]["substrate"],
            "touch_heating_K": doc["particle_touch_heating"], "status": summary["status"],
            "error": summary.get("error", ""), "steps": summary["steps"], "wall_time_s": summary["wall_time_s"],
            "elements": summary["counts"]["particles"] + summary["counts"]["cells"],
            "energy_error": summary["energy_error"], "device": summary["device"]}


def size_effect(across: int, device: str, overrides=()) -> dict:
    """scenarios/size_effect.py, the study's method (Wilkins), conduction on: the heating of the 0.5 um and 5 um
    particles to t = 0.3 R / v (the span of the study's captions) and their ratio."""
    se = _script("size_effect")
    with tempfile.TemporaryDirectory() as out:
        doc, _ = se.run_cases(Path(out), ["wilkins"], [0.5e-6, 5e-6], [True], across, device, overrides)
    small, large = (doc["cases"][se.case_name("wilkins", r, True)] for r in (0.5e-6, 5e-6))
    return {"heating_small_K": small["heating_window"], "heating_large_K": large["heating_window"],
            "ratio": large["heating_window"] / small["heating_window"],
            "heating_small_whole_run_K": small["heating"], "heating_large_whole_run_K": large["heating"],
            "status": small["status"] if small["status"] == large["status"] else f"{small['status']}/{large['status']}",
            "error": small["error"] or large["error"], "steps": small["steps"] + large["steps"],
            "wall_time_s": small["wall_time_s"] + large["wall_time_s"], "elements": small["counts"]["cells"],
            "energy_error": min(small["energy_error"], large["energy_error"], key=abs), "device": small["device"]}


ROWS = {
    "taylor_sph_252": lambda n, d: taylor("sph", 252.0, n, d),
    "taylor_sph_402": lambda n, d: taylor("sph", 402.0, n, d),
    "taylor_wilkins_252": lambda n, d: taylor("wilkins", 252.0, n, d),
    "taylor_wilkins_402": lambda n, d: taylor("wilkins", 402.0, n, d),
    "cylinders": cylinders,
    **{f"hot_nanoparticle_{v}": (lambda n, d, v=v: hot_nanoparticle(float(v), n, d)) for v in (300, 400, 500)},
    "hot_nanoparticle_400_tq09": lambda n, d: hot_nanoparticle(400.0, n, d, [TQ09]),
    "two_particles": two_particles,
    "two_particles_tq09": lambda n, d: two_particles(n, d, [TQ09]),
    "size_effect": size_effect,
    "size_effect_tq09": lambda n, d: size_effect(n, d, [TQ09]),
}

_CACHE: dict = {}


def measure(row: str, across: int, device: str = "cpu") -> dict:
    """One row at one rung, measured once per process (tests share it); recorded into the JSON file named by
    STUDY_RECORD, if set. STUDY_REPLAY=FILE[,FILE] instead returns a record's entry without running (to check
    a recorded table against the criteria; a rung missing there runs)."""
    key = (row, across, device)
    if key not in _CACHE and os.environ.get("STUDY_REPLAY"):
        for f in os.environ["STUDY_REPLAY"].split(","):
            e = json.loads(Path(f).read_text()).get(f"{row}@{across}")
            if e is not None:
                _CACHE[key] = e
    if key not in _CACHE:
        _CACHE[key] = {"row": row, "across": across, **ROWS[row](across, device)}
        if os.environ.get("STUDY_RECORD"):
            record(Path(os.environ["STUDY_RECORD"]), _CACHE[key])
    return _CACHE[key]


def record(path: Path, entry: dict) -> None:
    doc = json.loads(path.read_text()) if path.exists() else {}
    doc[f"{entry['row']}@{entry['across']}"] = entry
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1, sort_keys=True))


# ---- the figures and their criteria -------------------------------------------------------------------------

@dataclass(frozen=True)
class Figure:
    id: str
    row: str
    key: str             # the entry's key
    label: str
    study: str           # the study's figure as it states it
    lo: float            # criterion: lo <= ours <= hi
    hi: float
    why: str             # where the criterion comes from
    converge: bool = True  # a figure whose convergence (< 2 % change at the last rung) is asserted
    rungs: tuple = RUNGS


def _within(value: float, rel: float) -> tuple:
    return value * (1 - rel), value * (1 + rel)


V5 = "5 %: the validation criterion of issue 16"
TAYLOR = {("sph", 252): 20.15, ("sph", 402): 16.33, ("wilkins", 252): 19.94, ("wilkins", 402): 15.76}  # mm
EXPERIMENT = {252: 19.76, 402: 14.93}  # mm, Wilkins & Guinan (1973) as quoted by the study
SIZE = {"small": 234.0, "large": 427.0}  # K: 1034 - 800, 1227 - 800 (SEED_DIGEST section 6)

FIGURES = [
    *(Figure(f"taylor_{m}_{v}", f"taylor_{m}_{v}", "final_length_mm",
             f"Taylor bar {v} m/s, {'SPH' if m == 'sph' else 'modified Wilkins (local steps)'}: final length (mm)",
             f"{TAYLOR[m, v]:.2f} (experiment {EXPERIMENT[v]:.2f})", *_within(TAYLOR[m, v], 0.05), V5)
      for m in ("sph", "wilkins") for v in (252, 402)),
    Figure("cylinders_energy", "cylinders", "energy_error", "cylinders SPH-Wilkins, 180 us: energy error",
           "within 3 %", -0.03, 0.03, "the study's own bound", converge=False, rungs=(16, 32, 64)),
    Figure("cylinders_momentum", "cylinders", "momentum_error", "cylinders: momentum imbalance",
           "under 1.5 %", 0.0, 0.015, "the study's own bound", converge=False, rungs=(16, 32, 64)),
    Figure("cylinders_length_symmetry", "cylinders", "length_difference",
           "cylinders: lengths SPH / Wilkins apart (relative)", "symmetric about the impact plane (figure)", 0.0, 0.02,
           "2 %: our reading precision of the study's drawn shapes", converge=False, rungs=(16, 32, 64)),
    Figure("cylinders_radius_symmetry", "cylinders", "radius_difference",
           "cylinders: radii SPH / Wilkins apart (relative)", "symmetric about the impact plane (figure)", 0.0, 0.02,
           "2 %: our reading precision of the study's drawn shapes", converge=False, rungs=(16, 32, 64)),
    *(Figure(f"hot_nanoparticle_{v}_crater", f"hot_nanoparticle_{v}", "crater_depth_over_diameter",
             f"hot nanoparticle {v} m/s (speed not stated): crater depth / D", "about 10 %", 0.05, 0.15,
             "'about 10 %' read to its one significant figure: 5-15 %") for v in (300, 400, 500)),
    *(Figure(f"hot_nanoparticle_{v}_whiskers", f"hot_nanoparticle_{v}", "detached_particles",
             f"hot nanoparticle {v} m/s: detached particles (whiskers)", "no jets (whiskers)", 0, 0,
             "none: the study's statement; detached = no neighbour within 2 spacings", converge=False)
      for v in (300, 400, 500)),
    *(Figure(f"hot_nanoparticle_{v}_field", f"hot_nanoparticle_{v}", "hottest_at_end_K",
             f"hot nanoparticle {v} m/s: hottest element at 0.67 ns (K)", "field 600-1300 K", 600.0, 1300.0,
             "the study's colour scale") for v in (300, 400, 500)),
    Figure("two_particles_tmax", "two_particles", "tmax_K", "two particles: Tmax (K)", "1281", *_within(1281.0, 0.05),
           V5),
    Figure("two_particles_where", "two_particles", "hottest_between_particles", "two particles: Tmax between the "
           "particles", "between the particles", 1, 1, "the study's statement", converge=False),
    Figure("two_particles_touch", "two_particles", "touch_heating_K", "two particles: heating where they touch (K)",
           "slight", 0.0, 0.5 * (1281.0 - 800.0),
           "'slight': above 0, below half the study's hottest heating (481 K)", converge=False),
    Figure("size_effect_small", "size_effect", "heating_small_K", "size effect (Wilkins): heating, R = 0.5 um (K)",
           "234", *_within(SIZE["small"], 0.05), V5),
    Figure("size_effect_large", "size_effect", "heating_large_K", "size effect: heating, R = 5 um (K)", "427",
           *_within(SIZE["large"], 0.05), V5),
    Figure("size_effect_ratio", "size_effect", "ratio", "size effect: heating ratio 5 um / 0.5 um", "1.82",
           *_within(SIZE["large"] / SIZE["small"], 0.05), V5),
]
# the Taylor-Quinney 0.9 variants: shown beside, not asserted (not the study's scenes)
BESIDE = {"hot_nanoparticle_400_tq09": ["crater_depth_over_diameter", "detached_particles", "hottest_at_end_K",
                                        "peak_particle_K", "peak_substrate_K"],
          "two_particles_tq09": ["tmax_K", "hottest_between_particles", "touch_heating_K", "substrate_peak_K"],
          "size_effect_tq09": ["heating_small_K", "heating_large_K", "ratio"]}
# shown, with no study figure to hold them to
INFO = {"hot_nanoparticle_300": ["jet_length_over_diameter", "flattening", "peak_particle_K", "peak_substrate_K"],
        "hot_nanoparticle_400": ["jet_length_over_diameter", "flattening", "peak_particle_K", "peak_substrate_K"],
        "hot_nanoparticle_500": ["jet_length_over_diameter", "flattening", "peak_particle_K", "peak_substrate_K"],
        "two_particles": ["substrate_peak_K"],
        "size_effect": ["heating_small_whole_run_K", "heating_large_whole_run_K"]}


def passes(f: Figure, value) -> bool:
    return value is not None and not (isinstance(value, float) and math.isnan(value)) and f.lo <= float(value) <= f.hi


def change(a, b) -> float:
    """The last rung's relative change of a figure."""
    return abs(float(b) / float(a) - 1.0) if float(a) != 0 else math.inf


# ---- the table ----------------------------------------------------------------------------------------------

PERCENT = {"energy_error", "momentum_error", "length_difference", "radius_difference", "crater_depth_over_diameter",
           "jet_length_over_diameter"}  # fractions, shown in %


def _fmt(v, key: str = "") -> str:
    if key in PERCENT and isinstance(v, float):
        return f"{100 * v:.3g} %"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        a = abs(v)
        return f"{v:.4g}" if a >= 1 or a == 0 else f"{v:.3g}"
    return str(v)


def markdown(doc: dict) -> str:
    fine = 64

    def cell(row, n, key):
        e = doc.get(f"{row}@{n}")
        if e is None:
            return "GPU, not run" if n == fine else "not run (CPU time)"
        if e.get("status") != "completed":  # the figure at the end of a failed run means nothing
            m = re.search(r"t = ([0-9.e+-]+) s", e.get("error", ""))
            return f"{e.get('status')} at {float(m.group(1)) * 1e9:.3g} ns" if m else str(e.get("status"))
        # a rung recorded before the Wilkins q took the cell's thickness (2026-12-18, crater lip) and not rerun
        return _fmt(e[key], key) + (" (old q)" if e.get("old_q") else "")

    lines = ["| figure | the study | criterion | 16 across | 32 across | 64 across | last change | converged | "
             "meets the criterion |", "|---|---|---|---|---|---|---|---|---|"]
    for f in FIGURES:
        entries = [doc[k] for k in (f"{f.row}@{n}" for n in (16, 32, fine)) if k in doc]
        run = [e[f.key] if e.get("status") == "completed" else None for e in entries]
        if f.converge and len(run) >= 2:
            if None in run[-2:]:
                ch, conv = "", "no (a run failed)"
            else:
                c = change(run[-2], run[-1])
                ch, conv = f"{100 * c:.1f} %", "yes" if c < 0.02 else "no"
        else:
            ch, conv = "", "(a bound)" if not f.converge else ""
        crit = (f"{_fmt(float(f.lo), f.key)} to {_fmt(float(f.hi), f.key)}" if f.lo != f.hi
                else f"= {_fmt(f.lo)}") + f" ({f.why})"
        meets = ", ".join(("yes" if passes(f, v) else "no") if v is not None else "no (failed)" for v in run)
        lines.append(f"| {f.label} | {f.study} | {crit} | " + " | ".join(cell(f.row, n, f.key) for n in (16, 32, fine))
                     + f" | {ch} | {conv} | {meets} |")
    lines += ["", "| shown beside (no criterion) | 16 across | 32 across |", "|---|---|---|"]
    for row, keys in {**INFO, **BESIDE}.items():
        for k in keys:
            lines.append(f"| {row}: {k} | {cell(row, 16, k)} | {cell(row, 32, k)} |")
    lines += ["", "| row | rung | elements | steps | CPU wall (s) | energy error | status |", "|---|---|---|---|---|---|---|"]
    for name in sorted(doc, key=lambda k: (k.split("@")[0], int(k.split("@")[1]))):
        e = doc[name]
        ee = f"{100 * e['energy_error']:+.2f} %" if e["status"] == "completed" else ""
        lines.append(f"| {e['row']} | {e['across']} | {e['elements']} | {e['steps']} | {e['wall_time_s']:.1f} | "
                     f"{ee} | {e['status']} {e.get('error', '')[:60]}{' (old q)' if e.get('old_q') else ''} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", default="", help="a row of ROWS (comma-separated for several)")
    ap.add_argument("--across", default="16,32")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--record", default="out/study.json")
    ap.add_argument("--markdown", default="", help="print the table of records (comma-separated files, merged)")
    a = ap.parse_args(argv)
    if a.run:
        os.environ["STUDY_RECORD"] = a.record
        for row in a.run.split(","):
            for n in (int(s) for s in a.across.split(",")):
                e = measure(row, n, a.device)
                print(json.dumps(e), flush=True)
    if a.markdown:
        doc = {}
        for f in a.markdown.split(","):
            doc.update(json.loads(Path(f).read_text()))
        print(markdown(doc))


if __name__ == "__main__":
    main()
