"""Neighbour search (2D; geometry = "3d": HashGridList(dim=3)): wp.HashGrid (used by the solver) and a hashed cell list built by sorting.

Both give identical lists (tools/bench_neighbors.py checks it). Measured
there, the HashGrid with dims ~ sqrt(N) / 2.6 is the faster of the two:
on an NVIDIA H200, 1.78 ms vs 2.20 ms for 4e6 particles and 0.49 vs 0.57 ms
for 1e6 (equal at 1e4); on this 2-core CPU 53 vs 72 ms at 1e5. The cell
list hashes each cell and must de-duplicate stencil cells that share a
bucket (36 extra hashes per particle); the HashGrid's dense dims x dims
table needs no such check. The solver therefore uses HashGridList, except in
scenes with a contact stage, which builds a wp.HashGrid of its own in the same
captured step: Warp keeps one static host copy of the HashGrid descriptor for
all grids and a CUDA graph re-reads it at each replay, so two HashGrids in one
graph corrupt each other on the GPU (warp_impact/solver.py); there the cell
list is used.

Cell list: each particle gets the key hash(floor(x / cell)) & mask; keys
are radix-sorted with the particle indices, and each key's range
[start, end) in the sorted order is found by comparing sorted neighbours.

Neighbour lists are stored neighbour-major, nbr[k, i], so that on a GPU
consecutive threads read consecutive addresses. The particle itself is not
in its own list; kernels add the self term explicitly. Candidates are
bucketed in float32 (HashGrid) but accepted by the float64 distance.

Batches (warp_impact/batch.py): one grouped wp.HashGrid for all scenes, the
group being the scene, so a query visits only its own scene's points (no
cross-scene candidates, however the scenes overlap in space). Each scene
keeps the cells of its own run: a point's cell is floor(x / w_s) with w_s
the cell its scene would use alone, computed in float32 exactly as the
HashGrid does, and the point enters the grid at the centre of that cell in
unit cells. Cells are visited in the same order and points within a cell by
index, so every particle gets the neighbours of its one-scene run in the
same order (the sums, and so the run, are reproduced bit for bit).
"""

import math
from typing import Any

import warp as wp

from ..stages.base import launch  # the grids' arrays by name (their own attributes), the lists' as given

MODULE = "warp_impact_neighbors"
wp.set_module_options({"enable_backward": False}, module=MODULE)


@wp.func(module=MODULE)
def cell_hash(cx: int, cy: int, mask: int) -> int:
    h = wp.uint32(cx) * wp.uint32(73856093) ^ wp.uint32(cy) * wp.uint32(19349663)
    return int(h & wp.uint32(mask))


@wp.func(module=MODULE)
def cell_of(x: wp.float64, inv_cell: wp.float64) -> int:
    return int(wp.floor(x * inv_cell))


@wp.func(module=MODULE)
def offer(
    i: int, j: int, p: Any, r2: wp.float64, bi: int, x: wp.array(dtype=Any), body: wp.array(dtype=int),
    nbr: wp.array2d(dtype=int), n: int,
) -> int:
    """Appends candidate j to i's list if it is a neighbour; returns the new count (may exceed capacity)."""
    if j != i and body[j] == bi:
        d = x[j] - p
        if wp.dot(d, d) < r2:
            if n < nbr.shape[0]:
                nbr[n, i] = j
            return n + 1
    return n


@wp.func(module=MODULE)
def finish(i: int, n: int, count: wp.array(dtype=int), overflow: wp.array(dtype=int), cap: int, slot: int):
    """Stores the count (capped); overflow[slot] (the scene) keeps the largest count above capacity."""
    if n > cap:
        wp.atomic_max(overflow, slot, n)
        n = cap
    count[i] = n


