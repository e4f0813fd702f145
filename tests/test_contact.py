"""Sliding contact between bodies (kernels/contact.py, warp_impact/contact.py)."""

import numpy as np
import pytest

from contact_scenes import bars, rect, steel_scene, two_bodies
from warp_impact.contact import boundary_loops, max_mesh_penetration, penetration, signed_clearance
from warp_impact.kernels import clock as kc
from warp_impact.scene import SceneError
from warp_impact.solver import SimulationFault, Solver

PAIRS = [("wilkins", "wilkins"), ("sph", "sph"), ("sph", "wilkins")]
CARRIED = dict(bodies=["left", "right"], sph_mass="carried")  # the default, said out loud
NU0 = 80e9 * 2.0 / 3.0  # bulk modulus giving Poisson's ratio 0 with G = 80 GPa: a 1D impact


def run_to_end(scene, device="cpu", stops=1):
    s = Solver(scene, device=device)
    s.prime()
    t0 = s.body_totals()
    for k in range(1, stops + 1):
        s.advance_to(scene.scene.end_time * k / stops)
    return s, t0, s.body_totals()


def energy(t):
    return float((t[:, kc.TOT_KE] + t[:, kc.TOT_IE]).sum())


def wall_rebound(method, spacing, length=4e-3, width=1e-3, speed=20.0, device="cpu"):
    """The same bar against a rigid wall: by symmetry, the collision of two identical bars."""
    c_p = ((NU0 + 4.0 / 3.0 * 80e9) / 7800.0) ** 0.5
    bar = dict(name="bar", method=method, shape=rect(0.0, 0.0, length, width), spacing=spacing,
               velocity=(-speed, 0.0))
    sc = steel_scene([bar], end_time=2.6 * length / c_p, bulk=NU0)
    sc = sc.boundary("rigid_wall", point=[0.0, 0.0], normal=[1.0, 0.0]).resolved()
    _, t0, t = run_to_end(sc, device)
    return t[0, kc.TOT_PX] / t[0, kc.TOT_MASS], energy(t) / energy(t0)


@pytest.mark.parametrize("pair", PAIRS, ids=["-".join(p) for p in PAIRS])
def test_rebound_matches_the_rigid_wall(pair, device):
    """Two identical elastic bars closing at 2 v are, by symmetry, one bar hitting a rigid wall at v: the
    contact must give the wall's rebound velocity (within 2 %) and energy (within 1 %), conserve momentum
    to round-off and keep the two bars' velocities equal and opposite. A mixed SPH-mesh pair lies between
    its two methods' wall results."""
    sc = bars(*pair, bulk=NU0, contact=CARRIED if "sph" in pair else ())
    _, t0, t = run_to_end(sc, device)
    v = t[:, kc.TOT_PX] / t[:, kc.TOT_MASS]
    p0 = abs(t0[0, kc.TOT_PX])
    assert abs(t[:, kc.TOT_PX].sum()) < 1e-12 * p0  # round-off (float64 sums)
    assert v[0] < 0 < v[1] and abs(v[0] + v[1]) < 1e-9 * abs(v[0])  # bounced apart, symmetric (round-off, room)
    e = energy(t) / energy(t0)
    refs = {m: wall_rebound(m, 0.125e-3, device=device) for m in set(pair)}
    lo, hi = min(r[0] for r in refs.values()), max(r[0] for r in refs.values())
    # criterion (docstring; measured 0.4 %, docs/validation/contact.md)
    assert lo - 0.02 * 20.0 <= v[1] <= hi + 0.02 * 20.0
    e_lo, e_hi = min(r[1] for r in refs.values()), max(r[1] for r in refs.values())
    assert e_lo - 0.01 <= e <= e_hi + 0.01  # criterion (docstring; measured 0.2 %, docs/validation/contact.md)


@pytest.mark.slow
@pytest.mark.parametrize("pair", PAIRS, ids=["-".join(p) for p in PAIRS])
def test_rebound_energy_fine(pair):
    """At 128 cells along each bar the kinematic (inelastic) contact loses under 1 % of the energy and the
    bars leave with at least 95 % of their impact speed (measured 97.1 / 95.7 / 96.3 %; the rest rings on
    as elastic vibration, as in the rigid-wall case)."""
    sc = bars(*pair, bulk=NU0, spacing=0.0625e-3, length=8e-3, width=0.5e-3,
              contact=CARRIED if "sph" in pair else ())
    _, t0, t = run_to_end(sc)
    assert energy(t) / energy(t0) > 0.99  # criterion (docstring)
    assert -t[0, kc.TOT_PX] / t[0, kc.TOT_MASS] > 0.95 * 20.0  # criterion (docstring: measured 97.1 / 95.7 / 96.3 %)


