"""Parameter sweeps: a base scene x a grid x zipped lists of overrides, run in-process or on dask.distributed.

Sweep file (TOML; docs/sweeps.md)::

    [sweep]
    base = "coating_particle.toml"   # scene file, relative to the sweep file (required)
    name = "copper_speeds"           # default: the sweep file's stem
    out = "out/copper_speeds"        # default: out/<name>; --out wins
    device = "cpu"                   # default: each scene's [scene] device; --device wins
    batch = 8                        # slots: cases advanced together, streamed (warp_impact/batch.py); --batch wins

    [grid]                           # every combination (the first key varies slowest)
    "body.p.velocity" = [[-300.0, 0.0], [-500.0, 0.0]]
    "body.p.temperature" = [600.0, 900.0]

    [zip]                            # lists of one length, taken position by position, crossed with the grid
    "body.p.shape.radius" = [5e-6, 10e-6]
    "body.p.spacing" = [0.5e-6, 1e-6]

    [set]                            # the same overrides for every case
    "scene.end_time" = 5e-9

    [metrics]
    particle = "p"                   # default: the scene's only body
    substrate = "s"                  # optional; without it the scene needs a rigid_wall
    normal = [0.0, 1.0, 0.0]         # optional: the target's outward normal (default: the wall's, else the
                                     # particle's approach direction; an oblique impact on a substrate needs it)

Keys are ``--set`` paths (scene.py). A quoted dotted key is one whole path and
its value is used as it is (a table replaces the table); unquoted nested keys
(``[grid.body.p]``) are walked down to their values. Every case's scene is
validated before anything runs (SceneError, one line, naming the sweep file and
the case). Every case runs with ``output.every = 0`` (no frames; rerun one case
with ``warp-impact run BASE --set ...`` from its row to get them).

Layout of the out dir: ``sweep.json`` (the cases), ``cases/<id>/`` (summary.json,
history.csv, metrics.json of each finished case), ``results.csv`` and
``results.h5`` (one row per finished case, in case order). A case's id hashes
its resolved scene (its physics, not the output dir), so a rerun skips finished
cases. Cases run in a scratch folder and return their results to this process,
which commits each one atomically (a temporary folder renamed into
``cases/<id>``); a case killed mid-run leaves nothing and is run again.
``results.*`` are rebuilt from ``cases/`` (written to a temporary file, then
renamed), so they never hold a half-written row.

Batches (``batch`` = N > 1): the cases of one structure (warp_impact/batch.py),
in order of their stream keys and estimated step counts, are streamed through N
slots of one solver (runner.run_scenes slots: a finished case's slot takes the
next waiting case of its stream key); in-process one call streams them all and
commits each case as it finishes (a killed sweep keeps them), on dask a task
streams a chunk of up to STREAM_TASK x N cases and returns them. Each case's
results are exactly those of its run alone.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import shutil
import signal
import socket
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .scene import SceneError, _show, parse_scene_dict, scene_to_dict, tomllib

TABLES = {"sweep": ("base", "name", "out", "device", "batch"), "grid": None, "zip": None, "set": None,
          "metrics": ("particle", "substrate", "normal")}
FORCED = ("output.every=0",)  # frames are not kept in sweeps
KILL_ENV = "WARP_IMPACT_SWEEP_KILL_ONCE"  # test hook: "INDEX:MARKER" kills the process running case INDEX once
TIMING_COLUMNS = ("wall_time_s", "case_time_s", "worker")
GPUS_ENV = "WARP_IMPACT_GPUS"  # the GPUs local workers are pinned to, e.g. "0,1" (default: every CUDA device)
PIN_ENV = "CUDA_VISIBLE_DEVICES"  # a pinned worker sees its one GPU as cuda:0
PINNED_ENV = "WARP_IMPACT_PINNED_GPU"  # set in a pinned worker: its GPU (rows name it with the worker)


@dataclass
class Case:
    index: int
    id: str
    params: dict            # path -> value (from [grid] and [zip])
    overrides: list         # --set strings, [set] first
    scene: Any = field(default=None, repr=False, compare=False)  # the validated scene (for batching)


@dataclass
class Sweep:
    path: str
    name: str
    base: Path
    base_data: dict
    out: str
    device: str | None
    particle: str
    substrate: str | None
    params: list            # the varied paths, in column order
    cases: list = field(default_factory=list)
    batch: int | str = 1    # cases per batch (1: one by one; "auto": auto_batch)
    normal: list | None = None  # [metrics] normal: the target's outward normal (metrics.impact_normal)


# --------------------------------------------------------------------------- the sweep file

def toml_value(v: Any) -> str:
    """A TOML value's text, read back by scene.py's --set parser to the same value."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if v != v else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"not a TOML value: {v!r}")


