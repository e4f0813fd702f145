"""Corrected SPH in 3D ([scene] geometry = "3d", kernels/sph.py build_sph(dim=3)): consistency of the corrected gradient at
surface and corner particles, momentum to round-off, the elastic stress update and free vibration against the
analytic answers, the refusals of what 3D does not do yet, and (slow) the steel Taylor bar against axisymmetry.

One kernel variant (float64, no temperature) for the default suite: the 3D module compiles once."""

import math

import numpy as np
import pytest

from warp_impact.kernels import clock as kc
from warp_impact.scene import SceneError, parse_scene_text
from warp_impact.solver import Solver

RHO, K_BULK, G_SHEAR = 7800.0, 160.0e9, 80.0e9

BOX3 = """
[scene]
name = "box3"
geometry = "3d"
end_time = {end_time}
precision = "float64"
device = "cpu"

[physics]
strength = true
contact = "{contact}"

[[material]]
name = "steel"
source = "round numbers of a steel, for tests"
density = 7800.0
shear_modulus = 80.0e9
eos = {{ type = "linear", bulk_modulus = 160.0e9 }}
strength = {{ type = "elastic" }}

[[body]]
name = "block"
material = "steel"
method = "sph"
shape = {{ type = "box", origin = [0.0, 0.0, 0.0], size = [{lx}, {ly}, {lz}] }}
spacing = {spacing}
"""


def box3(lx=1.5e-3, ly=1.5e-3, lz=1.5e-3, spacing=0.25e-3, end_time=1e-6, contact="off", extra="", overrides=()):
    return parse_scene_text(BOX3.format(lx=lx, ly=ly, lz=lz, spacing=spacing, end_time=end_time, contact=contact)
                            + extra, "<box3>", overrides)


def jittered(device, seed=0, jitter=0.25, **kw):
    scene = box3(**kw)
    s = Solver(scene, device)
    rng = np.random.default_rng(seed)
    x = s.p.x.numpy()
    x += rng.uniform(-jitter, jitter, x.shape) * scene.bodies[0].spacing
    s.p.x.assign(x)
    return s, rng


def wendland3(r, h):
    q = r / h
    u = np.clip(1 - 0.5 * q, 0, None)
    return 21 / (16 * np.pi * h**3) * u**4 * (2 * q + 1)


def shape_functions(s, i):
    """phi_j(x_i), grad phi_j(x_i) from the device's B_i (4 x 4), for j in [i] + neighbours."""
    p = s.p
    x, vol, h = p.x.numpy(), p.vol.numpy(), p.h.numpy()
    B = p.bmat.numpy()[i]
    js = np.concatenate([[i], p.nbr.numpy()[: p.count.numpy()[i], i]])
    d = x[js] - x[i]
    w = wendland3(np.linalg.norm(d, axis=1), h[i]) * vol[js]
    c = np.column_stack([np.ones(len(js)), d / h[i]]) @ B  # B symmetric
    return js, w * c[:, 0], (w[:, None] * c[:, 1:]) / h[i]


def test_constant_and_linear_fields_at_surface_and_corner_particles(device):
    """Value and gradient of constant and linear fields to round-off at every particle of a jittered 6^3 box:
    its 8 corners, edges and faces included (a third of the neighbourhood missing at a corner)."""
    s, _ = jittered(device)
    s.prime()
    x = s.p.x.numpy()
    lo, hi = x.min(axis=0), x.max(axis=0)
    sp = 0.25e-3
    surface = np.any((x - lo < 0.8 * sp) | (hi - x < 0.8 * sp), axis=1)
    corner = np.sum((x - lo < 0.8 * sp) | (hi - x < 0.8 * sp), axis=1) == 3
    assert surface.sum() > 100 and corner.sum() == 8
    a, g = 3.0, np.array([2.0e3, -5.0e3, 1.0e3])
    f = a + x @ g
    worst = np.zeros(4)
    for i in range(s.p.n):
        js, phi, gphi = shape_functions(s, i)
        worst = np.maximum(worst, [abs(phi.sum() - 1.0), np.abs(gphi.sum(axis=0)).max() * sp,  # constants
                                   abs(phi @ f[js] - f[i]) / abs(f[i]),
                                   np.abs(gphi.T @ f[js] - g).max() / np.abs(g).max()])  # linear
    # round-off (measured 8.9e-16, 1.4e-15, 9.4e-15, 4.9e-15; the 2D bounds of tests/test_sph_kernels.py)
    assert worst[0] < 1e-11 and worst[1] < 1e-9 and worst[2] < 1e-11 and worst[3] < 1e-9, worst
    assert s.singular_fallbacks() == 0


