"""Penalty contact between SPH bodies in 3D ([scene] geometry = "3d", [[contact]] normal = "penalty").

The 2D penalty pair potential (kernels/contact.py: pair_spring, shared) between the particles' spheres (radius half a
spacing): for particles i, j of two bodies of a penalty pair whose spheres overlap by
delta = r_i + r_j - |x_i - x_j| > 0, the potential k_ij delta^2 / 2 and the central force k_ij delta along
x_i - x_j, k_ij = k_i k_j / (k_i + k_j) (warp_impact/contact.py: ContactSet3D). A central pair force, the same
floating-point operations from either side: the pair's forces are equal and opposite to the bit and their
moments cancel (momentum and angular momentum to round-off; docs/methods.md: 3D contact).

The candidates are those of the SPH neighbour grid of the step (kernels/neighbors.py: HashGridList(dim=3), built
at x^n over the particles and, with symmetry planes, their images after them): no HashGrid of its own (one
per captured step, stages/sph.py) and no gather. An image (index j >= n_real) is particle j % n_real mirrored:
its radius, stiffness and mass are that particle's, its position the extended x's.
"""

import functools

import warp as wp

from . import module_decorators
from .clock import DT_CAND, N_CLOCK, clear_row, held, scene_of
from .contact import pair_spring

# The penalty's time-step candidate: omega_i dt <= PENALTY_OMEGA_DT x cfl (the leapfrog is stable for
# omega dt < 2; docs/methods.md: 3D contact)
PENALTY_OMEGA_DT = 3.0


@functools.cache
def build_contact3d(scalar):
    tag = "f64" if scalar == wp.float64 else "f32"
    func, kernel = module_decorators(f"warp_impact_contact3d_{tag}")
    vec3 = wp.types.vector(3, scalar)
    f64 = wp.float64

    @func
    def penalty_sum3(grid: wp.uint64, r_penalty: float, n_real: int, n_bodies: int, penalty: wp.array(dtype=int),
                     body: wp.array(dtype=int), half_spacing: wp.array(dtype=scalar), mass: wp.array(dtype=scalar),
                     x: wp.array(dtype=wp.vec3d), x3: wp.array(dtype=wp.vec3), stiffness: wp.array(dtype=scalar),
                     i: int):
        """(force on particle i, its half of its pairs' energy, the Gershgorin bound of omega_i^2) from every
        particle or image j of another body in a penalty pair with i's whose sphere overlaps i's. The bound:
        the stiffness matrix's block row i over the masses, sum_j k_ij (1 / m_i + 1 / sqrt(m_i m_j)) (a
        repulsive spring's geometric stiffness only softens)."""
        f = wp.vec3d()
        e = f64(0.0)
        w2 = f64(0.0)
        bi = body[i]
        xi = x[i]
        ri = f64(half_spacing[i])
        ki = f64(stiffness[i])
        mi = f64(mass[i])
        q = wp.hash_grid_query(grid, x3[i], r_penalty)
        j = int(0)
        while wp.hash_grid_query_next(q, j):
            jr = j % n_real
            bj = body[jr]
            if bj == bi or penalty[bi * n_bodies + bj] == 0:
                continue
            d = xi - x[j]
            dist = wp.length(d)
            d0 = ri + f64(half_spacing[jr])
            if dist < d0 and dist > f64(0.0):
                df, de, k = pair_spring(d, dist, d0, ki, f64(stiffness[jr]))
                f = f + df
                e = e + de
                w2 = w2 + k * (f64(1.0) / mi + f64(1.0) / wp.sqrt(mi * f64(mass[jr])))
        return f, e, w2

    @kernel
    def penalty_force3(
        # Model:
        grid: wp.uint64, r_penalty: float, n_real: int, n_bodies: int, penalty: wp.array(dtype=int),
        body: wp.array(dtype=int), half_spacing: wp.array(dtype=scalar), mass: wp.array(dtype=scalar),
        stiffness: wp.array(dtype=scalar), scene: wp.array(dtype=int),
        # Data in:
        x: wp.array(dtype=wp.vec3d), x3: wp.array(dtype=wp.vec3), counters: wp.array(dtype=int),
        # Data in/out:
        clock: wp.array(dtype=wp.float64), acc: wp.array(dtype=vec3),
    ):
        """Adds the penalty pairs' force on particle i over its carried mass to a^n (after the stress forces,
        before the kick: the leapfrog integrates a conservative force), and the step candidate
        PENALTY_OMEGA_DT / omega_i (choose_dt multiplies it by cfl)."""
        i = wp.tid()
        s = scene_of(scene, i)
        if held(clock, counters, s):
            return
        f, e, w2 = penalty_sum3(grid, r_penalty, n_real, n_bodies, penalty, body, half_spacing, mass, x, x3,
                                stiffness, i)
        if w2 <= f64(0.0):
            return
        inv_m = f64(1.0) / f64(mass[i])
        acc[i] = acc[i] + vec3(scalar(f[0] * inv_m), scalar(f[1] * inv_m), scalar(f[2] * inv_m))
        dt_i = f64(PENALTY_OMEGA_DT) / wp.sqrt(w2)
        c0 = s * N_CLOCK
        if dt_i < clock[c0 + DT_CAND]:
            wp.atomic_min(clock, c0 + DT_CAND, dt_i)

    @kernel
    def penalty_energy3(
        grid: wp.uint64, r_penalty: float, n_real: int, n_bodies: int, penalty: wp.array(dtype=int),
        body: wp.array(dtype=int), half_spacing: wp.array(dtype=scalar), mass: wp.array(dtype=scalar),
        x: wp.array(dtype=wp.vec3d), x3: wp.array(dtype=wp.vec3), stiffness: wp.array(dtype=scalar), slot: int,
        order: wp.array(dtype=int), block_lo: wp.array(dtype=int), block_hi: wp.array(dtype=int),
        rows: wp.array2d(dtype=wp.float64),
    ):
        """The springs' potential energy, each particle's half of its pairs', in rows[r][slot], block r in order
        (stages/clock.TotalsPlan, reduced into the bodies' totals)."""
        r = wp.tid()
        clear_row(rows, r)
        for q in range(block_lo[r], block_hi[r]):
            i = order[q]
            f, e, w2 = penalty_sum3(grid, r_penalty, n_real, n_bodies, penalty, body, half_spacing, mass, x, x3,
                                    stiffness, i)
            if e > f64(0.0):
                rows[r, slot] = rows[r, slot] + e

    return type("Contact3DKernels", (), dict(penalty_force3=penalty_force3, penalty_energy3=penalty_energy3))
