"""A coating built from a stream of particles ([[stream]]): insertion on a schedule, deposit metrics.

Each particle of the stream is an SPH body of its own, inserted when it is due: until then it does not
exist. The run is a sequence of Solvers: at an arrival time t_k (a stop of the run, where the velocities
are synchronous) the Solver of the scene with the particles 0 .. k-1 is replaced by the Solver of the scene
with particles 0 .. k (``stage_scene``), built by the ordinary code, into which the state of the bodies
already there is copied (``grow``: the solver's export_state / import_state of a restart, with the new
particle's rows taking their initial state); one step of dt = 0 at the stop then gives the new particle
its moment matrices and sound speeds (the priming step of a run; for the bodies already there it changes
nothing: dt = 0). So a particle not yet inserted allocates nothing, launches nothing and does not limit the
time step, and the run of the first k particles is, up to the (k+1)-th arrival, that of a stream of k
particles bit for bit (tests/test_buildup.py).

Contacts. Each particle is tested in one kinematic pass against the bodies already there that it can meet,
the earlier body master (a base body, or a particle that arrived before it): the pair's generated [[contact]]
has ``master`` = the earlier body, the stream's ``friction`` and ``bond`` (or ``normal = "penalty"``). Which
pairs can meet is checked every PAIR_STEPS steps (near_pairs: the points' paths over the next chunk of steps,
grown by their speeds); new ones make a restart of the same bodies with them ([physics] contact = "listed"). One pass with SPH slaves is what the
bonding contact needs (docs/methods.md: bonding contact), and the later particle's points meet the earlier
one's surface as a particle meets the substrate. Particles of one SPH body would fuse through their
neighbour sums, so each is its own body (no sums across bodies).

Energy and momentum: summary.json's balances take, for each body, its totals at its insertion as its
initial state (the rows of tot0), so energy_error is (E(t) - sum_k E_k(t_k)) / sum_k E_k(t_k): the kinetic
energy each particle brings in is counted when it comes in.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np

from .kernels import sph as ks
from .scene import Body, Contact, SceneError, Shape

CUT_TRIES = 10000  # draws of a cut distribution before giving up (validation keeps the cut around the centre)
PAIR_STEPS = 25  # the contact pairs are checked every this many steps (buildup.run_buildup: near_pairs)
SPEED_MARGIN = 2.0  # near_pairs: a point may move at up to twice the speed it or a point that hits it has at a
# check (jets at a contact's edge outrun the impact speed); the summary counts the pairs that came within reach
# at a check without being in contact ("missed": 0 in every run measured)


# -------------------------------------------------------------------------------------------- the draws

def _draw(dist, rng) -> float:
    if dist.type == "fixed":
        return float(dist.value)
    for _ in range(CUT_TRIES):
        v = rng.normal(dist.mean, dist.std) if dist.type == "normal" else \
            rng.lognormal(math.log(dist.median), dist.sigma)
        if dist.min <= v <= dist.max:
            return float(v)
    raise SceneError(f"stream: no draw of the {dist.type} distribution inside [{dist.min:g}, {dist.max:g}] in "
                     f"{CUT_TRIES} tries")


def draws(st) -> list[dict]:
    """Per particle k (arrival order): its diameter (m), speed (m/s), lateral position x (m) and arrival time
    (s), from numpy's default_rng([seed, k]) (in that order): the first k are those of any longer stream."""
    out = []
    for k in range(st.count):
        rng = np.random.default_rng([st.seed, k])
        d = _draw(st.diameter, rng)
        v = _draw(st.speed, rng)
        x = float(rng.uniform(*st.x_range))
        out.append({"diameter": d, "speed": v, "x": x, "time": st.arrival(k)})
    return out


# -------------------------------------------------------------------------------------------- the scenes

def particle_body(st, k: int, d: dict, y: float) -> Body:
    """Stream particle k as a [[body]]: a disk of its diameter centred at (x, y), moving at -speed along y."""
    return Body(name=f"{st.name}{k}", material=st.material, method=st.method,
                shape=Shape(type="disk", center=(d["x"], y), radius=0.5 * d["diameter"]), spacing=st.spacing,
                velocity=(0.0, -d["speed"]), temperature=st.temperature)