@pytest.mark.parametrize("guard", [None, 0.9], ids=["default-guard", "all-clamped"])
def test_force_assembly_conserves_momentum(guard, device):
    """|sum F| / sum |F| < 1e-12 per axis for a jittered block with random velocities and stresses (viscosity
    on), also when every moment matrix takes the clamped inverse (guard 0.9: the Jacobi path): the self term
    is minus the sum of the neighbours' gradients, so the sum vanishes whatever B is."""
    s, rng = jittered(device, seed=2, jitter=0.3)
    if guard is not None:
        s.sph_params.guard = s.scalar(guard)
    p = s.p
    p.v.assign(rng.normal(0, 50.0, (p.n, 3)))
    s.prime()
    p.dev.assign(rng.normal(0, 1e8, (p.n, 6)))
    p.pres.assign(rng.normal(0, 1e9, p.n))
    s.stage("sph_forces").launch()
    if guard is not None:
        assert s.singular_fallbacks() >= p.n  # the prime step clamped everywhere
    F = p.acc.numpy() * p.mass.numpy()[:, None]
    for a in range(3):
        assert abs(F[:, a].sum()) / np.abs(F[:, a]).sum() < 1e-12  # round-off of the pair sums
    assert np.abs(F).sum() > 0


def test_clamped_inverse_is_the_floored_eigen_inverse(device):
    """The Jacobi path of the 4 x 4 guard: B = Q diag(1 / max(lambda, g lambda_max)) Q^T of the moment matrix
    (numpy's eigh as the reference), at every 7th particle of a block with guard 0.9 (all clamped)."""
    s, _ = jittered(device, seed=4, jitter=0.2)
    g = 0.9
    s.sph_params.guard = s.scalar(g)
    s.prime()
    p = s.p
    x, vol, h = p.x.numpy(), p.vol.numpy(), p.h.numpy()
    worst = 0.0
    for i in range(0, p.n, 7):
        js = np.concatenate([[i], p.nbr.numpy()[: p.count.numpy()[i], i]])
        d = (x[js] - x[i]) / h[i]
        pv = np.column_stack([np.ones(len(js)), d])
        T = (pv * (wendland3(np.linalg.norm(d, axis=1) * h[i], h[i]) * vol[js])[:, None]).T @ pv
        lam, Q = np.linalg.eigh(T)
        ref = Q @ np.diag(1.0 / np.maximum(lam, g * lam.max())) @ Q.T
        worst = max(worst, np.abs(p.bmat.numpy()[i] - ref).max() / np.abs(ref).max())
    assert worst < 1e-10, worst  # round-off of the Jacobi sweeps (converged; measured 2.6e-15)


