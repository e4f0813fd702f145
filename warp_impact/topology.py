"""The topology of the polygon meshes: corner, face and boundary maps, built once per run (host numpy, with
device copies of what the kernels read), and the cell geometry at given node positions.

A corner is an entry of cell_nodes: cell c owns corners cell_start[c] .. cell_start[c+1]-1, its nodes
counter-clockwise. Corner k's face is the edge from node cell_nodes[k] to the node of the next corner of its
cell. All the mesh bodies of a run make one topology (their nodes and corners numbered body after body, so
that no face joins two bodies).

Used by warp_impact/mesh.py (check_mesh, corner_layout), state.py (build_mesh: MeshCells.topology),
conduction.py (face adjacency, cell centroids), contact.py (the heat facets), metrics.py and the solver's
element sizes and time-step fault report.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import warp as wp


def corner_maps(cell_start: np.ndarray):
    """(owner, next, prev) int64 (K,): each corner's cell, the next and the previous corner of its cell."""
    cs = np.asarray(cell_start, dtype=np.int64)
    sizes = np.diff(cs)
    K = int(cs[-1])
    owner = np.repeat(np.arange(len(sizes), dtype=np.int64), sizes)
    nxt = np.arange(1, K + 1, dtype=np.int64)
    nxt[cs[1:] - 1] = cs[:-1]
    prv = np.arange(-1, K - 1, dtype=np.int64)
    prv[cs[:-1]] = cs[1:] - 1
    return owner, nxt, prv


def edge_runs(cell_nodes: np.ndarray, nxt: np.ndarray, n_nodes: int):
    """The faces grouped by undirected edge: (order, starts, counts): the corners order[starts[r]:starts[r] +
    counts[r]] have the same edge (either direction), runs sorted by (lower node, higher node)."""
    a, b = cell_nodes, cell_nodes[nxt]
    key = np.minimum(a, b) * n_nodes + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    starts = np.flatnonzero(np.concatenate([[True], ks[1:] != ks[:-1]]))
    counts = np.diff(np.concatenate([starts, [len(ks)]]))
    return order, starts, counts


def cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


@dataclass
class TopologyArrays:
    """Device copies (int32) of the maps the kernels read."""

    cell_start: wp.array  # (C+1,)
    cell_nodes: wp.array  # (K,)
    node_start: wp.array  # (M+1,): node -> corners CSR
    node_corners: wp.array  # (K,)
    corner_nbr: wp.array  # (K,): the cell across the corner's face, -1 on a free face
    corner_opp: wp.array  # (K,): that cell's corner of the face, -1 on a free face


