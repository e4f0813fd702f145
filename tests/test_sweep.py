"""Sweeps: the sweep file's validation, case generation, resumable atomic results, dask scale-out."""

import csv
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

import warp_impact as wi
from warp_impact.cli import main
from warp_impact.scene import SceneError, _parse_value
from warp_impact.sweep import KILL_ENV, TIMING_COLUMNS, load_sweep, run_sweep, toml_value

def tiny_particle(wall=True):
    """The base scene of the sweeps (a warp_impact.Scene): a copper disk of ~200 particles onto a rigid wall (none
    with wall=False), 1 ns."""
    s = wi.Scene("tiny_particle", geometry="plane_strain", end_time=1e-9, precision="float64", device="cpu")
    s.physics(thermal=True)
    s.output(history_every=0.25e-9)
    s.material(library="copper_ofhc")
    s.body("p", material="copper_ofhc", method="sph", shape={"type": "disk", "center": [1e-6, 0.0], "radius": 1e-6},
           spacing=0.125e-6, velocity=[-200.0, 0.0], temperature=300.0)
    if wall:
        s.boundary("rigid_wall", point=[0.0, 0.0], normal=[1.0, 0.0])
    return s


BASE = tiny_particle().to_toml()  # the text of the sweeps' base scene file

# 4 speeds x 4 temperatures x 4 zipped sizes = 64 cases of about 200 particles, 1 ns each
SWEEP64 = """
[sweep]
base = "base.toml"
name = "tiny64"

[grid]
"body.p.velocity" = [[-100.0, 0.0], [-150.0, 0.0], [-200.0, 0.0], [-250.0, 0.0]]
"body.p.temperature" = [300.0, 400.0, 500.0, 600.0]

[zip]
"body.p.shape.radius" = [1.0e-6, 1.5e-6, 2.0e-6, 2.5e-6]
"body.p.spacing" = [0.125e-6, 0.1875e-6, 0.25e-6, 0.3125e-6]

[metrics]
particle = "p"
"""


def write(tmp_path, sweep_text, base_text=BASE):
    (tmp_path / "base.toml").write_text(base_text)
    f = tmp_path / "sweep.toml"
    f.write_text(sweep_text)
    return f


def physics_rows(out):
    """results.csv without the timing columns (wall time, case time, worker)."""
    rows = list(csv.DictReader(open(Path(out) / "results.csv")))
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


def test_cases_are_the_grid_times_the_zipped_lists(tmp_path):
    f = write(tmp_path, SWEEP64)
    sw = load_sweep(f)
    assert len(sw.cases) == 64 and len({c.id for c in sw.cases}) == 64
    c = sw.cases[(0 * 4 + 1) * 4 + 2]  # grid (speed 0, temperature 1), zip position 2: the first key varies slowest
    assert c.params == {"body.p.velocity": [-100.0, 0.0], "body.p.temperature": 400.0,
                        "body.p.shape.radius": 2.0e-6, "body.p.spacing": 0.25e-6}
    assert c.overrides[-1] == "body.p.spacing=2.5e-07"  # --set strings, as a user would write them
    assert sw.params == list(c.params) and sw.particle == "p" and sw.out == "out/tiny64"
    # the id is the physics: the same scene reached by another path has the same id, another one does not
    again = load_sweep(write(tmp_path, SWEEP64.replace('name = "tiny64"', 'name = "other"')))
    assert [x.id for x in again.cases] == [x.id for x in sw.cases]


@pytest.mark.parametrize("value", [1, -402.5, 1e-6, 5e-324, float("inf"), True, "float32", 'a "q" \\ b',
                                   [-402.0, 0.0], {"type": "disk", "center": [0.0, 1e-6], "radius": 2.5e-6},
                                   [{"a": [1, 2]}, {"b": "x"}]])
def test_values_reach_the_scene_as_written(value):
    assert _parse_value(toml_value(value)) == value


