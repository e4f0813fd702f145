"""Contact between bodies: which pairs touch and how, the contact-point layout, the passes of a step.

Pairs. With ``[physics] contact = "auto"`` (or "on") every pair of bodies is
in contact, with "listed" only the pairs of ``[[contact]]`` entries (a coating's stream: the pairs that can
meet, warp_impact/buildup.py); a ``[[contact]]`` entry sets a pair's friction, corner treatment,
master and SPH inertia. Who is master (the surface), who is slave (the
points tested against it):
  - ``master = "name"``: one pass, the other body's points are the slaves;
  - default for an SPH body against a mesh body: the mesh is master and the
    SPH surface particles are the slaves (the study's coupling of SPH and
    Wilkins bodies);
  - default otherwise (mesh-mesh, SPH-SPH): symmetric, two passes per step,
    each body's points slaves of the other's surface in turn.
The kernels and the corner rules: kernels/contact.py.
A pair with ``normal = "penalty"`` has no pass: its springs act as forces at x^n (launch_penalty): between the
disks of two SPH bodies' particles, and with a mesh body from every slave point (both meshes' boundary nodes,
both ways; an SPH body's particles, one way) on the mesh's boundary segments (docs/methods.md: penalty contact).

Heat across contacts (``[[contact]] heat``): "perfect" (default when both bodies' materials conduct,
``physics.thermal`` on) or "none" (adiabatic). When some pair conducts, the contact stage ends with a
search for the facets in thermal contact (kernels/contact.py, step 5: a gap below a quarter of the larger
of the facet's and the feature's sizes), symmetric for every pair whatever its master; the conduction stage exchanges heat between them
(kernels/thermal.py: the series conductance of the two half-element layers). Otherwise nothing of it is
allocated or launched.

SPH master surface (``[[contact]] sph_surface``): "smooth" (default) makes each outer surface particle's
piece of the surface its tangent plane (kernels/contact.py: surface_normals, surface_planes), so that a flat
SPH surface is flat; "disks" keeps the union of disks of half a spacing, corrugated at the spacing (a
grazing SPH block on SPH was thrown up at 9 degrees by it; docs/validation/contact.md: the SPH contact surface).

SPH surface particles: those whose kernel support is cut, Shepard sum
S = sum_j W_ij A_j < SURFACE_BELOW. S is 1 inside a body on a regular
lattice (to 0.3 % at h = 1.3 spacing), about 0.5 on a flat free surface and
0.75-0.9 one row in; where S < 1 the effective mass (eq. 1.30) differs from
the carried mass, which is the study's meaning of "near the boundary". They
carry the smooth surface's normals and planes and the heat facets. Every
particle, surface or not, is a slave (tested against the other body's surface)
and a feature others can hit: particles pressed into a disordered contact
surface reach S >= 0.95 (up to 1.35 in the copper case at 16 across, 174 of
the 216 particles touching the other body by 4 ns), and with only the surface
particles as slaves those passed through the other body's surface (disks
overlapping by 0.996 spacing; docs/notes/2026-12-measurements.md: contact). Testing every particle costs
+37 % of the contact stage there (4.45 against 3.26 ms a step, 2454 particles,
CPU, launches not captured).

SPH inertia in contact (``sph_mass``): "carried" (default) uses rho V for
the particle's share of an impulse; "effective" uses M_m of eq. 1.30 (the
study's choice). The scheme conserves the carried momentum sum(rho V v)
exactly (kernels/sph.py); with effective masses a contact impulse J changes
it by J (rho V / M - 1), M / (rho V) being 1.21 on a flat surface row and 0.80
one row in: measured on the aluminium cylinders (5 mm spacing) a momentum
imbalance of 9 % of the total |P| and bodies 4.6 % (length) and 7.2 % (radius)
apart, against round-off and 1.3 % / 3.1 % with the carried masses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from .kernels import contact as kc
from .kernels.neighbors import auto_dims
from .scene import conductivity_scalar
from .stages.base import launch
from .state import np_scalar

SURFACE_BELOW = 0.95

# a facet is in thermal contact when its gap is below this fraction of the larger of its and its feature's sizes
# (particle spacing, segment length)
HEAT_GAP = 0.25


def search_radii(r_max: float, seg_max: float) -> tuple:
    """What the contact grid and its kernels take of a scene's sizes (r_max: the largest particle half spacing,
    seg_max: the longest mesh boundary segment), as the kernels see them (float32): cell and slave, gather, heat
    gather radii and the depth limit (ContactSet.__init__). A batch's scenes must agree on them."""
    reach = max(2.0 * r_max, seg_max + r_max)
    r_slave = 1.5 * reach
    return tuple(float(np.float32(v)) for v in (r_slave, r_slave + 1.5 * seg_max, r_slave + 2.25 * seg_max,
                                                0.99 * (r_slave + 2.25 * seg_max), max(2.0 * r_max, seg_max),
                                                2.0 * r_max * (1.0 + 1e-6)))


def contact_edges(e: np.ndarray, x: np.ndarray, axisym: bool) -> np.ndarray:
    """The mesh boundary edges a -> b that are contact surface (in axisymmetry the axis is a symmetry line)."""
    return e[~((x[e[:, 0], 1] == 0.0) & (x[e[:, 1], 1] == 0.0))] if axisym else e


