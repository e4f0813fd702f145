"""Wilkins' staggered Lagrangian scheme on arbitrary polygonal cells (SEED_DIGEST section 2).

``build_wilkins(scalar, axisym, use_temperature, heating)`` returns the kernels
of one variant. Nodes carry positions (float64) and velocities; cells carry
stress, volume, energy; a corner is a (cell, node) pair, numbered as the
entries of the CSR ``cell_nodes`` (cells counter-clockwise).

Geometry of a cell at x^n: area A = 1/2 sum_k (x_k y_k+1 - x_k+1 y_k); the
corner normal dS_k = dA/dx_k = 1/2 perp(x_k+1 - x_k-1) (the outward normals
of the two half edges at node k), so that L = sum_k v_k (x) dS_k / A is exact
for any linear velocity field on any polygon (Gauss: sum_k x_k (x) dS_k = A I).
In axisymmetry the cell volume is V = 2 pi int r dA (exact for polygons) with
G_k = dV/dx_k; the hoop rate is D_tt = sum_k v_k . G_k / V - tr L, which for a
linear field equals v_r / r at the cell centroid exactly.

Corner forces are the work conjugates of these rates (the stress power is
V sigma : L + V sigma_tt D_tt):
  plane strain:  F_k = -sigma . dS_k                       (per unit depth)
  axisymmetric:  F_k = -(V / A) (sigma - sigma_tt I) . dS_k - sigma_tt G_k
(sum_k F_k = 0 in plane strain, its axial part in axisymmetry; a
hydrostatic stress gives F_k = P dV/dx_k). With one global step on
quadrilaterals these are Wilkins' (HEMP) accelerations.

Density comes from the geometric volume; the volumetric strain over the step
is ln(V^n / V^(n-1)). Artificial viscosity: Wilkins' bulk q (quadratic + linear,
its length the cell's thickness, that of the stable step). Anti-hourglass: corner velocities minus their least-squares
linear fit (so triangles and linear fields feel nothing, and constants are
untouched: momentum is conserved), opposed by f_k = -kappa rho c sqrt(A) dv_k,
and the corner positions minus their least-squares affine map from the
initial cell, opposed by f_k = -kappa_s G dx_k (both x V/A in axisymmetry).
Polygons of n > 4 nodes have 2n - 3 - 3 strain-free modes per cell and a
mesh of them has about 2 nodes per cell, so the stiffness part is what holds
polygon meshes together; quads barely feel it. The work of both parts is
returned to the cell's internal energy (total energy is conserved).

Batches (kernels/clock.py): a cell or node finds its scene in cell_scene /
node_scene (empty in a run of one scene) and reads that scene's clock,
counters (substep, faults) and walls; the cells and nodes of a scene that
waits at its stop or has faulted (held) are left untouched.
"""

import functools
import math

import warp as wp

from .constitutive import MAX_COMPONENTS, make_constitutive

# the SPH module's clock and counters are shared by all methods
from . import clock as ks, module_decorators
from .clock import LEVELS, N_CLOCK, N_COUNTERS, SUBSTEP, T_NOW, DT_BASE_CAND, held, scene_of
from .clock import (DT_CAND, DT_HALF, DT_NEXT, FAULT, FAULT_CELL, FAULT_NODE, FAULT_NONE, FAULT_NONFINITE, FAULT_STEP,
                  FAULT_TANGLED, FROZEN, STEPS)

MAX_CELL_NODES = 16