def _paths(table: dict, prefix: str = "") -> dict:
    """Nested keys -> dotted paths; a key that holds a dot is a whole path (its value is kept as it is)."""
    out = {}
    for k, v in table.items():
        path = f"{prefix}{k}"
        if isinstance(v, dict) and "." not in k:
            out.update(_paths(v, path + "."))
        else:
            out[path] = v
    return out


def load_sweep(path: str | Path, out: str | None = None, device: str | None = None, extra: dict | None = None) -> Sweep:
    """Read and validate a sweep file and every case's scene; SceneError (one line) on the first problem.
    ``extra``: tables of other tools allowed besides the sweep's (name -> allowed keys; the caller validates
    them: warp_impact/window.py's [window])."""
    src = str(path)
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SceneError(f"{src}: no such sweep file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SceneError(f"{src}: cannot read the sweep file ({e})") from None
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{src}: invalid TOML: {' '.join(str(e).split())}") from None

    def bad(table, key, msg):
        return SceneError(f'{src}: [{table}]: key "{key}": {msg}' if key else f"{src}: [{table}]: {msg}")

    tables = {**TABLES, **(extra or {})}
    for k, v in data.items():
        if k not in tables:
            raise SceneError(f'{src}: top level: unknown key "{k}"; allowed keys: {", ".join(tables)}')
        if not isinstance(v, dict):
            raise SceneError(f'{src}: top level: key "{k}": expected a table [{k}], got {_show(v)}')
        allowed = tables[k]
        for key in v if allowed else ():
            if key not in allowed:
                raise bad(k, key, f"unknown key; allowed keys: {', '.join(allowed)}")
    head = data.get("sweep", {})
    if "base" not in head:
        raise SceneError(f'{src}: [sweep]: missing key "base": expected the base scene file (a path)')
    for key in ("base", "name", "out", "device"):
        if key in head and not (isinstance(head[key], str) and head[key].strip()):
            raise bad("sweep", key, f"expected a non-empty string, got {_show(head[key])}")
    if "batch" in head and not (isinstance(head["batch"], int) and not isinstance(head["batch"], bool)
                                and head["batch"] >= 1) and head["batch"] != "auto":
        raise bad("sweep", "batch", f'expected a positive integer (cases per batch) or "auto", got '
                                    f"{_show(head['batch'])}")
    base = Path(head["base"]).expanduser()
    base = base if base.is_absolute() else p.parent / base
    try:
        base_text = base.read_text(encoding="utf-8")
    except OSError:
        raise bad("sweep", "base", f"expected an existing scene file (relative paths are read from the sweep "
                                   f"file's folder), got {_show(head['base'])}") from None
    try:
        base_data = tomllib.loads(base_text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{base}: invalid TOML: {' '.join(str(e).split())}") from None

    grid = _paths(data.get("grid", {}))
    zipped = _paths(data.get("zip", {}))
    fixed = _paths(data.get("set", {}))
    for table, entries in (("grid", grid), ("zip", zipped)):
        for key, v in entries.items():
            if not (isinstance(v, list) and v):
                raise bad(table, key, f"expected a non-empty list of values, got {_show(v)}")
    lengths = {len(v) for v in zipped.values()}
    if len(lengths) > 1:
        raise bad("zip", None, "expected lists of one length, got lengths "
                  + ", ".join(f"{k}: {len(v)}" for k, v in zipped.items()))
    for key in set(grid) & set(zipped) | (set(fixed) & (set(grid) | set(zipped))):
        raise bad("grid" if key in grid else "zip", key, "given twice (in [grid], [zip] or [set])")

    name = head.get("name", p.stem)
    mt = data.get("metrics", {})
    for key in ("particle", "substrate"):
        if key in mt and not (isinstance(mt[key], str) and mt[key]):
            raise bad("metrics", key, f"expected the name of a [[body]], got {_show(mt[key])}")
    if "normal" in mt and not (isinstance(mt["normal"], list) and len(mt["normal"]) in (2, 3)
                               and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in mt["normal"])
                               and any(mt["normal"])):
        raise bad("metrics", "normal", f"expected a nonzero vector [x, y] or [x, y, z] (the target's outward "
                                       f"normal), got {_show(mt['normal'])}")
    sw = Sweep(src, name, base, base_data, out or head.get("out") or f"out/{name}", device or head.get("device"),
               mt.get("particle", ""), mt.get("substrate"), list(grid) + list(zipped), batch=head.get("batch", 1),
               normal=[float(c) for c in mt["normal"]] if "normal" in mt else None)

    n_zip = lengths.pop() if lengths else 1
    combos = list(itertools.product(*grid.values())) if grid else [()]
    setting = [f"{k}={toml_value(v)}" for k, v in fixed.items()]
    for ci, combo in enumerate(combos):
        for zi in range(n_zip):
            params = dict(zip(grid, combo))
            params.update({k: v[zi] for k, v in zipped.items()})
            index = ci * n_zip + zi
            overrides = setting + [f"{k}={toml_value(v)}" for k, v in params.items()]
            scene = parse_scene_dict(base_data, f"{src}: case {index}: {base}", overrides + forced(sw),
                                     base_dir=base.parent)
            _check_metrics(sw, scene, src, index)
            sw.cases.append(Case(index, case_id(scene, sw), params, overrides, scene))
    return sw


def forced(sw: Sweep) -> list:
    """Overrides after the case's own: no frames; the sweep's device (checked as a scene's [scene] device)."""
    return list(FORCED) + ([f"scene.device={toml_value(sw.device)}"] if sw.device else [])


def _check_metrics(sw: Sweep, scene, src: str, index: int) -> None:
    """The metric bodies exist, the impact has a normal, and symmetry lines / planes mirror the particle into
    itself (metrics.py reports the full body: each plane cuts the particle, and the impact normal and the
    approach velocity lie in it; a plane across the impact would mirror the particle into a second one)."""
    import numpy as np

    from .metrics import impact_normal, relative_velocity
    from .scene import _signed_distances

    names = [b.name for b in scene.bodies]
    if not sw.particle:
        if len(names) != 1:
            raise SceneError(f'{src}: [metrics]: missing key "particle": expected the name of a [[body]] '
                             f"(the scene has {len(names)}: {', '.join(names)})")
        sw.particle = names[0]
    for key in ("particle", "substrate"):
        v = getattr(sw, key)
        if v is not None and v not in names:
            raise SceneError(f'{src}: [metrics]: key "{key}": expected the name of a [[body]] of case {index}: '
                             f"{', '.join(names)}, got {_show(v)}")
    try:
        n = impact_normal(scene, sw.particle, sw.substrate, sw.normal)
    except ValueError as e:
        raise SceneError(f"{src}: [metrics]: case {index}: {e}") from None
    rel = relative_velocity(scene, sw.particle, sw.substrate)
    for k, b in enumerate(bd for bd in scene.boundaries if bd.type == "symmetry"):
        body = scene.body(sw.particle)
        d = _signed_distances(body.shape, b.point, b.normal)
        off = min(d) > 1e-9 * max(body.spacing, max(d) - min(d))  # a gap between the particle and its image
        why = ("does not cut or touch the particle (its mirror image would be a second particle)" if off else
               "is not along the impact normal" if abs(np.dot(n, b.normal)) > 1e-9 else
               "is not along the particle's approach velocity"
               if abs(np.dot(rel, b.normal)) > 1e-9 * max(np.linalg.norm(rel), 1e-300) else "")
        if why:
            raise SceneError(f"{src}: [metrics]: case {index}: symmetry {'plane' if len(n) == 3 else 'line'} "
                             f"{b.name or k} (normal {list(b.normal)}) {why}: the metrics report the full body "
                             "of a half or quarter particle")


def case_id(scene, sw: Sweep) -> str:
    """12 hex digits of a hash of the resolved scene (output, device and source left out) and the metric bodies."""
    d = scene_to_dict(scene)
    d.pop("source"), d.pop("output"), d["scene"].pop("device")
    d["metrics"] = [sw.particle, sw.substrate] + ([sw.normal] if sw.normal is not None else [])  # ids of sweeps
    # without a normal as before (a rerun skips their cases)
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:12]