def scene_search_radii(scene) -> tuple:
    """search_radii of a scene from its shapes (host, before any solver is built: batch.check): the largest
    particle half spacing and the longest boundary segment, as ContactSet finds them in the scene's run."""
    from . import geometry
    from .mesh import mesh_for_shape
    from .topology import MeshTopology

    axisym = scene.scene.geometry == "axisymmetric"
    f = np.float64 if scene.scene.precision == "float64" else np.float32
    r_max = seg_max = 0.0
    for b in scene.bodies:
        if b.method == "sph":
            ps = geometry.particles_for_shape(b.shape, b.spacing, axisym)
            r_max = max(r_max, float((0.5 * np.sqrt(ps.area)).astype(f).max()))
        else:
            m = mesh_for_shape(b.shape, b.spacing, b.mesh, axisym, f"body {b.name!r}")
            e = contact_edges(MeshTopology(m.cell_start, m.cell_nodes, m.n_nodes).boundary_edges, m.points, axisym)
            if len(e):
                seg_max = max(seg_max, float(np.linalg.norm(m.points[e[:, 1]] - m.points[e[:, 0]], axis=1).max()))
    return search_radii(r_max, seg_max)


def heat_on(scene, c) -> bool:
    """Does heat cross this pair's contact? `heat` = "perfect" / "none"; unset: perfect when conduction is on in
    both bodies' materials (the scene validator refuses "perfect" otherwise)."""
    if c.heat:
        return c.heat == "perfect"
    ths = [scene.material(scene.body(n).material).thermal for n in c.bodies]
    return bool(scene.physics.thermal) and all(conductivity_scalar(t) > 0 for t in ths)


def resolve_pairs(scene, body_scene=None):
    """{(i, j): Contact settings} for the body pairs in contact (i < j, body indices). body_scene: in a batch,
    the scene of each body: bodies of two scenes are never paired."""
    from .scene import Contact

    names = [b.name for b in scene.bodies]
    if scene.physics.contact == "off" or len(names) < 2:
        return {}
    given = {frozenset(c.bodies): c for c in scene.contacts}
    listed = scene.physics.contact == "listed"  # only the [[contact]] entries' pairs
    pairs = {}
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if listed and frozenset((names[i], names[j])) not in given:
                continue
            if body_scene is None or body_scene[i] == body_scene[j]:
                pairs[(i, j)] = given.get(frozenset((names[i], names[j])), Contact(bodies=(names[i], names[j])))
    return pairs


def role_tables(scene, pairs):
    """(role[2, B, B], corner[B, B], friction[B, B], sph_mass[B], smooth[B, B]) from the pair settings:
    role[p, s, f] = 1 when body s's points are slaves of body f's surface in pass p; smooth[s, f] = 1 when an
    SPH body f's surface is its particles' tangent planes for s (``sph_surface = "smooth"``)."""
    names = [b.name for b in scene.bodies]
    B = len(names)
    role = np.zeros((2, B, B), dtype=np.int32)
    corner = np.zeros((B, B), dtype=np.int32)
    friction = np.zeros((B, B))
    carried = np.zeros(B, dtype=bool)
    smooth = np.zeros((B, B), dtype=np.int32)
    for (i, j), c in pairs.items():
        mi, mj = scene.bodies[i].method, scene.bodies[j].method
        if c.normal == "penalty":  # no kinematic pass: pair forces (penalty_tables)
            continue
        if c.master:
            m = names.index(c.master)
            s = j if m == i else i
            role[0, s, m] = 1
        elif mi != mj:  # SPH against a mesh: the mesh is master
            s, m = (i, j) if mi == "sph" else (j, i)
            role[0, s, m] = 1
        else:
            role[0, i, j] = 1
            role[1, j, i] = 1
        code = kc.CORNER_JOHNSON if c.corner == "johnson" else kc.CORNER_STUDY
        corner[i, j] = corner[j, i] = code
        friction[i, j] = friction[j, i] = c.friction
        smooth[i, j] = smooth[j, i] = int(c.sph_surface == "smooth")
        if c.sph_mass == "carried" and scene.numerics.sph_inertia == "carried":  # else the particles' inertia M
            carried[[i, j]] = True
    return role, corner, friction, carried, smooth


def penalty_tables(scene, pairs):
    """(penalty[B, B], pen_role[B, B]) of the pairs with ``normal = "penalty"``: penalty = 1 for every such pair
    (its particles' disks push each other: penalty_sum); pen_role[s, f] = 1 when body s's points (nodes or
    particles) are slaves of mesh body f's boundary segments (segment_penalty): both ways between two meshes
    (symmetric: each node's stiffness is halved for it, _penalty_layout), one way from an SPH body to a mesh."""
    B = len(scene.bodies)
    pen = np.zeros((B, B), dtype=np.int32)
    pen_role = np.zeros((B, B), dtype=np.int32)
    for (i, j), c in pairs.items():
        if c.normal == "penalty":
            pen[i, j] = pen[j, i] = 1
            for s, f in ((i, j), (j, i)):
                if scene.bodies[f].method == "wilkins":
                    pen_role[s, f] = 1
    return pen, pen_role


def particle_stiffness(p, c2) -> tuple:
    """(k_i of every particle, the penalty query's radius): k_i = m_i c_i^2 / (2 r_i^2) (ContactSet._penalty_layout;
    c2 = K / rho0 per material id), the radius the largest sum of two radii (1e-6 over it for the float32 grid)."""
    m = p.mass.numpy().astype(np.float64)
    r = p.half_spacing.numpy().astype(np.float64)
    return m * c2[p.mat_id.numpy()] / (2.0 * r * r), 2.0 * float(r.max()) * (1.0 + 1e-6)


def sound_speeds2(scene) -> np.ndarray:
    """c^2 = K / rho0 (the EOS at rest) per material id (index in scene.materials)."""
    from .materials import bulk_modulus

    return np.array([bulk_modulus(m) / m.density for m in scene.materials])


