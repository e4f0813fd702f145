"""A coating from a stream of particles ([[stream]], warp_impact/buildup.py): draws from the seed, insertion on
a schedule (a particle not yet in changes nothing, bit for bit), the energy and momentum balances with inserted
particles, the porosity count of a known arrangement, the scene's refusals; slow: a coating of 60 copper
particles in plane strain (scenarios/coating_buildup.toml)."""

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest

from warp_impact import buildup
from warp_impact.runner import run_scene, run_scenes
from warp_impact.scene import SceneError, load_scene, parse_scene_dict
from warp_impact.solver import Solver

ROOT = Path(__file__).resolve().parents[1]
INTERVAL = 3e-9

# copper particles (6-8 um, 1 um spacing) on a copper substrate (Wilkins), plane strain, at 500 m/s
BASE = {
    "scene": {"name": "stream_small", "geometry": "plane_strain", "end_time": 3 * INTERVAL, "precision": "float64",
              "device": "cpu"},
    "physics": {"strength": True, "thermal": True},
    "output": {"history_every": INTERVAL},
    "material": [{"library": "copper_ofhc"}],
    "body": [{"name": "substrate", "material": "copper_ofhc", "method": "wilkins",
              "shape": {"type": "rectangle", "origin": [-12e-6, -4e-6], "size": [24e-6, 4e-6]}, "spacing": 1.0e-6}],
    "stream": [{"count": 3, "material": "copper_ofhc", "spacing": 1.0e-6,
                "diameter": {"type": "normal", "mean": 7e-6, "std": 1e-6, "min": 6e-6, "max": 8e-6},
                "speed": {"type": "lognormal", "median": 500.0, "sigma": 0.1, "min": 400.0, "max": 600.0},
                "x_range": [-6e-6, 6e-6], "seed": 3, "interval": INTERVAL, "gap": 0.5e-6,
                "bond": {"plastic_strain": 0.1, "tensile_strength": 1e9}}],
}


def scene(*sets, data=BASE):
    return parse_scene_dict(copy.deepcopy(data), "<stream test>", sets)


def test_draws_reproducible_and_prefix():
    """The draws come from the seed: the same twice; the first 3 of a stream of 5 are the stream of 3 (each
    particle's generator is default_rng([seed, k])); another seed gives others; every draw inside its cut."""
    a, b = buildup.draws(scene().streams[0]), buildup.draws(scene().streams[0])
    assert a == b
    five = buildup.draws(scene("stream.0.count=5", "scene.end_time=12e-9").streams[0])
    assert five[:3] == a
    assert buildup.draws(scene("stream.0.seed=4").streams[0]) != a
    for d in five:
        # the stream's own [min, max] cuts (the scene above), not a tolerance
        assert 6e-6 <= d["diameter"] <= 8e-6 and 400.0 <= d["speed"] <= 600.0 and -6e-6 <= d["x"] <= 6e-6
    assert [d["time"] for d in five] == [k * INTERVAL for k in range(5)]


def _states(tmp_path, name, sc):
    """The run's state at every stop, before the particles due then are inserted: {t: export_state()}."""
    got = {}
    summary = buildup.run_buildup(sc, tmp_path / name, on_stop=lambda s, t: got.__setitem__(t, copy.deepcopy(
        s.export_state())))  # copies: on the CPU .numpy() is a view of the live array
    return summary, got


def _same(a, b, skip=("counters", "totals")):  # totals: the host's last read of the body totals
    assert a.keys() == b.keys()
    for k in a:
        if k not in skip:
            assert a[k].shape == b[k].shape and a[k].tobytes() == b[k].tobytes(), k


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("stream")
    two = _states(tmp, "two", scene("stream.0.count=2", f"scene.end_time={2 * INTERVAL}"))
    three = _states(tmp, "three", scene())
    return two, three


def test_not_yet_inserted_particle_changes_nothing(runs):
    """Insertion on schedule: the run of the first 2 particles is the stream of 3 up to the 3rd arrival, bit for
    bit (every state array at t_2, before particle 2 is inserted; tolerance none: a particle not yet in does
    not exist in the kernels); and the first particle's run up to the 2nd arrival is a plain scene of the
    substrate and that particle (stage_scene) started at t = 0 with the same stops (its insertion is the
    scene's priming step: the substrate's second dt = 0 step changes nothing). The step counters differ by
    the insertions' priming steps."""
    (s2, two), (s3, three) = runs
    t2 = 2 * INTERVAL
    _same(two[t2], three[t2])
    _same(two[INTERVAL], three[INTERVAL])
    sc = scene()
    p = s3["stream"]["particles"][0]
    d = buildup.draws(sc.streams[0])[0]
    plain = buildup.stage_scene(sc, [buildup.particle_body(sc.streams[0], 0, d, p["y"])])
    s = Solver(plain, device="cpu")
    s.prime()
    s.advance_to(INTERVAL)
    _same(s.export_state(), three[INTERVAL])


def test_insertion_on_schedule_and_time_step(runs, tmp_path):
    """Each particle exists from its arrival on (the particle count grows at each t_k). Before the first
    arrival of a stream that starts later the run is the substrate's alone, bit for bit, clock included: the
    particles not yet in set no time step and cost nothing."""
    _, (s3, three) = runs
    assert "particles/x" not in three[0.0]  # the substrate is a mesh: no particle before the first insertion
    sizes = [three[t]["particles/x"].shape[0] for t in (INTERVAL, 2 * INTERVAL)]
    assert 0 < sizes[0] < sizes[1]  # one particle in at t_1 (before p1's insertion), two at t_2
    assert s3["stream"]["inserted"] == 3 and len(s3["stream"]["particles"]) == 3
    late = scene("stream.0.count=1", f"stream.0.start={INTERVAL}", f"scene.end_time={INTERVAL}")
    _, got = _states(tmp_path, "late", late)
    s = Solver(buildup.stage_scene(late, []), device="cpu")
    s.prime()
    s.advance_to(INTERVAL)
    _same(s.export_state(), got[INTERVAL], skip=("totals",))  # counters too: no insertion before t_0


def test_energy_and_momentum_with_insertion(runs):
    """The balances count each particle from its insertion: the inserted energy is sum 1/2 m v^2 of the
    particles (they come in at rest internally, uniform velocity: to round-off of the float64 sums); the
    substrate is free (no walls): momentum_error at round-off (the contacts and ties exchange impulse pairs).
    The kinematic contact and the ties are inelastic: energy_error <= round-off, and above -10 % (regression
    bound: measured -3.8 % on the 3-particle run of this file's first draft)."""
    _, (s3, _) = runs
    st = s3["stream"]
    ke = sum(0.5 * s3["bodies"][p["name"]]["mass"] * p["speed"] ** 2 for p in st["particles"])
    assert abs(st["inserted_energy"] - ke) < 1e-12 * ke
    assert s3["momentum_error"] < 1e-12
    assert -0.10 < s3["energy_error"] <= 1e-12


def test_porosity_of_a_known_arrangement():
    """A lattice of particles (spacing s) filling W x H on y0 with a rectangular hole of a x b particles
    removed: porosity = a b / (W H) and thickness H exactly (cells of s/2: a cell centre is at most
    0.35 s from a lattice particle, and at least 0.75 s from the particles around the hole, both either side
    of the cover radius sqrt(2) s/2 = 0.71 s); the substrate below (a row of cells, its top at y0) is the
    envelope's floor; without one the floor is y0."""
    s, nx, ny, y0 = 1.0, 20, 10, 2.0
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    hole = (i >= 5) & (i < 9) & (j >= 3) & (j < 6)  # 4 x 3 particles
    keep = ~hole.ravel()
    pts = np.column_stack([(i.ravel() + 0.5) * s, y0 + (j.ravel() + 0.5) * s])[keep]
    sub = np.column_stack([(np.arange(nx) + 0.5) * s, np.full(nx, y0 - 0.5 * s)])
    allp = np.vstack([pts, sub])
    half = np.full(len(allp), 0.5 * s)
    dep = np.arange(len(allp)) < len(pts)
    m = buildup.deposit_metrics(allp, half, dep, ~dep, y0, (0.0, nx * s), 0.5 * s)
    # analytic: 12 empty cells of nx * ny; abs 1e-15 / 1e-12 m are round-off of the cell count and the heights
    assert m["porosity"] == pytest.approx(12 / (nx * ny), abs=1e-15)
    assert m["thickness_mean"] == pytest.approx(ny * s, abs=1e-12) and m["thickness_max"] == pytest.approx(ny * s)
    full = np.column_stack([(i.ravel() + 0.5) * s, y0 + (j.ravel() + 0.5) * s])
    m0 = buildup.deposit_metrics(full, np.full(len(full), 0.5 * s), np.ones(len(full), bool),
                                 np.zeros(len(full), bool), y0, (0.0, nx * s), 0.5 * s)
    assert m0["porosity"] == 0.0 and m["pore_cells"] == 48  # 12 particles x 4 cells each