def stage_scene(scene, placed: list, pairs: set | None = None):
    """The plain scene (no stream) of the base bodies and the placed particles (Body list, arrival order):
    each particle in contact with every body before it, that body master, with the stream's bond and
    friction (the generated [[contact]] entries). pairs (a set of frozensets of two body names): only those
    pairs are in contact ([physics] contact = "listed"; the pairs of base bodies keep the scene's settings);
    None: every pair."""
    st = scene.streams[0]
    base = list(scene.bodies)
    contacts = list(scene.contacts)
    if pairs is not None:
        given = {frozenset(c.bodies) for c in contacts}
        contacts += [Contact(bodies=(a.name, b.name)) for i, a in enumerate(base) for b in base[i + 1:]
                     if frozenset((a.name, b.name)) not in given and scene.physics.contact != "listed"]
    for k, b in enumerate(placed):
        for other in base + placed[:k]:
            if pairs is None or frozenset((other.name, b.name)) in pairs:
                contacts.append(Contact(bodies=(other.name, b.name), normal="penalty") if st.normal == "penalty" else
                                Contact(bodies=(other.name, b.name), master=other.name, friction=st.friction,
                                        bond=st.bond))
    physics = scene.physics if pairs is None else dataclasses.replace(scene.physics, contact="listed")
    return dataclasses.replace(scene, bodies=tuple(base + placed), contacts=tuple(contacts), streams=(),
                               physics=physics)


def contact_reach(scene) -> float:
    """How near two bodies' extents must come for their contact to act (m): twice the largest radius of the
    contact search (contact.search_radii: the slaves', the gathers' and the heat pairs' radii)."""
    from .contact import scene_search_radii

    return 2.0 * max(scene_search_radii(scene)[:3])


def _gap(lo, hi):
    """Distances between the boxes [lo_a, hi_a] and [lo_b, hi_b] of every pair (boxes (n, 2): (n, n))."""
    d = np.maximum(lo[None, :, :] - hi[:, None, :], lo[:, None, :] - hi[None, :, :])
    return np.sqrt((np.maximum(d, 0.0) ** 2).sum(axis=2))


def _points(solver):
    """(centres (n, 2), half sizes (n,), velocities (n, 2), body (n,)) of the contact points: SPH particles and
    mesh nodes (a node's half size 0)."""
    xs, hs, vs, bs = [], [], [], []
    if solver.p is not None:
        xs.append(solver.p.x.numpy())
        hs.append(solver.p.half_spacing.numpy().astype(np.float64))
        vs.append(solver.p.v.numpy().astype(np.float64))
        bs.append(solver.p.body.numpy())
    if solver.mesh is not None:
        xs.append(solver.mesh.x.numpy())
        hs.append(np.zeros(solver.mesh.n_nodes))
        vs.append(solver.mesh.v.numpy().astype(np.float64))
        bs.append(solver.mesh.node_body.numpy())
    return np.concatenate(xs), np.concatenate(hs), np.concatenate(vs), np.concatenate(bs)


