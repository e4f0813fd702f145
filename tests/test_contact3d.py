"""Contact between SPH bodies in 3D ([scene] geometry = "3d", [[contact]] normal = "penalty";
kernels/contact3d.py, warp_impact/contact.py: ContactSet3D): momentum and angular momentum to round-off in an
oblique collision, the springs' force the exact gradient of their energy, the energy of an elastic sphere-on-block
rebound, the contact across symmetry planes (a quarter model against the full one), a 3D slab against the 2D
plane-strain penalty run, and the refusals. Small scenes, float64 (the 3D kernel variant of tests/test_sph3d.py)."""

import numpy as np
import pytest

from contact_scenes import steel_scene
from sph_scenes import rect
from warp_impact.kernels import clock as kc
from warp_impact.scene import SceneError
from warp_impact.solver import Solver

NU0 = 80e9 * 2.0 / 3.0  # the bulk modulus of Poisson's ratio 0 with G = 80 GPa (tests/test_contact.py)
PENALTY = dict(bodies=["a", "b"], normal="penalty")
NO_AV = {"linear": 0.0, "quadratic": 0.0}  # an elastic test without the viscosity's dissipation


def box(origin, size):
    return {"type": "box", "origin": list(origin), "size": list(size)}


def scene3(bodies, contact=PENALTY, planes=(), end_time=2e-6, cfl=0.3, viscosity=None, **kw):
    """A 3D steel scene (tests/contact_scenes.py: steel_scene) with symmetry planes [(point, normal)]."""
    s = steel_scene(bodies, geometry="3d", contacts=contact, end_time=end_time, cfl=cfl, **kw)
    for k, (point, normal) in enumerate(planes):
        s.boundary("symmetry", name=f"sym{k}", point=list(point), normal=list(normal))
    if viscosity is not None:
        s.numerics(artificial_viscosity=viscosity)
    return s


def energy(t):
    return float((t[:, kc.TOT_KE] + t[:, kc.TOT_IE]).sum())


def momenta(s):
    """(momentum, angular momentum about the origin, the scales sum |m v| and sum m |x| |v|) of the particles."""
    m, x, v = s.p.mass.numpy()[:, None], s.p.x.numpy(), s.p.v.numpy()
    return ((m * v).sum(0), (m * np.cross(x, v)).sum(0), float(np.abs(m * v).sum()),
            float((m[:, 0] * np.linalg.norm(x, axis=1) * np.linalg.norm(v, axis=1)).sum()))


def contact_forces(s):
    """The springs' forces on the particles at the current positions (the grid rebuilt there; the stop's hold
    lifted, so that the penalty stage acts, then put back)."""
    c = s.clock.numpy()
    stop = c[kc.T_STOP]
    c[kc.T_STOP] = 1.0
    s.clock.assign(c)
    s.stage("sph_neighbours").launch()
    if s.mirror is not None:
        s.stage("sph_mirror").launch()
        s.stage("sph_neighbours").launch()
    s.p.acc.zero_()
    s.contact.launch_penalty()
    c[kc.T_STOP] = stop
    s.clock.assign(c)
    return s.p.acc.numpy() * s.p.mass.numpy()[:, None]


def oblique_pair():
    """Two 1 mm steel cubes (64 particles each) meeting off-centre with a tangential velocity: the contact
    turns them (angular momentum moves between orbital and spin)."""
    sp = 0.25e-3
    return [dict(name="a", method="sph", shape=box((0.0, 0.0, 0.0), (1e-3,) * 3), spacing=sp,
                 velocity=(0.0, -100.0, 30.0)),
            dict(name="b", method="sph", shape=box((0.3e-3, -1.01e-3, 0.2e-3), (1e-3,) * 3), spacing=sp,
                 velocity=(20.0, 100.0, 0.0))]


