"""SPH stages: neighbour lists, strain and stress, forces, the kick and drift (kernels/sph.py).

Methods: docs/methods.md (corrected SPH). The kernels of one run's variant come from
kernels/sph.py build_sph (precision x geometry x thermal features x the optional terms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from ..kernels import neighbors as kn
from .base import Stage, launch


@dataclass
class SphParams:
    """Model: the SPH numerics in the run's precision, named as the kernels' parameters."""
    inv_h_factor: object  # spacing / h
    guard: object  # singular_guard of the moment matrix
    av_linear: object  # pairwise artificial viscosity
    av_quadratic: object
    art_dx: object  # the artificial stress' reference distance / h
    art_eps: object  # artificial stress epsilon (0: off)
    coef: object  # particle shift coefficient (0: off)
    gravity: object  # vec2 (vec3 in 3D) [scene] gravity (m/s^2), added to a^n in the kick (0: adds exactly nothing)

    @classmethod
    def from_numerics(cls, nu, scalar, gravity=(0.0, 0.0)):
        return cls(inv_h_factor=scalar(1.0 / nu.smoothing_length), guard=scalar(nu.singular_guard),
                   av_linear=scalar(nu.artificial_viscosity_linear),
                   av_quadratic=scalar(nu.artificial_viscosity_quadratic),
                   art_dx=scalar(1.0 / nu.smoothing_length), art_eps=scalar(nu.artificial_stress),
                   coef=scalar(nu.particle_shift), gravity=wp.types.vector(len(gravity), scalar)(*gravity))


def pair_arrays(s) -> dict:
    """The hook of the pair kernels: the arrays they read at a neighbour j, by name. With a symmetry line the
    particle arrays extended by the mirror particles' slots (stages/symmetry.py: Mirror); else {} (the
    particle set's own arrays)."""
    return s.mirror.arrays if s.mirror is not None else {}


class _SphStage(Stage):
    @staticmethod
    def needed(s) -> bool:
        return s.features.sph

    def _launch(self, kernel, dim=None, **named):
        s = self.s
        launch(kernel, s.p.n if dim is None else dim, s.p, s.sph_params, s.clocks, device=s.device,
               **{**pair_arrays(s), **named})


class Neighbours(_SphStage):
    """Neighbour lists at x^n, rebuilt every step; in a batch no pair crosses scenes. [numerics] neighbour_skin
    > 0: Verlet lists (kernels/neighbors.py), the list of radius support x (1 + skin) rebuilt when a particle has
    moved more than half the skin times the smallest support of its body since the last build (one rule for all
    scenes of a batch), decided on the device (a flag and wp.capture_if: no host read in the captured step)."""
    name = "sph_neighbours"

    def __init__(self, solver):
        super().__init__(solver)
        p, d = solver.p, solver.device
        self.skin = skin = float(solver.scene.numerics.neighbour_skin)
        radius = p.radius.numpy() * (1.0 + skin)  # the built list's radius (the support where skin = 0)
        self.builds = wp.zeros(1, dtype=int, device=d)  # builds with a skin (else one a step)
        if skin > 0.0:
            dim = solver.features.dim
            vcap = int(math.ceil(p.nbr.shape[0] * (1.0 + skin) ** dim))
            self.vnbr = wp.zeros((vcap, p.n), dtype=int, device=d)
            self.vcount = wp.zeros(p.n, dtype=int, device=d)
            self.vradius = wp.array(radius, dtype=wp.float64, device=d)
            body = p.body.numpy()
            rmin = {b: float(p.radius.numpy()[body == b].min()) for b in np.unique(body)}
            # a pair (i, j) of a body nears by at most |dx_i| + |dx_j| <= skin x its smallest support
            self.limit2 = wp.array(np.array([(0.5 * skin * rmin[b]) ** 2 for b in body]), dtype=wp.float64,
                                   device=d)
            self.x_ref = wp.clone(p.x)
            self.flag = wp.ones(1, dtype=int, device=d)  # 1: build at the next step
        if solver.batched and solver.features.contact:  # each scene's CellList, as in its run (below)
            sid = p.scene.numpy()
            self.cells = kn.GroupedCellList([(int((sid == k).sum()), float(radius[sid == k].max()))
                                             for k in range(solver.n_scenes)], p.scene, d)
        elif solver.batched:
            sid = p.scene.numpy()
            self.cells = kn.GroupedHashGridList(p.n, [float(radius[sid == k].max()) for k in range(solver.n_scenes)],
                                                p.scene, d)
            self._build()  # one build before the step is captured: the grouped grid allocates its keys on the first
        elif solver.features.contact and solver.features.dim == 2:
            # (3D: the contact's pair forces query this stage's grid, kernels/contact3d.py: no second HashGrid)
            # The contact stage builds a wp.HashGrid in the same captured step, and Warp (1.19-1.20) updates every
            # HashGrid's device descriptor from ONE static host copy, which a CUDA graph re-reads at each replay:
            # two HashGrids in one graph swap descriptors on the GPU (wrong neighbours, illegal memory accesses;
            # measured on an H200). Only one HashGrid per step.
            self.cells = kn.CellList(p.n, float(radius.max()), d, n_points=self.n_points)
        else:
            self.cells = kn.HashGridList(p.n, float(radius.max()), d, n_points=self.n_points,
                                         dim=solver.features.dim)
        if skin > 0.0 and not solver.batched:
            self._build()  # allocates the grid's buffers before capture (a conditional graph node may not)
        if skin > 0.0:  # the builds above were for allocation only: build again at the first step
            self.flag.fill_(1)
            self.builds.zero_()

    @property
    def n_points(self) -> int:
        """The neighbour candidates: the particles, and the mirror particles of a symmetry line after them."""
        return self.s.mirror.n_points if self.s.mirror is not None else self.s.p.n

    def _build(self):
        p = self.s.p
        a = pair_arrays(self.s)
        if self.skin == 0.0:
            self.cells.build(a.get("x", p.x), a.get("body", p.body), p.radius, p.nbr, p.count, p.overflow)
            return
        self.cells.build(a.get("x", p.x), a.get("body", p.body), self.vradius, self.vnbr, self.vcount, p.overflow)
        wp.copy(self.x_ref, p.x)
        launch(kn.built, 1, self, device=self.s.device)

    def launch(self):
        if self.skin == 0.0:
            self._build()
            return
        p, dev = self.s.p, self.s.device
        launch(kn.moved_past, p.n, self, device=dev, x=p.x)
        wp.capture_if(self.flag, on_true=self._build)
        launch(kn.keep_within, p.n, self, device=dev, x=pair_arrays(self.s).get("x", p.x), radius=p.radius,
               scene=p.scene, nbr=p.nbr, count=p.count, overflow=p.overflow)

    def summary(self, scene: int | None = None) -> dict:
        """With a skin: the number of list builds (a batch's rule and count are those of all its scenes)."""
        return {"neighbour_builds": self.n_builds()} if self.skin > 0.0 else {}

    def n_builds(self) -> int:
        """The list builds so far (host read)."""
        return int(self.builds.numpy()[0]) if self.skin > 0.0 else self.s.steps()