def test_mesh_nodes_on_an_sph_master_bounce(device):
    """``master`` = the SPH bar: the mesh bar's boundary nodes are the slaves of the SPH surface (the
    Wilkins-on-SPH path). On the smooth surface (tangent planes, the default) the bars bounce apart: momentum
    to round-off, no overlap of the bars' extents (the SPH extent includes the half spacing), no energy
    gain. Measured: rebound 17.3 m/s (the walls: SPH 17.96, Wilkins 18.70), energy 0.943. On the union of
    disks (``sph_surface = "disks"``) the nodes, which have no radius, slip through the dips between the
    disks and the bars pass through each other, both keeping their 20 m/s."""
    sc = bars("wilkins", "sph", bulk=NU0, contact=dict(bodies=["left", "right"], master="right"))
    _, t0, t = run_to_end(sc, device, stops=4)
    v = t[:, kc.TOT_PX] / t[:, kc.TOT_MASS]
    assert abs(t[:, kc.TOT_PX].sum()) < 1e-12 * abs(t0[0, kc.TOT_PX])  # round-off (float64 sums)
    assert v[0] < -0.5 * 20.0 and v[1] > 0.5 * 20.0, v
    # no overlap but 1 % of the spacing (the punch tests' criterion)
    assert t[0, kc.TOT_XMAX] <= t[1, kc.TOT_XMIN] + 0.01 * 0.125e-3
    assert energy(t) <= energy(t0) * (1 + 1e-9)  # physics: the kinematic contact only removes energy (1e-9: round-off)


def test_effective_mass_contact_moves_the_carried_momentum(device):
    """sph_mass = "effective" (the study's inertia) exchanges impulses with the effective masses; the scheme
    conserves the carried momentum, which then drifts by J (rho V / M - 1): measured, not hidden."""
    sc = bars("sph", "wilkins", bulk=NU0, contact=dict(CARRIED, sph_mass="effective"))
    _, t0, t = run_to_end(sc, device)
    assert abs(t[:, kc.TOT_PX].sum()) > 0.05 * abs(t0[0, kc.TOT_PX])


def punch(mode, corner, master="", device="cpu", until_fault=False):
    """The deepest mesh penetration over the run, in spacings (until_fault: up to a fault, if one stops it)."""
    sp = 0.25e-3
    block = dict(name="block", method="wilkins", shape=rect(-4e-3, -2e-3, 8e-3, 2e-3), spacing=sp,
                 velocity=(0.0, 0.0))
    if mode == "edge":
        shape = rect(-1e-3, 0.0, 2e-3, 1.5e-3)
    else:  # a square standing on a corner
        shape = {"type": "polygon", "vertices": [[0.0, 0.0], [1e-3, 1e-3], [0.0, 2e-3], [-1e-3, 1e-3]]}
    body = dict(name="punch", method="wilkins", mesh="triangle" if mode == "corner" else "quad", shape=shape,
                spacing=sp, velocity=(0.0, -100.0))
    contact = dict(bodies=["punch", "block"], corner=corner)
    if master:
        contact["master"] = master
    sc = two_bodies(body, block, end_time=1e-6, contact=contact,
                    strength={"type": "perfectly_plastic", "yield_stress": 0.5e9})
    s = Solver(sc, device=device)
    s.prime()
    worst = 0.0
    for k in range(1, 11):
        try:
            s.advance_to(sc.scene.end_time * k / 10)
        except SimulationFault:
            if not until_fault:
                raise
            break
        worst = max(worst, max_mesh_penetration(s))
    return worst / sp


@pytest.mark.parametrize("mode", ["edge", "corner"])
def test_punch_does_not_penetrate(mode, device):
    """A punch pressed edge-first or corner-first into a block (symmetric two-pass contact, the default):
    no boundary node ends a step deeper than 1 % of the spacing inside the other body."""
    assert punch(mode, "study", device=device) < 0.01  # criterion (docstring; the hard cases' too)