def near_pairs(solver, dt: float, reach: float, extra: dict | None = None) -> tuple[list, set]:
    """(names, pairs): the bodies and the pairs of them that can meet within dt (frozensets of names); extra =
    {name: (centre, radius, velocity)}: a particle about to be inserted, a disk at one velocity.

    Each point (particle, node) can reach the box of its path x .. x + v dt grown by its half size and
    (SPEED_MARGIN - 1) |v| dt; a body's region is the box of its points' (a body at rest: its extent; a
    particle in flight: its path). Bodies whose regions come within reach meet. A body that one of them can
    hit is set moving by it: its region then grows by SPEED_MARGIN times the speed of the fastest point of
    those whose own box comes within reach of it, times dt, and the pairs are those of the regions so grown
    that come within reach."""
    x, h, v, b = _points(solver)
    names = list(solver.body_names)
    for name, (c, r, vel) in (extra or {}).items():
        names.append(name)
        x, h = np.vstack([x, c]), np.append(h, r)
        v, b = np.vstack([v, vel]), np.append(b, len(names) - 1)
    speed = np.linalg.norm(v, axis=1)
    g = (h + (SPEED_MARGIN - 1.0) * speed * dt)[:, None]
    p_lo, p_hi = np.minimum(x, x + v * dt) - g, np.maximum(x, x + v * dt) + g  # each point's reach
    nb = len(names)
    lo, hi = np.full((nb, 2), np.inf), np.full((nb, 2), -np.inf)
    np.minimum.at(lo, b, p_lo)
    np.maximum.at(hi, b, p_hi)
    first = _gap(lo, hi) <= reach
    s = np.zeros(nb)
    order = np.argsort(b, kind="stable")
    cut = np.searchsorted(b[order], np.arange(nb + 1))
    for i, j in zip(*np.nonzero(first)):  # the fastest point of j whose reach comes within reach of i's region
        if i != j:
            e = order[cut[j]:cut[j + 1]]
            near_i = np.all((p_lo[e] <= hi[i] + reach) & (p_hi[e] >= lo[i] - reach), axis=1)
            if near_i.any():
                s[i] = max(s[i], float(speed[e][near_i].max()))
    s *= SPEED_MARGIN * dt
    near = _gap(lo - s[:, None], hi + s[:, None]) <= reach
    return names, {frozenset((names[i], names[j])) for i, j in zip(*np.nonzero(np.triu(near, 1)))}


def _elements(solver):
    """(centres (n, 2), half sizes (n,), body (n,)) of every element: SPH particles and mesh cells (centroid,
    half the square root of the area)."""
    xs, hs, bs = [], [], []
    if solver.p is not None:
        xs.append(solver.p.x.numpy())
        hs.append(solver.p.half_spacing.numpy().astype(np.float64))
        bs.append(solver.p.body.numpy())
    if solver.mesh is not None:
        m = solver.mesh
        start, nodes = m.connectivity
        x = m.x.numpy()
        counts = np.diff(start)
        cell = np.repeat(np.arange(len(counts)), counts)
        c = np.column_stack([np.bincount(cell, x[nodes, i]) / counts for i in range(2)])
        xs.append(c)
        hs.append(0.5 * np.sqrt(np.abs(m.vol.numpy().astype(np.float64))))
        bs.append(m.cell_body.numpy())
    return np.concatenate(xs), np.concatenate(hs), np.concatenate(bs)


def insertion_height(solver, st, d: dict) -> float:
    """The stated rule: the centre y of a new particle is the highest point (element centre + half size) of
    any element within its lateral footprint |x - x_k| <= radius + spacing + its half size, plus the gap
    (default two spacings) and its radius (the highest point of all elements where none is under it)."""
    x, h, _ = _elements(solver)
    r = 0.5 * d["diameter"]
    top = x[:, 1] + h
    under = np.abs(x[:, 0] - d["x"]) <= r + st.spacing + h
    y_top = float(top[under].max() if under.any() else top.max())
    gap = 2.0 * st.spacing if st.gap is None else st.gap
    return y_top + gap + r


