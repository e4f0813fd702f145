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


def cosine_bar(nx, decay=0.2, length=20e-6):
    """A bar of nx x 4 x 4 particles (free, adiabatic surfaces), T = 300 + 100 cos(k x), k = pi / L (the slowest
    mode with zero flux at both ends), run until alpha k^2 t = decay. Returns (the measured decay rate over
    alpha k^2, (k dx)^2, the relative change of sum m cp T, sum m e over sum m cp |dT|, the largest speed)."""
    dx = length / nx
    k = np.pi / length
    t_end = decay / (ALPHA * k * k)
    s = Solver(box3(lx=length, ly=4 * dx, lz=4 * dx, spacing=dx, end_time=t_end, overrides=THERMAL + SOFT), "cpu")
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


def test_a_cosine_mode_decays_at_alpha_k2_and_converges_with_the_spacing():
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
        rate, kdx2, energy, e_sum, vmax = cosine_bar(nx)
        assert vmax == 0.0  # nothing but conduction
        assert abs(rate - 1.0) < kdx2, (nx, rate, kdx2)
        assert abs(energy) < 1e-14 and abs(e_sum) < 1e-12, (energy, e_sum)  # float64 round-off
        errors.append(abs(rate - 1.0))
    assert errors[1] < 0.5 * errors[0], errors  # convergent (at least first order in the spacing)


def test_the_3d_rate_matrix_conserves_dissipates_and_sets_the_explicit_limit():
    """On a 6^3 lattice block with free surfaces: zero column sums (conservation) and row sums (constants
    kept) to round-off, a negative semi-definite symmetric part (dissipation), real eigenvalues, and the
    largest |lambda| h^2 / alpha (measured 6.66; 2D: 6.3) within the explicit limit the substeps use:
    SPH_STABILITY = 0.15 h^2 / alpha < 2 / |lambda|."""
    from warp_impact.kernels import thermal as kt

    s = Solver(box3(overrides=THERMAL), "cpu")
    s.prime()
    a = s.conduction.rate_matrix()
    scale = np.abs(a).max()
    assert np.abs(a.sum(axis=0)).max() < 1e-13 * scale and np.abs(a.sum(axis=1)).max() < 1e-13 * scale
    assert np.linalg.eigvalsh(0.5 * (a + a.T)).max() < 1e-13 * scale
    lam = np.linalg.eigvals(a / (s.p.mass.numpy() * CP)[:, None])
    h = float(s.p.h.numpy()[0])
    assert np.abs(lam.imag).max() < 1e-9 * np.abs(lam).max()
    assert kt.SPH_STABILITY * np.abs(lam).max() * h * h / ALPHA < 2.0
