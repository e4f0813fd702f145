"""A coating from a stream of particles in 3D ([[stream]] with [scene] geometry = "3d", warp_impact/buildup.py):
spheres drawn in x and z landing on an SPH substrate through the penalty springs; the balances with inserted
particles, a particle not yet in costs nothing (bit for bit), the pairs that can meet with 3-vectors, the voxel
porosity of a known arrangement, the refusals. Small scenes (3 particles 6 across, float64, CPU)."""

import copy
import dataclasses

import numpy as np
import pytest

from test_buildup import _same, _states
from warp_impact import buildup
from warp_impact.scene import SceneError, parse_scene_dict
from warp_impact.solver import Solver

INTERVAL = 6e-9
CU = {"library": "copper_ofhc", "thermal": {"specific_heat": 383.0, "conductivity": 0.0, "taylor_quinney": 0.9}}

# copper spheres (6 um, 1 um spacing: 6 across) on a free copper substrate (SPH, 16 x 4 x 16 um), 3D, at ~500 m/s
BASE3 = {
    "scene": {"name": "stream3d_small", "geometry": "3d", "end_time": 4 * INTERVAL, "precision": "float64",
              "device": "cpu"},
    "physics": {"strength": True, "thermal": True},  # adiabatic heating (no conduction in 3D yet)
    "output": {"history_every": INTERVAL},
    "material": [CU],
    "body": [{"name": "substrate", "material": "copper_ofhc", "method": "sph",
              "shape": {"type": "box", "origin": [-8e-6, -4e-6, -8e-6], "size": [16e-6, 4e-6, 16e-6]},
              "spacing": 1.0e-6}],
    "stream": [{"count": 3, "material": "copper_ofhc", "spacing": 1.0e-6, "normal": "penalty",
                "diameter": {"type": "fixed", "value": 6e-6},
                "speed": {"type": "normal", "mean": 500.0, "std": 50.0, "min": 400.0, "max": 600.0},
                "x_range": [-4e-6, 4e-6], "z_range": [-4e-6, 4e-6], "seed": 3, "interval": INTERVAL,
                "gap": 0.5e-6}],
}


def scene(*sets, data=BASE3):
    return parse_scene_dict(copy.deepcopy(data), "<stream3d test>", sets)