@dataclass(frozen=True)
class ContactHeatLinks:
    """What the conduction stage reads of the contact stage for heat across contacts (kernels/thermal.py:
    contact_conductance, contact_gather, contact_rate): the contact points' layout, the facet pairs the last
    contact stage found (updated in place each step) and the grid it built over the gathered points.

    Contact points: the n_sph SPH particles first, then the mesh boundary nodes (point n_sph + i is mesh node
    node_of[i]); a mesh point's facet is the boundary segment point -> next[point]."""

    n: int  # contact points
    n_sph: int  # SPH particles among them (the first n_sph)
    next: wp.array  # int (n,): the next point along the mesh boundary (counter-clockwise), -1 for particles
    node_of: wp.array  # int (n - n_sph,): the mesh node of each mesh point
    seg_cell: wp.array  # int (n,): the cell whose free face the point's facet is, -1 for particles
    corner_pt: wp.array  # int (K,) per mesh corner: the point whose facet the corner's face is, -1 on inner faces
    h_a: wp.array  # int (n,): the feature of the facet's pair, -1 = none (state: found by the contact stage)
    h_a2: wp.array  # int (n,): the overhang's segment, -1 = none
    h_w2: wp.array  # (n,) the overhang's share
    active: wp.array  # int (n,): the point takes part (kernels/contact.py: gather_*)
    x3: wp.array  # vec3 (n,): the gathered positions (the grid's points)
    grid: wp.HashGrid  # the contact grid over x3 (its id is read at each launch)
    r_heat: float  # the gather radius of the exchange (m)
    scene: wp.array  # int (n,): the scene of each point in a batch (the grid's groups); empty otherwise


