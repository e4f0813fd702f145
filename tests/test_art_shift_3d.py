"""The artificial stress and the particle shift in 3D ([scene] geometry = "3d" with [numerics] artificial_stress,
particle_shift; kernels/sph.py build_sph(dim=3), docs/methods.md: 3D). The 2D criteria (tests/test_artificial_stress.py,
tests/test_particle_shift.py) in 3D, and the 3D term against the 2D one.

Pass criteria:
- R is -epsilon times the tensile part of the 3D stress (eig3 of the symmetric 3 x 3): against numpy's
  eigh for random stresses (0 to 3 tensile principal values, a repeated one) to 1e-12 of |sigma| (round-off:
  measured 4.7e-15), exactly 0 when no principal value is > 0;
- momentum: the artificial-stress forces of a jittered box with random stresses, velocities and smoothing
  lengths sum to zero, |sum F| / sum |F| < 1e-12 on each axis; its work rate sum m (e_dot + a . v) is zero to
  1e-12 of sum m |a . v| (as in 2D);
- against 2D: a plane of particles (a jittered 2D lattice) repeated along z beyond the kernel's support, with
  the stress of a plane-strain state (sigma_xz = sigma_yz = 0): each particle's artificial-stress force per
  unit thickness and work rate equal the 2D scene's to 1e-10 of the largest (round-off: float64 sums in
  another order, eig3 against the closed form, the 4 x 4 Jacobi inverse against the 3 x 3 inverse), and the z
  force is 0;
- a slab invariant along z (layers on a symmetry plane): the 3D force is the 2D one times one constant
  (per particle within 1 % of the largest), measured c = 0.607: the same epsilon gives a weaker term in 3D;
- pure compression: every particle's force and work rate of the term are exactly 0;
- energy over a run: a cube set expanding goes into tension and vibrates (20 synchronised stops): each step the
  term's internal-energy rate balances its power (1e-12), it does work (> 1 % of E0), and the total energy
  drifts as without it (less than 1.5 times, the difference below 2 % of the work);
- the particle shift keeps the centre of mass to 1e-12 (float64) and changes positions only: the velocities,
  energies and volumes of the step are bit for bit those of the step without it (coef = 0);
- symmetry planes: a quarter model with both terms on follows the full model's quarter to round-off (the
  mirror particles carry R and take part in the shift);
- refusals lifted: a 3D scene with both keys loads and builds one variant with both terms ("_as_sh").

One 3D variant (float64, no temperature, both terms) and the 2D one of tests/test_artificial_stress.py.
"""

import numpy as np
import pytest
import warp as wp

from sph_scenes import block
from test_sph3d import box3
from warp_impact.kernels import sph as ks
from warp_impact.solver import Solver

EPS = 0.3
SP = 0.25e-3
BOTH = ["numerics.artificial_stress=0.3", "numerics.particle_shift=1.0"]


def no_stop(s):
    c = s.clock.numpy()
    c[ks.T_STOP] = 1.0
    s.clock.assign(c)


def jittered(device, seed, jitter=0.25, **kw):
    s = Solver(box3(overrides=BOTH, **kw), device, use_graph=False)
    rng = np.random.default_rng(seed)
    x = s.p.x.numpy()
    x += rng.uniform(-jitter, jitter, x.shape) * SP
    s.p.x.assign(x)
    return s, rng