BAD = [
    ('[sweep]\nbase = "base.toml"\n[gird]\n', r'top level: unknown key "gird"'),
    ("[grid]\n\"body.p.temperature\" = [300.0]\n", r'\[sweep\]: missing key "base"'),
    ('[sweep]\nbase = "nope.toml"\n', r'\[sweep\]: key "base": expected an existing scene file'),
    ('[sweep]\nbase = "base.toml"\n[grid]\n"body.p.temperature" = 300.0\n',
     r'\[grid\]: key "body.p.temperature": expected a non-empty list'),
    ('[sweep]\nbase = "base.toml"\n[zip]\n"body.p.spacing" = [1e-7, 2e-7]\n"body.p.temperature" = [300.0]\n',
     r"\[zip\]: expected lists of one length"),
    ('[sweep]\nbase = "base.toml"\n[grid]\n"body.p.spacing" = [1e-7, -1.0]\n',
     r'case 1: .*base.toml: \[\[body\]\] "p": key "spacing": expected a positive number'),
    ('[sweep]\nbase = "base.toml"\n[set]\n"body.q.spacing" = 1e-7\n', r'case 0: .*no \[\[body\]\] named "q"'),
    ('[sweep]\nbase = "base.toml"\n[metrics]\nparticle = "x"\n', r'\[metrics\]: key "particle": expected the name'),
    ('[sweep]\nbase = "base.toml"\n[metrics]\nparticle = "p"\nsubstrate = "p"\n',
     r"\[metrics\]: case 0: bodies 'p' and 'p' start at the same velocity"),
    ('[sweep]\nbase = "base.toml"\n[sweep.extra]\n', r'\[sweep\]: key "extra": unknown key'),
    ('[sweep]\nbase = "base.toml"\ndevice = "gpu"\n', r'case 0: .*\[scene\]: key "device": expected one of "auto"'),
]