# --------------------------------------------------------------------------- one case (in-process or on a worker)

def case_spec(sw: Sweep, case: Case, scratch: str | None) -> dict:
    return {"index": case.index, "id": case.id, "base_data": sw.base_data, "base": str(sw.base),
            "source": f"{sw.path}: case {case.index}: {sw.base}", "overrides": case.overrides + forced(sw),
            "particle": sw.particle, "substrate": sw.substrate, "normal": sw.normal, "scratch": scratch}


def _kill_hook(index: int) -> None:
    """Test hook (KILL_ENV = "INDEX:MARKER"): the process running case INDEX kills itself once, mid-case."""
    spec = os.environ.get(KILL_ENV, "")
    if ":" in spec:
        k, marker = spec.split(":", 1)
        if int(k) == index and not os.path.exists(marker):
            Path(marker).write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)


def _case_scene(spec: dict):
    return parse_scene_dict(spec["base_data"], spec["source"], spec["overrides"], base_dir=Path(spec["base"]).parent)


def _prober(spec: dict, snaps: dict):
    """The run's probe: snapshots for the metrics (after the t = 0 step and at the end), and the kill hook."""
    from .metrics import snapshot

    def probe(solver, when):
        snaps[when] = snapshot(solver)
        if when == "start":
            _kill_hook(spec["index"])
    return probe