def test_oblique_collision_conserves_momentum_and_angular_momentum(device):
    """Central pair forces, the same floating-point operations from either side (kernels/contact3d.py): at a
    state in contact the springs' forces add to zero and so do their moments, to round-off (measured 5.4e-17 of
    sum |F| and 5.8e-17 of sum |x| |F|); over the whole collision (the SPH forces too) momentum and angular
    momentum are kept to round-off (measured 7.2e-17 of sum |m v| and 3.0e-16 of sum m |x| |v|), while the
    contact moved more than a tenth of a body's momentum."""
    sc = scene3(oblique_pair()).resolved()
    s = Solver(sc, device=device)
    assert [st.name for st in s.stages if "contact" in st.name] == ["contact_penalty", "contact_passes"]
    p0, l0, _, _ = momenta(s)
    pa0 = s.body_totals()[0, [kc.TOT_PX, kc.TOT_PY, kc.TOT_PZ]]
    s.advance_to(0.2e-6)  # in contact: the forces alone
    f = contact_forces(s)
    x = s.p.x.numpy()
    assert np.abs(f).sum() > 0.0
    assert np.abs(f.sum(0)).max() < 1e-14 * np.abs(f).sum()  # round-off
    torque = np.cross(x, f).sum(0)
    assert np.abs(torque).max() < 1e-14 * (np.linalg.norm(x, axis=1) * np.linalg.norm(f, axis=1)).sum()
    s.advance_to(2e-6)
    p1, l1, p_scale, l_scale = momenta(s)
    pa1 = s.body_totals()[0, [kc.TOT_PX, kc.TOT_PY, kc.TOT_PZ]]
    assert np.linalg.norm(pa1 - pa0) > 0.1 * np.linalg.norm(pa0)  # they did collide
    assert np.abs(p1 - p0).max() < 1e-14 * p_scale  # round-off over the run
    assert np.abs(l1 - l0).max() < 1e-13 * l_scale


def test_verlet_lists_give_the_same_contact(device):
    """[numerics] neighbour_skin = 0.3: the contact reads the Verlet grid as built (its query radius widened by
    the skin, ContactSet3D.bind), the totals read it without a build: the oblique collision's bodies' momenta and
    energies equal the run with a build every step to 1e-9 (round-off of sums in another order; measured
    5.2e-15, with one build in 80 steps: the whole collision on the first grid)."""
    out = []
    for skin in (0.0, 0.3):
        s = Solver(scene3(oblique_pair()).numerics(neighbour_skin=skin).resolved(), device=device)
        t0 = s.body_totals()
        s.advance_to(1e-6)
        out.append((s.body_totals(), s.stage("sph_neighbours").n_builds(), s.steps(), t0))
    (a, _, _, a0), (b, builds, steps, b0) = out
    assert builds < steps / 2
    assert np.array_equal(a0, b0)
    slots = [kc.TOT_PX, kc.TOT_PY, kc.TOT_PZ, kc.TOT_KE, kc.TOT_IE]
    scale = np.abs(a[:, slots]).max(axis=0)
    assert (np.abs(a[:, slots] - b[:, slots]) <= 1e-9 * scale).all(), (a[:, slots], b[:, slots])


def sphere_on_block(quarter=True, speed=100.0):
    """A steel ball (1 mm across, 8 particles) dropped on a block (2 x 0.5 x 2 mm), elastic; quarter=True: the
    quarter model on the symmetry planes x = 0 and z = 0 (326 particles), else the full model (1304)."""
    sp, r = 0.125e-3, 0.5e-3
    lo, size = ((0.0, -0.5e-3, 0.0), (1e-3, 0.5e-3, 1e-3)) if quarter else ((-1e-3, -0.5e-3, -1e-3),
                                                                             (2e-3, 0.5e-3, 2e-3))
    bodies = [dict(name="a", method="sph", shape={"type": "sphere", "center": [0.0, r + 0.02e-3, 0.0], "radius": r},
                   spacing=sp, velocity=(0.0, -speed, 0.0)),
              dict(name="b", method="sph", shape=box(lo, size), spacing=sp, velocity=(0.0, 0.0, 0.0))]
    planes = [((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)), ((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))] if quarter else ()
    return bodies, planes


def rebound_energy(cfl, end_time=1.6e-6, device="cpu"):
    bodies, planes = sphere_on_block()
    sc = scene3(bodies, planes=planes, end_time=end_time, cfl=cfl, viscosity=NO_AV).resolved()
    s = Solver(sc, device=device)
    t0 = s.body_totals()
    s.advance_to(end_time)
    t = s.body_totals()
    return energy(t) / energy(t0) - 1.0, t