def test_elastic_stress_of_a_linear_velocity_field(device):
    """One strain step of a homogeneous velocity gradient L (stretch, shear and spin) from zero stress gives the
    exact L at every particle (surface ones included) and the elastic answer: S = 2 G dev(D) dt, volume
    V exp(tr L dt), p = K (V0 / V - 1); a second step of a pure spin W rotates that S by the Jaumann rate
    S' = S + dt (W S - S W)."""
    s, _ = jittered(device, seed=1)
    s.prime()
    p = s.p
    x = p.x.numpy()
    L = np.array([[1.0, 0.4, -0.2], [-0.7, -0.3, 0.5], [0.1, 0.6, 0.2]]) * 1e3
    p.v.assign(x @ L.T + np.array([0.5, -1.0, 2.0]))
    c = s.clock.numpy()
    dt = 1e-6
    c[kc.DT_HALF] = dt
    s.clock.assign(c)
    vol0 = p.vol.numpy().copy()
    s.stage("sph_strain_stress").launch()
    D = 0.5 * (L + L.T)
    Sd = 2 * G_SHEAR * (D - np.trace(D) / 3 * np.eye(3)) * dt
    want = np.array([Sd[0, 0], Sd[1, 1], Sd[2, 2], Sd[0, 1], Sd[1, 2], Sd[0, 2]])
    dev = p.dev.numpy()
    # round-off of the consistent gradient times 2 G dt (|S| ~ 1e8 Pa; measured 1.5e-15)
    assert np.abs(dev - want).max() < 1e-9 * np.abs(want).max(), np.abs(dev - want).max()
    vn = p.vol_next.numpy()
    assert np.allclose(vn, vol0 * np.exp(np.trace(L) * dt), rtol=1e-12)  # round-off of the volume update
    # round-off of K (V0 / V - 1): the difference of two nearly equal volumes, amplified by the cancellation
    assert np.allclose(p.pres.numpy(), K_BULK * (vol0 / vn - 1.0), rtol=1e-9)
    # second step: pure spin about a general axis, S from the first step
    W = np.array([[0.0, 0.3, -0.5], [-0.3, 0.0, 0.2], [0.5, -0.2, 0.0]]) * 1e4
    p.v.assign(x @ W.T)
    p.vol.assign(vn)
    s.stage("sph_strain_stress").launch()
    S0 = np.array([[want[0], want[3], want[5]], [want[3], want[1], want[4]], [want[5], want[4], want[2]]])
    S1 = S0 + dt * (W @ S0 - S0 @ W)
    want1 = np.array([S1[0, 0], S1[1, 1], S1[2, 2], S1[0, 1], S1[1, 2], S1[0, 2]])
    # one explicit Jaumann step is the kernel's own formula: round-off (6.9e-15 measured); 1e-9 leaves float32
    # room, labelled a round-off bound
    assert np.abs(p.dev.numpy() - want1).max() < 1e-9 * np.abs(want1).max()


def test_free_vibration_of_a_rod(device):
    """The fundamental free-free mode v_x = cos(pi x / L) of an elastic rod (20 x 4 x 4 particles), two
    periods: total energy kept, and the period within 5 % of the thin rod's 2 L / sqrt(E / rho) (physics:
    the rod's lateral inertia lengthens it by ~ (nu pi r_g / L)^2 / 2 = 0.1 %; the 4-particle section's
    discretisation, a few %)."""
    L, a = 5e-3, 1e-3
    s = Solver(box3(lx=L, ly=a, lz=a, end_time=1.0), device)
    e_mod = 9 * K_BULK * G_SHEAR / (3 * K_BULK + G_SHEAR)
    period = 2 * L / math.sqrt(e_mod / RHO)
    x = s.p.x.numpy()
    v = np.zeros((len(x), 3))
    v[:, 0] = np.cos(np.pi * x[:, 0] / L)
    s.p.v.assign(v)
    s.prime()
    tot = s.body_totals()[0]
    e0 = tot[kc.TOT_KE] + tot[kc.TOT_IE]
    ts = np.linspace(0, 1.25 * period, 101)[1:]
    ke, worst = [], 0.0
    for t in ts:
        s.advance_to(t)
        tot = s.body_totals()[0]
        ke.append(tot[kc.TOT_KE])
        worst = max(worst, abs(tot[kc.TOT_KE] + tot[kc.TOT_IE] - e0) / e0)
    ke = np.array(ke)
    assert ke.min() < 0.1 * e0 and ke.max() > 0.9 * e0  # it does vibrate
    # the kinetic energy's minima at T/4 and 3T/4: their spacing is half a period (parabola through the samples)
    mins = []
    for lo, hi in ((0.1, 0.45), (0.55, 0.95)):
        w = np.where((ts > lo * period) & (ts < hi * period))[0]
        k = w[np.argmin(ke[w])]
        y0, y1, y2 = ke[k - 1], ke[k], ke[k + 1]
        mins.append(ts[k] + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2) * (ts[1] - ts[0]))
    measured = 2 * (mins[1] - mins[0])
    assert abs(measured / period - 1) < 0.05, (measured, period)  # measured +0.66 %
    assert worst < 0.005, worst  # criterion of the 2D test: the leapfrog's O(dt^2) drift (measured 4.0e-4)