def grow(old, scene, prime: bool = True):
    """A Solver of ``scene`` (old's bodies and then new ones, in order) holding old's state for old's bodies
    and the initial state of the new ones; old must be at a stop (velocities synchronous). prime: the dt = 0
    step for a new particle (without new bodies, e.g. new contact pairs alone, the copy is a restart: bit for
    bit the run that goes on)."""
    from .solver import Solver

    new = Solver(scene, device=old.device, use_graph=old.use_graph)
    a_old, a = old.export_state(), new.export_state()
    n_old = old.p.n if old.p is not None else 0
    n_new = new.p.n if new.p is not None else 0
    shift = n_new - n_old  # contact points: the particles first, then the mesh nodes (contact.ContactSet)
    for k, v in a_old.items():
        if "/model/" in k or k == "totals" or k not in a:
            continue
        have = a[k]
        if k.startswith("particles/") and v.size == 0 and n_old > 0:
            continue  # an effect that starts with the new pair (the contact ledger of the first particle): zeros
        if k.startswith("particles/") and v.shape[:1] == (n_old,) and have.shape[:1] == (n_new,) \
                and v.shape[1:] == have.shape[1:]:
            have[:n_old] = v
        elif k.startswith("contact/") and len(v):
            rows = np.arange(len(v))
            rows = np.where(rows < n_old, rows, rows + shift)
            if k in ("contact/h_a", "contact/h_a2"):  # point indices
                v = np.where(v >= n_old, v + shift, v)
            have[rows] = v
        elif k == "clock":  # old's time and leapfrog step; the collapse threshold of the bodies now in
            dt_min = have[ks.DT_MIN]
            have[...] = v
            have[ks.DT_MIN] = dt_min
        elif v.shape == have.shape:
            have[...] = v
        else:
            raise ValueError(f"insertion: array {k!r} of shape {v.shape} cannot go into {have.shape}")
    new.import_state(a)
    if prime:
        new.step()  # at the stop: dt = 0, the new particle's priming step
    return new


# -------------------------------------------------------------------------------------------- the metrics

def _stamp(grid, x0, y0, c, pts, radius):
    """Marks the cells (rows along y from y0, columns along x from x0, side c) whose centres lie within radius
    of a point (vectorised over the points, a window of cells around each)."""
    nrow, ncol = grid.shape
    w = int(math.ceil(float(radius.max(initial=0.0)) / c)) + 1
    ci = np.floor((pts[:, 0] - x0) / c).astype(np.int64)
    cj = np.floor((pts[:, 1] - y0) / c).astype(np.int64)
    for di in range(-w, w + 1):
        for dj in range(-w, w + 1):
            i, j = ci + di, cj + dj
            ok = (i >= 0) & (i < ncol) & (j >= 0) & (j < nrow)
            dx = x0 + (i + 0.5) * c - pts[:, 0]
            dy = y0 + (j + 0.5) * c - pts[:, 1]
            ok &= dx * dx + dy * dy <= radius * radius
            grid[j[ok], i[ok]] = True


def deposit_metrics(pts, half, deposit, substrate, y0: float, x_range, cell: float) -> dict:
    """Thickness and porosity of a deposit on a grid of square cells (side ``cell``, adjusted so that a whole
    number of columns spans x_range), rows from y0 (the substrate's initial top) down to its lowest point now
    and up to the deposit's top.

    pts, half: centres and half sizes of every element (particles, mesh cells); deposit, substrate: which of
    them belong to the deposit and to the substrate (other elements, e.g. rebounding particles, cover cells but
    bound nothing). In each column (by its centre x_c, elements whose extent |x - x_c| <= half covers it): the
    substrate surface is the highest point (centre + half size) of a substrate element, y0 where none covers
    it; the deposit's top the highest point of a deposit element; its thickness top - surface (0 where no
    deposit is). A cell is covered when its centre lies within half a diagonal (sqrt(2) x half size) of an
    element's centre (a lattice then reads dense, one missing particle as a pore of its area); the envelope
    is the cells of each column between its surface and its top; porosity = uncovered envelope cells /
    envelope cells."""
    x0, x1 = x_range
    ncol = max(1, int(round((x1 - x0) / cell)))
    c = (x1 - x0) / ncol
    xc = x0 + (np.arange(ncol) + 0.5) * c

    def highest(mask):
        p, h = pts[mask], half[mask]
        out = np.full(ncol, -np.inf)
        for i in range(ncol):
            over = np.abs(p[:, 0] - xc[i]) <= h
            if over.any():
                out[i] = float((p[over, 1] + h[over]).max())
        return out

    top, surf = highest(deposit), highest(substrate)
    surf = np.where(np.isfinite(surf), surf, y0)
    has = np.isfinite(top) & (top > surf)
    thick = np.where(has, top - surf, 0.0)
    out = {"grid": {"cell": c, "columns": ncol, "x_range": list(x_range), "y0": y0},
           "thickness_mean": float(thick.mean()), "thickness_max": float(thick.max()),
           "coated_fraction": float(has.mean()), "thickness": thick.tolist()}
    if not has.any():
        return {**out, "porosity": 0.0, "envelope_cells": 0, "pore_cells": 0}
    y_lo = min(y0, float(surf[has].min()))
    y_lo = y0 - math.ceil((y0 - y_lo) / c) * c  # rows on the grid through y0
    nrow = int(math.ceil((float(top[has].max()) - y_lo) / c))
    out["grid"].update(y_min=y_lo, rows=nrow)
    covered = np.zeros((nrow, ncol), dtype=bool)
    _stamp(covered, x0, y_lo, c, pts, math.sqrt(2.0) * half)
    yc = y_lo + (np.arange(nrow) + 0.5) * c
    env = (yc[:, None] > surf[None, :]) & (yc[:, None] < top[None, :]) & has[None, :]
    pores = int((env & ~covered).sum())
    return {**out, "porosity": pores / int(env.sum()), "envelope_cells": int(env.sum()), "pore_cells": pores}


