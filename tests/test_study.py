"""The study's results like for like (SEED_DIGEST section 6; docs/validation/study.md), each figure asserted
against the study at each rung of 16 and 32 particles / cells across (64 for the cheap cylinders).

The figures, their criteria and where each criterion comes from are tools/study_table.py's FIGURES (the
same definitions print the docs table): the study's own bounds (cylinders: energy within 3 %, momentum
within 1.5 %), its reading precision ("about 10 %" to one significant figure; a figure's colour scale), or
the 5 % validation criterion of issue 16. "Converged": the last rung changes the figure by less than 2 %.
A missed criterion or a figure that does not converge is a strict xfail whose reason holds the measured
values (never a moved criterion). Only the rungs that take under 20 s on the development CPU run in the
default suite; the rest are @pytest.mark.slow (pytest -m slow tests/test_study.py). With STUDY_RECORD=FILE
the run records each measurement (python tools/study_table.py --markdown FILE prints the table);
STUDY_REPLAY=docs/validation/study.json asserts the recorded measurements without rerunning them (the docs
table against the criteria).
"""

import importlib.util
import sys
from pathlib import Path

import pytest

from warp_impact.scene import load_scene, parse_scene_text

ROOT = Path(__file__).resolve().parents[1]


def _tool(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # its dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


ST = _tool("study_table")

CHEAP = {("cylinders", 16)}  # under 20 s on the development CPU (measured: 1 s); the rest is slow

# (figure id, rung): the measured values of a missed criterion (2026-12-18, this code, the 2-core CPU). The 32-across
# hot nanoparticle at 400 and 500 m/s: their lip faults (0.337, 0.189 ns) were the Wilkins q's (its length sqrt(A) on
# stretched lip cells, docs/notes/2026-12-18-crater-lip.md); with the cell's thickness 400 m/s completes at 32 across
# and meets every criterion (its crater does not converge: below); 500 m/s ran past its fault and was stopped at
# 0.30 ns for CPU time (tools/device/round.sh lip runs it): asserted, not marked.
TWO32 = ("failed at 4.47 ns (step 3302), 32 across: time step collapsed in the substrate cell under the particles' "
         "meeting point (x = 0.0 um, y = 0.068 um) where the two jets close over the extruded substrate (the sqrt(A) "
         "q's fault at 3.56 ns is gone); Tmax 1525 K there, meaningless after it; energy -3.53 % up to it")
MISSED = {
    ("cylinders_energy", 16): "energy error -5.08 % at 16 across (-0.66 % at 32, -0.23 % at 64): the kinematic "
                              "contact's inelastic first touch, O(spacing), against the study's 3 %",
    ("cylinders_length_symmetry", 16): "lengths SPH / Wilkins 188.40 / 183.34 mm at 16 across: 2.72 % apart "
                                       "(1.62 % at 32, 0.80 % at 64) against 2 %",
    ("cylinders_radius_symmetry", 16): "radii SPH / Wilkins 216.38 / 228.70 mm at 16 across: 5.54 % apart "
                                       "against 2 %",
    ("cylinders_radius_symmetry", 32): "radii SPH / Wilkins 220.31 / 228.52 mm at 32 across: 3.65 % apart "
                                       "against 2 %",
    ("cylinders_radius_symmetry", 64): "radii SPH / Wilkins 223.26 / 228.10 mm at 64 across: 2.15 % apart "
                                       "against 2 % (halving with the spacing: 5.54, 3.65, 2.15 %; 64: before the "
                                       "q-length change, not rerun)",
    ("hot_nanoparticle_300_crater", 16): "crater 4.97 % of D at 300 m/s, 16 across, against 5-15 % (11.9 % at "
                                         "400 m/s, 22.5 % at 500 m/s: the unstated speed sets the crater)",
    ("hot_nanoparticle_300_crater", 32): "crater 4.37 % of D at 300 m/s, 32 across, against 5-15 %",
    ("hot_nanoparticle_500_crater", 16): "crater 22.5 % of D at 500 m/s, 16 across, against 5-15 %",
    ("two_particles_tmax", 16): "Tmax 1197.2 K at 16 across (between the particles) against 1217-1345 K (the "
                                "study's 1281 K; 1192.0 K with Taylor-Quinney 0.9)",
    ("two_particles_tmax", 32): TWO32,
    ("two_particles_where", 32): TWO32,
    ("two_particles_touch", 32): TWO32,
    ("size_effect_small", 16): "heating 214.7 K (R = 0.5 um, 16 across) against 222.3-245.7 K (the study's 234 K)",
    ("size_effect_small", 32): "heating 221.8 K (R = 0.5 um, 32 across, before the q-length change: not rerun) against "
                               "222.3-245.7 K (the study's 234 K)",
    ("size_effect_large", 16): "heating 348.8 K (R = 5 um, 16 across) against 405.6-448.4 K (421.5 K at 32)",
    ("size_effect_ratio", 16): "ratio 1.625 at 16 across against 1.734-1.916 (1.900 at 32)",
}

# figure id: the measured values of a figure whose last rung changes it by 2 % or more (or fails)
NOT_CONVERGED = {
    "hot_nanoparticle_300_crater": "crater 4.97 % of D at 16, 4.37 % at 32 across (300 m/s): 12.1 %",
    "hot_nanoparticle_400_crater": "crater 11.88 % of D at 16, 11.60 % at 32 across (400 m/s): 2.4 %",
    "two_particles_tmax": "Tmax 1197.2 K at 16 across; the 32 across run " + TWO32,
    "size_effect_large": "heating (R = 5 um) 348.8 K at 16, 421.5 K at 32 across: 20.8 % (shear bands as narrow as "
                         "the cells: without conduction the heating rises with resolution; 32: before the q-length "
                         "change)",
    "size_effect_ratio": "ratio 1.625 at 16, 1.900 at 32 across: 17.0 % (the 5 um heating's, above)",
}


def _figure_params():
    for f in ST.FIGURES:
        for n in f.rungs:
            marks = [] if (f.row, n) in CHEAP else [pytest.mark.slow]
            if (f.id, n) in MISSED:
                marks.append(pytest.mark.xfail(strict=True, reason=MISSED[f.id, n]))
            yield pytest.param(f, n, id=f"{f.id}-{n}", marks=marks)


def _convergence_params():
    for f in ST.FIGURES:
        if f.converge:
            marks = [pytest.mark.slow]
            if f.id in NOT_CONVERGED:
                marks.append(pytest.mark.xfail(strict=True, reason=NOT_CONVERGED[f.id]))
            yield pytest.param(f, id=f.id, marks=marks)


def test_scenes_use_the_study_taylor_quinney():
    """The study turns all plastic work into heat (SEED_DIGEST section 1): Taylor-Quinney 1 in the scene files
    (size_effect.py takes two_particles.toml's material), while the library's default stays 0.9."""
    se = ST._script("size_effect")
    for name in ("hot_nanoparticle", "two_particles"):
        assert load_scene(ROOT / "scenarios" / f"{name}.toml").material("st45").thermal.taylor_quinney == 1.0
        tq = load_scene(ROOT / "scenarios" / f"{name}.toml", [ST.TQ09]).material("st45").thermal.taylor_quinney
        assert tq == 0.9  # the variant beside it
    for cond in (True, False):
        th = parse_scene_text(se.scene_text("wilkins", 5e-6, cond, 4), "<size_effect>").material("st45").thermal
        assert th.taylor_quinney == 1.0 and (th.conductivity > 0) == cond
    bare = parse_scene_text('[scene]\nname = "x"\ngeometry = "plane_strain"\nend_time = 1e-9\nprecision = "float64"\n'
                            '[[material]]\nlibrary = "steel_1045"\nname = "s"\n'
                            '[[body]]\nname = "b"\nmaterial = "s"\nmethod = "sph"\n'
                            'shape = { type = "disk", center = [0.0, 0.0], radius = 1e-6 }\nspacing = 0.5e-6\n', "<bare>")
    assert bare.material("s").thermal.taylor_quinney == 0.9  # users' scenes keep the library's 0.9


@pytest.mark.cpu_only
@pytest.mark.parametrize("fig, across", list(_figure_params()))
def test_figure(fig, across):
    """Each figure at each rung within its criterion (FIGURES: the study's figure and the criterion's source)."""
    e = ST.measure(fig.row, across, "cpu")
    assert e["status"] == "completed", e.get("error", "")
    v = e[fig.key]
    assert ST.passes(fig, v), f"{fig.label}: {v} at {across} across, the study {fig.study}, criterion " \
                              f"{fig.lo}-{fig.hi} ({fig.why})"


@pytest.mark.cpu_only
@pytest.mark.parametrize("fig", list(_convergence_params()))
def test_converged(fig):
    """The last rung changes the figure by less than 2 % (issue 16's definition of converged)."""
    coarse, fine = (ST.measure(fig.row, n, "cpu") for n in fig.rungs[-2:])
    assert coarse["status"] == fine["status"] == "completed", (coarse.get("error"), fine.get("error"))
    a, b = coarse[fig.key], fine[fig.key]
    # issue 16's definition: converged when the last rung changes the figure by less than 2 %
    assert ST.change(a, b) < 0.02, f"{fig.label}: {a} -> {b} at {fig.rungs[-2:]} across"