class StrainStress(_SphStage):
    """B^n, L^(n-1/2); stress, volume and energy to level n; the time-step candidate."""
    name = "sph_strain_stress"

    def launch(self):
        self._launch(self.s.K.shape_strain_stress)


class Forces(_SphStage):
    """a^n: the variational corrected-SPH force, the pairwise viscosity (and the artificial stress)."""
    name = "sph_forces"

    def launch(self):
        K = self.s.K
        if self.s.features.art_stress:  # the mirror particles' R too (their stress is a mirror's)
            self._launch(K.tensile_stress, None if self.s.mirror is None else self.s.mirror.n_points)
        self._launch(K.forces)


class EffectiveMasses(_SphStage):
    """Effective masses and Shepard sums at x^n (the contact's SPH masses and surface test; with [numerics]
    sph_inertia = "effective" the particles' inertia in the kick)."""
    name = "sph_effective_masses"

    @staticmethod
    def needed(s) -> bool:
        return s.features.sph and ((s.features.contact and s.features.dim == 2) or s.features.eff_inertia)

    def launch(self):
        effective_masses(self.s)


def effective_masses(s) -> None:
    """Effective masses (eq. 1.30) and Shepard sums of every particle at the current state."""
    launch(s.K.effective_mass, s.p.n, s.p, device=s.device, **pair_arrays(s))


class Integrate(_SphStage):
    """[particle_shift] the shift at x^n with dt^(n+1/2); the kick (gravity; viscous heat at the time-centred
    velocity), the drift (plus the shift) and the rigid walls (their friction work into internal energy)."""
    name = "sph_integrate"

    def launch(self):
        p, K = self.s.p, self.s.K
        if self.s.features.shift:
            # the shift reads the volumes of level n
            self._launch(K.shift_positions, vol=pair_arrays(self.s).get("vol_next", p.vol_next))
        self._launch(K.integrate)


def add_totals(s, totals) -> None:
    """Add the particles' sums and extrema per body to totals (the effective masses first)."""
    effective_masses(s)
    s.totals_plan["particles"].add(s.K.body_totals, s.p, body_t0=s.body_t0, totals=totals)


def smallest_step_particle(s, scene: int = 0) -> int:
    """After a time-step collapse: the particle (of that scene) with the smallest stable step (host)."""
    p = s.p
    speed = p.sound.numpy() + np.linalg.norm(p.v.numpy(), axis=1)
    dt = 2.0 * p.half_spacing.numpy() / np.maximum(speed, 1e-30)
    if p.scene.shape[0]:
        dt[p.scene.numpy() != scene] = np.inf
    return int(np.argmin(dt))