@pytest.mark.parametrize("override, key", [
    ('body.0.method="wilkins"', 'key "method"'),
    ('body.0.shape={type="rectangle", origin=[0, 0], size=[1e-3, 1e-3]}', 'key "shape.origin"'),
    ('body.0.velocity=[1.0, 0.0]', 'key "velocity"'),
    ('numerics.sph_inertia="effective"', 'key "sph_inertia"'),
    ('\n[[boundary]]\ntype = "rigid_wall"\npoint = [0.0, 0.0, 0.0]\nnormal = [1.0, 0.0, 0.0]\nfriction = 0.2\n',
     'key "friction"'),
    ('\n[[boundary]]\ntype = "rigid_wall"\npoint = [0.0, 0.0]\nnormal = [1.0, 0.0]\n', 'key "point"'),
])
def test_what_3d_does_not_do_is_refused(override, key):
    """Each refusal names its key: a scene loads only if the 3D kernels do what it asks."""
    extra = override if override.startswith("\n") else ""
    with pytest.raises(SceneError, match=key):
        box3(contact="auto", extra=extra, overrides=[] if extra else [override])


def test_refusals_name_the_key():
    """Contact between bodies, anisotropic conduction, wall heat exchange, symmetry with conduction, 2D regions
    and batches are refused with the
    file and key (SceneError), not at run time; a box needs geometry = "3d"."""
    from warp_impact import batch

    assert box3().bodies[0].shape.type == "box"
    second = ('\n[[body]]\nname = "b"\nmaterial = "steel"\nmethod = "sph"\n'
              'shape = { type = "sphere", center = [5e-3, 0.0, 0.0], radius = 1e-3 }\nspacing = 0.25e-3\n')
    with pytest.raises(SceneError, match=r'\[physics\]: key "contact".*not available with geometry = "3d" yet'):
        box3(contact="auto", extra=second)
    conducting = ["physics.thermal=true", 'material.steel.thermal={specific_heat=477.0, conductivity=50.0}']
    assert box3(overrides=conducting).materials[0].thermal.conductivity == 50.0  # conduction runs in 3D
    with pytest.raises(SceneError, match='key "thermal.conductivity"'):  # an anisotropic one does not
        box3(overrides=["physics.thermal=true",
                        'material.steel.thermal={specific_heat=477.0, conductivity=[50.0, 0.0, 50.0]}'])
    with pytest.raises(SceneError, match=r'\[\[boundary\]\] #0: key "temperature"'):
        box3(contact="auto", overrides=conducting,
             extra='\n[[boundary]]\ntype = "rigid_wall"\npoint = [0.0, 0.0, 0.0]\nnormal = [1.0, 0.0, 0.0]\n'
                   'temperature = 300.0\nconductance = 1e5\n')
    with pytest.raises(SceneError, match=r'\[\[boundary\]\] #0: key "type"'):
        box3(overrides=conducting,
             extra='\n[[boundary]]\ntype = "symmetry"\npoint = [0.0, 0.0, 0.0]\nnormal = [1.0, 0.0, 0.0]\n')
    with pytest.raises(SceneError, match='key "region.type"'):  # a fixed boundary's region is a solid in 3D
        box3(extra='\n[[boundary]]\ntype = "fixed"\nbody = "block"\nvelocity = [0.0, 0.0, 0.0]\n'
                   'region = { type = "rectangle", origin = [0.0, 0.0, 0.0], size = [1.0, 1.0, 1.0] }\n')
    with pytest.raises(SceneError, match=r'\[\[initial\]\] #0: key "region.type"'):  # a 2D region in 3D
        box3(overrides=['material.steel.strength={type="johnson_cook", A=1e8, B=1e8, n=0.3, C=0.01, m=1.0, '
                        'T_melt=1800.0}'],
             extra='\n[[initial]]\nbody = "block"\ntemperature = 500.0\n'
                   'region = { type = "disk", center = [0.0, 0.0, 0.0], radius = 1.0 }\n')
    with pytest.raises(SceneError, match='key "normal"'):  # wholly behind a symmetry plane
        box3(extra='\n[[boundary]]\ntype = "symmetry"\npoint = [0.0, 0.0, 0.0]\nnormal = [-1.0, 0.0, 0.0]\n')
    # a 3D stream's kinematic contact (the default normal) and bond (tests/test_buildup3d.py: the other refusals)
    with pytest.raises(SceneError, match=r'\[\[stream\]\] #0: key "normal".*not available with geometry = "3d" yet'):
        box3(contact="auto", extra='\n[[stream]]\ncount = 2\nmaterial = "steel"\nspacing = 0.25e-3\n'
                                   'diameter = { type = "fixed", value = 2e-3 }\nspeed = { type = "fixed", value = 100.0 }\n'
                                   'x_range = [0.0, 1e-3]\nz_range = [0.0, 1e-3]\ninterval = 1e-6\n')
    with pytest.raises(SceneError, match="cannot be batched"):
        batch.check([box3(), box3()])
    with pytest.raises(SceneError, match='key "shape.type"'):
        box3(overrides=["scene.geometry=plane_strain", 'body.0.shape={type="box", origin=[0, 0], size=[1, 1]}'])


