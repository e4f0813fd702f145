"""Sliding contact between bodies: Johnson's (EPIC) node-on-surface correction with the corner fix.

Contact points are every SPH particle and every free-boundary node of a mesh
body, in one set (warp_impact/contact.py lays it out). A mesh body's surface
is its boundary polyline (counter-clockwise, so the outward normal of the
segment a -> b is (e_y, -e_x) / |e|; segments on the axis of an axisymmetric
body are not surfaces). An SPH body's surface is made of one piece per
particle, the piece of the particle nearest to the slave: a disk of radius
half a spacing, or (``[[contact]] sph_surface = "smooth"``, the default) for
the particles on the outer surface with a well-defined normal, their tangent
plane, the line through x + r n normal to n (surface_normals, surface_planes:
the normal from the neighbours' weighted centroid, then normal to the secant
through the neighbours on either side along the surface). A flat lattice
surface is then exactly flat, where the union of disks (``"disks"``) is
corrugated at the spacing; a plane's gap is never above its particle's disk
gap, so no slave ends inside the nearest master disk. Lattice corners, thin
(one-particle) jets and isolated particles keep their disks.

One pass (after the drift, at x^(n+1), v^(n+1/2)):
  0. [SPH bodies with a smooth surface] surface_normals, surface_planes: the
     normals and planes of the SPH surface particles at the gathered
     positions (over the contact grid; both passes use them).
  1. find_features: every slave point s (every point of a slave body, SPH
     particles inside it too: warp_impact/contact.py) finds the nearest surface
     feature of another body it may contact (a segment a-b of a mesh body,
     or a particle of an SPH body: its plane or its disk), its signed gap g (< 0: penetration),
     normal n and weight w (its position along the segment).
  2. feature_load: each point sums the weights of the slaves on it, load_k.
  3. slave_impulse: a penetrating slave computes the impulse J that removes
     the approach (inelastic in the normal direction, Coulomb-limited
     tangential part when friction > 0) and the "positional impulse" X that
     removes the penetration, with the inverse mass
     1/m_s + (1-w) load_a / m_a + w load_b / m_b (the row sum of the coupled
     system: exact for one slave per feature, never overshooting for many):
        s: dv = J / m_s, dx = X / m_s;   a: -(1-w) J / m_a ...;   b: -w J / m_b ...
     Momentum (and the centre of mass) is conserved exactly, pair by pair.
  4. apply_pass: every point GATHERS its own slave share and the shares of
     the slaves whose feature contains it (a hash-grid query; no atomics, so
     the result does not depend on thread order).
  5. [heat across contacts] find_heat_pairs: at the corrected positions, each contact facet (an SPH
     surface particle's disk, a mesh boundary segment point -> next at its midpoint) finds the nearest
     feature of another body (the same search, nearest_feature, over the union of disks whatever
     sph_surface) and keeps it when its gap is below
     HEAT_GAP (0.25) of the larger of the facet's and the feature's sizes (a particle's spacing, a
     segment's length), with a second feature that takes the share of the facet overhanging the first:
     the pairs of the heat exchange (kernels/thermal.py), used by the next step's conduction.
Two passes per step, with the roles of the bodies of a pair exchanged in
the second (the symmetric "two-pass" treatment, so no body's nodes can pass
through the other's surface); a pair with a master set in the scene runs one
pass only, its other body's points being the slaves.

Penalty pairs (``normal = "penalty"``, no pass; forces at x^n that join a^n and the node kick):
penalty_sum between two SPH bodies' disks; with a mesh body, segment_penalty / penalty_features (each
slave's nearest boundary segment of the mesh and its spring force k d n) and penalty_gather (each point's own
force and its linear shape-function shares of its segments' slaves' reactions, gathered without atomics).

Corner treatment (per pair):
  CORNER_JOHNSON: Johnson's original rule: a slave is tested against the
    segments it projects onto (0 <= w <= 1), corrected along the segment
    normal. A slave in the wedge of a convex master corner projects onto no
    segment and is not corrected, and one near a concave corner may be
    pushed along the wrong normal.
  CORNER_STUDY (default): the contact condition is the signed distance to
    the nearest point of the master polyline; when that point is a corner
    node the correction direction is the line from the corner to the slave,
    and the side (inside / outside) is given by the corner's pseudo-normal
    (the normalised sum of its two segments' normals). This is our
    construction of the study's corrected corner procedure (SEED_DIGEST
    section 5 states what it fixes, not its formulas).
"""

import functools
from typing import Any

import warp as wp

from . import module_decorators
from .clock import DT_HALF, DT_NEXT, N_CLOCK, clear_row, held, scene_of

CORNER_STUDY = 0
CORNER_JOHNSON = 1
KIND_PARTICLE = 0
KIND_NODE = 1
# The SPH surface's normals (surface_normals, surface_planes), in half spacings (a particle's radius r):
NORMAL_REACH = 3.5  # neighbours within 1.75 spacings weigh in the normal, (1 - d / (3.5 r))^2 (on a lattice
# the face next to a corner keeps the face's normal exactly: its neighbours two spacings away do not count)
NORMAL_MIN_OFFSET = 0.3  # the neighbours' weighted centroid must lie this far (r) inside: else no normal
PLANE_REACH = 3.0  # neighbours within 1.5 spacings: the plane's support, the cover test


@wp.func(module="warp_impact_contact_spring")
def pair_spring(d: Any, dist: wp.float64, d0: wp.float64, ki: wp.float64, kj: wp.float64):
    """The penalty pair of two overlapping particles (2D disks or 3D spheres) at distance dist < d0 along d =
    x_i - x_j: (the force on i, k_ij d, its half of the potential k_ij delta^2 / 2, k_ij), k_ij = k_i k_j /
    (k_i + k_j) (the two half-layers in series), delta = d0 - dist. The same floating-point operations from
    either side: the pair's forces are equal and opposite to the bit."""
    k = ki * kj / (ki + kj)
    delta = d0 - dist
    return d * (k * delta / dist), wp.float64(0.25) * k * delta * delta, k