def test_sphere_rebounds_from_block_with_its_energy(device):
    """The elastic ball at 100 m/s rebounds (its momentum reverses by 1.6 us) with the total energy, the springs'
    potential counted in the internal energy, kept within 0.1 % (measured +1.9e-4 at cfl 0.3, +1.2e-4 at 0.15;
    the 2D penalty SPH bars of tests/test_contact.py keep it within the same 0.1 %)."""
    err, t = rebound_energy(0.3, device=device)
    assert t[0, kc.TOT_PY] > 0.0  # rebounded
    assert abs(err) < 1e-3, err  # regression bound: the 2D penalty bars' 0.1 % (measured +1.9e-4)


@pytest.mark.xfail(strict=True, reason="the energy error does not fall as dt^2: measured +1.94e-4 at cfl 0.3 and "
                   "+1.19e-4 at 0.15 (ratio 1.6; +9.4e-5 at 0.075), the same in the full model; the springs' "
                   "force is the exact gradient of their energy (test_penalty_force_is_the_gradient_of_its_energy) "
                   "and the 2D penalty SPH bars show the same order (AV off: +8.1e-4, +3.1e-4, +1.4e-4 at cfl "
                   "0.3 / 0.15 / 0.075), as does one 2D SPH bar without any contact whose halves start at +-20 m/s "
                   "(+1.5e-3, +6.6e-4, +3.1e-4): a part that goes as dt of the SPH step's energy after an impact, "
                   "not of the contact")
def test_rebound_energy_error_is_second_order_in_dt():
    """Halving dt divides the leapfrog's energy error by 4 (criterion: at least 3)."""
    e1, _ = rebound_energy(0.3)
    e2, _ = rebound_energy(0.15)
    assert abs(e2) < abs(e1) / 3.0, (e1, e2)


def test_penalty_force_is_the_gradient_of_its_energy(device):
    """The springs' energy (the totals' penalty_energy3, half of each pair to each side) against the force on the
    most loaded particle (a corner particle near both planes: pairs with images too) by central differences
    (h = 1e-10 m): equal to 1e-6 of |F| (the differences' truncation and round-off; measured 4.5e-11), so the
    energy the totals count is the potential whose forces the leapfrog integrates."""
    bodies, planes = sphere_on_block()
    sc = scene3(bodies, planes=planes, end_time=0.5e-6, viscosity=NO_AV).resolved()
    s = Solver(sc, device=device)
    s.advance_to(0.5e-6)

    def springs():
        s.totals.zero_()
        s.contact.penalty_totals(s.totals_plan, s.totals, kc.TOT_IE, "particles")
        return float(s.totals.numpy()[:, kc.TOT_IE].sum())

    f = contact_forces(s)
    i = int(np.argmax(np.linalg.norm(f, axis=1)))
    x0 = s.p.x.numpy().copy()
    h = 1e-10
    for ax in range(3):
        e = []
        for sign in (1.0, -1.0):
            x = x0.copy()
            x[i, ax] += sign * h
            s.p.x.assign(x)
            e.append(springs())
        assert abs(-(e[0] - e[1]) / (2 * h) - f[i, ax]) < 1e-6 * np.linalg.norm(f[i]), (ax, e, f[i])
    s.p.x.assign(x0)


def test_quarter_model_contact_equals_the_full_model(device):
    """The penalty pairs include the images of the symmetry planes (the neighbour grid's candidates): the quarter
    model of the ball on the block equals the full model (its momentum 4 x the quarter's, its energy too) to
    1e-9 (round-off carried over 0.8 us, the sums' order differs; measured 1.5e-15 momentum, 3.2e-15 kinetic,
    1.1e-15 internal energy)."""
    out = []
    for quarter in (True, False):
        bodies, planes = sphere_on_block(quarter)
        sc = scene3(bodies, planes=planes, end_time=0.8e-6, viscosity=NO_AV).resolved()
        s = Solver(sc, device=device)
        s.advance_to(0.8e-6)
        out.append(s.body_totals())
    q, full = out
    for slot in (kc.TOT_PY, kc.TOT_KE, kc.TOT_IE):
        assert np.allclose(4.0 * q[:, slot], full[:, slot], rtol=1e-9, atol=0.0), (slot, q[:, slot], full[:, slot])
    assert q[0, kc.TOT_IE] > 1e-3 * q[0, kc.TOT_KE]  # the springs and the bodies are loaded


