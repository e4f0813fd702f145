"""The step as an ordered list of stages (one module per effect; warp_impact/stages/base.py says what a
stage is). A run's step is the stages of STEP that it needs, in this order:

  sph_neighbours      neighbour lists at x^n
  sph_strain_stress   B^n, L^(n-1/2): stress, volume and energy to level n, dt candidate
  wilkins_cells       the cells: geometry, strain rate, stress, corner forces, dt candidate
  conduction          heat over dt^(n-1/2), sub-cycled, across contacts too
  sph_forces          a^n
  sph_effective_masses  (contact) effective masses and Shepard sums at x^n
  contact_penalty     (normal = "penalty") the pair forces join a^n
  choose_dt           dt^(n+1/2), clamped to the next stop
  sph_integrate       (particle shift,) kick, drift, walls
  wilkins_nodes       (local steps: cell impulses,) node kick, drift, walls; hourglass heat
  contact_passes      the contact passes at x^(n+1)
  commit_dt           t += dt
"""

from . import clock, conduction, contact, sph, wilkins
from .base import Stage, kernel_args, launch

STEP = (sph.Neighbours, sph.StrainStress, wilkins.Cells, conduction.Conduction, sph.Forces, sph.EffectiveMasses,
        contact.Penalty, clock.ChooseDt, sph.Integrate, wilkins.Nodes, contact.Passes, clock.CommitDt)


def build_step(solver) -> list:
    """The stages this run needs, in step order (each built once: allocations happen here)."""
    return [cls(solver) for cls in STEP if cls.needed(solver)]


__all__ = ["STEP", "Stage", "build_step", "kernel_args", "launch"]