def _payload(spec: dict, scene, snaps: dict, folder: Path, case_time: float) -> dict:
    from .metrics import coating_metrics

    summary = json.loads((folder / "summary.json").read_text())
    metrics = coating_metrics(scene, snaps["start"], snaps["end"], summary, spec["particle"], spec["substrate"],
                              spec.get("normal"))
    return {"index": spec["index"], "id": spec["id"], "metrics": metrics, "summary": summary,
            "history": (folder / "history.csv").read_text(), "case_time_s": case_time,
            "worker": f"{socket.gethostname()}:{os.getpid()}" + (f":gpu{os.environ[PINNED_ENV]}"
                                                             if PINNED_ENV in os.environ else "")}


def _quiet_warp() -> None:
    import warp as wp

    wp.config.quiet = True
    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING


def run_cases(specs: list, slots: int | None = None, on_payload=None) -> list:
    """Run one case, or several as one batch (warp_impact/batch.py), in a scratch folder; one payload per case
    (summary, history text, metrics: what the sweep commits). ``slots``: the cases streamed through that many
    slots of one batch (runner.run_scenes). ``on_payload(payload)``: called as each case finishes (the
    in-process sweep commits it then: a killed sweep keeps it), its scratch folder removed; else the payloads
    are returned. A case's case_time_s is the time since the previous case of this call finished (the first:
    since the call began), so that they add up to the call's time."""
    _quiet_warp()
    from .runner import run_scenes

    t_last = [time.perf_counter()]
    scenes = [s["scene"] if s.get("scene") is not None else _case_scene(s) for s in specs]
    snaps = [{} for _ in specs]
    scratch = specs[0]["scratch"]
    if scratch:
        Path(scratch).mkdir(parents=True, exist_ok=True)
    payloads = []
    with tempfile.TemporaryDirectory(prefix=f"case-{specs[0]['id']}-", dir=scratch) as tmp:
        outs = [Path(tmp) / s["id"] for s in specs]

        def done(i, summary):
            now = time.perf_counter()
            p = _payload(specs[i], scenes[i], snaps[i], outs[i], now - t_last[0])
            t_last[0] = now
            shutil.rmtree(outs[i], ignore_errors=True)
            snaps[i] = None
            if on_payload is not None:
                on_payload(p)
            else:
                payloads.append(p)

        run_scenes(scenes, outs, probes=[_prober(s, sn) for s, sn in zip(specs, snaps)], slots=slots, on_done=done,
                   durable=False)
    order = {s["id"]: k for k, s in enumerate(specs)}
    return sorted(payloads, key=lambda p: order[p["id"]])
