"""warp_impact.output: frames read back with VTK's own readers, summary.json, history.csv.

Fast, no Warp.  VTKHDF files are read with vtk.vtkHDFReader (pyvista 0.49
cannot wrap a vtkPartitionedDataSetCollection, so the collection is walked
with vtk and each partition wrapped with pyvista); .pvd with pyvista's PVDReader.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from warp_impact.output import VTK_POLYGON, FrameWriter, HistoryWriter, write_summary

pv = pytest.importorskip("pyvista")
vtk = pytest.importorskip("vtk")
pytest.importorskip("h5py")

N = 50
FORMATS = ["vtkhdf", "pvd"]


# ----------------------------------------------------------------------------
# scene: moving particles + a triangle, a quad and a pentagon sharing nodes
# ----------------------------------------------------------------------------
MESH_POINTS = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [0.0, 1.0], [1.0, 1.0],
                        [2.0, 1.0], [3.0, 0.5], [1.5, 2.0]])
CELL_START = np.array([0, 3, 7, 12])                       # 3, 4, 5 nodes
CELL_NODES = np.array([0, 1, 3,  1, 2, 5, 4,  2, 6, 5, 7, 4])
CELL_LISTS = [[0, 1, 3], [1, 2, 5, 4], [2, 6, 5, 7, 4]]
TIMES = [0.0, 1.25e-6, 3.0e-6]


def make_frames(n_frames: int = 3, seed: int = 1, n: int = N):
    rng = np.random.default_rng(seed)
    base = rng.random((n, 2))
    frames = []
    for k in range(n_frames):
        vel = rng.normal(size=(n, 2))
        particles = {
            "points": base + 0.01 * k * vel,                      # float64
            "data": {
                "density": 7850.0 + rng.random(n),                # float64 scalar
                "temperature": (293.0 + rng.random(n)).astype(np.float32),  # float32 scalar
                "velocity": vel,                                  # float64 2-vector
                "force": rng.normal(size=(n, 2)).astype(np.float32),  # float32 2-vector
                "body": np.full(n, 3, dtype=np.int32),            # int32
                "stress": rng.normal(size=(n, 4)),                # 4 components kept
            },
        }
        mesh = {
            "points": MESH_POINTS + 0.1 * k * np.array([1.0, -0.5]),
            "cell_start": CELL_START,
            "cell_nodes": CELL_NODES,
            "point_data": {"displacement": rng.normal(size=(8, 2)),
                           "temperature": rng.random(8).astype(np.float32)},
            "cell_data": {"pressure": rng.normal(size=3) * 1e9,
                          "plastic_strain": rng.random(3).astype(np.float32)},
        }
        frames.append((TIMES[k] if k < len(TIMES) else 1e-6 * (k + 1), particles, mesh))
    return frames


def expected_array(a):
    """What the file should hold: 2-vectors padded with z = 0, dtype kept."""
    a = np.asarray(a)
    if a.ndim == 2 and a.shape[1] == 2:
        return np.column_stack([a, np.zeros(len(a), dtype=a.dtype)])
    return a


# ----------------------------------------------------------------------------
# readers
# ----------------------------------------------------------------------------
def read_vtkhdf(path: Path):
    """(times, [ {block name: pyvista dataset} per step ]) via vtkHDFReader."""
    sddp = vtk.vtkStreamingDemandDrivenPipeline
    reader = vtk.vtkHDFReader()
    reader.SetFileName(str(path))
    reader.UpdateInformation()
    times = reader.GetOutputInformation(0).Get(sddp.TIME_STEPS())
    times = list(times) if times is not None else []
    # vtkHDFReader 9.7 quirk (composite types): a second UpdateInformation re-runs only
    # RequestDataObject, which resets NumberOfSteps to 1 and pins every UpdateTimeStep to
    # step 0 (GetNumberOfSteps() is unreliable for the same reason).  Modified() makes the
    # next update re-run RequestInformation too.
    reader.Modified()
    steps = []
    for k in range(max(1, len(times))):
        if times:
            reader.UpdateTimeStep(times[k])
        else:
            reader.Update()
        pdc = reader.GetOutputDataObject(0)
        assert pdc.IsA("vtkPartitionedDataSetCollection")
        if times:
            assert pdc.GetInformation().Get(vtk.vtkDataObject.DATA_TIME_STEP()) == times[k]
        blocks = {}
        for i in range(pdc.GetNumberOfPartitionedDataSets()):
            name = pdc.GetMetaData(i).Get(vtk.vtkCompositeDataSet.NAME())
            assert pdc.GetNumberOfPartitions(i) == 1
            ds = pdc.GetPartition(i, 0)
            copy = ds.NewInstance()
            copy.DeepCopy(ds)  # the reader reuses its output
            blocks[name] = pv.wrap(copy)
        steps.append(blocks)
    return times, steps


def read_pvd(path: Path):
    reader = pv.get_reader(str(path))
    times = list(reader.time_values)
    steps = []
    for t in times:
        reader.set_active_time_value(t)
        mb = reader.read()
        steps.append([mb[i] for i in range(mb.n_blocks)])
    return times, steps


def read_frames(fmt: str, out: Path, has_particles=True, has_mesh=True):
    """Normalised to (times, [ {"particles": ds, "mesh": ds} ])."""
    if fmt == "vtkhdf":
        times, steps = read_vtkhdf(out / "frames.vtkhdf")
        return times, steps
    times, steps = read_pvd(out / "frames.pvd")
    names = [n for n, present in (("particles", has_particles), ("mesh", has_mesh)) if present]
    return times, [dict(zip(names, blocks, strict=True)) for blocks in steps]


# ----------------------------------------------------------------------------
# checks
# ----------------------------------------------------------------------------
def assert_array_exact(got, want, what):
    want = expected_array(want)
    got = np.asarray(got)
    assert got.dtype == want.dtype, f"{what}: dtype {got.dtype} != {want.dtype}"
    assert got.shape == want.shape, f"{what}: shape {got.shape} != {want.shape}"
    np.testing.assert_array_equal(got, want, err_msg=what)


def assert_points(ds, pts2, what):
    pts = np.asarray(ds.points)
    assert pts.shape == (len(pts2), 3), what
    assert pts.dtype == np.asarray(pts2).dtype, what
    np.testing.assert_array_equal(pts[:, :2], pts2, err_msg=what)
    assert np.all(pts[:, 2] == 0.0), what


def check_particles(ds, particles, what):
    n = len(particles["points"])
    assert isinstance(ds, pv.PolyData), what
    assert_points(ds, particles["points"], what)
    assert ds.n_verts == n and ds.n_cells == n, what  # one vertex cell per particle
    np.testing.assert_array_equal(ds.verts, np.column_stack([np.ones(n, int), np.arange(n)]).ravel())
    assert sorted(ds.point_data.keys()) == sorted(particles["data"]), what
    for name, values in particles["data"].items():
        assert_array_exact(ds.point_data[name], values, f"{what} {name}")


def check_mesh(ds, mesh, what):
    assert isinstance(ds, pv.UnstructuredGrid), what
    assert_points(ds, mesh["points"], what)
    assert ds.n_cells == 3, what
    assert np.all(ds.celltypes == VTK_POLYGON), what
    for c, nodes in enumerate(CELL_LISTS):
        assert list(ds.get_cell(c).point_ids) == nodes, f"{what} cell {c}"
    assert sorted(ds.point_data.keys()) == sorted(mesh["point_data"]), what
    assert sorted(ds.cell_data.keys()) == sorted(mesh["cell_data"]), what
    for name, values in mesh["point_data"].items():
        assert_array_exact(ds.point_data[name], values, f"{what} point {name}")
    for name, values in mesh["cell_data"].items():
        assert_array_exact(ds.cell_data[name], values, f"{what} cell {name}")


def check_run(fmt, out, frames, has_particles=True, has_mesh=True):
    times, steps = read_frames(fmt, out, has_particles, has_mesh)
    if fmt == "vtkhdf" and len(frames) == 1:
        # vtkHDFReader calls a file temporal only from 2 steps on; the time is in the file
        import h5py

        assert times == []
        with h5py.File(out / "frames.vtkhdf", "r", locking=False) as f:
            for name in ("particles", "mesh")[0 if has_particles else 1:2 if has_mesh else 1]:
                assert list(f[f"VTKHDF/{name}/Steps/Values"][:]) == [frames[0][0]]
    else:
        assert times == [t for t, _, _ in frames]
    assert len(steps) == len(frames)
    for k, ((_, particles, mesh), blocks) in enumerate(zip(frames, steps)):
        want = {"particles"} if has_particles else set()
        want |= {"mesh"} if has_mesh else set()
        assert set(blocks) == want
        if has_particles:
            check_particles(blocks["particles"], particles, f"{fmt} step {k} particles")
        if has_mesh:
            check_mesh(blocks["mesh"], mesh, f"{fmt} step {k} mesh")


# ----------------------------------------------------------------------------
# frame tests
# ----------------------------------------------------------------------------
@pytest.mark.parametrize("compression", [True, False])
@pytest.mark.parametrize("fmt", FORMATS)
def test_frames_round_trip(tmp_path, fmt, compression):
    frames = make_frames(3)
    with FrameWriter(tmp_path, fmt=fmt, compression=compression) as w:
        for t, p, m in frames:
            w.write(t, p, m)
        assert w.n_frames == 3
    assert w.path == tmp_path / ("frames.vtkhdf" if fmt == "vtkhdf" else "frames.pvd")
    check_run(fmt, tmp_path, frames)
    if fmt == "pvd":
        names = sorted(p.name for p in (tmp_path / "frames").iterdir())
        assert names == [f"{b}_{k:05d}.{e}" for b, e in (("mesh", "vtu"), ("particles", "vtp")) for k in range(3)]


@pytest.mark.parametrize("compression", [True, False])
def test_vtkhdf_many_chunks_per_frame(tmp_path, monkeypatch, compression):
    """Frames spanning several chunks, with a partial edge chunk and a gap before the next frame."""
    import h5py

    import warp_impact.output as output

    monkeypatch.setattr(output, "_CHUNK_BYTES", 256)
    n = 53
    frames = [(t, p, None) for t, p, _ in make_frames(4, seed=5, n=n)]
    with FrameWriter(tmp_path, compression=compression) as w:
        for frame in frames:
            w.write(*frame)
    check_run("vtkhdf", tmp_path, frames, has_mesh=False)
    with h5py.File(tmp_path / "frames.vtkhdf", "r") as f:
        pts = f["VTKHDF/particles/Points"]
        assert pts.chunks == (9, 3)  # 256 B -> 10 rows max -> 6 chunks of 9 rows for 53 points
        offs = f["VTKHDF/particles/Steps/PointOffsets"][:]
        if compression:
            assert pts.compression == "gzip" and pts.shuffle
            np.testing.assert_array_equal(offs, np.arange(4) * 54)  # frames start on a chunk
        else:
            np.testing.assert_array_equal(offs, np.arange(4) * n)


def test_vtkhdf_layout(tmp_path):
    """Static connectivity is stored once; points and data are appended per frame."""
    import h5py

    frames = make_frames(3)
    with FrameWriter(tmp_path) as w:
        for t, p, m in frames:
            w.write(t, p, m)
    with h5py.File(tmp_path / "frames.vtkhdf", "r") as f:
        root = f["VTKHDF"]
        assert root.attrs["Type"] == b"PartitionedDataSetCollection"
        assert list(root) == ["Assembly", "particles", "mesh"]
        assert [root["Assembly"].get(n, getlink=True).path for n in root["Assembly"]] == [
            "/VTKHDF/particles", "/VTKHDF/mesh"]
        p, m = root["particles"], root["mesh"]
        assert p.attrs["Type"] == b"PolyData" and m.attrs["Type"] == b"UnstructuredGrid"
        assert (p.attrs["Index"], m.attrs["Index"]) == (0, 1)
        assert p["Points"].shape == (3 * N, 3) and p["Points"].maxshape == (None, 3)
        assert p["Vertices/Connectivity"].shape == (N,)
        assert m["Connectivity"].shape == (12,) and m["Points"].shape == (24, 3)
        assert m["PointData/temperature"].dtype == np.float32
        for blk, n in ((p, N), (m, 8)):
            s = blk["Steps"]
            assert s.attrs["NSteps"] == 3
            np.testing.assert_array_equal(s["Values"][:], TIMES)
            np.testing.assert_array_equal(s["PointOffsets"][:], [0, n, 2 * n])
            np.testing.assert_array_equal(s["PartOffsets"][:], 0)
            assert not s["CellOffsets"][:].any() and not s["ConnectivityIdOffsets"][:].any()
        np.testing.assert_array_equal(m["Steps/CellDataOffsets/pressure"][:], [0, 3, 6])


@pytest.mark.parametrize("fmt", FORMATS)
def test_readable_before_close(tmp_path, fmt):
    """Frames are flushed: readable after each write while the writer is still open."""
    frames = make_frames(2)
    w = FrameWriter(tmp_path, fmt=fmt)
    w.write(*frames[0])
    check_run(fmt, tmp_path, frames[:1])
    w.write(*frames[1])
    check_run(fmt, tmp_path, frames)
    w.close()
    check_run(fmt, tmp_path, frames)


@pytest.mark.parametrize("fmt", FORMATS)
def test_killed_run_keeps_frames(tmp_path, fmt):
    """A process that dies (os._exit, nothing closed) leaves its frames readable."""
    script = textwrap.dedent(f"""
        import os, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_output import make_frames
        from warp_impact.output import FrameWriter
        w = FrameWriter({str(tmp_path)!r}, fmt={fmt!r})
        for frame in make_frames(2):
            w.write(*frame)
        os._exit(3)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert proc.returncode == 3, proc.stderr
    check_run(fmt, tmp_path, make_frames(2))


