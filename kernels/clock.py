"""The simulation clock on the device, shared by every method.

clock (float64): t, dt^(n-1/2), dt^(n+1/2), the step's candidate (a min
reduced by the stress kernels), the next stop, the collapse threshold, cfl.
counters (int32): steps, fault code, faulting particle / cell / node, the
step of the fault, moment-matrix fallbacks, the local-step substep, and
FROZEN: set once the step that found a fault has ended, so that the zero
steps left in a chunk neither move the clock nor change the element named.

Batched runs (warp_impact/batch.py) advance several scenes in the same
launches, each with its own clock: scene s owns clock[s * N_CLOCK + slot]
and counters[s * N_COUNTERS + slot] (one scene: s = 0, the layout above).
An element finds its scene in a per-element ``scene`` array, which is empty
(size 0) in an ordinary run; choose_dt / choose_dt_local / commit_dt run one
thread per scene (local steps: each scene has its own cycle of levels).
A scene that has reached its stop (t >= t_stop after the half kick, dt^(n-1/2)
= 0) or has faulted is HELD: the stress and force kernels leave its elements
alone, so the zero steps it takes while the host or its batch partners catch
up change nothing (its state stays bit for bit that of the stop).
"""

from typing import Any

import warp as wp

# clock slots (float64 array on the device)
T_NOW, DT_HALF, DT_NEXT, DT_CAND, T_STOP, DT_MIN, CFL, DT_BASE_CAND = range(8)
N_CLOCK = 8
# counter slots (int32 array on the device)
STEPS, FAULT, FAULT_PARTICLE, FAULT_STEP, SINGULAR, FAULT_CELL, FAULT_NODE, SUBSTEP, FROZEN, N_COUNTERS = range(10)
# local time stepping: a cycle of 2^LEVELS base steps; a cell of level l updates every 2^l of them
LEVELS = 4
FAULT_NONE, FAULT_NONFINITE, FAULT_DT_COLLAPSE, FAULT_TANGLED, FAULT_OVERFLOW = 0, 1, 2, 3, 4  # overflow: set by
# the host (a batch's scene whose neighbour list overflowed is held, its partners go on)
# per-body totals (float64, shape (n_bodies, N_TOTALS))
(
    TOT_MASS, TOT_PX, TOT_PY, TOT_KE, TOT_IE, TOT_WP, TOT_HEAT, TOT_PEFF_X, TOT_PEFF_Y, TOT_MEFF,
    TOT_XMIN, TOT_XMAX, TOT_YMIN, TOT_YMAX, TOT_TMAX, TOT_EPSMAX, TOT_PEAK_P, TOT_PEAK_T,
    TOT_JX, TOT_JY, TOT_MX, TOT_MY,
    TOT_PZ, TOT_PEFF_Z, TOT_ZMIN, TOT_ZMAX, TOT_JZ, TOT_MZ, N_TOTALS,
) = range(29)  # TOT_MX, TOT_MY: the first mass moments sum m x, sum m y (centre of mass, gravity's work); the
# TOT_*Z slots: the z components of geometry = "3d" (add_motion3; 0 / +-inf in 2D)
TOT_P = (TOT_PX, TOT_PY, TOT_PZ)  # per axis: momentum, effective-mass momentum, extents, wall impulse, moment
TOT_PEFF = (TOT_PEFF_X, TOT_PEFF_Y, TOT_PEFF_Z)
TOT_MIN = (TOT_XMIN, TOT_YMIN, TOT_ZMIN)
TOT_MAX = (TOT_XMAX, TOT_YMAX, TOT_ZMAX)
TOT_J = (TOT_JX, TOT_JY, TOT_JZ)
TOT_M = (TOT_MX, TOT_MY, TOT_MZ)


MODULE = "warp_impact_clock"
wp.set_module_options({"enable_backward": False}, module=MODULE)


@wp.func(module=MODULE)
def scene_of(scene: wp.array(dtype=int), i: int) -> int:
    """The scene of element i: 0 in an ordinary run (empty scene array), scene[i] in a batch."""
    if scene.shape[0] > 0:
        return scene[i]
    return 0


@wp.func(module=MODULE)
def held(clock: wp.array(dtype=wp.float64), counters: wp.array(dtype=int), s: int) -> bool:
    """Scene s is at its stop (after its half kick) or faulted: its elements are left as they are.
    Not held before its first step (the t = 0 priming step) nor once a later stop is set."""
    c = s * N_CLOCK
    k = s * N_COUNTERS
    if counters[k + FAULT] != FAULT_NONE:
        return True
    return clock[c + DT_HALF] == wp.float64(0.0) and clock[c + T_NOW] >= clock[c + T_STOP] and counters[k + STEPS] > 0


