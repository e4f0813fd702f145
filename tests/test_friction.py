"""Rigid-wall Coulomb friction (kernels/clock.py: coulomb, rigid_walls) and [scene] gravity, both methods.

Friction is kinematic: a wall that removes a point's approach velocity dv_n this step also brakes its
tangential velocity by mu dv_n (stopped where that would reverse it), and the drift of the step is redone
with the braked velocity. A block pressed on the wall by a constant a_n then slows down by mu a_n and
stops after v0^2 / (2 mu a_n) (issue 14: within 2 %). The friction impulse is part of the wall impulse
(momentum balance), its work goes into the internal energy of the point that slid (heat when thermal).
"""

import hashlib

import numpy as np
import pytest

import warp_impact as wi
from sph_scenes import STEEL, rect
from test_batched import physics
from warp_impact.batch import check
from warp_impact.runner import run_scene, run_scenes
from warp_impact.scene import SceneError

MU, A_N, V0 = 0.3, 1.0e4, 1.0  # stop time V0 / (MU A_N) = 0.33 ms; distance 0.167 mm
LX, LY, SPACING = 10e-3, 5e-3, 1e-3
DISTANCE = V0 ** 2 / (2 * MU * A_N)


def sliding_block(method, device, mu=MU, thermal=False, end_time=None, precision="float64"):
    """An elastic steel block (10 x 5 spacings) resting on the wall y = 0, gravity A_N towards it, sliding
    along x at V0, for 1.3 times the analytic stop time (of mu or MU, the larger)."""
    s = wi.Scene("slide", geometry="plane_strain", precision=precision, device=device, cfl=0.3,
                 end_time=end_time or 1.3 * V0 / (max(mu, MU) * A_N), gravity=[0.0, -A_N])
    s.physics(strength=True, contact="auto", thermal=thermal)
    s.output(dir="out/test")
    thermal_props = {"thermal": {"specific_heat": 460.0, "conductivity": 0.0}} if thermal else {}
    s.material("steel", **STEEL, strength={"type": "elastic"}, **thermal_props)
    s.body("block", material="steel", method=method, shape=rect(0.0, 0.0, LX, LY), spacing=SPACING,
           velocity=[V0, 0.0])
    s.boundary("rigid_wall", point=[0.0, 0.0], normal=[0.0, 1.0], friction=mu)
    return s


@pytest.mark.parametrize("method", ["sph", "wilkins"])
def test_a_block_sliding_on_a_frictional_wall_stops_at_the_analytic_distance(method, device):
    """The issue's criterion: the stop distance within 2 % of v0^2 / (2 mu a_n). No settling is needed: the
    block starts on the wall, and the normal momentum of its elastic settling (about M a_n 2 H / c, a round trip
    of the compression wave) is 0.2 % of the normal impulse M a_n T that stops it. The momentum balance holds
    to round-off only with the tangential (friction) impulse in the wall impulse (without it: an error of 1)."""
    s = wi.run(sliding_block(method, device)).summary
    b = s["bodies"]["block"]
    moved = b["centre_of_mass"][0] - LX / 2
    assert abs(moved - DISTANCE) < 0.02 * DISTANCE, (moved, DISTANCE)  # the criterion (2 %, docstring)
    assert abs(b["momentum"][0] / b["mass"]) < 1e-3 * V0  # stopped (what is left: elastic ringing, a bound)
    assert s["momentum_error"] < 1e-12  # round-off of float64 sums (gravity's impulse M g t included)
    assert b["wall_impulse"][0] < -0.999 * b["mass"] * V0  # the wall's tangential impulse took it (as stopped)


