"""Coating-impact metrics of one run: a particle on a rigid wall or on a substrate body, in 2D and 3D.

Computed on the host from two :class:`Snapshot` s (after the t = 0 priming step
and at the end) and the run's summary (docs/sweeps.md: metrics).

The impact normal ``n`` points from the target into the particle's side:
``[metrics] normal`` when given, else the wall's normal with a rigid wall (and no
substrate), else the direction of the substrate's initial velocity relative to the
particle's. Widths are measured across ``n``: in plane strain along t = perp(n); in
axisymmetry ``n`` must be axial (the particle is a solid of revolution about x) and a
width is twice the largest radius; in 3D along t, in the plane of incidence (spanned by
n and the particle's initial velocity relative to the target), and along b = n x t,
across it (:func:`directions`).

Points (for extents) are particles, padded by their half spacing, and mesh nodes;
hot elements (for temperatures) are particles and mesh cells (at their centroids).
With symmetry lines / planes the figures are the full body's: extents are taken over
the points and their mirror images, velocities are the full body's (the mirror
images' mean); distances to the other body, which decide contact and the interface
layer, and mass-weighted temperature percentiles need no images (an image is never
nearer than its original to points on the model's side; each image has its
original's temperature and mass).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

METRIC_NAMES = ("peak_temperature_particle", "peak_temperature_substrate", "peak_temperature_interface",
                "temperature_p99_particle", "flattening_ratio", "flattening_ratio_across", "crater_depth",
                "rebound_velocity", "jet_length", "jet_length_across", "energy_error", "wall_time_s")

WALL_CONTACT = 1e-6  # gap / spacing under which a point touches a rigid wall (round-off: the wall sets it to 0)
SUBSTRATE_CONTACT = 0.25  # gap / spacing under which a particle point touches the substrate
PERCENTILE = 0.99  # temperature_p99_particle: the mass fraction below it
NORMAL_IMPACT = 1e-9  # |tangential| / |relative velocity| under which an impact is normal (round-off of a unit vector)
NEAREST_BYTES = 64e6  # _nearest's work arrays at most this big (a 3D substrate has 1e5 points and more)


@dataclass
class Snapshot:
    """Host copies of what the metrics need, at one instant (d = 2, or 3 in 3D)."""
    x: np.ndarray          # (n, d) m: particles and mesh nodes
    pad: np.ndarray        # (n,) m: half spacing of particles, 0 for nodes
    body: np.ndarray       # (n,) body index of each point
    hot_x: np.ndarray      # (m, d) m: particles and cell centroids
    hot_t: np.ndarray      # (m,) K: peak temperature over the run so far (the current one, or T0, if not tracked)
    hot_body: np.ndarray   # (m,)
    mass: np.ndarray       # (bodies,) kg (of the model: a half / quarter model's part)
    momentum: np.ndarray   # (bodies, d) kg m/s (axisymmetric: of the rings; of the model's part)
    hot_m: np.ndarray | None = None  # (m,) kg: each hot element's mass (rings in axisymmetry); None: all equal


def snapshot(solver) -> Snapshot:
    """One host read-back of positions, peak temperatures, element masses and body totals."""
    from .kernels import sph as ks

    p, m = solver.p, solver.mesh
    t0 = solver.body_t0.numpy()
    xs, pads, bodies, hx, ht, hb, hm = [], [], [], [], [], [], []

    def temps(peak, temp, body):
        if peak.shape[0]:
            return peak.numpy().astype(np.float64)
        if temp.shape[0]:
            return temp.numpy().astype(np.float64)
        return t0[body]

    if p:
        x, b = p.x.numpy().astype(np.float64), p.body.numpy()
        xs.append(x), pads.append(p.half_spacing.numpy().astype(np.float64)), bodies.append(b)
        hx.append(x), ht.append(temps(p.peak_t, p.temp, b)), hb.append(b), hm.append(p.mass.numpy().astype(np.float64))
    if m:
        x, nb, cb = m.x.numpy().astype(np.float64), m.node_body.numpy(), m.cell_body.numpy()
        xs.append(x), pads.append(np.zeros(len(x))), bodies.append(nb)
        hx.append(m.topology.vertex_means(x)), ht.append(temps(m.peak_t, m.temp, cb)), hb.append(cb)
        hm.append(m.cell_mass.numpy().astype(np.float64))
    tot = solver.body_totals()
    dim = xs[0].shape[1]
    return Snapshot(np.concatenate(xs), np.concatenate(pads), np.concatenate(bodies), np.concatenate(hx),
                    np.concatenate(ht), np.concatenate(hb), tot[:, ks.TOT_MASS].copy(),
                    tot[:, list(ks.TOT_P[:dim])].copy(), np.concatenate(hm))


def _wall(scene):
    return next(b for b in scene.boundaries if b.type == "rigid_wall")


def relative_velocity(scene, particle: str, substrate: str | None) -> np.ndarray:
    """The particle's initial velocity relative to the target's (m/s; the scene's)."""
    v = np.asarray(scene.body(particle).velocity, dtype=np.float64)
    return v - np.asarray(scene.body(substrate).velocity, dtype=np.float64) if substrate is not None else v


def impact_normal(scene, particle: str, substrate: str | None, normal=None) -> np.ndarray:
    """Unit normal from the target into the particle's side (see the module docstring); ``normal``: the
    target's outward normal as given ([metrics] normal)."""
    if normal is not None:
        n = np.asarray(normal, dtype=np.float64)
        if len(n) != len(scene.body(particle).velocity) or not np.linalg.norm(n) > 0:
            raise ValueError(f"normal {list(normal)}: expected a nonzero vector of the scene's dimension")
        n = n / np.linalg.norm(n)
    elif substrate is None:
        walls = [b for b in scene.boundaries if b.type == "rigid_wall"]
        if not walls:
            raise ValueError("no substrate body and no rigid_wall: nothing to impact")
        n = np.array(walls[0].normal, dtype=np.float64)
    else:
        rel = relative_velocity(scene, particle, substrate)
        if not np.any(rel):
            raise ValueError(f"bodies {particle!r} and {substrate!r} start at the same velocity: no impact direction")
        n = -rel / np.linalg.norm(rel)
    if scene.scene.geometry == "axisymmetric" and abs(n[1]) > 1e-12:
        raise ValueError(f"axisymmetric impacts must be along the axis (x); the impact normal is {n.tolist()}")
    return n


def directions(scene, particle: str, substrate: str | None, n: np.ndarray) -> tuple:
    """(t, b): the unit directions across n in which widths are measured. Plane strain: t = perp(n), b None.
    3D: t along the particle's initial tangential velocity relative to the target (the plane of incidence is
    spanned by n and t), b = n x t across it; for a normal impact (no tangential velocity) t is the
    coordinate axis least aligned with n (the first of them: y for n = x), made orthogonal to n.
    Axisymmetry: (None, None) (a width is 2 max r)."""
    if scene.scene.geometry == "axisymmetric":
        return None, None
    if len(n) == 2:
        return np.array([-n[1], n[0]]), None
    rel = relative_velocity(scene, particle, substrate)
    t = rel - np.dot(rel, n) * n
    if not np.linalg.norm(t) > NORMAL_IMPACT * np.linalg.norm(rel):
        t = np.eye(3)[int(np.argmin(np.abs(n)))]
        t = t - np.dot(t, n) * n
    t = t / np.linalg.norm(t)
    return t, np.cross(n, t)


def symmetry_planes(scene) -> list:
    """(point, unit normal) of the scene's symmetry lines / planes."""
    return [(np.asarray(b.point, dtype=np.float64), np.asarray(b.normal, dtype=np.float64))
            for b in scene.boundaries if b.type == "symmetry"]


def images(x: np.ndarray, planes: list, vectors: bool = False) -> np.ndarray:
    """x (rows) and its mirror images across every subset of the planes (2^k copies, x first): positions, or
    with ``vectors`` directions (reflected through the origin). The 3D planes are orthogonal, so the order of
    the reflections does not matter."""
    out = np.asarray(x, dtype=np.float64)
    for q, nrm in planes:
        d = (out - (0.0 if vectors else q)) @ nrm
        out = np.concatenate([out, out - 2.0 * d[..., None] * nrm])
    return out


def full_velocity(snap: Snapshot, k: int, planes: list) -> np.ndarray:
    """The centre-of-mass velocity of body k's full body (the mean of its model's velocity's mirror images)."""
    return images((snap.momentum[k] / snap.mass[k])[None, :], planes, vectors=True).mean(axis=0)


def width(x: np.ndarray, pad: np.ndarray, u, axisymmetric: bool = False, planes: list = ()) -> float:
    """Extent of the points along the unit direction u (m), with their mirror images across ``planes``: max(x.u
    + pad) - min(x.u - pad); in axisymmetry 2 max(r + pad)."""
    if len(x) == 0:
        return math.nan
    if axisymmetric:
        return float(2.0 * np.max(x[:, 1] + pad))
    s, pad = images(x, planes) @ u, np.tile(pad, 2 ** len(planes))
    return float(np.max(s + pad) - np.min(s - pad))


def widths(scene, x, pad, t, b, planes) -> tuple:
    """(in the plane of incidence, across it): see directions; across is NaN in plane strain and the same
    width in axisymmetry (a solid of revolution)."""
    if scene.scene.geometry == "axisymmetric":
        w = width(x, pad, None, True)
        return w, w
    return width(x, pad, t, planes=planes), (width(x, pad, b, planes=planes) if b is not None else math.nan)


def mass_percentile(t: np.ndarray, m: np.ndarray | None, p: float = PERCENTILE) -> float:
    """The temperature below which a mass fraction p lies: the mass-weighted distribution's cumulative
    function F, known at the distinct values (F(t_i): the mass fraction at or below t_i), interpolated linearly
    between them (t_1 below F(t_1)). Equal values merge, so a model and its mirror images give the same
    figure. NaN for no elements."""
    if len(t) == 0:
        return math.nan
    m = np.ones(len(t)) if m is None else np.asarray(m, dtype=np.float64)
    vals, inv = np.unique(t, return_inverse=True)
    cum = np.cumsum(np.bincount(inv.ravel(), weights=m, minlength=len(vals)))
    return float(np.interp(p, cum / cum[-1], vals))


def _nearest(a: np.ndarray, b: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """Distance from each point of a to the nearest point of b (brute force in chunks of work arrays at most
    NEAREST_BYTES; host, once per run)."""
    if len(b) == 0:
        return np.full(len(a), np.inf)
    chunk = max(1, min(chunk, int(NEAREST_BYTES // (8 * b.size))))
    out = np.empty(len(a))
    for i in range(0, len(a), chunk):
        d = a[i:i + chunk, None, :] - b[None, :, :]
        out[i:i + chunk] = np.sqrt(np.min(np.einsum("ijk,ijk->ij", d, d), axis=1))
    return out


def body_spacing(scene, snap: Snapshot, name: str) -> float:
    """A body's spacing: the scene's, else twice its median half spacing (a mesh file's body)."""
    k = [b.name for b in scene.bodies].index(name)
    return scene.body(name).spacing or 2.0 * float(np.median(snap.pad[snap.body == k]))


def interface_reach(sp: float, ss: float) -> float:
    """Centre distance of touching neighbours of spacings sp and ss, plus a margin of half the larger (m):
    elements of two bodies closer than this are in the interface layer."""
    return 0.5 * (sp + ss) + 0.5 * max(sp, ss)


def touching(scene, snap: Snapshot, particle: str, substrate: str | None, n: np.ndarray, sp: float) -> np.ndarray:
    """Which of the particle's points touch the target in snap: on the wall plane (the wall puts contact points
    on it exactly), or a gap under SUBSTRATE_CONTACT spacings to the substrate's points."""
    names = [b.name for b in scene.bodies]
    pe = snap.body == names.index(particle)
    x, pad = snap.x[pe], snap.pad[pe]
    if substrate is None:
        w0 = float(np.dot(_wall(scene).point, n))
        return x @ n - pad - w0 <= WALL_CONTACT * sp
    se = snap.body == names.index(substrate)
    return _nearest(x, snap.x[se]) - pad - snap.pad[se].max(initial=0.0) <= SUBSTRATE_CONTACT * sp


def jet_lengths(scene, start: Snapshot, snap: Snapshot, particle: str, substrate: str | None = None,
                normal=None) -> tuple:
    """How far the particle's contact patch reaches past its initial width, per side, in snap (m): (width of
    the points touching the target - initial width) / 2, at least 0, in the plane of incidence and across it
    (widths); NaN when nothing touches."""
    ip = [b.name for b in scene.bodies].index(particle)
    n = impact_normal(scene, particle, substrate, normal)
    t, b = directions(scene, particle, substrate, n)
    planes = symmetry_planes(scene)
    contact = touching(scene, snap, particle, substrate, n, body_spacing(scene, start, particle))
    if not contact.any():
        return math.nan, math.nan
    pe, p0 = snap.body == ip, start.body == ip
    w0 = widths(scene, start.x[p0], start.pad[p0], t, b, planes)
    w = widths(scene, snap.x[pe][contact], snap.pad[pe][contact], t, b, planes)
    return tuple(max(0.0, 0.5 * (a - a0)) if a == a else math.nan for a, a0 in zip(w, w0))


def jet_length(scene, start: Snapshot, snap: Snapshot, particle: str, substrate: str | None = None,
               normal=None) -> float:
    """jet_lengths in the plane of incidence (the only one in plane strain)."""
    return jet_lengths(scene, start, snap, particle, substrate, normal)[0]


def coating_metrics(scene, start: Snapshot, end: Snapshot, summary: dict, particle: str,
                    substrate: str | None = None, normal=None) -> dict:
    """The sweep row's metrics (docs/sweeps.md: metrics); NaN where a metric does not apply."""
    names = [b.name for b in scene.bodies]
    ip = names.index(particle)
    js = names.index(substrate) if substrate is not None else None
    n = impact_normal(scene, particle, substrate, normal)
    t, b = directions(scene, particle, substrate, n)
    planes = symmetry_planes(scene)
    sp = body_spacing(scene, start, particle)
    pe = end.body == ip
    x, pad = end.x[pe], end.pad[pe]
    h = images(x, planes) @ n - np.tile(pad, 2 ** len(planes))  # each point's lower side along n

    # interface layer: elements within about a spacing of the target
    hot_p = end.hot_body == ip
    if js is None:
        w0 = float(np.dot(_wall(scene).point, n))
        hot_layer = hot_p & (end.hot_x @ n - w0 <= 1.0 * sp)
    else:
        hot_s = end.hot_body == js
        reach = interface_reach(sp, body_spacing(scene, start, substrate))
        hot_layer = np.zeros(len(end.hot_t), dtype=bool)
        hot_layer[hot_p] = _nearest(end.hot_x[hot_p], end.hot_x[hot_s]) <= reach
        hot_layer[hot_s] = _nearest(end.hot_x[hot_s], end.hot_x[hot_p]) <= reach

    p0 = start.body == ip
    w_start = widths(scene, start.x[p0], start.pad[p0], t, b, planes)
    w_end = widths(scene, x, pad, t, b, planes)
    jet = jet_lengths(scene, start, end, particle, substrate, normal)
    v_p = full_velocity(end, ip, planes)
    v_s = full_velocity(end, js, planes) if js is not None else np.zeros(len(n))
    if js is not None:
        st = start.body == js
        surface0 = float(np.max(images(start.x[st], planes) @ n + np.tile(start.pad[st], 2 ** len(planes))))
        crater = max(0.0, surface0 - float(np.min(h)))
    else:
        crater = math.nan  # a rigid wall does not crater
    bodies = summary["bodies"]
    return {
        "peak_temperature_particle": float(bodies[particle]["peak_temperature"]),
        "peak_temperature_substrate": float(bodies[substrate]["peak_temperature"]) if js is not None else math.nan,
        "peak_temperature_interface": float(end.hot_t[hot_layer].max()) if hot_layer.any() else math.nan,
        "temperature_p99_particle": mass_percentile(end.hot_t[hot_p], None if end.hot_m is None
                                                    else end.hot_m[hot_p]),
        "flattening_ratio": w_end[0] / w_start[0],
        "flattening_ratio_across": w_end[1] / w_start[1],
        "crater_depth": crater,
        "rebound_velocity": float(np.dot(v_p - v_s, n)),
        "jet_length": jet[0],
        "jet_length_across": jet[1],
        "energy_error": float(summary["energy_error"]),
        "wall_time_s": float(summary["wall_time_s"]),
    }
