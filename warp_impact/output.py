"""Results on disk: ParaView frames, ``summary.json`` and ``history.csv``.

See DESIGN.md, "Results contract".  Only numpy is needed at import; h5py is
imported when a VTKHDF :class:`FrameWriter` is opened, so the .pvd path and the
summary/history writers work without it.

Frames
------
``FrameWriter(out_dir, fmt="vtkhdf")`` appends every frame to one temporal
VTKHDF file ``out_dir/frames.vtkhdf`` (VTKHDF 2.2 temporal
PartitionedDataSetCollection; verified with vtkHDFReader of VTK 9.7), laid out
as (T frames, k = 0..T-1, "start_k" = first row of frame k in that array)::

    /VTKHDF                      Type="PartitionedDataSetCollection", Version=[2,2]
      Assembly/                  creation-order tracked; soft links to the blocks
        particles -> /VTKHDF/particles
        mesh      -> /VTKHDF/mesh
      particles/                 Type="PolyData", Index=0 (present if particles given)
        NumberOfPoints[1]        (one part entry, referenced by every step)
        Points[(>= T*N, 3)]      appended per frame, z = 0
        Vertices/{Offsets[N+1], Connectivity[N], NumberOfCells[1],
                  NumberOfConnectivityIds[1]}   one vertex cell per particle, written once
        Lines|Polygons|Strips/   empty (Offsets = [0])
        PointData/<name>[(>= T*N,) or (>= T*N, ncomp)]    appended per frame
        Steps/  NSteps attribute; Values[T] (times), PartOffsets[T] = 0,
                NumberOfParts[T] = 1, PointOffsets[T] = start_k,
                CellOffsets[T,4] = 0, ConnectivityIdOffsets[T,4] = 0,
                PointDataOffsets/<name>[T] = start_k, CellDataOffsets/
      mesh/                      Type="UnstructuredGrid", Index=0|1 (present if a mesh given)
        NumberOfPoints[1], NumberOfCells[1], NumberOfConnectivityIds[1]
        Points[(>= T*M, 3)]      appended per frame
        Offsets[C+1], Connectivity[K], Types[C] = 7 (VTK_POLYGON)   written once
        PointData/<name>, CellData/<name>   appended per frame
        Steps/  as above, with CellOffsets[T,1] = 0, ConnectivityIdOffsets[T,1] = 0,
                CellDataOffsets/<name>[T] = start_k

start_k is k*N (k*M, k*C) without compression and the chunk boundary at or
after it with compression (see below).

The connectivity is static: it is written once and every step points at it
with repeated offsets, as VTK's own vtkHDFWriter does for a static mesh.  All
steps reference the single part entry (``PartOffsets = 0``).  This is required,
not a shortcut: vtkHDFReader (its source, and 9.7 as tested) reads an UnstructuredGrid's
``Offsets`` from ``CellOffsets + PartOffsets``, so one part entry per step over a
once-written connectivity would be read shifted.  Consequently the particle
count N and the mesh connectivity must not change within a run (ValueError).

Every growing dataset is chunked and resizable (``maxshape=None``, chunks of
about 1 MiB that split a frame evenly).  With ``compression`` the chunks use
HDF5's shuffle + deflate (level 1) filters, the only ones VTK's bundled HDF5
surely reads.  The chunks are encoded in a thread pool (zlib releases the GIL)
and stored with ``write_direct_chunk``.  Each frame therefore starts on a chunk
boundary: ``PointOffsets`` / ``*DataOffsets`` are then not exactly k*N (the gap
is fewer rows than chunks per frame), which is why every array keeps its own
offsets.  After every frame the data are written first, ``NSteps`` last, then
the file is flushed.  A frame is validated completely before anything is
written, so a run that dies (or a rejected frame) leaves every complete frame
readable.  The file is opened with HDF5 file locking off, so ParaView (or a
test) can open it while the run is still writing.

Reading it (VTK 9.7 behaviour, same for files written by vtkHDFWriter itself):
  * the times are the pipeline key ``TIME_STEPS``; a file with a single frame
    is reported as static (VTK makes a file temporal from 2 steps on);
  * for composite files, a second ``UpdateInformation()`` re-runs only
    RequestDataObject, which resets the reader's NumberOfSteps to 1, so that
    every later ``UpdateTimeStep(t)`` returns step 0 (``GetNumberOfSteps()`` is
    unreliable for the same reason).  Call ``reader.Modified()`` after
    ``UpdateInformation()``, or just call ``UpdateTimeStep(t)``;
  * pyvista 0.49 cannot wrap a vtkPartitionedDataSetCollection: use
    ``vtk.vtkHDFReader`` and ``pv.wrap(pdc.GetPartition(i, 0))``.

``fmt="pvd"`` writes ``out_dir/frames.pvd`` plus ``out_dir/frames/particles_%05d.vtp``
(and ``mesh_%05d.vtu``) per frame, as VTK XML with raw appended binary data
(zlib level 1 in 64 KiB blocks, single-threaded, when ``compression``), all in
plain Python (no vtk needed at run time).  Each frame file is written to a
temporary name and renamed, and the .pvd collection (``part="0"`` particles,
``part="1"`` mesh) is rewritten atomically after every frame.

2D points and 2-component vectors are written as 3D (z = 0) so ParaView shows
vectors.  Arrays keep their dtype (float32 stays float32, float64 stays
float64; bool becomes uint8, float16 becomes float32).  Fields of shape
(N, a, b) are flattened to (N, a*b).

Write time per frame, measured on this 2-core CPU (AMD EPYC VM, ext4 disk,
shared with other jobs, so repeated runs varied by about 30%): 1e5
particles, 6 float64 fields (3 scalars and 3 2-vectors, written as 3
components), no mesh, so 12.0 MB per frame raw, mean of 30 frames:

    ========================  ============  ===========
    format, compression       ms / frame    MB / frame
    ========================  ============  ===========
    vtkhdf, off                   20 - 30      12.1
    vtkhdf, on (2 threads)       130 - 170      7.3
    vtkhdf, on (1 thread)          ~230         7.3
    pvd,    off                   15 - 30      13.6
    pvd,    on                   190 - 210      7.9
    ========================  ============  ===========

Uncompressed, both formats are limited by the disk.  Compressed, the cost is
zlib: about 17 ms/MB per core here.  VTKHDF wins by parallel deflate, so
expect more on a many-core host; the slightly better ratio comes from the
shuffle filter.  The HDF5 deflate filter on its own (h5py's serial path, used
before the thread pool) took about 370 ms per frame.

Summary and history
-------------------
:func:`write_summary` writes ``summary.json`` atomically; :class:`HistoryWriter`
appends one CSV row per call and flushes it.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
import zlib
from pathlib import Path
from typing import Any, Mapping, Sequence
from xml.sax.saxutils import quoteattr

import numpy as np

__all__ = ["FrameWriter", "write_summary", "HistoryWriter", "VTK_POLYGON", "VTK_VERTEX"]

VTK_VERTEX = 1
VTK_POLYGON = 7

_VTKHDF_VERSION = (2, 2)
_POLY_TOPOS = ("Vertices", "Lines", "Polygons", "Strips")
_CHUNK_BYTES = 1 << 20  # target chunk size of the appended datasets
_GZIP_LEVEL = 1


# ----------------------------------------------------------------------------
# input normalisation
# ----------------------------------------------------------------------------
def _as_points3(points: Any, what: str) -> np.ndarray:
    p = np.asarray(points)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"{what} must have shape (n, 2) or (n, 3), got {p.shape}")
    if p.dtype.kind != "f" or p.dtype.itemsize > 8:
        p = p.astype(np.float64)
    elif p.dtype.itemsize < 4:
        p = p.astype(np.float32)
    if p.shape[1] == 2:
        out = np.zeros((p.shape[0], 3), dtype=p.dtype)
        out[:, :2] = p
        return out
    return np.ascontiguousarray(p)


def _as_field(name: str, values: Any, n: int, what: str) -> np.ndarray:
    if not isinstance(name, str) or not name or "/" in name or name in (".", ".."):
        raise ValueError(f"bad {what} array name {name!r} (non-empty, no '/')")
    a = np.asarray(values)
    if a.dtype == np.bool_:
        a = a.astype(np.uint8)
    elif a.dtype.kind == "f" and a.dtype.itemsize < 4:
        a = a.astype(np.float32)
    elif a.dtype.kind == "f" and a.dtype.itemsize > 8:
        a = a.astype(np.float64)
    elif a.dtype.kind not in "fiu":
        raise ValueError(f"{what} array {name!r}: unsupported dtype {a.dtype}")
    if a.ndim == 0 or a.shape[0] != n:
        raise ValueError(f"{what} array {name!r}: expected {n} tuples, got shape {a.shape}")
    if a.ndim > 2:
        a = a.reshape(n, -1)
    if a.ndim == 2 and a.shape[1] == 1:
        a = a[:, 0]
    if a.ndim == 2 and a.shape[1] == 2:
        out = np.zeros((n, 3), dtype=a.dtype)
        out[:, :2] = a
        a = out
    return np.ascontiguousarray(a)


def _fields(data: Mapping[str, Any] | None, n: int, what: str) -> dict[str, np.ndarray]:
    return {k: _as_field(k, v, n, what) for k, v in (data or {}).items()}


class _Particles:
    def __init__(self, particles: Mapping[str, Any]):
        self.points = _as_points3(particles["points"], "particles['points']")
        self.n = self.points.shape[0]
        self.point_data = _fields(particles.get("data"), self.n, "particle")


class _Mesh:
    def __init__(self, mesh: Mapping[str, Any]):
        self.points = _as_points3(mesh["points"], "mesh['points']")
        self.n_points = self.points.shape[0]
        start = np.asarray(mesh["cell_start"])
        nodes = np.asarray(mesh["cell_nodes"])
        if start.ndim != 1 or start.size < 1 or start.dtype.kind not in "iu":
            raise ValueError("mesh['cell_start'] must be a 1D integer array of C+1 offsets")
        if nodes.ndim != 1 or (nodes.size and nodes.dtype.kind not in "iu"):
            raise ValueError("mesh['cell_nodes'] must be a 1D integer array")
        self.cell_start = start.astype(np.int64)
        self.cell_nodes = nodes.astype(np.int64)
        self.n_cells = start.size - 1
        if self.cell_start[0] != 0 or self.cell_start[-1] != nodes.size or np.any(np.diff(self.cell_start) < 1):
            raise ValueError("mesh['cell_start'] must start at 0, increase, and end at len(cell_nodes)")
        if nodes.size and (nodes.min() < 0 or nodes.max() >= self.n_points):
            raise ValueError("mesh['cell_nodes'] refers to a point that does not exist")
        self.point_data = _fields(mesh.get("point_data"), self.n_points, "mesh point")
        self.cell_data = _fields(mesh.get("cell_data"), self.n_cells, "mesh cell")


def _check_same_names(kind: str, have: Mapping[str, Any], got: Mapping[str, Any]) -> None:
    if list(have) != list(got):
        raise ValueError(f"{kind} arrays changed between frames: {list(have)} -> {list(got)}")


def _deflate_chunk(block: np.ndarray, itemsize: int) -> bytes:
    """One chunk through HDF5's shuffle then deflate filters (zlib releases the GIL)."""
    raw = np.frombuffer(block.tobytes(), dtype=np.uint8)
    if itemsize > 1:
        raw = raw.reshape(-1, itemsize).T.copy()
    return zlib.compress(raw, _GZIP_LEVEL)