def test_the_3d_artificial_stress_is_minus_epsilon_times_the_tensile_part(device):
    K = ks.build_sph(wp.float64, False, False, False, False, True, True, dim=3)
    f = K.artificial_stress

    @wp.kernel(module="test_art_shift_3d")
    def evaluate(dev: wp.array(dtype=K.vec6), pres: wp.array(dtype=wp.float64), eps: wp.float64,
                 out: wp.array(dtype=K.vec6)):
        i = wp.tid()
        out[i] = f(dev[i], pres[i], eps)

    rng = np.random.default_rng(1)
    n = 4000
    dev = rng.normal(0.0, 1e8, (n, 6))
    dev[:, 2] = -(dev[:, 0] + dev[:, 1])  # a deviator
    pres = rng.normal(0.0, 1.5e8, n)
    dev[:8] = 0.0  # isotropic: tension, compression, zero
    pres[:8] = [-1e8, 1e8, 0.0, -1.0, 1.0, -1e-30, 1e-30, 0.0]
    dev[8:12, 3:] = 0.0  # already principal
    dev[12:16, 1] = dev[12:16, 0]  # a repeated principal value
    dev[12:16, 2] = -2 * dev[12:16, 0]
    dev[12:16, 3:] = 0.0
    out = wp.zeros(n, dtype=K.vec6, device=device)
    wp.launch(evaluate, n, inputs=[wp.array(dev, dtype=K.vec6, device=device),
                                   wp.array(pres, dtype=wp.float64, device=device), EPS], outputs=[out],
              device=device)
    got = out.numpy()
    sig = np.empty((n, 3, 3))
    for a, (r, c) in enumerate(((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2))):
        sig[:, r, c] = sig[:, c, r] = dev[:, a]
    sig -= pres[:, None, None] * np.eye(3)
    w, q = np.linalg.eigh(sig)
    r = np.einsum("nij,nj,nkj->nik", q, np.where(w > 0, -EPS * w, 0.0), q)
    want = np.column_stack([r[:, 0, 0], r[:, 1, 1], r[:, 2, 2], r[:, 0, 1], r[:, 1, 2], r[:, 0, 2]])
    scale = np.abs(sig).max(axis=(1, 2)) + 1e-300
    err = (np.abs(got - want).max(axis=1) / scale).max()
    print("largest error / |sigma|:", err)
    assert err < 1e-12, err  # pass criterion (module docstring): round-off (measured 4.7e-15: eig3 in float64)
    kinds = (w > 0).sum(axis=1)
    assert min((kinds == k).sum() for k in (0, 1, 2, 3)) > 100  # each case sampled
    assert (got[kinds == 0] == 0.0).all()  # compression (and zero stress): exactly 0


def test_3d_artificial_stress_conserves_momentum_and_its_work_is_internal_energy(device):
    s, rng = jittered(device, seed=2)
    p = s.p
    p.v.assign(rng.normal(0.0, 50.0, (p.n, 3)))
    p.h.assign(p.h.numpy() * rng.uniform(0.8, 1.0, p.n))  # unequal h within the lists' radius: pairs differ
    s.prime()
    p.dev.assign(rng.normal(0.0, 1e8, (p.n, 6)))
    p.pres.assign(rng.normal(0.0, 1e8, p.n))  # tension and compression mixed
    s.stage("sph_forces").launch()
    m = p.mass.numpy()
    fa = p.art_acc.numpy() * m[:, None]
    assert np.abs(fa).sum() > 0
    for a in range(3):
        assert abs(fa[:, a].sum()) / np.abs(fa[:, a]).sum() < 1e-12, a  # pass criterion: round-off
    power = (fa * p.v.numpy()).sum(axis=1)
    work = m * p.art_edot.numpy()
    assert abs((work + power).sum()) / np.abs(power).sum() < 1e-12  # pass criterion: round-off