@pytest.mark.parametrize("fmt", FORMATS)
def test_particles_only(tmp_path, fmt):
    frames = [(t, p, None) for t, p, _ in make_frames(3)]
    with FrameWriter(tmp_path, fmt=fmt) as w:
        for frame in frames:
            w.write(*frame)
    check_run(fmt, tmp_path, frames, has_mesh=False)


@pytest.mark.parametrize("fmt", FORMATS)
def test_mesh_only(tmp_path, fmt):
    frames = make_frames(3)
    with FrameWriter(tmp_path, fmt=fmt) as w:
        for t, _, m in frames:
            w.write(t, None, m)
    check_run(fmt, tmp_path, frames, has_particles=False)


def test_mesh_only_with_empty_particles(tmp_path):
    """particles with N = 0 count as no particle block."""
    frames = make_frames(2)
    empty = {"points": np.zeros((0, 2)), "data": {"density": np.zeros(0)}}
    with FrameWriter(tmp_path) as w:
        for t, _, m in frames:
            w.write(t, empty, m)
    check_run("vtkhdf", tmp_path, frames, has_particles=False)


@pytest.mark.parametrize("fmt", FORMATS)
def test_no_blocks_at_all(tmp_path, fmt):
    """Never written, or frames with neither particles nor mesh: still a valid file."""
    FrameWriter(tmp_path / "never", fmt=fmt).close()
    with FrameWriter(tmp_path / "neither", fmt=fmt) as w:
        w.write(0.0, None)
        w.write(1.0, None, None)
    for sub in ("never", "neither"):
        if fmt == "vtkhdf":
            times, steps = read_vtkhdf(tmp_path / sub / "frames.vtkhdf")
            assert steps == [{}]
            assert times == []
        else:  # pyvista's PVDReader cannot open an empty collection; ParaView can
            root = ET.parse(tmp_path / sub / "frames.pvd").getroot()
            assert root.get("type") == "Collection"
            assert [c.tag for c in root] == ["Collection"] and len(root[0]) == 0


