"""Contact stages: the penalty pairs' forces (join a^n) and the kinematic passes at x^(n+1)
(warp_impact/contact.py: ContactSet)."""

from __future__ import annotations

import warp as wp

from ..kernels.ledger import build_ledger
from .base import Stage, launch


class Penalty(Stage):
    """[[contact]] normal = "penalty": the pairs' spring forces at x^n join the particles' a^n and the nodes' kick."""
    name = "contact_penalty"

    @staticmethod
    def needed(s) -> bool:
        return s.contact is not None and s.contact.penalty_on

    def launch(self):
        self.s.contact.launch_penalty()


class Passes(Penalty):
    """The contact passes at x^(n+1): features, loads, impulses, position corrections (and heat pairs)."""
    name = "contact_passes"

    def __init__(self, solver):
        super().__init__(solver)
        self.ledger = None  # [output] dissipation: the particles' velocities before the passes, the ledger kernel
        if solver.features.dissipation and solver.p is not None:
            self.v_pre = wp.empty_like(solver.p.v)
            self.ledger = build_ledger(solver.scalar)

    @staticmethod
    def needed(s) -> bool:
        return s.contact is not None

    def launch(self):
        s = self.s
        if self.ledger is None:
            s.contact.launch()
            return
        wp.copy(self.v_pre, s.p.v)
        s.contact.launch()
        launch(self.ledger, s.p.n, s.p, s.sph_params, s.clocks, device=s.device, v_pre=self.v_pre)

    def summary(self, scene: int | None = None) -> dict:
        """summary.json "contacts": the pairs and their rules (scene=k: scene k's of a batch, by its names)."""
        return {"contacts": self.s.contact.describe(self.s.scene, scene)}
