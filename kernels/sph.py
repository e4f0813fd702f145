"""Corrected SPH for elastic-plastic solids (SEED_DIGEST sections 3-4).

``build_sph(scalar, axisym, use_temperature, heating, ..., dim=2)`` returns the kernels of
one variant, compiled as one module; dim = 3 for [scene] geometry = "3d" (docs/methods.md: 3D): one code
for both, the vectors with dim components and B (dim + 1) x (dim + 1), with per-dimension functions only
where the mathematics differs (the guarded inverse of T, the deviator's storage and Jaumann update, the
hoop terms of axisymmetry). Positions are float64 in every variant
(float32 positions lose the motion of long runs); relative positions are
formed in float64 and then cast to the working precision.

Corrected approximation (first-order consistent at any particle, also at
free surfaces). With p_j = (1, (x_j - x_i) / h) and weights w_ij = W_ij V_j
(V the particle volume, 2 pi r A in axisymmetry),
    T_i = sum_j p_j p_j^T w_ij (j = i included),    B_i = T_i^-1,
    phi_j(x_i) = w_ij (B_i p_j)_0,   grad phi_j(x_i) = w_ij (B_i p_j)_{1,2} / h.
Lengths are scaled by h so that T is O(1) in float32 too.

Near-singular T (an isolated particle, a jet tip, a jet one particle thick):
B = T^-1 with T's eigenvalues floored at singular_guard * lambda_max (wp.eig3),
a function of T that is continuous, so that B changes smoothly as neighbours
come and go. (A pseudo-inverse over the eigenvalues above the floor, the
earlier rule, switched directions in and out from one step to the next: the
jet tips of a 1200 m/s copper impact pumped up to 3 % of the total energy in
one step; tests/hard/test_sph_energy.py.) An isolated particle gets a zero
velocity gradient for want of neighbours (it flies on with frozen stress); a
chain keeps the gradient along itself. Each clamped particle-step is counted
(summary.json: "singular_moment_fallbacks").

Forces (eq. 1.33 without the dB/dR terms). The discrete stress power is
P = sum_n V_n sigma_n : L_n with L_n = sum_m v_m (x) grad phi_m(x_n) (+ the hoop
term V_n sigma_tt v_r / r in axisymmetry). F_m = -dP/dv_m:
    F_m = -sum_n V_n sigma_n . grad phi_m(x_n)  -  [axisym] e_r V_m sigma_tt,m / r_m.
In this updated-Lagrangian rate form the strain increment is measured from
the current configuration, so the dB/dR terms of the total-energy variation
multiply a zero displacement and drop out; keeping B fixed within the step
makes F exactly the work-conjugate of the strain rate used by the stress
update (total energy conserved to O(dt^2), tests/test_sph_physics.py) and,
because sum_m grad phi_m = 0 by consistency, sum_m F_m = 0 to round-off
(tests/test_sph_kernels.py). The sum is GATHERED per particle m over its
neighbours n using their stored B_n: no atomics, deterministic.
Accelerations a = F / (rho V) (eq. 1.34: the carried mass), so the scheme
conserves sum(rho V v) exactly; the effective-mass momentum sum(M v) with
M_m = rho_m sum_n V_n phi_m(x_n) (eq. 1.30-1.31) is reported beside it.

Artificial viscosity: Monaghan's pairwise form, linear (alpha) and
quadratic (beta) in mu_ij = h v_ij.x_ij / (r^2 + 0.01 h^2), acting in
approach only. A bulk q from div v would be blind to the particle-scale
(zero-energy) modes of the collocated corrected gradient; the pairwise term
sees every pair's approach. It conserves momentum pair by pair and its work
goes into internal energy (and heat, SEED_DIGEST eq. 1.11) at the time-centred
velocity of the kick (integrate), so that it equals the kinetic energy the
pair forces remove. In axisymmetry
the pair weight is m_j / (2 pi rbar_ij), symmetric in i, j.

Artificial stress (``artificial_stress``: built only for scenes that set [numerics] artificial_stress >
0; the default variant has none of it). Against the tensile instability of SPH (particles under tension
clump and the body tears apart along particle rows), after Monaghan, "SPH without a tensile
instability", J. Comput. Phys. 159 (2000) 290, and Gray, Monaghan & Swift, "SPH elastic dynamics",
Comput. Methods Appl. Mech. Engrg. 190 (2001) 6641 (who used epsilon = 0.3, n = 4). Per particle
(tensile_stress, before forces) the in-plane stress sigma = S - P I (3D: the full stress, its axes from wp.eig3;
R stored as the deviator) is taken to its principal axes; each
principal value that is tensile (> 0) gives R^a = -epsilon sigma^a, a compressive one 0, and R is
rotated back (R is in stress units here: Monaghan's R / rho^2 times the masses is V_i V_j R of this
form). The hoop stress of axisymmetry has no pairwise term, so no tensile instability and no R. The pair
term is the corrected stress term's own pairwise form with R for sigma, weighted by f_ij^n,
    F_i += sum_j f_ij^n (V_i R_i . grad phi_j(x_i) - V_j R_j . grad phi_i(x_j)),
    f_ij = W(r_ij, hbar) / W(dx, hbar),  hbar = (h_i + h_j) / 2,  dx = hbar / smoothing_length, n = 4:
the stress force is F_i = sum_j (V_i sigma_i . grad phi_j(x_i) - V_j sigma_j . grad phi_i(x_j)) (its
self term is minus the sum of the neighbours' gradients), and f_ij = f_ji, so each pair's two terms are
equal and opposite: momentum is conserved to round-off. f grows as particles approach (f = 1 at the
initial spacing), so the repulsion acts where tension pulls particles into clumps; a pair of two
particles in compression (R = 0) is skipped. Besides, in a smooth tensile field the term acts as an
extra stress of about -0.53 epsilon sigma on a lattice of this kernel at h = 1.3 spacing (docs/methods.md: artificial stress;
in 3D the same epsilon acts 0.61 times as strongly: tests/test_art_shift_3d.py). The
term is not conjugate to a strain rate, so its work enters the internal energy pair by pair, as the
viscosity's does: m_i de_i/dt = -1/2 sum_j F_ij . (v_i - v_j), at the time-centred velocity of the kick
(integrate), so that the kinetic energy the term changes and the internal energy it changes cancel to
round-off. Its work is mechanical, not heat: it does not change the temperature.

Particle shift (``shift``: built only for scenes that set [numerics] particle_shift > 0). Against particle
pairing where nothing in the scheme resists particle-scale rearrangement (a strengthless, nearly pressureless
SPH lamella spreading on a contact surface: docs/validation/hard_cases.md). After the shifting of Xu, Stansby & Laurence,
J. Comput. Phys. 228 (2009) 6703 (particles displaced along the lines to their neighbours, a step length
proportional to a signal speed times dt), in a truncated, pairwise-symmetric form: the drift of each step
adds to x_i
    dx_i = (1 / m_i) sum_j s_ij e_ij,   s_ij = k c_ij dt mu_ij (1 - r_ij / (a d_ij))^2  for r_ij < a d_ij,
e_ij the unit vector from j to i, mu_ij = m_i m_j / (m_i + m_j), c_ij the mean sound speed, d_ij the mean
size of the two particles (the side sqrt(A) of a particle's area A (3D: V^(1/3)): its volume, V / (2 pi r) in
axisymmetry, r floored at AXIS_FLOOR h), a = SHIFT_REACH = 0.75 and k the key. s_ij = s_ji, so
sum_i m_i dx_i = 0: the centre of mass is kept exactly; velocities are not touched, so momentum is kept
exactly and the shift neither adds nor removes kinetic or internal energy (a particle carries its volume,
stress and energy to the shifted place; in the rate form no strain follows from a displacement without a
velocity). Pairs at 3/4 of their size or more are left alone: a lattice whose spacing agrees with its
volumes, compressed or not, and free surfaces do not move. The reach follows the particles' own sizes, not
their initial spacing: in axisymmetry a ring that moves out from the axis keeps its volume 2 pi r A, so its
area in the plane shrinks as 1 / r, and the particles of a spreading lamella come nearer than their initial
spacing as the continuum requires (a reach in initial spacings pushed them apart beyond their volumes, and a
16-across molten drop then stopped at 19.8 ns with a time-step collapse). The contact passes come after the
drift, so a shift never leaves a particle inside another body.
"""