@wp.func(module=MODULE)
def step_to_stop(clock: wp.array(dtype=wp.float64), counters: wp.array(dtype=int), cycle: wp.float64,
                 c: int, k: int) -> wp.float64:
    """The base step from the candidate: cycle steps of it end at or before the next stop (a stop within
    round-off is taken as reached); 0 on a fault, at a stop, or when the step collapses. c, k: the scene's
    clock and counter offsets."""
    if counters[k + FAULT] != FAULT_NONE:  # the clock stays at the fault (not moved on to the stop)
        return wp.float64(0.0)
    cand = clock[c + DT_CAND] * clock[c + CFL]
    dt = cand
    remaining = clock[c + T_STOP] - clock[c + T_NOW]
    if remaining <= wp.float64(1.0e-9) * cand:
        clock[c + T_NOW] = wp.max(clock[c + T_NOW], clock[c + T_STOP])
        dt = wp.float64(0.0)
    elif dt * cycle >= remaining:
        dt = remaining / cycle
    if dt > wp.float64(0.0) and cand < clock[c + DT_MIN]:
        counters[k + FAULT] = FAULT_DT_COLLAPSE
        counters[k + FAULT_STEP] = counters[k + STEPS]
        dt = wp.float64(0.0)
    return dt


@wp.kernel(module=MODULE)
def choose_dt(clock: wp.array(dtype=wp.float64), counters: wp.array(dtype=int)):
    """dt^(n+1/2) from the candidate, clamped to the next stop; halts on a fault. One thread per scene."""
    s = wp.tid()
    c = s * N_CLOCK
    clock[c + DT_NEXT] = step_to_stop(clock, counters, wp.float64(1.0), c, s * N_COUNTERS)
    clock[c + DT_CAND] = wp.float64(1.0e30)


@wp.kernel(module=MODULE)
def choose_dt_local(clock: wp.array(dtype=wp.float64), counters: wp.array(dtype=int)):
    """Local time stepping: the base step dt0 (nodes, particles and level-0 cells) is chosen at the start
    of each cycle of 2^LEVELS steps and kept through it; a cycle ends at or before the next stop.
    One thread per scene: each scene has its own cycle (its substep counts its own steps)."""
    s = wp.tid()
    c = s * N_CLOCK
    k = s * N_COUNTERS
    if held(clock, counters, s):  # waiting at its stop: the cycle's base candidate stays that of its run
        clock[c + DT_NEXT] = wp.float64(0.0)
    elif counters[k + SUBSTEP] != 0 and counters[k + FAULT] == FAULT_NONE:  # a fault stops the clock (step_to_stop)
        clock[c + DT_NEXT] = clock[c + DT_HALF]
    else:
        clock[c + DT_BASE_CAND] = clock[c + DT_CAND]  # every cell updated at substep 0: their levels are set from it
        clock[c + DT_NEXT] = step_to_stop(clock, counters, wp.float64(float(1 << LEVELS)), c, k)
    clock[c + DT_CAND] = wp.float64(1.0e30)


@wp.kernel(module=MODULE)
def commit_dt(clock: wp.array(dtype=wp.float64), counters: wp.array(dtype=int)):
    """t += dt^(n+1/2); one thread per scene."""
    s = wp.tid()
    c = s * N_CLOCK
    k = s * N_COUNTERS
    dt = clock[c + DT_NEXT]
    if counters[k + FAULT] != FAULT_NONE:
        counters[k + FROZEN] = 1
    clock[c + T_NOW] = clock[c + T_NOW] + dt
    clock[c + DT_HALF] = dt
    if dt > wp.float64(0.0):
        counters[k + STEPS] = counters[k + STEPS] + 1
        counters[k + SUBSTEP] = (counters[k + SUBSTEP] + 1) % (1 << LEVELS)


# -- per-body totals (history and summary only; float64 accumulators) ---------------------------------
# Summed in a fixed order on every device, so that a run's totals are the same bit for bit run after run and
# batched or alone (no float atomics): the elements of each body are cut into blocks (stages/clock.TotalsPlan);
# one thread sums its block in order into its row of ``rows`` (the add_* functions below write row r, which
# that thread alone owns), then reduce_rows adds each body's rows in order to its totals.

SLOT_MIN = (TOT_XMIN, TOT_YMIN, TOT_ZMIN)  # extrema; every other slot is a sum
SLOT_MAX = (TOT_XMAX, TOT_YMAX, TOT_TMAX, TOT_EPSMAX, TOT_PEAK_P, TOT_PEAK_T, TOT_ZMAX)