class MeshTopology:
    """Corner, face and boundary maps of polygon cells (numpy, built once; see the module docstring).

    owner, next, prev (K,) int64: the corner's cell, the next and previous corners of that cell.
    node_start (M+1,), node_corners (K,) int64: node k's corners are node_corners[node_start[k]:node_start[k+1]]
        (in corner order).
    corner_nbr, corner_opp (K,) int32: across corner k's face, the cell on the other side and its corner of the
        same face (which runs the other way), -1 on a free boundary.
    boundary_corners (E,) int64: the corners whose face is free, in corner order; boundary_edges (E, 2) int32:
        those faces as node pairs a -> b, counter-clockwise around their body (the body on the left).
    The face maps assume a mesh that passes mesh.check_mesh (an edge in at most two cells, which run it in
    opposite directions); the corner maps depend on cell_start alone.
    """

    def __init__(self, cell_start, cell_nodes, n_nodes: int | None = None):
        self.cell_start = np.ascontiguousarray(cell_start, dtype=np.int64)
        self.cell_nodes = cn = np.ascontiguousarray(cell_nodes, dtype=np.int64)
        self.n_cells = len(self.cell_start) - 1
        self.n_corners = len(cn)
        self.n_nodes = int(n_nodes) if n_nodes is not None else (int(cn.max()) + 1 if len(cn) else 0)
        self.sizes = np.diff(self.cell_start)
        self.owner, self.next, self.prev = corner_maps(self.cell_start)
        self._device = {}

    # the maps below are made on first use, once (a mesh check needs only the corner maps)
    @cached_property
    def node_corners(self) -> np.ndarray:
        return np.argsort(self.cell_nodes, kind="stable")

    @cached_property
    def node_start(self) -> np.ndarray:
        counts = np.bincount(self.cell_nodes, minlength=self.n_nodes)
        return np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)

    @property
    def corner_nbr(self) -> np.ndarray:
        return self._faces[0]

    @property
    def corner_opp(self) -> np.ndarray:
        return self._faces[1]

    @cached_property
    def boundary_corners(self) -> np.ndarray:
        return np.flatnonzero(self.corner_nbr < 0)

    @cached_property
    def boundary_edges(self) -> np.ndarray:
        cn, b = self.cell_nodes, self.boundary_corners
        return np.ascontiguousarray(np.column_stack([cn[b], cn[self.next[b]]]).reshape(-1, 2), dtype=np.int32)

    @cached_property
    def _faces(self):
        """(corner_nbr, corner_opp): each face's directed edge a -> b matched with the edge b -> a."""
        cn, nxt = self.cell_nodes, self.next
        m = int(cn.max()) + 1 if len(cn) else 1
        key = cn * m + cn[nxt]
        rev = cn[nxt] * m + cn
        order = np.argsort(key, kind="stable")
        pos = np.searchsorted(key[order], rev)
        pos = np.minimum(pos, len(key) - 1)
        found = key[order][pos] == rev
        opp = np.where(found, order[pos], -1)
        nbr = np.where(found, self.owner[np.maximum(opp, 0)], -1)
        return np.ascontiguousarray(nbr, dtype=np.int32), np.ascontiguousarray(opp, dtype=np.int32)

    @property
    def is_boundary_node(self) -> np.ndarray:
        """(M,) bool: the node lies on a free face."""
        out = np.zeros(self.n_nodes, dtype=bool)
        out[self.boundary_edges.ravel()] = True
        return out

    def device_arrays(self, device) -> TopologyArrays:
        """The int32 device copies of the maps the kernels read (made once per device)."""
        key = str(device)
        if key not in self._device:
            def arr(a):
                return wp.array(np.ascontiguousarray(a, dtype=np.int32), dtype=int, device=device)
            self._device[key] = TopologyArrays(
                cell_start=arr(self.cell_start), cell_nodes=arr(self.cell_nodes), node_start=arr(self.node_start),
                node_corners=arr(self.node_corners), corner_nbr=arr(self.corner_nbr), corner_opp=arr(self.corner_opp))
        return self._device[key]

    # -- geometry at given node positions x (M, 2) ----------------------------------------------------------

    def areas_centroids(self, x: np.ndarray, about: str = "first"):
        """(area (C,), centroid (C, 2)) of every cell (signed areas: > 0 counter-clockwise).

        about = "first": the shoelace sums relative to each cell's first node (round-off of cells far from
        the origin; the form of the mesh checks, the corner layout and the kernels' centroid).
        about = "origin": the plain shoelace about the origin (the form of the region tests of [[initial]] and
        "fixed" temperatures and of the time-step fault report, kept bit for bit)."""
        cn, owner, nxt, C = self.cell_nodes, self.owner, self.next, self.n_cells
        if about == "origin":
            a, b = x[cn], x[cn[nxt]]
            cr = a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]
            area = np.bincount(owner, cr) / 2
            cen = np.column_stack([np.bincount(owner, (a[:, 0] + b[:, 0]) * cr),
                                   np.bincount(owner, (a[:, 1] + b[:, 1]) * cr)]) / (6 * area[:, None])
            return area, cen
        if about != "first":
            raise ValueError(f'about: "first" or "origin", got {about!r}')
        ref = x[cn[self.cell_start[:-1]]]
        d = x[cn] - ref[owner]
        dn = d[nxt]
        cr = cross(d, dn)
        area = 0.5 * np.bincount(owner, cr, C)
        with np.errstate(divide="ignore", invalid="ignore"):
            cx = np.bincount(owner, (d[:, 0] + dn[:, 0]) * cr, C) / (6 * area)
            cy = np.bincount(owner, (d[:, 1] + dn[:, 1]) * cr, C) / (6 * area)
        return area, ref + np.column_stack([cx, cy])

    def centroids(self, x: np.ndarray, about: str = "first") -> np.ndarray:
        """(C, 2) cell centroids (areas_centroids)."""
        return self.areas_centroids(x, about)[1]

    def vertex_means(self, x: np.ndarray) -> np.ndarray:
        """(C, 2) the mean of each cell's node positions (the hot-element positions of warp_impact/metrics.py)."""
        cn, owner = self.cell_nodes, self.owner
        return np.column_stack([np.bincount(owner, x[cn, 0]), np.bincount(owner, x[cn, 1])]) / self.sizes[:, None]

    def edge_lengths(self, x: np.ndarray) -> np.ndarray:
        """(K,) the length of each corner's face."""
        cn = self.cell_nodes
        return np.linalg.norm(x[cn[self.next]] - x[cn], axis=1)

    def cell_lengths(self, x: np.ndarray) -> np.ndarray:
        """(C,) each cell's smallest length: twice the smallest distance from its centroid (about the origin) to
        the lines of its faces (the time-step fault report's cell size)."""
        cn, owner = self.cell_nodes, self.owner
        area, cen = self.areas_centroids(x, "origin")
        a, b = x[cn], x[cn[self.next]]
        e = b - a
        r = cen[owner] - a
        d = np.abs(r[:, 0] * e[:, 1] - r[:, 1] * e[:, 0]) / np.maximum(np.linalg.norm(e, axis=1), 1e-300)
        lmin = np.full(len(area), np.inf)
        np.minimum.at(lmin, owner, 2 * d)
        return lmin