def deposited(pts, half, body, substrate: set, particles: list, touch: float = 1.5) -> set:
    """The particles (body indices) that touch the substrate bodies, directly or through other deposited
    particles: two bodies touch where two of their elements are closer than ``touch`` times the sum of their
    half sizes (bodies in contact are a spacing apart, disks of half a spacing touching)."""
    box = {}
    for b in set(substrate) | set(particles):
        e = body == b
        if e.any():
            box[b] = (pts[e].min(axis=0) - 2 * touch * half[e].max(), pts[e].max(axis=0) + 2 * touch * half[e].max())

    def touching(a, b):
        if a not in box or b not in box or np.any(box[a][1] < box[b][0]) or np.any(box[b][1] < box[a][0]):
            return False
        ea, eb = np.flatnonzero(body == a), np.flatnonzero(body == b)
        lo, hi = np.maximum(box[a][0], box[b][0]), np.minimum(box[a][1], box[b][1])
        ea = ea[np.all((pts[ea] >= lo) & (pts[ea] <= hi), axis=1)]
        eb = eb[np.all((pts[eb] >= lo) & (pts[eb] <= hi), axis=1)]
        if not len(ea) or not len(eb):
            return False
        d = np.linalg.norm(pts[ea][:, None] - pts[eb][None], axis=2)
        return bool((d < touch * (half[ea][:, None] + half[eb][None])).any())

    found, front = set(), set(substrate)
    while front:
        nxt = {p for p in particles if p not in found and any(touching(p, f) for f in front)}
        found |= nxt
        front = nxt
    return found


