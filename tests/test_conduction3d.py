"""Heat conduction of SPH bodies in 3D ([scene] geometry = "3d"; kernels/thermal.py build_thermal(dim=3)): the
decay of a cosine temperature mode along a bar against exp(-alpha k^2 t) at two spacings, energy to round-off
in an insulated block, and the operator's rate matrix (conservation, dissipation, the explicit limit)."""

import numpy as np
import warp as wp

from test_sph3d import box3
from warp_impact.solver import Solver

K, RHO, CP = 50.0, 7800.0, 477.0  # W/(m K), kg/m^3, J/(kg K) (box3's steel density)
ALPHA = K / (RHO * CP)
THERMAL = ["physics.thermal=true", f"material.steel.thermal={{specific_heat={CP}, conductivity={K}}}"]
# a soft elastic body (c = 100 m/s): the mechanical step is then ~ the conduction's, so that a micron bar's
# cooling takes some hundreds of steps; at rest and with a linear EOS nothing moves (pure conduction)
SOFT = ['material.steel.eos={type="linear", bulk_modulus=7.8e7}', "material.steel.shear_modulus=4.7e7"]


def cosine_bar(nx, device, decay=0.2, length=20e-6):
    """A bar of nx x 4 x 4 particles (free, adiabatic surfaces), T = 300 + 100 cos(k x), k = pi / L (the slowest
    mode with zero flux at both ends), run until alpha k^2 t = decay. Returns (the measured decay rate over
    alpha k^2, (k dx)^2, the relative change of sum m cp T, sum m e over sum m cp |dT|, the largest speed)."""
    dx = length / nx
    k = np.pi / length
    t_end = decay / (ALPHA * k * k)
    s = Solver(box3(lx=length, ly=4 * dx, lz=4 * dx, spacing=dx, end_time=t_end, overrides=THERMAL + SOFT), device)
    x = s.p.x.numpy()
    c = np.cos(k * x[:, 0])
    t0 = 300.0 + 100.0 * c
    s.p.temp.assign(t0)
    wp.copy(s.p.peak_t, s.p.temp)
    m = s.p.mass.numpy()

    def amplitude(t):
        return np.sum(m * (t - np.sum(m * t) / m.sum()) * c) / np.sum(m * c * c)

    s.prime()
    s.advance_to(t_end)
    t = s.p.temp.numpy()
    rate = -np.log(amplitude(t) / amplitude(t0)) / (ALPHA * k * k * t_end)
    heat = np.sum(m * CP * np.abs(t - t0))
    return (rate, (k * dx) ** 2, np.sum(m * CP * t) / np.sum(m * CP * t0) - 1.0,
            np.sum(m * s.p.energy.numpy()) / heat, np.abs(s.p.v.numpy()).max())


def test_a_cosine_mode_decays_at_alpha_k2_and_converges_with_the_spacing(device):
    """T = T0 + A cos(pi x / L) on an insulated bar decays as exp(-alpha k^2 t), alpha = k / (rho c). The
    corrected-SPH operator is consistent (exact for fields up to linear, and for quadratic ones away from free
    surfaces: its error on a resolved mode is O((k dx)^2)), so the decay rate's error must lie below (k dx)^2
    (a unit constant; (k dx)^2 = 2.5 % and 0.62 %) and fall when the spacing halves. Measured on this CPU: the rate
    0.99852 of alpha k^2 at 20 particles along the bar, 0.99944 at 40 (errors -0.148 %, -0.056 %: a ratio of 2.6;
    the forward-Euler substeps add about +lambda dt / 2 = +0.04 %, +0.02 %). Energy: sum m cp T is kept
    to round-off (each pair's weight enters once with + and once with -), and the conducted heat is the
    internal energy's (sum m e = 0 to round-off)."""
    errors = []
    for nx in (20, 40):
        rate, kdx2, energy, e_sum, vmax = cosine_bar(nx, device)
        assert vmax == 0.0  # nothing but conduction
        assert abs(rate - 1.0) < kdx2, (nx, rate, kdx2)
        assert abs(energy) < 1e-14 and abs(e_sum) < 1e-12, (energy, e_sum)  # float64 round-off
        errors.append(abs(rate - 1.0))
    assert errors[1] < 0.5 * errors[0], errors  # convergent (at least first order in the spacing)


