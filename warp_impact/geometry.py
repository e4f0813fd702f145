"""Bodies -> particles: lattices filling a shape (numpy, host side, once).

A particle stands for the square of side `spacing` around it (area A, the
particle's area in the x-y plane). Rectangles are filled exactly: the
spacing along each side is adjusted to size / round(size / spacing), so the
body's extents equal the shape's. Disks and polygons keep the square lattice
and take the lattice points inside. In axisymmetry the particle volume is
the ring 2 pi r A; only points at r > 0 are kept (a disk centred on the axis
becomes a sphere).
"""

from __future__ import annotations

from dataclasses import dataclass
import numpy as np


@dataclass
class ParticleSet:
    x: np.ndarray  # (N, 2) float64 positions (m)
    area: np.ndarray  # (N,) area in the x-y plane (m^2)
    spacing: np.ndarray  # (N,) lattice spacing (m): sqrt(area) for lattices


def _lattice(xmin, xmax, ymin, ymax, s):
    # a size that is a whole number of spacings up to round-off counts as whole: one more row would put
    # the (recentred) disk lattice's outer rows on the boundary and, in axisymmetry, a row on the axis
    nx = max(1, int(np.ceil((xmax - xmin) / s - 1e-9)))
    ny = max(1, int(np.ceil((ymax - ymin) / s - 1e-9)))
    gx = xmin + (np.arange(nx) + 0.5) * s
    gy = ymin + (np.arange(ny) + 0.5) * s
    X, Y = np.meshgrid(gx, gy, indexing="xy")
    return np.column_stack([X.ravel(), Y.ravel()])