def stream_summary(scene, solver, st, arrivals: list, placed: list, tot0, e_in: float) -> dict:
    """summary.json "stream": the particles (their draws, insertion, bond, peak temperature), the deposit's
    thickness, porosity and bonded fraction, and the energy the particles brought in."""
    names = solver.body_names
    base = [k for k, n in enumerate(names) if n in {b.name for b in scene.bodies}]
    pidx = [names.index(b.name) for b in placed]
    pts, half, body = _elements(solver)
    dep = deposited(pts, half, body, set(base), pidx)
    bonded = set()
    if solver.contact is not None and getattr(solver.contact, "bond_on", False):
        b = solver.contact.bond.numpy()
        cb = solver.contact.body.numpy()
        bonded = {int(k) for k in np.unique(cb[b > 0])}
    tot = solver.body_totals()
    y0 = float(tot0[base, ks.TOT_YMAX].max())  # the substrate's top at t = 0
    cell = st.deposit_cell or 0.5 * st.spacing
    metrics = deposit_metrics(pts, half, np.isin(body, sorted(dep)), np.isin(body, base), y0, st.x_range, cell)
    has_t = solver.has_temperature()
    parts = []
    for k, (b, d) in enumerate(zip(placed, arrivals)):
        i = names.index(b.name)
        parts.append({"name": b.name, "time": d["time"], "diameter": d["diameter"], "speed": d["speed"],
                      "x": d["x"], "y": b.shape.center[1], "bonded": i in bonded, "deposited": i in dep,
                      "energy": float(tot0[i, ks.TOT_KE] + tot0[i, ks.TOT_IE]),
                      "peak_temperature": float(tot[i, ks.TOT_PEAK_T]) if has_t else st.temperature,
                      "max_plastic_strain": float(tot[i, ks.TOT_EPSMAX])})
    n = len(placed)
    return {"count": st.count, "inserted": n, "seed": st.seed,
            "bonded_fraction": len(bonded & set(pidx)) / n if n else 0.0,
            "deposited_fraction": len(dep) / n if n else 0.0,
            "inserted_energy": e_in,
            "energy_accounting": "energy_error's initial energy is each body's kinetic + internal energy at its "
                                 "insertion (t = 0 for the scene's bodies), summed (per particle: its 'energy'); "
                                 "with [output] dissipation the ledger's losses (summary 'dissipation') are counted",
            "deposit": metrics, "particles": parts}


# -------------------------------------------------------------------------------------------- the driver