def test_steps_launch_only_their_contact_kernels(device):
    """The 3D penalty pair's step: the SPH stages and the springs' one kernel (no effective masses, gather, grid
    or pass; the neighbour grid is the SPH stage's); a 2D SPH penalty pair's step launches the 2D kernels of
    before and builds nothing of kernels/contact3d.py."""
    from contact_scenes import bars
    from test_stages import launched

    s = Solver(scene3(oblique_pair()).resolved(), device=device)
    assert launched(s) == ["shape_strain_stress", "forces", "penalty_force3", "choose_dt", "integrate", "commit_dt"]
    s = Solver(bars("sph", "sph", end_time=2e-8, contact=dict(bodies=["left", "right"], normal="penalty")),
               device=device)
    assert launched(s) == ["shape_strain_stress", "forces", "effective_mass", "gather_particles", "penalty_force",
                           "choose_dt", "integrate", "commit_dt"]
    assert not hasattr(s.contact, "n_real")  # the 2D contact set


def test_refusals():
    """What 3D contact does not do stops at load with a SceneError naming the key: the kinematic normal (the
    default), a pair without a [[contact]], friction, heat across the contact, a bond."""
    bodies = oblique_pair()
    cases = [(dict(bodies=["a", "b"]), 'key "normal": expected "penalty"'),
             ((), r'\[physics\]: key "contact".*normal = "penalty" for bodies "a" and "b"'),
             (dict(PENALTY, friction=0.2), 'key "friction"'),
             (dict(PENALTY, heat="perfect"), 'key "heat"'),
             (dict(PENALTY, bond={"plastic_strain": 0.1, "tensile_strength": 1e8}), 'key "bond"')]
    for contact, words in cases:
        with pytest.raises(SceneError, match=words):
            scene3(bodies, contact=contact).resolved()
    scene3(bodies, contact=(), contact_mode="off").resolved()  # no contact: as before


def bars_2d_3d(dim, speed=20.0, device="cpu"):
    """The elastic bars of tests/test_contact.py (Poisson's ratio 0, 4 x 1 mm, 32 x 8 particles, closing at
    2 x 20 m/s, 2.6 L / c_p) with penalty contact; dim = 3: a slab of them, 2 particles deep on the symmetry
    plane z = 0 (4 deep in all). With Poisson's ratio 0 plane strain and plane stress coincide and a free face
    carries no stress across the depth: the 3D slab's answer is the plane-strain one."""
    L, W, sp = 4e-3, 1e-3, 0.125e-3
    c_p = ((NU0 + 4.0 / 3.0 * 80e9) / 7800.0) ** 0.5
    if dim == 2:
        shapes = rect(-L, 0.0, L, W), rect(0.0, 0.0, L, W)
        v = (speed, 0.0), (-speed, 0.0)
    else:
        shapes = box((-L, 0.0, 0.0), (L, W, 2 * sp)), box((0.0, 0.0, 0.0), (L, W, 2 * sp))
        v = (speed, 0.0, 0.0), (-speed, 0.0, 0.0)
    bodies = [dict(name=n, method="sph", shape=sh, spacing=sp, velocity=vv) for n, sh, vv in zip("ab", shapes, v)]
    s = steel_scene(bodies, geometry="3d" if dim == 3 else "plane_strain", contacts=PENALTY,
                    end_time=2.6 * L / c_p, bulk=NU0)
    if dim == 3:
        s.boundary("symmetry", name="front", point=[0.0, 0.0, 0.0], normal=[0.0, 0.0, 1.0])
    sc = s.resolved()
    solver = Solver(sc, device=device)
    solver.prime()
    t0 = solver.body_totals()
    solver.advance_to(sc.scene.end_time)
    t = solver.body_totals()
    return t[:, kc.TOT_PX] / t[:, kc.TOT_MASS], energy(t) / energy(t0) - 1.0