def test_quarter_block_matches_the_full_block(device):
    """Two symmetry planes (x = 0, y = 0) through a block moving along z onto a wall: the quarter model's
    particles follow the full model's corresponding quarter to round-off-level differences (the images are the
    full model's particles: the same neighbours, the same sums in another order)."""
    wall = '\n[[boundary]]\ntype = "rigid_wall"\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]\n'
    planes = ''.join(f'\n[[boundary]]\ntype = "symmetry"\npoint = [0.0, 0.0, 0.0]\nnormal = {n}\n'
                     for n in ("[1.0, 0.0, 0.0]", "[0.0, 1.0, 0.0]"))
    over = ['body.0.velocity=[0.0, 0.0, -200.0]', 'material.steel.strength={type="perfectly_plastic", '
            'yield_stress=1e9}']
    full = box3(lx=2e-3, ly=2e-3, lz=1e-3, end_time=2e-7, contact="auto", extra=wall,
                overrides=over + ['body.0.shape={type="box", origin=[-1e-3, -1e-3, 0.0], size=[2e-3, 2e-3, 1e-3]}'])
    quarter = box3(lx=2e-3, ly=2e-3, lz=1e-3, end_time=2e-7, contact="auto", extra=wall + planes,
                   overrides=over + ['body.0.shape={type="box", origin=[-1e-3, -1e-3, 0.0], size=[2e-3, 2e-3, 1e-3]}'])
    out = []
    for sc in (full, quarter):
        s = Solver(sc, device)
        s.prime()
        s.advance_to(sc.scene.end_time)
        out.append((s.p.x.numpy(), s.p.v.numpy(), s.p.eps_p.numpy(), s.body_totals()[0]))
    (xf, vf, ef, tf), (xq, vq, eq, tq) = out
    assert len(xq) * 4 == len(xf)
    sel = (xf[:, 0] > 0) & (xf[:, 1] > 0)
    order_f = np.lexsort(np.round(xf[sel] / 1e-6).T)
    order_q = np.lexsort(np.round(xq / 1e-6).T)
    assert eq.max() > 0  # it did yield
    # round-off of differently ordered sums over 17 steps (float64), relative to the motion (measured 1e-19 m,
    # 5e-13 m/s)
    assert np.abs(xf[sel][order_f] - xq[order_q]).max() < 1e-9 * 1e-3
    assert np.abs(vf[sel][order_f] - vq[order_q]).max() < 1e-9 * 200.0
    assert tq[kc.TOT_ZMAX] == pytest.approx(tf[kc.TOT_ZMAX], rel=1e-9)