def test_corner_fix_catches_what_johnson_misses(device):
    """One pass, the block's surface as master: the punch's corner, sitting over a master node, projects onto
    neither neighbouring segment in Johnson's original rule and sinks in; the corner rule catches it."""
    assert punch("corner", "study", master="block", device=device) < 0.01  # criterion, as above
    # Johnson's rule lets the corner sink in (measured 1.12 spacings at 0.4 us); the block's cells crushed under it
    # then stop the run (time step collapse at 0.65 us, since the Wilkins q of a cell compressed across its
    # thickness takes that thickness, not sqrt(A)): the penetration up to the stop
    assert punch("corner", "johnson", master="block", device=device, until_fault=True) > 1.0


def test_particles_on_a_substrate_never_interpenetrate(device):
    """Two SPH particles (disks) side by side hit a Wilkins substrate at 400 m/s and squeeze against each other
    (plane strain; the disks touch each other and the substrate with their particles' surfaces): no particle of one disk comes closer to a particle of the other than the sum of their
    radii (less 1 % of a spacing), and no particle's surface gets below the substrate's surface."""
    sp = 0.5e-6
    disk = lambda x: {"type": "disk", "center": [x, 5.0e-6], "radius": 5.0e-6}
    bodies = [dict(name="p1", method="sph", shape=disk(-5.0e-6), spacing=sp, velocity=(0.0, -400.0)),
              dict(name="p2", method="sph", shape=disk(5.0e-6), spacing=sp, velocity=(0.0, -400.0)),
              dict(name="substrate", method="wilkins", shape=rect(-15e-6, -8e-6, 30e-6, 8e-6), spacing=sp)]
    sc = steel_scene(bodies, end_time=10e-9, strength={"type": "perfectly_plastic", "yield_stress": 1.0e9},
                     contacts=dict(CARRIED, bodies=["p1", "substrate"])).resolved()
    s = Solver(sc, device=device)
    s.prime()
    r = float(s.p.half_spacing.numpy()[0])
    for k in range(1, 6):
        s.advance_to(sc.scene.end_time * k / 5)
        x, body = s.p.x.numpy(), s.p.body.numpy()
        d = np.linalg.norm(x[body == 0][:, None] - x[body == 1][None], axis=2)
        assert d.min() > 2 * r - 0.01 * sp  # criterion (docstring: 1 % of a spacing)
        loops = boundary_loops(s)
        depth = penetration(x, loops[2])  # particle centres inside the substrate
        assert depth.max() == 0.0
        # a particle's surface (half a spacing out) may touch the substrate, not sink into it
        assert signed_clearance(x, loops[2]).min() > r - 0.01 * sp  # criterion (1 % of a spacing)


def test_contact_scene_errors():
    """[[contact]] is validated before anything runs: unknown bodies, a master outside the pair, a pair twice."""
    a = dict(name="left", method="wilkins", shape=rect(-1e-3, 0, 1e-3, 1e-3), spacing=0.25e-3, velocity=(1, 0))
    b = dict(name="right", method="wilkins", shape=rect(0, 0, 1e-3, 1e-3), spacing=0.25e-3, velocity=(-1, 0))
    lr = ["left", "right"]
    bad = [
        ([dict(bodies=["left", "nobody"])], 'key "bodies"'),
        ([dict(bodies=["left", "left"])], 'two different body names'),
        ([dict(bodies=lr, master="x")], 'key "master"'),
        ([dict(bodies=lr, corner="sharp")], 'key "corner"'),
        ([dict(bodies=lr), dict(bodies=["right", "left"])], "a pair not given"),
        ([dict(bodies=lr, friction=-1)], 'key "friction"'),
    ]
    for extra, words in bad:
        with pytest.raises(SceneError, match=words):
            two_bodies(a, b, contact=extra)


def test_one_body_has_no_contact_pass(device):
    """A scene with one body builds no contact set: nothing allocated, nothing launched."""
    from sph_scenes import block_scene
    s = Solver(block_scene(method="wilkins"), device=device)
    assert s.contact is None and s.p is None