def test_3d_term_equals_the_2d_one_on_a_repeated_plane(device):
    """A jittered 8 x 6 lattice in 2D (plane strain) and the same plane twice in 3D, 3 spacings apart along z
    (beyond the support 2h = 2.6 spacings: the planes do not see each other), with the same random in-plane
    stresses, velocities and positions: the 3D force per unit thickness (F / spacing) is the 2D force."""
    rng = np.random.default_rng(7)
    nx, ny = 8, 6
    s2 = Solver(block(lx=nx * SP, ly=ny * SP, spacing=SP).numerics(artificial_stress=EPS).resolved(), device,
                use_graph=False)
    s3 = Solver(box3(lx=nx * SP, ly=ny * SP, lz=2 * SP, spacing=SP, overrides=BOTH), device, use_graph=False)
    n = s2.p.n
    assert s3.p.n == 2 * n
    x2 = s2.p.x.numpy() + rng.uniform(-0.25, 0.25, (n, 2)) * SP
    v2 = rng.normal(0.0, 50.0, (n, 2))
    dev2 = rng.normal(0.0, 1e8, (n, 3))
    pres = rng.normal(0.0, 1e8, n)
    x3 = np.zeros((2 * n, 3))
    v3 = np.zeros((2 * n, 3))
    dev3 = np.zeros((2 * n, 6))
    for k in range(2):  # plane k: the 2D particles at z = (0.5 + 3 k) spacing
        sl = slice(k * n, (k + 1) * n)
        x3[sl, :2], x3[sl, 2] = x2, (0.5 + 3 * k) * SP
        v3[sl, :2] = v2
        dev3[sl, [0, 1, 3]] = dev2  # sigma_xz = sigma_yz = 0; Szz = -(Sxx + Syy) as the 2D deviator's
        dev3[sl, 2] = -(dev2[:, 0] + dev2[:, 1])
    for s, x, v, dev, pr in ((s2, x2, v2, dev2, pres), (s3, x3, v3, dev3, np.tile(pres, 2))):
        s.p.x.assign(x)
        s.p.v.assign(v)
        s.prime()
        s.p.dev.assign(dev)
        s.p.pres.assign(pr)
        s.p.v.assign(v)
        s.stage("sph_forces").launch()
    f2 = s2.p.art_acc.numpy() * s2.p.mass.numpy()[:, None]
    w2 = s2.p.art_edot.numpy() * s2.p.mass.numpy()
    f3 = s3.p.art_acc.numpy() * s3.p.mass.numpy()[:, None] / SP  # per unit thickness
    w3 = s3.p.art_edot.numpy() * s3.p.mass.numpy() / SP
    assert np.abs(f2).max() > 0 and (np.abs(f2) > 1e-3 * np.abs(f2).max()).mean() > 0.5  # most particles act
    for k in range(2):
        sl = slice(k * n, (k + 1) * n)
        # pass criterion (module docstring): round-off of float64 sums in another order
        assert np.abs(f3[sl, :2] - f2).max() < 1e-10 * np.abs(f2).max(), k
        assert np.abs(w3[sl] - w2).max() < 1e-10 * np.abs(w2).max(), k
        assert np.abs(f3[sl, 2]).max() < 1e-10 * np.abs(f2).max(), k  # no z force: the plane is alone