@pytest.mark.slow
def test_taylor_bar_quarter_model_against_axisymmetry():
    """The study's steel Taylor bar (252 m/s) at 12 particles across the radius: the 3D quarter model
    (scenarios/taylor_steel_3d.toml, two symmetry planes through the axis) against the axisymmetric run at the
    same spacing: final length within 1 % (issue 19's criterion). Measured on the 2-core CPU: 19.961 mm (3D, 8288
    particles, 5044 steps) against 20.036 mm (axisymmetric, 888 particles, 5021 steps), -0.37 %; 28 min."""
    from warp_impact.scene import load_scene

    lengths = {}
    for name in ("taylor_steel", "taylor_steel_3d"):  # both axial along x: length = x_max - x_min (it rebounds)
        s = Solver(load_scene(f"scenarios/{name}.toml", ["scene.device=cpu"]), "cpu")
        s.prime()
        s.advance_to(s.scene.scene.end_time)
        tot = s.body_totals()[0]
        print(name, "x_min", tot[kc.TOT_XMIN], "x_max", tot[kc.TOT_XMAX], "particles", s.p.n, "steps", s.steps())
        lengths[name] = tot[kc.TOT_XMAX] - tot[kc.TOT_XMIN]
    ratio = lengths["taylor_steel_3d"] / lengths["taylor_steel"]
    print("final lengths (m):", lengths, "ratio 3D / axisymmetric:", ratio)
    assert abs(ratio - 1) < 0.01, lengths


def test_a_2d_scene_builds_no_3d_kernel_and_a_3d_block_only_its_own(device, monkeypatch):
    """A plane-strain block never calls the 3D factories (they raise here); a plain 3D block's step holds the SPH
    and clock stages only and launches the 3D module's kernels (tests/test_stages.py's pattern)."""
    from sph_scenes import block_scene
    from test_stages import launched
    from warp_impact import solver as solver_mod
    from warp_impact.stages import symmetry as sym_stage

    def refuse(*a, **k):
        raise AssertionError("a 3D factory was called for a 2D scene")

    real = solver_mod.ks.build_sph

    def build_2d(*a, dim=2, **k):
        return refuse() if dim == 3 else real(*a, dim=dim, **k)

    with monkeypatch.context() as m:
        m.setattr(solver_mod.ks, "build_sph", build_2d)
        m.setattr(sym_stage, "build_symmetry3", refuse)
        s2 = Solver(block_scene(), device=device)
        assert s2.K.dim == 2 and "_3d_" not in s2.K.module
    s = Solver(box3(), device=device)
    assert [st.name for st in s.stages] == ["sph_neighbours", "sph_strain_stress", "sph_forces", "choose_dt",
                                           "sph_integrate", "commit_dt"]
    assert launched(s) == ["shape_strain_stress", "forces", "choose_dt", "integrate", "commit_dt"]
    assert s.K.module.startswith("warp_impact_sph_f64_3d_") and s.p.temp.shape[0] == 0 and s.p.impulse.shape[0] == 0