def run_case(spec: dict) -> dict:
    """One case alone (run_cases of one)."""
    return run_cases([spec])[0]


AUTO_MEMORY_FRACTION = 0.5  # of the card's free memory a batch may take (the rest: the graph, grids, other jobs)
AUTO_MAX = 256  # cases per batch at most


def fit_batch(free_bytes: float, case_bytes: float, n_cases: int) -> int:
    """Cases per batch that fit AUTO_MEMORY_FRACTION of free_bytes, case_bytes each: at least 1, at most
    AUTO_MAX and n_cases."""
    fit = int(AUTO_MEMORY_FRACTION * free_bytes // max(case_bytes, 1.0))
    return max(1, min(fit, AUTO_MAX, n_cases))


def auto_batch(sw: Sweep, todo: list) -> int:
    """``batch = "auto"``: auto_slots of the cases to run."""
    return auto_slots([c.scene for c in todo])


def auto_slots(scenes: list) -> int:
    """Slots of a streamed batch for these cases: 1 where batches are not run or buy nothing (the CPU: Warp
    runs a CPU kernel on one thread, and batching was measured to buy nothing there, docs/performance.md;
    CUDA while batches are refused there, batch.on_cuda_refused); on a card, as many cases as fit half its
    free memory, from the memory one solver of the largest case takes there (measured by building it), at
    most AUTO_MAX and the number of cases (the slots hold cases in turn: the memory is the slots', whatever
    the number of cases)."""
    from .batch import on_cuda_refused
    from .solver import Solver, resolve_device

    if not scenes:
        return 1
    device = resolve_device(scenes[0].scene.device)
    if not device.startswith("cuda") or on_cuda_refused(device):
        return 1
    import warp as wp

    _quiet_warp()
    big = max(scenes, key=estimated_case_size)
    d = wp.get_device(device)
    pooled = d.is_mempool_enabled
    used0, free0 = (wp.get_mempool_used_mem_current(device) if pooled else 0), d.free_memory
    solver = Solver(big, device)
    wp.synchronize_device(device)
    case_bytes = max((wp.get_mempool_used_mem_current(device) - used0) if pooled else 0, free0 - d.free_memory)
    del solver
    return fit_batch(free0, case_bytes, len(scenes))


def estimated_case_size(scene) -> float:
    """A case's elements, estimated as its bodies' areas over their spacings squared, in 3D volumes over
    spacings cubed (to find the largest case; a mesh file's body counts as one spacing squared: its size is
    read only when built; a symmetry plane's cut is not counted)."""
    def size(shape):
        if shape.type == "rectangle":
            return abs(shape.size[0] * shape.size[1])
        if shape.type == "disk":
            return math.pi * shape.radius ** 2
        if shape.type == "polygon":
            x, y = zip(*shape.vertices)
            return 0.5 * abs(sum(x[i] * y[i - 1] - x[i - 1] * y[i] for i in range(len(x))))
        if shape.type == "box":
            return abs(shape.size[0] * shape.size[1] * shape.size[2])
        if shape.type == "sphere":
            return 4.0 / 3.0 * math.pi * shape.radius ** 3
        if shape.type == "cylinder":
            return math.pi * shape.radius ** 2 * shape.length
        return 0.0

    dim = 3 if scene.scene.geometry == "3d" else 2
    return sum(size(b.shape) / b.spacing ** dim if b.spacing > 0 else 1.0 for b in scene.bodies)


STREAM_TASK = 8  # on dask: a task streams up to this many times its slots of cases (a killed worker loses them)


def batches(sw: Sweep, todo: list, size: int, task: int | None = None) -> list:
    """The cases to run, in groups: one case each (size 1), or the cases of one structure (warp_impact/batch.py),
    in order of their stream keys (batch.stream_key: the cases a freed slot may take) and estimated step
    counts, each group streamed through size slots (runner.run_scenes); ``task``: groups of at most that many
    cases (the dask tasks). SceneError when a case cannot be batched."""
    if size <= 1:
        return [[c] for c in todo]
    from .batch import estimated_steps, stream_key, structure, unbatchable

    groups = {}
    for c in todo:
        why = unbatchable(c.scene)
        if why:
            raise SceneError(f"{sw.path}: batch = {size}: case {c.index}: {why}; run the sweep without batches")
        groups.setdefault(structure(c.scene), []).append(c)
    out = []
    for cases in groups.values():
        rank, keys = {}, {}
        for c in cases:
            keys[c.index] = stream_key(c.scene)
            rank.setdefault(keys[c.index], len(rank))
        cases = sorted(cases, key=lambda c: (rank[keys[c.index]], estimated_steps(c.scene), c.index))
        step = task or len(cases)
        out += [cases[i:i + step] for i in range(0, len(cases), step)]
    return out


def _run_group(specs: list, slots: int | None = None) -> list:
    """A worker's task: one case, or a group of them streamed through slots."""
    return run_cases(specs, slots)


# --------------------------------------------------------------------------- committing and collecting

def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def commit(out: Path, payload: dict, case: Case) -> dict:
    """Write a case's folder under a temporary name, then rename it into cases/<id> (atomic)."""
    final = out / "cases" / payload["id"]
    tmp = out / "cases" / f".tmp-{payload['id']}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    (tmp / "summary.json").write_text(json.dumps(payload["summary"], indent=1))
    (tmp / "history.csv").write_text(payload["history"])
    record = {"index": case.index, "id": case.id, "params": case.params, "overrides": case.overrides,
              "metrics": payload["metrics"], "case_time_s": payload["case_time_s"], "worker": payload["worker"]}
    (tmp / "metrics.json").write_text(json.dumps(record, indent=1))
    os.replace(tmp, final)
    return record


def is_done(out: Path, case: Case) -> bool:
    return (out / "cases" / case.id / "metrics.json").is_file()


def row(out: Path, sw: Sweep, case: Case) -> dict:
    """A results row from a committed case folder."""
    rec = json.loads((out / "cases" / case.id / "metrics.json").read_text())
    s = json.loads((out / "cases" / case.id / "summary.json").read_text())
    return row_of(sw, case, rec, s)


def row_of(sw: Sweep, case: Case, rec: dict, s: dict) -> dict:
    """A results row from a case's metrics.json record and its summary."""
    r = {"index": case.index, "id": case.id, "status": s["status"]}
    r.update({k: case.params[k] for k in sw.params})
    r.update(rec["metrics"])
    r.update({"momentum_error": s["momentum_error"], "steps": s["steps"], "particles": s["counts"]["particles"],
              "cells": s["counts"]["cells"], "end_time": s["end_time"], "device": s["device"],
              "case_time_s": rec["case_time_s"], "worker": rec["worker"], "error": s.get("error", "")})
    return r


def _cell(v):
    return v if isinstance(v, (int, float, str)) and not isinstance(v, bool) else toml_value(v)


def write_results(out: Path, sw: Sweep, known: dict | None = None) -> list:
    """results.csv and results.h5 from the committed cases of this sweep, in case order (atomic replace).
    ``known``: case id -> row of cases committed by this process (not read back)."""
    known = known or {}
    rows = [known[c.id] if c.id in known else row(out, sw, c) for c in sw.cases if c.id in known or is_done(out, c)]
    if not rows:
        return rows
    cols = list(rows[0])
    buf = io.StringIO()
    w = csv.DictWriter(buf, cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _cell(r[k]) for k in cols})
    _write_atomic(out / "results.csv", buf.getvalue().encode())
    _write_h5(out, sw, rows, cols)
    return rows