def test_the_3d_rate_matrix_conserves_dissipates_and_sets_the_explicit_limit(device):
    """On a 6^3 lattice block with free surfaces: zero column sums (conservation) and row sums (constants
    kept) to round-off, a negative semi-definite symmetric part (dissipation), real eigenvalues, and the
    largest |lambda| h^2 / alpha (measured 6.66; 2D: 6.3) within the explicit limit the substeps use:
    SPH_STABILITY = 0.15 h^2 / alpha < 2 / |lambda|."""
    from warp_impact.kernels import thermal as kt

    s = Solver(box3(overrides=THERMAL), device)
    s.prime()
    a = s.conduction.rate_matrix()
    scale = np.abs(a).max()
    assert np.abs(a.sum(axis=0)).max() < 1e-13 * scale and np.abs(a.sum(axis=1)).max() < 1e-13 * scale
    assert np.linalg.eigvalsh(0.5 * (a + a.T)).max() < 1e-13 * scale
    lam = np.linalg.eigvals(a / (s.p.mass.numpy() * CP)[:, None])
    h = float(s.p.h.numpy()[0])
    assert np.abs(lam.imag).max() < 1e-9 * np.abs(lam).max()  # real up to the eigen-solver's round-off
    # the explicit step's stability: |lambda| dt < 2 with dt = SPH_STABILITY h^2 / alpha (physics of the scheme)
    assert kt.SPH_STABILITY * np.abs(lam).max() * h * h / ALPHA < 2.0


INITIAL = '\n[[initial]]\nbody = "block"\ntemperature = {t}\nregion = {region}\n'


def test_initial_regions_in_3d_set_the_temperatures_inside(device):
    """[[initial]] boxes, spheres and cylinders of a 3D scene: the particles inside start at the region's
    temperature (a later entry wins), the others at the body's; their peak temperatures follow. A 2D region
    in 3D (or a solid in 2D) is refused naming region.type, and a region holding no particle names its entry."""
    import pytest

    from sph_scenes import block_scene
    from warp_impact.scene import SceneError

    sphere = '{ type = "sphere", center = [0.75e-3, 0.75e-3, 0.75e-3], radius = 0.5e-3 }'
    box = '{ type = "box", origin = [0.0, 0.0, 0.0], size = [0.5e-3, 1.5e-3, 1.5e-3] }'
    cyl = '{ type = "cylinder", base = [0.0, 1.25e-3, 1.25e-3], axis = [1.0, 0.0, 0.0], radius = 0.2e-3, length = 1.5e-3 }'
    extra = INITIAL.format(t=900.0, region=sphere) + INITIAL.format(t=600.0, region=box) + \
        INITIAL.format(t=700.0, region=cyl)
    s = Solver(box3(overrides=THERMAL, extra=extra), device)
    x = s.p.x.numpy()
    want = np.full(len(x), 293.0)
    want[np.sum((x - 0.75e-3) ** 2, axis=1) <= 0.5e-3 ** 2] = 900.0
    want[x[:, 0] <= 0.5e-3] = 600.0
    want[np.sum((x[:, 1:] - 1.25e-3) ** 2, axis=1) <= 0.2e-3 ** 2] = 700.0
    assert {900.0, 600.0, 700.0, 293.0} <= set(want)  # every region holds particles, some are left out
    assert np.array_equal(s.p.temp.numpy(), want) and np.array_equal(s.p.peak_t.numpy(), want)
    with pytest.raises(SceneError, match=r'\[\[initial\]\] #0: key "region.type"'):
        box3(overrides=THERMAL, extra=INITIAL.format(t=900.0, region='{ type = "disk", center = [0.0, 0.0, 0.0], '
                                                                      'radius = 1.0 }'))
    with pytest.raises(SceneError, match=r'\[\[initial\]\] #0: key "region"'):
        Solver(box3(overrides=THERMAL, extra=INITIAL.format(t=900.0, region='{ type = "sphere", center = '
                                                                             '[9.0, 9.0, 9.0], radius = 1e-4 }')), device)
    two_d = {"type": "box", "origin": [0.0, 0.0], "size": [1.0, 1.0]}
    with pytest.raises(SceneError, match=r'\[\[initial\]\] #0: key "region.type"'):
        from sph_scenes import block
        b = block()
        b.physics(strength=True, thermal=True, contact="off")
        b._data["material"][0]["thermal"] = {"specific_heat": CP, "conductivity": K}
        b.initial("block", region=two_d, temperature=900.0).resolved()
    assert block_scene().initial == ()


FIXED = '\n[[boundary]]\ntype = "fixed"\nbody = "block"\nregion = {region}\n{keys}\n'


