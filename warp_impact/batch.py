"""Batched execution: several small scenes of one structure advanced together by one Solver.

The cases' bodies are put side by side in one merged scene (bodies and
materials renamed ``<k>:<name>``, scene after scene), so every stage runs
once per step for the whole batch: one launch per kernel, one captured graph.
Each scene keeps its own clock (time, leapfrog step, next stop, cfl,
collapse threshold), counters and fault, its own rigid walls and its own
conduction substeps (kernels/clock.py); neighbour lists never cross scenes
and are those of the scene's own run, in the same order
(kernels/neighbors.py: GroupedHashGridList). A scene that reaches a stop or
faults is held (its elements are left untouched) while its partners go on,
so each case takes exactly the steps of its one-by-one run and reproduces it
bit for bit on the same device and precision (tests/test_batched.py; on
CUDA the reported body totals are float atomic sums in no fixed order, so
they agree to round-off there, batched or not).

Why this design: a per-scene clock keeps each case's own stable step (a
common step would make every case take the smallest one and would change
its results), and the merged-scene layout reuses every kernel as it is, one
scene being the batch of one. Scenes of a batch finish at different step
counts; the ones that are done wait, held, until the last one ends, so a
batch costs about (its largest step count) x (all its particles). The
sweep therefore batches cases of similar estimated step counts together.

Cases must share their structure: the same bodies (all SPH) in the same
order, geometry, precision, device, [physics], [numerics] and number of
rigid walls; they may differ in every value (sizes, spacings and so particle
counts, speeds, temperatures, materials, end times, cfl, wall positions).
Not batched, refused with a message: Wilkins bodies, contact between
bodies, mixture materials, local time steps, frames and checkpoints; and
any batch on CUDA (on_cuda_refused: there a batched case departs from its
one-by-one run beyond round-off, measured on an H100 and an H200, cause
not found yet; the one-by-one runs match the CPU).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from pathlib import Path

import numpy as np

from .kernels import clock as kc
from .materials import longitudinal_speed
from .physics import features
from .scene import SceneError


CUDA_ENV = "WARP_IMPACT_CUDA_BATCH"  # "1": allow batches on CUDA (developers' diagnosis: tools/device)


def on_cuda_refused(device) -> str | None:
    """Batches are refused on CUDA: measured on an NVIDIA H100 and an H200, a batched case there departs
    from its one-by-one run (which matches the CPU) beyond round-off (docs/robustness.md: on CUDA), cause not found yet."""
    from .solver import resolve_device

    try:
        name = resolve_device(device)
    except ValueError:
        return None  # the run itself reports the missing device
    if name.startswith("cuda") and os.environ.get(CUDA_ENV) != "1":
        return ("batches are not run on CUDA yet (there a batched case departs from its one-by-one run beyond "
                "round-off; docs/robustness.md: On CUDA); run the batches on the CPU (--device cpu)")
    return None


def unbatchable(scene, device: str | None = None) -> str | None:
    """Why a scene cannot run in a batch (on device, when given, else on the scene's own), or None."""
    why = on_cuda_refused(device or scene.scene.device)
    if why:
        return why
    f = features(scene)
    if f.wilkins:
        return "Wilkins bodies are not batched (SPH bodies only)"
    if f.contact:
        return "bodies in contact are not batched (one body per scene, or physics.contact = \"off\")"
    if f.mixture:
        return "mixture materials are not batched (their EOS statistics are per run)"
    if f.local:
        return "local time steps are not batched"
    if f.symmetry:
        return "symmetry lines are not batched (their mirror particles are per run)"
    if scene.output.every > 0:
        return "frames (output.every > 0) are not written in batches"
    if scene.output.checkpoint_every > 0:
        return "checkpoints (output.checkpoint_every > 0) are not taken in batches"
    return None


def structure(scene) -> tuple:
    """What the scenes of one batch must share (values aside)."""
    f = features(scene)
    return (dataclasses.replace(f, walls=len(f.walls)), scene.scene.geometry, scene.scene.precision,
            scene.scene.device, scene.physics, scene.numerics, tuple(b.method for b in scene.bodies),
            len(scene.boundaries))


def check(scenes, device: str | None = None) -> None:
    """SceneError (one line, naming the scene file) unless the scenes can run as one batch (on device, when
    given, else on the scenes' own)."""
    for sc in scenes:
        why = unbatchable(sc, device)
        if why:
            raise SceneError(f"{sc.source}: cannot be batched: {why}; run it without --batch")
    first = structure(scenes[0])
    for sc in scenes[1:]:
        if structure(sc) != first:
            raise SceneError(f"{sc.source}: cannot be batched with {scenes[0].source}: the scenes differ in "
                             "structure (bodies, methods, geometry, precision, device, [physics], [numerics] or "
                             "boundaries), not only in values")


def estimated_steps(scene) -> float:
    """end_time / the first step's estimate (host): for grouping cases of similar length into batches."""
    dt = min(scene.scene.cfl * b.spacing / (longitudinal_speed(scene.material(b.material)) + math.hypot(*b.velocity))
             for b in scene.bodies)
    return scene.scene.end_time / dt


def merge(scenes):
    """One scene holding the bodies, materials and boundaries of all, renamed <k>:<name>."""
    def rn(k, name):
        return f"{k}:{name}" if name else name

    mats, bodies, bounds, contacts, initial = [], [], [], [], []
    for k, sc in enumerate(scenes):
        mats += [dataclasses.replace(m, name=rn(k, m.name)) for m in sc.materials]
        bodies += [dataclasses.replace(b, name=rn(k, b.name), material=rn(k, b.material)) for b in sc.bodies]
        bounds += [dataclasses.replace(b, body=rn(k, b.body), name=rn(k, b.name)) for b in sc.boundaries]
        contacts += [dataclasses.replace(c, bodies=tuple(rn(k, x) for x in c.bodies), master=rn(k, c.master),
                                         name=rn(k, c.name)) for c in sc.contacts]
        initial += [dataclasses.replace(i, body=rn(k, i.body), name=rn(k, i.name)) for i in sc.initial]
    s0 = scenes[0]
    return dataclasses.replace(s0, source=f"batch of {len(scenes)}: {s0.source} ...", materials=tuple(mats),
                               bodies=tuple(bodies), boundaries=tuple(bounds), contacts=tuple(contacts),
                               initial=tuple(initial),
                               scene=dataclasses.replace(s0.scene, end_time=max(s.scene.end_time for s in scenes)))


class _Slice:
    """A scene's part of a batch-wide array, read like a wp.array (``.numpy()``, ``.shape``)."""

    def __init__(self, a, lo, hi, offset=0):
        self.a, self.lo, self.hi, self.offset = a, lo, hi, offset
        self.shape = (hi - lo,) if a.shape[0] else (0,)

    def numpy(self):
        if not self.a.shape[0]:
            return self.a.numpy()
        return self.a.numpy()[self.lo:self.hi] - self.offset if self.offset else self.a.numpy()[self.lo:self.hi]


class SceneView:
    """One scene of a batch, seen as the Solver of that scene alone (what runner.make_summary,
    runner.history_row and metrics.snapshot read)."""

    def __init__(self, batch, k: int, scene, lo: int, hi: int, b0: int):
        s = batch.solver
        self.batch, self.k, self.scene = batch, k, scene
        self.lo, self.hi, self.b0 = lo, hi, b0
        self.body_names = [b.name for b in scene.bodies]
        self.nb = len(self.body_names)
        self.features, self.device, self.contact, self.mesh = s.features, s.device, None, None
        p = s.p
        self.p = type("ParticlesView", (), {})()
        for name in ("x", "half_spacing", "temp", "peak_t"):
            setattr(self.p, name, _Slice(getattr(p, name), lo, hi))
        self.p.body = _Slice(p.body, lo, hi, b0)
        self.p.n = hi - lo
        self.body_t0 = _Slice(s.body_t0, b0, b0 + self.nb)

    @property
    def counts(self):
        return {"particles": self.hi - self.lo, "nodes": 0, "cells": 0}

    def _clock(self):
        c, k = self.batch.clock_values()
        return c[self.k * kc.N_CLOCK:(self.k + 1) * kc.N_CLOCK], k[self.k * kc.N_COUNTERS:(self.k + 1) * kc.N_COUNTERS]

    def time(self) -> float:
        return float(self._clock()[0][kc.T_NOW])

    def steps(self) -> int:
        return int(self._clock()[1][kc.STEPS])

    def singular_fallbacks(self) -> int:
        return int(self._clock()[1][kc.SINGULAR])

    def has_temperature(self) -> bool:
        return self.batch.solver.has_temperature()

    def mixture_stats(self) -> dict:
        return self.batch.solver.mixture_stats()  # zeros: batches hold no mixtures

    def body_totals(self) -> np.ndarray:
        return self.batch.totals()[self.b0:self.b0 + self.nb].copy()


class Batch:
    """A Solver for several scenes (warp_impact/solver.py, ``batch=``) and a view of each."""

    def __init__(self, scenes, device: str | None = None):
        from .solver import Solver

        check(scenes, device)
        self.scenes = list(scenes)
        self.solver = s = Solver(merge(scenes), device, batch=self.scenes)
        sid = s.p.scene.numpy()
        lo = np.searchsorted(sid, np.arange(len(scenes) + 1))
        b0 = np.cumsum([0] + [len(sc.bodies) for sc in scenes])
        self.views = [SceneView(self, k, sc, int(lo[k]), int(lo[k + 1]), int(b0[k])) for k, sc in enumerate(scenes)]
        self.local_names = [b.name for sc in scenes for b in sc.bodies]
        self._cached = None
        self._tot = None

    def clock_values(self):
        """Host copies of the clock and counters (and of the overflow counts), read once per chunk of steps."""
        if self._cached is None:
            self._cached = self.solver.clock_values()
            self._overflow = self.solver.p.overflow.numpy()
        return self._cached

    def totals(self):
        if self._tot is None:
            self._tot = self.solver.body_totals()
        return self._tot

    def step(self, n: int) -> None:
        self._cached = self._tot = None
        for _ in range(n):
            self.solver.step()

    def fault(self, k: int) -> str | None:
        """Scene k's fault message (its neighbour list overflowed, or the device found a fault), or None. An
        overflow is recorded as a fault of that scene, so that it is held from now on."""
        s, v = self.solver, self.views[k]
        c, n = v._clock()
        if n[kc.FAULT] != kc.FAULT_NONE:
            return s.fault_message(c, n.copy(), k, self.local_names, v.lo)
        over = int(self._overflow[k])
        if over > 0:
            cnt = s.counters.numpy()
            cnt[k * kc.N_COUNTERS + kc.FAULT] = kc.FAULT_OVERFLOW
            cnt[k * kc.N_COUNTERS + kc.FAULT_STEP] = cnt[k * kc.N_COUNTERS + kc.STEPS]
            s.counters.assign(cnt)
            self._cached = None
            return s.overflow_message(c, n, over)
        return None


def run_batch(scenes, outs, device: str | None = None, probes=None, scene_dicts=None, max_chunk: int = 1000):
    """Run scenes together; each gets, in its out dir, the summary.json and history.csv of its own run
    (``runner.run_scene``) and its probe(view, "start" | "end") calls. Returns the summaries. A case that
    goes unstable gets "status": "failed" and its fault message, and stops alone: its partners go on.
    summary.json's wall_time_s of a case is its share of the batch's stepping time, in proportion to its
    particle-steps; "batch" holds the batch's size, the case's position, the whole wall time and whether the
    step ran as a captured graph."""
    from .output import HistoryWriter, write_summary
    from .runner import history_columns, history_row, make_summary, prepare_out_dir, stop_times

    check(scenes, device)  # before any folder is made
    n = len(scenes)
    probes = probes or [None] * n
    scene_dicts = scene_dicts or [None] * n
    for out in outs:
        prepare_out_dir(Path(out), force=False)
    batch = Batch(scenes, device)
    solver, views = batch.solver, batch.views
    hist = [HistoryWriter(Path(out) / "history.csv", history_columns(sc)) for sc, out in zip(scenes, outs)]
    stops = [stop_times(sc.scene.end_time, 0.0, sc.output.history_every) for sc in scenes]
    at = [0] * n
    status, error = ["running"] * n, [None] * n
    last = [(0.0, 0)] * n  # (time, steps) of each case's last stop, for the history's mean dt

    solver.step()  # t = 0 priming step of every scene: B, sound speeds, effective masses
    batch.step(0)
    tot0 = batch.totals().copy()
    for k, v in enumerate(views):
        hist[k].append(history_row(scenes[k], v, v.body_totals(), 0.0, 0.0))
        if probes[k]:
            probes[k](v, "start")
    c = solver.clock.numpy()
    for k in range(n):
        c[k * kc.N_CLOCK + kc.T_STOP] = stops[k][0][0]
    solver.clock.assign(c)
    t_wall = time.perf_counter()
    try:
        while True:
            c, _ = batch.clock_values()
            changed = False
            for k, v in enumerate(views):
                if status[k] != "running":
                    continue
                msg = batch.fault(k)
                if msg:
                    status[k], error[k] = "failed", msg
                    if probes[k]:
                        probes[k](v, "end")
                    continue
                cs = c[k * kc.N_CLOCK:(k + 1) * kc.N_CLOCK]
                if not (cs[kc.T_NOW] >= cs[kc.T_STOP] and cs[kc.DT_HALF] == 0.0):
                    continue
                t_stop, is_hist, _ = stops[k][at[k]]
                steps = v.steps()
                if is_hist:
                    hist[k].append(history_row(scenes[k], v, v.body_totals(), t_stop,
                                               (t_stop - last[k][0]) / max(1, steps - last[k][1])))
                last[k] = (t_stop, steps)
                at[k] += 1
                if at[k] == len(stops[k]):
                    status[k] = "completed"
                    if probes[k]:
                        probes[k](v, "end")
                else:
                    c[k * kc.N_CLOCK + kc.T_STOP] = stops[k][at[k]][0]
                    changed = True
            running = [k for k in range(n) if status[k] == "running"]
            if not running:
                break
            if changed:
                solver.clock.assign(c)
            needs = []
            for k in running:  # steps until the first scene may reach its stop (as Solver.advance_to, per scene)
                cs = c[k * kc.N_CLOCK:(k + 1) * kc.N_CLOCK]
                dt = cs[kc.DT_HALF] if cs[kc.DT_HALF] > 0 else solver.dt_estimates[k]
                needs.append(max(1, math.ceil((cs[kc.T_STOP] - cs[kc.T_NOW]) / dt) + 1))
            batch.step(int(min(max_chunk, min(needs))))
    except KeyboardInterrupt:
        for k in range(n):
            if status[k] == "running":
                status[k], error[k] = "interrupted", f"interrupted at t = {views[k].time():.6g} s"
        raise
    finally:
        wall = time.perf_counter() - t_wall
        for h in hist:
            h.close()
        work = np.array([v.counts["particles"] * max(1, v.steps()) for v in views], dtype=np.float64)
        summaries = []
        for k, v in enumerate(views):
            share = wall * work[k] / work.sum()
            tot = v.body_totals()
            b = slice(v.b0, v.b0 + v.nb)
            summary = make_summary(scenes[k], v, tot0[b], tot, share, status[k], error[k], scene_dicts[k])
            summary["batch"] = {"size": n, "position": k, "wall_time_s": wall, "graph": solver.graph is not None}
            write_summary(Path(outs[k]) / "summary.json", summary)
            summaries.append(summary)
    return summaries