# ----------------------------------------------------------------------------
# frame writer
# ----------------------------------------------------------------------------
class FrameWriter:
    """Frames for ParaView: one temporal VTKHDF file (default) or .pvd + .vtp/.vtu.

    ``write(time, particles, mesh)``:

    * ``particles``: ``{"points": (N, 2), "data": {name: (N,) | (N, k)}}`` or None.
    * ``mesh``: ``{"points": (M, 2), "cell_start": (C+1,) CSR offsets into
      ``cell_nodes``, "cell_nodes": (K,), "point_data": {...}, "cell_data": {...}}``
      or None; cells are polygons (VTK_POLYGON).

    Which blocks exist (particles, mesh, both or neither) is fixed by the first
    frame; N, the mesh connectivity, the array names and the number of
    components must not change afterwards, and times must not decrease;
    ValueError otherwise, raised before anything of that frame is written.  A
    frame at the time of the previous one is accepted (e.g. the state at a
    fault); readers that select by time show the later of the two.  A ``particles`` dict with N = 0 counts
    as None.  The output is valid and readable after every ``write`` (flushed), and the
    writer is a context manager.  If no frame is ever written, or frames carry
    neither particles nor a mesh, the file is a valid empty collection.
    """

    def __init__(self, out_dir: Path, fmt: str = "vtkhdf", compression: bool = True, resume_frames: int | None = None,
                 varying_particles: bool = False):
        """``resume_frames = n``: continue an existing file after its first n frames (a restart); later
        frames, and rows of a frame cut short, are dropped. ``varying_particles``: the particle count may
        change from frame to frame (a coating's stream inserts particles: warp_impact/buildup.py); VTKHDF then
        stores each frame's count and vertices (NumberOfPoints and the Vertices topology per step), a .pvd's
        files hold their own; not with resume_frames."""
        if varying_particles and resume_frames:
            raise ValueError("frames with a varying particle count cannot be resumed")
        self.out_dir = Path(out_dir)
        self.fmt = fmt
        self.compression = bool(compression)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._times: list[float] = []
        self._layout: tuple[bool, bool] | None = None  # (has particles, has mesh)
        self._closed = False
        if fmt == "vtkhdf":
            self.path = self.out_dir / "frames.vtkhdf"
            self._impl: _VTKHDFFrames | _PVDFrames = _VTKHDFFrames(self.path, self.compression, resume_frames)
        elif fmt == "pvd":
            self.path = self.out_dir / "frames.pvd"
            self._impl = _PVDFrames(self.out_dir, self.path, self.compression, resume_frames)
        else:
            raise ValueError(f"unknown frame format {fmt!r} (use 'vtkhdf' or 'pvd')")
        self._impl.varying = varying_particles
        if resume_frames:
            self._times, self._layout = self._impl.resumed

    @property
    def n_frames(self) -> int:
        return len(self._times)

    @property
    def times(self) -> list[float]:
        return list(self._times)

    def write(self, time: float, particles: Mapping[str, Any] | None,
              mesh: Mapping[str, Any] | None = None) -> None:
        if self._closed:
            raise ValueError("FrameWriter is closed")
        time = float(time)
        if not math.isfinite(time):
            raise ValueError(f"frame time must be finite, got {time}")
        if self._times and time < self._times[-1]:
            raise ValueError(f"frame times must not decrease: {self._times[-1]} then {time}")
        p = _Particles(particles) if particles is not None else None
        if p is not None and p.n == 0:
            p = None
        m = _Mesh(mesh) if mesh is not None else None
        layout = (p is not None, m is not None)
        if self._layout is not None and layout != self._layout:
            raise ValueError(
                f"blocks present changed between frames (particles, mesh): {self._layout} -> {layout}")
        self._impl.write(len(self._times), time, p, m)
        self._layout = layout
        self._times.append(time)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._impl.close()

    def __enter__(self) -> "FrameWriter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