def test_a_3d_run_writes_3d_frames_and_summary(tmp_path):
    """Frames as 3D VTKHDF point data (x, y, z points; 3-component velocity; the 6-component stress) and the
    summary's extents and vectors in 3D, for a small box dropped on a wall (the energy the wall takes is the
    kinematic contact's, as in 2D)."""
    import json

    import h5py

    from warp_impact.runner import run_scene

    wall = '\n[[boundary]]\ntype = "rigid_wall"\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]\n'
    sc = box3(lx=1e-3, ly=1e-3, lz=1e-3, end_time=2e-7, contact="auto", extra=wall,
              overrides=["body.0.velocity=[0.0, 0.0, -50.0]", "output.every=1e-7",
                         'output.fields=["velocity", "stress"]'])
    run_scene(sc, tmp_path / "o", device="cpu", progress=False)
    with h5py.File(tmp_path / "o" / "frames.vtkhdf", "r") as f:
        g = f["VTKHDF/particles"]
        pts, vel, sig = g["Points"][()], g["PointData/velocity"][()], g["PointData/stress"][()]
        assert int(g["Steps"].attrs["NSteps"]) == 3
    n = 64
    assert pts.shape == (3 * n, 3) and vel.shape == (3 * n, 3) and sig.shape == (3 * n, 6)
    assert np.allclose(vel[:n, 2], -50.0) and pts[:, 2].min() > 0 and np.abs(sig[n:]).max() > 0
    summ = json.loads((tmp_path / "o" / "summary.json").read_text())
    b = summ["bodies"]["block"]
    assert summ["geometry"] == "3d" and summ["status"] == "completed"
    assert len(b["momentum"]) == 3 and len(b["wall_impulse"]) == 3 and len(b["centre_of_mass"]) == 3
    assert 0 <= b["z_min"] < b["z_max"] <= 1e-3 + 1e-9
    assert summ["momentum_error"] < 1e-12  # the wall impulse balances the momentum to round-off


def test_restart_of_a_quarter_model_is_bit_for_bit(tmp_path, monkeypatch):
    """A coarse 3D quarter Taylor bar (two symmetry planes, a wall) killed after a checkpoint and restarted
    equals the uninterrupted run, every state array and the history bit for bit (tests/test_restart.py)."""
    from pathlib import Path

    from test_restart import ckpt_contents, kill_after_checkpoint
    from warp_impact.cli import main

    scene = str(Path(__file__).resolve().parents[1] / "scenarios" / "taylor_steel_3d.toml")
    args = [scene, "--set", "body.bar.spacing=1.27e-3", "--set", "scene.end_time=1.2e-6", "--set",
            "output.every=0.4e-6", "--set", "output.history_every=0.1e-6", "--checkpoint-every", "0.3e-6",
            "--quiet", "--device", "cpu"]
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["run", "--out", str(a)] + args) == 0
    with monkeypatch.context() as m:
        kill_after_checkpoint(m)
        assert main(["run", "--out", str(b)] + args) == 130
    assert main(["run", "--restart", str(b / "checkpoint.h5")] + args) == 0
    (xa, _, aa), (xb, _, ab) = ckpt_contents(a / "checkpoint.h5"), ckpt_contents(b / "checkpoint.h5")
    assert aa["steps"] == ab["steps"] and xa["particles/x"].shape[1] == 3
    for k in xa:
        assert xa[k].tobytes() == xb[k].tobytes(), k
    assert (a / "history.csv").read_text() == (b / "history.csv").read_text()


def test_a_fault_names_the_particle_at_its_3d_position(device):
    """A fault message places the particle in x, y, z (a 3D run that stops must say where, as a 2D one does)."""
    s = Solver(box3(), device)
    i = 5
    k = np.zeros(kc.N_COUNTERS, dtype=np.int64)
    k[kc.FAULT], k[kc.FAULT_PARTICLE], k[kc.FAULT_CELL], k[kc.FAULT_NODE] = kc.FAULT_NONFINITE, i, -1, -1
    msg = s.fault_message(np.zeros(kc.N_CLOCK), k)
    x = s.p.x.numpy()[i]
    assert f"particle {i} at x = ({x[0]:.6g}, {x[1]:.6g}, {x[2]:.6g}) m" in msg, msg
