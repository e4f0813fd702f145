"""The clock's stages: the next step's size (per scene) and its commit (kernels/clock.py)."""

from __future__ import annotations

from dataclasses import dataclass

import warp as wp

from ..kernels import clock as kc
from .base import Stage, launch


@dataclass
class Clocks:
    """State: the clock (time, leapfrog steps, next stop, ... per scene) and the counters (steps, faults)."""
    clock: wp.array
    counters: wp.array


class ChooseDt(Stage):
    """dt^(n+1/2) = the smallest candidate of the stages, clamped to the next stop (the local variant keeps
    the base step through a cycle of levels)."""
    name = "choose_dt"

    @staticmethod
    def needed(s) -> bool:
        return True

    def launch(self):
        s = self.s
        if s.features.local:
            launch(kc.choose_dt_local, s.n_scenes, s.clocks, device=s.device)
        else:
            launch(kc.choose_dt, s.n_scenes, s.clocks, device=s.device)


class CommitDt(ChooseDt):
    """t += dt^(n+1/2), the step counter."""
    name = "commit_dt"

    def launch(self):
        launch(kc.commit_dt, self.s.n_scenes, self.s.clocks, device=self.s.device)