def test_3d_term_on_a_slab_invariant_along_z_is_the_2d_one_scaled(device):
    """The same jittered plane as 8 layers on the symmetry plane z = 0 (its mirror images continue the layers:
    layers 0 to 2 see a neighbourhood invariant along z), a smooth plane-strain stress field with tension: the
    layers' forces agree with each other to round-off and have no z part; the 3D artificial-stress force per unit
    thickness is the 2D one times one constant c, per particle within 1 % of the largest force. c is not 1: in 3D
    a pair's weight f_ij^4 also counts the off-plane neighbours, at larger distances, so the same epsilon gives a
    weaker term (measured c = 0.607, per particle within 0.43 %; the corrected stress force of the same slab is
    within 3.1 % of the 2D one)."""
    rng = np.random.default_rng(7)
    nx, ny, layers = 8, 6, 8
    s2 = Solver(block(lx=nx * SP, ly=ny * SP, spacing=SP).numerics(artificial_stress=EPS).resolved(), device,
                use_graph=False)
    plane = '\n[[boundary]]\ntype = "symmetry"\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]\n'
    s3 = Solver(box3(lx=nx * SP, ly=ny * SP, lz=layers * SP, spacing=SP, extra=plane, overrides=BOTH), device,
                use_graph=False)
    n = s2.p.n
    x2 = s2.p.x.numpy() + rng.uniform(-0.25, 0.25, (n, 2)) * SP
    u = x2 / (nx * SP)
    dev2 = np.column_stack([1e8 * np.sin(3 * u[:, 0]), -5e7 * np.cos(2 * u[:, 1]), 3e7 * u[:, 0] * u[:, 1]])
    pres = -1e8 * (1 + 0.5 * u[:, 0])  # tension
    x3 = np.zeros((layers * n, 3))
    dev3 = np.zeros((layers * n, 6))
    for k in range(layers):
        sl = slice(k * n, (k + 1) * n)
        x3[sl, :2], x3[sl, 2] = x2, (0.5 + k) * SP
        dev3[sl, [0, 1, 3]] = dev2
        dev3[sl, 2] = -(dev2[:, 0] + dev2[:, 1])
    for s, x, dev, pr in ((s2, x2, dev2, pres), (s3, x3, dev3, np.tile(pres, layers))):
        s.p.x.assign(x)
        s.prime()
        s.p.dev.assign(dev)
        s.p.pres.assign(pr)
        if s.mirror is not None:
            s.stage("sph_mirror_stress").launch()  # the images' stress: the layers below z = 0
        s.stage("sph_forces").launch()
    f2 = s2.p.art_acc.numpy() * s2.p.mass.numpy()[:, None]
    f3 = s3.p.art_acc.numpy() * s3.p.mass.numpy()[:, None] / SP  # per unit thickness
    big = np.abs(f2).max()
    assert big > 0
    for k in (1, 2):  # translational symmetry along z: round-off
        assert np.abs(f3[k * n:(k + 1) * n] - f3[:n]).max() < 1e-12 * big, k
    assert np.abs(f3[:3 * n, 2]).max() < 1e-12 * big
    c = (f3[:n, :2] * f2).sum() / (f2 * f2).sum()
    print("c", c, "per-particle deviation", np.abs(f3[:n, :2] - c * f2).max() / big)
    assert 0.55 < c < 0.65, c  # regression bound around the measured 0.607 (the off-plane pairs' weights)
    assert np.abs(f3[:n, :2] - c * f2).max() < 0.01 * big  # pass criterion (docstring): one constant


def test_3d_artificial_stress_is_zero_in_pure_compression(device):
    s, rng = jittered(device, seed=5)
    p = s.p
    p.v.assign(rng.normal(0.0, 50.0, (p.n, 3)))
    s.prime()
    dev = rng.normal(0.0, 1e8, (p.n, 6))
    dev[:, 2] = -(dev[:, 0] + dev[:, 1])
    sig = np.empty((p.n, 3, 3))
    for a, (r, c) in enumerate(((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2))):
        sig[:, r, c] = sig[:, c, r] = dev[:, a]
    pres = np.linalg.eigvalsh(sig)[:, -1] * rng.uniform(1.0, 3.0, p.n) + 1.0  # every principal value < 0
    p.dev.assign(dev)
    p.pres.assign(pres)
    s.stage("sph_forces").launch()
    assert (p.art_r.numpy() == 0.0).all()
    assert (p.art_acc.numpy() == 0.0).all() and (p.art_edot.numpy() == 0.0).all()


