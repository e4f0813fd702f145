"""Heat conduction within and between bodies (SEED_DIGEST eq. 1.11-1.12), explicit and sub-cycled.

``build_thermal(scalar, axisym, dim=2)`` returns the kernels of one variant (one
module): corrected SPH particles and polygon cells (dim = 3, geometry = "3d": the particles' kernels only,
the same operator with 3-vectors and the 4 x 4 B; the sums and the proofs below hold as written). They advance
rho cp dT/dt = div(k grad T) over the mechanical step dt^(n-1/2) in n_sub
equal substeps, n_sub computed on the device; the conducted heat also goes
into the specific internal energy (E_H of eq. 1.11), so total energy stays
conserved (a held region exchanges heat with the body: energy then changes by
what flows through it). Free surfaces are adiabatic (the natural condition of both
schemes); elements with t_fixed > 0 are held at that temperature (a "fixed"
boundary) after every substep. Heat crosses contacts between bodies (below).

SPH (our discrete form). With the corrected gradient of kernels/sph.py,
    G_n = sum_m (T_m - T_n) g_nm,   g_nm = W(r_nm, h_n) V_m (B_n p(x_m - x_n))_{1,2} / h_n,
the flux f_n = -V_n k_n G_n (V_n q_n) and the dissipation potential
Phi = 1/2 sum_n V_n k_n |G_n|^2, the heat flow is Phi's gradient flow
(the discrete analogue of Biot's variational principle):
    C_m dT_m/dt = Q_m = -dPhi/dT_m = sum_n f_n . g_nm  -  f_m . S_m,   S_m = sum_k g_mk,
C_m = m_m cp_m (the carried mass). The divergence is the adjoint of the
gradient, so sum_m Q_m = 0 exactly (each pair's g_nm enters once with + and
once with -: conservative whatever B is, pseudo-inverse included), and
sum_m T_m Q_m = -2 Phi <= 0 (positive dissipation) for this part. In axisymmetry V is the
ring volume 2 pi r A: the weak form integrates div q over rings, so the
(1/r) d(r q_r)/dr term needs nothing extra. Pass 1 (sph_flux) forms G, f
and f . S per particle; pass 2 (sph_heat) gathers over neighbours with their
stored B_n (the same @wp.func as pass 1, so both passes see identical g_nm).
This "wide" operator (a gradient of a gradient) is blind to the particle-scale
mode (measured: a fixed-end profile comes out with odd-even wiggles of 2 % of
the temperature difference). A pairwise term damps it:
    Q_m += sum_n beta 2 V_m V_n k_mn F_mn J_mn,   J_mn = T_n - T_m - (G_m + G_n) . (x_n - x_m) / 2,
k_mn = 2 k_m k_n / (k_m + k_n), F = -W'(r, h_mn) / r >= 0 (Brookshaw's
weight), beta = SPH_STABILISATION = 1; in axisymmetry V_m V_n (ring
volumes) is divided by 2 pi (r_m + r_n) / 2, one ring factor, as the 2D
weight F needs (without it the term was 2 pi r times too weak: odd-even
errors of 9.8 % on an axial strip held at one end, 0.78 % with it). J_mn is antisymmetric (conservative
pair by pair) and vanishes for quadratic fields (the trapezoidal rule is exact
for them) wherever G is exact for them, so the operator stays exact for T
quadratic in x away from free surfaces in plane strain (tested); next to the
axis of an axisymmetric body it is not (x^2 gets 0.66 of its rate on the
first row: the ring-volume weights are not symmetric there), a second-order
error in practice. The term acts on the particle-scale noise only. Measured on a 12 x 10 block
(tests/test_conduction.py): the rate matrix has zero column sums
(conservation) and row sums (constants kept), a negative semi-definite
symmetric part (dissipation, jump term included) and real eigenvalues, the largest
lambda h^2 / alpha = 6.3 (plane strain), 6.2 (axisymmetric; 3.6 without the jump term's ring factor): explicit stability
needs dt < 2 / lambda = 0.32 h^2 / alpha; SPH_STABILITY = 0.15 keeps a factor 2.

Polygon cells: the flux through every face shared by two cells, two-point
plus a non-orthogonal correction,
    F_ab = G_f (T_b - T_a) + (grad_a + grad_b) / 2 . w_f,
    G_f = A_f / (d_a / k_a + d_b / k_b),   w_f = G_f ((d_a + d_b) n - (c_b - c_a)),
d_a = n . (x_f - c_a), d_b = n . (c_b - x_f) the distances of the centroids
to the face along its unit normal n (floored at 1e-2 of the face length),
A_f the edge length (plane strain) or the area 2 pi r_mid L of the frustum
it sweeps (axisymmetry); harmonic in k across material interfaces. F is
k A grad T . n exactly for a linear field (T_b - T_a = grad T . (c_b - c_a));
w_f = 0 where the centroids' line is normal to the face (rectangles,
undistorted quads: the plain two-point flux). grad_a is the least-squares
gradient over the face neighbours (exact for linear fields; none for a cell
whose neighbours' centroids are collinear), a third pass per substep. The
face quantities are computed by the cell of lower index from ITS corner of
the face, so both cells hold bitwise the same G and opposite w, and
F_ab = -F_ba exactly (conservative to round-off). Measured on the plane
Gaussian (sigma0 = 3 dx): quads 0.12 %, triangles 0.06 %, centroid-dual
polygons 0.22 % (0.07 % at half the spacing; without the correction 1.9 %
and 1.4 %: the two-point flux alone is inconsistent on skewed cells).
Explicit limit dt <= CELL_STABILITY C_a / sum_f G_f: for the two-point flux
the Gershgorin bound (stable and monotone; measured on square cells
lambda_max dx^2 / alpha = 7.8, so 2 / lambda = 0.26 dx^2 / alpha against the
0.25 used); with the correction no longer monotone but measured stable
(|lambda| dt = 1.3 on a polygon block, 1.96 on quads) with a negative
semi-definite symmetric part (dissipative) and eigenvalues real to 0.6 %.

Heat across contacts (perfect thermal contact; SEED_DIGEST section 1: temperature and heat flux
continuous across a contact). The contact stage (warp_impact/contact.py) pairs every contact FACET with
the feature of another body it touches: an SPH surface particle's facet is its disk (radius r = half its
spacing), a mesh facet is a boundary segment (point -> next point), a free face of one cell; the feature
is a particle or a segment (the segment's cell). Every facet of both bodies of a pair is paired once
(symmetric, so neither body is privileged and the facets of unequal spacings both cover the interface),
with half its area. Where facets do not face features one to one (unequal spacings, offset rows, polygon
boundaries, a curved body on a flat one) a facet shares its area with a second feature, the neighbouring
segment it overhangs or the next surface particle, by the overlap of their extents (kernels/contact.py:
find_heat_pairs); otherwise some elements would get no exchange at all (1.1-3.3 % errors in the
two-body test with 5 rows against 4, 0.03-0.51 % with the sharing). Between the facet's element s and the feature's element m flows
    Q_s = G_s (T_m - T_s),   G_s = (A_s / 2) / (d_s / k_s + d_m / k_m),
the series conductance of the two half-element layers: d is the distance from the element's centre to
the interface (a particle's r; a cell centroid's depth behind its face, as in the cell flux above), A_s
the facet's area (a segment's face area; a particle's V / (2 r), the face of its square in plane strain,
of its ring in axisymmetry). This is the two-point flux across a material interface with harmonic
conductivity: for linear profiles on both sides with continuous flux it is exact, so the interface
temperature comes out as the analytic (e1 T1 + e2 T2) / (e1 + e2), e = sqrt(k rho c), of two
semi-infinite bodies. What s gains, m loses (conservative pair by pair: sum m cp T is kept to round-off).
A cell takes Q into itself. An SPH particle must not: for a linear field the corrected-SPH operator
above loses through a free surface the flux f . sum_n V_n grad phi_m(x_n), distributed over the surface
rows as the shape functions AT THE SURFACE (measured on a lattice: 1.452, -0.405, -0.046, -0.001 of the
flux on rows 1-4; zeroth moment 1, first moment at the surface), so a flux put into the surface
particle alone leaves a dipole of Q r per facet: SPH-SPH contact was off by 2.5 % with it. The particle
instead deposits Q at its facet point x_s + o_s (o_s = r nu, nu towards the feature) with the weights
delta_ms + o_s . grad phi_m(x_s), exact in their zeroth and first moments (sum_m grad phi_m = 0 and
sum_m x_m grad phi_m = I). These are the divergence of the dipole Q_s o_s in the operator's own form,
so it is added to the flux f_s of pass 1 and gathered with it (conservative as f is): 0.38 %. (A
particle that is another facet's feature without a pair of its own has no facet: it takes that heat at
its centre.) The exchange's rate G / C (Gershgorin) is added to each element's explicit limit: to the
cells' sum of face conductances, and to the particles' 1 / dt. Measured (tests/test_contact_heat.py): the rate matrix
of two blocks with the exchange keeps zero column and row sums, a negative semi-definite symmetric part
(the dipole included) and |lambda| dt = 0.87 (SPH) / 1.8 (cells) < 2 with the solver's step. Pairs are
found at x^(n+1) after the contact corrections and used by the next step's conduction, at the same
positions (x^(n+1) is that step's x^n).

Sub-cycling: each step the elements' limits are reduced (atomic min) into
th_clock[TH_DT_MIN]; ``substeps`` sets n_sub = ceil(dt / dt_th) clamped to
[1, n_max], and asks the NEXT mechanical step to stay below n_max dt_th
(through the clock's candidate), so that the mechanical step is not
changed while n_sub <= n_max. The stage launches n_max substeps; those of
index >= n_sub return at once: the launch list is static and the step stays
capturable in a graph, with no host round trip. With local time steps (kernels/clock.py) a face of cells
conducts at the finer of their levels l, every 2^l base steps, its conductance taken 2^l times
(cell_conductance), and a cell with no face due skips the substeps. In a batch (kernels/clock.py)
each scene has its own th_clock slots (th_clock[s * N_TH_CLOCK + slot]) and so
its own substep count; particles, cells and contact points find their scene
in their ``scene`` arrays (empty in an ordinary run).
"""

