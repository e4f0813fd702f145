"""Helpers shared by tools/bench_sph.py, bench_neighbors.py and the other benchmarks.

Importing this module
- makes ``warp_impact`` (and its ``warp_impact.kernels``, which lives in the
  top-level ``kernels/`` folder of the checkout) importable when the package
  is not installed, as on the GPU machine (python3.12 + numpy + warp only:
  nothing here imports meshio, h5py or pyvista);
- silences Warp's banner and module-load messages before Warp initialises
  (``wp.config.quiet = True`` in older Warp; Warp 1.19 reads
  ``wp.config.log_level`` instead and ignores ``quiet``), and ``quiet_stdout()``
  sends anything else printed through Python to stderr, so that stdout
  carries the JSON document alone.
"""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

import warp as wp  # noqa: E402

wp.config.quiet = True  # Warp < 1.19
if hasattr(wp, "LOG_WARNING"):
    wp.config.log_level = wp.LOG_WARNING  # Warp >= 1.19: no banner, no "Module ... load" lines

_STDOUT = sys.stdout


def _ensure_package():
    try:
        import warp_impact.kernels  # noqa: F401
        return
    except ImportError:
        pass
    # Not installed: the package from this checkout; kernels/ mapped to warp_impact.kernels as
    # pyproject.toml's package-dir does.
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    for k in [k for k in sys.modules if k == "warp_impact" or k.startswith("warp_impact.")]:
        del sys.modules[k]
    import warp_impact  # noqa: F401

    spec = importlib.util.spec_from_file_location(
        "warp_impact.kernels", ROOT / "kernels" / "__init__.py", submodule_search_locations=[str(ROOT / "kernels")]
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules["warp_impact.kernels"] = mod
    spec.loader.exec_module(mod)
    warp_impact.kernels = mod


_ensure_package()

# The study's Taylor steel (Wilkins & Guinan 1973; EOS: Steinberg (1996) stainless steel 304): the [[material]]
# keys the benchmark scenes share (each adds its source, strength and thermal table).
TAYLOR_STEEL = dict(density=7860.0, shear_modulus=81.4e9,
                    eos={"type": "mie_gruneisen", "c0": 4570.0, "s": 1.49, "gamma0": 1.93})


def rect(ox, oy, lx, ly):
    """A rectangle shape table."""
    return {"type": "rectangle", "origin": [ox, oy], "size": [lx, ly]}


# Peak DRAM bandwidth (bytes/s) by device name. Matched in order; the first hit wins.
PEAK_BANDWIDTH = (
    ("H200", 4.8e12),  # H200 (SXM and NVL): 4.8 TB/s HBM3e
    ("H100 PCIe", 2.0e12),  # H100 PCIe 80 GB: 2.0 TB/s HBM2e
    ("H100 80GB HBM3", 3.35e12),  # H100 SXM5 80 GB: 3.35 TB/s HBM3
    ("H100 SXM", 3.35e12),
)


def resolve_device(name: str | None) -> str:
    wp.init()
    if name in (None, "", "auto"):
        return "cuda:0" if wp.get_cuda_device_count() > 0 else "cpu"
    if name == "cuda":
        name = "cuda:0"
    if name.startswith("cuda") and wp.get_cuda_device_count() == 0:
        raise SystemExit(f"device {name!r} requested but no CUDA device is available")
    if name == "cpu" and not wp.is_cpu_available():
        raise SystemExit("device 'cpu' requested but Warp's CPU backend is not available here")
    return name


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or "CPU"


def device_label(device: str) -> str:
    """'cuda:0 (NVIDIA H100 80GB HBM3)'; 'cpu (<model>, one thread)' (Warp's CPU kernels are single-threaded)."""
    d = wp.get_device(device)
    if d.is_cuda:
        return f"{device} ({d.name})"
    return f"{device} ({_cpu_model()}, one thread)"


def peak_bandwidth(device: str):
    """Peak memory bandwidth in bytes/s from PEAK_BANDWIDTH, or None when the card is not in the table (or a CPU)."""
    d = wp.get_device(device)
    if not d.is_cuda:
        return None
    for key, bw in PEAK_BANDWIDTH:
        if key in d.name:
            return bw
    return None


def device_memory_used_gb(device: str):
    d = wp.get_device(device)
    if not d.is_cuda:
        return None
    return round((d.total_memory - d.free_memory) / 1e9, 3)


def parse_sizes(text: str) -> list[int]:
    try:
        sizes = [int(float(s)) for s in text.split(",") if s.strip()]
    except ValueError:
        raise SystemExit(f"--sizes: expected comma-separated particle counts like 1e4,1e5, got {text!r}") from None
    if not sizes or min(sizes) < 16:
        raise SystemExit(f"--sizes: expected counts of at least 16 particles, got {text!r}")
    return sizes


def neighbour_capacity(h_factor: float) -> int:
    """List capacity as warp_impact.state.build_particles allocates it for h = h_factor * spacing (mirrored)."""
    return max(64, 8 * (int(math.pi * 4.0 * h_factor**2) + 1))


def cell_stats(x, cell: float):
    """(occupied cells, mean candidates per particle) of a square (cubic in 3D) cell grid of size `cell`.

    Candidates of particle i: the particles of the 3x3 (3x3x3) cells around its own cell (itself
    included), what the cell-list fill examines; hash collisions (rare with >= 2n buckets)
    are ignored.
    """
    import itertools

    import numpy as np

    c = np.floor(np.asarray(x, dtype=np.float64) / cell).astype(np.int64)
    c -= c.min(axis=0) - 1
    strides = np.cumprod([1] + [int(c[:, k].max()) + 2 for k in range(c.shape[1] - 1, 0, -1)])[::-1]
    key = c @ strides
    cells, occ = np.unique(key, return_counts=True)
    total = 0
    for d in itertools.product((-1, 0, 1), repeat=c.shape[1]):
        q = cells + int(np.dot(d, strides))
        pos = np.clip(np.searchsorted(cells, q), 0, len(cells) - 1)
        hit = cells[pos] == q
        total += int((occ * np.where(hit, occ[pos], 0)).sum())
    return int(len(cells)), total / len(x)


def quiet_stdout():
    """Context manager: Python-level prints go to stderr while the benchmark runs."""
    import contextlib

    return contextlib.redirect_stdout(sys.stderr)


def emit(doc: dict, out: str | None):
    """The JSON document on the real stdout (and in `out`)."""
    text = json.dumps(doc, indent=2)
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(text + "\n")
    _STDOUT.write(text + "\n")
    _STDOUT.flush()


def log(msg: str):
    """Progress on stderr (stdout carries the JSON only)."""
    print(msg, file=sys.stderr, flush=True)



# -- measured DRAM bytes: Nsight Compute (ncu), where the machine has it --------------------------------------
NCU_METRICS = ("dram__bytes_read.sum", "dram__bytes_write.sum")
_UNITS = {"byte": 1.0, "kbyte": 1e3, "mbyte": 1e6, "gbyte": 1e9, "tbyte": 1e12,
          "kibyte": 1024.0, "mibyte": 1024.0**2, "gibyte": 1024.0**3}


def find_ncu():
    """The ncu executable (PATH, then the usual install folders), or None."""
    import glob
    import os
    import shutil

    for c in [shutil.which("ncu"), *sorted(glob.glob("/opt/nvidia/nsight-compute/*/ncu"), reverse=True),
              "/usr/local/cuda/bin/ncu"]:
        if c and os.path.isfile(c) and os.access(c, os.X_OK):
            return c
    return None


def profiled(device):
    """Context manager: cuProfilerStart / cuProfilerStop around the block (ncu --profile-from-start off counts
    only the kernels launched inside); a no-op where the driver library is not found."""
    import contextlib
    import ctypes

    @contextlib.contextmanager
    def block():
        try:
            lib = ctypes.CDLL("libcuda.so.1")
        except OSError:
            lib = None
        wp.synchronize_device(device)
        wp.get_device(device).make_current()
        if lib is not None:
            lib.cuProfilerStart()
        try:
            yield
        finally:
            wp.synchronize_device(device)
            if lib is not None:
                lib.cuProfilerStop()
    return block()


def kernel_label(name: str) -> str:
    """A Warp kernel's name as ncu prints it ('forces_1a2b3c4_cuda_kernel_forward') back to 'forces'; other
    kernels (the sort's, the HashGrid's) by their name up to the template arguments."""
    import re

    m = re.match(r"^(\w+?)_[0-9a-f]{6,}_cuda_kernel_forward", name)
    if m:
        return m.group(1)
    return name.split("(")[0].split("<")[0].strip()[:80]


def ncu_dram(cmd: list, timeout: float) -> dict:
    """Runs cmd under ncu (DRAM bytes read and written of every kernel launched in its profiled range) and
    returns {"status": "ok", "read", "write", "kernels", "by_kernel": {label: bytes}}; else {"status": why}
    (ncu not found, ncu failing, no kernel counted): the caller's run goes on either way."""
    import csv
    import io
    import subprocess

    ncu = find_ncu()
    if ncu is None:
        return {"status": "not available"}
    full = [ncu, "--profile-from-start", "off", "--metrics", ",".join(NCU_METRICS), "--csv", "--page", "details",
            "--print-units", "base", *cmd]
    try:
        done = subprocess.run(full, capture_output=True, text=True, timeout=timeout)
    except (OSError, subprocess.SubprocessError) as e:
        return {"status": f"failed: {type(e).__name__}: {e}"[:300], "ncu": ncu}
    lines = [ln for ln in done.stdout.splitlines() if not ln.startswith("==")]
    start = next((k for k, ln in enumerate(lines) if ln.startswith('"ID"')), None)
    if done.returncode != 0 or start is None:
        tail = (done.stderr.strip().splitlines() or done.stdout.strip().splitlines() or [""])[-3:]
        return {"status": f"failed: ncu exit {done.returncode}: {' | '.join(tail)}"[:400], "ncu": ncu}
    read = write = 0.0
    by_kernel, ids = {}, set()
    for row in csv.DictReader(io.StringIO("\n".join(lines[start:]))):
        metric = row.get("Metric Name")
        if metric not in NCU_METRICS:
            continue
        try:
            value = float(row["Metric Value"].replace(",", "")) * _UNITS.get(row.get("Metric Unit", "byte").lower(), 1.0)
        except (KeyError, ValueError):
            continue
        ids.add(row.get("ID"))
        label = kernel_label(row.get("Kernel Name", "?"))
        by_kernel[label] = by_kernel.get(label, 0.0) + value
        if metric == NCU_METRICS[0]:
            read += value
        else:
            write += value
    if not ids:
        return {"status": "failed: ncu counted no kernel", "ncu": ncu}
    return {"status": "ok", "ncu": ncu, "read": read, "write": write, "kernels": len(ids), "by_kernel": by_kernel}