def test_3d_shift_keeps_the_centre_of_mass_and_changes_positions_only(device):
    """One step of a jittered box with random velocities with the shift (coef 1) and without (coef 0, the same
    kernels)."""
    a, rng = jittered(device, seed=3, jitter=0.3)
    b, _ = jittered(device, seed=3, jitter=0.3)
    b.sph_params.coef = b.scalar(0.0)
    v = rng.normal(0.0, 20.0, (a.p.n, 3))
    for s in (a, b):
        s.p.v.assign(v)
        s.prime()
        no_stop(s)
    x0 = a.p.x.numpy()
    assert np.array_equal(x0, b.p.x.numpy())
    a.step()
    b.step()
    m = a.p.mass.numpy()
    dx = a.p.shift_dx.numpy()
    moved = np.linalg.norm(dx, axis=1)
    assert (moved > 0).sum() > 10  # the jitter made pairs nearer than 0.75 of their size
    assert not b.p.shift_dx.numpy().any()
    for k in range(3):  # pass criterion (module docstring): round-off of the pairwise sums
        assert abs((m * dx[:, k]).sum()) < 1e-12 * (m * moved).sum(), k
    assert np.array_equal(a.p.v.numpy(), b.p.v.numpy())
    assert np.array_equal(a.p.energy.numpy(), b.p.energy.numpy())
    assert np.array_equal(a.p.vol.numpy(), b.p.vol.numpy())
    assert np.abs(a.p.x.numpy() - (b.p.x.numpy() + dx)).max() < 4e-15 * np.abs(x0).max()  # rounding of x + dx
    assert moved.max() < 0.1 * SP  # physics: k c dt per close pair, a CFL fraction of the spacing


def test_quarter_model_with_both_terms_matches_the_full_model(device):
    """tests/test_sph3d.py's quarter and full blocks on a wall (200 m/s, yielding), with the artificial stress
    and the shift on, its columns paired (alternately 0.6 and 1.4 spacings apart along x and y, a pattern the
    planes mirror): the block rebounds into tension (R != 0) and the shift acts, also across the planes."""
    wall = '\n[[boundary]]\ntype = "rigid_wall"\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]\n'
    planes = ''.join(f'\n[[boundary]]\ntype = "symmetry"\npoint = [0.0, 0.0, 0.0]\nnormal = {n}\n'
                     for n in ("[1.0, 0.0, 0.0]", "[0.0, 1.0, 0.0]"))
    over = BOTH + ['body.0.velocity=[0.0, 0.0, -200.0]', 'material.steel.strength={type="perfectly_plastic", '
                   'yield_stress=1e9}', 'body.0.shape={type="box", origin=[-1e-3, -1e-3, 0.0], size=[2e-3, 2e-3, 1e-3]}']
    out = []
    for extra in (wall, wall + planes):
        sc = box3(lx=2e-3, ly=2e-3, lz=1e-3, end_time=4e-7, contact="auto", extra=extra, overrides=over)
        s = Solver(sc, device, use_graph=False)
        x = s.p.x.numpy()  # columns paired to 0.6 spacings along x and y, mirror-symmetric: the shift acts
        x[:, :2] += 0.2 * SP * np.sin(np.pi * x[:, :2] / SP)
        s.p.x.assign(x)
        s.prime()
        no_stop(s)
        tensile = shifted = 0
        for _ in range(40):
            s.step()
            tensile += int(np.abs(s.p.art_r.numpy()).max(axis=1).astype(bool).sum())
            shifted += int(np.abs(s.p.shift_dx.numpy()).max(axis=1).astype(bool).sum())
        out.append((s.p.x.numpy(), s.p.v.numpy(), tensile, shifted))
    (xf, vf, tf, sf), (xq, vq, tq, sq) = out
    assert len(xq) * 4 == len(xf)
    assert tq > 0 and sq > 0, (tq, sq)  # both terms acted
    sel = (xf[:, 0] > 0) & (xf[:, 1] > 0)
    order_f = np.lexsort(np.round(xf[sel] / 1e-6).T)
    order_q = np.lexsort(np.round(xq / 1e-6).T)
    # round-off of differently ordered sums over 40 steps (float64), relative to the motion
    assert np.abs(xf[sel][order_f] - xq[order_q]).max() < 1e-9 * 1e-3
    assert np.abs(vf[sel][order_f] - vq[order_q]).max() < 1e-9 * 200.0


