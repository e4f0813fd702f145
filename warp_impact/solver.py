"""Composes and advances the SPH step; time-step control on the device.

One step (positions x^n, velocities v^(n-1/2), stress at n-1):
  1. neighbour lists at x^n (wp.HashGrid, rebuilt every step);
  2. shape_strain_stress: B^n, L^(n-1/2), stress/volume/energy -> n, dt candidate;
  2b. [conduction on] heat conduction over dt^(n-1/2), sub-cycled (warp_impact/conduction.py), across
      contacts too (between the facets the last contact stage found touching);
  3. forces: a^n (variational corrected-SPH force + pairwise viscosity);
  3b. [[[contact]] normal = "penalty"] the penalty pairs' forces at x^n join a^n (warp_impact/contact.py);
  4. choose_dt: dt^(n+1/2) = cfl * min_i(spacing_i / (c_i + |v_i|)), clamped to the next stop;
  4b. [particle_shift] shift_positions: the particle shift of the step (kernels/sph.py);
  5. integrate: v^(n+1/2) = v^(n-1/2) + a^n (dt^(n-1/2) + dt^(n+1/2)) / 2 (viscous heat at the
     time-centred velocity), x^(n+1) (plus the shift), walls;
  5b. [contact] the contact passes at x^(n+1) (warp_impact/contact.py);
  6. commit_dt: t += dt, step counter.
Everything stays on the device; the host reads the clock once per chunk of
steps. A stop (output / history time) ends with one step of dt^(n+1/2) = 0,
which kicks v by half a step: velocities are then synchronous with x at the
stop, and the next step resumes the leapfrog exactly (kick-drift-kick).
The step is captured once in a graph (CUDA and CPU) and replayed.

A batch (warp_impact/batch.py) is one Solver for several scenes of one
structure: ``Solver(merged, batch=scenes)`` with the scenes' bodies side by
side in the merged scene; each scene keeps its own clock, time step, walls
and conduction substeps (kernels/clock.py), and no neighbour pair crosses
scenes (kernels/neighbors.py: GroupedHashGridList).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import warp as wp

from . import state as st
from .contact import ContactSet
from .kernels import clock as kc
from .kernels import neighbors as kn
from .kernels import sph as ks
from .kernels import wilkins as kw
from .conduction import ConductionStage, apply_initial_temperatures
from .kernels.constitutive import MIX_ITER_MAX, MIX_MAX_ITER, MIX_NONCONVERGED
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
        with wp.ScopedDevice(self.device):
            if f.sph:
                self.K = ks.build_sph(f.scalar, f.axisymmetric, f.use_temperature, f.heating, f.mixture,
                                      f.art_stress, f.shift)
                self.p = st.build_particles(scene, self.K, f.scalar, self.device, f.use_temperature, f.heating,
                                            f.walls, f.strength, index, contact=f.contact, body_scene=body_scene,
                                            art_stress=f.art_stress, shift=f.shift)
                radius = self.p.radius.numpy()
                if batch:
                    sid = self.p.scene.numpy()
                    self.cells = kn.GroupedHashGridList(self.p.n, [float(radius[sid == k].max())
                                                                   for k in range(self.n_scenes)],
                                                        self.p.scene, self.device)
                    # one build before the step is captured: the grouped grid allocates its keys on the first
                    self.cells.build(self.p.x, self.p.body, self.p.radius, self.p.nbr, self.p.count, self.p.overflow)
                elif f.contact:
                    # The contact stage builds a wp.HashGrid in the same captured step, and Warp (1.19-1.20)
                    # updates every HashGrid's device descriptor from ONE static host copy, which a CUDA graph
                    # re-reads at each replay: two HashGrids in one graph swap descriptors on the GPU (wrong
                    # neighbours, illegal memory accesses; measured on an H200). Only one HashGrid per step.
                    self.cells = kn.CellList(self.p.n, float(radius.max()), self.device)
                else:
                    self.cells = kn.HashGridList(self.p.n, float(radius.max()), self.device)
            if f.wilkins:
                self.KW = kw.build_wilkins(f.scalar, f.axisymmetric, f.use_temperature, f.heating, f.local,
                                           f.mixture)
                self.mesh = st.build_mesh(scene, self.KW, f.scalar, self.device, f.use_temperature, f.heating,
                                          f.walls, f.strength, index, f.local)
            if scene.initial:
                apply_initial_temperatures(scene, self.p, self.mesh, index)
            self.contact = ContactSet(scene, f.scalar, self.device, self.p, self.mesh, f.axisymmetric) \
                if f.contact else None
            self.conduction = None
            if f.conduction:
                self.conduction = ConductionStage(scene, f.scalar, f.axisymmetric, self.device, self.p, self.mesh,
                                                  index, contact=self.contact, n_scenes=self.n_scenes)
            self.dt_estimates = [self._dt_estimate(sc, k) for k, sc in enumerate(scenes)]
            self.dt_estimate = self.dt_estimates[0]
            self.clock, self.counters = st.new_clock(self.device, 0.0, [1e-3 * d for d in self.dt_estimates],
                                                     [sc.scene.cfl for sc in scenes])
            self.totals = wp.zeros((len(self.body_names), ks.N_TOTALS), dtype=wp.float64, device=self.device)
            self.body_t0 = wp.array(np.array([b.temperature for b in scene.bodies]), dtype=wp.float64)
        self.av = (f.scalar(nu.artificial_viscosity_linear), f.scalar(nu.artificial_viscosity_quadratic))
        self.mesh_av = (f.scalar(nu.mesh_viscosity_linear), f.scalar(nu.mesh_viscosity_quadratic))
        self.hourglass = f.scalar(nu.hourglass)
        self.hourglass_stiffness = f.scalar(nu.hourglass_stiffness)
        self.subzonal = f.scalar(nu.subzonal_pressure)
        self.inv_h_factor = f.scalar(1.0 / nu.smoothing_length)
        self.guard = f.scalar(nu.singular_guard)
        self.art_eps = f.scalar(nu.artificial_stress)
        self.art_dx = f.scalar(1.0 / nu.smoothing_length)  # the artificial stress' reference distance / h
        self.shift_coef = f.scalar(nu.particle_shift)
        self.use_graph = use_graph
        self.graph = None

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
        if self.p:
            half = self.p.half_spacing.numpy()
            if self.p.scene.shape[0]:
                half = half[self.p.scene.numpy() == k]
            yield float(2.0 * half.min())
        if self.mesh:
            cs, cn = self.mesh.connectivity
            x = self.mesh.x.numpy()
            nxt = np.arange(len(cn)) + 1
            nxt[cs[1:] - 1] = cs[:-1]
            yield float(np.linalg.norm(x[cn[nxt]] - x[cn], axis=1).min())

    @property
    def counts(self):
        return {"particles": self.p.n if self.p else 0, "nodes": self.mesh.n_nodes if self.mesh else 0,
                "cells": self.mesh.n_cells if self.mesh else 0}

    # -- the step ---------------------------------------------------------
    def _launch_step(self):
        K, KW, p, m, d = self.K, self.KW, self.p, self.mesh, self.device
        if p:
            self.cells.build(p.x, p.body, p.radius, p.nbr, p.count, p.overflow)
            self.launch_sph_update()
        if m:
            self.launch_cell_update()
        if self.conduction:
            self.conduction.launch(self.clock)
        if p:
            self.launch_sph_forces()
            if self.contact:
                self._effective_masses()
                if self.contact.penalty_on:  # [[contact]] normal = "penalty": the pair forces join a^n
                    self.contact.launch_penalty()
        if self.features.local:
            wp.launch(kc.choose_dt_local, 1, inputs=[self.clock, self.counters], device=d)
        else:
            wp.launch(kc.choose_dt, self.n_scenes, inputs=[self.clock, self.counters], device=d)
        if p:
            if self.features.shift:  # at x^n with dt^(n+1/2): integrate adds it to the drift
                wp.launch(K.shift_positions, p.n,
                          inputs=[p.mass, p.h, self.shift_coef, p.scene, self.clock, self.counters, p.x, p.sound,
                                  p.vol_next, p.nbr, p.count], outputs=[p.shift_dx], device=d)
            wp.launch(
                K.integrate,
                p.n,
                inputs=[p.materials, p.mat_id, p.mass, p.half_spacing, p.wall_point, p.wall_normal, p.scene,
                        self.clock, p.acc, p.edot, p.av_acc, p.art_acc, p.art_edot, p.vol_next, p.shift_dx, p.vol, p.x, p.v,
                        p.energy, p.temp, p.peak_t, p.impulse, self.counters],
                device=d,
            )
        if m:
            if self.features.local:
                wp.launch(KW.cell_impulse, m.n_cells,
                          inputs=[m.cell_start, self.clock, self.counters, m.cell_dt, m.cell_level, m.cell_elapsed,
                                  m.corner_force, m.corner_impulse], device=d)
            wp.launch(KW.node_update, m.n_nodes,
                      inputs=[m.node_mass, m.node_start, m.node_corners, m.on_axis, m.wall_point, m.wall_normal, self.clock,
                              m.corner_force, m.corner_impulse, m.x, m.v, m.impulse, self.counters],
                      device=d)
            # after the kick: the hourglass work at the time-centred velocity
            wp.launch(KW.cell_heat, m.n_cells,
                      inputs=[m.materials, m.mat_id, m.cell_start, m.cell_nodes, m.cell_mass, m.hg_power, m.corner_hg,
                              m.v, self.clock, self.counters, m.cell_level, m.cell_elapsed, m.energy, m.temp,
                              m.peak_t], device=d)
        if self.contact:
            self.contact.launch()
        wp.launch(kc.commit_dt, self.n_scenes, inputs=[self.clock, self.counters], device=d)

    def launch_sph_update(self):
        """shape_strain_stress over the particles with the current neighbour lists (also used by tests)."""
        p = self.p
        wp.launch(self.K.shape_strain_stress, p.n,
                  inputs=[p.materials, p.table, p.mat_id, p.mass, p.h, self.inv_h_factor, self.guard, p.scene,
                          p.x, p.v, p.nbr, p.count, self.clock, p.vol,
                          p.dev, p.pres, p.energy, p.eps_p, p.w_plastic, p.temp, p.peak_p, p.peak_t, self.counters],
                  outputs=[p.bmat, p.sound, p.av_switch, p.vol_next, p.self_grad], device=self.device)

    def launch_sph_forces(self):
        """forces over the particles: acc, the viscous heating rate (and the artificial stress' part and work
        rate when the scene has it) from the state shape_strain_stress left (also used by tests)."""
        p = self.p
        if self.features.art_stress:
            wp.launch(self.K.tensile_stress, p.n, inputs=[self.art_eps, p.dev, p.pres], outputs=[p.art_r],
                      device=self.device)
        wp.launch(self.K.forces, p.n,
                  inputs=[p.mass, p.h, self.av[0], self.av[1], self.art_dx, p.scene, self.clock, self.counters,
                          p.x, p.v, p.vol, p.vol_next, p.dev, p.pres, p.sound, p.av_switch, p.bmat, p.self_grad, p.nbr,
                          p.count, p.art_r],
                  outputs=[p.acc, p.edot, p.av_acc, p.art_acc, p.art_edot], device=self.device)

    def launch_cell_update(self):
        """Geometry, velocity gradient, stress and corner forces of every cell (one stage of the step)."""
        m = self.mesh
        wp.launch(
            self.KW.cell_update,
            m.n_cells,
            inputs=[m.materials, m.table, m.mat_id, m.cell_start, m.cell_nodes, m.cell_mass, self.mesh_av[0],
                    self.mesh_av[1], self.hourglass, self.hourglass_stiffness, self.subzonal, m.x_ref, m.x, m.v,
                    self.clock, m.vol, m.dev, m.pres, m.energy, m.eps_p, m.w_plastic, m.temp, m.peak_p, m.peak_t,
                    self.counters, m.cell_level, m.cell_t_last, m.corner_x_prev, m.cell_dt, m.cell_elapsed],
            outputs=[m.visc, m.corner_force, m.hg_power, m.corner_hg, m.hg_energy],
            device=self.device,
        )

    def _effective_masses(self):
        p = self.p
        wp.launch(self.K.effective_mass, p.n, inputs=[p.h, p.x, p.vol, p.mass, p.bmat, p.nbr, p.count, p.meff,
                                                      p.shepard], device=self.device)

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

    def advance_to(self, t_stop: float, max_chunk: int = 1000):
        """Advance until t = t_stop with velocities synchronised at t_stop."""
        c = self.clock.numpy()
        c[ks.T_STOP] = t_stop
        self.clock.assign(c)  # one small host->device copy per stop, not per step
        while True:
            c, k = self.clock_values()
            if k[ks.FAULT] != ks.FAULT_NONE:
                self._raise_fault(c, k)
            over = int(self.p.overflow.numpy()[0]) if self.p else 0  # one device read per chunk of steps
            if over > 0:
                raise SimulationFault(self.overflow_message(c, k, over))
            if c[ks.T_NOW] >= t_stop and c[ks.DT_HALF] == 0.0:
                return
            dt = c[ks.DT_HALF] if c[ks.DT_HALF] > 0 else self.dt_estimate
            n = int(min(max_chunk, max(1, math.ceil((t_stop - c[ks.T_NOW]) / dt) + 1)))
            for _ in range(n):
                self.step()

    def overflow_message(self, c, k, count: int) -> str:
        """A neighbour list overflowed (c, k: the scene's clock and counters)."""
        return (f"step {k[ks.STEPS]}, t = {c[ks.T_NOW]:.6g} s: a particle has {count} neighbours, more than the "
                f"list capacity {self.p.nbr.shape[0]} (extreme compression?)")

    def _smallest_step_element(self, k, s: int = 0):
        """After a time-step collapse: name the particle with the smallest stable step (of scene s) and the cell
        with the smallest length (host, once)."""
        if self.p:
            p = self.p
            speed = p.sound.numpy() + np.linalg.norm(p.v.numpy(), axis=1)
            dt = 2.0 * p.half_spacing.numpy() / np.maximum(speed, 1e-30)
            if p.scene.shape[0]:
                dt[p.scene.numpy() != s] = np.inf
            k[ks.FAULT_PARTICLE] = int(np.argmin(dt))
        if self.mesh:
            cs, cn = self.mesh.connectivity
            x = self.mesh.x.numpy()
            owner = np.repeat(np.arange(len(cs) - 1), np.diff(cs))
            nxt = np.arange(len(cn)) + 1
            nxt[cs[1:] - 1] = cs[:-1]
            a, b = x[cn], x[cn[nxt]]
            cr = a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]
            area = np.bincount(owner, cr) / 2
            cen = np.column_stack([np.bincount(owner, (a[:, 0] + b[:, 0]) * cr),
                                   np.bincount(owner, (a[:, 1] + b[:, 1]) * cr)]) / (6 * area[:, None])
            e = b - a
            r = cen[owner] - a
            d = np.abs(r[:, 0] * e[:, 1] - r[:, 1] * e[:, 0]) / np.maximum(np.linalg.norm(e, axis=1), 1e-300)
            lmin = np.full(len(area), np.inf)
            np.minimum.at(lmin, owner, 2 * d)
            k[ks.FAULT_CELL] = int(np.argmin(lmin))

    def _raise_fault(self, c, k):
        raise SimulationFault(self.fault_message(c, k))

    def fault_message(self, c, k, s: int = 0, names=None, first: int = 0) -> str:
        """The fault of scene s (c, k: its clock and counters): step, time, body and element. In a batch,
        names are the scene's own body names (by merged body index) and first its first particle's index."""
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
            msg += f"; body {names[b]!r}, {what} {i - first if what == 'particle' else i} at x = ({x[0]:.6g}, " \
                   f"{x[1]:.6g}) m"
        return msg

    # -- checkpoint / restart (warp_impact/checkpoint.py) ----------------------
    def state_arrays(self) -> dict:
        """name -> wp.array of everything the next step reads: all particle and mesh arrays, the clock
        (t, the leapfrog's dt^(n-1/2), the stop), the counters and the totals."""
        out = {"clock": self.clock, "counters": self.counters, "totals": self.totals}
        for prefix, obj in (("particles", self.p), ("mesh", self.mesh)):
            if obj is not None:
                model = st.MODEL_ARRAYS[type(obj)]
                out.update({f"{prefix}/{'model/' if k in model else ''}{k}": a
                            for k, a in st.state_arrays(obj).items()})
        if getattr(self, "contact", None) is not None:  # its work arrays are gathered anew each step; saved anyway
            for k, a in vars(self.contact).items():
                for j, b in ([(None, a)] if isinstance(a, wp.array) else enumerate(a) if isinstance(a, list) else []):
                    if isinstance(b, wp.array):
                        out[f"contact/{k}" + ("" if j is None else f"_{j}")] = b
        return out

    def export_state(self) -> dict:
        """Host copies (numpy) of state_arrays()."""
        return {k: a.numpy() for k, a in self.state_arrays().items()}

    def import_state(self, arrays: dict) -> None:
        """Copy a checkpoint's arrays into this solver's (in place: a captured graph stays valid).
        ValueError naming the array when one is missing, has another shape or dtype, or when a model array
        (built from the scene: masses, connectivity, walls) differs from the one rebuilt from the scene."""
        mine = self.state_arrays()
        extra = sorted(set(arrays) - set(mine))
        if extra:
            raise ValueError(f"arrays this scene does not have: {', '.join(extra[:4])}")
        for k, a in mine.items():
            if k not in arrays:
                raise ValueError(f"array {k!r} missing")
            have, got = a.numpy(), np.asarray(arrays[k])
            if have.shape != got.shape or have.dtype != got.dtype:
                raise ValueError(f"array {k!r}: {got.dtype}{list(got.shape)} there, {have.dtype}{list(have.shape)} "
                                 "for this scene")
            if "/model/" in k and have.tobytes() != got.tobytes():
                raise ValueError(f"array {k!r} differs from the one built from this scene")
        for k, a in mine.items():
            if "/model/" not in k and a.size:
                a.assign(np.asarray(arrays[k]))
        if self.contact is not None:
            self.contact.after_import()

    # -- reading back ---------------------------------------------------------
    def body_totals(self) -> np.ndarray:
        """(n_bodies, N_TOTALS) float64: sums and extrema per body at the current state."""
        K, KW, p, m, d = self.K, self.KW, self.p, self.mesh, self.device
        init = np.zeros((len(self.body_names), ks.N_TOTALS))
        init[:, [ks.TOT_XMIN, ks.TOT_YMIN]] = np.inf
        init[:, [ks.TOT_XMAX, ks.TOT_YMAX, ks.TOT_TMAX, ks.TOT_EPSMAX, ks.TOT_PEAK_P, ks.TOT_PEAK_T]] = -np.inf
        self.totals.assign(init)
        if p:
            self._effective_masses()
            wp.launch(
                K.body_totals,
                p.n,
                inputs=[p.materials, p.mat_id, p.body, self.body_t0, p.mass, p.half_spacing, p.x, p.v, p.energy,
                        p.eps_p, p.w_plastic, p.temp, p.peak_p, p.peak_t, p.meff, p.impulse, self.totals],
                device=d,
            )
        if p and self.contact is not None and self.contact.penalty_on:  # the pairs' springs: internal energy
            self.contact.penalty_totals(self.totals, ks.TOT_IE)
        if m:
            wp.launch(KW.node_totals, m.n_nodes, inputs=[m.node_body, m.node_mass, m.x, m.v, m.impulse, self.totals],
                      device=d)
            wp.launch(KW.cell_totals, m.n_cells,
                      inputs=[m.materials, m.mat_id, m.cell_body, self.body_t0, m.cell_mass, m.energy, m.eps_p,
                              m.w_plastic, m.temp, m.peak_p, m.peak_t, self.totals],
                      device=d)
        return self.totals.numpy().copy()

    def time(self) -> float:
        return float(self.clock.numpy()[ks.T_NOW])

    def steps(self) -> int:
        return int(self.counters.numpy()[ks.STEPS])

    def has_temperature(self) -> bool:
        return bool((self.p and self.p.temp.shape[0]) or (self.mesh and self.mesh.temp.shape[0]))

    def singular_fallbacks(self) -> int:
        return int(self.counters.numpy()[ks.SINGULAR])

    def mixture_stats(self) -> dict:
        """Mixture EOS solves that hit the iteration limit, and the most iterations one took (all bodies)."""
        out = {"nonconverged": 0, "max_iterations": 0, "iteration_limit": MIX_MAX_ITER}
        for s in (self.p, self.mesh):
            st = getattr(s.materials, "mix_stats", None) if s else None
            if st is not None:
                k = st.numpy()
                out["nonconverged"] += int(k[MIX_NONCONVERGED])
                out["max_iterations"] = max(out["max_iterations"], int(k[MIX_ITER_MAX]))
        return out

    def fields(self, names) -> dict:
        """Host copies of the named output fields of the particles (numpy)."""
        p = self.p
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

    def mesh_frame(self, names) -> dict | None:
        """The mesh block of a frame (FrameWriter's layout), or None without mesh bodies."""
        m = self.mesh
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
    """(sxx, syy, sxy, szz) of the full stress from the deviator and the EOS pressure."""
    return np.column_stack([dev[:, 0] - pres, dev[:, 1] - pres, dev[:, 2], -(dev[:, 0] + dev[:, 1]) - pres])