class _VTKHDFFrames:
    varying = False  # FrameWriter(varying_particles=True) sets it
    def __init__(self, path: Path, compression: bool, resume: int | None = None):
        import h5py  # lazily: a GPU machine may run without it when fmt="pvd"

        self._h5py = h5py
        self.compression = compression
        self.blocks: dict[str, dict[str, Any]] = {}
        self._executor: Any = None
        self._pending: list[tuple[Any, tuple[int, ...], Any]] = []
        if resume:
            self._resume(path, resume)
            return
        try:
            self.f = h5py.File(path, "w", track_order=True, locking=False)
        except TypeError:  # pragma: no cover - h5py < 3.5
            self.f = h5py.File(path, "w", track_order=True)
        root = self.f.create_group("VTKHDF", track_order=True)
        self._set_header(root, "PartitionedDataSetCollection")
        self.root = root
        self.assembly = root.create_group("Assembly", track_order=True)
        self.f.flush()

    def _resume(self, path: Path, n: int) -> None:
        """Reopen a file of this writer keeping its first n frames; self.resumed = (times, layout)."""
        if not path.is_file():
            raise ValueError(f"{path}: missing; expected the frames of the run to continue")
        self.f = self._h5py.File(path, "r+", track_order=True, locking=False)
        self.root = self.f["VTKHDF"]
        self.assembly = self.root["Assembly"]
        times = None
        for name, ntopo in (("particles", 4), ("mesh", 1)):
            if name not in self.root:
                continue
            g = self.root[name]
            steps = g["Steps"]
            if int(steps.attrs["NSteps"]) < n:
                raise ValueError(f"{path}: holds {int(steps.attrs['NSteps'])} frames, the checkpoint {n}")
            b = {"g": g, "steps": steps, "pdo": steps["PointDataOffsets"], "cdo": steps["CellDataOffsets"],
                 "pd": g["PointData"], "cd": g["CellData"], "ntopo": ntopo,
                 "n_points": int(g["NumberOfPoints"][0]), "n_cells": int(g["NumberOfCells"][0]) if ntopo == 1 else 0,
                 "pd_names": list(g["PointData"]), "cd_names": list(g["CellData"])}
            if ntopo == 1:
                b["cell_start"], b["cell_nodes"] = g["Offsets"][()], g["Connectivity"][()]
            # drop the rows of later frames: each data array is cut at its offset for frame n
            for data, offsets in [(g["Points"], steps["PointOffsets"])] + \
                    [(b["pd"][k], b["pdo"][k]) for k in b["pd_names"]] + [(b["cd"][k], b["cdo"][k]) for k in b["cd_names"]]:
                if offsets.shape[0] > n:
                    data.resize(int(offsets[n]), axis=0)
            for grp in (steps, b["pdo"], b["cdo"]):
                for k, ds in grp.items():
                    if isinstance(ds, self._h5py.Dataset) and ds.shape[0] > n:
                        ds.resize(n, axis=0)
            steps.attrs["NSteps"] = np.int64(n)
            times = [float(t) for t in steps["Values"][:n]]
            self.blocks[name] = b
        self.f.flush()
        self.resumed = (times or [], (("particles" in self.blocks), ("mesh" in self.blocks)) if times else None)

    # -- helpers ----------------------------------------------------------
    @staticmethod
    def _set_header(g: Any, typ: str) -> None:
        g.attrs.create("Version", np.array(_VTKHDF_VERSION, dtype=np.int64))
        g.attrs.create("Type", np.bytes_(typ))

    def _static(self, g: Any, name: str, data: np.ndarray) -> None:
        g.create_dataset(name, data=data)

    @staticmethod
    def _chunk_rows(n_rows: int, row_bytes: int) -> int:
        """Rows per chunk: about _CHUNK_BYTES, splitting a frame into equal chunks."""
        rmax = max(1, _CHUNK_BYTES // max(1, row_bytes))
        n_rows = max(1, n_rows)
        nchunks = -(-n_rows // rmax)
        return -(-n_rows // nchunks)

    def _pool(self) -> Any:
        if self._executor is None:
            from concurrent.futures import ThreadPoolExecutor

            self._executor = ThreadPoolExecutor(max_workers=min(32, os.cpu_count() or 1),
                                                thread_name_prefix="vtkhdf-deflate")
        return self._executor

    def _append_or_create(self, g: Any, name: str, values: np.ndarray, compress: bool = True,
                          min_chunk_rows: int = 1) -> int:
        """Append rows to dataset ``g[name]`` (created on first use); return their first row.

        Compressed datasets get whole chunks: every frame starts on a chunk boundary
        (the step offsets say where), the chunks are shuffled + deflated in a thread
        pool and stored with write_direct_chunk; the writes wait in self._pending
        until _finish_frame.  Uncompressed datasets are plain contiguous appends.
        """
        compress = compress and self.compression
        tail = values.shape[1:]
        if name not in g:
            row_bytes = values.dtype.itemsize * int(np.prod(tail, dtype=np.int64))
            rows = max(min_chunk_rows, self._chunk_rows(values.shape[0], row_bytes))
            kw: dict[str, Any] = {}
            if compress:
                kw = {"compression": "gzip", "compression_opts": _GZIP_LEVEL, "shuffle": True}
            g.create_dataset(name, shape=(0,) + tail, dtype=values.dtype, maxshape=(None,) + tail,
                             chunks=(rows,) + tail, **kw)
        ds = g[name]
        if ds.shape[1:] != tail:
            raise ValueError(f"array {name!r} changed its number of components: {ds.shape[1:]} -> {tail}")
        n = values.shape[0]
        if not compress:
            start = ds.shape[0]
            ds.resize(start + n, axis=0)
            if n:
                ds[start:] = values
            return start
        values = np.ascontiguousarray(values, dtype=ds.dtype)
        rows = ds.chunks[0]
        start = -(-ds.shape[0] // rows) * rows
        ds.resize(start + n, axis=0)
        pool = self._pool()
        zero_tail = (0,) * len(tail)
        for c0 in range(0, n, rows):
            block = values[c0:c0 + rows]
            if block.shape[0] < rows:  # the edge chunk is stored full size
                full = np.zeros((rows,) + tail, dtype=values.dtype)
                full[:block.shape[0]] = block
                block = full
            fut = pool.submit(_deflate_chunk, block, values.dtype.itemsize)
            self._pending.append((ds, (start + c0,) + zero_tail, fut))
        return start

    def _finish_frame(self) -> None:
        pending, self._pending = self._pending, []
        for ds, offset, fut in pending:
            ds.id.write_direct_chunk(offset, fut.result())

    # -- blocks -----------------------------------------------------------
    def _new_block(self, name: str, typ: str) -> dict[str, Any]:
        g = self.root.create_group(name, track_order=True)
        self._set_header(g, typ)
        g.attrs.create("Index", np.int64(len(self.blocks)))
        self.assembly[name] = self._h5py.SoftLink(f"/VTKHDF/{name}")
        steps = g.create_group("Steps", track_order=True)
        steps.attrs.create("NSteps", np.int64(0))
        b = {"g": g, "steps": steps, "pdo": steps.create_group("PointDataOffsets", track_order=True),
             "cdo": steps.create_group("CellDataOffsets", track_order=True),
             "pd": g.create_group("PointData", track_order=True),
             "cd": g.create_group("CellData", track_order=True)}
        g.create_group("FieldData")
        self.blocks[name] = b
        return b

    def _init_particles(self, p: _Particles) -> dict[str, Any]:
        b = self._new_block("particles", "PolyData")
        g = b["g"]
        if self.varying:  # the count and the vertices of every step are appended with it (_append_step)
            for topo in _POLY_TOPOS:
                g.create_group(topo)
            b["n_points"], b["n_cells"], b["ntopo"] = p.n, 0, 4
            b["pd_names"], b["cd_names"] = list(p.point_data), []
            b["varying"], b["cells_so_far"] = True, 0
            return b
        self._static(g, "NumberOfPoints", np.array([p.n], dtype=np.int64))
        for topo in _POLY_TOPOS:
            t = g.create_group(topo)
            n = p.n if topo == "Vertices" else 0
            self._static(t, "NumberOfCells", np.array([n], dtype=np.int64))
            self._static(t, "NumberOfConnectivityIds", np.array([n], dtype=np.int64))
            self._static(t, "Offsets", np.arange(n + 1, dtype=np.int64))
            self._static(t, "Connectivity", np.arange(n, dtype=np.int64))
        b["n_points"], b["n_cells"], b["ntopo"] = p.n, 0, 4
        b["pd_names"], b["cd_names"] = list(p.point_data), []
        return b

    def _init_mesh(self, m: _Mesh) -> dict[str, Any]:
        b = self._new_block("mesh", "UnstructuredGrid")
        g = b["g"]
        self._static(g, "NumberOfPoints", np.array([m.n_points], dtype=np.int64))
        self._static(g, "NumberOfCells", np.array([m.n_cells], dtype=np.int64))
        self._static(g, "NumberOfConnectivityIds", np.array([m.cell_nodes.size], dtype=np.int64))
        self._static(g, "Offsets", m.cell_start)
        self._static(g, "Connectivity", m.cell_nodes)
        self._static(g, "Types", np.full(m.n_cells, VTK_POLYGON, dtype=np.uint8))
        b["n_points"], b["n_cells"], b["ntopo"] = m.n_points, m.n_cells, 1
        b["pd_names"], b["cd_names"] = list(m.point_data), list(m.cell_data)
        b["cell_start"], b["cell_nodes"] = m.cell_start, m.cell_nodes
        return b

    def _append_step(self, b: dict[str, Any], step: int, time: float, points: np.ndarray,
                     point_data: Mapping[str, np.ndarray], cell_data: Mapping[str, np.ndarray]) -> None:
        g, steps = b["g"], b["steps"]
        pt_off = self._append_or_create(g, "Points", points)
        pd_off = {k: self._append_or_create(b["pd"], k, v) for k, v in point_data.items()}
        cd_off = {k: self._append_or_create(b["cd"], k, v) for k, v in cell_data.items()}
        # offsets of this step (small datasets, uncompressed, 256 steps a chunk)
        def put(grp: Any, name: str, value: np.ndarray) -> None:
            self._append_or_create(grp, name, value, compress=False, min_chunk_rows=256)

        def one(v: int) -> np.ndarray:
            return np.array([v], dtype=np.int64)

        put(steps, "Values", np.array([time], dtype=np.float64))
        put(steps, "PartOffsets", one(step if b.get("varying") else 0))  # varying: this step's own part
        put(steps, "NumberOfParts", one(1))
        put(steps, "PointOffsets", one(pt_off))
        zeros = np.zeros((1, b["ntopo"]), dtype=np.int64)
        if b.get("varying"):  # this step's count and vertices, after those of the steps before
            n, c0 = points.shape[0], b["cells_so_far"]
            put(g, "NumberOfPoints", one(n))
            for topo in _POLY_TOPOS:
                k = n if topo == "Vertices" else 0
                put(g[topo], "NumberOfCells", one(k))
                put(g[topo], "NumberOfConnectivityIds", one(k))
                put(g[topo], "Offsets", np.arange(k + 1, dtype=np.int64))
                put(g[topo], "Connectivity", np.arange(k, dtype=np.int64))
            zeros = zeros.copy()
            zeros[0, 0] = c0
            b["cells_so_far"] = c0 + n
        put(steps, "CellOffsets", zeros)
        put(steps, "ConnectivityIdOffsets", zeros)
        for k, off in pd_off.items():
            put(b["pdo"], k, one(off))
        for k, off in cd_off.items():
            put(b["cdo"], k, one(off))

    def _validate(self, p: _Particles | None, m: _Mesh | None) -> None:
        """Check the whole frame against the first one before anything is written."""
        def same_shapes(kind: str, g: Any, data: Mapping[str, np.ndarray]) -> None:
            for k, v in data.items():
                if g[k].shape[1:] != v.shape[1:]:
                    raise ValueError(f"{kind} array {k!r} changed its number of components: "
                                     f"{g[k].shape[1:]} -> {v.shape[1:]}")
        if p is not None:
            b = self.blocks["particles"]
            if p.n != b["n_points"] and not b.get("varying"):
                raise ValueError(f"particle count changed within the run: {b['n_points']} -> {p.n}")
            _check_same_names("particle", dict.fromkeys(b["pd_names"]), p.point_data)
            same_shapes("particle", b["pd"], p.point_data)
        if m is not None:
            b = self.blocks["mesh"]
            if (m.n_points, m.n_cells) != (b["n_points"], b["n_cells"]) or not (
                    np.array_equal(m.cell_start, b["cell_start"]) and np.array_equal(m.cell_nodes, b["cell_nodes"])):
                raise ValueError("mesh connectivity changed within the run (only points may move)")
            _check_same_names("mesh point", dict.fromkeys(b["pd_names"]), m.point_data)
            _check_same_names("mesh cell", dict.fromkeys(b["cd_names"]), m.cell_data)
            same_shapes("mesh point", b["pd"], m.point_data)
            same_shapes("mesh cell", b["cd"], m.cell_data)

    def write(self, step: int, time: float, p: _Particles | None, m: _Mesh | None) -> None:
        if step == 0:
            if p is not None:
                self._init_particles(p)
            if m is not None:
                self._init_mesh(m)
        else:
            self._validate(p, m)
        try:
            if p is not None:
                self._append_step(self.blocks["particles"], step, time, p.points, p.point_data, {})
            if m is not None:
                self._append_step(self.blocks["mesh"], step, time, m.points, m.point_data, m.cell_data)
            self._finish_frame()
        except BaseException:
            for _, _, fut in self._pending:
                fut.cancel()
            self._pending = []
            raise
        # publish the step: NSteps last, then flush
        for b in self.blocks.values():
            b["steps"].attrs["NSteps"] = np.int64(step + 1)
        self.f.flush()

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None
        if self.f.id.valid:
            self.f.flush()
            self.f.close()


# ----------------------------------------------------------------------------
# .pvd + VTK XML (.vtp / .vtu), plain Python
# ----------------------------------------------------------------------------
_VTK_XML_TYPES = {("i", 1): "Int8", ("u", 1): "UInt8", ("i", 2): "Int16", ("u", 2): "UInt16",
                  ("i", 4): "Int32", ("u", 4): "UInt32", ("i", 8): "Int64", ("u", 8): "UInt64",
                  ("f", 4): "Float32", ("f", 8): "Float64"}
_ZBLOCK = 1 << 16  # vtkZLibDataCompressor block size


class _XMLPiece:
    """Builds one VTK XML file with raw appended (optionally zlib) binary arrays."""

    def __init__(self, compression: bool):
        self.compression = compression
        self.blobs: list[bytes] = []
        self.offset = 0

    def array(self, a: np.ndarray, name: str | None = None) -> str:
        a = np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<"))
        raw = a.tobytes()
        if self.compression:
            # vtkZLibDataCompressor layout: [nblocks, blocksize, last partial size (0: full),
            # compressed sizes...] then the compressed blocks
            full, last = divmod(len(raw), _ZBLOCK)
            nblocks = full + (1 if last else 0)
            parts = [zlib.compress(raw[i * _ZBLOCK:(i + 1) * _ZBLOCK], 1) for i in range(nblocks)]
            header = np.array([nblocks, _ZBLOCK, last] + [len(c) for c in parts], dtype="<u8").tobytes()
            blob = header + b"".join(parts)
        else:
            blob = np.array([len(raw)], dtype="<u8").tobytes() + raw
        ncomp = a.shape[1] if a.ndim == 2 else 1
        attrs = f'type="{_VTK_XML_TYPES[(a.dtype.kind, a.dtype.itemsize)]}"'
        if name is not None:
            attrs += f" Name={quoteattr(name)}"
        if ncomp != 1:
            attrs += f' NumberOfComponents="{ncomp}"'
        tag = f'<DataArray {attrs} format="appended" offset="{self.offset}"/>\n'
        self.blobs.append(blob)
        self.offset += len(blob)
        return tag

    def fields(self, kind: str, data: Mapping[str, np.ndarray]) -> str:
        if not data:
            return f"<{kind}/>\n"
        return f"<{kind}>\n" + "".join(self.array(v, k) for k, v in data.items()) + f"</{kind}>\n"

    def write(self, path: Path, vtk_type: str, body: str) -> None:
        comp = ' compressor="vtkZLibDataCompressor"' if self.compression else ""
        head = (f'<?xml version="1.0"?>\n<VTKFile type="{vtk_type}" version="1.0" byte_order="LittleEndian"'
                f' header_type="UInt64"{comp}>\n<{vtk_type}>\n{body}</{vtk_type}>\n'
                f'<AppendedData encoding="raw">\n_')
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as fh:
            fh.write(head.encode())
            for blob in self.blobs:
                fh.write(blob)
            fh.write(b"\n</AppendedData>\n</VTKFile>\n")
        os.replace(tmp, path)


def _write_vtp(path: Path, p: _Particles, compression: bool) -> None:
    x = _XMLPiece(compression)
    body = (f'<Piece NumberOfPoints="{p.n}" NumberOfVerts="{p.n}" NumberOfLines="0" '
            f'NumberOfStrips="0" NumberOfPolys="0">\n')
    body += x.fields("PointData", p.point_data)
    body += "<CellData/>\n<Points>\n" + x.array(p.points) + "</Points>\n"
    body += ("<Verts>\n" + x.array(np.arange(p.n, dtype=np.int64), "connectivity")
             + x.array(np.arange(1, p.n + 1, dtype=np.int64), "offsets") + "</Verts>\n")
    body += "</Piece>\n"
    x.write(path, "PolyData", body)


def _write_vtu(path: Path, m: _Mesh, compression: bool) -> None:
    x = _XMLPiece(compression)
    body = f'<Piece NumberOfPoints="{m.n_points}" NumberOfCells="{m.n_cells}">\n'
    body += x.fields("PointData", m.point_data)
    body += x.fields("CellData", m.cell_data)
    body += "<Points>\n" + x.array(m.points) + "</Points>\n"
    body += ("<Cells>\n" + x.array(m.cell_nodes, "connectivity") + x.array(m.cell_start[1:], "offsets")
             + x.array(np.full(m.n_cells, VTK_POLYGON, dtype=np.uint8), "types") + "</Cells>\n")
    body += "</Piece>\n"
    x.write(path, "UnstructuredGrid", body)


class _PVDFrames:
    varying = False  # FrameWriter(varying_particles=True) sets it
    def __init__(self, out_dir: Path, path: Path, compression: bool, resume: int | None = None):
        self.out_dir, self.path, self.compression = out_dir, path, compression
        self.frames_dir = out_dir / "frames"
        self.frames_dir.mkdir(exist_ok=True)
        self.entries: list[str] = []
        self._names: dict[str, dict[str, tuple[int, ...]]] = {}
        self.n_particles: int | None = None
        self._conn: tuple[np.ndarray, np.ndarray] | None = None
        if resume:  # a restart: keep the entries of the first frames
            import re

            text = path.read_text(encoding="utf-8") if path.is_file() else ""
            ent = re.findall(r'<DataSet timestep="([^"]+)" part="(\d)" name="\w+" file="frames/\w+_(\d+)\.vt[pu]"/>', text)
            keep = [e for e in re.findall(r"<DataSet [^>]*/>", text) if int(re.search(r"_(\d+)\.vt", e).group(1)) < resume]
            steps = {int(k): float(t) for t, _, k in ent if int(k) < resume}
            if sorted(steps) != list(range(resume)):
                raise ValueError(f"{path}: holds {len(steps)} frames, the checkpoint {resume}")
            self.entries = keep
            parts = {p for _, p, k in ent if int(k) < resume}
            self.resumed = ([steps[k] for k in range(resume)], ("0" in parts, "1" in parts))
        self._write_pvd()

    def _check(self, key: str, data: Mapping[str, np.ndarray]) -> None:
        shapes = {k: v.shape[1:] for k, v in data.items()}
        if key in self._names:
            _check_same_names(key, self._names[key], data)
            for k, sh in shapes.items():
                if self._names[key][k] != sh:
                    raise ValueError(f"{key} array {k!r} changed its number of components: "
                                     f"{self._names[key][k]} -> {sh}")
        else:
            self._names[key] = shapes

    def write(self, step: int, time: float, p: _Particles | None, m: _Mesh | None) -> None:
        # validate the whole frame first
        if p is not None:
            if self.n_particles is not None and p.n != self.n_particles and not self.varying:
                raise ValueError(f"particle count changed within the run: {self.n_particles} -> {p.n}")
            self._check("particle", p.point_data)
        if m is not None:
            if self._conn is not None and not (np.array_equal(m.cell_start, self._conn[0])
                                               and np.array_equal(m.cell_nodes, self._conn[1])):
                raise ValueError("mesh connectivity changed within the run (only points may move)")
            self._check("mesh point", m.point_data)
            self._check("mesh cell", m.cell_data)
        t = repr(time)
        if p is not None:
            self.n_particles = p.n
            rel = f"frames/particles_{step:05d}.vtp"
            _write_vtp(self.out_dir / rel, p, self.compression)
            self.entries.append(f'<DataSet timestep="{t}" part="0" name="particles" file="{rel}"/>')
        if m is not None:
            self._conn = (m.cell_start, m.cell_nodes)
            rel = f"frames/mesh_{step:05d}.vtu"
            _write_vtu(self.out_dir / rel, m, self.compression)
            self.entries.append(f'<DataSet timestep="{t}" part="1" name="mesh" file="{rel}"/>')
        self._write_pvd()

    def _write_pvd(self) -> None:
        text = ('<?xml version="1.0"?>\n<VTKFile type="Collection" version="1.0" byte_order="LittleEndian">\n'
                "<Collection>\n" + "".join(e + "\n" for e in self.entries) + "</Collection>\n</VTKFile>\n")
        _atomic_write_text(self.path, text)

    def close(self) -> None:
        pass


# ----------------------------------------------------------------------------
# summary.json
# ----------------------------------------------------------------------------
def _atomic_write_text(path: Path, text: str, durable: bool = True) -> None:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            if durable:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _jsonable(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (complex, np.complexfloating)):
        raise TypeError(f"complex value {x!r} cannot go into the summary")
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (list, tuple, set, frozenset)):
        return [_jsonable(v) for v in x]
    if isinstance(x, os.PathLike):
        return os.fspath(x)
    if x is None or isinstance(x, str):
        return x
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    raise TypeError(f"value of type {type(x).__name__} cannot go into the summary: {x!r}")


def write_summary(path: Path, summary: dict, durable: bool = True) -> None:
    """Write ``summary`` as indented JSON to ``path`` atomically.

    The text goes to a temporary file in the same directory, is fsync'ed and
    then ``os.replace``'d over ``path``, so a reader never sees half a file.
    numpy scalars and arrays become Python numbers and (nested) lists, tuples
    become lists, Paths become strings, keys become strings.  Non-finite
    floats (NaN, +inf, -inf) are written as JSON ``null`` (strict JSON has no
    NaN); readers should treat null as "not available / not finite". ``durable=False``: no fsync (scratch
    results that are read back at once: the sweep's).
    """
    text = json.dumps(_jsonable(summary), indent=2, allow_nan=False) + "\n"
    _atomic_write_text(Path(path), text, durable)


# ----------------------------------------------------------------------------
# history.csv
# ----------------------------------------------------------------------------
def _csv_cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return "%.9g" % float(v)
    if isinstance(v, np.ndarray) and v.ndim == 0:
        return _csv_cell(v.item())
    return str(v)


class HistoryWriter:
    """``history.csv``: a header line, then one row per :meth:`append`.

    Floats are written with ``%.9g`` (NaN/inf as ``nan``/``inf``, which numpy
    parses back), integers as integers, a missing column as an empty field.
    Every row is flushed, so a killed run keeps its rows.  A key that is not a
    column raises ValueError.  Usable as a context manager.
    """

    def __init__(self, path: Path, columns: Sequence[str], resume_rows: int | None = None):
        self.path = Path(path)
        self.columns = [str(c) for c in columns]
        if len(set(self.columns)) != len(self.columns):
            raise ValueError(f"duplicate history columns: {self.columns}")
        self._colset = set(self.columns)
        if resume_rows is not None:  # a restart: keep the header and the first rows, append after them
            lines = self.path.read_text(encoding="utf-8").splitlines(keepends=True) if self.path.is_file() else []
            if not lines or lines[0].rstrip("\n").split(",") != self.columns or len(lines) < 1 + resume_rows:
                raise ValueError(f"{self.path}: expected the header {','.join(self.columns)} and at least "
                                 f"{resume_rows} rows of the run to continue")
            _atomic_write_text(self.path, "".join(lines[:1 + resume_rows]))
            self._fh: io.TextIOWrapper | None = open(self.path, "a", encoding="utf-8", newline="")
            self._csv = csv.writer(self._fh, lineterminator="\n")
            return
        self._fh = open(self.path, "w", encoding="utf-8", newline="")
        self._csv = csv.writer(self._fh, lineterminator="\n")
        self._csv.writerow(self.columns)
        self._fh.flush()

    def append(self, row: Mapping[str, Any]) -> None:
        if self._fh is None:
            raise ValueError("HistoryWriter is closed")
        extra = [k for k in row if k not in self._colset]
        if extra:
            raise ValueError(f"history row has keys that are not columns: {extra}")
        self._csv.writerow([_csv_cell(row.get(c)) for c in self.columns])
        self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> "HistoryWriter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass
