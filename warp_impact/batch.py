"""The run of one scene or of several of one structure advanced together by one Solver (a batch), and each
scene's view of it (runner.run_scenes is the one driver of both; a run of one scene is the batch of one).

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
bit for bit on the same device and precision (tests/test_batched.py; the reported
body totals too: they are summed per body in a fixed order, tests/test_totals.py).

Why this design: a per-scene clock keeps each case's own stable step (a
common step would make every case take the smallest one and would change
its results), and the merged-scene layout reuses every kernel as it is, one
scene being the batch of one. Scenes of a batch finish at different step
counts; the ones that are done wait, held, until the last one ends, so a
batch costs about (its largest step count) x (all its particles). The
sweep therefore batches cases of similar estimated step counts together.

Cases must share their structure: the same bodies (methods) in the same
order, geometry, precision, device, [physics], [numerics] and number of
rigid walls; they may differ in every value (sizes, spacings and so particle
and cell counts, speeds, temperatures, materials, end times, cfl, wall
positions). Every effect is batched on the CPU (tests/test_batched.py,
tests/test_batched_effects.py): SPH and Wilkins bodies (nodes and cells carry
their scene as particles do: solver.scene_ranges gives each scene's
contiguous range of particles, nodes, cells, bodies and materials), local
time steps (each scene its own cycle of levels), mixture materials (their
EOS statistics per material, so per scene: solver.mixture_stats(scene=k)),
conduction in particles and cells, contact, bonding contacts (the bond state's
body index translated: Layout.bond_state) and heat across contacts (pairs
within a scene only; the contact grid grouped by scene and each scene's
neighbour lists from its own CellList, so that every candidate comes in the
order of its own run). Scenes in contact must share the contact grid's
radii (the same spacings; contact.search_radii): a batch of others is
refused when it is built; so are batches of different gravities (part of the
structure). Not batched, refused with a message: symmetry lines (their mirror
particles are per run), and any batch on CUDA (on_cuda_refused: there a batched case departs from its one-by-one run
beyond round-off, measured on an H100 and an H200, cause not found yet; the
one-by-one runs match the CPU).

Each scene of a batch writes the results of its own run: summary, history,
frames and checkpoints (SceneView cuts the scene's part out of every array by
the Layout of the run: its elements, and its own indices in the index arrays),
so a batch's checkpoint of a scene restarts that scene alone.
"""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np
import warp as wp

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
    if scene.scene.geometry == "3d":
        return 'geometry = "3d" is not batched yet'
    if features(scene).symmetry:
        return "symmetry lines are not batched (their mirror particles are per run)"
    if scene.output.dissipation:
        return "[output] dissipation is not batched yet (its ledgers are summed per run)"
    return None


def structure(scene) -> tuple:
    """What the scenes of one batch must share (values aside)."""
    from .scene import conductivity_tensor

    f = features(scene)
    # which arrays exist: walls with a temperature, held velocities, anisotropic conductivities (all or none)
    arrays = (any(b.temperature is not None for b in f.walls),
              any(b.type == "fixed" and b.velocity is not None for b in scene.boundaries),
              any(conductivity_tensor(m.thermal) is not None for m in scene.materials))
    return (dataclasses.replace(f, walls=len(f.walls)), scene.scene.geometry, scene.scene.precision,
            scene.scene.device, scene.scene.gravity, scene.physics, scene.numerics,
            tuple(b.method for b in scene.bodies), len(scene.boundaries), arrays)


def check(scenes, device: str | None = None) -> None:
    """SceneError (one line, naming the scene file) unless the scenes can run as one batch (on device, when
    given, else on the scenes' own)."""
    for sc in scenes:
        why = unbatchable(sc, device)
        if why:
            raise SceneError(f"{sc.source}: cannot be batched: {why}; run it without --batch")
    shared = [(structure, "the scenes differ in structure (bodies, methods, geometry, precision, device, gravity, "
                          "[physics], [numerics] or boundaries), not only in values")]
    if features(scenes[0]).contact:
        from .contact import scene_search_radii

        shared.append((scene_search_radii, "their contact grids differ (other particle spacings or boundary segment "
                                           "lengths: contact.search_radii); scenes in contact are batched only with "
                                           "the same spacings"))
    for key, why in shared:  # what every scene must share with the first, in this order
        first = key(scenes[0])
        for sc in scenes[1:]:
            if key(sc) != first:
                raise SceneError(f"{sc.source}: cannot be batched with {scenes[0].source}: {why}")