def _write_h5(out: Path, sw: Sweep, rows: list, cols: list) -> None:
    import h5py
    import numpy as np

    tmp = out / f".results.h5.{os.getpid()}.tmp"
    with h5py.File(tmp, "w") as f:
        f.attrs.update({"sweep": sw.path, "name": sw.name, "base": str(sw.base), "particle": sw.particle,
                        "substrate": sw.substrate or ""})
        g = f.create_group("cases")
        for c in cols:
            vals = [_cell(r[c]) for r in rows]
            if all(isinstance(v, (int, float)) for v in vals):
                g.create_dataset(c, data=np.array(vals, dtype=np.float64 if any(isinstance(v, float) for v in vals)
                                                  else np.int64))
            else:
                g.create_dataset(c, data=[str(v) for v in vals], dtype=h5py.string_dtype())
        hist = f.create_group("history")
        for r in rows:
            lines = (out / "cases" / r["id"] / "history.csv").read_text().splitlines()
            head = lines[0].split(",")
            data = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]], dtype=np.float64)
            d = hist.create_dataset(r["id"], data=data.reshape(-1, len(head)))
            d.attrs["columns"] = head
            d.attrs["index"] = r["index"]
    os.replace(tmp, out / "results.h5")


# --------------------------------------------------------------------------- running a sweep