@wp.func(module=MODULE)
def _add(rows: wp.array2d(dtype=wp.float64), r: int, slot: int, v: wp.float64):
    rows[r, slot] = rows[r, slot] + v


@wp.func(module=MODULE)
def _min(rows: wp.array2d(dtype=wp.float64), r: int, slot: int, v: wp.float64):
    rows[r, slot] = wp.min(rows[r, slot], v)


@wp.func(module=MODULE)
def _max(rows: wp.array2d(dtype=wp.float64), r: int, slot: int, v: wp.float64):
    rows[r, slot] = wp.max(rows[r, slot], v)


@wp.func(module=MODULE)
def slot_kind(slot: int) -> int:
    """0: a sum, 1: a minimum, 2: a maximum (SLOT_MIN, SLOT_MAX)."""
    if slot == TOT_XMIN or slot == TOT_YMIN or slot == TOT_ZMIN:
        return 1
    if (slot == TOT_XMAX or slot == TOT_YMAX or slot == TOT_TMAX or slot == TOT_EPSMAX or slot == TOT_PEAK_P
            or slot == TOT_PEAK_T or slot == TOT_ZMAX):
        return 2
    return 0


@wp.func(module=MODULE)
def clear_row(rows: wp.array2d(dtype=wp.float64), r: int):
    """Row r before its block: sums 0, minima +inf, maxima -inf."""
    for slot in range(N_TOTALS):
        kind = slot_kind(slot)
        v = wp.float64(0.0)
        if kind == 1:
            v = wp.float64(wp.inf)
        elif kind == 2:
            v = wp.float64(-wp.inf)
        rows[r, slot] = v


@wp.kernel(module=MODULE)
def reduce_rows(rows: wp.array2d(dtype=wp.float64), body_rows: wp.array(dtype=int),
                totals: wp.array2d(dtype=wp.float64)):
    """Body b's rows body_rows[b] .. body_rows[b + 1] - 1, in order, into totals[b] (one thread per body)."""
    b = wp.tid()
    for r in range(body_rows[b], body_rows[b + 1]):
        for slot in range(N_TOTALS):
            kind = slot_kind(slot)
            v = rows[r, slot]
            if kind == 1:
                _min(totals, b, slot, v)
            elif kind == 2:
                _max(totals, b, slot, v)
            else:
                _add(totals, b, slot, v)


@wp.func(module=MODULE)
def add_motion(rows: wp.array2d(dtype=wp.float64), r: int, m: wp.float64, meff: wp.float64, v: wp.vec2d,
               x: wp.vec2d, lo: wp.vec2d, hi: wp.vec2d, impulse: wp.vec2d):
    """Mass, momentum (carried and effective), kinetic energy, first mass moment m x, extents [lo, hi] and
    wall impulse of a point at x, into row r."""
    _add(rows, r, TOT_MASS, m)
    _add(rows, r, TOT_PX, m * v[0])
    _add(rows, r, TOT_PY, m * v[1])
    _add(rows, r, TOT_KE, wp.float64(0.5) * m * wp.dot(v, v))
    _add(rows, r, TOT_MEFF, meff)
    _add(rows, r, TOT_PEFF_X, meff * v[0])
    _add(rows, r, TOT_PEFF_Y, meff * v[1])
    _add(rows, r, TOT_MX, m * x[0])
    _add(rows, r, TOT_MY, m * x[1])
    _min(rows, r, TOT_XMIN, lo[0])
    _max(rows, r, TOT_XMAX, hi[0])
    _min(rows, r, TOT_YMIN, lo[1])
    _max(rows, r, TOT_YMAX, hi[1])
    _add(rows, r, TOT_JX, impulse[0])
    _add(rows, r, TOT_JY, impulse[1])


@wp.func(module=MODULE)
def add_motion3(rows: wp.array2d(dtype=wp.float64), r: int, m: wp.float64, meff: wp.float64, v: wp.vec3d,
                x: wp.vec3d, lo: wp.vec3d, hi: wp.vec3d, impulse: wp.vec3d):
    """add_motion of a point in 3D (its z components in the TOT_*Z slots)."""
    add_motion(rows, r, m, meff, wp.vec2d(v[0], v[1]), wp.vec2d(x[0], x[1]), wp.vec2d(lo[0], lo[1]),
               wp.vec2d(hi[0], hi[1]), wp.vec2d(impulse[0], impulse[1]))
    _add(rows, r, TOT_PZ, m * v[2])
    _add(rows, r, TOT_KE, wp.float64(0.5) * m * v[2] * v[2])
    _add(rows, r, TOT_PEFF_Z, meff * v[2])
    _add(rows, r, TOT_MZ, m * x[2])
    _min(rows, r, TOT_ZMIN, lo[2])
    _max(rows, r, TOT_ZMAX, hi[2])
    _add(rows, r, TOT_JZ, impulse[2])