@wp.func(module=MODULE)
def offer_cells(
    i: int, inv_cell: wp.float64, mask: int, base: int, x: wp.array(dtype=wp.vec2d), body: wp.array(dtype=int),
    radius: wp.array(dtype=wp.float64), order: wp.array(dtype=int), start: wp.array(dtype=int),
    end: wp.array(dtype=int), nbr: wp.array2d(dtype=int),
) -> int:
    """Offers i the points of the 3 x 3 cells around its own, in the table at base (a bucket that two stencil
    cells share is visited once); returns the count (may exceed capacity)."""
    p = x[i]
    r2 = radius[i] * radius[i]
    bi = body[i]
    cx = cell_of(p[0], inv_cell)
    cy = cell_of(p[1], inv_cell)
    n = int(0)
    for s in range(9):
        hs = cell_hash(cx + s % 3 - 1, cy + s // 3 - 1, mask)
        seen = False
        for t in range(s):
            if cell_hash(cx + t % 3 - 1, cy + t // 3 - 1, mask) == hs:
                seen = True
        if not seen:
            for k in range(start[base + hs], end[base + hs]):
                n = offer(i, order[k], p, r2, bi, x, body, nbr, n)
    return n


@wp.func(module=MODULE)
def offer_candidates(
    i: int, query: wp.HashGridQuery, x: wp.array(dtype=Any), body: wp.array(dtype=int),
    radius: wp.array(dtype=wp.float64), nbr: wp.array2d(dtype=int),
) -> int:
    """Offers i every candidate of a HashGrid query; returns the count (may exceed capacity)."""
    p = x[i]
    r2 = radius[i] * radius[i]
    bi = body[i]
    n = int(0)
    j = int(0)
    while wp.hash_grid_query_next(query, j):
        n = offer(i, j, p, r2, bi, x, body, nbr, n)
    return n


@wp.kernel(module=MODULE)
def cell_keys(
    x: wp.array(dtype=wp.vec2d),
    inv_cell: wp.float64,
    mask: int,
    keys: wp.array(dtype=int),
    order: wp.array(dtype=int),
):
    i = wp.tid()
    p = x[i]
    keys[i] = cell_hash(cell_of(p[0], inv_cell), cell_of(p[1], inv_cell), mask)
    order[i] = i


@wp.kernel(module=MODULE)
def cell_ranges(
    keys: wp.array(dtype=int),
    n: int,
    start: wp.array(dtype=int),
    end: wp.array(dtype=int),
):
    i = wp.tid()
    k = keys[i]
    if i == 0:
        start[k] = i
    elif keys[i - 1] != k:
        start[k] = i
    if i == n - 1:
        end[k] = i + 1
    elif keys[i + 1] != k:
        end[k] = i + 1


@wp.kernel(module=MODULE)
def fill_from_cells(
    x: wp.array(dtype=wp.vec2d),
    body: wp.array(dtype=int),
    radius: wp.array(dtype=wp.float64),
    inv_cell: wp.float64,
    mask: int,
    order: wp.array(dtype=int),
    start: wp.array(dtype=int),
    end: wp.array(dtype=int),
    nbr: wp.array2d(dtype=int),
    count: wp.array(dtype=int),
    overflow: wp.array(dtype=int),
):
    """Neighbours j of i: same body, |x_j - x_i| < radius[i], j != i."""
    i = wp.tid()
    n = offer_cells(i, inv_cell, mask, 0, x, body, radius, order, start, end, nbr)
    finish(i, n, count, overflow, nbr.shape[0], 0)


@wp.func(module=MODULE)
def as_vec3f(p: wp.vec2d) -> wp.vec3:
    """A position as the HashGrid's float32 point (2D: z = 0)."""
    return wp.vec3(float(p[0]), float(p[1]), 0.0)


@wp.func(module=MODULE)
def as_vec3f(p: wp.vec3d) -> wp.vec3:  # noqa: F811 (an overload: Warp picks it by the argument's type)
    return wp.vec3(float(p[0]), float(p[1]), float(p[2]))


@wp.kernel(module=MODULE)
def to_vec3f(x: wp.array(dtype=Any), x3: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    x3[i] = as_vec3f(x[i])


@wp.kernel(module=MODULE)
def fill_from_hashgrid(
    grid: wp.uint64,
    x: wp.array(dtype=Any),
    x3: wp.array(dtype=wp.vec3),
    body: wp.array(dtype=int),
    radius: wp.array(dtype=wp.float64),
    query_radius: float,
    nbr: wp.array2d(dtype=int),
    count: wp.array(dtype=int),
    overflow: wp.array(dtype=int),
):
    """Same result as fill_from_cells, candidates from a wp.HashGrid query (2D and 3D: x of vec2d or vec3d, the
    grid's 3 x 3 or 3 x 3 x 3 cells)."""
    i = wp.tid()
    n = offer_candidates(i, wp.hash_grid_query(grid, x3[i], query_radius), x, body, radius, nbr)
    finish(i, n, count, overflow, nbr.shape[0], 0)


@wp.kernel(module=MODULE)
def to_scene_cells(
    x: wp.array(dtype=wp.vec2d),
    scene: wp.array(dtype=int),
    inv_cell: wp.array(dtype=float),
    x3: wp.array(dtype=wp.vec3),
):
    """A batch's grid coordinates: the centre of the point's cell of its scene's own grid, in unit cells."""
    i = wp.tid()
    inv = inv_cell[scene[i]]
    x3[i] = wp.vec3(wp.floor(float(x[i][0]) * inv) + 0.5, wp.floor(float(x[i][1]) * inv) + 0.5, 0.0)


@wp.kernel(module=MODULE)
def fill_from_grouped_hashgrid(
    grid: wp.uint64,
    x: wp.array(dtype=wp.vec2d),
    x3: wp.array(dtype=wp.vec3),
    body: wp.array(dtype=int),
    radius: wp.array(dtype=wp.float64),
    scene: wp.array(dtype=int),
    nbr: wp.array2d(dtype=int),
    count: wp.array(dtype=int),
    overflow: wp.array(dtype=int),
):
    """fill_from_hashgrid for a batch: the 3 x 3 unit cells around the point, its scene's points only."""
    i = wp.tid()
    s = scene[i]
    n = offer_candidates(i, wp.hash_grid_query(grid, x3[i], 1.0, s), x, body, radius, nbr)
    finish(i, n, count, overflow, nbr.shape[0], s)


class CellList:
    """Hashed cell list rebuilt every step; fills nbr / count of a particle set. n_points (default n): the
    candidates, the n particles and after them points that are neighbours but have no list of their own (the
    mirror particles of a symmetry line, warp_impact/stages/symmetry.py)."""

    def __init__(self, n: int, cell_size: float, device, n_points: int | None = None):
        self.n = n
        self.n_points = m = n_points or n
        self.inv_cell = wp.float64(1.0 / cell_size)
        size = 1 << max(4, (2 * m - 1).bit_length())  # table of >= 2m buckets
        self.mask = size - 1
        self.keys = wp.zeros(2 * m, dtype=int, device=device)  # radix sort needs 2m
        self.order = wp.zeros(2 * m, dtype=int, device=device)
        self.start = wp.zeros(size, dtype=int, device=device)
        self.end = wp.zeros(size, dtype=int, device=device)

    def build(self, x, body, radius, nbr, count, overflow):
        dev = x.device
        n, m = self.n, self.n_points
        launch(cell_keys, m, self, device=dev, x=x)
        wp.utils.radix_sort_pairs(self.keys, self.order, m)
        self.start.zero_()
        self.end.zero_()
        launch(cell_ranges, m, self, device=dev, n=m)  # the table holds all m points
        launch(fill_from_cells, n, self, device=dev, x=x, body=body, radius=radius, nbr=nbr, count=count,
               overflow=overflow)


def auto_dims(n: int) -> int:
    """HashGrid dims for n particles: about one bucket per 6.8 particles of a square set."""
    return int(math.ceil(math.sqrt(n) / 2.6)) + 2


def auto_dims_3d(n: int) -> int:
    """HashGrid dims (each of three) for n particles of a 3D set: about one bucket per 6.8 particles of a cube."""
    return int(math.ceil((n / 6.8) ** (1.0 / 3.0))) + 2


class HashGridList:
    """Neighbour lists from a wp.HashGrid rebuilt every step (the solver's choice, see above). n_points: as
    CellList's (the grid holds them all, lists are filled for the first n). dim = 3: a 3D grid of vec3d
    positions (geometry = "3d")."""

    def __init__(self, n: int, cell_size: float, device, dims: int | None = None, n_points: int | None = None,
                 dim: int = 2):
        self.n = n
        self.n_points = n_points or n
        self.dim = dim
        self.cell = cell_size * (1.0 + 1e-6)  # float32 bucketing: never miss a float64 neighbour at the edge
        if dim == 3:
            dims = dims or auto_dims_3d(self.n_points)
            self.grid = wp.HashGrid(dims, dims, dims, device=device)
        else:
            dims = dims or auto_dims(self.n_points)
            self.grid = wp.HashGrid(dims, dims, 1, device=device)
        self.x3 = wp.zeros(self.n_points, dtype=wp.vec3, device=device)

    def build(self, x, body, radius, nbr, count, overflow):
        dev = x.device
        launch(to_vec3f, self.n_points, self, device=dev, x=x)
        self.grid.build(self.x3, self.cell)
        # grid typed: a generic kernel's launch infers the types of its arguments (an int would be int32)
        launch(fill_from_hashgrid, self.n, self, device=dev, grid=wp.uint64(self.grid.id), query_radius=float(self.cell),
               x=x, body=body, radius=radius, nbr=nbr, count=count, overflow=overflow)


class GroupedHashGridList:
    """Neighbour lists of a batch of scenes (see the module docstring): the lists of each scene's own
    HashGridList, built in one grid and one launch. cell_sizes: per scene, the cell HashGridList would use
    (the scene's largest neighbour radius)."""

    def __init__(self, n: int, cell_sizes, scene, device):
        import numpy as np

        self.n = n
        self.scene = scene
        cells = np.asarray([c * (1.0 + 1e-6) for c in cell_sizes], dtype=np.float32)  # as HashGridList.cell
        self.inv_cell = wp.array(np.float32(1.0) / cells, dtype=float, device=device)  # as the HashGrid's inverse
        dims = auto_dims(n)
        self.grid = wp.HashGrid(dims, dims, 1, device=device)
        self.x3 = wp.zeros(n, dtype=wp.vec3, device=device)

    def build(self, x, body, radius, nbr, count, overflow):
        dev = x.device
        launch(to_scene_cells, self.n, self, device=dev, x=x)
        self.grid.build(self.x3, 1.0, groups=self.scene)
        launch(fill_from_grouped_hashgrid, self.n, self, device=dev, grid=self.grid.id, x=x, body=body,
               radius=radius, nbr=nbr, count=count, overflow=overflow)


@wp.kernel(module=MODULE)
def grouped_cell_keys(
    x: wp.array(dtype=wp.vec2d),
    scene: wp.array(dtype=int),
    inv_cell: wp.array(dtype=wp.float64),
    mask: wp.array(dtype=int),
    base: wp.array(dtype=int),
    keys: wp.array(dtype=int),
    order: wp.array(dtype=int),
):
    """cell_keys for a batch: the key of the point's cell in its scene's own table (base[s] + its hash there)."""
    i = wp.tid()
    s = scene[i]
    p = x[i]
    keys[i] = base[s] + cell_hash(cell_of(p[0], inv_cell[s]), cell_of(p[1], inv_cell[s]), mask[s])
    order[i] = i


@wp.kernel(module=MODULE)
def fill_from_grouped_cells(
    x: wp.array(dtype=wp.vec2d),
    body: wp.array(dtype=int),
    radius: wp.array(dtype=wp.float64),
    scene: wp.array(dtype=int),
    inv_cell: wp.array(dtype=wp.float64),
    mask: wp.array(dtype=int),
    base: wp.array(dtype=int),
    order: wp.array(dtype=int),
    start: wp.array(dtype=int),
    end: wp.array(dtype=int),
    nbr: wp.array2d(dtype=int),
    count: wp.array(dtype=int),
    overflow: wp.array(dtype=int),
):
    """fill_from_cells for a batch, in the point's scene's own table: the buckets (and so the candidates, by
    index) of the scene's own CellList."""
    i = wp.tid()
    s = scene[i]
    n = offer_cells(i, inv_cell[s], mask[s], base[s], x, body, radius, order, start, end, nbr)
    finish(i, n, count, overflow, nbr.shape[0], s)


class GroupedCellList:
    """Neighbour lists of a batch of scenes in contact (the contact stage holds the step's one HashGrid, see
    the module docstring): each scene's own CellList (its cell size, its table of buckets, its hash), the
    tables side by side, so that every particle gets the candidates of its scene's run, bucket by bucket and by
    index (the radix sort keeps the index order within a key), in one sort and one launch. sizes: per scene,
    (particles, the cell CellList would use)."""

    def __init__(self, sizes, scene, device):
        import numpy as np

        self.n = n = sum(k for k, _ in sizes)
        self.scene = scene
        tables = [1 << max(4, (2 * k - 1).bit_length()) for k, _ in sizes]  # as CellList
        self.inv_cell = wp.array(np.array([1.0 / c for _, c in sizes]), dtype=wp.float64, device=device)
        self.mask = wp.array(np.array(tables, dtype=np.int32) - 1, dtype=int, device=device)
        self.base = wp.array(np.cumsum([0] + tables[:-1]).astype(np.int32), dtype=int, device=device)
        self.keys = wp.zeros(2 * n, dtype=int, device=device)
        self.order = wp.zeros(2 * n, dtype=int, device=device)
        self.start = wp.zeros(sum(tables), dtype=int, device=device)
        self.end = wp.zeros(sum(tables), dtype=int, device=device)

    def build(self, x, body, radius, nbr, count, overflow):
        dev, n = x.device, self.n
        launch(grouped_cell_keys, n, self, device=dev, x=x)
        wp.utils.radix_sort_pairs(self.keys, self.order, n)
        self.start.zero_()
        self.end.zero_()
        launch(cell_ranges, n, self, device=dev)
        launch(fill_from_grouped_cells, n, self, device=dev, x=x, body=body, radius=radius, nbr=nbr, count=count,
               overflow=overflow)


# Verlet lists ([numerics] neighbour_skin > 0, warp_impact/stages/sph.py: Neighbours): a list of radius
# support x (1 + skin) built only when a particle has moved more than half the skin since the last build, and
# every step the pairs within the support taken from it into nbr / count (the kernels' list), so the pairs used
# are exactly those of a per-step build (only their order differs: sums agree to round-off).


@wp.kernel(module=MODULE)
def moved_past(x: wp.array(dtype=Any), x_ref: wp.array(dtype=Any), limit2: wp.array(dtype=wp.float64),
               flag: wp.array(dtype=int)):
    """flag = 1 where a particle has moved more than its limit since the last build (every writer writes 1)."""
    i = wp.tid()
    d = x[i] - x_ref[i]
    if wp.dot(d, d) > limit2[i]:
        flag[0] = 1


@wp.kernel(module=MODULE)
def built(flag: wp.array(dtype=int), builds: wp.array(dtype=int)):
    """After a build: clear the flag, count the build."""
    flag[0] = 0
    builds[0] = builds[0] + 1


@wp.kernel(module=MODULE)
def keep_within(
    x: wp.array(dtype=Any), radius: wp.array(dtype=wp.float64), scene: wp.array(dtype=int),
    vnbr: wp.array2d(dtype=int), vcount: wp.array(dtype=int), nbr: wp.array2d(dtype=int),
    count: wp.array(dtype=int), overflow: wp.array(dtype=int),
):
    """nbr / count: the pairs of the Verlet list within radius[i], by offer's test (same body is the list's)."""
    i = wp.tid()
    p = x[i]
    r2 = radius[i] * radius[i]
    n = int(0)
    for k in range(vcount[i]):
        j = vnbr[k, i]
        d = x[j] - p
        if wp.dot(d, d) < r2:
            if n < nbr.shape[0]:
                nbr[n, i] = j
            n += 1
    slot = int(0)
    if scene.shape[0] > 0:
        slot = scene[i]
    finish(i, n, count, overflow, nbr.shape[0], slot)


for _pos in (wp.vec2d, wp.vec3d):  # declared up front: one compile of the module, not one per first launch
    wp.overload(moved_past, {"x": wp.array(dtype=_pos), "x_ref": wp.array(dtype=_pos),
                             "limit2": wp.array(dtype=wp.float64), "flag": wp.array(dtype=int)})
    wp.overload(keep_within, {"x": wp.array(dtype=_pos), "radius": wp.array(dtype=wp.float64),
                              "scene": wp.array(dtype=int), "vnbr": wp.array2d(dtype=int),
                              "vcount": wp.array(dtype=int), "nbr": wp.array2d(dtype=int),
                              "count": wp.array(dtype=int), "overflow": wp.array(dtype=int)})