@dataclass
class SweepResult:
    out: Path
    cases: int
    skipped: int            # finished by an earlier run
    ran: int
    failed: int             # cases whose run went unstable (their rows say "failed")
    rows: list
    lost: int = 0           # cases that killed their worker more than dask allows (no row; a rerun tries again)


class _Bar:
    def __init__(self, total, done, enabled):
        self.bar = None
        if enabled and sys.stderr.isatty():
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self.bar = Progress(TextColumn("sweep"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                                transient=True)
            self.bar.start()
            self.task = self.bar.add_task("sweep", total=total, completed=done)

    def advance(self):
        if self.bar:
            self.bar.advance(self.task)

    def close(self):
        if self.bar:
            self.bar.stop()


def worker_gpus(sw: Sweep) -> list:
    """The GPUs (CUDA device indices, as text) that local workers are pinned to, one each in turn: those of
    WARP_IMPACT_GPUS when set (a comma list; empty: none), else, when the cases run on CUDA (their device
    "auto", "cuda" or "cuda:N"), every CUDA device of this host; none for CPU cases."""
    env = os.environ.get(GPUS_ENV)
    if env is not None:
        return [g.strip() for g in env.split(",") if g.strip()]
    devices = {c.scene.scene.device for c in sw.cases}
    if devices <= {"cpu"}:
        return []
    import warp as wp

    _quiet_warp()
    return [str(k) for k in range(wp.get_cuda_device_count())]


def pinned_gpu(worker_name, gpus: list) -> str:
    """The GPU of local worker number worker_name (LocalCluster names its workers 0, 1, ...): one per GPU in
    turn."""
    return gpus[int(worker_name) % len(gpus)]


def _pin_plugin(gpus: list):
    from distributed.diagnostics.plugin import WorkerPlugin

    class PinGPU(WorkerPlugin):
        """Pins a local worker to its GPU before its first case: CUDA_VISIBLE_DEVICES (read when CUDA starts
        in the worker, at its first case's wp.init), so the worker's cuda:0 is its own GPU."""

        name = "warp-impact-pin-gpu"

        def __init__(self, gpus):
            self.gpus = list(gpus)

        def setup(self, worker):
            os.environ[PIN_ENV] = os.environ[PINNED_ENV] = pinned_gpu(worker.name, self.gpus)

    return PinGPU(gpus)


def _cluster(workers: int | None, scheduler: str | None, gpus: list = ()):
    """A dask.distributed Client: on an existing scheduler, or on a LocalCluster of processes of one thread,
    each pinned to one of gpus in turn when there are any (worker_gpus)."""
    try:
        import logging

        from distributed import Client, LocalCluster
    except ImportError:
        raise SceneError("--workers / --scheduler need dask.distributed: pip install 'warp_impact[cluster]'") from None
    if scheduler:
        try:
            return Client(scheduler, timeout=30), None
        except (OSError, TimeoutError, ValueError) as e:
            raise SceneError(f"--scheduler {scheduler}: cannot connect to a dask scheduler there ({e})") from None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None, silence_logs=logging.ERROR)
    client = Client(cluster)
    if gpus:
        client.register_plugin(_pin_plugin(gpus))  # on every worker, before any case is sent
    return client, cluster