import functools
import math
from typing import Any

import warp as wp

from . import module_decorators

from .clock import CFL, DT_CAND, DT_HALF, N_CLOCK, N_COUNTERS, SUBSTEP, scene_of
from .sph import dim_helpers, kernel_w

# th_clock slots (float64, on the device)
TH_DT_MIN, TH_DT_SUB, TH_N_SUB, N_TH_CLOCK = range(4)
# explicit limit of the SPH operator, dt <= SPH_STABILITY h^2 / alpha (see the docstring)
SPH_STABILITY = 0.15
# explicit limit of the cells: dt <= CELL_STABILITY C / sum_f G_f (1 is the two-point Gershgorin bound)
CELL_STABILITY = 1.0
# weight of the pairwise jump term (damps the particle-scale modes the wide operator cannot see)
SPH_STABILISATION = 1.0
# a point touches a wall within this fraction of its half spacing (particles) or face length (cell faces): a
# point on a wall sits there to round-off (kernels/clock.py rigid_walls puts it there; float32 spacings)
WALL_REACH = 1e-3


@functools.cache
def build_thermal(scalar, axisym: bool, dim: int = 2):
    """The conduction kernels of one variant; dim = 3 (geometry = "3d"): the SPH particles' only (the same
    operator with 3-vectors and the 4 x 4 B of kernels/sph.py; no cells, contacts or tensor conductivities in
    3D, scene.py refusing them)."""
    assert dim == 2 or not axisym
    tag = "f64" if scalar == wp.float64 else "f32"
    module = f"warp_impact_thermal_{tag}_{'3d' if dim == 3 else ('ax' if axisym else 'ps')}"
    func, kernel = module_decorators(module)
    vec2 = wp.types.vector(2, scalar)
    vec3 = wp.types.vector(3, scalar)
    mat22 = wp.types.matrix((2, 2), scalar)
    vec = wp.types.vector(dim, scalar)  # the particles' gradients and fluxes
    pos = wp.vec2d if dim == 2 else wp.vec3d
    bmat_t = wp.types.matrix((dim + 1, dim + 1), scalar)  # kernels/sph.py's B
    rel, _, _, moments, tail = dim_helpers(scalar, func, dim)
    correction_margin = CELL_STABILITY
    w_fn, dw_fn = kernel_w(scalar, module, dim)
    beta = SPH_STABILISATION
    stability = SPH_STABILITY
    pi = math.pi

    @func
    def substep_runs(substep: int, th_clock: wp.array(dtype=wp.float64), s: int) -> bool:
        return substep < int(th_clock[s * N_TH_CLOCK + TH_N_SUB])

    @func
    def cell_runs(substep: int, th_clock: wp.array(dtype=wp.float64), s: int, cell_active: wp.array(dtype=int),
                  a: int) -> bool:
        """Substep runs for cell a: and, with local time steps (cell_active not empty), a face of the cell
        conducts in this base step."""
        if cell_active.shape[0] > 0:
            if cell_active[a] == 0:
                return False
        return substep_runs(substep, th_clock, s)

    @func
    def grad_weight(b: bmat_t, xa: pos, xb: pos, hb: scalar, vol_a: scalar) -> vec:
        """g_ba = d phi_a / dx at x_b: the corrected-gradient weight of a seen from b (b's B and h)."""
        d = rel(xa, xb)
        inv_h = scalar(1.0) / hb
        c = b * moments(d * inv_h)
        wv = w_fn(wp.length(d), hb) * vol_a * inv_h
        return tail(c) * wv

    @func
    def wall_exchange(p: Any, q: Any, offset: wp.float64, reach: wp.float64, area: wp.float64,
                      wall_point: wp.array(dtype=Any), wall_normal: wp.array(dtype=Any),
                      wall_temp: wp.array(dtype=wp.float64), wall_h: wp.array(dtype=wp.float64), s: int,
                      n_scenes: int) -> wp.vec2d:
        """(G, G T_w) over the walls with a temperature of scene s that the facet p-q touches (both ends within
        reach of the wall, offset: the element's half size): G = h area (W/K)."""
        n_walls = wall_temp.shape[0] // n_scenes
        out = wp.vec2d()
        for w in range(s * n_walls, (s + 1) * n_walls):
            if wall_h[w] > wp.float64(0.0):
                nw = wall_normal[w]
                gp = wp.dot(p - wall_point[w], nw) - offset
                gq = wp.dot(q - wall_point[w], nw) - offset
                if wp.max(gp, gq) <= reach:
                    g = wall_h[w] * area
                    out += wp.vec2d(g, g * wall_temp[w])
        return out

    @func
    def directional_k(kt: vec3, d: vec2) -> scalar:
        """d . K d / |d|^2 of the tensor (k_xx, k_xy, k_yy): the conductivity along d."""
        return (kt[0] * d[0] * d[0] + scalar(2.0) * kt[1] * d[0] * d[1] + kt[2] * d[1] * d[1]) / wp.dot(d, d)

    @kernel
    def sph_limit(
        mat_id: wp.array(dtype=int),
        props: wp.array(dtype=vec2),  # (conductivity, specific heat) per material
        mass: wp.array(dtype=scalar),
        h: wp.array(dtype=scalar),
        vol_next: wp.array(dtype=scalar),
        scene: wp.array(dtype=int),
        point_g: wp.array(dtype=scalar),  # conductance of the particle's contact facets (W/K), empty: none
        th_clock: wp.array(dtype=wp.float64),
        x: wp.array(dtype=pos),
        half_spacing: wp.array(dtype=scalar),
        wall_point: wp.array(dtype=pos),
        wall_normal: wp.array(dtype=pos),
        wall_temp: wp.array(dtype=wp.float64),  # per wall (K), empty when no wall has a temperature
        wall_h: wp.array(dtype=wp.float64),  # per wall contact conductance (W/(m^2 K)), 0: adiabatic
    ):
        i = wp.tid()
        sc = scene_of(scene, i)
        t0 = sc * N_TH_CLOCK
        pr = props[mat_id[i]]
        if pr[0] > scalar(0.0):
            hi = wp.float64(h[i])
            dt = wp.float64(stability) * hi * hi * wp.float64(mass[i] * pr[1] / (vol_next[i] * pr[0]))
            if point_g.shape[0] > 0:  # the contact exchange's Gershgorin rate G / C adds to the operator's
                dt = wp.float64(1.0) / (wp.float64(1.0) / dt + wp.float64(point_g[i] / (mass[i] * pr[1])))
            if wall_temp.shape[0] > 0:  # so does a wall's
                rw = wp.float64(half_spacing[i])
                gw = wall_exchange(x[i], x[i], rw, wp.float64(WALL_REACH) * rw, wp.float64(vol_next[i]) / (wp.float64(2.0) * rw),
                                   wall_point, wall_normal, wall_temp, wall_h, sc, th_clock.shape[0] // N_TH_CLOCK)
                dt = wp.float64(1.0) / (wp.float64(1.0) / dt + gw[0] / wp.float64(mass[i] * pr[1]))
            if dt < th_clock[t0 + TH_DT_MIN]:
                wp.atomic_min(th_clock, t0 + TH_DT_MIN, dt)

    @kernel
    def sph_flux(
        substep: int,
        scene: wp.array(dtype=int),
        th_clock: wp.array(dtype=wp.float64),
        mat_id: wp.array(dtype=int),
        props: wp.array(dtype=vec2),
        h: wp.array(dtype=scalar),
        x: wp.array(dtype=pos),
        vol: wp.array(dtype=scalar),  # the volumes that built B (start of the step)
        vol_next: wp.array(dtype=scalar),  # quadrature weights V_n (level n)
        bmat: wp.array(dtype=bmat_t),
        nbr: wp.array2d(dtype=int),
        count: wp.array(dtype=int),
        temp: wp.array(dtype=scalar),
        point_q: wp.array(dtype=scalar),  # heat rate across contacts into each particle (W), empty: none
        facet: wp.array(dtype=vec),  # offset from the particle to its contact facet (m), 0 = none
        kten: wp.array(dtype=vec3),  # per material (k_xx, k_xy, k_yy) (W/(m K)), empty when all are scalar
        # Data out:
        flux: wp.array(dtype=vec),
        self_term: wp.array(dtype=scalar),
        grad: wp.array(dtype=vec),
        t_prev: wp.array(dtype=scalar),
    ):
        """G_i, f_i = -V_i k_i G_i (+ the contact heat's dipole Q_i o_i), f_i . S_i, and a copy of T_i (pass 2
        reads it while T changes)."""
        i = wp.tid()
        if not substep_runs(substep, th_clock, scene_of(scene, i)):
            return
        xi = x[i]
        hi = h[i]
        bi = bmat[i]
        ti = temp[i]
        g = vec()
        s = vec()
        for k in range(count[i]):
            j = nbr[k, i]
            gij = grad_weight(bi, x[j], xi, hi, vol[j])
            g += gij * (temp[j] - ti)
            s += gij
        f = -vol_next[i] * props[mat_id[i]][0] * g
        if wp.static(dim == 2):  # (tensor conductivities: 2D only)
            if kten.shape[0] > 0:  # f = -V K G
                kt = kten[mat_id[i]]
                f = -vol_next[i] * vec2(kt[0] * g[0] + kt[1] * g[1], kt[1] * g[0] + kt[2] * g[1])
        if point_q.shape[0] > 0:
            f += facet[i] * point_q[i]
        flux[i] = f
        self_term[i] = wp.dot(f, s)
        grad[i] = g
        t_prev[i] = ti

    @kernel
    def sph_heat(
        substep: int,
        scene: wp.array(dtype=int),
        th_clock: wp.array(dtype=wp.float64),
        mat_id: wp.array(dtype=int),
        props: wp.array(dtype=vec2),
        mass: wp.array(dtype=scalar),
        h: wp.array(dtype=scalar),
        x: wp.array(dtype=pos),
        vol: wp.array(dtype=scalar),
        bmat: wp.array(dtype=bmat_t),
        nbr: wp.array2d(dtype=int),
        count: wp.array(dtype=int),
        vol_next: wp.array(dtype=scalar),
        flux: wp.array(dtype=vec),
        self_term: wp.array(dtype=scalar),
        grad: wp.array(dtype=vec),
        t_prev: wp.array(dtype=scalar),
        t_fixed: wp.array(dtype=scalar),
        point_q: wp.array(dtype=scalar),  # heat rate across contacts into each particle (W), empty: none
        kten: wp.array(dtype=vec3),
        half_spacing: wp.array(dtype=scalar),
        wall_point: wp.array(dtype=pos),
        wall_normal: wp.array(dtype=pos),
        wall_temp: wp.array(dtype=wp.float64),
        wall_h: wp.array(dtype=wp.float64),
        # Data in/out:
        temp: wp.array(dtype=scalar),
        energy: wp.array(dtype=scalar),
        peak_t: wp.array(dtype=scalar),
        wall_heat: wp.array(dtype=wp.float64),  # J from the walls so far, empty when no wall has a temperature
    ):
        """Q_m = sum_n f_n . g_nm - f_m . S_m + the pairwise jump term, gathered over the neighbours n of m,
        + the heat across contacts; T and e advance."""
        m = wp.tid()
        t0 = scene_of(scene, m) * N_TH_CLOCK
        if not substep_runs(substep, th_clock, scene_of(scene, m)):
            return
        xm = x[m]
        vm = vol[m]
        km = props[mat_id[m]][0]
        gm = grad[m]
        tm = t_prev[m]
        wm = scalar(beta) * scalar(2.0) * vol_next[m]
        q = -self_term[m]
        if point_q.shape[0] > 0:
            q += point_q[m]
        q_wall = scalar(0.0)
        if wall_temp.shape[0] > 0:  # h (T_w - T) over the particle's facet on a wall it touches
            rw = wp.float64(half_spacing[m])  # not r: the pair loop's r has the run's precision
            gw = wall_exchange(xm, xm, rw, wp.float64(WALL_REACH) * rw, wp.float64(vol_next[m]) / (wp.float64(2.0) * rw),
                               wall_point, wall_normal, wall_temp, wall_h, scene_of(scene, m),
                               th_clock.shape[0] // N_TH_CLOCK)
            q_wall = scalar(gw[1] - gw[0] * wp.float64(tm))
        for k in range(count[m]):
            n = nbr[k, m]
            q += wp.dot(flux[n], grad_weight(bmat[n], xm, x[n], h[n], vm))
            # jump of T along the pair beyond what the two gradients predict (zero for quadratic fields)
            d = rel(x[n], xm)
            r = wp.length(d)
            kn = props[mat_id[n]][0]
            km_d = km
            if wp.static(dim == 2):
                if kten.shape[0] > 0 and r > scalar(0.0):  # the conductivities along the pair
                    km_d = directional_k(kten[mat_id[m]], d)
                    kn = directional_k(kten[mat_id[n]], d)
            ks = km_d + kn
            if ks > scalar(0.0) and r > scalar(0.0):
                hb = scalar(0.5) * (h[m] + h[n])
                jump = t_prev[n] - tm - scalar(0.5) * wp.dot(gm + grad[n], d)
                pair = wm * vol_next[n] * (scalar(2.0) * km_d * kn / ks) * (-dw_fn(r, hb) / r) * jump
                if wp.static(axisym):  # V_m V_n are ring volumes: one 2 pi r too many (at the pair's mean r)
                    rr = scalar(xm[1] + x[n][1])
                    pair = wp.where(rr > scalar(0.0), pair / (scalar(pi) * rr), scalar(0.0))
                q += pair
        cp = props[mat_id[m]][1]
        t_old = tm
        dt_sub = scalar(th_clock[t0 + TH_DT_SUB])
        t_new = t_old + dt_sub * (q + q_wall) / (mass[m] * cp)
        if wall_temp.shape[0] > 0:
            wall_heat[m] = wall_heat[m] + wp.float64(dt_sub * q_wall)
        if t_fixed.shape[0] > 0:
            if t_fixed[m] > scalar(0.0):
                t_new = t_fixed[m]
        temp[m] = t_new
        energy[m] = energy[m] + cp * (t_new - t_old)
        if peak_t.shape[0] > 0:
            peak_t[m] = wp.max(peak_t[m], t_new)

    if dim == 2:  # polygon cells and the heat across contacts: 2D only
        # -- polygon cells ------------------------------------------------------------------

        @func
        def centroid(x: wp.array(dtype=wp.vec2d), cell_start: wp.array(dtype=int), cell_nodes: wp.array(dtype=int),
                     c: int) -> wp.vec2d:
            s0 = cell_start[c]
            n = cell_start[c + 1] - s0
            o = x[cell_nodes[s0]]
            a2 = wp.float64(0.0)
            cx = wp.float64(0.0)
            cy = wp.float64(0.0)
            for k in range(n):
                a = x[cell_nodes[s0 + k]] - o
                b = x[cell_nodes[s0 + (k + 1) % n]] - o
                cr = a[0] * b[1] - b[0] * a[1]
                a2 += cr
                cx += (a[0] + b[0]) * cr
                cy += (a[1] + b[1]) * cr
            return o + wp.vec2d(cx, cy) / (wp.float64(3.0) * a2)

        @kernel
        def cell_centroids(x: wp.array(dtype=wp.vec2d), cell_start: wp.array(dtype=int),
                           cell_nodes: wp.array(dtype=int), centre: wp.array(dtype=wp.vec2d)):
            c = wp.tid()
            centre[c] = centroid(x, cell_start, cell_nodes, c)

        @func
        def face_area(p: wp.vec2d, q: wp.vec2d) -> wp.float64:
            """The face p -> q: its length (plane strain) or the area 2 pi r_mid L of the frustum it sweeps."""
            length = wp.length(q - p)
            if wp.static(axisym):
                return wp.float64(pi) * (p[1] + q[1]) * length
            return length

        @func
        def face_depth(p: wp.vec2d, q: wp.vec2d, c: wp.vec2d) -> wp.float64:
            """Distance of the point c behind the face p -> q (counter-clockwise, so its outward normal is
            (e_y, -e_x) / |e|) along that normal, floored at 1e-2 of the face length."""
            e = q - p
            length = wp.length(e)
            nrm = wp.vec2d(e[1], -e[0]) / length
            return wp.max(wp.dot(nrm, wp.float64(0.5) * (p + q) - c), wp.float64(1.0e-2) * length)

        @func
        def face_conductance(x: wp.array(dtype=wp.vec2d), cell_start: wp.array(dtype=int),
                             cell_nodes: wp.array(dtype=int), centre: wp.array(dtype=wp.vec2d), kt_lo: wp.vec3d,
                             kt_hi: wp.vec3d, aniso: bool, lo: int, hi: int, corner: int) -> wp.vec3d:
            """(G, w) of the face that starts at `corner` of cell lo (counter-clockwise): G = A_f / (d_lo / k_lo +
            d_hi / k_hi) and the non-orthogonal correction w = G ((d_lo + d_hi) n - (c_hi - c_lo)), in lo's orientation.
            kt: the sides' (k_xx, k_xy, k_yy), isotropic k = kt[0] unless aniso: then k = n . K n of each side, and
            w gains G (d_lo / k_lo t_lo + d_hi / k_hi t_hi), t = K n - k n (the flux along the face: exact for a
            linear field, A (K grad T) . n)."""
            s0 = cell_start[lo]
            n = cell_start[lo + 1] - s0
            p = x[cell_nodes[corner]]
            q = x[cell_nodes[s0 + (corner - s0 + 1) % n]]
            e = q - p
            nrm = wp.vec2d(e[1], -e[0]) / wp.length(e)  # outward for lo
            d_lo = face_depth(p, q, centre[lo])
            d_hi = face_depth(q, p, centre[hi])
            area = face_area(p, q)
            k_lo = kt_lo[0]
            k_hi = kt_hi[0]
            t_lo = wp.vec2d()
            t_hi = wp.vec2d()
            if aniso:
                kn_lo = wp.vec2d(kt_lo[0] * nrm[0] + kt_lo[1] * nrm[1], kt_lo[1] * nrm[0] + kt_lo[2] * nrm[1])
                kn_hi = wp.vec2d(kt_hi[0] * nrm[0] + kt_hi[1] * nrm[1], kt_hi[1] * nrm[0] + kt_hi[2] * nrm[1])
                k_lo = wp.dot(kn_lo, nrm)
                k_hi = wp.dot(kn_hi, nrm)
                t_lo = kn_lo - k_lo * nrm
                t_hi = kn_hi - k_hi * nrm
            r = d_lo * k_hi + d_hi * k_lo
            if r <= wp.float64(0.0):
                return wp.vec3d()
            g = area * k_lo * k_hi / r
            w = g * ((d_lo + d_hi) * nrm - (centre[hi] - centre[lo]))
            if aniso:
                w = w + g * (d_lo / k_lo * t_lo + d_hi / k_hi * t_hi)
            return wp.vec3d(g, w[0], w[1])

        @func
        def tensor_of(props: wp.array(dtype=vec2), kten: wp.array(dtype=vec3), mat: int) -> wp.vec3d:
            """(k_xx, k_xy, k_yy) of a material: its tensor, or (k, 0, k) of its scalar k."""
            if kten.shape[0] > 0:
                kt = kten[mat]
                return wp.vec3d(wp.float64(kt[0]), wp.float64(kt[1]), wp.float64(kt[2]))
            k = wp.float64(props[mat][0])
            return wp.vec3d(k, wp.float64(0.0), k)

        @func
        def free_face_wall(x: wp.array(dtype=wp.vec2d), cell_start: wp.array(dtype=int), cell_nodes: wp.array(dtype=int),
                           a: int, corner: int, wall_point: wp.array(dtype=wp.vec2d), wall_normal: wp.array(dtype=wp.vec2d),
                           wall_temp: wp.array(dtype=wp.float64), wall_h: wp.array(dtype=wp.float64), s: int,
                           n_scenes: int) -> wp.vec2d:
            """wall_exchange of the free face of cell a that starts at `corner` (both nodes on the wall, within
            WALL_REACH of the face's length; area: face_area)."""
            s0 = cell_start[a]
            p = x[cell_nodes[corner]]
            q = x[cell_nodes[s0 + (corner - s0 + 1) % (cell_start[a + 1] - s0)]]
            return wall_exchange(p, q, wp.float64(0.0), wp.float64(WALL_REACH) * wp.length(q - p), face_area(p, q),
                                 wall_point, wall_normal, wall_temp, wall_h, s, n_scenes)

        @kernel
        def cell_conductance(
            cell_start: wp.array(dtype=int),
            cell_nodes: wp.array(dtype=int),
            corner_nbr: wp.array(dtype=int),  # the cell across the face starting at this corner, -1 on a free face
            corner_opp: wp.array(dtype=int),  # that cell's corner of the same face
            mat_id: wp.array(dtype=int),
            props: wp.array(dtype=vec2),
            cell_mass: wp.array(dtype=scalar),
            x: wp.array(dtype=wp.vec2d),
            centre: wp.array(dtype=wp.vec2d),
            corner_pt: wp.array(dtype=int),  # contact point whose facet is this free face, -1 = none; empty: none
            point_g: wp.array(dtype=scalar),  # conductance of that point's contact facets (W/K)
            cell_level: wp.array(dtype=int),  # local time steps: the cells' levels (empty with the global step)
            counters: wp.array(dtype=int),
            kten: wp.array(dtype=vec3),
            wall_point: wp.array(dtype=wp.vec2d),
            wall_normal: wp.array(dtype=wp.vec2d),
            wall_temp: wp.array(dtype=wp.float64),
            wall_h: wp.array(dtype=wp.float64),
            # Data out:
            corner_g: wp.array(dtype=scalar),
            corner_w: wp.array(dtype=vec2),
            cell_lsq: wp.array(dtype=mat22),
            th_clock: wp.array(dtype=wp.float64),
            cell_scene: wp.array(dtype=int),
            cell_active: wp.array(dtype=int),  # local time steps: 1 where a face conducts in this base step
        ):
            """Face conductances and corrections at x^n (once per mechanical step), the inverse least-squares
            matrix of the cell's gradient over its face neighbours, and the cell's explicit limit C / sum G.

            Local time steps (kernels/clock.py): the face of cells of levels l_a, l_b conducts at the finer one,
            l = min(l_a, l_b), in the base steps whose substep counter is a multiple of 2^l, over the 2^l base steps
            since it last did (each of dt^(n-1/2): a cycle keeps its base step, and the levels change only at a
            cycle's start, after this stage): its conductance and correction are taken 2^l times, 0 in the other
            base steps. Both cells of a face compute the same weight, so the exchange stays conservative; a cell
            none of whose faces conducts (nor a contact facet) skips the substeps (cell_active = 0)."""
            a = wp.tid()
            sc = scene_of(cell_scene, a)
            lev_a = int(-1)  # -1: the global step (every face, weight 1)
            sub = int(0)
            if cell_level.shape[0] > 0:
                lev_a = cell_level[a]
                sub = counters[sc * N_COUNTERS + SUBSTEP]
                active = int(0)
                for c in range(cell_start[a], cell_start[a + 1]):
                    b = corner_nbr[c]
                    if b >= 0:
                        if sub % (1 << wp.min(lev_a, cell_level[b])) == 0:
                            active = 1
                    elif corner_pt.shape[0] > 0:
                        if corner_pt[c] >= 0:
                            active = 1
                cell_active[a] = active
                if active == 0:
                    return
            aniso = kten.shape[0] > 0
            ka = tensor_of(props, kten, mat_id[a])
            total = scalar(0.0)
            m00 = wp.float64(0.0)
            m01 = wp.float64(0.0)
            m11 = wp.float64(0.0)
            for c in range(cell_start[a], cell_start[a + 1]):
                b = corner_nbr[c]
                gw = wp.vec3d()
                sign = wp.float64(1.0)
                if b >= 0:
                    kb = tensor_of(props, kten, mat_id[b])
                    conducts = True
                    if lev_a >= 0:
                        conducts = sub % (1 << wp.min(lev_a, cell_level[b])) == 0
                    if conducts:
                        if a < b:
                            gw = face_conductance(x, cell_start, cell_nodes, centre, ka, kb, aniso, a, b, c)
                        else:
                            gw = face_conductance(x, cell_start, cell_nodes, centre, kb, ka, aniso, b, a, corner_opp[c])
                            sign = wp.float64(-1.0)
                        if lev_a >= 0:
                            gw = gw * wp.float64(float(1 << wp.min(lev_a, cell_level[b])))
                    d = centre[b] - centre[a]
                    m00 += d[0] * d[0]
                    m01 += d[0] * d[1]
                    m11 += d[1] * d[1]
                elif corner_pt.shape[0] > 0:
                    if corner_pt[c] >= 0:
                        total += point_g[corner_pt[c]]
                if b < 0 and wall_temp.shape[0] > 0:  # a free face on a wall with a temperature: its h A_f
                    total += scalar(free_face_wall(x, cell_start, cell_nodes, a, c, wall_point, wall_normal, wall_temp,
                                                   wall_h, scene_of(cell_scene, a), th_clock.shape[0] // N_TH_CLOCK)[0])
                g = scalar(gw[0])
                corner_g[c] = g
                corner_w[c] = vec2(scalar(sign * gw[1]), scalar(sign * gw[2]))
                total += g
            det = m00 * m11 - m01 * m01
            inv = mat22()
            if det > wp.float64(1.0e-6) * (m00 + m11) * (m00 + m11):  # else no gradient: the two-point flux alone
                inv = mat22(scalar(m11 / det), scalar(-m01 / det), scalar(-m01 / det), scalar(m00 / det))
            cell_lsq[a] = inv
            if total > scalar(0.0):
                dt = wp.float64(scalar(correction_margin) * cell_mass[a] * props[mat_id[a]][1] / total)
                t0 = sc * N_TH_CLOCK
                if dt < th_clock[t0 + TH_DT_MIN]:
                    wp.atomic_min(th_clock, t0 + TH_DT_MIN, dt)

        @kernel
        def cell_gradient(
            substep: int,
            th_clock: wp.array(dtype=wp.float64),
            cell_scene: wp.array(dtype=int),
            cell_start: wp.array(dtype=int),
            corner_nbr: wp.array(dtype=int),
            centre: wp.array(dtype=wp.vec2d),
            cell_lsq: wp.array(dtype=mat22),
            temp: wp.array(dtype=scalar),
            cell_active: wp.array(dtype=int),
            # Data out:
            cell_grad: wp.array(dtype=vec2),
        ):
            """Least-squares gradient over the face neighbours (exact for linear fields)."""
            a = wp.tid()
            if not cell_runs(substep, th_clock, scene_of(cell_scene, a), cell_active, a):
                return
            ta = temp[a]
            r = vec2()
            for c in range(cell_start[a], cell_start[a + 1]):
                b = corner_nbr[c]
                if b >= 0:
                    d = centre[b] - centre[a]
                    r += vec2(scalar(d[0]), scalar(d[1])) * (temp[b] - ta)
            cell_grad[a] = cell_lsq[a] * r

        @kernel
        def cell_flux(
            substep: int,
            th_clock: wp.array(dtype=wp.float64),
            cell_scene: wp.array(dtype=int),
            cell_start: wp.array(dtype=int),
            corner_nbr: wp.array(dtype=int),
            corner_g: wp.array(dtype=scalar),
            corner_w: wp.array(dtype=vec2),
            cell_grad: wp.array(dtype=vec2),
            temp: wp.array(dtype=scalar),
            corner_pt: wp.array(dtype=int),
            point_q: wp.array(dtype=scalar),  # heat rate across contacts into each contact point's element (W)
            cell_active: wp.array(dtype=int),
            x: wp.array(dtype=wp.vec2d),
            cell_nodes: wp.array(dtype=int),
            wall_point: wp.array(dtype=wp.vec2d),
            wall_normal: wp.array(dtype=wp.vec2d),
            wall_temp: wp.array(dtype=wp.float64),
            wall_h: wp.array(dtype=wp.float64),
            # Data in/out:
            wall_heat: wp.array(dtype=wp.float64),  # J from the walls so far, empty when no wall has a temperature
            # Data out:
            heat: wp.array(dtype=scalar),
        ):
            a = wp.tid()
            if not cell_runs(substep, th_clock, scene_of(cell_scene, a), cell_active, a):
                return
            ta = temp[a]
            ga = cell_grad[a]
            q = scalar(0.0)
            for c in range(cell_start[a], cell_start[a + 1]):
                b = corner_nbr[c]
                if b >= 0:
                    q += corner_g[c] * (temp[b] - ta) + wp.dot(scalar(0.5) * (ga + cell_grad[b]), corner_w[c])
                elif corner_pt.shape[0] > 0:
                    if corner_pt[c] >= 0:
                        q += point_q[corner_pt[c]]
            if wall_temp.shape[0] > 0:  # h (T_w - T) A_f over the free faces on a wall with a temperature
                sc = scene_of(cell_scene, a)
                gw = wp.vec2d()
                for c in range(cell_start[a], cell_start[a + 1]):
                    if corner_nbr[c] < 0:
                        gw += free_face_wall(x, cell_start, cell_nodes, a, c, wall_point, wall_normal, wall_temp, wall_h,
                                             sc, th_clock.shape[0] // N_TH_CLOCK)
                q_wall = scalar(gw[1] - gw[0] * wp.float64(ta))
                q += q_wall
                wall_heat[a] = wall_heat[a] + th_clock[sc * N_TH_CLOCK + TH_DT_SUB] * wp.float64(q_wall)
            heat[a] = q

        @kernel
        def cell_temperature(
            substep: int,
            th_clock: wp.array(dtype=wp.float64),
            cell_scene: wp.array(dtype=int),
            mat_id: wp.array(dtype=int),
            props: wp.array(dtype=vec2),
            cell_mass: wp.array(dtype=scalar),
            heat: wp.array(dtype=scalar),
            t_fixed: wp.array(dtype=scalar),
            cell_active: wp.array(dtype=int),
            # Data in/out:
            temp: wp.array(dtype=scalar),
            energy: wp.array(dtype=scalar),
            peak_t: wp.array(dtype=scalar),
        ):
            a = wp.tid()
            sc = scene_of(cell_scene, a)
            if not cell_runs(substep, th_clock, sc, cell_active, a):
                return
            cp = props[mat_id[a]][1]
            t_old = temp[a]
            t_new = t_old + scalar(th_clock[sc * N_TH_CLOCK + TH_DT_SUB]) * heat[a] / (cell_mass[a] * cp)
            if t_fixed.shape[0] > 0:
                if t_fixed[a] > scalar(0.0):
                    t_new = t_fixed[a]
            temp[a] = t_new
            energy[a] = energy[a] + cp * (t_new - t_old)
            if peak_t.shape[0] > 0:
                peak_t[a] = wp.max(peak_t[a], t_new)

        # -- heat across contacts (warp_impact/contact.py finds the pairs) ---------------------------

        @func
        def element_temp(k: int, n_sph: int, seg_cell: wp.array(dtype=int), p_temp: wp.array(dtype=scalar),
                         c_temp: wp.array(dtype=scalar)) -> scalar:
            """T of the element of contact point k: particle k, or the cell of the segment k -> next(k)."""
            if k < n_sph:
                return p_temp[k]
            return c_temp[seg_cell[k]]

        @func
        def facet_resistance(k: int, n_sph: int, next: wp.array(dtype=int), node_of: wp.array(dtype=int),
                             seg_cell: wp.array(dtype=int), p_half: wp.array(dtype=scalar), m_x: wp.array(dtype=wp.vec2d),
                             centre: wp.array(dtype=wp.vec2d)) -> wp.float64:
            """Distance d from the centre of point k's element to its contact facet: the particle's half spacing
            (its disk's radius), or the cell centroid's depth behind the segment k -> next(k)."""
            if k < n_sph:
                return wp.float64(p_half[k])
            return face_depth(m_x[node_of[k - n_sph]], m_x[node_of[next[k] - n_sph]], centre[seg_cell[k]])

        @func
        def feature_conductance(a: int, ks: wp.float64, rs: wp.float64, area: wp.float64, n_sph: int,
                                next: wp.array(dtype=int), node_of: wp.array(dtype=int), seg_cell: wp.array(dtype=int),
                                props: wp.array(dtype=vec2), p_mat: wp.array(dtype=int), p_half: wp.array(dtype=scalar),
                                c_mat: wp.array(dtype=int), m_x: wp.array(dtype=wp.vec2d),
                                centre: wp.array(dtype=wp.vec2d)) -> wp.float64:
            """area / (rs / ks + d_m / k_m) towards the element of feature point a (rs / ks: the facet's side)."""
            km = wp.float64(0.0)
            if a < n_sph:
                km = wp.float64(props[p_mat[a]][0])
            else:
                km = wp.float64(props[c_mat[seg_cell[a]]][0])
            r = rs * km + facet_resistance(a, n_sph, next, node_of, seg_cell, p_half, m_x, centre) * ks
            if r > wp.float64(0.0):
                return area * ks * km / r
            return wp.float64(0.0)

        @kernel
        def contact_conductance(
            n_sph: int,
            h_a: wp.array(dtype=int),  # the feature point each facet touches, -1 = none
            h_a2: wp.array(dtype=int),  # the neighbouring segment that takes the facet's overhang, -1 = none
            h_w2: wp.array(dtype=scalar),  # that share of the facet
            next: wp.array(dtype=int),
            node_of: wp.array(dtype=int),
            seg_cell: wp.array(dtype=int),
            props: wp.array(dtype=vec2),
            p_mat: wp.array(dtype=int),
            p_vol: wp.array(dtype=scalar),
            p_half: wp.array(dtype=scalar),
            c_mat: wp.array(dtype=int),
            m_x: wp.array(dtype=wp.vec2d),
            centre: wp.array(dtype=wp.vec2d),
            p_x: wp.array(dtype=wp.vec2d),
            # Data out:
            pair_g: wp.array(dtype=vec2),
            facet: wp.array(dtype=vec2),
        ):
            """G_s = A_s / 2 / (d_s / k_s + d_m / k_m): the series conductance of the two half-element layers
            across the contact facet of s (area A_s: V_s / (2 r_s) for a particle, the segment's face area for a
            mesh facet); 1/2 because every facet of both bodies is a slave once (symmetric). Split (1 - w2, w2)
            between the feature and the neighbouring segment that takes the facet's overhang."""
            s = wp.tid()
            a = h_a[s]
            g = vec2()
            if a >= 0:
                ks = wp.float64(0.0)
                area = wp.float64(0.0)
                if s < n_sph:
                    ks = wp.float64(props[p_mat[s]][0])
                    area = wp.float64(p_vol[s]) / (wp.float64(2.0) * wp.float64(p_half[s]))
                else:
                    ks = wp.float64(props[c_mat[seg_cell[s]]][0])
                    area = face_area(m_x[node_of[s - n_sph]], m_x[node_of[next[s] - n_sph]])
                rs = facet_resistance(s, n_sph, next, node_of, seg_cell, p_half, m_x, centre)
                w2 = wp.float64(h_w2[s])
                g0 = feature_conductance(a, ks, rs, wp.float64(0.5) * area * (wp.float64(1.0) - w2), n_sph, next,
                                         node_of, seg_cell, props, p_mat, p_half, c_mat, m_x, centre)
                g1 = wp.float64(0.0)
                if h_a2[s] >= 0:
                    g1 = feature_conductance(h_a2[s], ks, rs, wp.float64(0.5) * area * w2, n_sph, next, node_of,
                                             seg_cell, props, p_mat, p_half, c_mat, m_x, centre)
                g = vec2(scalar(g0), scalar(g1))
            pair_g[s] = g
            if s < n_sph:  # the particle's facet: half a spacing towards the feature (0 = none)
                o = vec2()
                if a >= 0:
                    nu = wp.vec2d()
                    if a < n_sph:
                        nu = wp.normalize(p_x[a] - p_x[s])
                    else:
                        e = m_x[node_of[next[a] - n_sph]] - m_x[node_of[a - n_sph]]
                        nu = wp.normalize(wp.vec2d(-e[1], e[0]))  # into the segment's cell
                    o = vec2(scalar(nu[0]), scalar(nu[1])) * p_half[s]
                facet[s] = o

        @kernel
        def contact_gather(
            substep: int,  # -1: once per step (always runs)
            th_clock: wp.array(dtype=wp.float64),
            scene: wp.array(dtype=int),  # the scene of each contact point in a batch, empty otherwise
            grid: wp.uint64,
            r_heat: float,
            sign: scalar,
            active: wp.array(dtype=int),  # only surface points have facets or are features (find_heat_pairs)
            x3: wp.array(dtype=wp.vec3),
            h_a: wp.array(dtype=int),
            h_a2: wp.array(dtype=int),
            val: wp.array(dtype=vec2),  # per facet: (towards h_a, towards h_a2)
            # Data out:
            out: wp.array(dtype=scalar),
        ):
            """out_k = the facet's own val_k (both parts) + sign * the parts of val_s of the facets s that touch
            point k (gathered: no atomics)."""
            k = wp.tid()
            sc = scene_of(scene, k)
            if not substep_runs(substep, th_clock, sc):
                return
            total = val[k][0] + val[k][1]
            if active[k] == 0:
                out[k] = total
                return
            q = wp.hash_grid_query(grid, x3[k], r_heat, sc)  # a batch: its scene's points (kernels/contact.py)
            s = int(0)
            while wp.hash_grid_query_next(q, s):
                if h_a[s] == k:
                    total += sign * val[s][0]
                if h_a2[s] == k:
                    total += sign * val[s][1]
            out[k] = total

        @kernel
        def contact_rate(
            substep: int,
            th_clock: wp.array(dtype=wp.float64),
            scene: wp.array(dtype=int),
            n_sph: int,
            h_a: wp.array(dtype=int),
            h_a2: wp.array(dtype=int),
            seg_cell: wp.array(dtype=int),
            pair_g: wp.array(dtype=vec2),
            p_temp: wp.array(dtype=scalar),
            c_temp: wp.array(dtype=scalar),
            # Data out:
            pair_q: wp.array(dtype=vec2),
        ):
            """Q_s = G_s (T_m - T_s) into the facet's element from each of its features (the feature's element
            loses it), at the substep's start temperatures."""
            s = wp.tid()
            if not substep_runs(substep, th_clock, scene_of(scene, s)):
                return
            a = h_a[s]
            q = vec2()
            if a >= 0:
                ts = element_temp(s, n_sph, seg_cell, p_temp, c_temp)
                g = pair_g[s]
                q0 = g[0] * (element_temp(a, n_sph, seg_cell, p_temp, c_temp) - ts)
                q1 = scalar(0.0)
                if h_a2[s] >= 0:
                    q1 = g[1] * (element_temp(h_a2[s], n_sph, seg_cell, p_temp, c_temp) - ts)
                q = vec2(q0, q1)
            pair_q[s] = q
    else:
        cell_centroids = cell_conductance = cell_gradient = cell_flux = cell_temperature = None
        contact_conductance = contact_gather = contact_rate = None

    # -- the substep count ------------------------------------------------------------------

    @kernel
    def substeps(clock: wp.array(dtype=wp.float64), th_clock: wp.array(dtype=wp.float64), n_max: int):
        """n_sub = ceil(dt^(n-1/2) / dt_th) in [1, n_max] (0 for a step of dt = 0); the next mechanical
        step is kept below n_max dt_th (the candidate is multiplied by cfl in choose_dt). One thread per scene."""
        s = wp.tid()
        t0 = s * N_TH_CLOCK
        c0 = s * N_CLOCK
        dt_th = th_clock[t0 + TH_DT_MIN]
        dt = clock[c0 + DT_HALF]
        n = int(0)
        if dt > wp.float64(0.0):
            n = wp.max(1, int(wp.min(wp.float64(n_max), wp.ceil(dt / dt_th))))
            th_clock[t0 + TH_DT_SUB] = dt / wp.float64(n)
        th_clock[t0 + TH_N_SUB] = wp.float64(n)
        cand = wp.float64(n_max) * dt_th / clock[c0 + CFL]
        if cand < clock[c0 + DT_CAND]:
            clock[c0 + DT_CAND] = cand
        th_clock[t0 + TH_DT_MIN] = wp.float64(1.0e30)

    return type("ThermalKernels", (), dict(
        module=module, scalar=scalar, vec2=vec2, vec3=vec3, mat22=mat22, vel=vec, dim=dim, sph_limit=sph_limit, sph_flux=sph_flux, sph_heat=sph_heat,
        cell_centroids=cell_centroids, cell_conductance=cell_conductance, cell_gradient=cell_gradient,
        cell_flux=cell_flux, cell_temperature=cell_temperature, contact_conductance=contact_conductance,
        contact_gather=contact_gather, contact_rate=contact_rate, substeps=substeps))
