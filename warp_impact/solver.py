"""Advances every body of a scene (or of a batch of scenes) by the ordered list of its stages.

The step (positions x^n, velocities v^(n-1/2), stress at n-1) is the list in warp_impact/stages/__init__.py:
neighbours, SPH strain/stress and Wilkins cells to level n, conduction over dt^(n-1/2), forces a^n (and the
penalty pairs'), dt^(n+1/2) = cfl min(size / (c + |v|)) clamped to the next stop, the kick-drift of particles
and nodes with the walls, the contact passes at x^(n+1), t += dt. Only the stages a scene needs are in its
step. Everything stays on the device; the host reads the clock once per chunk of steps. A stop (output /
history time) ends with one step of dt^(n+1/2) = 0, which kicks v by half a step: velocities are then
synchronous with x at the stop, and the next step resumes the leapfrog exactly (kick-drift-kick). The step
is captured once in a graph (CUDA and CPU) and replayed.

A batch (warp_impact/batch.py) is one Solver for several scenes of one
structure: ``Solver(merged, batch=scenes)`` with the scenes' bodies side by
side in the merged scene; each scene keeps its own clock, time step, walls
and conduction substeps (kernels/clock.py), and no neighbour or contact pair
crosses scenes (kernels/neighbors.py: GroupedHashGridList, GroupedCellList;
contact.py: the grouped contact grid). Particles, nodes and cells carry
their scene (empty arrays in a run of one scene); scene_ranges gives each
scene's contiguous range of particles, nodes, cells, bodies and materials,
mixture_stats(scene=k) and the stages' summary(scene=k) a scene's own.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import warp as wp

from . import stages
from . import state as st
from .contact import ContactSet, ContactSet3D
from .kernels import sph as ks
from .kernels import wilkins as kw
from .conduction import ConductionStage, apply_initial_temperatures
from .kernels.constitutive import MIX_ITER_MAX, MIX_MAX_ITER, MIX_NONCONVERGED, N_MIX_STATS
from .materials import longitudinal_speed
from .physics import features

FAULT_MESSAGES = {
    ks.FAULT_NONFINITE: "non-finite value (NaN/inf) in position, velocity or energy",
    ks.FAULT_DT_COLLAPSE: "time step collapsed below 1e-3 of its initial value",
    ks.FAULT_TANGLED: "a cell turned inside out or degenerated (mesh tangling)",
    ks.FAULT_OVERFLOW: "a neighbour list overflowed (a batch's scene; see its first message)",
}


class SimulationFault(RuntimeError):
    """The run went unstable; the message names step, time, body and particle."""


def resolve_device(name: str) -> str:
    if name in ("auto", "", None):
        return "cuda:0" if wp.get_cuda_device_count() > 0 else "cpu"
    if name == "cuda":
        name = "cuda:0"
    if name.startswith("cuda") and wp.get_cuda_device_count() == 0:
        raise ValueError(f"device {name!r} requested but no CUDA device is available")
    return name


class Solver:
    """Advances every body of a scene: SPH particles and Wilkins meshes share one clock."""

    def __init__(self, scene, device: str | None = None, use_graph: bool = True, batch: list | None = None):
        """batch: the scenes of a batch, whose bodies (in order) are those of the merged ``scene``."""
        wp.init()
        self.scene = scene
        self.device = resolve_device(device or scene.scene.device)
        scenes = batch or [scene]
        self.n_scenes = len(scenes)
        body_scene = [k for k, sc in enumerate(scenes) for _ in sc.bodies] if batch else None
        self.features = f = features(scene) if not batch else dataclasses.replace(features(scenes[0]),
                                                                                   walls=features(scene).walls)
        self.body_names = [b.name for b in scene.bodies]
        index = {name: k for k, name in enumerate(self.body_names)}
        self.p = self.mesh = self.K = self.KW = None
        nu = scene.numerics
        self.scalar = f.scalar
        self.batched = bool(batch)
        self.sph_params = stages.sph.SphParams.from_numerics(nu, f.scalar, scene.scene.gravity)
        self.mesh_params = (stages.wilkins.MeshParams.from_numerics(nu, f.scalar, scene.scene.gravity)
                            if f.wilkins else None)
        with wp.ScopedDevice(self.device):
            if f.sph:  # geometry = "3d": dim = 3 (scene.py refuses what those kernels do not do)
                self.K = ks.build_sph(f.scalar, f.axisymmetric, f.use_temperature, f.heating, f.mixture,
                                      f.art_stress, f.shift, f.eff_inertia, dim=f.dim)
            if f.sph:
                self.p = st.build_particles(scene, self.K, f.scalar, self.device, f.use_temperature, f.heating,
                                            f.walls, f.strength, index, contact=f.contact, body_scene=body_scene,
                                            art_stress=f.art_stress, shift=f.shift,
                                            dissipation=f.dissipation)
            if f.wilkins:
                self.KW = kw.build_wilkins(f.scalar, f.axisymmetric, f.use_temperature, f.heating, f.local,
                                           f.mixture)
                self.mesh = st.build_mesh(scene, self.KW, f.scalar, self.device, f.use_temperature, f.heating,
                                          f.walls, f.strength, index, f.local, body_scene=body_scene)
            self.scene_ranges = self._scene_ranges(scenes)
            if scene.initial:
                apply_initial_temperatures(scene, self.p, self.mesh, index)
            if f.contact and f.dim == 3:  # penalty pairs between SPH bodies (scene.py refuses the rest in 3D)
                self.contact = ContactSet3D(scene, f.scalar, self.device, self.p)
            else:
                self.contact = ContactSet(scene, f.scalar, self.device, self.p, self.mesh, f.axisymmetric,
                                          body_scene=body_scene) if f.contact else None
            self.conduction = None
            if f.conduction:
                self.conduction = ConductionStage(scene, f.scalar, f.axisymmetric, self.device, self.p, self.mesh,
                                                  index, contact=self.contact, n_scenes=self.n_scenes, dim=f.dim)
            self.dt_estimates = [self._dt_estimate(sc, k) for k, sc in enumerate(scenes)]
            self.dt_estimate = self.dt_estimates[0]
            self.clock, self.counters = st.new_clock(self.device, 0.0, [1e-3 * d for d in self.dt_estimates],
                                                     [sc.scene.cfl for sc in scenes])
            self.clocks = stages.clock.Clocks(clock=self.clock, counters=self.counters)
            if self.contact is not None:
                self.contact.clock, self.contact.counters = self.clock, self.counters
            self.totals = wp.zeros((len(self.body_names), ks.N_TOTALS), dtype=wp.float64, device=self.device)
            self.body_t0 = wp.array(np.array([b.temperature for b in scene.bodies]), dtype=wp.float64,
                                    device=self.device)
            nb = len(self.body_names)  # the fixed-order sums of the totals (stages/clock.TotalsPlan), per element set
            self.totals_plan = {name: stages.clock.TotalsPlan(body.numpy(), nb, self.device) for name, body in
                                (("particles", self.p.body if self.p else None),
                                 ("nodes", self.mesh.node_body if self.mesh else None),
                                 ("cells", self.mesh.cell_body if self.mesh else None)) if body is not None}
            self.mirror = None  # the symmetry line's mirror particles (stages/symmetry.py: Mirror sets it)
            self.stages = stages.build_step(self)  # the step: the stages this run needs, in order
            if isinstance(self.contact, ContactSet3D):  # it reads the neighbour stage's grid
                self.contact.bind(self)
        self.cells = self.stage("sph_neighbours").cells if f.sph else None
        self.use_graph = use_graph
        self.graph = None

    def stage(self, name: str):
        """The stage of that name in this run's step (KeyError when the run does not need it)."""
        for s in self.stages:
            if s.name == name:
                return s
        raise KeyError(f"stage {name!r} is not in this run's step ({', '.join(s.name for s in self.stages)})")

    def _scene_ranges(self, scenes) -> dict:
        """{"particles" | "nodes" | "cells" | "bodies" | "materials": [(lo, hi) per scene]}: scene k's elements are
        lo .. hi - 1 of the run's arrays (particles, mesh nodes, mesh cells, bodies of the totals, materials of
        the material tables), each scene's contiguous and scene after scene (one scene: [(0, n)]; a scene without
        elements of a kind: (lo, lo)). A batch's SceneView reads its scene's slices through them."""
        n = len(scenes)
        b0 = np.cumsum([0] + [len(sc.bodies) for sc in scenes])
        m0 = np.cumsum([0] + [len(sc.materials) for sc in scenes])
        out = {"bodies": [(int(b0[k]), int(b0[k + 1])) for k in range(n)],
               "materials": [(int(m0[k]), int(m0[k + 1])) for k in range(n)]}
        for kind, sset, name in (("particles", self.p, "scene"), ("nodes", self.mesh, "node_scene"),
                                 ("cells", self.mesh, "cell_scene")):
            size = 0 if sset is None else {"particles": getattr(sset, "n", 0), "nodes": getattr(sset, "n_nodes", 0),
                                            "cells": getattr(sset, "n_cells", 0)}[kind]
            if sset is None or n == 1 or not size:
                out[kind] = [(0, size)] + [(size, size)] * (n - 1)
                continue
            lo = np.searchsorted(getattr(sset, name).numpy(), np.arange(n + 1))
            out[kind] = [(int(lo[k]), int(lo[k + 1])) for k in range(n)]
        return out

    def stage_summaries(self, scene: int | None = None) -> dict:
        """What the stages add to summary.json (scene=k: of scene k of a batch alone)."""
        out = {}
        for stage in self.stages:
            out.update(stage.summary(scene=scene))
        return out

    def _dt_estimate(self, scene, k: int) -> float:
        """The first step's estimate of scene k of the run (before any stress exists): cfl times the smallest
        element over the fastest signal, or the conduction limit when it is smaller."""
        spacing = min(self._element_sizes(k))
        c_max = max(longitudinal_speed(scene.material(b.material)) for b in scene.bodies)
        v_max = max(math.hypot(*b.velocity) for b in scene.bodies)
        dt = scene.scene.cfl * spacing / (c_max + v_max)
        if self.features.conduction:  # the conduction limit may set the step (fewer substeps allowed than needed)
            dt = min(dt, scene.numerics.conduction_substeps * ConductionStage.host_limit(scene))
        return dt

    def _element_sizes(self, k: int = 0):
        """The smallest particle spacing and cell edge (m) of scene k."""
        lo, hi = self.scene_ranges["particles"][k]
        if self.p and hi > lo:
            yield float(2.0 * self.p.half_spacing.numpy()[lo:hi].min())
        if self.mesh:
            lo, hi = self.scene_ranges["cells"][k]
            if hi > lo:
                edges = self.mesh.topology.edge_lengths(self.mesh.x.numpy())
                yield float(edges[(self.mesh.topology.owner >= lo) & (self.mesh.topology.owner < hi)].min())

    @property
    def counts(self):
        return {"particles": self.p.n if self.p else 0, "nodes": self.mesh.n_nodes if self.mesh else 0,
                "cells": self.mesh.n_cells if self.mesh else 0}

    # -- the step ---------------------------------------------------------
    def _launch_step(self):
        for stage in self.stages:
            if stage.inside is None:  # hooks are launched by their host stage
                stage.launch()

    def prime(self):
        """One step of dt = 0 at the start: B, sound speeds and effective masses of t = 0."""
        if self.steps() == 0 and self.clock.numpy()[ks.DT_HALF] == 0.0:
            self.step()
            c, k = self.clock_values()
            if k[ks.FAULT] != ks.FAULT_NONE:
                self._raise_fault(c, k)

    def step(self):
        if self.use_graph and self.graph is None:
            try:
                with wp.ScopedCapture(device=self.device) as cap:
                    self._launch_step()
                self.graph = cap.graph
            except Exception:  # capture unsupported here: plain launches
                self.use_graph = False
        if self.graph is not None:
            wp.capture_launch(self.graph)
        else:
            self._launch_step()

    # -- advancing ----------------------------------------------------------
    def clock_values(self):
        return self.clock.numpy(), self.counters.numpy()

    def advance_to(self, t_stop: float, max_chunk: int = 1000, max_steps: int | None = None) -> bool:
        """Advance until t = t_stop with velocities synchronised at t_stop; True once there. max_steps: return
        False after that many steps short of it (the state is then mid-leapfrog, as complete as at a stop:
        export_state / import_state go on bit for bit; buildup.py checks its contact pairs between chunks)."""
        c = self.clock.numpy()
        c[ks.T_STOP] = t_stop
        self.clock.assign(c)  # one small host->device copy per stop, not per step
        done = 0
        while True:
            c, k = self.clock_values()
            if k[ks.FAULT] != ks.FAULT_NONE:
                self._raise_fault(c, k)
            over = int(self.p.overflow.numpy()[0]) if self.p else 0  # one device read per chunk of steps
            if over > 0:
                raise SimulationFault(self.overflow_message(c, k, over))
            if c[ks.T_NOW] >= t_stop and c[ks.DT_HALF] == 0.0:
                return True
            if max_steps is not None and done >= max_steps:
                return False
            dt = c[ks.DT_HALF] if c[ks.DT_HALF] > 0 else self.dt_estimate
            n = int(min(max_chunk, max(1, math.ceil((t_stop - c[ks.T_NOW]) / dt) + 1)))
            if max_steps is not None:
                n = min(n, max_steps - done)
            for _ in range(n):
                self.step()
            done += n

    def overflow_message(self, c, k, count: int) -> str:
        """A neighbour list overflowed (c, k: the scene's clock and counters)."""
        cap = f"list capacity {self.p.nbr.shape[0]}"
        nb = next((s for s in self.stages if s.name == "sph_neighbours"), None)
        if nb is not None and nb.skin > 0.0:  # the skinned list (radius support x (1 + skin)) has its own capacity
            cap += f" (the skinned list's: {nb.vnbr.shape[0]}, [numerics] neighbour_skin = {nb.skin:g})"
        return (f"step {k[ks.STEPS]}, t = {c[ks.T_NOW]:.6g} s: a particle has {count} neighbours, more than the "
                f"{cap} (extreme compression?)")

    def _smallest_step_element(self, k, s: int = 0):
        """After a time-step collapse: name the particle with the smallest stable step (of scene s) and the cell
        with the smallest length (host, once)."""
        if self.p:
            k[ks.FAULT_PARTICLE] = stages.sph.smallest_step_particle(self, s)
        lo, hi = self.scene_ranges["cells"][s]
        if self.mesh and hi > lo:
            k[ks.FAULT_CELL] = lo + int(np.argmin(self.mesh.topology.cell_lengths(self.mesh.x.numpy())[lo:hi]))

    def _raise_fault(self, c, k):
        raise SimulationFault(self.fault_message(c, k))

    def fault_message(self, c, k, s: int = 0, names=None, first: int | None = None) -> str:
        """The fault of scene s (c, k: its clock and counters): step, time, body and element, the element's index
        counted within its scene (scene_ranges). In a batch, names are the scene's own body names (by merged body
        index); first (optional) its first particle's index."""
        code = int(k[ks.FAULT])
        if code == ks.FAULT_DT_COLLAPSE:
            self._smallest_step_element(k, s)
        names = names or self.body_names
        msg = f"step {k[ks.FAULT_STEP]}, t = {c[ks.T_NOW]:.6g} s: {FAULT_MESSAGES.get(code, code)}"
        for slot, what, sset in ((ks.FAULT_PARTICLE, "particle", self.p), (ks.FAULT_CELL, "cell", self.mesh),
                                 (ks.FAULT_NODE, "node", self.mesh)):
            i = int(k[slot])
            if sset is None or not 0 <= i < {"particle": getattr(sset, "n", 0), "cell": getattr(sset, "n_cells", 0),
                                             "node": getattr(sset, "n_nodes", 0)}[what]:
                continue
            if what == "particle":
                b, x = int(sset.body.numpy()[i]), sset.x.numpy()[i]
            elif what == "node":
                b, x = int(sset.node_body.numpy()[i]), sset.x.numpy()[i]
            else:
                b = int(sset.cell_body.numpy()[i])
                x = sset.x.numpy()[sset.connectivity[1][sset.connectivity[0][i]]]
            lo = first if what == "particle" and first is not None else \
                self.scene_ranges[{"particle": "particles", "cell": "cells", "node": "nodes"}[what]][s][0]
            msg += f"; body {names[b]!r}, {what} {i - lo} at x = ({', '.join(f'{v:.6g}' for v in x)}) m"  # 2D or 3D
        return msg

    # -- checkpoint / restart (warp_impact/checkpoint.py) ----------------------
    def state_arrays(self) -> dict:
        """name -> wp.array of everything the next step reads: the model and state arrays of the particles and
        the mesh (warp_impact/state.py: not the scratch arrays), the clock (t, the leapfrog's dt^(n-1/2), the
        stop), the counters, the totals and the contact set's state (ContactSet.STATE_ARRAYS)."""
        out = {"clock": self.clock, "counters": self.counters, "totals": self.totals}
        for prefix, obj in (("particles", self.p), ("mesh", self.mesh)):
            if obj is not None:
                model = st.MODEL_ARRAYS[type(obj)]
                out.update({f"{prefix}/{'model/' if k in model else ''}{k}": a
                            for k, a in st.state_arrays(obj).items()})
        if getattr(self, "contact", None) is not None:
            out.update({f"contact/{k}": getattr(self.contact, k) for k in ContactSet.STATE_ARRAYS
                        if isinstance(getattr(self.contact, k, None), wp.array)})
        return out

    def export_state(self) -> dict:
        """Host copies (numpy) of state_arrays()."""
        return {k: a.numpy() for k, a in self.state_arrays().items()}

    def import_state(self, arrays: dict) -> None:
        """Copy a checkpoint's arrays into this solver's (in place: a captured graph stays valid).
        ValueError naming the array when one is missing, has another shape or dtype, or when a model array
        (built from the scene: masses, connectivity, walls) differs from the one rebuilt from the scene."""
        mine = self.state_arrays()
        scratch = {f"{prefix}/{k}" for prefix, kind in (("particles", st.Particles), ("mesh", st.MeshCells))
                   for k in st.SCRATCH_ARRAYS[kind]}  # checkpoints before 2026-12-18 held them too: ignored
        extra = sorted(k for k in set(arrays) - set(mine) - scratch if not k.startswith("contact/"))
        if extra:
            raise ValueError(f"arrays this scene does not have: {', '.join(extra[:4])}")
        for k, a in mine.items():
            if k not in arrays and a.shape[0] == 0:  # an array of an effect the scene does not use (added since)
                continue
            if k not in arrays:
                raise ValueError(f"array {k!r} missing")
            have, got = a.numpy(), np.asarray(arrays[k])
            if have.shape != got.shape or have.dtype != got.dtype:
                raise ValueError(f"array {k!r}: {got.dtype}{list(got.shape)} there, {have.dtype}{list(have.shape)} "
                                 "for this scene")
            if "/model/" in k and have.tobytes() != got.tobytes():
                raise ValueError(f"array {k!r} differs from the one built from this scene")
        for k, a in mine.items():
            if "/model/" not in k and a.size and k in arrays:
                a.assign(np.asarray(arrays[k]))
        if self.contact is not None:
            self.contact.after_import()

    # -- reading back ---------------------------------------------------------
    def body_totals(self) -> np.ndarray:
        """(n_bodies, N_TOTALS) float64: sums and extrema per body at the current state."""
        init = np.zeros((len(self.body_names), ks.N_TOTALS))
        init[:, list(ks.SLOT_MIN)] = np.inf
        init[:, list(ks.SLOT_MAX)] = -np.inf
        self.totals.assign(init)
        if self.p:
            stages.sph.add_totals(self, self.totals)
            if self.contact is not None and self.contact.penalty_on:  # the pairs' springs: internal energy
                self.contact.penalty_totals(self.totals_plan, self.totals, ks.TOT_IE, "particles")
        if self.mesh:
            stages.wilkins.add_totals(self, self.totals)
            if self.contact is not None and self.contact.penalty_on:  # a node's springs on segments
                self.contact.penalty_totals(self.totals_plan, self.totals, ks.TOT_IE, "nodes")
        return self.totals.numpy().copy()

    def time(self) -> float:
        return float(self.clock.numpy()[ks.T_NOW])

    def steps(self) -> int:
        return int(self.counters.numpy()[ks.STEPS])

    def has_temperature(self) -> bool:
        return bool((self.p and self.p.temp.shape[0]) or (self.mesh and self.mesh.temp.shape[0]))

    def singular_fallbacks(self) -> int:
        return int(self.counters.numpy()[ks.SINGULAR])

    def mixture_stats(self, scene: int | None = None) -> dict:
        """Mixture EOS solves that hit the iteration limit, and the most iterations one took (all bodies; of
        scene k of a batch with scene=k: the statistics are kept per material, and a batch's scenes have their
        own materials)."""
        out = {"nonconverged": 0, "max_iterations": 0, "iteration_limit": MIX_MAX_ITER}
        lo, hi = (0, len(self.scene.materials)) if scene is None else self.scene_ranges["materials"][scene]
        for s in (self.p, self.mesh):
            st = getattr(s.materials, "mix_stats", None) if s else None
            if st is not None:
                k = st.numpy().reshape(-1, N_MIX_STATS)[lo:hi]
                out["nonconverged"] += int(k[:, MIX_NONCONVERGED].sum())
                out["max_iterations"] = max(out["max_iterations"], int(k[:, MIX_ITER_MAX].max(initial=0)))
        return out

    def fields(self, names) -> dict:
        """Host copies of the named output fields of the particles (numpy)."""
        return particle_fields(self.p, names)

    def mesh_frame(self, names) -> dict | None:
        """The mesh block of a frame (FrameWriter's layout), or None without mesh bodies."""
        return mesh_frame(self.mesh, names)