# What a case may differ in from the case before it in a batch's slot (Batch.refill): only values that
# enter the state a refill writes (velocities, temperatures: the state arrays, the scene's t0 temperatures,
# the clock's collapse threshold) or the host's bookkeeping (end time, cfl: its stops and clock). Everything
# else (shapes, spacings, materials, boundaries, contacts, [physics], [numerics]) is built into the solver.
STREAM_FREE = {("scene", "name"), ("scene", "end_time"), ("scene", "cfl"), ("output",), ("source",),
               ("bodies", "*", "velocity"), ("bodies", "*", "temperature")}


def stream_key(scene) -> str:
    """Cases of one key share everything a solver is built from but their initial state (STREAM_FREE): a
    case may take over the slot of another of its key (Batch.refill). Cases of a speed / temperature sweep
    share their key; a case of another key waits for a batch of its own."""
    import json

    from .scene import scene_to_dict

    d = scene_to_dict(scene)
    for path in STREAM_FREE:
        items = [d]
        for key in path[:-1]:
            items = [x for t in items for x in (t if key == "*" else [t.get(key, {})])]
        for t in items:
            t.pop(path[-1], None)
    return json.dumps(d, sort_keys=True, default=str)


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
        mats += [dataclasses.replace(m, name=rn(k, m.name), mixture=m.mixture and dataclasses.replace(
            m.mixture, components=tuple(rn(k, c) for c in m.mixture.components))) for m in sc.materials]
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