def run_buildup(scene, out: Path, device: str | None = None, scene_dict: dict | None = None, probe=None,
                on_stop=None, durable: bool = True, all_pairs: bool = False) -> dict:
    """Run a scene with a [[stream]] into out (runner.run_scenes calls it): the stops of [output] and the
    arrival times, a history row at each history stop (the columns of every body, zeros before a particle is
    in), a frame at each frame stop from the first SPH body on (with the particles in then: the count grows),
    summary.json with "stream".
    Contact pairs: every PAIR_STEPS steps and at each stop the pairs that can meet before the next check
    (near_pairs) join those in contact (the Solver is rebuilt, a restart, when some are new; at a stop after
    its outputs); all_pairs: every pair from the start (tests).
    ``on_stop(solver, t)``: called at every stop before the particles due then are inserted (tests)."""
    from .output import FrameWriter, HistoryWriter, write_summary
    from .runner import history_columns, history_row, make_summary, stop_times
    from .solver import SimulationFault, Solver

    st = scene.streams[0]
    arrivals = draws(st)
    names_scene = stage_scene(scene, [particle_body(st, k, d, 0.0) for k, d in enumerate(arrivals)])
    nb_full = len(names_scene.bodies)
    n_base = len(scene.bodies)
    reach = contact_reach(names_scene)
    stops = {}
    for t, hist, frame in stop_times(scene.scene.end_time, scene.output.every, scene.output.history_every):
        stops[t] = (hist, frame)
    stops[0.0] = (True, scene.output.every > 0)  # the first row and frame, after the particles due at t = 0
    for d in arrivals:
        stops.setdefault(d["time"], (False, False))
    times = sorted(stops)
    out.mkdir(parents=True, exist_ok=True)
    history = HistoryWriter(out / "history.csv", history_columns(names_scene))
    frames = FrameWriter(out, scene.output.format, varying_particles=True) if scene.output.every > 0 else None
    pairs = None if all_pairs else {frozenset(c.bodies) for c in stage_scene(scene, [], set()).contacts}
    solver = Solver(stage_scene(scene, [], pairs), device=device)
    solver.prime()
    tot0 = np.zeros((nb_full, ks.N_TOTALS))
    tot0[:n_base] = solver.body_totals()
    placed, nxt = [], 0
    row_t, row_steps = 0.0, 0  # the last row's time and step count (a row's dt: the mean step since)
    status, error = "completed", None
    wall = 0.0
    missed, rebuilds = set(), 0

    def padded():
        t = np.zeros((nb_full, ks.N_TOTALS))
        cur = solver.body_totals()
        t[:len(cur)] = cur
        return t

    def horizon(t_to):
        """The time the next chunk of PAIR_STEPS steps can span (the step may grow: twice the present one), at
        most to t_to."""
        c = solver.clock.numpy()
        dt = c[ks.DT_HALF] if c[ks.DT_HALF] > 0 else solver.dt_estimate
        return min(2.0 * PAIR_STEPS * dt, max(t_to - c[ks.T_NOW], 0.0))

    def check_pairs(t_to):
        """Pairs within reach that are not in contact (none if the margin held), then the pairs that can meet
        within the next chunk join: the Solver of the same bodies with them (a restart, bit for bit)."""
        nonlocal solver, rebuilds
        missed.update(near_pairs(solver, 0.0, reach)[1] - pairs)
        new = near_pairs(solver, horizon(t_to), reach)[1] - pairs
        if new:
            pairs.update(new)
            solver = grow(solver, stage_scene(scene, placed, pairs), prime=False)
            rebuilds += 1

    try:
        for n_stop, t in enumerate(times):
            t_next = times[n_stop + 1] if n_stop + 1 < len(times) else t
            w0 = time.perf_counter()
            if t > 0 and pairs is None:
                solver.advance_to(t)
            elif t > 0:
                while not solver.advance_to(t, max_steps=PAIR_STEPS):
                    check_pairs(t)
            wall += time.perf_counter() - w0
            if on_stop is not None:
                on_stop(solver, t)
            inserted = False
            while nxt < st.count and arrivals[nxt]["time"] <= t:
                d = arrivals[nxt]
                b = particle_body(st, nxt, d, insertion_height(solver, st, d))
                placed.append(b)
                if pairs is not None:
                    c, r = np.asarray(b.shape.center), 0.5 * d["diameter"] + st.spacing
                    pairs |= near_pairs(solver, horizon(t_next), reach, {b.name: (c, r, b.velocity)})[1]
                w0 = time.perf_counter()
                solver = grow(solver, stage_scene(scene, placed, pairs))
                wall += time.perf_counter() - w0
                tot0[n_base + nxt] = solver.body_totals()[n_base + nxt]
                nxt += 1
                inserted = True
            hist, frame = stops[t]
            if hist:
                steps = solver.steps()
                history.append(history_row(names_scene, solver, padded(), t,
                                           (t - row_t) / max(1, steps - row_steps)))
                row_t, row_steps = t, steps
            if frame and frames is not None and solver.p is not None:  # from the first SPH body on
                fields = [f for f in scene.output.fields if f != "temperature" or solver.has_temperature()]
                frames.write(t, {"points": solver.p.x.numpy(), "data": solver.fields(fields)} if solver.p else None,
                             solver.mesh_frame(fields))
            if pairs is not None and not inserted and t_next > t:  # after the outputs (a rebuilt Solver's
                w0 = time.perf_counter()                            # scratch, e.g. its effective masses, is not
                check_pairs(t_next)                                 # computed until its next step)
                wall += time.perf_counter() - w0
    except SimulationFault as e:
        status, error = "failed", str(e)
    finally:
        history.close()
        if frames is not None:
            frames.close()
    cur = stage_scene(scene, placed, pairs)
    nb = len(cur.bodies)
    tot = solver.body_totals()
    e_in = float((tot0[n_base:nb, ks.TOT_KE] + tot0[n_base:nb, ks.TOT_IE]).sum())
    summary = make_summary(cur, solver, tot0[:nb], tot, wall, status, error, scene_dict)
    summary["stream"] = stream_summary(scene, solver, st, arrivals[:len(placed)], placed, tot0[:nb], e_in)
    n_pairs = len(solver.contact.pairs) if solver.contact is not None else 0
    summary["stream"]["pairs"] = {"in_contact": n_pairs, "all": nb * (nb - 1) // 2, "rebuilds": rebuilds,
                                  "missed": len(missed), "all_pairs": all_pairs}
    write_summary(out / "summary.json", summary, durable)
    if probe is not None:
        probe(solver, "end")
    return summary