@pytest.mark.parametrize("fmt", FORMATS)
def test_frame_writer_rejects_changes(tmp_path, fmt):
    """Each bad frame raises before anything is written; the run goes on."""
    (t0, p0, m0), (t1, p1, m1), (t2, p2, m2) = make_frames(3)
    p_short = {"points": p1["points"][:-1], "data": {k: v[:-1] for k, v in p1["data"].items()}}
    p_vec = {"points": p1["points"], "data": dict(p1["data"], density=np.ones((N, 2)))}
    bad = [
        ((t0 - 1e-12, p1, m1), "decrease"),
        ((-1.0, p1, m1), "decrease"),
        ((t1, p_short, m1), "particle count"),
        ((t1, p1, dict(m1, cell_nodes=CELL_NODES[::-1].copy())), "connectivity"),
        ((t1, p1, dict(m1, cell_start=np.array([0, 4, 8, 12]))), "connectivity"),
        ((t1, p1, None), "blocks present"),
        ((t1, None, m1), "blocks present"),
        ((t1, {"points": p1["points"], "data": {"density": p1["data"]["density"]}}, m1), "arrays changed"),
        ((t1, p_vec, m1), "number of components"),
        ((t1, p1, dict(m1, cell_data={"pressure": np.ones(3)})), "arrays changed"),
        ((t1, {"points": p1["points"], "data": {"x": np.zeros(3)}}, m1), "expected 50 tuples"),
        ((t1, {"points": p1["points"][:, :1]}, m1), "shape"),
        ((t1, p1, dict(m1, cell_nodes=CELL_NODES + 5)), "does not exist"),
        ((float("nan"), p1, m1), "finite"),
    ]
    with FrameWriter(tmp_path, fmt) as w:
        w.write(t0, p0, m0)
        for frame, msg in bad:
            with pytest.raises(ValueError, match=msg):
                w.write(*frame)
        w.write(t1, p1, m1)
        w.write(t2, p2, m2)
    check_run(fmt, tmp_path, [(t0, p0, m0), (t1, p1, m1), (t2, p2, m2)])
    if fmt == "vtkhdf":
        import h5py

        with h5py.File(tmp_path / "frames.vtkhdf", "r") as f:  # nothing orphaned
            assert f["VTKHDF/particles/Points"].shape == (3 * N, 3)
            assert f["VTKHDF/mesh/CellData/pressure"].shape == (9,)
    with pytest.raises(ValueError, match="unknown frame format"):
        FrameWriter(tmp_path, fmt="xdmf")