@pytest.mark.parametrize("method", ["sph", "wilkins"])
def test_friction_work_heats_the_sliding_block(method, device):
    """With [physics] thermal the friction's work heats the elements that slid: the block's heat m c_p (T - T0)
    is the kinetic energy it lost, and the energy balance (internal energy in, gravity's work counted) closes
    within test_heating's tolerance (1 %)."""
    s = wi.run(sliding_block(method, device, thermal=True)).summary
    b = s["bodies"]["block"]
    ke0 = 0.5 * b["mass"] * V0 ** 2
    assert abs(s["energy_error"]) < 0.01, s["energy_error"]  # regression bound (measured <= 1.2e-3: docs/methods.md)
    assert abs(b["heat"] - ke0) < 0.02 * ke0, (b["heat"], ke0)  # 2 %: the elastic and viscous shares, a bound
    assert b["max_temperature"] > 293.0


def taylor(method, mu, end_time=20e-6, spacing=0.635e-3):
    """scenarios/taylor_steel.toml (axisymmetric, 252 m/s) at 6 particles / cells across the radius."""
    return wi.Scene.from_toml("scenarios/taylor_steel.toml").set(
        f'body.bar.method="{method}"', f"body.bar.spacing={spacing}", f"scene.end_time={end_time}",
        "output.every=0", f"boundary.0.friction={mu}")


def impact_face(result, spacing=0.635e-3):
    """The radius of the bar's face on the wall x = 0: the largest y of the points on it (particles at half a
    spacing, nodes at 0: the wall puts them there exactly)."""
    b = result.bodies["bar"]
    on_wall = 0.5 * spacing * (1 + 1e-9) if b.method == "sph" else 1e-12
    return b.positions[b.positions[:, 0] <= on_wall, 1].max()


@pytest.mark.parametrize("method", ["sph", "wilkins"])
def test_friction_narrows_the_foot_of_the_taylor_bar(method, device):
    """Friction on the wall holds the impact face back from spreading: with mu = 0.3 the face is narrower than
    without (by more than a quarter element: a floor above resolution; measured at 20 us: SPH 4.18 vs 5.16 mm,
    Wilkins 4.80 vs 5.30 mm). The axial momentum balance holds to round-off with friction too."""
    runs = {mu: wi.run(taylor(method, mu), device=device) for mu in (0.0, 0.3)}
    free, held = (impact_face(runs[mu]) for mu in (0.0, 0.3))
    assert held < free - 0.25 * 0.635e-3, (held, free)
    assert runs[0.3].summary["momentum_error"] < 1e-12  # round-off (float64; the wall impulse is counted)


# sha256 of the final positions and velocities of taylor(method, 0.0, 3e-6) on the CPU in float64, from the
# code before wall friction and gravity existed (commit ac5ef6d): frictionless walls and zero gravity must
# add exactly nothing (a regression value, exact on the CPU). The Wilkins value is the same run after the bulk q took
# the cell's thickness as its length (2026-12-18, docs/notes/2026-12-18-crater-lip.md; before: 31fa7c5a...371e732).
BEFORE = {"sph": "b0dd1aaee7d2c26bc05c99bca5f5041e70da001aeb1f3d39c95ed90044d03b94",
          "wilkins": "1add3e12a41708119d21dc2c35b14b3ba0febb6d5db5dbbb05a9768a676fd9cc"}


def state_hash(result):
    b = result.bodies["bar"]
    return hashlib.sha256(np.ascontiguousarray(b.positions).tobytes()
                          + np.ascontiguousarray(b.velocity).tobytes()).hexdigest()


@pytest.mark.cpu_only
@pytest.mark.parametrize("method", ["sph", "wilkins"])
def test_frictionless_walls_and_no_gravity_change_nothing(method):
    """mu = 0 and gravity = [0, 0] give today's results bit for bit; so does a frictional wall that nothing
    touches (the friction code runs, and brakes no one)."""
    assert state_hash(wi.run(taylor(method, 0.0, 3e-6), device="cpu")) == BEFORE[method]
    far = taylor(method, 0.0, 3e-6).boundary("rigid_wall", point=[0.0, 1.0], normal=[0.0, -1.0], friction=0.5)
    assert state_hash(wi.run(far, device="cpu")) == BEFORE[method]


@pytest.mark.parametrize("method", ["sph", "wilkins"])
def test_a_body_falls_freely_under_gravity(method, device):
    """Without walls a body under gravity g falls as x0 + g t^2 / 2 (the leapfrog is exact for a constant
    acceleration: round-off), its momentum grows by M g t and its kinetic energy by gravity's work, which the
    energy balance counts (the elastic block stays unstrained: energy_error at round-off)."""
    g, t = np.array([3.0e4, -2.0e4]), 20e-6
    s = wi.Scene("fall", geometry="plane_strain", precision="float64", device=device, end_time=t,
                 gravity=g.tolist())
    s.physics(contact="off")
    s.material("steel", **STEEL, strength={"type": "elastic"})
    s.body("block", material="steel", method=method, shape=rect(0.0, 0.0, 2e-3, 1e-3), spacing=0.5e-3,
           velocity=[10.0, 0.0])
    r = wi.run(s).summary
    b = r["bodies"]["block"]
    # round-off: the leapfrog is exact for a constant acceleration (docstring)
    np.testing.assert_allclose(b["centre_of_mass"], [1e-3 + 10.0 * t + 0.5 * g[0] * t * t, 0.5e-3 + 0.5 * g[1] * t * t],
                               rtol=1e-12)
    np.testing.assert_allclose(b["momentum"], b["mass"] * (np.array([10.0, 0.0]) + g * t), rtol=1e-12)  # round-off
    assert r["momentum_error"] < 1e-12 and abs(r["energy_error"]) < 1e-9  # round-off (float64)
    assert r["gravity_work"] > 0


@pytest.mark.cpu_only
def test_a_batch_keeps_each_scenes_wall_friction(tmp_path):
    """Batched scenes (warp_impact/batch.py) keep their own walls' friction coefficients (stored scene after
    scene, as the walls): each case gives its one-by-one run bit for bit (CPU), summary and checkpoint, the
    frictionless one included (its own run has no coefficient array)."""
    from test_driver import same_h5
    from warp_impact import checkpoint

    mus = [0.6, 0.0, 0.3]
    cases = [sliding_block("sph", "cpu", mu=mu, end_time=0.1e-3).output(checkpoint_every=0.05e-3).resolved()
             for mu in mus]
    alone = [run_scene(sc, tmp_path / f"a{k}", progress=False) for k, sc in enumerate(cases)]
    together = run_scenes(cases, [tmp_path / f"b{k}" for k in range(len(cases))])
    for k, (a, b) in enumerate(zip(alone, together)):
        assert physics(a) == physics(b)
        same_h5(tmp_path / f"a{k}" / checkpoint.NAME, tmp_path / f"b{k}" / checkpoint.NAME)
    moved = [a["bodies"]["block"]["centre_of_mass"][0] for a in alone]
    assert moved[0] < moved[2] < moved[1]  # more friction, less sliding: the cases did differ
    other = sliding_block("sph", "cpu").scene(gravity=[0.0, -2 * A_N]).resolved()
    with pytest.raises(SceneError, match="differ in structure"):  # one gravity per batch (the merged scene's)
        check([cases[0], other])


@pytest.mark.parametrize("method", ["sph", "wilkins"])
def test_friction_is_no_stage_of_its_own_and_allocates_nothing_when_off(method, device):
    """Frictionless walls have no coefficient array (the friction code is skipped) and no corner heat array;
    a frictional wall adds those arrays and not one launch: the step launches the same kernels."""
    from test_stages import launched
    from warp_impact.solver import Solver

    solvers = {mu: Solver(sliding_block(method, device, mu=mu).resolved(), device=device) for mu in (0.0, 0.3)}
    off, on = (solvers[mu].p if method == "sph" else solvers[mu].mesh for mu in (0.0, 0.3))
    assert off.wall_mu.shape[0] == 0 and on.wall_mu.numpy().tolist() == [0.3]
    if method == "wilkins":
        assert off.corner_friction.shape[0] == 0 and on.corner_friction.shape[0] == len(on.connectivity[1])
    assert launched(solvers[0.0]) == launched(solvers[0.3])