import functools
import math

import warp as wp

from . import module_decorators
from .constitutive import MAX_COMPONENTS, make_constitutive

# The clock, counters and per-body totals layout is shared by every method
# (kernels/clock.py); re-exported here for the callers of this module.
from .clock import *  # noqa: F401,F403  (slot names used below and by callers as ks.TOT_*)


def kernel_w(scalar, module, dim: int = 2):
    """Wendland C2 kernel in 2D (or 3D: dim = 3), support 2h: W(r, h) and dW/dr. The same polynomial
    (1 - q/2)^4 (2q + 1) in both; its normalisation 7 / (4 pi h^2) in 2D, 21 / (16 pi h^3) in 3D."""
    norm = 7.0 / (4.0 * math.pi) if dim == 2 else 21.0 / (16.0 * math.pi)  # closure floats keep full precision
    dnorm = -5.0 * norm  # (inline literals are float32)

    @wp.func(module=module)
    def hdim(h: scalar) -> scalar:  # h^dim
        if wp.static(dim == 3):
            return h * h * h
        else:
            return h * h

    @wp.func(module=module)
    def w(r: scalar, h: scalar) -> scalar:
        q = r / h
        if q >= scalar(2.0):
            return scalar(0.0)
        u = scalar(1.0) - scalar(0.5) * q
        u2 = u * u
        return scalar(norm) / hdim(h) * u2 * u2 * (scalar(2.0) * q + scalar(1.0))

    @wp.func(module=module)
    def dw(r: scalar, h: scalar) -> scalar:
        q = r / h
        if q >= scalar(2.0):
            return scalar(0.0)
        u = scalar(1.0) - scalar(0.5) * q
        return scalar(dnorm) / (hdim(h) * h) * q * u * u * u

    return w, dw


AXIS_FLOOR = 0.25  # hoop radius floor, in smoothing lengths (hoop_radius)


ART_STRESS_EXPONENT = 4  # n of the artificial stress' pair weight f_ij^n (Gray, Monaghan & Swift 2001; fixed)
SHIFT_REACH = 0.75  # the particle shift acts on pairs nearer than this times their mean size sqrt(A) (fixed)


def make_pair_viscosity(scalar, func, rel, dw_fn, vec, pos, axisym: bool):
    """The pairwise artificial viscosity of a module (2D and 3D: vec, pos the velocity and position
    types; rel its relative position, dw_fn its kernel derivative)."""
    two_pi = scalar(2.0 * math.pi)

    @func
    def pair_viscosity(i: int, j: int, x: wp.array(dtype=pos), v: wp.array(dtype=vec),
                       mass: wp.array(dtype=scalar), h: wp.array(dtype=scalar), vol_next: wp.array(dtype=scalar),
                       sound: wp.array(dtype=scalar), av_switch: wp.array(dtype=scalar), av_linear: scalar,
                       av_quadratic: scalar):
        """w_j Pi_ij dW/dr / r of the pair (i, j) (0 unless approaching): the viscous acceleration of i is
        -that * (x_i - x_j), its heating rate 1/2 that * v_ij . (x_i - x_j)."""
        d = rel(x[i], x[j])
        dv = v[i] - v[j]
        vr = wp.dot(dv, d)
        if vr >= scalar(0.0):
            return scalar(0.0)
        r = wp.length(d)
        hb = scalar(0.5) * (h[i] + h[j])
        mu = hb * vr / (r * r + scalar(0.01) * hb * hb)
        m_j = mass[j]
        rho_b = scalar(0.5) * (mass[i] / vol_next[i] + m_j / vol_next[j])
        pi_ij = (-av_linear * scalar(0.5) * (sound[i] + sound[j]) * mu + av_quadratic * mu * mu) / rho_b
        pi_ij = pi_ij * scalar(0.5) * (av_switch[i] + av_switch[j])
        wj = m_j
        if wp.static(axisym):
            wj = m_j / (two_pi * scalar(0.5) * scalar(x[i][1] + x[j][1]))
        return wj * pi_ij * dw_fn(r, hb) / wp.max(r, scalar(1.0e-12) * hb)

    return pair_viscosity


def dim_helpers(scalar, func, dim: int):
    """The position and vector conversions of a module of dimension dim (kernels/sph.py, kernels/thermal.py):
    rel(a, b) = a - b in the working precision, to64 / from64 between it and the float64 positions,
    moments(e) = (1, e) and tail(c) = c without its first component (p and B p of the corrected gradient)."""
    vec = wp.types.vector(dim, scalar)
    pos = wp.vec2d if dim == 2 else wp.vec3d
    pvec = wp.types.vector(dim + 1, scalar)

    @func
    def rel(a: pos, b: pos) -> vec:
        return vec(a - b)

    @func
    def from64(a: pos) -> vec:
        return vec(a)

    @func
    def to64(a: vec) -> pos:
        if wp.static(dim == 3):  # (by name: a closure's float64 vector type constructs float32)
            return wp.vec3d(a)
        else:
            return wp.vec2d(a)

    @func
    def moments(e: vec) -> pvec:
        """p = (1, e): e the relative position over h."""
        p = pvec()
        p[0] = scalar(1.0)
        for k in range(dim):
            p[k + 1] = e[k]
        return p

    @func
    def tail(c: pvec) -> vec:
        t = vec()
        for k in range(dim):
            t[k] = c[k + 1]
        return t

    return rel, to64, from64, moments, tail


JACOBI_SWEEPS = 8  # sweeps of the 4 x 4 Jacobi eigen-solver of the 3D guard (a fixed count; docs/methods.md: 3D)


def _names(scalar, dim, axisym, use_temperature, heating, mixture, art_stress, shift, eff_inertia) -> str:
    tag = "f64" if scalar == wp.float64 else "f32"
    geo = "3d" if dim == 3 else ("ax" if axisym else "ps")
    return (f"warp_impact_sph_{tag}_{geo}_{int(use_temperature)}{int(heating)}"
            f"{'_mix' if mixture else ''}{'_as' if art_stress else ''}{'_sh' if shift else ''}"
            f"{'_mi' if eff_inertia else ''}")