# -- one scene's part of the run's arrays ------------------------------------------------------------------
class Layout:
    """Where each scene of a run lies in the run's arrays: for each index space (particles, nodes, cells,
    corners, the node-to-corner entries, bodies, walls, materials, table rows, contact points, scenes), the
    run's indices of scene k in order (``sel[kind][k]``), and the scene's own index of each run index
    (``local[kind]``). A scene's bodies, elements and materials are those of its own run, in the same order
    (batch.merge puts them side by side), so cutting scene k out of an array gives that array of its own run.
    One scene: every selection is the identity."""

    KINDS = ("particle", "node", "cell", "corner", "ncorner", "body", "wall", "material", "table", "cpoint")

    def __init__(self, solver, scenes):
        n = len(scenes)
        body_scene = np.repeat(np.arange(n), [len(sc.bodies) for sc in scenes])
        owner = {"body": body_scene,
                 "wall": np.repeat(np.arange(n), len(solver.features.walls) // n),
                 "material": np.repeat(np.arange(n), [len(sc.materials) for sc in scenes]),
                 "table": np.repeat(np.arange(n), [sum(len(m.strength.T) for m in sc.materials) for sc in scenes])}
        p, m = solver.p, solver.mesh
        owner["particle"] = body_scene[p.body.numpy()] if p else np.zeros(0, int)
        if m:
            cs, cn = m.connectivity
            owner["node"] = body_scene[m.node_body.numpy()]
            owner["cell"] = body_scene[m.cell_body.numpy()]
            owner["corner"] = np.repeat(owner["cell"], np.diff(cs))
            owner["ncorner"] = np.repeat(owner["node"], np.diff(m.node_start.numpy()))
        c = solver.contact
        if c is not None:
            owner["cpoint"] = np.concatenate([owner["particle"][:c.n_sph], owner["node"][c.node_of]]) \
                if c.n > c.n_sph else owner["particle"][:c.n_sph]
        self.n = n
        self.sel, self.local = {}, {}
        for kind, o in owner.items():
            o = np.asarray(o, dtype=np.int64)
            self.sel[kind] = [np.flatnonzero(o == k) for k in range(n)]
            loc = np.zeros(len(o), dtype=np.int64)
            for idx in self.sel[kind]:
                loc[idx] = np.arange(len(idx))
            self.local[kind] = loc

    def bond_state(self, b: np.ndarray, k: int, to_run: bool = False) -> np.ndarray:
        """A contact point's bond state (0 never bonded, 1 + f tied to body f, -(1 + f) released from it) of
        the run's body indices as scene k's own (to_run: the other way); b: scene k's points."""
        if self.n == 1:
            return b
        f = np.abs(b) - 1
        body = self.sel["body"][k][np.clip(f, 0, None)] if to_run else self.local["body"][np.clip(f, 0, None)]
        return np.where(b != 0, np.sign(b) * (body + 1), 0).astype(b.dtype)

    def cut(self, a: np.ndarray, k: int, axis: str, value: str | None = None, csr: bool = False) -> np.ndarray:
        """Scene k's part of a (host copy of) a run array whose leading index is in ``axis``; an index array
        (``value``: its values index that space, -1 = none) gets the scene's own indices; ``csr``: a start
        array (one entry more than its axis) of a CSR map into ``value``."""
        if self.n == 1:
            return a
        sel = self.sel[axis][k]
        out = a[sel]
        if value is not None:
            loc = self.local[value]
            out = np.where(out >= 0, loc[np.clip(out, 0, max(len(loc) - 1, 0))], out).astype(a.dtype) \
                if len(loc) else out
        if csr:
            out = np.append(out, len(self.sel[value][k])).astype(a.dtype)
        if axis == "table" and not len(out):
            out = np.zeros((1,) + a.shape[1:], dtype=a.dtype)  # a run without tables holds one zero row
        return out


# The index space of every array a checkpoint holds, where it is not the owner's own elements (warp_impact/
# state.py: MODEL_ARRAYS, STATE_ARRAYS): name -> (axis, value, csr)
ARRAY_SPACES = {
    "particles": {"body": ("particle", "body", False), "mat_id": ("particle", "material", False),
                  "table": ("table", None, False), "wall_point": ("wall", None, False),
                  "wall_normal": ("wall", None, False), "wall_mu": ("wall", None, False),
                  "wall_temp": ("wall", None, False), "wall_h": ("wall", None, False),
                  "overflow": ("scene", None, False)},
    "mesh": {"cell_start": ("cell", "corner", True), "cell_nodes": ("corner", "node", False),
             "node_start": ("node", "ncorner", True), "node_corners": ("ncorner", "corner", False),
             "cell_body": ("cell", "body", False), "node_body": ("node", "body", False),
             "mat_id": ("cell", "material", False), "table": ("table", None, False),
             "wall_point": ("wall", None, False), "wall_normal": ("wall", None, False),
             "wall_mu": ("wall", None, False), "wall_temp": ("wall", None, False), "wall_h": ("wall", None, False),
             **{k: ("corner", None, False) for k in ("corner_force", "corner_hg", "corner_x_prev", "corner_impulse",
                                                     "corner_friction")},
             **{k: ("node", None, False) for k in ("x", "x_ref", "v", "impulse", "node_mass", "on_axis", "hold", "hold_v",
                                                   "hold_impulse", "hold_work")}},
    "contact": {"h_a": ("cpoint", "cpoint", False), "h_a2": ("cpoint", "cpoint", False)},
}
DEFAULT_AXIS = {"particles": "particle", "mesh": "cell", "contact": "cpoint"}


class _Slice:
    """Scene k's part of a run array, read like a wp.array (``.numpy()``, ``.shape``)."""

    def __init__(self, a, layout: Layout, k: int, space):
        self.a, self.layout, self.k, self.space = a, layout, k, space
        self.shape = (len(layout.sel[space[0]][k]),) + tuple(a.shape[1:]) if a.shape[0] and layout.n > 1 \
            else a.shape

    def numpy(self):
        a = self.a.numpy()
        return self.layout.cut(a, self.k, *self.space) if a.shape[0] else a


class ArraysView:
    """Scene k's part of a run's Particles or MeshCells, read like them (every wp.array attribute becomes
    a _Slice; counts are the scene's own; a mesh's host connectivity and topology are the scene's own)."""

    def __init__(self, obj, prefix: str, layout: Layout, k: int):
        self._obj, self._prefix, self._layout, self._k = obj, prefix, layout, k
        if prefix == "particles":
            self.n = len(layout.sel["particle"][k])
        else:
            self.n_nodes, self.n_cells = len(layout.sel["node"][k]), len(layout.sel["cell"][k])
            cs, cn = obj.connectivity
            self.connectivity = (layout.cut(cs[:-1], k, "cell", "corner", True), layout.cut(cn, k, "corner", "node"))
            if layout.n == 1:
                self.connectivity, self.topology = obj.connectivity, obj.topology

    def __getattr__(self, name):
        a = getattr(self._obj, name)
        if name == "topology":  # the scene's own mesh topology (host maps), built when first read
            from .topology import MeshTopology

            self.topology = MeshTopology(*self.connectivity, self.n_nodes)
            return self.topology
        if not isinstance(a, wp.array):
            return a
        space = ARRAY_SPACES[self._prefix].get(name, (DEFAULT_AXIS[self._prefix], None, False))
        if name == "overflow":
            return _OverflowSlice(a, self._layout.n, self._k)
        return _Slice(a, self._layout, self._k, space)


class _OverflowSlice:
    """A scene's entry of the per-scene overflow counts."""

    def __init__(self, a, n, k):
        self.a, self.n, self.k, self.shape = a, n, k, (1,)

    def numpy(self):
        return self.a.numpy() if self.n == 1 else self.a.numpy()[self.k:self.k + 1]


class SceneView:
    """One scene of a run (runner.run_scenes), seen as the Solver of that scene alone: what make_summary,
    history_row, frames, checkpoints and metrics.snapshot read. A run of one scene: the Solver's own arrays."""

    def __init__(self, batch, k: int, scene):
        s = batch.solver
        self.batch, self.solver, self.k, self.scene = batch, s, k, scene
        lay = batch.layout
        self.body_names = [b.name for b in scene.bodies]
        self.nb = len(self.body_names)
        self.b0 = int(lay.sel["body"][k][0]) if lay.n > 1 else 0
        self.features, self.device = s.features, s.device
        self.p = ArraysView(s.p, "particles", lay, k) if s.p else None
        self.mesh = ArraysView(s.mesh, "mesh", lay, k) if s.mesh else None
        self.contact = s.contact
        self.body_t0 = _Slice(s.body_t0, lay, k, ("body", None, False))
        self.stages = s.stages

    @property
    def counts(self):
        return {"particles": self.p.n if self.p else 0, "nodes": self.mesh.n_nodes if self.mesh else 0,
                "cells": self.mesh.n_cells if self.mesh else 0}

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
        return self.solver.has_temperature()

    def mixture_stats(self) -> dict:
        return self.solver.mixture_stats(scene=self.k if self.batch.layout.n > 1 else None)

    def stage_summaries(self) -> dict:
        """What the run's stages add to this scene's summary.json (of this scene alone)."""
        return self.solver.stage_summaries(scene=self.k if self.batch.layout.n > 1 else None)

    def body_totals(self) -> np.ndarray:
        return self.batch.totals()[self.b0:self.b0 + self.nb].copy()

    def fields(self, names) -> dict:
        from .solver import particle_fields

        return particle_fields(self.p, names)

    def mesh_frame(self, names) -> dict | None:
        from .solver import mesh_frame

        return mesh_frame(self.mesh, names)

    def export_state(self) -> dict:
        """Host copies of the arrays a checkpoint of this scene's own run holds (Solver.state_arrays), cut
        out of the run's: a checkpoint of a batch's scene restarts that scene alone."""
        lay, k = self.batch.layout, self.k
        if lay.n == 1:
            return self.solver.export_state()
        out = {}
        for name, a in self.solver.state_arrays().items():
            a = a.numpy()
            if name in ("clock", "counters"):
                w = kc.N_CLOCK if name == "clock" else kc.N_COUNTERS
                out[name] = a[k * w:(k + 1) * w].copy()
            elif name == "totals":
                out[name] = a[self.b0:self.b0 + self.nb].copy()
            elif name == "particles/overflow":
                out[name] = a[k:k + 1].copy()
            else:
                prefix, key = name.split("/", 1)
                key = key.removeprefix("model/")
                space = ARRAY_SPACES[prefix].get(key, (DEFAULT_AXIS[prefix], None, False))
                out[name] = lay.cut(a, k, *space) if a.shape[0] else a
                if name == "contact/bond":  # tied to the run's body f: to the scene's own
                    out[name] = lay.bond_state(out[name], k)
                if key == "wall_mu" and not np.any(out[name] > 0):  # frictionless walls: none in its own run
                    out[name] = out[name][:0]
                if key == "mix_v" and not np.any(out[name] > 0):  # no thermal_equilibrium mixture: none alone
                    out[name] = out[name][:0]
        return out


class Batch:
    """The run of one scene or of several (one Solver: warp_impact/solver.py, ``batch=``) and a view of each."""

    def __init__(self, scenes, device: str | None = None):
        from .solver import Solver

        self.scenes = list(scenes)
        if len(self.scenes) == 1:
            self.solver = Solver(self.scenes[0], device)
        else:
            check(self.scenes, device)
            self.solver = Solver(merge(self.scenes), device, batch=self.scenes)
        self.layout = Layout(self.solver, self.scenes)
        self.views = [SceneView(self, k, sc) for k, sc in enumerate(self.scenes)]
        self.local_names = [b.name for sc in self.scenes for b in sc.bodies]
        self._cached = None
        self._tot = None
        self._run_cache = {}
        self._keys = [None] * len(self.scenes)  # stream keys of the slots' scenes (refill), when computed

    def refill(self, k: int, scene, key: str | None = None) -> None:
        """Slot k takes a new case (of the stream key of the slot's case, stream_key): the case's scene is
        built alone (Solver: the same code that builds every run) and its initial state written over the
        slot's part of every state array (what a checkpoint holds: SceneView.export_state, the other way),
        of the clock and counters, the scene's t0 temperatures, the overflow count and the mixture
        statistics; the model arrays are the slot's already (same key). The other slots are untouched and the
        captured step stays valid (in-place copies). The slot is then at its t = 0 stop, not yet primed: the
        next step is its priming step (dt = 0), as the first step of every run. ``key``: the scene's
        stream_key, when known."""
        from .solver import Solver

        key = key or stream_key(scene)
        if self._keys[k] is None:
            self._keys[k] = stream_key(self.scenes[k])
        if key != self._keys[k]:
            raise ValueError(f"{scene.source}: cannot take the slot of {self.scenes[k].source}: the scenes differ "
                             "in more than velocities, temperatures, end time and cfl (batch.stream_key)")
        s, lay = self.solver, self.layout
        new = Solver(scene, s.device, use_graph=False)
        for kind, counts in (("particle", new.counts["particles"]), ("node", new.counts["nodes"]),
                             ("cell", new.counts["cells"]), ("body", len(scene.bodies))):
            if kind in lay.sel and len(lay.sel[kind][k]) != counts:
                raise ValueError(f"{scene.source}: {counts} {kind}s, the slot has {len(lay.sel[kind][k])}")
        run = s.state_arrays()
        for name, a in new.state_arrays().items():
            if "/model/" in name or name == "totals" or not a.shape[0]:
                continue  # the model arrays: the slot's own (same key); totals: computed when read
            if name in ("clock", "counters"):
                w = kc.N_CLOCK if name == "clock" else kc.N_COUNTERS
                wp.copy(run[name], a, k * w, 0, w)
                continue
            if name == "particles/overflow":
                wp.copy(run[name], a, k, 0, 1)
                continue
            prefix, short = name.split("/", 1)
            axis, value, _ = ARRAY_SPACES[prefix].get(short, (DEFAULT_AXIS[prefix], None, False))
            if value is not None:  # an index array: the run's indices of the scene's own (host; contact heat)
                loc = a.numpy()
                sel = lay.sel[value][k]
                a = wp.array(np.where(loc >= 0, sel[np.clip(loc, 0, max(len(sel) - 1, 0))], loc).astype(loc.dtype),
                             dtype=a.dtype, device=s.device)
            if name == "contact/bond":  # tied to the scene's body f: to the run's
                a = wp.array(lay.bond_state(a.numpy(), k, to_run=True), dtype=a.dtype, device=s.device)
            for lo, src, size in self._runs(axis, k):
                wp.copy(run[name], a, lo, src, size)
        b0, nb = self.views[k].b0, len(scene.bodies)
        wp.copy(s.body_t0, new.body_t0, b0, 0, nb)
        s.dt_estimates[k] = new.dt_estimates[0]
        if s.conduction is not None:  # its per-scene clock (recomputed each step; copied for a clean start)
            from .kernels.thermal import N_TH_CLOCK

            wp.copy(s.conduction.a.th_clock, new.conduction.a.th_clock, k * N_TH_CLOCK, 0, N_TH_CLOCK)
        m0, m1 = s.scene_ranges["materials"][k]
        for sset, nset in ((s.p, new.p), (s.mesh, new.mesh)):
            stats = getattr(sset.materials, "mix_stats", None) if sset else None
            if stats is not None:  # per material (a scene's own materials): its run's statistics from 0
                w = stats.shape[0] // len(s.scene.materials) if len(stats.shape) == 1 else 1
                wp.copy(stats, nset.materials.mix_stats, m0 * w, 0, (m1 - m0) * w)
        if s.contact is not None:
            s.contact.after_import()
        self.scenes[k], self._keys[k] = scene, key
        self.views[k] = SceneView(self, k, scene)
        self.invalidate()

    def _runs(self, axis: str, k: int) -> list:
        """Slot k's indices in an index space as contiguous runs (run start, scene start, length): a scene's
        elements are contiguous, its contact points two runs (its particles', its nodes')."""
        key = (axis, k)
        if key not in self._run_cache:
            sel = self.layout.sel[axis][k]
            cuts = np.flatnonzero(np.diff(sel) != 1) + 1
            starts = np.concatenate([[0], cuts]).astype(int)
            ends = np.concatenate([cuts, [len(sel)]]).astype(int)
            self._run_cache[key] = [(int(sel[a]), int(a), int(b - a)) for a, b in zip(starts, ends) if b > a]
        return self._run_cache[key]

    def clock_values(self):
        """Host copies of the clock and counters (and of the overflow counts), read once per chunk of steps."""
        if self._cached is None:
            self._cached = self.solver.clock_values()
            p = self.solver.p
            self._overflow = p.overflow.numpy() if p else np.zeros(len(self.scenes), dtype=np.int32)
        return self._cached

    def totals(self):
        if self._tot is None:
            self._tot = self.solver.body_totals()
        return self._tot

    def invalidate(self) -> None:
        """The device state changed (steps, a restored checkpoint): read clocks and totals anew."""
        self._cached = self._tot = None

    def step(self, n: int) -> None:
        self.invalidate()
        for _ in range(n):
            self.solver.step()

    def fault(self, k: int) -> str | None:
        """Scene k's fault message (its neighbour list overflowed, or the device found a fault), or None. An
        overflow is recorded as a fault of that scene, so that it is held from now on."""
        s, v = self.solver, self.views[k]
        c, n = v._clock()
        first = int(self.layout.sel["particle"][k][0]) if self.layout.n > 1 and s.p else 0
        if n[kc.FAULT] != kc.FAULT_NONE:
            return s.fault_message(c, n.copy(), k, self.local_names if self.layout.n > 1 else None, first)
        over = int(self._overflow[k])
        if over > 0:
            cnt = s.counters.numpy()
            cnt[k * kc.N_COUNTERS + kc.FAULT] = kc.FAULT_OVERFLOW
            cnt[k * kc.N_COUNTERS + kc.FAULT_STEP] = cnt[k * kc.N_COUNTERS + kc.STEPS]
            s.counters.assign(cnt)
            self._cached = None
            return s.overflow_message(c, n, over)
        return None