def test_slab_matches_plane_strain_bars(device):
    """The 3D slab of the bars against the 2D plane-strain penalty run: the rebound velocities within 1 % of the
    impact speed (tolerance: a fifth of what the discretisation loses to the ringing, the 2D bars rebound at 0.946
    of the impact speed where the continuum gives 1; measured 19.057 against 18.928 m/s, 0.65 %) and both energies
    within 0.1 % (measured +2.8e-4 and +2.5e-4)."""
    v2, e2 = bars_2d_3d(2, device=device)
    v3, e3 = bars_2d_3d(3, device=device)
    assert abs(e2) < 1e-3 and abs(e3) < 1e-3, (e2, e3)  # regression bound (measured +2.8e-4, +2.5e-4)
    assert np.abs(v3 - v2).max() < 0.01 * 20.0, (v2, v3)


def oblique_run(half: bool, angle_deg: float, spacing: float, device="cpu"):
    """scenarios/oblique_cu.toml at `angle_deg` from the normal and `spacing`, float64, as its half model (the
    scene file) or the full model (the substrate mirrored across z = 0, no symmetry plane): (flattening along x
    in the plane of incidence, across it along z, the particle's mass-weighted 99th-percentile temperature, its
    centre-of-mass velocity (vx, vy) in the plane of incidence), all at the end, from the state and totals."""
    import dataclasses
    from pathlib import Path

    from warp_impact.scene import load_scene

    th = np.radians(angle_deg)
    sets = [f"body.p.spacing={spacing}", f"body.s.spacing={spacing}", "scene.precision=float64", "output.every=0",
            f"body.p.velocity=[{float(500.0 * np.sin(th))!r}, {float(-500.0 * np.cos(th))!r}, 0.0]"]
    if not half:
        sets.append('body.s.shape={type="box", origin=[-25e-6, -20e-6, -30e-6], size=[80e-6, 20e-6, 60e-6]}')
    sc = load_scene(Path(__file__).resolve().parent.parent / "scenarios" / "oblique_cu.toml", sets)
    if not half:
        sc = dataclasses.replace(sc, boundaries=())
    s = Solver(sc, device=device)
    s.advance_to(sc.scene.end_time)
    t = s.body_totals()
    b, x, m, temp = s.p.body.numpy(), s.p.x.numpy(), s.p.mass.numpy(), s.p.temp.numpy()
    p = b == 0
    d = 20e-6  # the particle's diameter
    flat_x = (x[p, 0].max() - x[p, 0].min() + spacing) / d
    # across: the half model's extent is the half's, from the plane (its particles' cubes reach z = 0)
    flat_z = (2.0 * (x[p, 2].max() + 0.5 * spacing) if half else x[p, 2].max() - x[p, 2].min() + spacing) / d
    o = np.argsort(temp[p])
    w = np.cumsum(m[p][o]) / m[p].sum()
    t99 = float(temp[p][o][np.searchsorted(w, 0.99)])
    v = t[0, [kc.TOT_PX, kc.TOT_PY]] / t[0, kc.TOT_MASS]
    return np.array([flat_x, flat_z, t99, v[0], v[1]])


@pytest.mark.slow
def test_oblique_half_model_equals_full_model(device):
    """scenarios/oblique_cu.toml (copper on copper, 500 m/s, 45 degrees from the normal, 40 ns) at 10 particles
    across the particle's diameter (spacing 2 um): the half model on the plane of incidence equals the full
    model within 1 % (issue 19) in the flattening along and across the plane of incidence, the mass-weighted
    99th-percentile temperature and the rebound velocity (the particle's centre of mass, in the plane; relative
    to the impact speed). Measured (this CPU, 163 s): flattening 1.429255 along, 1.357922 across, T99 655.077 K,
    velocity (225.960, -89.408) m/s, the half model within 2.1e-9 of the full one in every figure (the same sums
    in another order); at 8 across and 30 degrees within 3e-6."""
    half = oblique_run(True, 45.0, 2.0e-6, device)
    full = oblique_run(False, 45.0, 2.0e-6, device)
    rel = np.abs(half - full) / np.array([full[0], full[1], full[2], 500.0, 500.0])
    assert rel.max() < 0.01, (half.tolist(), full.tolist(), rel.tolist())