def points_in_polygon(p: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """Even-odd rule, vectorised over points."""
    inside = np.zeros(len(p), dtype=bool)
    x, y = p[:, 0], p[:, 1]
    n = len(verts)
    for k in range(n):
        (x1, y1), (x2, y2) = verts[k], verts[(k + 1) % n]
        crosses = (y1 > y) != (y2 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (x < xc)
    return inside


def _from_mesh(path: str):
    import meshio

    m = meshio.read(path)
    pts = np.asarray(m.points, dtype=np.float64)[:, :2]
    cents, areas = [], []
    for block in m.cells:
        if block.dim != 2:
            continue
        poly = pts[block.data]  # (C, k, 2)
        xs, ys = poly[..., 0], poly[..., 1]
        xs1, ys1 = np.roll(xs, -1, axis=1), np.roll(ys, -1, axis=1)
        cross = xs * ys1 - xs1 * ys
        a = 0.5 * cross.sum(axis=1)
        cx = ((xs + xs1) * cross).sum(axis=1) / (6 * a)
        cy = ((ys + ys1) * cross).sum(axis=1) / (6 * a)
        cents.append(np.column_stack([cx, cy]))
        areas.append(np.abs(a))
    if not cents:
        raise ValueError(f"{path}: no 2D cells")
    return np.concatenate(cents), np.concatenate(areas)


def particles_for_shape(shape, spacing: float, axisymmetric: bool) -> ParticleSet:
    """Particle positions and areas filling `shape` (a scene Shape)."""
    s = float(spacing)
    if shape.type == "rectangle":
        (ox, oy), (lx, ly) = shape.origin, shape.size
        nx, ny = max(1, round(lx / s)), max(1, round(ly / s))
        dx, dy = lx / nx, ly / ny
        X, Y = np.meshgrid(ox + (np.arange(nx) + 0.5) * dx, oy + (np.arange(ny) + 0.5) * dy, indexing="xy")
        x = np.column_stack([X.ravel(), Y.ravel()])
        area = np.full(len(x), dx * dy)
    elif shape.type == "disk":
        (cx, cy), r = shape.center, shape.radius
        x = _lattice(cx - r, cx + r, cy - r, cy + r, s)
        # centre the lattice on the disk centre so that it is symmetric about it
        x += np.array([cx, cy]) - 0.5 * (x.min(axis=0) + x.max(axis=0))
        x = x[np.sum((x - [cx, cy]) ** 2, axis=1) <= r * r]
        area = np.full(len(x), s * s)
    elif shape.type == "polygon":
        v = np.asarray(shape.vertices, dtype=np.float64)
        lo, hi = v.min(axis=0), v.max(axis=0)
        x = _lattice(lo[0], hi[0], lo[1], hi[1], s)
        x = x[points_in_polygon(x, v)]
        area = np.full(len(x), s * s)
    elif shape.type == "mesh":
        x, area = _from_mesh(str(shape.file))
    else:
        raise ValueError(f"unknown shape type {shape.type!r}")
    if axisymmetric:
        keep = x[:, 1] > 1e-9 * s  # a point on the axis up to round-off is on it: no ring
        x, area = x[keep], area[keep]
    return ParticleSet(x=x, area=area, spacing=np.sqrt(area))


def _centred(n: int, s: float) -> np.ndarray:
    """n lattice offsets of spacing s centred on 0 (an even n: none on the centre, so that a symmetry plane
    through it holds no particle)."""
    return (np.arange(n) - 0.5 * (n - 1)) * s


def _frame(axis) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing a unit axis to a right-handed frame: e1 from the coordinate axis least along
    it (a coordinate axis gets coordinate axes: a quarter model's planes through it are lattice planes)."""
    a = np.asarray(axis, dtype=np.float64)
    e = np.eye(3)[int(np.argmin(np.abs(a)))]
    e1 = e - a * (e @ a)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(a, e1)


def points_in_solid(shape, pts: np.ndarray) -> np.ndarray:
    """Points (n x 3) inside or on a box, sphere or cylinder (the regions of a 3D scene)."""
    if shape.type == "box":
        lo = np.asarray(shape.origin, dtype=np.float64)
        return np.all((pts >= lo) & (pts <= lo + np.asarray(shape.size, dtype=np.float64)), axis=1)
    if shape.type == "sphere":
        return np.sum((pts - np.asarray(shape.center)) ** 2, axis=1) <= shape.radius * shape.radius
    if shape.type == "cylinder":
        a = np.asarray(shape.axis, dtype=np.float64)
        d = pts - np.asarray(shape.base, dtype=np.float64)
        t = d @ a
        radial = d - np.outer(t, a)
        return (t >= 0.0) & (t <= shape.length) & (np.sum(radial * radial, axis=1) <= shape.radius * shape.radius)
    raise ValueError(f"shape type {shape.type!r} is not a 3D shape")


# The corner numbering of meshio's (VTK's) cells split into tetrahedra: a hexahedron into six around its 0-6
# diagonal, a wedge into three, a pyramid into two. Higher-order cells use their corner nodes.
_TETS = {
    "tetra": ((0, 1, 2, 3),),
    "hexahedron": ((0, 1, 2, 6), (0, 2, 3, 6), (0, 3, 7, 6), (0, 7, 4, 6), (0, 4, 5, 6), (0, 5, 1, 6)),
    "wedge": ((0, 1, 2, 3), (1, 2, 3, 4), (2, 3, 4, 5)),
    "pyramid": ((0, 1, 2, 4), (0, 2, 3, 4)),
}
_CORNERS = {"tetra10": "tetra", "hexahedron20": "hexahedron", "hexahedron27": "hexahedron", "wedge15": "wedge",
            "pyramid13": "pyramid"}


def volume_mesh_tets(path: str) -> np.ndarray:
    """The 3D cells of a mesh file (meshio) as tetrahedra, (T, 4, 3) float64. ValueError naming what is wrong: no
    3D cells, a cell type not listed in _TETS, a cell of zero volume."""
    import meshio

    m = meshio.read(path)
    pts = np.asarray(m.points, dtype=np.float64)
    if pts.shape[1] < 3:
        raise ValueError("points with 3 coordinates (the file's are 2D)")
    tets, other = [], set()
    for block in m.cells:
        kind = _CORNERS.get(block.type, block.type)
        if kind not in _TETS:
            if block.dim == 3:
                other.add(block.type)
            continue
        corners = block.data[:, :max(max(t) for t in _TETS[kind]) + 1]
        for t in _TETS[kind]:
            tets.append(pts[corners[:, list(t)]])
    if other:
        raise ValueError(f"3D cells of the types {', '.join(sorted(_TETS))} (found {', '.join(sorted(other))})")
    if not tets:
        raise ValueError(f"3D cells ({', '.join(sorted(_TETS))}); the file has none")
    tets = np.concatenate(tets)
    vol = np.abs(tet_volumes(tets))
    bad = np.flatnonzero(vol <= 1e-12 * np.max(vol))
    if len(bad):
        raise ValueError(f"cells of positive volume ({len(bad)} tetrahedra of the split have none, the first with "
                         f"corners {tets[bad[0]].tolist()})")
    return tets


def tet_volumes(tets: np.ndarray) -> np.ndarray:
    """Signed volumes of tetrahedra (T, 4, 3)."""
    e = tets[:, 1:] - tets[:, :1]
    return np.linalg.det(e) / 6.0


def _lattice_in_tets(tets: np.ndarray, s: float) -> np.ndarray:
    """The points of a cubic lattice of spacing s (anchored half a spacing inside the mesh's bounding box) that
    lie in the union of the tetrahedra. A point on a face shared by two cells is kept once (the grid's boolean
    mask); a point on the outer surface up to round-off counts as inside."""
    lo, hi = tets.reshape(-1, 3).min(axis=0), tets.reshape(-1, 3).max(axis=0)
    n = np.maximum(1, np.floor((hi - lo) / s + 1e-9).astype(int))
    origin = lo + 0.5 * ((hi - lo) - (n - 1) * s)  # the lattice centred in the box
    inside = np.zeros(tuple(n), dtype=bool)
    e = tets[:, 1:] - tets[:, :1]  # (T, 3, 3): rows are edges from corner 0
    inv = np.linalg.inv(np.transpose(e, (0, 2, 1)))  # barycentric (l1, l2, l3) = inv @ (p - x0)
    tol = 1e-9
    i0 = np.clip(np.ceil((tets.min(axis=1) - origin) / s - tol).astype(int), 0, n - 1)
    i1 = np.clip(np.floor((tets.max(axis=1) - origin) / s + tol).astype(int), 0, n - 1)
    for t in range(len(tets)):  # one cell's bounding box of lattice points at a time
        a, b = i0[t], i1[t]
        if np.any(b < a):
            continue
        g = np.stack(np.meshgrid(*[np.arange(a[k], b[k] + 1) for k in range(3)], indexing="ij"), axis=-1).reshape(-1, 3)
        lam = (origin + g * s - tets[t, 0]) @ inv[t].T
        ok = (lam >= -tol).all(axis=1) & (lam.sum(axis=1) <= 1 + tol)
        inside[tuple(g[ok].T)] = True
    return origin + np.argwhere(inside) * s


def particles_for_solid(shape, spacing: float, planes=()) -> ParticleSet:
    """Particles of a 3D shape (geometry = "3d") on a cubic lattice; ParticleSet.area holds each particle's
    volume. A volume mesh file is filled with the lattice points inside its cells (_lattice_in_tets). A box is filled exactly (the spacing along each side adjusted, as a rectangle); a sphere and a
    cylinder's cross-section keep the cubic lattice centred on the centre / axis with an even count across
    (no particle on a plane of symmetry through it), and the cylinder's length is filled exactly. planes:
    (point, unit normal) of the symmetry planes, which cut the shape: the particles on each normal's side are
    kept (a quarter cylinder from a cylinder and two planes through its axis)."""
    s = float(spacing)
    if shape.type == "box":
        o, size = np.asarray(shape.origin, dtype=np.float64), np.asarray(shape.size, dtype=np.float64)
        ns = np.maximum(1, np.round(size / s)).astype(int)
        d = size / ns
        axes = [o[k] + (np.arange(ns[k]) + 0.5) * d[k] for k in range(3)]
        X, Y, Z = np.meshgrid(*axes, indexing="ij")
        x = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
        vol = np.full(len(x), float(np.prod(d)))
    elif shape.type == "sphere":
        r = shape.radius
        g = _centred(2 * int(np.ceil(r / s)), s)
        X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
        q = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
        x = q[np.sum(q * q, axis=1) <= r * r] + np.asarray(shape.center, dtype=np.float64)
        vol = np.full(len(x), s ** 3)
    elif shape.type == "cylinder":
        r, length = shape.radius, shape.length
        nl = max(1, round(length / s))
        dl = length / nl
        g = _centred(2 * int(np.ceil(r / s)), s)
        U, V, W = np.meshgrid(g, g, (np.arange(nl) + 0.5) * dl, indexing="ij")
        keep = (U * U + V * V <= r * r).ravel()
        a = np.asarray(shape.axis, dtype=np.float64)
        e1, e2 = _frame(a)
        x = (np.asarray(shape.base, dtype=np.float64) + np.outer(U.ravel()[keep], e1) + np.outer(V.ravel()[keep], e2)
             + np.outer(W.ravel()[keep], a))
        vol = np.full(len(x), s * s * dl)
    elif shape.type == "mesh":  # a volume mesh as a lattice (scene.py has checked the file: volume_mesh_tets)
        x = _lattice_in_tets(volume_mesh_tets(str(shape.file)), s)
        vol = np.full(len(x), s ** 3)
    else:
        raise ValueError(f"shape type {shape.type!r} is not a 3D shape")
    for point, normal in planes:  # a particle on a plane (up to round-off) would sit on its own image: dropped
        keep = (x - np.asarray(point)) @ np.asarray(normal) > 1e-9 * s
        x, vol = x[keep], vol[keep]
    return ParticleSet(x=x, area=vol, spacing=np.cbrt(vol))


def volumes(ps: ParticleSet, axisymmetric: bool) -> np.ndarray:
    """Particle volume: A per unit depth in plane strain, 2 pi r A in axisymmetry."""
    return 2.0 * np.pi * ps.x[:, 1] * ps.area if axisymmetric else ps.area.copy()