@pytest.mark.parametrize("sets, words", [
    (["scene.geometry=\"axisymmetric\"", "body.substrate.shape.origin=[-12e-6, 0.0]"], "plane_strain"),
    (["stream.0.spacing=2e-6"], "smallest diameter / 4"),
    (["scene.end_time=5e-9"], "end_time at or after the last arrival"),
    (["stream.0.angle=10.0"], "0 (normal incidence"),
    (["body.substrate.name=\"p1\""], "no [[body]] has"),
    (["stream.0.material=\"steel\""], "the name of a [[material]]"),
    (["stream.0.diameter={type = \"normal\", mean = 9e-6, std = 1e-6, min = 6e-6, max = 8e-6}"], "around the mean"),
    (["scene.gravity=[0.0, -9.81]"], "gravity"),
    (["output.checkpoint_every=1e-9"], "checkpoint_every = 0"),
    (["physics.contact=\"off\""], "contact on"),
    (["stream.0.bond={temperature = 500.0, tensile_strength = 1e9}", "physics.thermal=false"], "thermal = true"),
    (['stream.0.normal="penalty"'], 'no bond and no friction with normal = "penalty"'),
])
def test_refused_with_scene_error(sets, words):
    with pytest.raises(SceneError, match=None) as e:
        scene(*sets)
    assert words in str(e.value) and "[[stream]]" in str(e.value)


def test_two_streams_and_batches_refused(tmp_path):
    d = copy.deepcopy(BASE)
    d["stream"].append(dict(d["stream"][0], name="q"))
    with pytest.raises(SceneError, match="one \\[\\[stream\\]\\] per scene"):
        scene(data=d)
    with pytest.raises(SceneError, match="runs alone"):
        run_scenes([scene(), scene()], [tmp_path / "a", tmp_path / "b"])