def test_3d_scene_with_both_terms_loads_and_builds_one_variant(device):
    s = Solver(box3(overrides=BOTH), device)
    assert s.features.art_stress and s.features.shift
    assert s.K.module.endswith("_3d_00_as_sh")
    assert s.p.art_r.dtype == s.K.vec6 and s.p.art_acc.dtype == s.K.vec3 and s.p.shift_dx.dtype == s.K.vec3
    plain = Solver(box3(), device)
    assert plain.p.art_r is None and plain.p.shift_dx is None and not plain.K.module.endswith("_sh")


def vibrate3(device, eps, stops=20, every=1.25e-7):
    """An elastic cube set expanding (v = 4 m/s (x - centre) / half-size along each axis): it goes into tension
    and vibrates; eps the artificial stress (the same kernels, eps = 0: none; the shift off), stepped as
    Solver.advance_to does through `stops` stops `every` s apart (velocities synchronised there). Returns (the
    largest |E - E0| / E0 at the stops, the largest |accumulated work of the term| / E0, the largest relative
    residual of its per-step balance sum m (e_dot + a . v) = 0)."""
    s = Solver(box3(overrides=BOTH), device, use_graph=False)
    s.sph_params.art_eps = s.scalar(eps)
    s.sph_params.coef = s.scalar(0.0)
    x = s.p.x.numpy()
    c = x.mean(axis=0)
    s.p.v.assign(4.0 * (x - c) / np.abs(x - c).max(axis=0))
    s.prime()
    m = s.p.mass.numpy()

    def total():
        v = s.p.v.numpy()
        return float((0.5 * m * (v * v).sum(1)).sum() + (m * s.p.energy.numpy()).sum())

    e0 = total()
    drift = work = worst = balance = 0.0
    for k in range(1, stops + 1):
        clock = s.clock.numpy()
        clock[ks.T_STOP] = k * every
        s.clock.assign(clock)
        while True:
            clock = s.clock.numpy()
            if clock[ks.T_NOW] >= k * every and clock[ks.DT_HALF] == 0.0:
                break
            dt_half = float(clock[ks.DT_HALF])
            v_old = s.p.v.numpy().copy()  # v^(n-1/2), which forces reads
            s.step()
            power = m * (s.p.art_acc.numpy() * v_old).sum(1)
            if np.abs(power).sum() > 0:
                balance = max(balance, abs((m * s.p.art_edot.numpy() + power).sum()) / np.abs(power).sum())
            kick = 0.5 * (dt_half + float(s.clock.numpy()[ks.DT_NEXT]))
            de = (s.p.art_edot.numpy() - 0.5 * (s.p.art_acc.numpy() * s.p.acc.numpy()).sum(1) * kick) * kick
            work += float((m * de).sum())
            worst = max(worst, abs(work))
        drift = max(drift, abs(total() - e0))
    return drift / e0, worst / e0, balance


def test_3d_artificial_stress_keeps_the_total_energy(device):
    """As tests/test_artificial_stress.py in 2D: each step the term's internal-energy rate balances its power
    (1e-12); it does work (> 1 % of E0), and the total energy drifts by less than 1.5 times the same run
    without it (the leapfrog's O(dt^2) at the stops: 9.6e-3 of E0 on this 6^3 cube, with and without), the two
    drifts differing by less than 2 % of that work (without its energy term the total would move by the work).
    Measured: work 0.106 of E0, drifts 9.634e-3 and 9.609e-3 (a difference of 2.4e-4 of the work)."""
    drift, work, balance = vibrate3(device, EPS)
    drift_off, work_off, _ = vibrate3(device, 0.0)
    print("drift", drift, "work", work, "balance", balance, "drift without", drift_off)
    assert work_off == 0.0
    assert balance < 1e-12, balance  # pass criterion: round-off
    assert work > 0.01, work
    assert drift < 1.5 * drift_off and abs(drift - drift_off) < 0.02 * work, (drift, drift_off, work)