def run_sweep(sw: Sweep, workers: int | None = None, scheduler: str | None = None, progress: bool = True,
              write_every: float = 5.0, batch: int | None = None) -> SweepResult:
    """Run the cases not finished yet; in-process without workers / scheduler; ``batch`` cases at a time in
    one solver (default: the sweep file's [sweep] batch, else 1)."""
    out = Path(sw.out)
    todo = [c for c in sw.cases if not is_done(out, c)]
    size = batch or sw.batch
    if size == "auto":
        size = auto_batch(sw, todo)
    size = int(size)
    distributed = todo and (workers is not None or scheduler is not None)
    groups = batches(sw, todo, size, STREAM_TASK * size if distributed else None)  # refused before anything is written
    client = cluster = None
    if todo and (workers is not None or scheduler is not None):
        gpus = worker_gpus(sw) if scheduler is None else []  # a cluster of one's own: one worker per GPU
        client, cluster = _cluster(workers, scheduler, gpus)  # before anything is written: a bad address writes nothing
    try:
        return _run(sw, out, todo, groups, client, progress, write_every, size)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def _run(sw, out, todo, groups, client, progress, write_every, slots=1) -> SweepResult:
    (out / "cases").mkdir(parents=True, exist_ok=True)
    for stale in (out / "cases").glob(".tmp-*"):  # from a sweep killed while committing
        shutil.rmtree(stale, ignore_errors=True)
    shutil.rmtree(out / ".scratch", ignore_errors=True)
    _write_atomic(out / "sweep.json", json.dumps(
        {"sweep": sw.path, "name": sw.name, "base": str(sw.base), "particle": sw.particle, "substrate": sw.substrate,
         "params": sw.params, "cases": [{"index": c.index, "id": c.id, "params": c.params, "overrides": c.overrides}
                                        for c in sw.cases]}, indent=1).encode())
    by_id = {c.id: c for c in todo}
    skipped = len(sw.cases) - len(todo)
    bar = _Bar(len(sw.cases), skipped, progress)
    last = time.monotonic()
    failed, lost = 0, []

    known = {}  # rows of the cases committed here
    every = write_every

    def done(payload):
        nonlocal last, failed, every
        case = by_id[payload["id"]]
        known[case.id] = row_of(sw, case, commit(out, payload, case), payload["summary"])
        failed += payload["summary"]["status"] != "completed"
        bar.advance()
        if time.monotonic() - last > every:
            t = time.monotonic()
            write_results(out, sw, known)
            last = time.monotonic()
            every = max(write_every, 10.0 * (last - t))  # rebuilding takes at most a tenth of the sweep's time

    try:
        if client is None:
            for g in groups:  # each case committed as it finishes
                specs = [dict(case_spec(sw, c, str(out / ".scratch")), scene=c.scene) for c in g]
                run_cases(specs, slots if slots > 1 else None, on_payload=done)
        else:
            from distributed import KilledWorker, as_completed

            futures = client.map(_run_group, [[case_spec(sw, c, None) for c in g] for g in groups],
                                 [slots if slots > 1 else None] * len(groups), pure=False,
                                 key=[f"warp-impact-case-{g[0].index}-{g[0].id}" + (f"-batch-{len(g)}" if len(g) > 1
                                                                                     else "") for g in groups])
            size = {f: len(g) for f, g in zip(futures, groups)}
            for fut in as_completed(futures):
                try:
                    for payload in fut.result():
                        done(payload)
                except KilledWorker:  # the task killed its worker again and again: leave it for a rerun
                    lost += [fut.key] * size[fut]
                    print(f"warp-impact sweep: {fut.key} killed more workers than the scheduler allows "
                          "(distributed.scheduler.allowed-failures); not run, a rerun tries it again", file=sys.stderr)
    finally:
        bar.close()
        shutil.rmtree(out / ".scratch", ignore_errors=True)
        rows = write_results(out, sw, known)
    return SweepResult(out, len(sw.cases), skipped, len(todo) - len(lost), failed, rows, len(lost))