@pytest.mark.slow
def test_coating_of_60_particles(tmp_path):
    """scenarios/coating_buildup.toml: 60 copper particles (lognormal about 10 um, normal about 600 m/s) on a
    copper substrate (SPH, on a rigid support, held at its sides), plane strain, CPU. What it must show
    (issue 19, item 4): every particle inserted, the deposit's thickness, porosity and bonded fraction, the
    energy accounted for (printed; both figures written). Measured on the 2-core CPU (docs/coating.md): 9130
    steps, momentum_error 2.3e-16, porosity 0.0200, thickness mean 30.1 um, max 38.2 um, bonded 0.517,
    deposited 1.0; the ledger ([output] dissipation): 3.044 J/m dissipated by the contact passes and their ties,
    0.0047 J/m by the walls, of 9.163 J/m brought in (0.333), energy_error with them counted -0.0187 (-0.351
    without). Bounds: momentum at round-off (the contacts and ties exchange impulse pairs, the walls' impulse is
    counted); |energy_error| < 0.05 (the ledger's O(dt) residual: -0.0036 on 6 particles at cfl 0.3, -0.0011 at
    0.1; a regression bound around the measured -0.0187); the dissipated share in (0.25, 0.45) (regression
    bound around 0.333: the kinematic contact's loss at 4 particles across the smallest radius); no contact pair
    missed, fewer pairs than all; porosity < 0.1, thickness > one mean diameter, bonded fraction > 0.4,
    deposited fraction > 0.9 (regression bounds around the measured values)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("coating_buildup", ROOT / "scenarios" / "coating_buildup.py")
    fig = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fig)
    sc = load_scene(ROOT / "scenarios" / "coating_buildup.toml", ['scene.device="cpu"'])
    end = {}
    s = run_scene(sc, tmp_path / "out", progress=False, probe=fig.end_probe(end))
    st = s["stream"]
    dep = st["deposit"]
    print(json.dumps(fig.numbers(s)))
    assert s["status"] == "completed" and st["inserted"] == st["count"] >= 50
    assert s["momentum_error"] < 1e-12
    assert abs(s["energy_error"]) < 0.05
    assert 0.25 < s["dissipation"]["total"] / st["inserted_energy"] < 0.45
    assert st["pairs"]["missed"] == 0 and st["pairs"]["in_contact"] < st["pairs"]["all"]
    assert 0.0 <= dep["porosity"] < 0.1
    assert dep["thickness_mean"] > np.mean([p["diameter"] for p in st["particles"]])
    assert st["bonded_fraction"] > 0.4 and st["deposited_fraction"] > 0.9
    png = fig.figure(s, end, tmp_path / "deposit.png")
    assert png.stat().st_size > 10000
    png = fig.energy_figure(s, tmp_path / "out" / "history.csv", tmp_path / "energy.png")
    assert png.stat().st_size > 10000


def test_api_stream_entry():
    """warp_impact.Scene.stream adds a [[stream]] table (the API's entries are the scene file's)."""
    import warp_impact as wi

    d = copy.deepcopy(BASE)
    st = d.pop("stream")[0]
    s = wi.Scene.from_dict(d).stream(st.pop("count"), **st)
    assert s.resolved().streams == scene().streams


def test_pairs_that_cannot_meet_are_dropped_with_identical_results(tmp_path):
    """Contact pairs are generated only for bodies that can meet before the next stop (buildup.near_pairs: their
    boxes closer than the distance they can travel plus the contact's reach), the Solver rebuilt (a restart)
    when new ones can: on a wide substrate with particles far apart some pairs are never generated, none came
    within reach without being in contact ("missed"), and the run is the one with every pair bit for bit
    (tolerance: none; a pair whose bodies are out of the contact search's reach finds no feature and exchanges
    nothing, and the check every PAIR_STEPS steps reads the state: export_state / import_state mid-leapfrog go
    on bit for bit): every state array at every stop, the history and the bodies' totals."""
    wide = copy.deepcopy(BASE)
    wide["body"][0].update(method="sph", shape={"type": "rectangle", "origin": [-30e-6, -4e-6], "size": [60e-6, 4e-6]})
    wide["stream"][0].update(count=4, x_range=[-24e-6, 24e-6], gap=10e-6)  # 20 ns to fall: pairs join mid-run
    sc = scene(f"scene.end_time={8 * INTERVAL}", data=wide)
    got = {}
    for name, every in (("near", False), ("all", True)):
        states = {}
        s = buildup.run_buildup(sc, tmp_path / name, all_pairs=every, on_stop=lambda sv, t: states.__setitem__(
            t, copy.deepcopy(sv.export_state())))
        got[name] = (s, states, (tmp_path / name / "history.csv").read_text())
    (near, st_near, h_near), (every, st_all, h_all) = got["near"], got["all"]
    pn, pa = near["stream"]["pairs"], every["stream"]["pairs"]
    assert pa["in_contact"] == pa["all"] == 10 and pn["in_contact"] < pn["all"] and pn["missed"] == 0
    assert h_near == h_all and near["bodies"] == every["bodies"] and near["energy_error"] == every["energy_error"]
    assert st_near.keys() == st_all.keys()
    assert pn["rebuilds"] > 0  # pairs joined mid-run (the particles fall 10 um: none is near at its insertion)
    for t in st_all:
        a, b = st_near[t], st_all[t]
        # counters, contact/x3: the held zero steps at a stop (their number depends on where a chunk of steps
        # ends: the pairs are checked every PAIR_STEPS) count and re-gather the contact points' positions at
        # the stop, which the next step gathers anew; everything else bit for bit
        skip = {"totals", "counters", "contact/x3"}
        if "contact/h_a" not in a:  # no pair in contact yet: no contact stage work, nothing found in the other
            skip.add("contact/active")
            for k in set(b) - set(a):
                assert np.all(b[k] == (-1 if k in ("contact/h_a", "contact/h_a2") else 0)), (t, k)
        assert set(a) <= set(b)
        for k in set(a) - skip:
            assert a[k].shape == b[k].shape and a[k].tobytes() == b[k].tobytes(), (t, k)


def test_penalty_stream_is_conservative(tmp_path):
    """[[stream]] normal = "penalty": the particles meet the substrate and each other through the conservative
    springs (no kinematic pass: the ledger's contact share is exactly 0), so with an SPH substrate on a wall
    the only named loss is the wall's and energy_error, the ledger counted, is the leapfrog's residual.
    Measured (CPU): energy_error +5.6e-5 (the walls 1.4e-4 J/m); bound 1e-3, a regression bound around it."""
    d = copy.deepcopy(BASE)
    d["body"][0]["method"] = "sph"
    d["boundary"] = [{"type": "rigid_wall", "point": [0.0, -4e-6], "normal": [0.0, 1.0]}]
    d["stream"][0].pop("bond")
    s = buildup.run_buildup(scene('stream.0.normal="penalty"', "output.dissipation=true", data=d), tmp_path / "pen")
    assert all(c["normal"] == "penalty" for c in s["contacts"])
    assert s["dissipation"]["contact"] == 0.0 and s["dissipation"]["walls"] >= 0.0
    assert abs(s["energy_error"]) < 1e-3


def test_frames_during_build_up(tmp_path):
    """A frame at every output stop from the first SPH body on, each with the particles in at that time (the
    count grows by each inserted particle's: FrameWriter varying_particles), the mesh substrate in every one."""
    import h5py

    s = buildup.run_buildup(scene(f"output.every={INTERVAL}"), tmp_path / "f")
    with h5py.File(tmp_path / "f" / "frames.vtkhdf", "r") as f:
        g = f["VTKHDF/particles"]
        n = g["NumberOfPoints"][()].tolist()
        times = g["Steps/Values"][()].tolist()
        assert int(f["VTKHDF/mesh/Steps"].attrs["NSteps"]) == len(times)
    # the substrate is a mesh: no particle at t = 0 (the first particle comes in then: it is in the first frame)
    assert times == pytest.approx([0.0, INTERVAL, 2 * INTERVAL, 3 * INTERVAL], abs=1e-18)
    assert n[0] < n[1] < n[2] == n[3] == s["counts"]["particles"]  # particles 0, 1, 2 arrive at 0, 1, 2 intervals