def figures():
    """scenarios/coating_buildup.py as a module (its end probe and figures)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("coating_buildup", Path(__file__).resolve().parents[1] /
                                                  "scenarios" / "coating_buildup.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


END = {}  # the 3-particle run's end state (scenarios/coating_buildup.py: end_probe)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("stream3d")
    two = _states(tmp, "two", scene("stream.0.count=2", f"scene.end_time={2 * INTERVAL}"))
    got = {}
    s3 = buildup.run_buildup(scene(), tmp / "three", probe=figures().end_probe(END), on_stop=lambda s, t:
                             got.__setitem__(t, copy.deepcopy(s.export_state())))
    return two, (s3, got, tmp / "three")


def test_particles_are_spheres_drawn_in_x_and_z(runs):
    """Particle k is a sphere of its diameter at (x_k, y_k, z_k), x and z uniform over x_range and z_range, moving
    at -speed along y; its diameter, speed and x are those of the 2D stream of the same seed (z is drawn after)."""
    _, (s3, three, _) = runs
    st = scene().streams[0]
    d3 = buildup.draws(st)
    d2 = buildup.draws(dataclasses.replace(st, z_range=None))
    for a, b in zip(d3, d2):
        assert {k: a[k] for k in b} == b and -4e-6 <= a["z"] <= 4e-6 and "z" not in b
    assert len({d["z"] for d in d3}) == 3
    b = buildup.particle_body(st, 1, d3[1], 2e-5)
    assert b.shape.type == "sphere" and b.shape.center == (d3[1]["x"], 2e-5, d3[1]["z"])
    assert b.velocity == (0.0, -d3[1]["speed"], 0.0)
    assert three[2 * INTERVAL]["particles/x"].shape[1] == 3
    assert [p["z"] for p in s3["stream"]["particles"]] == [d["z"] for d in d3]


def test_balances_of_a_3d_stream(runs):
    """Free substrate (no walls), penalty springs only: momentum is kept to round-off (central pair forces, equal
    and opposite to the bit; measured 1.7e-17); the inserted energy is sum 1/2 m v^2 (the particles come in at
    rest internally: round-off of the float64 sums); energy_error, the springs' energy in the internal energy,
    within 3e-3 (a regression bound, 3 x the measured -1.02e-3 on this CPU; the same order as the 3D penalty
    rebound of tests/test_contact3d.py, 1.9e-4 at cfl 0.3 for an elastic steel ball at 100 m/s, an error that
    goes as dt, not dt^2: here plastic copper at 500 m/s, 3 impacts); no pair came within reach without being in
    contact; the landed particles heated (adiabatic) and deformed."""
    _, (s3, _, _) = runs
    st = s3["stream"]
    ke = sum(0.5 * s3["bodies"][p["name"]]["mass"] * p["speed"] ** 2 for p in st["particles"])
    assert abs(st["inserted_energy"] - ke) < 1e-12 * ke
    assert s3["momentum_error"] < 1e-13
    assert abs(s3["energy_error"]) < 3e-3, s3["energy_error"]
    assert all(c["normal"] == "penalty" for c in s3["contacts"])
    assert st["pairs"]["missed"] == 0
    landed = [p for p in st["particles"] if p["deposited"]]
    assert landed and all(p["peak_temperature"] > 293.0 and p["max_plastic_strain"] > 0.1 for p in landed)
    dep = st["deposit"]
    assert dep["grid"]["columns_z"] == 16 and np.asarray(dep["thickness"]).shape == (16, 16)
    assert 0.0 < dep["thickness_mean"] <= dep["thickness_max"] and 0.0 <= dep["porosity"] < 1.0
    assert "3D, no bond" in st["bonded_rule"]
    for p in st["particles"]:  # bonded in 3D: deposited and not moving away (REBOUND_FRACTION)
        assert p["bonded"] == (p["deposited"] and p["rebound_velocity"] <= buildup.REBOUND_FRACTION * p["speed"])


def test_not_yet_inserted_particle_costs_nothing_3d(runs, tmp_path):
    """The run of the first 2 particles is the stream of 3 up to the 3rd arrival, every state array bit for bit
    (tolerance none: a particle not yet in does not exist in the kernels); a stream that starts later is, up to
    its first arrival, the substrate's run alone, bit for bit, clock and step counters included: no launch for
    it and no limit on the time step."""
    (_, two), (_, three, _) = runs
    _same(two[2 * INTERVAL], three[2 * INTERVAL])
    _same(two[INTERVAL], three[INTERVAL])
    late = scene("stream.0.count=1", f"stream.0.start={INTERVAL}", f"scene.end_time={INTERVAL}")
    _, got = _states(tmp_path, "late", late)
    s = Solver(buildup.stage_scene(late, []), device="cpu")
    s.prime()
    s.advance_to(INTERVAL)
    _same(s.export_state(), got[INTERVAL], skip=("totals",))


def test_pairs_that_cannot_meet_are_dropped_in_3d(tmp_path):
    """near_pairs with 3-vectors: two particles that land 15.7 um apart (seed 7) on a wide substrate, inserted
    8 um up (so that the second one's pair with the substrate joins mid-run, a rebuild), get 2 of the 3 pairs,
    none missed, and the run equals the one with every pair bit for bit in its history and the bodies' totals
    (a penalty pair out of reach exchanges nothing)."""
    wide = copy.deepcopy(BASE3)
    wide["body"][0]["shape"] = {"type": "box", "origin": [-14e-6, -3e-6, -4e-6], "size": [28e-6, 3e-6, 8e-6]}
    wide["stream"][0].update(count=2, x_range=[-10e-6, 10e-6], z_range=[-1e-6, 1e-6], gap=8e-6, seed=7)
    sc = scene(f"scene.end_time={4 * INTERVAL}", data=wide)
    got = {}
    for name, every in (("near", False), ("all", True)):
        s = buildup.run_buildup(sc, tmp_path / name, all_pairs=every)
        got[name] = (s, (tmp_path / name / "history.csv").read_text())
    (near, h_near), (every, h_all) = got["near"], got["all"]
    pn, pa = near["stream"]["pairs"], every["stream"]["pairs"]
    assert pa["in_contact"] == pa["all"] == 3 and pn["in_contact"] == 2 and pn["missed"] == 0
    assert pn["rebuilds"] > 0
    assert h_near == h_all and near["bodies"] == every["bodies"]


def lattice3(nx, ny, nz, s, y0, hole=None, shift=(0.0, 0.0, 0.0)):
    """A cubic lattice (spacing s) of nx x ny x nz sites on y0 (the deposit) over a one-site-thick substrate
    layer below it, without the sites of hole = (slice_x, slice_y, slice_z); all shifted by `shift`."""
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    keep = np.ones(i.shape, bool) if hole is None else ~((i >= hole[0][0]) & (i < hole[0][1]) & (j >= hole[1][0])
                                                         & (j < hole[1][1]) & (k >= hole[2][0]) & (k < hole[2][1]))
    dep = np.column_stack([(i[keep] + 0.5) * s, y0 + (j[keep] + 0.5) * s, (k[keep] + 0.5) * s])
    a, b = np.meshgrid(np.arange(nx), np.arange(nz), indexing="ij")
    sub = np.column_stack([(a.ravel() + 0.5) * s, np.full(a.size, y0 - 0.5 * s), (b.ravel() + 0.5) * s])
    pts = np.vstack([dep, sub]) + np.asarray(shift)
    is_dep = np.arange(len(pts)) < len(dep)
    return pts, np.full(len(pts), 0.5 * s), is_dep


def test_voxel_porosity_of_a_lattice_with_a_void():
    """Voxels of s/2 over a cubic lattice of 12 x 8 x 10 sites with a void of 4 x 3 x 2 sites: porosity = the
    void's volume / the deposit's, 24 / 960, and thickness 8 s, exactly (COVER_3D: a lattice voxel centre is at
    most 0.43 s from its particle, a void's at least 0.83 s from the particles around it, both either side of the
    cover radius 0.8 s). The same lattice off the voxel grid (shifted by (0.3, 0.15, 0.2) s inside a wider
    coated area) reads the void's fraction to the voxel error: within the voxels of one layer over the void's
    faces (2 (4 x 3 + 3 x 2 + 4 x 2) x 4 = 208 voxels of the 7680)."""
    s, y0 = 1.0, 2.0
    hole = ((3, 7), (2, 5), (4, 6))
    pts, half, dep = lattice3(12, 8, 10, s, y0, hole)
    m = buildup.deposit_metrics(pts, half, dep, ~dep, y0, (0.0, 12 * s), 0.5 * s, (0.0, 10 * s))
    assert m["porosity"] == pytest.approx(24 / 960, abs=1e-15)  # round-off of the count
    assert m["pore_cells"] == 24 * 8 and m["envelope_cells"] == 960 * 8
    assert m["thickness_mean"] == pytest.approx(8 * s, abs=1e-12) and m["thickness_max"] == pytest.approx(8 * s)
    pts, half, dep = lattice3(12, 8, 10, s, y0)
    assert buildup.deposit_metrics(pts, half, dep, ~dep, y0, (0.0, 12 * s), 0.5 * s, (0.0, 10 * s))["porosity"] == 0.0
    # off the grid: the lattice 2 sites wider each way than the coated area, so that every column is covered
    pts, half, dep = lattice3(16, 8, 14, s, y0, ((5, 9), (2, 5), (6, 8)), shift=(-2 + 0.3, 0.15, -2 + 0.2))
    m = buildup.deposit_metrics(pts, half, dep, ~dep, y0 + 0.15, (0.0, 12 * s), 0.5 * s, (0.0, 10 * s))
    print("off the grid: porosity", m["porosity"], "pore voxels", m["pore_cells"], "of", m["envelope_cells"])
    assert abs(m["porosity"] - 24 / 960) <= 208 / 7680, m["porosity"]
    assert m["porosity"] > 0.0


def test_3d_deposit_figures(runs, tmp_path):
    """scenarios/coating_buildup.py draws a 3D deposit (a slice and the thickness map) and its energy balance."""
    _, (s3, _, out) = runs
    fig = figures()
    assert fig.figure(s3, END, tmp_path / "deposit.png").stat().st_size > 10000
    assert fig.energy_figure(s3, out / "history.csv", tmp_path / "energy.png").stat().st_size > 10000
    assert fig.numbers(s3)["porosity"] == s3["stream"]["deposit"]["porosity"]


def _without(key):
    d = copy.deepcopy(BASE3)
    del d["stream"][0][key]
    return d


def _hot_stream():  # the stream's own material conducts (the substrate's does not)
    d = copy.deepcopy(BASE3)
    d["material"].append({"library": "copper_ofhc", "name": "cu_k"})
    d["stream"][0]["material"] = "cu_k"
    return d


def _symmetric():
    d = copy.deepcopy(BASE3)
    d["boundary"] = [{"type": "symmetry", "point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]}]
    return d


def _z_in_2d():
    from test_buildup import BASE

    d = copy.deepcopy(BASE)
    d["stream"][0]["z_range"] = [-1e-6, 1e-6]
    return d


@pytest.mark.parametrize("data, sets, words", [
    (BASE3, ['stream.0.normal="kinematic"'], 'key "normal": expected "penalty" with geometry = "3d"'),
    (_without("normal"), [], 'key "normal": expected "penalty" with geometry = "3d" (the kinematic contact, the '
                             'default, and so its bond are not available with geometry = "3d" yet'),
    (BASE3, ["stream.0.bond={plastic_strain = 0.5, tensile_strength = 3e8}"], 'key "bond"'),
    (BASE3, ["stream.0.friction=0.2"], 'key "friction"'),
    (_without("z_range"), [], 'key "z_range"'),
    (_hot_stream(), [], '[[material]] "cu_k": key "thermal.conductivity": 0, or [physics] thermal = false (heat across a 3D stream'),
    (_symmetric(), [], "no symmetry plane with a stream"),
    (_z_in_2d(), [], 'key "z_range": expected no z_range outside geometry = "3d"'),
])
def test_refused_in_3d(data, sets, words):
    """What the 3D stream cannot do stops at load with a SceneError naming [[stream]] (or the material) and the
    key: the kinematic contact (the default) and so the bond and friction (not built in 3D), a missing z_range
    (a z_range in 2D), a conducting particle material (no conduction in 3D yet), a symmetry plane (the draws
    are not mirror-symmetric)."""
    with pytest.raises(SceneError) as e:
        parse_scene_dict(copy.deepcopy(data), "<stream3d test>", sets)
    assert words in str(e.value), str(e.value)