@pytest.mark.parametrize("fmt", FORMATS)
def test_repeated_time_is_accepted(tmp_path, fmt):
    """A last frame at the time of the previous one (the runner's frame at a fault)."""
    (t0, p0, m0), (t1, p1, m1), _ = make_frames(3)
    with FrameWriter(tmp_path, fmt) as w:
        w.write(t0, p0, m0)
        w.write(t1, p1, m1)
        w.write(t1, p0, m0)
        assert w.times == [t0, t1, t1]
    if fmt == "vtkhdf":
        import h5py

        with h5py.File(tmp_path / "frames.vtkhdf", "r") as f:
            np.testing.assert_array_equal(f["VTKHDF/particles/Steps/Values"][:], [t0, t1, t1])
        times, steps = read_vtkhdf(tmp_path / "frames.vtkhdf")
        assert times == [t0, t1, t1]
        check_particles(steps[2]["particles"], p0, "repeated time")  # selecting t1 gives the later
    else:
        times, steps = read_pvd(tmp_path / "frames.pvd")
        assert times == [t0, t1]  # pyvista's PVDReader groups datasets by time
        assert len(steps[1]) == 4  # both frames' blocks at t1


def test_pvd_path_works_without_h5py(tmp_path):
    script = textwrap.dedent(f"""
        import sys
        sys.modules["h5py"] = None          # import h5py now fails
        import numpy as np
        from warp_impact.output import FrameWriter, HistoryWriter, write_summary
        with FrameWriter({str(tmp_path)!r}, fmt="pvd") as w:
            w.write(0.0, {{"points": np.zeros((3, 2)), "data": {{"a": np.arange(3.0)}}}})
        try:
            FrameWriter({str(tmp_path)!r}, fmt="vtkhdf")
        except ImportError:
            print("vtkhdf needs h5py")
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "vtkhdf needs h5py" in proc.stdout
    times, steps = read_pvd(tmp_path / "frames.pvd")
    assert times == [0.0] and steps[0][0].n_points == 3


# ----------------------------------------------------------------------------
# summary.json
# ----------------------------------------------------------------------------
def test_write_summary_round_trip(tmp_path):
    path = tmp_path / "summary.json"
    summary = {
        "scene": "taylor_steel", "device": "cpu", "precision": "float64",
        "end_time": np.float64(8e-5), "steps": np.int64(7421), "wall_time_s": 3.2,
        "counts": {"particles": np.int32(2480), "nodes": 0, "cells": 0},
        "throughput": {"particle_steps_per_s": np.float32(5.5e6), "cell_steps_per_s": 0.0},
        "energy_error": float("nan"), "momentum_error": np.float64(np.inf),
        "ok": np.bool_(True),
        "bodies": {"bar": {"x_min": np.float32(0.0), "momentum": np.array([0.01, -0.0]),
                           "grid": np.arange(4).reshape(2, 2), "peak": -np.inf,
                           "bounds": (np.float64(1.5), 2)}},
        "out": tmp_path,
    }
    write_summary(path, summary)
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text and "\n  " in text  # strict JSON, indented
    back = json.loads(text)
    assert back["steps"] == 7421 and isinstance(back["steps"], int)
    assert back["end_time"] == 8e-5
    assert back["counts"] == {"particles": 2480, "nodes": 0, "cells": 0}
    assert back["throughput"]["particle_steps_per_s"] == float(np.float32(5.5e6))
    assert back["energy_error"] is None and back["momentum_error"] is None
    assert back["ok"] is True
    assert back["bodies"]["bar"] == {"x_min": 0.0, "momentum": [0.01, -0.0], "grid": [[0, 1], [2, 3]],
                                     "peak": None, "bounds": [1.5, 2]}
    assert back["out"] == str(tmp_path)
    # atomic: rewriting leaves no temporary file behind
    write_summary(path, {"scene": "again"})
    assert json.loads(path.read_text()) == {"scene": "again"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_write_summary_rejects_unknown_types_and_keeps_old_file(tmp_path):
    path = tmp_path / "summary.json"
    write_summary(path, {"a": 1})
    with pytest.raises(TypeError):
        write_summary(path, {"a": object()})
    assert json.loads(path.read_text()) == {"a": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


# ----------------------------------------------------------------------------
# history.csv
# ----------------------------------------------------------------------------
COLUMNS = ["time", "dt", "kinetic", "internal", "plastic_work", "heat", "total", "px", "py",
           "max_temperature", "step"]


def history_rows(n=5):
    rng = np.random.default_rng(2)
    rows = []
    for i in range(n):
        rows.append({"time": np.float64(i * 1.234567890123e-7), "dt": 1.234567890123e-7,
                     "kinetic": float(rng.random() * 1e3), "internal": np.float32(rng.random()),
                     "plastic_work": 0.0, "heat": -1.5e-12, "total": float("nan") if i == 2 else 1.0,
                     "px": np.float64(rng.normal()), "py": -0.0, "max_temperature": 293.15 + i,
                     "step": np.int64(10 * i)})
    return rows


def test_history_round_trip(tmp_path):
    path = tmp_path / "history.csv"
    rows = history_rows()
    with HistoryWriter(path, COLUMNS) as h:
        for r in rows:
            h.append(r)
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(COLUMNS) and len(lines) == 1 + len(rows)
    assert lines[1].split(",")[1] == "%.9g" % 1.234567890123e-7
    # numpy
    arr = np.genfromtxt(path, delimiter=",", names=True)
    assert arr.dtype.names == tuple(COLUMNS) and arr.shape == (len(rows),)
    for c in COLUMNS:
        want = np.array([float("%.9g" % float(r[c])) for r in rows])
        np.testing.assert_array_equal(arr[c], want, err_msg=c)
    assert np.isnan(arr["total"][2])
    # physics: the file's 9 significant digits (%.9g rounds to 5e-9 relative)
    np.testing.assert_allclose(arr["kinetic"], [r["kinetic"] for r in rows], rtol=1e-8)
    # csv
    with open(path, newline="") as fh:
        back = list(csv.DictReader(fh))
    assert [int(r["step"]) for r in back] == [10 * i for i in range(len(rows))]
    assert back[0]["time"] == "0" and math.isnan(float(back[2]["total"]))


def test_history_rows_survive_a_killed_run(tmp_path):
    path = tmp_path / "history.csv"
    script = textwrap.dedent(f"""
        import os
        from warp_impact.output import HistoryWriter
        h = HistoryWriter({str(path)!r}, ["time", "dt"])
        for i in range(3):
            h.append({{"time": i * 0.5, "dt": 0.5}})
        os._exit(1)
    """)
    subprocess.run([sys.executable, "-c", script], check=False)
    arr = np.genfromtxt(path, delimiter=",", names=True)
    np.testing.assert_array_equal(arr["time"], [0.0, 0.5, 1.0])


def test_history_missing_and_unknown_columns(tmp_path):
    path = tmp_path / "history.csv"
    h = HistoryWriter(path, ["time", "dt", "kinetic"])
    h.append({"time": 1.0, "dt": 0.1})            # missing column: empty field
    with pytest.raises(ValueError, match="not columns"):
        h.append({"time": 2.0, "typo": 1.0})
    # readable before close (flushed)
    assert path.read_text().splitlines() == ["time,dt,kinetic", "1,0.1,"]
    h.close()
    arr = np.genfromtxt(path, delimiter=",", names=True)
    assert arr["time"] == 1.0 and np.isnan(arr["kinetic"])
    with pytest.raises(ValueError, match="duplicate"):
        HistoryWriter(tmp_path / "x.csv", ["a", "a"])


@pytest.mark.parametrize("fmt", FORMATS)
def test_varying_particle_count_reads_back(tmp_path, fmt):
    """FrameWriter(varying_particles=True) (a coating's stream inserts particles between frames): each frame
    keeps its own particle count, points, vertices and data, read back by VTK's readers exactly (float64
    points, one vertex per particle), with a mesh block alongside; without the flag a change is refused."""
    counts = (3, 7, 5)
    frames = [(t, make_frames(1, seed=k, n=n)[0][1], make_frames(1, seed=k)[0][2])
              for k, (t, n) in enumerate(zip(TIMES, counts))]
    out = tmp_path / fmt
    with FrameWriter(out, fmt, varying_particles=True) as w:
        for t, p, m in frames:
            w.write(t, p, m)
    times, steps = read_frames(fmt, out)
    assert times == pytest.approx(TIMES, rel=0, abs=0)
    for (t, p, m), blocks in zip(frames, steps):
        ds = blocks["particles"]
        assert ds.n_points == len(p["points"]) and ds.n_verts == len(p["points"])
        np.testing.assert_array_equal(np.asarray(ds.verts).reshape(-1, 2), [[1, i] for i in range(ds.n_points)])
        np.testing.assert_array_equal(np.asarray(ds.points), expected_array(p["points"]))
        np.testing.assert_array_equal(np.asarray(ds.point_data["density"]), p["data"]["density"])
        np.testing.assert_array_equal(np.asarray(blocks["mesh"].points), expected_array(m["points"]))
    with pytest.raises(ValueError, match="particle count changed"):
        with FrameWriter(tmp_path / "fixed", fmt) as w:
            for t, p, m in frames:
                w.write(t, p, m)