class ContactSet:
    """Contact points of all bodies (SPH particles first, then mesh boundary nodes) and the step's passes.

    A checkpoint holds STATE_ARRAYS only (what the next step reads before it writes it: the facet pairs and
    gathered points of the last contact pass, read by the next conduction stage); every other array is built
    from the scene or gathered anew by each pass.

    A batch (body_scene: the scene of each body): pairs never cross scenes, and the contact grid is grouped by
    scene (each point's scene in ``scene``), so that every query visits its own scene's points only, cell by
    cell and by index as in the scene's own run (kernels/neighbors.py explains why that reproduces its sums):
    the scenes must then share the grid's cell and radii (their spacings and boundary segment lengths), which
    __init__ checks. A scene waiting at its stop (kernels/clock.py: held) is left untouched. ``clock`` and
    ``counters`` are set by the solver once they exist."""

    STATE_ARRAYS = ("h_a", "h_a2", "h_w2", "active", "x3", "bond")  # per contact point; the h_* only with heat,
    # bond only with a bonding pair

    def __init__(self, scene, scalar, device, particles, mesh, axisym: bool, body_scene=None):
        self.K = K = kc.build_contact(scalar)
        self.scalar, self.device = scalar, device
        self.axisym = axisym
        self.p, self.m = particles, mesh
        self.clock = self.counters = None
        self.body_scene = body_scene
        self.pairs = resolve_pairs(scene, body_scene)
        role, corner, friction, carried, smooth = role_tables(scene, self.pairs)
        self.passes = [k for k in range(2) if role[k].any()]
        heat_role = np.zeros_like(role[0])
        for (i, j), c in self.pairs.items():
            if heat_on(scene, c):  # symmetric: every facet of both bodies looks for the other's surface
                heat_role[i, j] = heat_role[j, i] = 1
        self.heat = bool(heat_role.any())
        n_sph = particles.n if particles else 0
        kind, body, radius, prev, nxt, node_of = [], [], [], [], [], np.zeros(0, dtype=np.int32)
        seg_max = r_max = 0.0
        n_scenes = 1 if body_scene is None else int(max(body_scene)) + 1
        r_of, seg_of, pt_scene = np.zeros(n_scenes), np.zeros(n_scenes), []
        if particles:
            kind.append(np.full(n_sph, kc.KIND_PARTICLE))
            body.append(particles.body.numpy())
            hs = particles.half_spacing.numpy().astype(np.float64)
            radius.append(hs)
            prev.append(np.full(n_sph, -1))
            nxt.append(np.full(n_sph, -1))
            r_max = float(hs.max())
            self.carried_sph = bool(carried[np.unique(body[0])].any())
            if body_scene is not None:
                sid = particles.scene.numpy()
                pt_scene.append(sid)
                np.maximum.at(r_of, sid, hs)
        if mesh:
            e = mesh.boundary_edges
            x = mesh.x.numpy()
            e = contact_edges(e, x, axisym)
            node_of = np.unique(e.ravel()).astype(np.int32)
            local = np.full(mesh.n_nodes, -1)
            local[node_of] = np.arange(len(node_of)) + n_sph
            pv, nx = np.full(len(node_of), -1), np.full(len(node_of), -1)
            nx[local[e[:, 0]] - n_sph] = local[e[:, 1]]
            pv[local[e[:, 1]] - n_sph] = local[e[:, 0]]
            kind.append(np.full(len(node_of), kc.KIND_NODE))
            body.append(mesh.node_body.numpy()[node_of])
            radius.append(np.zeros(len(node_of)))
            prev.append(pv)
            nxt.append(nx)
            if len(e):
                seg_max = float(np.linalg.norm(x[e[:, 1]] - x[e[:, 0]], axis=1).max())
            if body_scene is not None:
                sid = mesh.node_scene.numpy()
                pt_scene.append(sid[node_of])
                if len(e):
                    np.maximum.at(seg_of, sid[e[:, 0]], np.linalg.norm(x[e[:, 1]] - x[e[:, 0]], axis=1))
        if body_scene is not None and len({search_radii(r, g) for r, g in zip(r_of, seg_of)}) > 1:
            from .scene import SceneError

            raise SceneError(f"{scene.source}: cannot be batched: the scenes' contact grids differ (largest particle "
                             f"half spacing {sorted(set(r_of.tolist()))} m, boundary segment {sorted(set(seg_of.tolist()))} "
                             "m): scenes in contact are batched only with the same spacings (their contact candidates "
                             "must be those of their own runs); run them without --batch")
        self.n_sph, self.node_of = n_sph, node_of
        self.n = n = n_sph + len(node_of)
        # Search radii: a slave meets a particle within 2 r_max and a segment whose end node lies within
        # (its length + r_max); the 1.5 margin covers segments stretched up to 1.5x their initial length.
        reach = max(2.0 * r_max, seg_max + r_max)
        self.r_slave = 1.5 * reach
        self.r_gather = self.r_slave + 1.5 * seg_max
        # deeper is taken as the far side of the other body; a threshold only, in float32 as the radii (so that a
        # batch's scenes whose segments differ by round-off share it: search_radii)
        self.depth_max = float(np.float32(max(2.0 * r_max, seg_max)))

        def arr(a, dtype):
            return wp.array(np.ascontiguousarray(a), dtype=dtype, device=device)

        i32 = lambda parts: np.concatenate(parts).astype(np.int32)
        self.kind, self.body = arr(i32(kind), int), arr(i32(body), int)
        f = np_scalar(scalar)
        self.radius = arr(np.concatenate(radius).astype(f), scalar)
        self.prev, self.next = arr(i32(prev), int), arr(i32(nxt), int)
        self.node_of_d = arr(node_of, int)
        self.scene = arr(np.concatenate(pt_scene).astype(np.int32), int) if body_scene is not None else \
            wp.zeros(0, dtype=int, device=device)
        self.role = [arr(role[k].ravel(), int) for k in range(2)]
        self.corner = arr(corner.ravel(), int)
        self.friction = arr(friction.ravel().astype(f), scalar)
        self.smooth = arr(smooth.ravel(), int)
        # the SPH surface (kernels/contact.py: surface_normals, surface_planes): outward normals of the surface
        # particles, whether each has one, whether its tangent plane is its piece of the surface
        self.nrm = wp.zeros(n, dtype=K.vec2, device=device)
        self.nrm_valid = wp.zeros(n, dtype=int, device=device)
        self.plane = wp.zeros(n, dtype=int, device=device)
        sph_bodies = [k for k, b in enumerate(scene.bodies) if b.method == "sph"]
        # the planes are built only where an SPH body is a master with a smooth surface
        self.smooth_on = bool(particles) and bool((role.any(axis=0) * smooth)[:, sph_bodies].any())
        self.x = [wp.zeros(n, dtype=wp.vec2d, device=device) for _ in range(2)]
        self.v = [wp.zeros(n, dtype=K.vec2, device=device) for _ in range(2)]
        self.x3 = wp.zeros(n, dtype=wp.vec3, device=device)
        self.mass = wp.zeros(n, dtype=scalar, device=device)
        self.active = wp.zeros(n, dtype=int, device=device)
        self.s_a, self.s_b = wp.zeros(n, dtype=int, device=device), wp.zeros(n, dtype=int, device=device)
        self.s_w = wp.zeros(n, dtype=scalar, device=device)
        self.s_n = wp.zeros(n, dtype=K.vec2, device=device)
        self.s_gap, self.load = wp.zeros(n, dtype=scalar, device=device), wp.zeros(n, dtype=scalar, device=device)
        self.s_fbody = wp.zeros(n, dtype=int, device=device)
        self.s_j, self.s_dx = wp.zeros(n, dtype=K.vec2, device=device), wp.zeros(n, dtype=K.vec2, device=device)
        # Enough buckets that no query spans more cells than the grid has along a side: Warp then visits a row's
        # buckets once in wrapped order (hashgrid.h: hash_grid_query_end), and the candidates' order would depend on
        # the grid's size, so a batch's scene (a larger grid) would sum in another order than its run alone. The
        # widest query: the surface normals' (NORMAL_REACH r_max, tripled by the axis' mirror images).
        widest = max(self.r_slave, self.r_gather, 2.25 * seg_max + self.r_slave, 3.0 * kc.NORMAL_REACH * r_max,
                     kc.PLANE_REACH * r_max)
        dims = max(auto_dims(n), math.ceil(2.0 * widest / self.r_slave) + 2)
        self.grid = wp.HashGrid(dims, dims, 1, device=device)
        self.surface_below = scalar(SURFACE_BELOW)
        self.n_bodies = len(scene.bodies)
        pen, pen_role = penalty_tables(scene, self.pairs)
        self.penalty_on = bool(pen.any())
        self.node_force = None  # the penalty's forces on the mesh nodes (read by the node kick), when a mesh has some
        if self.penalty_on:
            self._penalty_layout(scene, pen, pen_role, arr, f, e if mesh else None)
        if self.heat:
            self._heat_layout(heat_role, mesh, node_of, np.concatenate(nxt).astype(np.int32), arr, seg_max)
        self.bond_on = any(c.bond is not None for c in self.pairs.values())
        if self.bond_on:
            self._bond_layout(scene, arr, f)

    def _bond_layout(self, scene, arr, f):
        """Arrays of the bonding pairs ([[contact]] bond; kernels/contact.py: find_bonded, bond_tie): per pair
        [b_s * B + b_f] whether it bonds, its thresholds (-1: no such criterion) and tensile strength; per point
        its state (state: 0 never bonded, 1 + f tied to body f, -(1 + f) released from it)."""
        B = len(scene.bodies)
        pair, eps, temp, strength = np.zeros(B * B, np.int32), -np.ones(B * B), -np.ones(B * B), np.zeros(B * B)
        for (i, j), c in self.pairs.items():
            if c.bond is None:
                continue
            for key in (i * B + j, j * B + i):  # the scene's validation allows SPH slaves in one pass only
                pair[key] = 1
                eps[key] = -1.0 if c.bond.plastic_strain is None else c.bond.plastic_strain
                temp[key] = -1.0 if c.bond.temperature is None else c.bond.temperature
                strength[key] = c.bond.tensile_strength
        self.bond_pair = arr(pair, int)
        self.bond_eps, self.bond_temp = arr(eps.astype(f), self.scalar), arr(temp.astype(f), self.scalar)
        self.bond_strength = arr(strength.astype(f), self.scalar)
        self.bond = wp.zeros(self.n, dtype=int, device=self.device)

    def bond_counts(self, i: int, j: int) -> tuple:
        """(bonded, released) contact points of the pair of bodies i, j now (host)."""
        b, body = self.bond.numpy(), self.body.numpy()
        mine = np.isin(body, (i, j)) & np.isin(np.abs(b) - 1, (i, j))
        return int((mine & (b > 0)).sum()), int((mine & (b < 0)).sum())

    def _penalty_layout(self, scene, pen, pen_role, arr, f, edges):
        """Arrays of the penalty pairs: the pair tables, each body's bulk modulus K (that of the EOS at rest) and
        each point's stiffness. A particle's, k_i = K A_i / r_i = m_i c_i^2 / (2 r_i^2) (m the carried mass, r half
        the spacing, c^2 = K / rho0 of its material: its half-layer of facet A = m / (2 rho0 r)). A boundary
        node's, from its facet A (half of each boundary segment at it; in axisymmetry the ring area 2 pi int r
        dl of those halves) and the layer of its mass, l = m / (rho0 A) (half a cell on a quad mesh): k =
        K A / l, half of the 2 K A / l of a particle's rule (whose layer is 2 r), since a pair of meshes runs
        both ways. A pair's k is the slave's times K_f / (K_s + K_f) (segment_penalty; two equal materials: a
        particle K A / l, a node K A / (2 l) per way). The contact query reaches the largest disk sum."""
        from .materials import bulk_modulus

        mats = [m.name for m in scene.materials]
        k_mat = np.array([bulk_modulus(m) for m in scene.materials])  # material id = index in scene.materials
        c2 = k_mat / np.array([m.density for m in scene.materials])
        k_body = np.array([k_mat[mats.index(b.material)] for b in scene.bodies])
        k = np.zeros(self.n)
        r_pen = 0.0
        if self.p:
            k[:self.n_sph], r_pen = particle_stiffness(self.p, c2)
        self.pen_seg = int(pen_role.any())
        self.pen_pt_none = wp.zeros(0, dtype=int, device=self.device)  # the particles' plan: element q is point q
        if self.pen_seg and self.m and len(self.node_of):  # nodes take forces from segment springs alone
            mesh = self.m
            x = mesh.x.numpy().astype(np.float64)
            a, b = edges[:, 0], edges[:, 1]
            half = 0.5 * np.linalg.norm(x[b] - x[a], axis=1)
            if self.axisym:  # 2 pi int r dl over each half, from the node to the midpoint
                ym = 0.5 * (x[a, 1] + x[b, 1])
                fa, fb = 2.0 * np.pi * half * 0.5 * (x[a, 1] + ym), 2.0 * np.pi * half * 0.5 * (x[b, 1] + ym)
            else:
                fa = fb = half
            area = np.zeros(mesh.n_nodes)
            np.add.at(area, a, fa)
            np.add.at(area, b, fb)
            rho = np.array([scene.material(bd.material).density for bd in scene.bodies])
            nb = mesh.node_body.numpy()[self.node_of]
            m_node = mesh.node_mass.numpy().astype(np.float64)[self.node_of]
            a_node = area[self.node_of]
            layer = m_node / (rho[nb] * a_node)
            k[self.n_sph:] = k_body[nb] * a_node / layer
            pt = np.full(mesh.n_nodes, -1, dtype=np.int32)
            pt[self.node_of] = np.arange(len(self.node_of)) + self.n_sph
            self.pen_pt_nodes = arr(pt, int)  # the nodes' plan: the contact point of each node
            self.node_force = wp.zeros(mesh.n_nodes, dtype=self.K.vec2, device=self.device)
        self.penalty = arr(pen.ravel(), int)
        self.pen_role = arr(pen_role.ravel(), int)
        self.body_bulk = arr(k_body.astype(f), self.scalar)
        self.stiffness = arr(k.astype(f), self.scalar)
        self.r_penalty = r_pen
        # how far a slave with a segment spring lies from its segment (kernels/contact.py: penalty_gather): its
        # depth below depth_max, its centre a radius further (1 % for the float32 grid's arithmetic)
        self.r_seg = float(np.float32(1.01 * (self.depth_max + 2.0 * float(self.radius.numpy().max(initial=0.0)))))

    def _build_grid(self):
        """The contact grid over the gathered points (a batch: grouped by scene)."""
        if self.body_scene is None:
            self.grid.build(self.x3, self.r_slave)
        else:
            self.grid.build(self.x3, self.r_slave, groups=self.scene)

    def _penalty_pairs(self) -> dict:
        """Gathers the points and builds the contact grid at the current positions; the penalty kernels' common
        inputs that are not the contact set's arrays by name."""
        self._gather_points()
        self._build_grid()
        return {"grid": self.grid.id, "pt_x": self.x[0]}

    def launch_penalty(self):
        """[[contact]] normal = "penalty": the pair forces at x^n, added to the particles' a^n (after forces,
        before the kick) and put in node_force for the node kick, over the contact grid built here at x^n.
        With a mesh in some pair, first each slave's segment and force (penalty_features), then every point
        gathers its own and its shares of the reactions (penalty_force, penalty_node_force)."""
        K, d = self.K, self.device
        grid = self._penalty_pairs()
        if self.pen_seg:
            launch(K.penalty_features, self.n, self, device=d, **grid)
        if self.p:
            launch(K.penalty_force, self.p.n, self, device=d, p_mass=self.p.mass, acc=self.p.acc, **grid)
        if self.node_force is not None:
            launch(K.penalty_node_force, len(self.node_of), self, device=d, node_of=self.node_of_d,
                   grid=grid["grid"])

    def penalty_totals(self, plans, totals, slot, elements):
        """Adds the penalty pairs' potential energy at the current positions to the bodies' totals[:, slot]
        (host-called with the totals; plans: the solver's TotalsPlan by element set): elements = "particles"
        (half of each particle pair to each side, a particle's segment springs to it) or "nodes" (a node's
        segment springs to it)."""
        if not self.penalty_on or (elements == "nodes" and self.node_force is None):
            return
        pen_pt = self.pen_pt_nodes if elements == "nodes" else self.pen_pt_none
        plans[elements].add(self.K.penalty_energy, self, slot=slot, totals=totals, pen_pt=pen_pt,
                            **self._penalty_pairs())

    def _heat_layout(self, heat_role, mesh, node_of, nxt, arr, seg_max):
        """Arrays of the heat exchange across contacts (kernels/thermal.py): the facets' pairs h_a, the cell
        of each mesh point's facet (the segment point -> next, a free face of one cell) and, per corner of
        the mesh, the point whose facet that face is (-1 for inner faces)."""
        n, n_sph, d = self.n, self.n_sph, self.device
        self.heat_role = arr(heat_role.ravel(), int)
        # the pairs of the last contact stage (state): the feature, the overhang's segment and its share
        self.h_a = wp.full(n, -1, dtype=int, device=d)
        self.h_a2 = wp.full(n, -1, dtype=int, device=d)
        self.h_w2 = wp.zeros(n, dtype=self.scalar, device=d)
        seg_cell = np.full(n, -1, dtype=np.int32)
        corner_pt = np.zeros(0, dtype=np.int32)
        if mesh:
            t = mesh.topology
            cn, nbr, owner, nxt_corner = t.cell_nodes, t.corner_nbr, t.owner, t.next
            local = np.full(mesh.n_nodes, -1)
            local[node_of] = np.arange(len(node_of)) + n_sph
            k = local[cn]  # the contact point of each corner's node
            free = (nbr < 0) & (k >= 0)
            free[free] &= nxt[np.maximum(k[free], 0)] == local[cn[nxt_corner[free]]]
            corner_pt = np.where(free, k, -1).astype(np.int32)
            seg_cell[k[free]] = owner[free]
            lost = np.flatnonzero((np.arange(n) >= n_sph) & (nxt >= 0) & (seg_cell < 0))
            if len(lost):  # a boundary that touches itself at a node: its segments are not one polyline
                raise ValueError(f"mesh node {int(node_of[lost[0] - n_sph])}: its boundary segment is no free face "
                                 "of a cell (the body's boundary touches itself there); heat across contacts needs "
                                 "a simple boundary")
        self.seg_cell, self.corner_pt = arr(seg_cell, int), arr(corner_pt, int)
        # The radius of the exchange's gather (kernels/thermal.py: contact_gather). A facet's feature node lies
        # within r_slave + a segment of the facet's centre (the node before the one found), the centre within
        # half a segment of the facet's point: with the stretch margin 1.5. Pairs farther apart are not formed
        # (find_heat_pairs), so the exchange stays conservative whatever the stretch.
        self.r_heat = self.r_slave + 2.25 * seg_max
        self._gather_points()  # the conduction stage gathers over this grid before the first contact stage
        self._build_grid()

    def heat_links(self) -> ContactHeatLinks | None:
        """The arrays of heat across contacts that the conduction stage reads (None when no pair conducts)."""
        if not self.heat:
            return None
        return ContactHeatLinks(n=self.n, n_sph=self.n_sph, next=self.next, node_of=self.node_of_d,
                                seg_cell=self.seg_cell, corner_pt=self.corner_pt, h_a=self.h_a, h_a2=self.h_a2,
                                h_w2=self.h_w2, active=self.active, x3=self.x3, grid=self.grid, r_heat=self.r_heat,
                                scene=self.scene)

    def after_import(self):
        """A restored state: rebuild the grid that the next conduction stage gathers over (as the last
        contact stage had built it)."""
        if self.heat:
            self._build_grid()

    def describe(self, scene, k: int | None = None) -> list:
        """The pairs as summary.json echoes them; with k (a batch: scene = the merged scene), scene k's pairs by
        its own body names (batch.merge names them "<k>:<name>")."""
        names = [b.name for b in scene.bodies]
        if k is not None and self.body_scene is not None:
            names = [n.split(":", 1)[1] if n.startswith(f"{k}:") else n for n in names]
        out = []
        for (i, j), c in self.pairs.items():
            if k is not None and self.body_scene is not None and self.body_scene[i] != k:
                continue
            d = {"bodies": [names[i], names[j]], "normal": c.normal, "friction": c.friction, "corner": c.corner,
                 "sph_mass": c.sph_mass, "sph_surface": c.sph_surface, "heat": "perfect" if heat_on(scene, c) else "none"}
            if c.normal == "penalty":  # the kinematic correction's settings do not apply
                d = {k: d[k] for k in ("bodies", "normal", "heat")}
                out.append(d)
                continue
            if c.bond is not None:
                bonded, released = self.bond_counts(i, j)
                d["bond"] = {"plastic_strain": c.bond.plastic_strain, "temperature": c.bond.temperature,
                             "tensile_strength": c.bond.tensile_strength, "bonded": bonded, "released": released}
            master = c.master and names[[b.name for b in scene.bodies].index(c.master)]
            d["master"] = master or ("(symmetric)" if scene.bodies[i].method == scene.bodies[j].method else
                                       (names[i] if scene.bodies[i].method == "wilkins" else names[j]))
            out.append(d)
        return out

    def _gather_points(self):
        """The points' positions, velocities and masses from their particles and nodes (into x[0], v[0]). The
        gathers and scatters bind the element set's arrays (x, v, its mass) explicitly: the contact set's arrays
        of those names are the points' (kernel arguments are bound by name: stages/base.py)."""
        K, p, m, d = self.K, self.p, self.m, self.device
        x, v = self.x, self.v
        if p:
            launch(K.gather_particles, p.n, self, device=d, x=p.x, v=p.v, shepard=p.shepard,
                   m_contact=p.mass if self.carried_sph else p.meff, pt_x=x[0], pt_v=v[0])
        if m and len(self.node_of):
            launch(K.gather_nodes, len(self.node_of), self, device=d, node_of=self.node_of_d,
                   x=m.x, v=m.v, node_mass=m.node_mass, pt_x=x[0], pt_v=v[0])

    def launch(self):
        """The contact passes of one step, after the drift (x^(n+1), v^(n+1/2)); with heat across contacts,
        then the facets in thermal contact at the corrected positions (the next step's conduction uses them)."""
        K, p, m, d = self.K, self.p, self.m, self.device
        x, v = self.x, self.v
        if not self.passes and not self.heat:  # penalty pairs only: their forces act in launch_penalty
            return
        self._gather_points()
        self._build_grid()
        grid = self.grid.id
        if self.smooth_on:  # the SPH surface's normals and planes at the gathered positions (both passes use them)
            launch(K.surface_normals, self.n_sph, self, device=d, grid=grid, axisym=int(self.axisym), pt_x=x[0])
            launch(K.surface_planes, self.n_sph, self, device=d, grid=grid, pt_x=x[0])
        cur = 0
        for k in self.passes:  # pass k: its roles; the points' positions and velocities in x[cur], v[cur]
            launch(K.find_features, self.n, self, device=d, grid=grid, role=self.role[k], pt_x=x[cur])
            if self.bond_on:  # bonded points keep their feature at a positive gap
                launch(K.find_bonded, self.n, self, device=d, grid=grid, role=self.role[k], pt_x=x[cur])
            launch(K.feature_load, self.n, self, device=d, grid=grid)
            launch(K.slave_impulse, self.n, self, device=d, pt_v=v[cur])
            if self.bond_on:  # bonding, the ties' impulses, releases
                launch(K.bond_tie, self.n, self, device=d, axisym=int(self.axisym), pt_x=x[cur], pt_v=v[cur],
                       eps_p=p.eps_p, temp=p.temp)
            launch(K.apply_pass, self.n, self, device=d, grid=grid, pt_x=x[cur], pt_v=v[cur], x_out=x[1 - cur],
                   v_out=v[1 - cur])
            cur = 1 - cur
        if self.heat:
            launch(K.find_heat_pairs, self.n, self, device=d, grid=grid, reach=0.99 * self.r_heat, gap_frac=HEAT_GAP,
                   role=self.heat_role, pt_x=x[cur])
        if p:
            launch(K.scatter_particles, p.n, self, device=d, axisym=int(self.axisym), pt_x=x[cur], pt_v=v[cur],
                   x=p.x, v=p.v)
        if m and len(self.node_of):
            launch(K.scatter_nodes, len(self.node_of), self, device=d, node_of=self.node_of_d,
                   on_axis=m.on_axis, pt_x=x[cur], pt_v=v[cur], x=m.x, v=m.v)