@pytest.mark.parametrize("mu", [0.0, 0.2])
def test_oblique_impact_obeys_coulomb(mu, device):
    """A block hits a substrate obliquely (vx = 50, vy = -50 m/s). Frictionless, the tangential impulse comes only
    from the slopes of the dent the block's corners press (under 1 % of the normal impulse); with friction
    mu it is not zero and stays within Coulomb's bound mu times the normal impulse (each contact's
    friction impulse is capped at mu J_n; the dent's slopes add their own small share)."""
    block = dict(name="block", method="wilkins", shape=rect(-1e-3, 0.0, 2e-3, 1e-3), spacing=0.25e-3,
                 velocity=(50.0, -50.0))
    sub = dict(name="substrate", method="wilkins", shape=rect(-4e-3, -2e-3, 8e-3, 2e-3), spacing=0.25e-3)
    contact = dict(bodies=["block", "substrate"], friction=mu)
    sc = two_bodies(block, sub, end_time=0.5e-6, contact=contact)
    _, t0, t = run_to_end(sc, device)
    dpx = t[0, kc.TOT_PX] - t0[0, kc.TOT_PX]
    dpy = t[0, kc.TOT_PY] - t0[0, kc.TOT_PY]
    assert dpy > 0.1 * abs(t0[0, kc.TOT_PY])  # the substrate pushed the block back
    # round-off (measured 7e-16 / 4e-16)
    assert abs(t[:, kc.TOT_PX].sum() - t0[:, kc.TOT_PX].sum()) < 1e-12 * abs(t0[0, kc.TOT_PX])
    print(f"mu = {mu}: tangential / normal impulse = {-dpx / dpy:.4f}")
    if mu == 0.0:
        assert abs(dpx) < 0.01 * dpy  # physics: only the dent's slopes (docstring; measured 8.8e-4)
    else:
        # physics: Coulomb's bound plus the dent's share (measured 0.2012 at mu 0.2)
        assert 0.05 * mu * dpy < -dpx <= (mu + 0.01) * dpy


@pytest.mark.parametrize("methods", [("wilkins", "wilkins"), ("sph", "wilkins")], ids=["mesh-mesh", "sph-mesh"])
def test_axisymmetric_cylinders_conserve_axial_momentum(methods, device):
    """Two short cylinders collide on the axis (axisymmetric): axial momentum conserved to round-off, the
    mesh's axis nodes stay on the axis, and the pair of identical meshes stays mirror-symmetric to 1e-4 (not
    to round-off: the two passes run in sequence, the left body's points first)."""
    a = dict(name="left", method=methods[0], shape=rect(-2e-3, 0.0, 2e-3, 1e-3), spacing=0.25e-3,
             velocity=(100.0, 0.0))
    b = dict(name="right", method=methods[1], shape=rect(0.0, 0.0, 2e-3, 1e-3), spacing=0.25e-3,
             velocity=(-100.0, 0.0))
    sc = two_bodies(a, b, geometry="axisymmetric", end_time=0.5e-6,
                    strength={"type": "perfectly_plastic", "yield_stress": 0.3e9})
    s, t0, t = run_to_end(sc, device, stops=2)
    assert abs(t[:, kc.TOT_PX].sum()) < 1e-12 * abs(t0[0, kc.TOT_PX])  # round-off (float64 sums)
    # regression bound: the meshes still touch (m)
    assert t[1, kc.TOT_XMIN] - t[0, kc.TOT_XMAX] < 1e-9 or methods[0] == "sph"
    m = s.mesh
    axis = m.on_axis.numpy() != 0
    assert axis.any() and np.all(m.x.numpy()[axis, 1] == 0.0)
    if methods[0] == methods[1]:
        # regression bound (docstring: not round-off; measured 2.4e-5)
        assert abs(t[0, kc.TOT_YMAX] - t[1, kc.TOT_YMAX]) < 1e-4 * t[0, kc.TOT_YMAX]
        # regression bound (measured 6.7e-9)
        assert abs(t[0, kc.TOT_XMIN] + t[1, kc.TOT_XMAX]) < 1e-4 * t[1, kc.TOT_XMAX]


def test_float32_contact_matches_float64(device):
    """The contact kernels in float32 (positions float64, as everywhere) give the float64 rebound within
    0.5 % for an SPH body against a mesh."""
    v = {}
    for prec in ("float64", "float32"):
        _, _, t = run_to_end(bars("sph", "wilkins", bulk=NU0, precision=prec), device)
        v[prec] = t[1, kc.TOT_PX] / t[1, kc.TOT_MASS]
    assert abs(v["float32"] - v["float64"]) < 0.005 * abs(v["float64"])  # regression bound (measured 3.2e-5)