@wp.func(module=MODULE)
def add_material(rows: wp.array2d(dtype=wp.float64), r: int, m: wp.float64, e: wp.float64, w_p: wp.float64,
                 eps_p: wp.float64, peak_p: wp.float64):
    """Internal energy, plastic work and extrema of a particle or cell of mass m, into row r."""
    _add(rows, r, TOT_IE, m * e)
    _add(rows, r, TOT_WP, m * w_p)
    _max(rows, r, TOT_EPSMAX, eps_p)
    _max(rows, r, TOT_PEAK_P, peak_p)


@wp.func(module=MODULE)
def add_temperature(rows: wp.array2d(dtype=wp.float64), r: int, m: wp.float64, cp: wp.float64, t: wp.float64,
                    t0: wp.float64, peak_t: wp.float64):
    """Max and peak temperature, heat m cp (T - T0), into row r."""
    _max(rows, r, TOT_TMAX, t)
    _add(rows, r, TOT_HEAT, m * cp * (t - t0))
    _max(rows, r, TOT_PEAK_T, peak_t)


@wp.func(module=MODULE)
def coulomb(v: Any, nw: Any, dvn: wp.float64, mu: wp.float64):
    """Kinematic Coulomb friction of a wall (unit normal nw) whose normal impulse per mass this step is
    dvn >= 0: the tangential velocity is reduced by mu dvn, and stopped where that would reverse it (stick).
    Returns (v, q), q = the kinetic energy per mass the friction removed (J/kg, >= 0)."""
    vn = wp.dot(v, nw)
    vt = v - nw * vn
    s = wp.length(vt)
    r = mu * dvn
    if r >= s:  # stick (also v_t = 0)
        return nw * vn, wp.float64(0.5) * s * s
    return v - vt * (r / s), r * (s - wp.float64(0.5) * r)  # 1/2 (s^2 - (s - r)^2)


@wp.func(module=MODULE)
def rigid_walls(x: Any, v: Any, offset: wp.float64, wall_point: wp.array(dtype=Any),
                wall_normal: wp.array(dtype=Any), wall_mu: wp.array(dtype=wp.float64), dt_new: wp.float64,
                first: int, n_walls: int):
    """Rigid walls first .. first + n_walls - 1 (a batch: the point's scene's walls), shared by particles
    (offset: half spacing) and nodes (offset 0): a point past a wall is put on it and its approach velocity
    removed. With friction (wall_mu, one per wall, empty when every wall is frictionless) the wall's normal
    impulse dv_n also brakes the tangential velocity (coulomb), and the drift of this step is redone with the
    braked velocity (x += dv_t dt): the friction impulse acts as part of the kick, so a point pressed on the
    wall by a constant a_n slows down by exactly mu a_n. Returns (x, v, q): q is the friction's dissipation
    per mass (J/kg; 0 without friction). At a stop (dt = 0) x does not move, and the constraint acts at the
    next drift."""
    q = wp.float64(0.0)
    if dt_new == wp.float64(0.0):
        n_walls = 0
    for w in range(first, first + n_walls):
        nw = wall_normal[w]
        gap = wp.dot(x - wall_point[w], nw) - offset
        if gap < wp.float64(0.0):
            x = x - nw * gap
            vn = wp.dot(v, nw)
            if vn < wp.float64(0.0):
                v = v - nw * vn
                if wall_mu.shape[0] > 0:
                    if wall_mu[w] > wp.float64(0.0):
                        vf, dq = coulomb(v, nw, -vn, wall_mu[w])
                        x = x + (vf - v) * dt_new
                        v = vf
                        q = q + dq
    return x, v, q


@wp.func(module=MODULE)
def hold_velocity(vh: Any, v: Any, m: wp.float64, hold_impulse: wp.array(dtype=Any),
                  hold_work: wp.array(dtype=wp.float64), i: int):
    """A point held at velocity vh instead of its kicked v (a "fixed" boundary's velocity; particles and nodes):
    adds the constraint's impulse J = m (vh - v) and its work J . vh: the point moves at vh, so the work the
    body's forces do on it over the kick, -J . vh, is what the constraint puts in (J . (vh + v) / 2, the kicked
    kinetic energy, would miss J^2 / 2m per step: the kicked v is never a state; measured 27 % of the work)."""
    j = m * (vh - v)
    hold_impulse[i] = hold_impulse[i] + j
    hold_work[i] = hold_work[i] + wp.dot(j, vh)