class ContactSet3D:
    """Contact between the SPH bodies of a 3D scene ([scene] geometry = "3d"): every pair is a penalty pair
    (scene.py refuses the kinematic normal, friction, bonds and heat across contacts in 3D). The pair forces of
    kernels/contact3d.py between the particles' spheres, over the SPH neighbour grid of the step (its candidates
    include the images of symmetry planes): no contact points, grid or pass of its own. The solver is given by
    ``bind`` once the step's stages exist (the neighbour stage's grid, the mirror's extended arrays)."""

    STATE_ARRAYS = ()
    penalty_on = True
    heat = bond_on = False
    node_force = None
    passes = ()

    def __init__(self, scene, scalar, device, particles):
        from .kernels.contact3d import build_contact3d

        self.K = build_contact3d(scalar)
        self.device, self.p = device, particles
        self.clock = self.counters = None
        self.body_scene = None
        self.pairs = resolve_pairs(scene)
        B = len(scene.bodies)
        pen = np.zeros((B, B), dtype=np.int32)
        for i, j in self.pairs:
            pen[i, j] = pen[j, i] = 1
        f = np_scalar(scalar)
        k, self.r_penalty = particle_stiffness(particles, sound_speeds2(scene))
        self.penalty = wp.array(pen.ravel(), dtype=int, device=device)
        self.stiffness = wp.array(k.astype(f), dtype=scalar, device=device)
        self.n_bodies = B
        self.n_real = particles.n
        # the contact points' layout as ContactSet's (batch.Layout reads it): the particles, no mesh nodes
        self.n = self.n_sph = particles.n
        self.node_of = np.zeros(0, dtype=np.int32)
        self.solver = None

    def bind(self, solver):
        """The solver, once its stages exist. The step's query radius: the grid holds each point where the last
        list build found it (kernels/neighbors.py: x3; every step without a skin), and with [numerics]
        neighbour_skin a point has moved less than half the skin times its body's smallest support since then
        (stages/sph.py: Neighbours), so a pair within reach now was within r_penalty + skin x that support."""
        self.solver = solver
        nb = solver.stage("sph_neighbours")
        r, body = self.p.radius.numpy(), self.p.body.numpy()
        reach = max(float(r[body == b].min()) for b in np.unique(body)) * nb.skin
        self.r_step = float(np.float32(self.r_penalty + reach * (1.0 + 1e-6)))

    def _grid(self) -> dict:
        """The neighbour grid's id and points and the extended pair arrays (x, mass, body with images)."""
        from .stages.sph import pair_arrays

        cells = self.solver.stage("sph_neighbours").cells
        a = pair_arrays(self.solver)
        return {"grid": cells.grid.id, "x3": cells.x3, "x": a.get("x", self.p.x), "mass": a.get("mass", self.p.mass),
                "body": a.get("body", self.p.body)}

    def launch_penalty(self):
        """The pair forces at x^n into a^n and the step candidate (after the forces, before choose_dt)."""
        p = self.p
        launch(self.K.penalty_force3, p.n, self, self.solver.clocks, device=self.device, half_spacing=p.half_spacing,
               scene=p.scene, acc=p.acc, **{**self._grid(), "r_penalty": self.r_step})

    def launch(self):
        """No kinematic pass in 3D."""

    def penalty_totals(self, plans, totals, slot, elements):
        """The springs' energy at the current positions into the bodies' totals[:, slot] (half of each pair to
        each side), queried within r_penalty + twice the farthest any point is from its place in the grid. The
        images are refreshed to the current positions first (the next step's mirror stage writes the same values);
        without a skin the grid is rebuilt here (as the next step does first), with one the Verlet grid is read as
        it stands (a build here would move the run's next build)."""
        if elements != "particles":
            return
        s = self.solver
        if s.mirror is not None:
            s.stage("sph_mirror").launch()
        nb = s.stage("sph_neighbours")
        if nb.skin == 0.0:
            nb.launch()
        g = self._grid()
        moved = np.linalg.norm(g["x"].numpy() - g["x3"].numpy().astype(np.float64), axis=1).max(initial=0.0)
        r_tot = float(np.float32((self.r_penalty + 2.0 * moved) * (1.0 + 1e-6)))
        plans["particles"].add(self.K.penalty_energy3, self, slot=slot, totals=totals, half_spacing=self.p.half_spacing,
                               **{**g, "r_penalty": r_tot})

    def after_import(self):
        """Nothing is kept between steps."""

    describe = ContactSet.describe