PENALTY = dict(bodies=["left", "right"], normal="penalty")


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_penalty_bars_bounce_elastically(device, precision):
    """``normal = "penalty"`` (kernels/contact.py: penalty_sum): two identical elastic SPH bars closing at 2 x 20
    m/s (Poisson's ratio 0: a 1D impact, 32 particles along each bar, 2.6 L / c_p). A conservative pair potential
    integrated by the leapfrog like the stress forces: the total (the springs' energy in the internal energy)
    is kept within 0.1 % at 10 stops (measured +0.025 %; the kinematic contact loses 3.5 %, its inelastic first
    touches, as on a rigid wall); momentum to round-off; the bars bounce apart with equal and opposite
    velocities (measured 0.946 of the impact speed, kinematic 0.898: the rest rings on in the bars); and the
    disks overlap by what the stiffness says, the contact stress rho c_p v over the springs' K / spacing (the
    two half-layers in series): 0.0132 spacing here, measured 0.0139 at its deepest (within 20 %)."""
    sc = bars("sph", "sph", bulk=NU0, contact=PENALTY, precision=precision)
    sp = 0.125e-3
    s = Solver(sc, device=device)
    assert s.contact.passes == []  # no kinematic pass: the pair acts through forces alone
    s.prime()
    t0 = s.body_totals()
    es, overlap = [], []
    for k in range(1, 11):
        s.advance_to(sc.scene.end_time * k / 10)
        es.append(energy(s.body_totals()) / energy(t0) - 1)
        x, b = s.p.x.numpy(), s.p.body.numpy()
        overlap.append(float(x[b == 0, 0].max() - x[b == 1, 0].min()) / sp + 1.0)
    t = s.body_totals()
    v = t[:, kc.TOT_PX] / t[:, kc.TOT_MASS]
    p0 = abs(t0[0, kc.TOT_PX])
    tol = 1e-12 if precision == "float64" else 1e-5  # round-off (float64 / float32 sums)
    assert abs(t[:, kc.TOT_PX].sum()) < tol * p0
    # equal and opposite: round-off carried over the run (1e3 x)
    assert v[0] < -0.9 * 20.0 and v[1] > 0.9 * 20.0 and abs(v[0] + v[1]) < 1e3 * tol * abs(v[0])
    assert max(abs(e) for e in es) < 1e-3, es  # criterion (docstring: measured +0.025 %)
    c_p = ((NU0 + 4.0 / 3.0 * 80e9) / 7800.0) ** 0.5
    expect = 7800.0 * c_p * 20.0 / NU0
    # physics: the springs' overlap (docstring: 0.0132 expected, 0.0139 measured)
    assert 0.8 * expect < max(overlap) < 1.2 * expect, (max(overlap), expect)


def test_penalty_is_refused_where_it_does_not_apply():
    """``normal = "penalty"``: friction, or a key of the kinematic correction (master, corner, sph_mass,
    sph_surface) with it stop at load, naming the key (with a mesh body: tests/test_penalty_mesh.py). The
    default builds nothing of it."""
    sph = dict(name="left", method="sph", shape=rect(-1e-3, 0, 1e-3, 1e-3), spacing=0.25e-3, velocity=(1, 0))
    mesh = dict(name="right", method="wilkins", shape=rect(0, 0, 1e-3, 1e-3), spacing=0.25e-3, velocity=(-1, 0))
    assert Solver(two_bodies(sph, mesh, contact=PENALTY), device="cpu").contact.penalty_on  # implemented now
    other = dict(mesh, method="sph")
    for extra, words in [(dict(friction=0.2), 'key "friction"'), (dict(master="left"), 'key "master": no master'),
                         (dict(corner="study"), 'key "corner"'), (dict(sph_mass="carried"), 'key "sph_mass"'),
                         (dict(sph_surface="disks"), 'key "sph_surface"'), (dict(normal="soft"), 'key "normal"')]:
        with pytest.raises(SceneError, match=words):
            two_bodies(sph, other, contact=dict(PENALTY, **extra))
    s = Solver(two_bodies(sph, other), device="cpu")
    assert not s.contact.penalty_on and not hasattr(s.contact, "stiffness")