@functools.cache
def build_sph(scalar, axisym: bool, use_temperature: bool, heating: bool, mixture: bool = False,
              art_stress: bool = False, shift: bool = False, eff_inertia: bool = False, dim: int = 2):
    """Kernels of one SPH variant (precision x geometry x thermal features; mixture: the mixture rules;
    art_stress: the artificial stress term; shift: the particle shift; eff_inertia: the effective masses as
    the particles' inertia, [numerics] sph_inertia = "effective"; dim = 3: geometry = "3d", where axisym, mixture and
    eff_inertia are off, scene.py refusing them).

    One code for both dimensions: the vectors have dim components, B is (dim + 1) x (dim + 1). What differs is
    in the per-dimension functions below: the guarded inverse of T (eig3 in 2D, a Jacobi sweep of the 4 x 4 in
    3D), the deviator's storage and its Jaumann update (in-plane (Sxx, Syy, Sxy) with the out-of-plane or hoop
    rate in 2D; the full 3 x 3 with its spin in 3D), and the axisymmetric hoop terms."""
    assert dim in (2, 3) and not (dim == 3 and (axisym or mixture or eff_inertia))
    module = _names(scalar, dim, axisym, use_temperature, heating, mixture, art_stress, shift, eff_inertia)
    func, kernel = module_decorators(module)
    cm = make_constitutive(scalar, module, mixture)
    Material = cm.Material
    vec2 = wp.types.vector(2, scalar)
    vec3 = wp.types.vector(3, scalar)
    vec4 = wp.types.vector(MAX_COMPONENTS, scalar)
    vec6 = wp.types.vector(6, scalar)
    mat33 = wp.types.matrix((3, 3), scalar)
    vec = vec2 if dim == 2 else vec3  # velocities, accelerations, gradients
    pos = wp.vec2d if dim == 2 else wp.vec3d  # positions (float64)
    pvec = wp.types.vector(dim + 1, scalar)  # p = (1, dx / h)
    bmat_t = wp.types.matrix((dim + 1, dim + 1), scalar)  # T and B
    matd = wp.types.matrix((dim, dim), scalar)  # the velocity gradient L
    dev_t = vec3 if dim == 2 else vec6  # the stored deviator (module docstring; docs/methods.md: 3D)
    w_fn, dw_fn = kernel_w(scalar, module, dim)
    two_pi = scalar(2.0 * math.pi)
    two_thirds = 2.0 / 3.0  # closure floats keep full precision (inline literal expressions are float32)

    rel, to64, from64, moments, tail = dim_helpers(scalar, func, dim)

    @func
    def grad_part(c: pvec, wv: scalar, inv_h: scalar) -> vec:
        """grad phi_j(x_i) = w_ij (B_i p_j)_{1..dim} / h from c = B_i p_j and wv = w_ij (the products in the order
        of the separate 2D and 3D modules this factory replaced, so that both run on bit for bit)."""
        if wp.static(dim == 3):
            return vec(c[1], c[2], c[3]) * (wv * inv_h)
        else:
            return vec(wv * c[1] * inv_h, wv * c[2] * inv_h)

    @func
    def area_of(vol: scalar, x: pos) -> scalar:
        """A particle's area: its volume, or volume / (2 pi r) in axisymmetry (3D: its volume)."""
        if wp.static(axisym):
            return vol / (two_pi * scalar(x[1]))
        return vol

    @func
    def hoop_radius(x: pos, h: scalar) -> scalar:
        """The radius of the hoop strain rate v_r / r and of its conjugate force, floored at AXIS_FLOOR h: a
        particle pushed nearer the axis than that (by contact, or the mirror) would otherwise take a
        hoop rate without bound (v_r / r with v_r != 0 as r -> 0). Lattices start at r >= spacing / 2 =
        0.38 h, above the floor."""
        return wp.max(scalar(x[1]), scalar(AXIS_FLOOR) * h)

    @func
    def particle_size(vol: scalar, x: pos, h: scalar) -> scalar:
        """The side sqrt(A) of a particle's area in the plane (the particle shift's length; 3D: V^(1/3)): its volume, or
        V / (2 pi r) in axisymmetry with r floored at AXIS_FLOOR h as hoop_radius does (a particle on the axis
        would otherwise take an unbounded area)."""
        if wp.static(axisym):
            return wp.sqrt(vol / (two_pi * hoop_radius(x, h)))
        if wp.static(dim == 3):  # the side of its cube
            return wp.cbrt(vol)
        return wp.sqrt(vol)

    if dim == 2:
        @func
        def correction_matrix(tm: mat33, floor: scalar):
            """(B, clamped): B = T^-1 with T's eigenvalues floored at floor * lambda_max (continuous in T).

            The exact inverse is taken, without an eigen-decomposition, whenever lambda_min / lambda_max >= floor
            is certain: lambda_min >= det / M2 (M2 = the sum of the principal 2x2 minors >= lambda_max lambda_mid)
            and lambda_max <= G (Gershgorin's row bound)."""
            det = wp.determinant(tm)
            m2 = (tm[0, 0] * tm[1, 1] - tm[0, 1] * tm[1, 0] + tm[0, 0] * tm[2, 2] - tm[0, 2] * tm[2, 0]
                  + tm[1, 1] * tm[2, 2] - tm[1, 2] * tm[2, 1])
            g = scalar(0.0)
            for r in range(3):
                g = wp.max(g, wp.abs(tm[r, 0]) + wp.abs(tm[r, 1]) + wp.abs(tm[r, 2]))
            if det > floor * m2 * g:
                return wp.inverse(tm), False
            q = mat33()
            d = vec3()
            wp.eig3(tm, q, d)
            lmax = wp.max(wp.max(d[0], d[1]), d[2])
            lmin = floor * lmax
            b = mat33()
            clamped = False
            for k in range(3):
                dk = d[k]
                if dk < lmin:
                    dk = lmin
                    clamped = True
                col = vec3(q[0, k], q[1, k], q[2, k])
                b = b + wp.outer(col, col) / dk
            return b, clamped
    else:
        mat44 = bmat_t
        vec4d = pvec

        @func
        def minor3(t: mat44, skip: int) -> scalar:
            """The principal 3 x 3 minor of t without row and column skip."""
            m = mat33()
            rr = int(0)
            for r in range(4):
                if r != skip:
                    cc = int(0)
                    for c in range(4):
                        if c != skip:
                            m[rr, cc] = t[r, c]
                            cc += 1
                    rr += 1
            return wp.determinant(m)

        @func
        def correction_matrix(tm: mat44, floor: scalar):
            """(B, clamped): B = T^-1 with T's eigenvalues floored at floor * lambda_max, the exact inverse whenever
            lambda_min / lambda_max >= floor is certain (lambda_min >= det / E3, E3 the sum of the principal 3 x 3
            minors; lambda_max <= G, Gershgorin), else a cyclic Jacobi eigen-decomposition (Warp's eig3 is 3 x 3
            only; docs/methods.md: 3D)."""
            det = wp.determinant(tm)
            e3 = minor3(tm, 0) + minor3(tm, 1) + minor3(tm, 2) + minor3(tm, 3)
            g = scalar(0.0)
            for r in range(4):
                g = wp.max(g, wp.abs(tm[r, 0]) + wp.abs(tm[r, 1]) + wp.abs(tm[r, 2]) + wp.abs(tm[r, 3]))
            if det > floor * e3 * g:
                return wp.inverse(tm), False
            a = tm
            q = wp.identity(n=4, dtype=scalar)
            for sweep in range(JACOBI_SWEEPS):
                for p in range(3):
                    for r in range(p + 1, 4):
                        apr = a[p, r]
                        if apr != scalar(0.0):
                            theta = (a[r, r] - a[p, p]) / (scalar(2.0) * apr)
                            t = scalar(1.0) / (wp.abs(theta) + wp.sqrt(theta * theta + scalar(1.0)))
                            if theta < scalar(0.0):
                                t = -t
                            c = scalar(1.0) / wp.sqrt(t * t + scalar(1.0))
                            s = t * c
                            rot = wp.identity(n=4, dtype=scalar)
                            rot[p, p] = c
                            rot[r, r] = c
                            rot[p, r] = s
                            rot[r, p] = -s
                            a = wp.transpose(rot) * a * rot
                            q = q * rot
            lmax = wp.max(wp.max(a[0, 0], a[1, 1]), wp.max(a[2, 2], a[3, 3]))
            lmin = floor * lmax
            b = mat44()
            clamped = False
            for k in range(4):
                dk = a[k, k]
                if dk < lmin:
                    dk = lmin
                    clamped = True
                col = vec4d(q[0, k], q[1, k], q[2, k], q[3, k])
                b = b + wp.outer(col, col) / dk
            return b, clamped

    # -- the deviator: its storage, its stress tensor, its update (the Jaumann rate) ---------------------------
    if dim == 2:
        @func
        def stress_tensor(s: vec3, p: scalar) -> matd:
            """The in-plane stress sigma = S - p I of the stored (Sxx, Syy, Sxy)."""
            return matd(s[0] - p, s[2], s[2], s[1] - p)

        @func
        def deviatoric_step(mat: Material, table: wp.array(dtype=vec2), s_old: vec3, lg: matd, dzz: scalar,
                            dt: scalar, eps_p: scalar, t_i: scalar):
            """(S^n, d eps_p, the plastic work's stress, the deviatoric stress power S^(n-1/2) : D, |curl v|) of
            the in-plane deviator (Szz = -(Sxx + Syy) implied) with the out-of-plane or hoop rate dzz."""
            dxy = scalar(0.5) * (lg[0, 1] + lg[1, 0])
            spin = scalar(0.5) * (lg[0, 1] - lg[1, 0])
            s_trial = cm.update_deviator(mat, s_old, lg[0, 0], lg[1, 1], dxy, dzz, spin, dt)
            rate_eq = cm.equivalent_rate(lg[0, 0], lg[1, 1], dxy, dzz)
            y = cm.yield_stress(mat, table, eps_p, rate_eq, t_i)
            rr = cm.radial_return(mat, s_trial, y)
            s_new = s_trial * rr[0]
            s_mid = scalar(0.5) * (s_old + s_new)
            szz_mid = -(s_mid[0] + s_mid[1])
            power = s_mid[0] * lg[0, 0] + s_mid[1] * lg[1, 1] + szz_mid * dzz + scalar(2.0) * s_mid[2] * dxy
            return s_new, rr[1], rr[2], power, scalar(2.0) * wp.abs(spin)
    else:
        @func
        def sym(s: vec6) -> mat33:
            """The deviator (Sxx, Syy, Szz, Sxy, Syz, Sxz) as a symmetric matrix."""
            return mat33(s[0], s[3], s[5], s[3], s[1], s[4], s[5], s[4], s[2])

        @func
        def packed(m: mat33) -> vec6:
            """A symmetric matrix stored (xx, yy, zz, xy, yz, xz), its off-diagonal pairs averaged."""
            h = scalar(0.5)
            return vec6(m[0, 0], m[1, 1], m[2, 2], h * (m[0, 1] + m[1, 0]), h * (m[1, 2] + m[2, 1]),
                        h * (m[0, 2] + m[2, 0]))

        @func
        def ddot(a: mat33, b: mat33) -> scalar:
            s = scalar(0.0)
            for r in range(3):
                for c in range(3):
                    s += a[r, c] * b[r, c]
            return s

        @func
        def stress_tensor(s: vec6, p: scalar) -> matd:
            return sym(s) - wp.identity(n=3, dtype=scalar) * p

        @func
        def deviatoric_step(mat: Material, table: wp.array(dtype=vec2), s_old6: vec6, lg: matd, dzz: scalar,
                            dt: scalar, eps_p: scalar, t_i: scalar):
            """deviatoric_step of the full deviator: D = sym L, the Jaumann rate with the spin W = skew L,
            S' = S + dt (2 G D' + W S - S W), the equivalent rate sqrt(2/3 D':D'), |curl v| = 2 |w|."""
            dd = scalar(0.5) * (lg + wp.transpose(lg))
            ww = scalar(0.5) * (lg - wp.transpose(lg))
            theta = lg[0, 0] + lg[1, 1] + lg[2, 2]
            s_old = sym(s_old6)
            d_dev = dd - wp.identity(n=3, dtype=scalar) * (theta / scalar(3.0))
            s_trial = s_old + (d_dev * (scalar(2.0) * mat.shear_modulus) + ww * s_old - s_old * ww) * dt
            rate_eq = wp.sqrt(scalar(two_thirds) * ddot(d_dev, d_dev))
            y = cm.yield_stress(mat, table, eps_p, rate_eq, t_i)
            rr = cm.return_scale(mat, wp.sqrt(scalar(1.5) * ddot(s_trial, s_trial)), y)
            s_new = s_trial * rr[0]
            s_mid = scalar(0.5) * (s_old + s_new)
            curl = scalar(2.0) * wp.sqrt(ww[0, 1] * ww[0, 1] + ww[0, 2] * ww[0, 2] + ww[1, 2] * ww[1, 2])
            return packed(s_new), rr[1], rr[2], ddot(s_mid, dd), curl

    # -- the artificial stress and the particle shift: in every 2D module, as before; in 3D only in the variants
    # of the scenes that set them (their eig3 and loops cost compile time) --------------------------------------
    if dim == 2 or art_stress or shift:
        if dim == 2:
            @func
            def artificial_stress(s: vec3, p: scalar, eps: scalar) -> vec3:
                """(Rxx, Ryy, Rxy): -eps times the tensile part of the in-plane stress sigma = S - p I (its principal
                values > 0 kept, the others set to 0, in the principal axes rotated back); 0 in pure compression."""
                sxx = s[0] - p
                syy = s[1] - p
                sxy = s[2]
                c = scalar(0.5) * (sxx + syy)
                a = scalar(0.5) * (sxx - syy)
                rad = wp.sqrt(a * a + sxy * sxy)
                r1 = scalar(0.0)
                r2 = scalar(0.0)
                if c + rad > scalar(0.0):
                    r1 = -eps * (c + rad)
                if c - rad > scalar(0.0):
                    r2 = -eps * (c - rad)
                # R = (r1 + r2) / 2 I + (r1 - r2) / 2 (n1 n1 - n2 n2), with n1 n1 - n2 n2 = [[a, sxy], [sxy, -a]] / rad
                k = scalar(0.0)
                if rad > scalar(0.0):
                    k = (r1 - r2) / (scalar(2.0) * rad)  # |k| <= eps: the clamp is eps-Lipschitz
                m = scalar(0.5) * (r1 + r2)
                return vec3(m + k * a, m - k * a, k * sxy)

            @func
            def art_dot(r: vec3, g: vec2) -> vec2:
                """R . g of the stored (Rxx, Ryy, Rxy)."""
                return vec2(r[0] * g[0] + r[2] * g[1], r[2] * g[0] + r[1] * g[1])

            @func
            def times_hdim(w: scalar, h: scalar) -> scalar:  # w h^2 (in the order of the 2D module before)
                return w * h * h
        else:
            @func
            def artificial_stress(s: vec6, p: scalar, eps: scalar) -> vec6:
                """The 3D R, stored as the deviator (xx, yy, zz, xy, yz, xz): -eps times the tensile part of sigma =
                S - p I, its principal values and axes from eig3 (sigma is symmetric 3 x 3), R = sum over the tensile
                principal values s_k of -eps s_k n_k n_k; exactly 0 in pure compression (a sum of zero terms). R is a
                spectral function of sigma, so it does not depend on the basis eig3 picks in a repeated eigenvalue's
                plane, and it is continuous where a principal value crosses 0."""
                q = mat33()
                d = vec3()
                wp.eig3(stress_tensor(s, p), q, d)
                r = mat33()
                for k in range(3):
                    if d[k] > scalar(0.0):
                        col = vec3(q[0, k], q[1, k], q[2, k])
                        r = r + wp.outer(col, col) * (-eps * d[k])
                return packed(r)

            @func
            def art_dot(r: vec6, g: vec3) -> vec3:
                return sym(r) * g

            @func
            def times_hdim(w: scalar, h: scalar) -> scalar:  # w h^3
                return w * h * h * h

        @func
        def art_on(r: dev_t) -> bool:
            """R != 0 (some principal stress tensile)."""
            on = False
            for k in range(wp.static(3 if dim == 2 else 6)):
                if r[k] != scalar(0.0):
                    on = True
            return on

        @func
        def dot_in_order(a: vec, b: vec) -> scalar:
            """a . b summed component by component in order (the 2D module's expression; wp.dot may be fused)."""
            t = a[0] * b[0]
            for k in range(1, dim):
                t = t + a[k] * b[k]
            return t

        @func
        def unit_part(d: vec, s: scalar, r: scalar) -> vec:
            """s d / r component by component ((s d_k) / r, the 2D module's order)."""
            t = vec()
            for k in range(dim):
                t[k] = s * d[k] / r
            return t

        @kernel
        def tensile_stress(
            art_eps: scalar,
            dev: wp.array(dtype=dev_t),
            pres: wp.array(dtype=scalar),
            art_r: wp.array(dtype=dev_t),
        ):
            """Each particle's artificial stress R (artificial_stress) from its stress at level n, for forces."""
            i = wp.tid()
            art_r[i] = artificial_stress(dev[i], pres[i], art_eps)

        @kernel
        def shift_positions(
            # Model:
            mass: wp.array(dtype=scalar),
            h: wp.array(dtype=scalar),
            coef: scalar,
            scene: wp.array(dtype=int),
            clock: wp.array(dtype=wp.float64),
            counters: wp.array(dtype=int),
            # Data in:
            x: wp.array(dtype=pos),
            sound: wp.array(dtype=scalar),
            vol: wp.array(dtype=scalar),
            nbr: wp.array2d(dtype=int),
            count: wp.array(dtype=int),
            # Data out:
            shift_dx: wp.array(dtype=vec),
        ):
            """The particle shift of this step (shift variant; see the module docstring) at x^n, after choose_dt:
            dx_i = (1 / m_i) sum_j s_ij e_ij, s_ij = coef c_ij dt^(n+1/2) mu_ij (1 - r / (SHIFT_REACH d_ij))^2,
            d_ij the mean of the two particles' sizes (particle_size) from their volumes at level n (vol:
            vol_next); integrate adds it to the drift."""
            i = wp.tid()
            s = scene_of(scene, i)
            if held(clock, counters, s):
                shift_dx[i] = vec()
                return
            dt = scalar(clock[s * N_CLOCK + DT_NEXT])
            xi = x[i]
            m_i = mass[i]
            c_i = sound[i]
            size_i = particle_size(vol[i], xi, h[i])
            sv = vec()
            for k in range(count[i]):
                j = nbr[k, i]
                d = rel(xi, x[j])
                r = wp.length(d)
                reach = scalar(SHIFT_REACH) * scalar(0.5) * (size_i + particle_size(vol[j], x[j], h[j]))
                if r < reach and r > scalar(0.0):
                    q = scalar(1.0) - r / reach
                    m_j = mass[j]
                    sij = coef * scalar(0.5) * (c_i + sound[j]) * dt * q * q * (m_i * m_j / (m_i + m_j))
                    sv = sv + unit_part(d, sij, r)
            shift_dx[i] = sv / m_i
    else:
        artificial_stress = tensile_stress = shift_positions = None

    pair_viscosity = make_pair_viscosity(scalar, func, rel, dw_fn, vec, pos, axisym)

    @kernel
    def shape_strain_stress(
        # Model:
        materials: wp.array(dtype=Material),
        table: wp.array(dtype=vec2),
        mat_id: wp.array(dtype=int),
        mass: wp.array(dtype=scalar),
        h: wp.array(dtype=scalar),
        inv_h_factor: scalar,
        guard: scalar,
        scene: wp.array(dtype=int),
        # Data in:
        x: wp.array(dtype=pos),
        v: wp.array(dtype=vec),
        nbr: wp.array2d(dtype=int),
        count: wp.array(dtype=int),
        clock: wp.array(dtype=wp.float64),
        vol: wp.array(dtype=scalar),
        # Data in/out:
        dev: wp.array(dtype=dev_t),
        pres: wp.array(dtype=scalar),
        energy: wp.array(dtype=scalar),
        eps_p: wp.array(dtype=scalar),
        w_plastic: wp.array(dtype=scalar),
        temp: wp.array(dtype=scalar),
        peak_p: wp.array(dtype=scalar),
        peak_t: wp.array(dtype=scalar),
        counters: wp.array(dtype=int),
        mix_v: wp.array(dtype=vec4),
        # Data out:
        bmat: wp.array(dtype=bmat_t),
        sound: wp.array(dtype=scalar),
        av_switch: wp.array(dtype=scalar),
        vol_next: wp.array(dtype=scalar),
        self_grad: wp.array(dtype=vec),
    ):
        """B at x^n; L from v^(n-1/2); stress, volume, energy to level n; dt candidate.

        Neighbours' volumes are read here, so the new volume goes to vol_next
        (vol itself is updated by integrate): B_i is built from the volumes of
        the start of the step, whatever order the threads run in.
        """
        i = wp.tid()
        s = scene_of(scene, i)
        if held(clock, counters, s):
            return
        c0 = s * N_CLOCK
        xi = x[i]
        hi = h[i]
        inv_h = scalar(1.0) / hi
        # moment matrix (self term: p = (1, 0, ...))
        tm = bmat_t()
        tm[0, 0] = w_fn(scalar(0.0), hi) * vol[i]
        n = count[i]
        for k in range(n):
            j = nbr[k, i]
            d = rel(x[j], xi)
            wv = w_fn(wp.length(d), hi) * vol[j]
            pj = moments(d * inv_h)
            tm = tm + wp.outer(pj, pj) * wv
        b, clamped = correction_matrix(tm, guard)
        if clamped:
            wp.atomic_add(counters, s * N_COUNTERS + SINGULAR, 1)
        bmat[i] = b
        # velocity gradient L_ab = dv_a/dx_b (v_j - v_i form: exact zero for a constant field)
        vi = v[i]
        lg = matd()
        gs = vec()  # the self gradient grad phi_i(x_i) = -sum_j grad phi_j(x_i), as L's (v_j - v_i) form
        for k in range(n):
            j = nbr[k, i]
            d = rel(x[j], xi)
            wv = w_fn(wp.length(d), hi) * vol[j]
            g = grad_part(b * moments(d * inv_h), wv, inv_h)
            lg = lg + wp.outer(v[j] - vi, g)
            gs = gs - g
        self_grad[i] = gs
        # constitutive update over the last position increment dt^(n-1/2)
        dt = scalar(clock[c0 + DT_HALF])
        mat = materials[mat_id[i]]
        dzz = scalar(0.0)  # the hoop rate (2D's out-of-plane rate: 0 in plane strain)
        if wp.static(axisym):
            dzz = vi[1] / hoop_radius(xi, hi)
        theta = lg[0, 0] + lg[1, 1] + dzz
        if wp.static(dim == 3):
            theta = lg[0, 0] + lg[1, 1] + lg[2, 2]
        v_old = vol[i]
        v_new = v_old * wp.exp(theta * dt)
        m = mass[i]
        rho_new = m / v_new
        rho_mid = scalar(2.0) * m / (v_old + v_new)
        t_i = scalar(0.0)
        if wp.static(use_temperature):
            t_i = temp[i]
        s_new, dep, y_used, dev_power, curl = deviatoric_step(mat, table, dev[i], lg, dzz, dt, eps_p[i], t_i)
        de_dev = dev_power * dt / rho_mid
        p_old = pres[i]
        e_old = energy[i]
        e_star = e_old + de_dev - p_old * theta * dt / rho_mid
        p_star = cm.eos_pressure(mat, rho_new, e_star)
        e_new = e_old + de_dev - scalar(0.5) * (p_old + p_star) * theta * dt / rho_mid
        if wp.static(mixture):  # a thermal_equilibrium mixture's points also keep their component volumes
            p_new = cm.mix.eos_pressure_stored(mat, rho_new, e_new, mix_v, i)
        else:
            p_new = cm.eos_pressure(mat, rho_new, e_new)
        dwp = y_used * dep / rho_new
        vol_next[i] = v_new
        dev[i] = s_new
        pres[i] = p_new
        energy[i] = e_new
        eps_p[i] = eps_p[i] + dep
        w_plastic[i] = w_plastic[i] + dwp
        peak_p[i] = wp.max(peak_p[i], p_new)
        if wp.static(heating):
            t_new = cm.heated(mat, t_i, dwp, scalar(0.0))
            temp[i] = t_new
            peak_t[i] = wp.max(peak_t[i], t_new)
        c_i = cm.sound_speed(mat, rho_new)
        sound[i] = c_i
        # Balsara-type switch: the viscosity is meant for compression, not for the shear of plastic flow
        floor = scalar(1.0e-4) * c_i * inv_h
        av_switch[i] = (wp.abs(theta) + floor) / (wp.abs(theta) + curl + floor)
        dt_i = wp.float64(hi * inv_h_factor / (c_i + wp.length(vi)))
        if dt_i < clock[c0 + DT_CAND]:
            wp.atomic_min(clock, c0 + DT_CAND, dt_i)

    @kernel
    def forces(
        # Model:
        mass: wp.array(dtype=scalar),
        h: wp.array(dtype=scalar),
        av_linear: scalar,
        av_quadratic: scalar,
        art_dx: scalar,
        scene: wp.array(dtype=int),
        clock: wp.array(dtype=wp.float64),
        counters: wp.array(dtype=int),
        # Data in:
        x: wp.array(dtype=pos),
        v: wp.array(dtype=vec),
        vol: wp.array(dtype=scalar),
        vol_next: wp.array(dtype=scalar),
        dev: wp.array(dtype=dev_t),
        pres: wp.array(dtype=scalar),
        sound: wp.array(dtype=scalar),
        av_switch: wp.array(dtype=scalar),
        bmat: wp.array(dtype=bmat_t),
        self_grad: wp.array(dtype=vec),
        nbr: wp.array2d(dtype=int),
        count: wp.array(dtype=int),
        art_r: wp.array(dtype=dev_t),
        # Data out:
        acc: wp.array(dtype=vec),
        edot: wp.array(dtype=scalar),
        av_acc: wp.array(dtype=vec),
        art_acc: wp.array(dtype=vec),
        art_edot: wp.array(dtype=scalar),
    ):
        """a_m = F_m / m_m, gathered over the neighbours n of m; the viscous heating rate at v^(n-1/2) and the
        viscous part of a_m (integrate completes the heat at the time-centred velocity). With the artificial
        stress (art_stress variant; art_r the particles' R from tensile_stress, art_dx = spacing / h): its
        part of a_m and its work rate at v^(n-1/2) (art_acc, art_edot; art_* are None otherwise).

        grad phi_m(x_n) carries the weight V_m that built B_n (vol, the start
        of the step), so that sum_m grad phi_m(x_n) = 0 exactly; the outer
        weight V_n is the volume at level n (vol_next).
        """
        i = wp.tid()
        if held(clock, counters, scene_of(scene, i)):  # acc and edot of its stop stay (kicks of 0 follow)
            return
        xi = x[i]
        hi = h[i]
        vol_i = vol_next[i]
        m_i = mass[i]
        s_i = dev[i]
        p_i = pres[i]
        # self term n = i: grad phi_i(x_i) = -sum_j grad phi_j(x_i) (shape_strain_stress), which equals the
        # direct W(0) V_i (B_i e_0) / h for an exact inverse and keeps sum_m F_m = 0 (momentum) and the
        # force conjugate to L also where B is the clamped inverse
        vs_i = vol[i]
        f = -vol_i * (stress_tensor(s_i, p_i) * self_grad[i])
        a = vec()
        heat = scalar(0.0)
        vi = v[i]
        if wp.static(art_stress):  # the artificial stress of i and its sums (this variant only)
            rs_i = art_r[i]
            b_i = bmat[i]
            inv_hi = scalar(1.0) / hi
            inv_w_dx = scalar(1.0) / w_fn(art_dx, scalar(1.0))  # f_ij = W(r, hb) hb^dim / W(dx / h, 1)
            on_i = art_on(rs_i)
            q_art = vec()
            work = scalar(0.0)
        for k in range(count[i]):
            j = nbr[k, i]
            d = rel(xi, x[j])  # x_i - x_j: Delta(x_m, x_n) seen from n = j
            r = wp.length(d)
            hj = h[j]
            inv_hj = scalar(1.0) / hj
            vol_j = vol_next[j]
            c = bmat[j] * moments(d * inv_hj)
            g = tail(c) * (w_fn(r, hj) * vs_i * inv_hj)  # grad phi_i(x_j) (with the weight V_i of B_j)
            f = f - vol_j * (stress_tensor(dev[j], pres[j]) * g)
            # pairwise artificial viscosity (approach only)
            gv = pair_viscosity(i, j, x, v, mass, h, vol_next, sound, av_switch, av_linear, av_quadratic)
            a = a - gv * d
            heat += scalar(0.5) * gv * wp.dot(vi - v[j], d)
            if wp.static(art_stress):
                # f_ij^n (V_i R_i . grad phi_j(x_i) - V_j R_j . grad phi_i(x_j)): grad phi_i(x_j) is g;
                # grad phi_j(x_i) is built from B_i as shape_strain_stress builds it (bit for bit the g
                # of the pair seen from j), so the pair's two forces cancel. A pair with R_i = R_j = 0 (both
                # in compression) adds exactly 0 and is skipped.
                rs_j = art_r[j]
                if on_i or art_on(rs_j):
                    w_ri = w_fn(r, hi)
                    hb = scalar(0.5) * (hi + hj)
                    w_rb = w_ri
                    if hj != hi:
                        w_rb = w_fn(r, hb)
                    fr = times_hdim(w_rb, hb) * inv_w_dx
                    fr2 = fr * fr
                    fn = fr2 * fr2  # f^n, n = ART_STRESS_EXPONENT = 4
                    dm = -d  # x_j - x_i
                    gi = tail(b_i * moments(dm * inv_hi)) * (w_ri * vol[j] * inv_hi)  # grad phi_j(x_i)
                    fq = (vol_i * art_dot(rs_i, gi) - vol_j * art_dot(rs_j, g)) * fn
                    q_art = q_art + fq
                    work -= scalar(0.5) * dot_in_order(fq, vi - v[j])
        if wp.static(art_stress):
            f = f + q_art
            art_acc[i] = q_art / m_i
            art_edot[i] = work / m_i
        if wp.static(axisym):  # the hoop stress' force (radial)
            stt = -(s_i[0] + s_i[1]) - p_i
            f = f - vec2(scalar(0.0), vol_i * stt / hoop_radius(xi, hi))
        acc[i] = f / m_i + a
        edot[i] = heat
        av_acc[i] = a


    @kernel
    def integrate(
        # Model:
        materials: wp.array(dtype=Material),
        mat_id: wp.array(dtype=int),
        mass: wp.array(dtype=scalar),
        half_spacing: wp.array(dtype=scalar),
        wall_point: wp.array(dtype=pos),
        wall_normal: wp.array(dtype=pos),
        wall_mu: wp.array(dtype=wp.float64),
        gravity: vec,
        scene: wp.array(dtype=int),
        clock: wp.array(dtype=wp.float64),
        hold: wp.array(dtype=int),  # 1: the velocity is held at hold_v (a "fixed" boundary); empty: none
        hold_v: wp.array(dtype=vec),
        # Data in:
        acc: wp.array(dtype=vec),
        edot: wp.array(dtype=scalar),
        av_acc: wp.array(dtype=vec),
        art_acc: wp.array(dtype=vec),
        art_edot: wp.array(dtype=scalar),
        vol_next: wp.array(dtype=scalar),
        shift_dx: wp.array(dtype=vec),
        meff: wp.array(dtype=scalar),
        # Data in/out:
        vol: wp.array(dtype=scalar),
        x: wp.array(dtype=pos),
        v: wp.array(dtype=vec),
        energy: wp.array(dtype=scalar),
        temp: wp.array(dtype=scalar),
        peak_t: wp.array(dtype=scalar),
        impulse: wp.array(dtype=vec),
        hold_impulse: wp.array(dtype=pos),
        hold_work: wp.array(dtype=wp.float64),
        wall_loss: wp.array(dtype=wp.float64),  # [output] dissipation: J the walls removed; empty: not measured
        counters: wp.array(dtype=int),
    ):
        """Kick v by a^n (plus gravity) over (dt^(n-1/2) + dt^(n+1/2)) / 2 (a held particle: v = its held velocity,
        the constraint's impulse and work, the kinetic energy it adds, recorded), drift x (plus the particle shift in
        the shift variant; shift_dx is None otherwise); rigid walls (a batch: each scene has the same number of
        walls, stored scene after scene, as their friction coefficients wall_mu), whose friction work enters
        the particle's internal energy (and its temperature when heated). eff_inertia variant: the particle's
        inertia is its effective mass meff (eq. 1.30, of this step's x^n) instead of its carried mass, so a^n =
        F / M (acc holds F / m: rescaled by m / M), the wall impulse is M dv and the friction heat M dq / m per
        carried mass (the specific energies stay per carried mass); meff is unread otherwise."""
        i = wp.tid()
        s = scene_of(scene, i)
        c0 = s * N_CLOCK
        k0 = s * N_COUNTERS
        vol[i] = vol_next[i]
        dt_new = clock[c0 + DT_NEXT]
        kick = scalar(wp.float64(0.5) * (clock[c0 + DT_HALF] + dt_new))
        ai = acc[i] + gravity  # gravity = 0 adds exactly nothing
        inertia = mass[i]
        if wp.static(eff_inertia):
            # every force over M (stress, viscosity, artificial stress, penalty: all in acc as F / m); gravity, a
            # body force rho g per volume, gives every particle g. The viscous heat below is then right as it
            # stands: its time-centring term -1/2 a_visc . a kick is the kinetic energy change per carried mass
            # with a_visc in carried terms (av_acc) and a the particle's actual acceleration.
            inertia = meff[i]
            ai = acc[i] * (mass[i] / inertia) + gravity
        vi = v[i] + ai * kick
        # viscous heat at the time-centred velocity v + a kick / 2: the pair forces' work over the kick is
        # sum_i m_i a_visc,i . (v_i + a_i kick / 2) kick, so each particle adds to its heat at v^(n-1/2)
        # (forces) the local - a_visc,i . a_i kick / 2; heating at v^(n-1/2) alone created |F|^2 kick^2 / 2m
        # per step (+0.8 % of the energy of a 1200 m/s copper impact at cfl 0.3; 7e-3 of the energy per step
        # of a block where only the viscosity acts). The total heat then equals the kinetic energy the
        # viscosity removes, to round-off.
        a_c = ai  # the acceleration of the time-centring; a held particle has none (it stays at hold_v)
        if hold.shape[0] > 0:
            if hold[i] != 0:
                a_c = vec()
        de = (edot[i] - scalar(0.5) * wp.dot(av_acc[i], a_c) * kick) * kick
        if wp.static(art_stress):
            # the artificial stress' work at the time-centred velocity, the same way; internal energy, not heat
            energy[i] = energy[i] + de + (art_edot[i] - scalar(0.5) * wp.dot(art_acc[i], a_c) * kick) * kick
        else:
            energy[i] = energy[i] + de
        if wp.static(heating):
            mat = materials[mat_id[i]]
            t_new = temp[i] + de / mat.specific_heat
            temp[i] = t_new
            peak_t[i] = wp.max(peak_t[i], t_new)
        if hold.shape[0] > 0:
            if hold[i] != 0:
                vh = hold_v[i]
                hold_velocity(to64(vh), to64(vi), wp.float64(mass[i]), hold_impulse, hold_work, i)
                vi = vh
        xi = x[i] + to64(vi) * dt_new
        if wp.static(shift):  # a displacement without a velocity: momentum and energy are not touched
            xi = xi + to64(shift_dx[i])
        if wp.static(axisym):
            # the axis is a mirror: a particle that would cross r = 0 is reflected (its ring cannot have r < 0)
            if xi[1] < wp.float64(0.0):
                xi = wp.vec2d(xi[0], -xi[1])
                vi = vec2(vi[0], -vi[1])
        if wall_point.shape[0] > 0:
            n_walls = wall_point.shape[0] // (clock.shape[0] // N_CLOCK)
            xw, vw, q = rigid_walls(xi, to64(vi), wp.float64(half_spacing[i]), wall_point, wall_normal, wall_mu,
                                    dt_new, s * n_walls, n_walls)
            v_wall = from64(vw)
            impulse[i] = impulse[i] + (v_wall - vi) * inertia  # normal and friction impulse
            if wall_loss.shape[0] > 0:  # the kinetic energy removed at the synchronous v^n (kernels/ledger.py)
                ah = to64(a_c) * (wp.float64(0.5) * dt_new)
                u1 = to64(vi) - ah
                u2 = vw - ah
                m_i = wp.float64(mass[i])
                wall_loss[i] = wall_loss[i] + m_i * (wp.float64(0.5) * (wp.dot(u1, u1) - wp.dot(u2, u2)) - q)
            xi = xw
            vi = v_wall
            if q > wp.float64(0.0):  # the friction's work, dissipated in the particle that slid
                dq = scalar(q)
                if wp.static(eff_inertia):  # the kinetic energy M dq it removed, per carried mass
                    dq = dq * (inertia / mass[i])
                energy[i] = energy[i] + dq
                if wp.static(heating):
                    t_f = temp[i] + dq / materials[mat_id[i]].specific_heat
                    temp[i] = t_f
                    peak_t[i] = wp.max(peak_t[i], t_f)
        ok = wp.isfinite(xi) and wp.isfinite(vi) and wp.isfinite(energy[i])
        if not ok:
            if wp.atomic_add(counters, k0 + FAULT, 0) == FAULT_NONE:
                counters[k0 + FAULT] = FAULT_NONFINITE
                counters[k0 + FAULT_STEP] = counters[k0 + STEPS]
            if counters[k0 + FROZEN] == 0:  # name an element of the step that found it, not of a later zero step
                wp.atomic_min(counters, k0 + FAULT_PARTICLE, i)
        else:
            x[i] = xi
            v[i] = vi

    @kernel
    def effective_mass(
        h: wp.array(dtype=scalar),
        x: wp.array(dtype=pos),
        vol: wp.array(dtype=scalar),
        mass: wp.array(dtype=scalar),
        bmat: wp.array(dtype=bmat_t),
        nbr: wp.array2d(dtype=int),
        count: wp.array(dtype=int),
        meff: wp.array(dtype=scalar),
        shepard: wp.array(dtype=scalar),
    ):
        """M_m = rho_m sum_n V_n phi_m(x_n) (eq. 1.30), gathered over n; and, when shepard is not empty, the
        Shepard sum S_m = sum_n W(x_m - x_n, h_m) A_n (A the particle's area; its volume in 3D): 1 inside a body
        on a regular lattice, below it where the support is cut by a free or contact surface (where M_m !=
        rho_m V_m)."""
        i = wp.tid()
        xi = x[i]
        vol_i = vol[i]
        hi = h[i]
        w0 = w_fn(scalar(0.0), hi)
        s = vol_i * w0 * vol_i * bmat[i][0, 0]
        sh = w0 * area_of(vol_i, xi)
        for k in range(count[i]):
            j = nbr[k, i]
            d = rel(xi, x[j])
            hj = h[j]
            c = bmat[j] * moments(d / hj)
            r = wp.length(d)
            s += vol[j] * w_fn(r, hj) * vol_i * c[0]
            sh += w_fn(r, hi) * area_of(vol[j], x[j])
        meff[i] = mass[i] / vol_i * s
        if shepard.shape[0] > 0:
            shepard[i] = sh

    @func
    def splat64(a: wp.float64) -> pos:  # (wp.vec3d by name: a closure's position type does not construct)
        if wp.static(dim == 3):
            return wp.vec3d(a, a, a)
        else:
            return wp.vec2d(a, a)

    @kernel
    def body_totals(
        materials: wp.array(dtype=Material),
        mat_id: wp.array(dtype=int),
        body: wp.array(dtype=int),
        body_t0: wp.array(dtype=wp.float64),
        mass: wp.array(dtype=scalar),
        half_spacing: wp.array(dtype=scalar),
        x: wp.array(dtype=pos),
        v: wp.array(dtype=vec),
        energy: wp.array(dtype=scalar),
        eps_p: wp.array(dtype=scalar),
        w_plastic: wp.array(dtype=scalar),
        temp: wp.array(dtype=scalar),
        peak_p: wp.array(dtype=scalar),
        peak_t: wp.array(dtype=scalar),
        meff: wp.array(dtype=scalar),
        impulse: wp.array(dtype=vec),
        order: wp.array(dtype=int),
        block_lo: wp.array(dtype=int),
        block_hi: wp.array(dtype=int),
        rows: wp.array2d(dtype=wp.float64),
    ):
        """Per-body sums and extrema (float64 accumulators; history and summary only): block r of the
        particles, in order, into rows[r] (stages/clock.TotalsPlan). Mass, momentum, kinetic energy and mass
        moments with the particles' inertia (the effective mass in the eff_inertia variant); 3D: the z
        components in TOT_*Z."""
        r = wp.tid()
        clear_row(rows, r)
        for q in range(block_lo[r], block_hi[r]):
            i = order[q]
            b = body[i]
            m = wp.float64(mass[i])
            hs = splat64(wp.float64(half_spacing[i]))
            j = splat64(wp.float64(0.0))
            if impulse.shape[0] > 0:
                j = to64(impulse[i])
            m_in = m  # the inertia: the carried mass, or the effective one in the eff_inertia variant
            if wp.static(eff_inertia):
                m_in = wp.float64(meff[i])
            if wp.static(dim == 3):
                add_motion3(rows, r, m_in, wp.float64(meff[i]), to64(v[i]), x[i], x[i] - hs, x[i] + hs, j)
            else:
                add_motion(rows, r, m_in, wp.float64(meff[i]), to64(v[i]), x[i], x[i] - hs, x[i] + hs, j)
            add_material(rows, r, m, wp.float64(energy[i]), wp.float64(w_plastic[i]), wp.float64(eps_p[i]),
                         wp.float64(peak_p[i]))
            if wp.static(use_temperature):
                t = wp.float64(temp[i])
                pt = t
                if wp.static(heating):
                    pt = wp.float64(peak_t[i])
                add_temperature(rows, r, m, wp.float64(materials[mat_id[i]].specific_heat), t, body_t0[b], pt)

    return type(
        "SPHKernels",
        (),
        dict(
            module=module,
            cm=cm,
            Material=Material,
            dim=dim,
            vel=vec,  # the state's types by role (state.build_particles)
            pos=pos,
            dev_t=dev_t,
            bmat_t=bmat_t,
            vec2=vec2,
            vec3=vec3,
            vec6=vec6,
            mat33=mat33,
            shape_strain_stress=shape_strain_stress,
            forces=forces,
            tensile_stress=tensile_stress,
            shift_positions=shift_positions,
            integrate=integrate,
            effective_mass=effective_mass,
            body_totals=body_totals,
            kernel_w=w_fn,
            artificial_stress=artificial_stress,
            correction_matrix=correction_matrix,
        ),
    )