@pytest.mark.parametrize("text,message", BAD)
def test_bad_sweep_files_stop_before_anything_runs(tmp_path, capsys, text, message):
    f = write(tmp_path, text)
    with pytest.raises(SceneError, match=message) as e:
        load_sweep(f)
    assert "\n" not in str(e.value) and str(f) in str(e.value)
    out = tmp_path / "out"
    assert main(["sweep", str(f), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err) and err.count("\n") == 1
    assert not out.exists()  # nothing ran, nothing written


def test_a_case_without_a_wall_or_substrate_is_refused(tmp_path):
    f = write(tmp_path, '[sweep]\nbase = "base.toml"\n[set]\n"physics.contact" = "off"\n',
              tiny_particle(wall=False).to_toml())
    with pytest.raises(SceneError, match=r"\[metrics\]: case 0: no substrate body and no rigid_wall"):
        load_sweep(f)


@pytest.mark.cpu_only
def test_64_cases_in_process_and_on_two_workers_agree_and_killed_cases_are_redone(tmp_path, monkeypatch):
    f = write(tmp_path, SWEEP64)
    a, b = tmp_path / "a", tmp_path / "b"
    # 1. in-process, the sweep's own process killed (SIGKILL) in the middle of case 5
    env = dict(os.environ, **{KILL_ENV: f"5:{tmp_path / 'killed_a'}"})
    r = subprocess.run([sys.executable, "-m", "warp_impact.cli", "sweep", str(f), "--out", str(a), "--quiet"],
                       env=env, capture_output=True, text=True, timeout=300,
                       cwd=tmp_path)  # not the checkout: its warp_impact/ folder lacks the installed kernels
    assert r.returncode == -9 and (tmp_path / "killed_a").exists()
    done = sorted(p.name for p in (a / "cases").iterdir())
    ids = [c.id for c in load_sweep(f).cases]
    assert done == sorted(ids[:5])  # cases 0-4 committed whole; the killed case 5 left no folder
    assert all((a / "cases" / d / "metrics.json").is_file() for d in done)
    if (a / "results.csv").exists():  # rebuilt from committed cases only
        assert {r["id"] for r in physics_rows(a)} <= set(ids[:5])
    # 2. a rerun skips what is finished and redoes the killed case
    res = run_sweep(load_sweep(f, out=str(a)), progress=False)
    assert (res.skipped, res.ran, res.cases) == (5, 59, 64)
    assert run_sweep(load_sweep(f, out=str(a)), progress=False).ran == 0
    # 3. a 2-worker LocalCluster on loopback; a worker dies mid-case 37 and the case is run again elsewhere
    monkeypatch.setenv(KILL_ENV, f"37:{tmp_path / 'killed_b'}")
    res = run_sweep(load_sweep(f, out=str(b)), workers=2, progress=False)
    assert (tmp_path / "killed_b").exists() and res.ran == 64
    ra, rb = physics_rows(a), physics_rows(b)
    assert len(ra) == 64 and ra == rb  # identical, digit for digit
    assert len({r["worker"] for r in csv.DictReader(open(b / "results.csv"))}) >= 2
    assert {r["status"] for r in ra} == {"completed"}
    # rows are physical: the particle heats and flattens; a resting rigid wall does no work (it only takes energy)
    # physics: a resting wall only takes energy, so the error is <= 0 but for round-off (1e-9)
    assert np.all(np.array([float(r["energy_error"]) for r in ra]) < 1e-9)
    t0 = np.array([float(r["body.p.temperature"]) for r in ra])
    assert np.all(np.array([float(r["peak_temperature_particle"]) for r in ra]) > t0)
    assert np.all(np.array([float(r["flattening_ratio"]) for r in ra]) > 1.0)
    assert np.all(np.isnan([float(r["crater_depth"]) for r in ra]))  # no substrate
    # the HDF5 file holds the same table and each case's history
    with h5py.File(b / "results.h5") as h:
        assert list(h["cases/id"].asstr()[:]) == [r["id"] for r in rb]
        np.testing.assert_array_equal(h["cases/flattening_ratio"][:], [float(r["flattening_ratio"]) for r in rb])
        hist = h["history"][rb[0]["id"]]
        assert list(hist.attrs["columns"])[0] == "time" and hist.shape[0] == 5
    summary = json.loads((b / "cases" / rb[3]["id"] / "summary.json").read_text())
    assert summary["bodies"]["p"]["peak_temperature"] == float(rb[3]["peak_temperature_particle"])
    # 4. an existing cluster (--scheduler): 4 of the cases, as another sweep file; same ids, same rows
    from distributed import LocalCluster

    monkeypatch.delenv(KILL_ENV)
    four = SWEEP64.replace('"body.p.temperature" = [300.0, 400.0, 500.0, 600.0]', '"body.p.temperature" = [500.0]')
    four = four.replace("[0.125e-6, 0.1875e-6, 0.25e-6, 0.3125e-6]", "[0.125e-6]").replace(
        "[1.0e-6, 1.5e-6, 2.0e-6, 2.5e-6]", "[1.0e-6]")
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        assert main(["sweep", str(write(tmp_path, four)), "--out", str(tmp_path / "c"),
                     "--scheduler", cluster.scheduler_address, "--quiet"]) == 0
    rc = physics_rows(tmp_path / "c")
    by_id = {r["id"]: r for r in ra}
    assert len(rc) == 4 and all({k: v for k, v in r.items() if k != "index"} ==
                                {k: v for k, v in by_id[r["id"]].items() if k != "index"} for r in rc)


def test_the_example_sweeps_are_valid():
    root = Path(__file__).resolve().parents[1] / "scenarios"
    sw = load_sweep(root / "sweep_example.toml")
    assert len(sw.cases) == 12 and sw.particle == "p" and sw.substrate is None
    assert sw.cases[-1].params["body.p.velocity"] == [-400.0, 0.0]
    sw = load_sweep(root / "sweep_substrate.toml")
    assert len(sw.cases) == 4 and (sw.particle, sw.substrate) == ("p", "s")
    sw = load_sweep(root / "sweep_oblique.toml")  # 0-60 degrees: the tangential speed 500 sin(theta)
    speeds = [c.scene.bodies[0].velocity for c in sw.cases]
    assert len(sw.cases) == 5 and sw.normal == [0.0, 1.0, 0.0]
    assert all(abs(math.hypot(*v) - 500.0) < 1e-3 for v in speeds)  # the scene's 500 m/s (4 decimals given)
    assert [round(math.degrees(math.atan2(v[0], -v[1]))) for v in speeds] == [0, 15, 30, 45, 60]


def test_workers_and_scheduler_exclude_each_other(tmp_path):
    f = write(tmp_path, '[sweep]\nbase = "base.toml"\n')
    with pytest.raises(SystemExit) as e:
        main(["sweep", str(f), "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"])
    assert e.value.code == 2
    assert main(["sweep", str(f), "--workers", "0"]) == 2


def tiny3d(planes=(), velocity=(-200.0, 0.0, 0.0), center=(1e-6, 0.0, 0.0)):
    """A 3D copper sphere (8 across, thermal off) onto a rigid wall x = 0, with symmetry planes through the
    origin of the given normals."""
    s = wi.Scene("tiny3d", geometry="3d", end_time=1e-9, precision="float64", device="cpu")
    s.material(library="copper_ofhc")
    s.body("p", material="copper_ofhc", method="sph", shape={"type": "sphere", "center": list(center), "radius": 1e-6},
           spacing=0.25e-6, velocity=list(velocity))
    s.boundary("rigid_wall", point=[0.0, 0.0, 0.0], normal=[1.0, 0.0, 0.0])
    for q in planes:
        s.boundary("symmetry", point=[0.0, 0.0, 0.0], normal=list(q))
    return s


QUARTER = ([0.0, 1.0, 0.0], [0.0, 0.0, 1.0])


def test_a_3d_sweep_runs_with_the_3d_metrics(tmp_path):
    """A 3D quarter model sweeps (metrics.py in 3D: in and across the plane of incidence, the full body's
    figures): its row is the metrics of the same run outside the sweep."""
    from test_metrics import run_with_metrics

    base = tiny3d(QUARTER)
    f = write(tmp_path, '[sweep]\nbase = "base.toml"\n[metrics]\nparticle = "p"\n', base.to_toml())
    res = run_sweep(load_sweep(f, out=str(tmp_path / "out")), progress=False)
    (r,) = res.rows
    _, m = run_with_metrics(load_sweep(f).cases[0].scene, tmp_path / "alone", "cpu", "p")
    assert r["status"] == "completed" and r["particles"] == 70  # a quarter of the 280
    for k, v in m.items():
        if k != "wall_time_s":
            assert r[k] == pytest.approx(v, rel=1e-12, nan_ok=True), k  # the same run (round-off of nothing)
    assert r["flattening_ratio"] > 1.0 and r["flattening_ratio_across"] > 1.0 and r["temperature_p99_particle"] == 293.0


@pytest.mark.parametrize("planes, velocity, center, why", [
    ((QUARTER[0],), (-200.0, 50.0, 0.0), (1e-6, 0.0, 0.0), "approach velocity"),  # the half of no oblique impact
    (([0.0, 1.0, 0.0],), (-200.0, 0.0, 0.0), (1e-6, 2e-6, 0.0), "does not cut or touch the particle"),
])
def test_3d_sweeps_refuse_symmetry_planes_that_mirror_no_particle(tmp_path, planes, velocity, center, why):
    """The metrics report the full body of a half or quarter particle: a plane must cut (or touch) the
    particle and hold the impact normal and the approach velocity; else the sweep stops at load, naming it."""
    f = write(tmp_path, '[sweep]\nbase = "base.toml"\n', tiny3d(planes, velocity, center).to_toml())
    with pytest.raises(SceneError, match=r"\[metrics\]: case 0: symmetry plane .*" + why):
        load_sweep(f)
    f = write(tmp_path, '[sweep]\nbase = "base.toml"\n[metrics]\nnormal = [0.0, 1.0, 0.0]\n', tiny3d(QUARTER).to_toml())
    with pytest.raises(SceneError, match="is not along the impact normal"):  # [metrics] normal across the plane y = 0
        load_sweep(f)
    f = write(tmp_path, '[sweep]\nbase = "base.toml"\n[metrics]\nnormal = [0.0, 0.0]\n', tiny3d().to_toml())
    with pytest.raises(SceneError, match=r'\[metrics\]: key "normal": expected a nonzero vector'):
        load_sweep(f)
    f = write(tmp_path, '[sweep]\nbase = "base.toml"\n[metrics]\nnormal = [0.0, 1.0]\n', tiny3d().to_toml())
    with pytest.raises(SceneError, match="the scene's dimension"):
        load_sweep(f)


def test_an_oblique_half_model_on_a_substrate_loads_with_its_normal(tmp_path):
    """scenarios/oblique_cu.toml (a half model cut by its plane of incidence z = 0) sweeps with [metrics] normal
    (the substrate's, y): t along the particle's tangential approach (x), b across the plane of incidence."""
    from pathlib import Path

    from warp_impact.metrics import directions, impact_normal

    base = Path(__file__).resolve().parents[1] / "scenarios" / "oblique_cu.toml"
    f = write(tmp_path, f'[sweep]\nbase = "{base}"\n[metrics]\nparticle = "p"\nsubstrate = "s"\n'
                        'normal = [0.0, 1.0, 0.0]\n')
    sw = load_sweep(f)
    sc = sw.cases[0].scene
    n = impact_normal(sc, "p", "s", sw.normal)
    t, b = directions(sc, "p", "s", n)
    assert n.tolist() == [0.0, 1.0, 0.0] and t.tolist() == [1.0, 0.0, 0.0] and b.tolist() == [0.0, 0.0, -1.0]
    f2 = write(tmp_path, f'[sweep]\nbase = "{base}"\n[metrics]\nparticle = "p"\nsubstrate = "s"\n')
    assert load_sweep(f2).cases[0].id != sw.cases[0].id  # the normal is part of a case's id