@functools.cache
def build_contact(scalar):
    tag = "f64" if scalar == wp.float64 else "f32"
    module = f"warp_impact_contact_{tag}"
    func, kernel = module_decorators(module)
    vec2 = wp.types.vector(2, scalar)
    f64 = wp.float64

    # Parameters are named as the arrays of warp_impact/contact.py: ContactSet that they take (launches bind them
    # by name): per contact point kind, body, radius, prev, next, x3, active, mass, nrm, nrm_valid, plane, scene
    # and the pass's s_*; pt_x, pt_v are the pass's position and velocity buffers; x, v (and node_mass, p_mass,
    # acc) in the gathers, scatters and penalty kernels are the particles' or nodes' own; r_slave, r_gather,
    # r_penalty the grid queries' radii.

    @func
    def seg_normal(xa: wp.vec2d, xb: wp.vec2d) -> wp.vec2d:
        e = xb - xa
        return wp.normalize(wp.vec2d(e[1], -e[0]))

    @func
    def segment_gap(xs: wp.vec2d, rs: f64, xa: wp.vec2d, xb: wp.vec2d, xp: wp.vec2d, has_p: int,
                    xn: wp.vec2d, has_n: int, mode: int):
        """(gap, outward normal, weight of b, ok) of slave xs (radius rs) against segment a -> b;
        xp precedes a and xn follows b on the polyline (has_p / has_n: they exist)."""
        e = xb - xa
        l2 = wp.dot(e, e)
        zero = wp.vec2d(f64(0.0), f64(0.0))
        if l2 <= f64(0.0):
            return f64(0.0), zero, f64(0.0), 0
        t = wp.dot(xs - xa, e) / l2
        ns = seg_normal(xa, xb)
        if t > f64(0.0) and t < f64(1.0):
            return wp.dot(xs - xa, ns) - rs, ns, t, 1
        if mode == CORNER_JOHNSON:
            if t == f64(0.0) or t == f64(1.0):
                return wp.dot(xs - xa, ns) - rs, ns, t, 1
            return f64(0.0), zero, f64(0.0), 0
        # nearest point is a corner node: pseudo-normal from its two segments
        xv = xa
        w = f64(0.0)
        n2 = ns
        if t <= f64(0.0):
            if has_p != 0:
                n2 = seg_normal(xp, xa)
        else:
            xv = xb
            w = f64(1.0)
            if has_n != 0:
                n2 = seg_normal(xb, xn)
        pn = ns + n2
        if wp.length(pn) < f64(1.0e-12):
            pn = ns
        pn = wp.normalize(pn)
        d = xs - xv
        dist = wp.length(d)
        sgn = f64(1.0)
        if wp.dot(d, pn) < f64(0.0):
            sgn = f64(-1.0)
        n = pn
        if dist > f64(1.0e-12) * wp.sqrt(l2):
            n = d * (sgn / dist)
        return sgn * dist - rs, n, w, 1

    @kernel
    def gather_particles(
        x: wp.array(dtype=wp.vec2d), v: wp.array(dtype=vec2), m_contact: wp.array(dtype=scalar),
        shepard: wp.array(dtype=scalar), surface_below: scalar,
        pt_x: wp.array(dtype=wp.vec2d), x3: wp.array(dtype=wp.vec3), pt_v: wp.array(dtype=vec2),
        mass: wp.array(dtype=scalar), active: wp.array(dtype=int),
    ):
        """Particle i is contact point i; active = 1 when its kernel support is cut (a surface particle:
        Shepard sum below surface_below): the smooth surface's normals and the heat facets (every particle
        is a slave: find_features)."""
        i = wp.tid()
        xi = x[i]
        pt_x[i] = xi
        x3[i] = wp.vec3(float(xi[0]), float(xi[1]), 0.0)
        pt_v[i] = v[i]
        mass[i] = m_contact[i]
        surf = 0
        if shepard[i] < surface_below:
            surf = 1
        active[i] = surf

    @kernel
    def gather_nodes(
        n_sph: int, node_of: wp.array(dtype=int), x: wp.array(dtype=wp.vec2d), v: wp.array(dtype=vec2),
        node_mass: wp.array(dtype=scalar),
        pt_x: wp.array(dtype=wp.vec2d), x3: wp.array(dtype=wp.vec3), pt_v: wp.array(dtype=vec2),
        mass: wp.array(dtype=scalar), active: wp.array(dtype=int),
    ):
        i = wp.tid()
        k = n_sph + i
        j = node_of[i]
        xj = x[j]
        pt_x[k] = xj
        x3[k] = wp.vec3(float(xj[0]), float(xj[1]), 0.0)
        pt_v[k] = v[j]
        mass[k] = node_mass[j]
        active[k] = 1

    @kernel
    def surface_normals(
        grid: wp.uint64, axisym: int, kind: wp.array(dtype=int), body: wp.array(dtype=int),
        radius: wp.array(dtype=scalar), active: wp.array(dtype=int), pt_x: wp.array(dtype=wp.vec2d),
        x3: wp.array(dtype=wp.vec3), scene: wp.array(dtype=int),
        nrm: wp.array(dtype=vec2), nrm_valid: wp.array(dtype=int),
    ):
        """Outward normal of an SPH surface particle i: minus the weighted offset of its body's particles
        within NORMAL_REACH r_i, sum_j w_j (x_j - x_i), w = (1 - d / R)^2 (the direction of minus the gradient
        of the body's colour function smoothed over R; in axisymmetry with the particles' mirror
        images across the axis). valid = 0 where that centroid lies less than NORMAL_MIN_OFFSET r_i inside
        (an interior particle, a one-particle-thick jet, an isolated particle): no normal there."""
        i = wp.tid()
        nrm[i] = vec2()
        nrm_valid[i] = 0
        if kind[i] != KIND_PARTICLE or active[i] == 0:
            return
        xi = pt_x[i]
        ri = f64(radius[i])
        reach = f64(NORMAL_REACH) * ri
        rq = reach
        mirror = int(0)
        if axisym != 0 and xi[1] < reach:
            mirror = 1
            rq = reach + f64(2.0) * wp.max(xi[1], f64(0.0))
        acc = wp.vec2d(f64(0.0), f64(0.0))
        wsum = f64(0.0)
        q = wp.hash_grid_query(grid, x3[i], float(rq), scene_of(scene, i))
        j = int(0)
        while wp.hash_grid_query_next(q, j):
            if body[j] != body[i] or kind[j] != KIND_PARTICLE:
                continue
            xj = pt_x[j]
            if j != i:
                d = xj - xi
                dist = wp.length(d)
                if dist < reach:
                    w = (f64(1.0) - dist / reach) * (f64(1.0) - dist / reach)
                    acc = acc + d * w
                    wsum = wsum + w
            if mirror != 0:
                dm = wp.vec2d(xj[0] - xi[0], -xj[1] - xi[1])
                dist = wp.length(dm)
                if dist < reach and dist > f64(0.0):
                    w = (f64(1.0) - dist / reach) * (f64(1.0) - dist / reach)
                    acc = acc + dm * w
                    wsum = wsum + w
        if wsum <= f64(0.0):
            return
        off = wp.length(acc)
        if off < f64(NORMAL_MIN_OFFSET) * ri * wsum:
            return
        n = acc * (f64(-1.0) / off)
        nrm[i] = vec2(scalar(n[0]), scalar(n[1]))
        nrm_valid[i] = 1

    @kernel
    def surface_planes(
        grid: wp.uint64, kind: wp.array(dtype=int), body: wp.array(dtype=int),
        radius: wp.array(dtype=scalar), pt_x: wp.array(dtype=wp.vec2d), x3: wp.array(dtype=wp.vec3),
        scene: wp.array(dtype=int),
        nrm: wp.array(dtype=vec2), nrm_valid: wp.array(dtype=int), plane: wp.array(dtype=int),
    ):
        """plane = 1: the surface of SPH particle i, as a feature others hit, is its tangent plane, the line
        through x_i + r_i n_i normal to n_i (else its disk). Only where the normal is valid, the plane is
        supported (a particle of its body lies near its tangent line, within r_i of it, on either side,
        between r_i and PLANE_REACH r_i along it: the body goes on along the plane; a lattice corner's
        chamfering plane has no support and would cut into a facing body's corner), and i is not covered
        (no particle of its body lies half a spacing or more further out within a spacing of its normal line:
        a particle one row in). A plane's normal (written over n_i) is normal to the secant through the nearest
        supports on either side."""
        i = wp.tid()
        plane[i] = 0
        if nrm_valid[i] == 0:
            return
        xi = pt_x[i]
        ri = f64(radius[i])
        ni = wp.vec2d(f64(nrm[i][0]), f64(nrm[i][1]))
        ti = wp.vec2d(-ni[1], ni[0])
        reach = f64(PLANE_REACH) * ri
        left = int(-1)
        right = int(-1)
        dl = reach
        dr = reach
        q = wp.hash_grid_query(grid, x3[i], float(reach), scene_of(scene, i))
        j = int(0)
        while wp.hash_grid_query_next(q, j):
            if j == i or body[j] != body[i] or kind[j] != KIND_PARTICLE:
                continue
            d = pt_x[j] - xi
            if wp.length(d) >= reach:
                continue
            along = wp.dot(d, ni)
            side = wp.dot(d, ti)
            if along > ri and wp.abs(side) < f64(2.0) * ri:
                return  # covered: i is not on the outer surface
            if wp.abs(along) < ri:
                if side > ri and side < dr:
                    right = j
                    dr = side
                elif side < -ri and -side < dl:
                    left = j
                    dl = -side
        if left < 0 or right < 0:
            return
        # the plane's normal: normal to the secant through the nearest supports on either side (the surface's
        # slope; the centroid's direction tilts wherever the spacing varies along the surface)
        e = pt_x[right] - pt_x[left]
        ns = wp.normalize(wp.vec2d(e[1], -e[0]))
        if wp.dot(ns, ni) < f64(0.0):
            ns = -ns
        nrm[i] = vec2(scalar(ns[0]), scalar(ns[1]))
        plane[i] = 1

    @func
    def nearest_feature(grid: wp.uint64, r_query: float, n_bodies: int, depth_max: f64,
                        role: wp.array(dtype=int), corner: wp.array(dtype=int), kind: wp.array(dtype=int),
                        body: wp.array(dtype=int), radius: wp.array(dtype=scalar),
                        prev: wp.array(dtype=int), next: wp.array(dtype=int), pt_x: wp.array(dtype=wp.vec2d),
                        nrm: wp.array(dtype=vec2), plane: wp.array(dtype=int), smooth: wp.array(dtype=int),
                        use_plane: int, n_slave: wp.vec2d,
                        bs: int, xs: wp.vec2d, rs: f64, xq: wp.vec3, sq: int):
        """(a, b, w, gap, normal, body) of the nearest feature of another body (role[bs, bf] = 1) to the disk
        (xs, rs), searched around xq among the points of scene sq (a batch's grid is grouped by scene): a
        particle (b = -1) or the segment a -> b; a = -1 when none."""
        # Nearest feature: an SPH body's surface is made of its particles' pieces: the nearest particle (the
        # smallest disk gap |xs - xj| - rs - rj) owns the point; its piece is its tangent plane where it has
        # one (plane, use_plane: the smooth surface, a flat lattice's exactly) and its disk elsewhere. A
        # plane's gap is never above the disk's, so no slave disk ends inside the nearest master disk. A
        # mesh body's surface is the polyline, whose signed distance is the g of the segment with the
        # smallest |g + rs|. With both kinds around, the deeper of the two wins.
        big = f64(1.0e300)
        gp = big
        pj = int(-1)
        np_ = wp.vec2d(f64(0.0), f64(0.0))
        bp = int(0)
        best = big
        gs = big
        sa = int(-1)
        sb = int(-1)
        sw = f64(0.0)
        ns = wp.vec2d(f64(0.0), f64(0.0))
        bseg = int(0)
        q = wp.hash_grid_query(grid, xq, r_query, sq)
        j = int(0)
        while wp.hash_grid_query_next(q, j):
            bj = body[j]
            if bj == bs or role[bs * n_bodies + bj] == 0:
                continue
            if kind[j] == KIND_PARTICLE:
                d = xs - pt_x[j]
                dist = wp.length(d)
                g = dist - rs - f64(radius[j])
                # the grid's query also returns points of far cells (hashed together): only those within reach
                if dist > f64(0.0) and dist < f64(r_query) and g < gp and g > -depth_max:
                    gp = g
                    pj = j
                    np_ = d / dist
                    bp = bj
            else:
                mode = corner[bs * n_bodies + bj]
                for side in range(2):
                    a = prev[j]
                    b = j
                    if side == 1:
                        a = j
                        b = next[j]
                    if a >= 0 and b >= 0:
                        p = prev[a]
                        nx = next[b]
                        xp = pt_x[a]
                        xn = pt_x[b]
                        has_p = int(0)
                        has_n = int(0)
                        if p >= 0:
                            xp = pt_x[p]
                            has_p = 1
                        if nx >= 0:
                            xn = pt_x[nx]
                            has_n = 1
                        g, sn, w, ok = segment_gap(xs, rs, pt_x[a], pt_x[b], xp, has_p, xn, has_n, mode)
                        # nearest by the centre's distance to the polyline (|g + rs|), not by |g|
                        if ok != 0 and wp.abs(g + rs) < best and g > -depth_max:
                            best = wp.abs(g + rs)
                            gs = g
                            sa = a
                            sb = b
                            sw = w
                            ns = sn
                            bseg = bj
        if pj >= 0 and use_plane != 0:
            if plane[pj] != 0 and smooth[bs * n_bodies + bp] != 0:
                # the plane piece reaches a spacing to either side of its particle (a flat row's pieces
                # overlap); deeper than depth_max is the far side, as for the disks
                nj = wp.vec2d(f64(nrm[pj][0]), f64(nrm[pj][1]))
                d = xs - pt_x[pj]
                rj = f64(radius[pj])
                gplane = wp.dot(d, nj) - rs - rj
                if wp.abs(d[0] * nj[1] - d[1] * nj[0]) < f64(2.0) * rj:
                    # a slave on a plane itself (n_slave, else 0) facing this one within 60 degrees: the
                    # common normal of the two planes, (n_j - n_s) / |n_j - n_s|, so that two mirror-image
                    # surfaces meet along their mirror plane, as a body meets a rigid wall
                    if wp.dot(nj, n_slave) < f64(-0.5):
                        nj = wp.normalize(nj - n_slave)
                        gplane = wp.dot(d, nj) - rs - rj
                    if gplane > -depth_max:
                        gp = gplane
                        np_ = nj
        if pj >= 0 and gp < gs:
            return pj, int(-1), f64(0.0), gp, np_, bp
        return sa, sb, sw, gs, ns, bseg

    @func
    def slave_nearest(
        grid: wp.uint64, r_slave: float, n_bodies: int, depth_max: f64,
        role: wp.array(dtype=int), corner: wp.array(dtype=int),
        kind: wp.array(dtype=int), body: wp.array(dtype=int), radius: wp.array(dtype=scalar),
        prev: wp.array(dtype=int), next: wp.array(dtype=int),
        pt_x: wp.array(dtype=wp.vec2d), x3: wp.array(dtype=wp.vec3),
        nrm: wp.array(dtype=vec2), plane: wp.array(dtype=int), smooth: wp.array(dtype=int),
        scene: wp.array(dtype=int), s: int,
    ):
        """Point s's nearest feature of another body (nearest_feature, s as a slave; its own plane normal where
        it has one): (a, b, w, gap, normal, body of the feature)."""
        n_slave = wp.vec2d(f64(0.0), f64(0.0))
        if plane[s] != 0:
            n_slave = wp.vec2d(f64(nrm[s][0]), f64(nrm[s][1]))
        fa, fb, fw, gap, f_nrm, fbody = nearest_feature(grid, r_slave, n_bodies, depth_max, role, corner, kind,
                                                        body, radius, prev, next, pt_x, nrm, plane, smooth, 1,
                                                        n_slave, body[s], pt_x[s], f64(radius[s]), x3[s],
                                                        scene_of(scene, s))
        return fa, fb, fw, gap, f_nrm, fbody

    @func
    def keep_feature(
        s: int, fa: int, fb: int, fw: f64, gap: f64, f_nrm: wp.vec2d, fbody: int,
        s_a: wp.array(dtype=int), s_b: wp.array(dtype=int), s_w: wp.array(dtype=scalar),
        s_n: wp.array(dtype=vec2), s_gap: wp.array(dtype=scalar), s_fbody: wp.array(dtype=int),
    ):
        """Stores point s's feature (the slave arrays read by the impulse kernels)."""
        s_a[s] = fa
        s_b[s] = fb
        s_w[s] = scalar(fw)
        s_n[s] = vec2(scalar(f_nrm[0]), scalar(f_nrm[1]))
        s_gap[s] = scalar(gap)
        s_fbody[s] = fbody

    @kernel
    def find_features(
        grid: wp.uint64, r_slave: float, n_bodies: int, depth_max: f64,
        role: wp.array(dtype=int), corner: wp.array(dtype=int),
        kind: wp.array(dtype=int), body: wp.array(dtype=int), radius: wp.array(dtype=scalar),
        prev: wp.array(dtype=int), next: wp.array(dtype=int),
        pt_x: wp.array(dtype=wp.vec2d), x3: wp.array(dtype=wp.vec3),
        nrm: wp.array(dtype=vec2), plane: wp.array(dtype=int), smooth: wp.array(dtype=int),
        scene: wp.array(dtype=int),
        s_a: wp.array(dtype=int), s_b: wp.array(dtype=int), s_w: wp.array(dtype=scalar),
        s_n: wp.array(dtype=vec2), s_gap: wp.array(dtype=scalar), s_fbody: wp.array(dtype=int),
    ):
        """Nearest feature of another body (role[bs, bf] = 1: s is a slave of bf in this pass), its gap and
        normal; s_a = -1 unless s penetrates (gap < 0). Every point is tested, an SPH particle inside its body
        (not a surface particle) too: one pressed into a disordered contact surface can have a full support."""
        s = wp.tid()
        s_a[s] = -1
        fa, fb, fw, gap, f_nrm, fbody = slave_nearest(grid, r_slave, n_bodies, depth_max, role, corner, kind, body,
                                                      radius, prev, next, pt_x, x3, nrm, plane, smooth, scene, s)
        if fa < 0 or gap >= f64(0.0):
            return
        keep_feature(s, fa, fb, fw, gap, f_nrm, fbody, s_a, s_b, s_w, s_n, s_gap, s_fbody)

    @kernel
    def find_heat_pairs(
        grid: wp.uint64, r_slave: float, reach: float, n_bodies: int, depth_max: f64, gap_frac: f64,
        role: wp.array(dtype=int), corner: wp.array(dtype=int),
        kind: wp.array(dtype=int), body: wp.array(dtype=int), radius: wp.array(dtype=scalar),
        prev: wp.array(dtype=int), next: wp.array(dtype=int), active: wp.array(dtype=int),
        pt_x: wp.array(dtype=wp.vec2d), x3: wp.array(dtype=wp.vec3),
        nrm: wp.array(dtype=vec2), plane: wp.array(dtype=int), smooth: wp.array(dtype=int),
        scene: wp.array(dtype=int), clock: wp.array(dtype=wp.float64), counters: wp.array(dtype=int),
        h_a: wp.array(dtype=int), h_a2: wp.array(dtype=int), h_w2: wp.array(dtype=scalar),
    ):
        """The heat facet of point s (an SPH surface particle's disk, or the boundary segment s -> next(s) of
        a mesh, at its midpoint) and the nearest feature of another body (role[bs, bf] = 1) it touches:
        h_a = that particle or the segment's first node when the gap is below gap_frac times the larger of the
        facet's and the feature's sizes (a particle's spacing, a segment's length; the union of disks of an
        SPH surface dips by up to (sqrt 2 - 1) r = 0.21 spacings between its particles), else -1. On a segment
        the facet (its extent along the segment: its size) may overhang an end: that share h_w2 goes to the
        neighbouring segment (first node h_a2, -1: none), on the side of the larger overhang. On a particle
        the facet is shared with the next nearest surface particle of that body (h_a2) by the overlaps of the
        extents along their line (the facet's size, the particles' spacings). A pair whose
        points lie farther apart than `reach` (the radius of the exchange's gather) or whose feature is not a
        surface point is not formed, so that the gather (over surface points) always sees it: what one side
        gains the other loses, however the surfaces have stretched."""
        s = wp.tid()
        sq = scene_of(scene, s)
        if held(clock, counters, sq):  # a scene waiting at its stop keeps its stop's pairs
            return
        h_a[s] = -1
        h_a2[s] = -1
        h_w2[s] = scalar(0.0)
        if active[s] == 0:
            return
        xs = pt_x[s]
        rs = f64(radius[s])
        xq = x3[s]
        size = f64(2.0) * rs
        if kind[s] == KIND_NODE:
            nx = next[s]
            if nx < 0:
                return
            size = wp.length(pt_x[nx] - xs)
            xs = f64(0.5) * (xs + pt_x[nx])
            rs = f64(0.0)
            xq = wp.vec3(float(xs[0]), float(xs[1]), 0.0)
        fa, fb, fw, gap, f_nrm, fbody = nearest_feature(grid, r_slave, n_bodies, depth_max, role, corner, kind,
                                                        body, radius, prev, next, pt_x, nrm, plane,
                                                        smooth, 0, wp.vec2d(f64(0.0), f64(0.0)), body[s], xs,
                                                        rs, xq, sq)
        if fa < 0 or active[fa] == 0 or wp.length(x3[fa] - x3[s]) >= reach:
            return  # a feature inside its body (not a surface point) or beyond the gather makes no pair
        tol = size  # the larger of the facet's and the feature's sizes
        if fb >= 0:
            tol = wp.max(tol, wp.length(pt_x[fb] - pt_x[fa]))
        else:
            tol = wp.max(tol, f64(2.0) * f64(radius[fa]))
        if gap >= gap_frac * tol:
            return
        h_a[s] = fa
        if fb < 0:  # a particle: share with the next nearest surface particle of its body by overlap along
            # the line of the two (that body's surface there), the extents being the spacings
            j2 = int(-1)
            best = f64(1.0e300)
            q = wp.hash_grid_query(grid, xq, r_slave, sq)
            j = int(0)
            while wp.hash_grid_query_next(q, j):
                if j != fa and body[j] == fbody and kind[j] == KIND_PARTICLE and active[j] != 0:
                    dj = wp.length(xs - pt_x[j])
                    if dj < best:
                        best = dj
                        j2 = j
            if j2 >= 0 and wp.length(x3[j2] - x3[s]) < reach:
                e = pt_x[j2] - pt_x[fa]
                l12 = wp.length(e)
                ct = wp.dot(xs - pt_x[fa], e) / l12
                half = f64(0.5) * size
                r1 = f64(radius[fa])
                r2 = f64(radius[j2])
                o1 = wp.max(wp.min(ct + half, r1) - wp.max(ct - half, -r1), f64(0.0))
                o2 = wp.max(wp.min(ct + half, l12 + r2) - wp.max(ct - half, l12 - r2), f64(0.0))
                if o2 > f64(0.0):
                    h_a2[s] = j2
                    h_w2[s] = scalar(o2 / (o1 + o2))
        if fb >= 0:  # the facet's overhang past the segment's ends, along it
            e = pt_x[fb] - pt_x[fa]
            length = wp.length(e)
            t = wp.dot(xs - pt_x[fa], e) / length
            half = f64(0.5) * size
            out_hi = wp.max(t + half - length, f64(0.0))
            out_lo = wp.max(half - t, f64(0.0))
            a2 = int(-1)
            out = f64(0.0)
            if out_hi >= out_lo:
                if next[fb] >= 0:
                    a2 = fb  # the next segment starts at b
                    out = out_hi
            elif prev[fa] >= 0:
                a2 = prev[fa]
                out = out_lo
            if a2 >= 0 and out > f64(0.0) and wp.length(x3[a2] - x3[s]) < reach:
                h_a2[s] = a2
                h_w2[s] = scalar(wp.min(out / size, f64(1.0)))

    @kernel
    def feature_load(
        grid: wp.uint64, r_gather: float, x3: wp.array(dtype=wp.vec3), scene: wp.array(dtype=int),
        s_a: wp.array(dtype=int), s_b: wp.array(dtype=int), s_w: wp.array(dtype=scalar), load: wp.array(dtype=scalar),
    ):
        """load_k = sum of the weights of the slaves whose feature holds point k (gathered)."""
        k = wp.tid()
        total = scalar(0.0)
        q = wp.hash_grid_query(grid, x3[k], r_gather, scene_of(scene, k))
        s = int(0)
        while wp.hash_grid_query_next(q, s):
            a = s_a[s]
            if a == k:
                total += scalar(1.0) - s_w[s]
            elif a >= 0 and s_b[s] == k:
                total += s_w[s]
        load[k] = total

    @func
    def pair_inverse_mass(s: int, fa: int, fb: int, wb: scalar, mass: wp.array(dtype=scalar),
                          load: wp.array(dtype=scalar), pt_v: wp.array(dtype=vec2)):
        """(inverse mass of slave s against its feature fa (-fb, weight wb of b), its velocity relative to the
        feature's point): the row sum 1/m_s + sum_k w_sk load_k / m_k (slave_impulse)."""
        wa = scalar(1.0) - wb
        inv = scalar(1.0) / mass[s] + wa * load[fa] / mass[fa]
        vf = pt_v[fa] * wa
        if fb >= 0:
            inv = inv + wb * load[fb] / mass[fb]
            vf = vf + pt_v[fb] * wb
        return inv, pt_v[s] - vf

    @kernel
    def find_bonded(
        grid: wp.uint64, r_slave: float, n_bodies: int, depth_max: f64,
        role: wp.array(dtype=int), corner: wp.array(dtype=int),
        kind: wp.array(dtype=int), body: wp.array(dtype=int), radius: wp.array(dtype=scalar),
        prev: wp.array(dtype=int), next: wp.array(dtype=int),
        pt_x: wp.array(dtype=wp.vec2d), x3: wp.array(dtype=wp.vec3),
        nrm: wp.array(dtype=vec2), plane: wp.array(dtype=int), smooth: wp.array(dtype=int),
        scene: wp.array(dtype=int), bond: wp.array(dtype=int),
        s_a: wp.array(dtype=int), s_b: wp.array(dtype=int), s_w: wp.array(dtype=scalar),
        s_n: wp.array(dtype=vec2), s_gap: wp.array(dtype=scalar), s_fbody: wp.array(dtype=int),
    ):
        """[[contact]] bond, after find_features: a bonded point (bond = 1 + the body it is tied to) that does
        not penetrate keeps its nearest feature of that body whatever its gap (>= 0: the tie holds it there),
        as find_features would give it."""
        s = wp.tid()
        f = bond[s] - 1
        if f < 0 or s_a[s] >= 0:
            return
        fa, fb, fw, gap, f_nrm, fbody = slave_nearest(grid, r_slave, n_bodies, depth_max, role, corner, kind, body,
                                                      radius, prev, next, pt_x, x3, nrm, plane, smooth, scene, s)
        if fa < 0 or fbody != f:
            return
        keep_feature(s, fa, fb, fw, gap, f_nrm, fbody, s_a, s_b, s_w, s_n, s_gap, s_fbody)

    @kernel
    def bond_tie(
        n_bodies: int, n_sph: int, axisym: int, body: wp.array(dtype=int), radius: wp.array(dtype=scalar),
        pt_x: wp.array(dtype=wp.vec2d), pt_v: wp.array(dtype=vec2), mass: wp.array(dtype=scalar),
        load: wp.array(dtype=scalar), eps_p: wp.array(dtype=scalar), temp: wp.array(dtype=scalar),
        bond_pair: wp.array(dtype=int), bond_eps: wp.array(dtype=scalar), bond_temp: wp.array(dtype=scalar),
        bond_strength: wp.array(dtype=scalar),
        scene: wp.array(dtype=int), clock: wp.array(dtype=wp.float64), counters: wp.array(dtype=int),
        s_a: wp.array(dtype=int), s_b: wp.array(dtype=int), s_w: wp.array(dtype=scalar),
        s_n: wp.array(dtype=vec2), s_gap: wp.array(dtype=scalar), s_fbody: wp.array(dtype=int),
        s_j: wp.array(dtype=vec2), s_dx: wp.array(dtype=vec2), bond: wp.array(dtype=int),
    ):
        """[[contact]] bond, after slave_impulse: slave particle s of a bonding pair (bond_pair[b_s, b_f] = 1)
        bonds (bond = 1 + f) when it penetrates and its plastic strain >= bond_eps and its temperature >=
        bond_temp (a negative threshold: no such criterion). A bonded point's impulse removes its whole velocity
        relative to the feature (J = -v_rel / inv: separating normal and tangential parts too), unless the
        normal tension that needs, -J.n / (dt A) (A = 2 r per unit depth, 2 pi y 2 r in axisymmetry: the
        particle's facet; dt = (dt^(n-1/2) + dt^(n+1/2)) / 2, the span of this step's kick, judged only where
        dt > 0), exceeds bond_strength: then it is released
        for good (bond = -(1 + f)) and keeps the ordinary contact impulse. A tied point keeps the positional
        impulse of slave_impulse at any gap: it is put back on the surface (gap 0), which the velocity tie alone
        would let drift by the forces' dt^2 terms. The impulse is shared with the feature as any other
        (apply_pass): momentum is conserved pair by pair. A point released at a positive gap drops its
        feature (s_a = -1): no contact impulse, no position pulled onto the surface."""
        s = wp.tid()
        fa = s_a[s]
        if fa < 0 or s >= n_sph:
            return
        sq = scene_of(scene, s)
        if held(clock, counters, sq):
            return
        f = s_fbody[s]
        key = body[s] * n_bodies + f
        if bond_pair[key] == 0:
            return
        st = bond[s]
        if st == 0 and s_gap[s] < scalar(0.0):
            ok = int(1)
            if bond_eps[key] >= scalar(0.0) and eps_p[s] < bond_eps[key]:
                ok = 0
            if bond_temp[key] >= scalar(0.0):
                if temp[s] < bond_temp[key]:
                    ok = 0
            if ok != 0:
                st = f + 1
                bond[s] = st
        if st != f + 1:
            return
        inv, vrel = pair_inverse_mass(s, fa, s_b[s], s_w[s], mass, load, pt_v)
        jv = vrel * (scalar(-1.0) / inv)
        jn = wp.dot(jv, s_n[s])
        if jn < scalar(0.0):  # the tie pulls: tension across the bond
            area = f64(2.0) * f64(radius[s])
            if axisym != 0:
                area = area * f64(2.0 * wp.pi) * pt_x[s][1]
            # the impulse removes the relative velocity of this step's kick, which spans (dt^(n-1/2) + dt^(n+1/2))
            # / 2 (sph.py: integrate; commit_dt follows the contact passes): the traction is J over that span.
            # dt^(n+1/2) alone overstates it where the steps differ: the step clamped to end at a stop (by any
            # fraction of a step) judged the kick's impulse over that fraction and released sound bonds.
            span = f64(0.5) * (clock[sq * N_CLOCK + DT_HALF] + clock[sq * N_CLOCK + DT_NEXT])
            if span > f64(0.0) and f64(-jn) > f64(bond_strength[key]) * span * area:
                bond[s] = -(f + 1)
                if s_gap[s] >= scalar(0.0):
                    s_a[s] = -1  # apart: no contact at all (find_bonded gave it its feature)
                return
        s_j[s] = jv

    @kernel
    def slave_impulse(
        n_bodies: int, friction: wp.array(dtype=scalar), body: wp.array(dtype=int), pt_v: wp.array(dtype=vec2),
        mass: wp.array(dtype=scalar), load: wp.array(dtype=scalar),
        s_a: wp.array(dtype=int), s_b: wp.array(dtype=int), s_w: wp.array(dtype=scalar),
        s_n: wp.array(dtype=vec2), s_gap: wp.array(dtype=scalar), s_fbody: wp.array(dtype=int),
        s_j: wp.array(dtype=vec2), s_dx: wp.array(dtype=vec2),
    ):
        """Impulse J and positional impulse X of a penetrating slave. The inverse mass is the row sum of the
        coupled system, 1/m_s + sum_k w_sk load_k / m_k: with several slaves on one feature node their
        impulses then add up to the exact correction where they agree and never overshoot (one slave:
        the pair's exact value)."""
        s = wp.tid()
        fa = s_a[s]
        if fa < 0:
            return
        inv, vrel = pair_inverse_mass(s, fa, s_b[s], s_w[s], mass, load, pt_v)
        n = s_n[s]
        vn = wp.dot(vrel, n)
        jv = vec2()
        if vn < scalar(0.0):
            jn = -vn / inv
            jv = n * jn
            mu = friction[body[s] * n_bodies + s_fbody[s]]
            if mu > scalar(0.0):
                vt = vrel - n * vn
                lt = wp.length(vt)
                if lt > scalar(0.0):
                    jt = wp.min(lt / inv, mu * jn)
                    jv = jv - vt * (jt / lt)
        s_j[s] = jv
        s_dx[s] = n * (-s_gap[s] / inv)

    @kernel
    def apply_pass(
        grid: wp.uint64, r_gather: float, x3: wp.array(dtype=wp.vec3), scene: wp.array(dtype=int),
        mass: wp.array(dtype=scalar),
        s_a: wp.array(dtype=int), s_b: wp.array(dtype=int), s_w: wp.array(dtype=scalar),
        s_j: wp.array(dtype=vec2), s_dx: wp.array(dtype=vec2),
        pt_x: wp.array(dtype=wp.vec2d), pt_v: wp.array(dtype=vec2),
        x_out: wp.array(dtype=wp.vec2d), v_out: wp.array(dtype=vec2),
    ):
        """Point k gathers its own slave impulse and its shares as a feature node of nearby slaves."""
        k = wp.tid()
        dj = vec2()
        dx = vec2()
        if s_a[k] >= 0:
            dj = s_j[k]
            dx = s_dx[k]
        q = wp.hash_grid_query(grid, x3[k], r_gather, scene_of(scene, k))
        s = int(0)
        while wp.hash_grid_query_next(q, s):
            a = s_a[s]
            if s == k or a < 0:
                continue
            wk = scalar(0.0)
            if a == k:
                wk = scalar(1.0) - s_w[s]
            elif s_b[s] == k:
                wk = s_w[s]
            else:
                continue
            dj = dj - s_j[s] * wk
            dx = dx - s_dx[s] * wk
        inv_m = scalar(1.0) / mass[k]
        v_out[k] = pt_v[k] + dj * inv_m
        x_out[k] = pt_x[k] + wp.vec2d(f64(dx[0] * inv_m), f64(dx[1] * inv_m))

    @func
    def penalty_sum(grid: wp.uint64, r_query: float, n_bodies: int, penalty: wp.array(dtype=int),
                    kind: wp.array(dtype=int), body: wp.array(dtype=int), radius: wp.array(dtype=scalar),
                    pt_x: wp.array(dtype=wp.vec2d), x3: wp.array(dtype=wp.vec3),
                    stiffness: wp.array(dtype=scalar), scene: wp.array(dtype=int), i: int):
        """(force on particle i, its half of its pairs' energy) from the penalty pairs: every particle j of a
        body in a penalty pair with i's (penalty[b_i, b_j] = 1) whose disk overlaps i's, by
        delta = r_i + r_j - |x_i - x_j| > 0, pushes along x_i - x_j with k_ij delta, the pair's potential
        k_ij delta^2 / 2, k_ij = k_i k_j / (k_i + k_j) (the two half-layers in series). The same floating-point
        operations in either order: the pair's forces are equal and opposite to the bit."""
        f = wp.vec2d(f64(0.0), f64(0.0))
        e = f64(0.0)
        bi = body[i]
        xi = pt_x[i]
        ri = f64(radius[i])
        ki = f64(stiffness[i])
        q = wp.hash_grid_query(grid, x3[i], r_query, scene_of(scene, i))
        j = int(0)
        while wp.hash_grid_query_next(q, j):
            if kind[j] != KIND_PARTICLE:
                continue
            bj = body[j]
            if bj == bi or penalty[bi * n_bodies + bj] == 0:
                continue
            d = xi - pt_x[j]
            dist = wp.length(d)
            d0 = ri + f64(radius[j])
            if dist < d0 and dist > f64(0.0):
                df, de, k = pair_spring(d, dist, d0, ki, f64(stiffness[j]))
                f = f + df
                e = e + de
        return f, e

    @func
    def segment_penalty(grid: wp.uint64, r_slave: float, n_bodies: int, depth_max: f64,
                        pen_role: wp.array(dtype=int), corner: wp.array(dtype=int), kind: wp.array(dtype=int),
                        body: wp.array(dtype=int), radius: wp.array(dtype=scalar), prev: wp.array(dtype=int),
                        next: wp.array(dtype=int), pt_x: wp.array(dtype=wp.vec2d), x3: wp.array(dtype=wp.vec3),
                        nrm: wp.array(dtype=vec2), plane: wp.array(dtype=int), smooth: wp.array(dtype=int),
                        scene: wp.array(dtype=int), stiffness: wp.array(dtype=scalar),
                        body_bulk: wp.array(dtype=scalar), s: int):
        """(a, b, w, n, d, k) of slave point s (a node, or a particle's disk) in a penalty pair with a mesh
        body (pen_role[b_s, b_f] = 1): its penetration d > 0 of the nearest point of that body's boundary
        polyline (nearest_feature: the segment a -> b at w along it, or its corner node, w = 0 / 1, with the
        corner rule's continuous signed distance), the outward normal n there and the pair's stiffness
        k = stiffness_s K_f / (K_s + K_f) (stiffness_s = 2 K_s A_s / l_s: the slave's facet A_s over its layer
        l_s; warp_impact/contact.py: ContactSet._penalty_layout); a = -1 when s does not penetrate. A slave with
        a spring lies within depth_max + 2 r_max of its segment (nearest_feature keeps depths below depth_max):
        penalty_gather finds it from the segment's midpoint."""
        zero = wp.vec2d(f64(0.0), f64(0.0))
        bs = body[s]
        fa, fb, fw, gap, f_nrm, fbody = nearest_feature(grid, r_slave, n_bodies, depth_max, pen_role, corner, kind,
                                                        body, radius, prev, next, pt_x, nrm, plane, smooth, 0,
                                                        zero, bs, pt_x[s], f64(radius[s]), x3[s], scene_of(scene, s))
        if fa < 0 or fb < 0 or gap >= f64(0.0):
            return int(-1), int(-1), f64(0.0), zero, f64(0.0), f64(0.0)
        k_s = f64(body_bulk[bs])
        k_f = f64(body_bulk[fbody])
        return fa, fb, fw, f_nrm, -gap, f64(stiffness[s]) * k_f / (k_s + k_f)

    @kernel
    def penalty_features(
        grid: wp.uint64, r_slave: float, n_bodies: int, depth_max: f64,
        pen_role: wp.array(dtype=int), corner: wp.array(dtype=int), kind: wp.array(dtype=int),
        body: wp.array(dtype=int), radius: wp.array(dtype=scalar), prev: wp.array(dtype=int),
        next: wp.array(dtype=int), pt_x: wp.array(dtype=wp.vec2d), x3: wp.array(dtype=wp.vec3),
        nrm: wp.array(dtype=vec2), plane: wp.array(dtype=int), smooth: wp.array(dtype=int),
        scene: wp.array(dtype=int), stiffness: wp.array(dtype=scalar), body_bulk: wp.array(dtype=scalar),
        clock: wp.array(dtype=wp.float64), counters: wp.array(dtype=int),
        s_a: wp.array(dtype=int), s_b: wp.array(dtype=int), s_w: wp.array(dtype=scalar),
        s_j: wp.array(dtype=vec2),
    ):
        """Penalty pairs with a mesh body, at x^n: slave s's segment (s_a -> s_b, s_w along it) and the force
        on s, s_j = k d n (segment_penalty); s_a = -1 when it does not penetrate. penalty_gather shares the
        reaction -s_j with the segment's two nodes by the linear shape functions (1 - w, w)."""
        s = wp.tid()
        s_a[s] = -1
        if held(clock, counters, scene_of(scene, s)):
            return
        fa, fb, fw, n, d, k = segment_penalty(grid, r_slave, n_bodies, depth_max, pen_role, corner, kind, body,
                                              radius, prev, next, pt_x, x3, nrm, plane, smooth, scene, stiffness,
                                              body_bulk, s)
        if fa < 0:
            return
        s_a[s] = fa
        s_b[s] = fb
        s_w[s] = scalar(fw)
        s_j[s] = vec2(scalar(n[0] * k * d), scalar(n[1] * k * d))

    @func
    def penalty_gather(grid: wp.uint64, r_seg: float, prev: wp.array(dtype=int), next: wp.array(dtype=int),
                       x3: wp.array(dtype=wp.vec3), scene: wp.array(dtype=int),
                       s_a: wp.array(dtype=int), s_b: wp.array(dtype=int), s_w: wp.array(dtype=scalar),
                       s_j: wp.array(dtype=vec2), k: int):
        """The segment penalty's force on point k: its own as a slave, minus (1 - w) or w of the force of each
        slave on either boundary segment at k (prev -> k, k -> next), gathered in the grid's order, no atomics,
        around the segment's midpoint within half its current length + r_seg (r_seg: the farthest a slave with
        a spring lies from its segment, segment_penalty), so that no slave is missed however the boundary has
        stretched. The shares are those of the linear shape functions at the slave's projection, and the
        slave's force is along the normal there: the three forces add to zero and so do their moments (the
        slave lies on the normal through its projection): momentum and angular momentum are kept to round-off."""
        f = wp.vec2d(f64(0.0), f64(0.0))
        if s_a[k] >= 0:
            f = wp.vec2d(f64(s_j[k][0]), f64(s_j[k][1]))
        sq = scene_of(scene, k)
        for side in range(2):
            a = prev[k]
            b = k
            if side == 1:
                a = k
                b = next[k]
            if a < 0 or b < 0:
                continue
            mid = (x3[a] + x3[b]) * 0.5
            q = wp.hash_grid_query(grid, mid, 0.5 * wp.length(x3[b] - x3[a]) + r_seg, sq)
            s = int(0)
            while wp.hash_grid_query_next(q, s):
                if s_a[s] != a or s_b[s] != b or s == k:
                    continue
                wk = f64(s_w[s])
                if side == 1:
                    wk = f64(1.0) - wk
                f = f - wp.vec2d(f64(s_j[s][0]), f64(s_j[s][1])) * wk
        return f

    @kernel
    def penalty_force(
        grid: wp.uint64, r_penalty: float, r_seg: float, n_bodies: int, penalty: wp.array(dtype=int),
        pen_seg: int, kind: wp.array(dtype=int), body: wp.array(dtype=int), radius: wp.array(dtype=scalar),
        prev: wp.array(dtype=int), next: wp.array(dtype=int),
        pt_x: wp.array(dtype=wp.vec2d), x3: wp.array(dtype=wp.vec3), stiffness: wp.array(dtype=scalar),
        scene: wp.array(dtype=int), clock: wp.array(dtype=wp.float64), counters: wp.array(dtype=int),
        s_a: wp.array(dtype=int), s_b: wp.array(dtype=int), s_w: wp.array(dtype=scalar),
        s_j: wp.array(dtype=vec2), p_mass: wp.array(dtype=scalar),
        acc: wp.array(dtype=vec2),
    ):
        """[[contact]] normal = "penalty": adds the penalty pairs' force on particle i (penalty_sum; with
        pen_seg, a pair with a mesh body: its force as a slave of a segment, penalty_features) over its
        carried mass to its acceleration a^n (the leapfrog then integrates a conservative force)."""
        i = wp.tid()
        if held(clock, counters, scene_of(scene, i)):  # as the forces of a scene waiting at its stop
            return
        f, e = penalty_sum(grid, r_penalty, n_bodies, penalty, kind, body, radius, pt_x, x3, stiffness,
                           scene, i)
        if pen_seg != 0:
            f = f + penalty_gather(grid, r_seg, prev, next, x3, scene, s_a, s_b, s_w, s_j, i)
        inv_m = f64(1.0) / f64(p_mass[i])
        acc[i] = acc[i] + vec2(scalar(f[0] * inv_m), scalar(f[1] * inv_m))

    @kernel
    def penalty_node_force(
        grid: wp.uint64, r_seg: float, n_sph: int, node_of: wp.array(dtype=int), prev: wp.array(dtype=int),
        next: wp.array(dtype=int), x3: wp.array(dtype=wp.vec3), scene: wp.array(dtype=int), clock: wp.array(dtype=wp.float64), counters: wp.array(dtype=int),
        s_a: wp.array(dtype=int), s_b: wp.array(dtype=int), s_w: wp.array(dtype=scalar),
        s_j: wp.array(dtype=vec2),
        node_force: wp.array(dtype=vec2),
    ):
        """The segment penalty's force on boundary node node_of[i] (penalty_gather), for the node kick
        (kernels/wilkins.py: node_update, contact_force); other nodes' entries stay 0."""
        i = wp.tid()
        k = n_sph + i
        if held(clock, counters, scene_of(scene, k)):
            return
        f = penalty_gather(grid, r_seg, prev, next, x3, scene, s_a, s_b, s_w, s_j, k)
        node_force[node_of[i]] = vec2(scalar(f[0]), scalar(f[1]))

    @kernel
    def penalty_energy(
        grid: wp.uint64, r_penalty: float, r_slave: float, n_bodies: int, depth_max: f64,
        penalty: wp.array(dtype=int), pen_seg: int, pen_role: wp.array(dtype=int), corner: wp.array(dtype=int),
        kind: wp.array(dtype=int), body: wp.array(dtype=int), radius: wp.array(dtype=scalar),
        prev: wp.array(dtype=int), next: wp.array(dtype=int), pt_x: wp.array(dtype=wp.vec2d),
        x3: wp.array(dtype=wp.vec3), nrm: wp.array(dtype=vec2), plane: wp.array(dtype=int),
        smooth: wp.array(dtype=int), stiffness: wp.array(dtype=scalar), body_bulk: wp.array(dtype=scalar),
        scene: wp.array(dtype=int), pen_pt: wp.array(dtype=int), slot: int, order: wp.array(dtype=int),
        block_lo: wp.array(dtype=int), block_hi: wp.array(dtype=int), rows: wp.array2d(dtype=wp.float64),
    ):
        """The penalty springs' potential energy in rows[r][slot], block r in order (stages/clock.TotalsPlan,
        reduced into the bodies' totals): of the particles' plan (pen_pt empty: element q is point q), each
        particle's half of its particle pairs' k delta^2 / 2 and, as a slave of a mesh segment, its k d^2 / 2;
        of the nodes' plan (pen_pt: the contact point of each node, -1 inside), each boundary node's k d^2 / 2
        as a slave (segment_penalty)."""
        r = wp.tid()
        clear_row(rows, r)
        for q in range(block_lo[r], block_hi[r]):
            i = order[q]
            e = f64(0.0)
            if pen_pt.shape[0] > 0:
                i = pen_pt[i]
                if i < 0:
                    continue
            else:
                f, e_pair = penalty_sum(grid, r_penalty, n_bodies, penalty, kind, body, radius, pt_x, x3,
                                        stiffness, scene, i)
                e = e_pair
            if pen_seg != 0:
                fa, fb, fw, n, d, k = segment_penalty(grid, r_slave, n_bodies, depth_max, pen_role, corner, kind,
                                                      body, radius, prev, next, pt_x, x3, nrm, plane, smooth,
                                                      scene, stiffness, body_bulk, i)
                if fa >= 0:
                    e = e + f64(0.5) * k * d * d
            if e > f64(0.0):
                rows[r, slot] = rows[r, slot] + e

    @kernel
    def scatter_particles(axisym: int, pt_x: wp.array(dtype=wp.vec2d), pt_v: wp.array(dtype=vec2),
                          scene: wp.array(dtype=int), clock: wp.array(dtype=wp.float64),
                          counters: wp.array(dtype=int), x: wp.array(dtype=wp.vec2d), v: wp.array(dtype=vec2)):
        """In axisymmetry the axis mirrors particles here too: a correction along the line between two
        particles near the axis may push one across r = 0, where its ring volume 2 pi r A would be negative."""
        i = wp.tid()
        if held(clock, counters, scene_of(scene, i)):  # a scene waiting at its stop is left as it is
            return
        xi = pt_x[i]
        vi = pt_v[i]
        if axisym != 0 and xi[1] < f64(0.0):
            xi = wp.vec2d(xi[0], -xi[1])
            vi = vec2(vi[0], -vi[1])
        x[i] = xi
        v[i] = vi

    @kernel
    def scatter_nodes(n_sph: int, node_of: wp.array(dtype=int), on_axis: wp.array(dtype=int),
                      pt_x: wp.array(dtype=wp.vec2d), pt_v: wp.array(dtype=vec2),
                      scene: wp.array(dtype=int), clock: wp.array(dtype=wp.float64),
                      counters: wp.array(dtype=int), x: wp.array(dtype=wp.vec2d), v: wp.array(dtype=vec2)):
        """Nodes on the axis of an axisymmetric body stay on it (v_r = 0)."""
        i = wp.tid()
        k = n_sph + i
        if held(clock, counters, scene_of(scene, k)):
            return
        j = node_of[i]
        xk = pt_x[k]
        vk = pt_v[k]
        if on_axis.shape[0] > 0:
            if on_axis[j] != 0:
                xk = wp.vec2d(xk[0], x[j][1])
                vk = vec2(vk[0], scalar(0.0))
        x[j] = xk
        v[j] = vk

    return _ns(**locals())


def _ns(**kw):
    from types import SimpleNamespace
    return SimpleNamespace(**{k: v for k, v in kw.items() if isinstance(v, wp.Kernel)}, vec2=kw["vec2"])