def test_a_fixed_end_heats_a_bar_as_erfc(device):
    """A bar at T0 whose first four layers (a fixed boundary's box) are held at Ts from t = 0: the 1D solution
    Ts - (Ts - T0) erf(x / (2 sqrt(alpha t))), x from the last held layer, within 1 % of Ts - T0 at
    2 sqrt(alpha t) = 14 dx, the criterion of the 2D strip (tests/test_conduction.py: SPH 0.63 % there;
    measured here 0.85 %, at the first free layer: first order in dx at the held region's kink); the held
    particles stay at Ts exactly. (c = 32 m/s: the mechanical step is then about the conduction's.)"""
    from math import erf

    nx, held_layers, dx, ts, t0 = 44, 4, 1e-6, 600.0, 300.0
    t_end = 49.0 * dx * dx / ALPHA  # sqrt(alpha t) = 7 dx
    region = f'{{ type = "box", origin = [-1e-6, -1e-6, -1e-6], size = [{1e-6 + held_layers * dx}, 1e-5, 1e-5] }}'
    softer = ['material.steel.eos={type="linear", bulk_modulus=7.8e6}', "material.steel.shear_modulus=4.7e6"]
    sc = box3(lx=nx * dx, ly=4 * dx, lz=4 * dx, spacing=dx, end_time=t_end,
              overrides=THERMAL + softer + [f"body.block.temperature={t0}"],
              extra=FIXED.format(region=region, keys=f"temperature = {ts}"))
    s = Solver(sc, device)
    s.prime()
    s.advance_to(t_end)
    x, t = s.p.x.numpy()[:, 0], s.p.temp.numpy()
    held = x < held_layers * dx
    assert held.sum() == 16 * held_layers and np.all(t[held] == ts)
    xi = np.maximum(x - (held_layers - 0.5) * dx, 0.0)
    want = ts - (ts - t0) * np.array([erf(v) for v in xi / (2.0 * np.sqrt(ALPHA * t_end))])
    err = np.abs(t - want).max() / (ts - t0)
    assert err < 0.01, err  # criterion against the analytic solution (docstring)


def test_a_held_velocity_in_3d_moves_its_particles_and_enters_the_momentum_balance(tmp_path, device):
    """A fixed boundary's velocity in 3D: the held particles move at it exactly, and the summary's momentum
    balance counts the constraint's impulse (3 components: momentum_error to round-off)."""
    import json

    from warp_impact.runner import run_scene

    region = '{ type = "box", origin = [-1e-4, -1e-4, -1e-4], size = [0.35e-3, 2e-3, 2e-3] }'
    sc = box3(end_time=2e-7, extra=FIXED.format(region=region, keys="velocity = [-20.0, 5.0, 3.0]"))
    s = Solver(sc, device)
    x0 = s.p.x.numpy().copy()  # (a CPU array's numpy() is a view of it)
    held = x0[:, 0] < 0.25e-3
    assert held.sum() == 36
    s.prime()
    s.advance_to(2e-7)
    assert np.all(s.p.v.numpy()[held] == np.array([-20.0, 5.0, 3.0]))
    assert np.abs(s.p.x.numpy()[held] - x0[held] - np.array([-20.0, 5.0, 3.0]) * 2e-7).max() < 1e-18
    run_scene(sc, tmp_path, device=device, force=True, progress=False)
    summary = json.loads((tmp_path / "summary.json").read_text())
    body = summary["bodies"]["block"]
    assert len(body["held_impulse"]) == 3 and abs(body["held_impulse"][2]) > 0
    assert summary["momentum_error"] < 1e-12  # round-off (float64)


def test_conducting_bodies_in_contact_need_heat_none_in_3d():
    """Heat does not cross 3D contacts yet: with conduction on, a penalty pair whose materials both conduct (heat
    unset means "perfect" there) is refused naming [[contact]] heat; heat = "none" runs (adiabatic contact)."""
    import pytest

    from contact_scenes import steel_scene
    from warp_impact.scene import SceneError

    def pair(**heat):
        bodies = [dict(name=n, method="sph", spacing=0.25e-3, velocity=(0.0, 0.0, 0.0),
                       shape={"type": "box", "origin": [x, 0.0, 0.0], "size": [1e-3, 1e-3, 1e-3]})
                  for n, x in (("a", 0.0), ("b", 1.1e-3))]
        s = steel_scene(bodies, geometry="3d", contacts=dict(bodies=["a", "b"], normal="penalty", **heat))
        s.physics(strength=True, thermal=True, contact="auto")
        s._data["material"][0]["thermal"] = {"specific_heat": CP, "conductivity": K}
        return s.resolved()

    with pytest.raises(SceneError, match=r'\[\[contact\]\] #0: key "heat"'):
        pair()
    assert pair(heat="none").contacts[0].heat == "none"