@functools.cache
def build_wilkins(scalar, axisym: bool, use_temperature: bool, heating: bool, local: bool = False,
                  mixture: bool = False):
    tag = "f64" if scalar == wp.float64 else "f32"
    module = (f"warp_impact_wilkins_{tag}_{'ax' if axisym else 'ps'}_{int(use_temperature)}{int(heating)}"
              f"{'_local' if local else ''}{'_mix' if mixture else ''}")
    func, kernel = module_decorators(module)
    cm = make_constitutive(scalar, module, mixture)
    Material = cm.Material
    vec2 = wp.types.vector(2, scalar)
    vec3 = wp.types.vector(3, scalar)
    vec4 = wp.types.vector(MAX_COMPONENTS, scalar)
    pi_third = math.pi / 3.0

    @func
    def node_rel(x: wp.array(dtype=wp.vec2d), node: int, origin: wp.vec2d) -> vec2:
        d = x[node] - origin
        return vec2(scalar(d[0]), scalar(d[1]))

    @func
    def impulse_weight(clock: wp.array(dtype=wp.float64), cell_elapsed: wp.array(dtype=scalar), c: int,
                       lev: int, c0: int) -> scalar:
        """Local steps: the kick of a level-lev cell's own step, (elapsed + coming period) / 2 (c0: its scene's
        clock offset)."""
        return scalar(0.5) * (cell_elapsed[c] + scalar(clock[c0 + DT_NEXT]) * scalar(float(1 << lev)))

    @func
    def half_perp(d: vec2) -> vec2:
        return scalar(0.5) * vec2(d[1], -d[0])

    @func
    def subzone_area(x: wp.array(dtype=wp.vec2d), cell_nodes: wp.array(dtype=int), s0: int, n: int, k: int,
                     origin: wp.vec2d, centre: vec2) -> scalar:
        """Area of corner k's sub-zone (x_k, mid(k, k+1), centre, mid(k-1, k)); centre relative to origin."""
        p0 = node_rel(x, cell_nodes[s0 + k], origin)
        q1 = scalar(0.5) * (p0 + node_rel(x, cell_nodes[s0 + (k + 1) % n], origin))
        q3 = scalar(0.5) * (node_rel(x, cell_nodes[s0 + (k + n - 1) % n], origin) + p0)
        return scalar(0.5) * ((p0[0] * q1[1] - q1[0] * p0[1]) + (q1[0] * centre[1] - centre[0] * q1[1])
                              + (centre[0] * q3[1] - q3[0] * centre[1]) + (q3[0] * p0[1] - p0[0] * q3[1]))

    @func
    def volume_gradient(x: wp.array(dtype=wp.vec2d), cell_nodes: wp.array(dtype=int), s0: int, n: int, k: int) -> vec2:
        """dV/dx_k of V = (pi/3) sum_e (x_a y_b - x_b y_a)(y_a + y_b), the volume of revolution."""
        pm = x[cell_nodes[s0 + (k + n - 1) % n]]
        pk = x[cell_nodes[s0 + k]]
        pn = x[cell_nodes[s0 + (k + 1) % n]]
        c_prev = pm[0] * pk[1] - pk[0] * pm[1]
        c_next = pk[0] * pn[1] - pn[0] * pk[1]
        gx = -pm[1] * (pm[1] + pk[1]) + pn[1] * (pk[1] + pn[1])
        gy = c_prev + c_next + pm[0] * (pm[1] + pk[1]) - pn[0] * (pk[1] + pn[1])
        return vec2(scalar(wp.float64(pi_third) * gx), scalar(wp.float64(pi_third) * gy))

    @func
    def corner_velocity(x: wp.array(dtype=wp.vec2d), x_prev: wp.array(dtype=wp.vec2d), cell_nodes: wp.array(dtype=int),
                        corner: int, dt: scalar, v_node: vec2) -> vec2:
        """The mean velocity of a corner's node since its cell's last update (local time stepping)."""
        if dt <= scalar(0.0):
            return v_node
        d = x[cell_nodes[corner]] - x_prev[corner]
        return vec2(scalar(d[0]), scalar(d[1])) / dt

    @kernel
    def cell_update(
        # Model:
        materials: wp.array(dtype=Material),
        table: wp.array(dtype=vec2),
        mat_id: wp.array(dtype=int),
        cell_start: wp.array(dtype=int),
        cell_nodes: wp.array(dtype=int),
        cell_mass: wp.array(dtype=scalar),
        av_linear: scalar,
        av_quadratic: scalar,
        hourglass: scalar,
        hourglass_stiffness: scalar,
        subzonal: scalar,
        x_ref: wp.array(dtype=wp.vec2d),
        cell_scene: wp.array(dtype=int),
        # Data in:
        x: wp.array(dtype=wp.vec2d),
        v: wp.array(dtype=vec2),
        clock: wp.array(dtype=wp.float64),
        # Data in/out:
        vol: wp.array(dtype=scalar),
        dev: wp.array(dtype=vec3),
        pres: wp.array(dtype=scalar),
        energy: wp.array(dtype=scalar),
        eps_p: wp.array(dtype=scalar),
        w_plastic: wp.array(dtype=scalar),
        temp: wp.array(dtype=scalar),
        peak_p: wp.array(dtype=scalar),
        peak_t: wp.array(dtype=scalar),
        counters: wp.array(dtype=int),
        mix_v: wp.array(dtype=vec4),
        # Local time stepping (empty arrays with the global step):
        cell_level: wp.array(dtype=int),
        cell_t_last: wp.array(dtype=wp.float64),
        corner_x_prev: wp.array(dtype=wp.vec2d),
        cell_dt: wp.array(dtype=scalar),
        cell_elapsed: wp.array(dtype=scalar),
        # Data out:
        visc: wp.array(dtype=scalar),
        corner_force: wp.array(dtype=vec2),
        hg_power: wp.array(dtype=scalar),
        corner_hg: wp.array(dtype=vec2),
        hg_energy: wp.array(dtype=scalar),
    ):
        """Geometry at x^n, L from v^(n-1/2), stress to level n, corner forces; dt candidate.

        Local time stepping: a cell of level l updates every 2^l base steps; its strain increment is the
        node displacement since its last update, and its impulse reaches the nodes once per ITS step
        (cell_impulse), so momentum is counted once whatever the levels.
        """
        c = wp.tid()
        sc = scene_of(cell_scene, c)
        if held(clock, counters, sc):
            return
        c0 = sc * N_CLOCK
        k0 = sc * N_COUNTERS
        if wp.static(local):
            if counters[k0 + SUBSTEP] % (1 << cell_level[c]) != 0:
                return
        s0 = cell_start[c]
        n = cell_start[c + 1] - s0
        origin = x[cell_nodes[s0]]
        # area, centroid, first moment (axisymmetric volume / 2 pi)
        area = scalar(0.0)
        mom = wp.float64(0.0)
        cx = scalar(0.0)
        cy = scalar(0.0)
        for k in range(n):
            a = node_rel(x, cell_nodes[s0 + k], origin)
            b = node_rel(x, cell_nodes[s0 + (k + 1) % n], origin)
            cr = a[0] * b[1] - b[0] * a[1]
            area += scalar(0.5) * cr
            cx += (a[0] + b[0]) * cr
            cy += (a[1] + b[1]) * cr
            if wp.static(axisym):
                pa = x[cell_nodes[s0 + k]]
                pb = x[cell_nodes[s0 + (k + 1) % n]]
                mom += (pa[0] * pb[1] - pb[0] * pa[1]) * (pa[1] + pb[1])
        volume = area
        if wp.static(axisym):
            volume = scalar(wp.float64(pi_third) * mom)
        if area <= scalar(0.0) or volume <= scalar(0.0):
            if counters[k0 + FAULT] == FAULT_NONE:
                counters[k0 + FAULT] = FAULT_TANGLED
                counters[k0 + FAULT_STEP] = counters[k0 + STEPS]
            if counters[k0 + FROZEN] == 0:
                wp.atomic_min(counters, k0 + FAULT_CELL, c)
            return
        cx = cx / (scalar(6.0) * area)
        cy = cy / (scalar(6.0) * area)
        dt = scalar(clock[c0 + DT_HALF])
        if wp.static(local):  # since its last update; none after a stop (every cell updated at the stop, and
            # the stop may have moved the clock by round-off onto t_stop: that is no time, as in the global step)
            if clock[c0 + DT_HALF] > wp.float64(0.0):
                dt = scalar(clock[c0 + T_NOW] - cell_t_last[c])
        # velocity gradient and hoop rate
        l00 = scalar(0.0)
        l01 = scalar(0.0)
        l10 = scalar(0.0)
        l11 = scalar(0.0)
        vg = scalar(0.0)  # sum_k v_k . G_k (axisymmetric)
        vbar = vec2()
        for k in range(n):
            pp = node_rel(x, cell_nodes[s0 + (k + n - 1) % n], origin)
            pn = node_rel(x, cell_nodes[s0 + (k + 1) % n], origin)
            ds = scalar(0.5) * vec2(pn[1] - pp[1], pp[0] - pn[0])
            vk = v[cell_nodes[s0 + k]]
            vbar += vk
            if wp.static(local):
                vk = corner_velocity(x, corner_x_prev, cell_nodes, s0 + k, dt, vk)
            l00 += vk[0] * ds[0]
            l01 += vk[0] * ds[1]
            l10 += vk[1] * ds[0]
            l11 += vk[1] * ds[1]
        inv_a = scalar(1.0) / area
        l00 *= inv_a
        l01 *= inv_a
        l10 *= inv_a
        l11 *= inv_a
        vbar = vbar / scalar(n)
        dzz = scalar(0.0)
        if wp.static(axisym):
            for k in range(n):
                g = volume_gradient(x, cell_nodes, s0, n, k)
                vk = v[cell_nodes[s0 + k]]
                if wp.static(local):
                    vk = corner_velocity(x, corner_x_prev, cell_nodes, s0 + k, dt, vk)
                vg += wp.dot(vk, g)
            dzz = vg / volume - (l00 + l11)
        # constitutive update over dt^(n-1/2) (local: since the cell's last update)
        mat = materials[mat_id[c]]
        v_old = vol[c]
        m = cell_mass[c]
        rho_new = m / volume
        rho_mid = scalar(2.0) * m / (v_old + volume)
        theta = scalar(0.0)
        if dt > scalar(0.0):
            theta = wp.log(volume / v_old) / dt
        dxy = scalar(0.5) * (l01 + l10)
        spin = scalar(0.5) * (l01 - l10)
        s_old = dev[c]
        s_trial = cm.update_deviator(mat, s_old, l00, l11, dxy, dzz, spin, dt)
        rate_eq = cm.equivalent_rate(l00, l11, dxy, dzz)
        t_c = scalar(0.0)
        if wp.static(use_temperature):
            t_c = temp[c]
        y = cm.yield_stress(mat, table, eps_p[c], rate_eq, t_c)
        rr = cm.radial_return(mat, s_trial, y)
        s_new = s_trial * rr[0]
        s_mid = scalar(0.5) * (s_old + s_new)
        dev_power = (s_mid[0] * l00 + s_mid[1] * l11 - (s_mid[0] + s_mid[1]) * dzz
                     + scalar(2.0) * s_mid[2] * dxy)
        c_s = cm.sound_speed(mat, rho_new)
        length = wp.sqrt(area)  # the hourglass viscosity's length
        # the cell's thickness: twice the smallest centroid-edge distance (= the side of a square). It is the
        # length of the bulk q (Wilkins 1980: the zone's thickness in the direction of compression) and of the
        # stable step below, so that the step bounds q's damping: with sqrt(A) in q, a sliver of thickness w
        # and length L (a stretched lip cell) gets a q coefficient sqrt(L / w) times the one its step allows,
        # and the quadratic q's overshoot grows without bound (docs/notes/2026-12-18-crater-lip.md)
        lmin = scalar(1.0e30)
        for k in range(n):
            a = node_rel(x, cell_nodes[s0 + k], origin)
            b = node_rel(x, cell_nodes[s0 + (k + 1) % n], origin)
            e = b - a
            le = wp.length(e)
            dist = wp.abs((cx - a[0]) * e[1] - (cy - a[1]) * e[0]) / le
            lmin = wp.min(lmin, scalar(2.0) * dist)
        q = cm.artificial_viscosity(rho_new, c_s, lmin, theta, av_linear, av_quadratic)
        dvol = volume - v_old
        de_dev = dev_power * dt / rho_mid
        p_old = pres[c]
        e_old = energy[c]
        q_old = visc[c]
        qm = scalar(0.5) * (q + q_old)
        e_star = e_old + de_dev - (p_old + qm) * dvol / m
        p_star = cm.eos_pressure(mat, rho_new, e_star)
        e_new = e_old + de_dev - (scalar(0.5) * (p_old + p_star) + qm) * dvol / m
        if wp.static(mixture):  # a thermal_equilibrium mixture's points also keep their component volumes
            p_new = cm.mix.eos_pressure_stored(mat, rho_new, e_new, mix_v, c)
        else:
            p_new = cm.eos_pressure(mat, rho_new, e_new)
        dwp = rr[2] * rr[1] / rho_new
        vol[c] = volume
        dev[c] = s_new
        pres[c] = p_new
        visc[c] = q
        energy[c] = e_new
        eps_p[c] = eps_p[c] + rr[1]
        w_plastic[c] = w_plastic[c] + dwp
        peak_p[c] = wp.max(peak_p[c], p_new)
        if wp.static(heating):
            # plastic work and the viscous work -q dV both heat (SEED_DIGEST eq. 1.11)
            t_new = cm.heated(mat, t_c, dwp, -qm * dvol / m)  # the q of the energy update
            temp[c] = t_new
            peak_t[c] = wp.max(peak_t[c], t_new)
        # corner forces
        ptot = p_new + q
        sxx = s_new[0] - ptot
        syy = s_new[1] - ptot
        sxy = s_new[2]
        stt = -(s_new[0] + s_new[1]) - ptot
        scale = scalar(1.0)
        if wp.static(axisym):
            scale = volume * inv_a
            sxx -= stt
            syy -= stt
        # hourglass: corner velocities minus their least-squares linear fit (viscous part), and corner
        # positions minus their least-squares affine map from the initial cell (stiffness part)
        mxx = scalar(0.0)
        mxy = scalar(0.0)
        myy = scalar(0.0)
        rxx = scalar(0.0)
        rxy = scalar(0.0)
        ryy = scalar(0.0)
        centre = vec2()
        ref_origin = x_ref[cell_nodes[s0]]
        ref_centre = vec2()
        for k in range(n):
            centre += node_rel(x, cell_nodes[s0 + k], origin)
            ref_centre += node_rel(x_ref, cell_nodes[s0 + k], ref_origin)
        centre = centre / scalar(n)
        ref_centre = ref_centre / scalar(n)
        gx = vec2()
        gy = vec2()
        fx = vec2()  # sum (x_k - xbar) (X_k - Xbar)_x, for the least-squares F
        fy = vec2()
        for k in range(n):
            r = node_rel(x, cell_nodes[s0 + k], origin) - centre
            rr0 = node_rel(x_ref, cell_nodes[s0 + k], ref_origin) - ref_centre
            dv = v[cell_nodes[s0 + k]] - vbar
            mxx += r[0] * r[0]
            mxy += r[0] * r[1]
            myy += r[1] * r[1]
            rxx += rr0[0] * rr0[0]
            rxy += rr0[0] * rr0[1]
            ryy += rr0[1] * rr0[1]
            gx += dv * r[0]
            gy += dv * r[1]
            fx += r * rr0[0]
            fy += r * rr0[1]
        det = mxx * myy - mxy * mxy
        det0 = rxx * ryy - rxy * rxy
        kappa = hourglass * rho_new * c_s * length * scale
        k_s = hourglass_stiffness * mat.shear_modulus * scale
        power = scalar(0.0)
        u_stiff = scalar(0.0)  # stored energy of the stiffness and the sub-zonal pressures (state functions of x)
        # sub-zonal pressures (Caramana & Shashkov 1998): the sub-zone of corner k is the quadrilateral
        # (x_k, mid(k, k+1), centre, mid(k-1, k)), centre = the vertex average; its relative density excess
        # over the cell, delta = (A0_k / A_k) / (A0 / A) - 1 (areas: zero for any affine motion), gives
        # dp_k = subzonal * rho c^2 w_k delta, w_k = min(1, n A0_k / A0), and the forces dp_k dA_k/dx_j on the
        # cell's nodes.
        for k in range(n):
            corner_force[s0 + k] = vec2()
            corner_hg[s0 + k] = vec2()
        if subzonal > scalar(0.0):
            stiff = subzonal * rho_new * c_s * c_s * scale
            area0 = scalar(0.0)
            for k in range(n):
                area0 += subzone_area(x_ref, cell_nodes, s0, n, k, ref_origin, ref_centre)
            g2sum = vec2()
            for k in range(n):
                a_k = subzone_area(x, cell_nodes, s0, n, k, origin, centre)
                a0_k = subzone_area(x_ref, cell_nodes, s0, n, k, ref_origin, ref_centre)
                delta = (a0_k * area) / (a_k * area0) - scalar(1.0)
                # a sub-zone resists in proportion to its share of the cell (1 at most): where the vertex average
                # lies near or beyond a reflex node (a dart quad) a0_k is ~0 or negative, and at full strength the
                # stored energy stiff a_k delta^2 / 2 would be indefinite there, its stiffness ~ stiff / a0_k
                # beyond the cell's time step (tests/hard/test_wilkins_polygons.py: the dart patch)
                w_k = wp.min(scalar(1.0), scalar(n) * a0_k / area0)
                dp = stiff * w_k * delta
                u_stiff += scalar(0.5) * stiff * w_k * a_k * delta * delta  # -dU/dA_k = dp to first order in delta
                p0 = node_rel(x, cell_nodes[s0 + k], origin)
                pn = node_rel(x, cell_nodes[s0 + (k + 1) % n], origin)
                pp = node_rel(x, cell_nodes[s0 + (k + n - 1) % n], origin)
                q1 = scalar(0.5) * (p0 + pn)
                q3 = scalar(0.5) * (pp + p0)
                # dA/dp_i = perp(p_(i+1) - p_(i-1)) / 2 for the quad (p0, q1, centre, q3)
                g0 = half_perp(q1 - q3)
                g1 = half_perp(centre - p0)
                g2 = half_perp(q3 - q1)
                g3 = half_perp(p0 - centre)
                kn = s0 + (k + 1) % n
                kp = s0 + (k + n - 1) % n
                corner_force[s0 + k] = corner_force[s0 + k] + dp * (g0 + scalar(0.5) * (g1 + g3))
                corner_force[kn] = corner_force[kn] + dp * scalar(0.5) * g1
                corner_force[kp] = corner_force[kp] + dp * scalar(0.5) * g3
                g2sum += dp * g2
            for k in range(n):
                corner_force[s0 + k] = corner_force[s0 + k] + g2sum / scalar(n)
        # the residuals sum to zero in exact arithmetic; their computed means are taken out so that the
        # forces sum to zero to round-off also where the least-squares systems are ill-conditioned
        # (non-convex cells), which keeps momentum
        mean_dv = vec2()
        mean_dx = vec2()
        use_hg = n > 3 and det > scalar(0.0) and det0 > scalar(0.0)
        if use_hg:
            for k in range(n):
                r = node_rel(x, cell_nodes[s0 + k], origin) - centre
                rr0 = node_rel(x_ref, cell_nodes[s0 + k], ref_origin) - ref_centre
                mean_dv += v[cell_nodes[s0 + k]] - vbar - (gx * ((r[0] * myy - r[1] * mxy) / det)
                                                            + gy * ((r[1] * mxx - r[0] * mxy) / det))
                mean_dx += r - (fx * ((rr0[0] * ryy - rr0[1] * rxy) / det0) + fy * ((rr0[1] * rxx - rr0[0] * rxy) / det0))
            mean_dv = mean_dv / scalar(n)
            mean_dx = mean_dx / scalar(n)
        for k in range(n):
            pp = node_rel(x, cell_nodes[s0 + (k + n - 1) % n], origin)
            pn = node_rel(x, cell_nodes[s0 + (k + 1) % n], origin)
            ds = scalar(0.5) * vec2(pn[1] - pp[1], pp[0] - pn[0])
            f = -scale * vec2(sxx * ds[0] + sxy * ds[1], sxy * ds[0] + syy * ds[1])
            if wp.static(axisym):
                f = f - stt * volume_gradient(x, cell_nodes, s0, n, k)
            if use_hg:
                vk = v[cell_nodes[s0 + k]]
                r = node_rel(x, cell_nodes[s0 + k], origin) - centre
                a0 = (r[0] * myy - r[1] * mxy) / det
                a1 = (r[1] * mxx - r[0] * mxy) / det
                dv = vk - vbar - (gx * a0 + gy * a1) - mean_dv
                rr0 = node_rel(x_ref, cell_nodes[s0 + k], ref_origin) - ref_centre
                b0 = (rr0[0] * ryy - rr0[1] * rxy) / det0
                b1 = (rr0[1] * rxx - rr0[0] * rxy) / det0
                dx = r - (fx * b0 + fy * b1) - mean_dx
                f_visc = -kappa * dv
                f = f + f_visc - k_s * dx
                power += kappa * wp.dot(dv, dv)
                corner_hg[s0 + k] = corner_hg[s0 + k] + f_visc
                u_stiff += scalar(0.5) * k_s * wp.dot(dx, dx)
            corner_force[s0 + k] = corner_force[s0 + k] + f
        hg_power[c] = power
        # the stiffness is conservative, F = -dU/dx with U = k_s / 2 sum |dx_k|^2 (dx = P x, P a symmetric
        # projector), and the sub-zonal forces nearly so (U = s / 2 sum A_k delta_k^2): the cell stores U in its
        # internal energy as a state function, so that node moves of any origin (contact corrections
        # included) are accounted; only the hourglass viscosity goes through cell_heat
        energy[c] = energy[c] + (u_stiff - hg_energy[c]) / m
        hg_energy[c] = u_stiff
        # stable step of this cell: its thickness lmin over the signal speed
        speed = c_s * (scalar(1.0) + av_linear) + scalar(2.0) * av_quadratic * av_quadratic * lmin * wp.max(-theta, scalar(0.0))
        dt_c = wp.float64(lmin / (speed + wp.length(vbar)))
        if dt_c < clock[c0 + DT_CAND]:
            wp.atomic_min(clock, c0 + DT_CAND, dt_c)
        if wp.static(local):
            cell_dt[c] = scalar(dt_c)
            cell_elapsed[c] = dt
            cell_t_last[c] = clock[c0 + T_NOW]
            for k in range(n):
                corner_x_prev[s0 + k] = x[cell_nodes[s0 + k]]

    @kernel
    def cell_impulse(
        cell_start: wp.array(dtype=int),
        cell_scene: wp.array(dtype=int),
        clock: wp.array(dtype=wp.float64),
        counters: wp.array(dtype=int),
        cell_dt: wp.array(dtype=scalar),
        cell_level: wp.array(dtype=int),
        cell_elapsed: wp.array(dtype=scalar),
        corner_force: wp.array(dtype=vec2),
        corner_impulse: wp.array(dtype=vec2),
    ):
        """Local steps: a cell that updated in this base step gives its nodes the impulse of its forces over
        (elapsed + coming period) / 2 (the leapfrog kick of its own step); cell_heat returns the hourglass
        work after the nodes have moved.

        At the start of a cycle (every cell has just updated) the cell first takes its level for the
        cycle: l = floor(log2(dt_cell / dt_min)), 0..LEVELS, so that its step 2^l dt0 stays stable.
        """
        c = wp.tid()
        sc = scene_of(cell_scene, c)
        if held(clock, counters, sc):
            return
        c0 = sc * N_CLOCK
        k0 = sc * N_COUNTERS
        if counters[k0 + SUBSTEP] == 0:
            ratio = wp.float64(cell_dt[c]) / clock[c0 + DT_BASE_CAND]
            lev0 = int(0)
            for l in range(LEVELS):
                if ratio >= wp.float64(float(2 << l)):
                    lev0 = l + 1
            cell_level[c] = lev0
        lev = cell_level[c]
        if counters[k0 + SUBSTEP] % (1 << lev) != 0:
            return
        w = impulse_weight(clock, cell_elapsed, c, lev, c0)
        for k in range(cell_start[c], cell_start[c + 1]):
            corner_impulse[k] = corner_force[k] * w

    @kernel
    def cell_heat(
        materials: wp.array(dtype=Material),
        mat_id: wp.array(dtype=int),
        cell_start: wp.array(dtype=int),
        cell_nodes: wp.array(dtype=int),
        cell_mass: wp.array(dtype=scalar),
        hg_power: wp.array(dtype=scalar),
        corner_hg: wp.array(dtype=vec2),
        v: wp.array(dtype=vec2),
        cell_scene: wp.array(dtype=int),
        clock: wp.array(dtype=wp.float64),
        counters: wp.array(dtype=int),
        cell_level: wp.array(dtype=int),
        cell_elapsed: wp.array(dtype=scalar),
        energy: wp.array(dtype=scalar),
        temp: wp.array(dtype=scalar),
        peak_t: wp.array(dtype=scalar),
        corner_friction: wp.array(dtype=scalar),
    ):
        """After the kick: the work of the anti-hourglass (and sub-zonal) corner forces over the kick,
        -F . (v^(n-1/2) + v^(n+1/2)) / 2 * kick, returned to the cell as internal energy (heat): exactly
        what the forces took from the kinetic energy, so they exchange energy without creating any (with
        v^(n-1/2) alone the exchange gained |F|^2 kick^2 / 2m every step). With wall friction the cell also
        takes the friction work its corners gathered since its last update (corner_friction, emptied)."""
        c = wp.tid()
        sc = scene_of(cell_scene, c)
        if held(clock, counters, sc):
            return
        c0 = sc * N_CLOCK
        kick = scalar(wp.float64(0.5) * (clock[c0 + DT_HALF] + clock[c0 + DT_NEXT]))
        if wp.static(local):  # only the cells whose impulse the nodes took in this base step
            lev = cell_level[c]
            if counters[sc * N_COUNTERS + SUBSTEP] % (1 << lev) != 0:
                return
            kick = impulse_weight(clock, cell_elapsed, c, lev, c0)
        p_new = scalar(0.0)
        for k in range(cell_start[c], cell_start[c + 1]):
            p_new -= wp.dot(corner_hg[k], v[cell_nodes[k]])
        de = scalar(0.5) * (hg_power[c] + p_new) * kick / cell_mass[c]
        if corner_friction.shape[0] > 0:
            w_f = scalar(0.0)
            for k in range(cell_start[c], cell_start[c + 1]):
                w_f += corner_friction[k]
                corner_friction[k] = scalar(0.0)
            de = de + w_f / cell_mass[c]
        energy[c] = energy[c] + de
        if wp.static(heating):
            t_new = temp[c] + de / materials[mat_id[c]].specific_heat
            temp[c] = t_new
            peak_t[c] = wp.max(peak_t[c], t_new)

    @kernel
    def node_update(
        # Model:
        node_mass: wp.array(dtype=scalar),
        node_start: wp.array(dtype=int),
        node_corners: wp.array(dtype=int),
        on_axis: wp.array(dtype=int),
        wall_point: wp.array(dtype=wp.vec2d),
        wall_normal: wp.array(dtype=wp.vec2d),
        node_scene: wp.array(dtype=int),
        wall_mu: wp.array(dtype=wp.float64),
        gravity: vec2,
        clock: wp.array(dtype=wp.float64),
        hold: wp.array(dtype=int),  # 1: the node's velocity is held at hold_v (a "fixed" boundary); empty: none
        hold_v: wp.array(dtype=vec2),
        # Data in:
        corner_force: wp.array(dtype=vec2),
        contact_force: wp.array(dtype=vec2),  # the penalty contact's force at x^n (warp_impact/contact.py); empty: none
        # Data in/out:
        corner_impulse: wp.array(dtype=vec2),
        corner_friction: wp.array(dtype=scalar),
        x: wp.array(dtype=wp.vec2d),
        v: wp.array(dtype=vec2),
        impulse: wp.array(dtype=vec2),
        hold_impulse: wp.array(dtype=wp.vec2d),
        hold_work: wp.array(dtype=wp.float64),
        counters: wp.array(dtype=int),
    ):
        """Gather the corner forces of node k (no atomics; plus the penalty contact's contact_force), kick (plus
        gravity; a held node: its held velocity, the constraint's impulse and work recorded, kernels/clock.py
        hold_velocity), drift, rigid walls; nodes on the axis of an axisymmetric body stay on it (v_r = 0: the
        symmetry condition). The walls' friction work (J) is shared equally among the node's corners
        (corner_friction, empty without friction), for cell_heat to put into their cells."""
        k = wp.tid()
        sc = scene_of(node_scene, k)
        if held(clock, counters, sc):
            return
        c0 = sc * N_CLOCK
        k0 = sc * N_COUNTERS
        m = node_mass[k]
        dt_new = clock[c0 + DT_NEXT]
        dv = vec2()
        if wp.static(local):
            # the impulses of the cells that updated in this base step (zero otherwise), used once
            for c in range(node_start[k], node_start[k + 1]):
                dv += corner_impulse[node_corners[c]]
                corner_impulse[node_corners[c]] = vec2()
            dv = dv / m
        else:
            f = vec2()
            for c in range(node_start[k], node_start[k + 1]):
                f += corner_force[node_corners[c]]
            dv = f * (scalar(wp.float64(0.5) * (clock[c0 + DT_HALF] + dt_new)) / m)
        if contact_force.shape[0] > 0:  # a force at x^n: the base step's kick, as the stress forces' (local or not)
            dv += contact_force[k] * (scalar(wp.float64(0.5) * (clock[c0 + DT_HALF] + dt_new)) / m)
        vk = v[k] + dv + gravity * scalar(wp.float64(0.5) * (clock[c0 + DT_HALF] + dt_new))  # gravity = 0: v + dv
        if wp.static(axisym):
            if on_axis[k] != 0:
                vk = vec2(vk[0], scalar(0.0))
        if hold.shape[0] > 0:
            if hold[k] != 0:
                vh = hold_v[k]
                ks.hold_velocity(wp.vec2d(wp.float64(vh[0]), wp.float64(vh[1])),
                                 wp.vec2d(wp.float64(vk[0]), wp.float64(vk[1])), wp.float64(m), hold_impulse,
                                 hold_work, k)
                vk = vh
        xk = x[k] + wp.vec2d(wp.float64(vk[0]), wp.float64(vk[1])) * dt_new
        if wall_point.shape[0] > 0:  # a batch: each scene has the same number of walls, scene after scene
            n_walls = wall_point.shape[0] // (clock.shape[0] // N_CLOCK)
            xw, vw, q = ks.rigid_walls(xk, wp.vec2d(wp.float64(vk[0]), wp.float64(vk[1])), wp.float64(0.0),
                                       wall_point, wall_normal, wall_mu, dt_new, sc * n_walls, n_walls)
            v_wall = vec2(scalar(vw[0]), scalar(vw[1]))
            impulse[k] = impulse[k] + (v_wall - vk) * m  # normal and friction impulse
            xk = xw
            vk = v_wall
            if q > wp.float64(0.0):
                share = scalar(q) * m / scalar(float(node_start[k + 1] - node_start[k]))
                for c in range(node_start[k], node_start[k + 1]):
                    corner_friction[node_corners[c]] = corner_friction[node_corners[c]] + share
        if wp.isfinite(xk) and wp.isfinite(vk):
            x[k] = xk
            v[k] = vk
        else:
            if counters[k0 + FAULT] == FAULT_NONE:
                counters[k0 + FAULT] = FAULT_NONFINITE
                counters[k0 + FAULT_STEP] = counters[k0 + STEPS]
            if counters[k0 + FROZEN] == 0:
                wp.atomic_min(counters, k0 + FAULT_NODE, k)

    @kernel
    def node_totals(
        body: wp.array(dtype=int),
        node_mass: wp.array(dtype=scalar),
        x: wp.array(dtype=wp.vec2d),
        v: wp.array(dtype=vec2),
        impulse: wp.array(dtype=vec2),
        order: wp.array(dtype=int),
        block_lo: wp.array(dtype=int),
        block_hi: wp.array(dtype=int),
        rows: wp.array2d(dtype=wp.float64),
    ):
        """Per-body node sums (mass, momentum, kinetic energy, extents, wall impulse) of block r, in order, into
        rows[r] (stages/clock.TotalsPlan); node masses are the effective masses of a mesh body."""
        r = wp.tid()
        ks.clear_row(rows, r)
        for q in range(block_lo[r], block_hi[r]):
            k = order[q]
            m = wp.float64(node_mass[k])
            j = wp.vec2d()
            if impulse.shape[0] > 0:
                j = wp.vec2d(wp.float64(impulse[k][0]), wp.float64(impulse[k][1]))
            ks.add_motion(rows, r, m, m, wp.vec2d(wp.float64(v[k][0]), wp.float64(v[k][1])), x[k], x[k], x[k], j)

    @kernel
    def cell_totals(
        materials: wp.array(dtype=Material),
        mat_id: wp.array(dtype=int),
        body: wp.array(dtype=int),
        body_t0: wp.array(dtype=wp.float64),
        cell_mass: wp.array(dtype=scalar),
        energy: wp.array(dtype=scalar),
        eps_p: wp.array(dtype=scalar),
        w_plastic: wp.array(dtype=scalar),
        temp: wp.array(dtype=scalar),
        peak_p: wp.array(dtype=scalar),
        peak_t: wp.array(dtype=scalar),
        order: wp.array(dtype=int),
        block_lo: wp.array(dtype=int),
        block_hi: wp.array(dtype=int),
        rows: wp.array2d(dtype=wp.float64),
    ):
        """Per-body cell sums and extrema of block r, in order, into rows[r]."""
        r = wp.tid()
        ks.clear_row(rows, r)
        for q in range(block_lo[r], block_hi[r]):
            c = order[q]
            b = body[c]
            m = wp.float64(cell_mass[c])
            ks.add_material(rows, r, m, wp.float64(energy[c]), wp.float64(w_plastic[c]), wp.float64(eps_p[c]),
                            wp.float64(peak_p[c]))
            if wp.static(use_temperature):
                t = wp.float64(temp[c])
                pt = t
                if wp.static(heating):
                    pt = wp.float64(peak_t[c])
                ks.add_temperature(rows, r, m, wp.float64(materials[mat_id[c]].specific_heat), t, body_t0[b], pt)

    return type("WilkinsKernels", (), dict(module=module, cm=cm, Material=Material, vec2=vec2, vec3=vec3,
                                           cell_update=cell_update, cell_heat=cell_heat, node_update=node_update,
                                           cell_impulse=cell_impulse,
                                           node_totals=node_totals, cell_totals=cell_totals,
                                           volume_gradient=volume_gradient))