def particle_fields(p, names) -> dict:
    """Host copies of the named output fields of particles p (a run's Particles, or one scene's view of them)."""
    out = {}
    if p is None:
        return out
    getters = {
        "velocity": lambda: p.v.numpy(), "pressure": lambda: p.pres.numpy(),
        "plastic_strain": lambda: p.eps_p.numpy(), "density": lambda: p.mass.numpy() / p.vol.numpy(),
        "stress": lambda: _stress(p.dev.numpy(), p.pres.numpy()), "effective_mass": lambda: p.meff.numpy(),
        "internal_energy": lambda: p.energy.numpy(), "body": lambda: p.body.numpy(),
        "material": lambda: p.mat_id.numpy(), "neighbours": lambda: p.count.numpy(),
    }
    if p.temp.shape[0]:
        getters["temperature"] = lambda: p.temp.numpy()
    for name in names:
        if name in getters:
            out[name] = getters[name]()
    return out


def mesh_frame(m, names) -> dict | None:
    """The mesh block of a frame (FrameWriter's layout) of mesh m (a run's MeshCells or one scene's view),
    or None without mesh bodies."""
    if m is None:
        return None
    cells = {
        "pressure": lambda: m.pres.numpy(), "plastic_strain": lambda: m.eps_p.numpy(),
        "density": lambda: m.cell_mass.numpy() / m.vol.numpy(), "stress": lambda: _stress(m.dev.numpy(), m.pres.numpy()),
        "internal_energy": lambda: m.energy.numpy(), "material": lambda: m.mat_id.numpy(),
        "body": lambda: m.cell_body.numpy(),
    }
    if m.temp.shape[0]:
        cells["temperature"] = lambda: m.temp.numpy()
    point_data = {"velocity": m.v.numpy()} if "velocity" in names else {}
    return {"points": m.x.numpy(), "cell_start": m.connectivity[0], "cell_nodes": m.connectivity[1],
            "point_data": point_data, "cell_data": {k: f() for k, f in cells.items() if k in names}}


def _stress(dev, pres):
    """(sxx, syy, sxy, szz) of the full stress from the deviator and the EOS pressure; in 3D (a 6-component
    deviator) (sxx, syy, szz, sxy, syz, sxz)."""
    if dev.shape[1] == 6:
        return np.column_stack([dev[:, :3] - pres[:, None], dev[:, 3:]])
    return np.column_stack([dev[:, 0] - pres, dev[:, 1] - pres, dev[:, 2], -(dev[:, 0] + dev[:, 1]) - pres])