# -- host-side diagnostics (numpy; tests and tools/contact_corner.py) ----------------------------------------

def boundary_loops(solver):
    """{body index: (E, 2, 2) array of the body's boundary segments a -> b} of the mesh bodies (host)."""
    m = solver.mesh
    x = m.x.numpy()
    e = m.boundary_edges
    nb = m.node_body.numpy()
    return {int(b): x[e[nb[e[:, 0]] == b]] for b in np.unique(nb)}


def polygon_distance(points, segs):
    """(distance to the boundary, inside?) of each point against a closed polygon given by its segments."""
    a, b = segs[:, 0], segs[:, 1]
    p = points[:, None, :]
    e = b - a
    t = np.clip(np.einsum("pkd,kd->pk", p - a, e) / np.einsum("kd,kd->k", e, e), 0.0, 1.0)
    dist = np.linalg.norm(p - (a + t[..., None] * e), axis=2).min(axis=1)
    y = points[:, 1][:, None]
    crosses = (a[:, 1] > y) != (b[:, 1] > y)   # even-odd rule
    dy = np.where(b[:, 1] != a[:, 1], b[:, 1] - a[:, 1], 1.0)
    x_cross = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / dy
    inside = (crosses & (points[:, 0][:, None] < x_cross)).sum(axis=1) % 2 == 1
    return dist, inside


def penetration(points, segs):
    """Depth (>= 0) of each point inside the polygon (0 outside)."""
    dist, inside = polygon_distance(points, segs)
    return np.where(inside, dist, 0.0)


def signed_clearance(points, segs):
    """Distance of each point to the polygon's boundary, negative inside."""
    dist, inside = polygon_distance(points, segs)
    return np.where(inside, -dist, dist)


def max_mesh_penetration(solver):
    """The deepest boundary node of any mesh body inside another mesh body (m)."""
    m = solver.mesh
    x, nb = m.x.numpy(), m.node_body.numpy()
    nodes = np.unique(m.boundary_edges.ravel())
    depth = 0.0
    for b, segs in boundary_loops(solver).items():
        others = nodes[nb[nodes] != b]
        if len(others):
            depth = max(depth, float(penetration(x[others], segs).max()))
    return depth
