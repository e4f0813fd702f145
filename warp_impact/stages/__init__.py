"""The step as an ordered list of stages (one module per effect; warp_impact/stages/base.py says what a
stage is). A run's step is the stages of STEP that it needs, in this order:

  sph_mirror          (symmetry line) the mirror particles' slots; their x, v, vol at x^n
  sph_neighbours      neighbour lists at x^n
  sph_strain_stress   B^n, L^(n-1/2): stress, volume and energy to level n, dt candidate
  sph_mirror_stress   (symmetry line) the mirror particles' stress, B, sound speed, volume of level n
  wilkins_cells       the cells: geometry, strain rate, stress, corner forces, dt candidate
  conduction          heat over dt^(n-1/2), sub-cycled, across contacts too
  sph_forces          a^n
  sph_effective_masses  (contact) effective masses and Shepard sums at x^n
  contact_penalty     (normal = "penalty") the pair forces join a^n
  choose_dt           dt^(n+1/2), clamped to the next stop
  sph_integrate       (particle shift,) kick, drift, walls
  sph_keep_particles  (symmetry line) a particle past the line is put back on it
  wilkins_nodes       (local steps: cell impulses,) node kick, drift, walls; hourglass heat
  wilkins_slide       (symmetry line; a hook of wilkins_nodes, before its heat) the nodes on the line slide
  contact_passes      the contact passes at x^(n+1)
  commit_dt           t += dt
"""

from . import clock, conduction, contact, sph, symmetry, wilkins
from .base import Stage, kernel_args, launch

STEP = (symmetry.Mirror, sph.Neighbours, sph.StrainStress, symmetry.MirrorStress, wilkins.Cells,
        conduction.Conduction, sph.Forces, sph.EffectiveMasses, contact.Penalty, clock.ChooseDt, sph.Integrate,
        symmetry.KeepParticles, wilkins.Nodes, symmetry.Slide, contact.Passes, clock.CommitDt)


def build_step(solver) -> list:
    """The stages this run needs, in step order (each built once: allocations happen here); a hook stage is
    handed to the stage it names (``Stage.inside``), which launches it."""
    step = [cls(solver) for cls in STEP if cls.needed(solver)]
    for st in step:
        if st.inside is not None:
            next(host for host in step if host.name == st.inside).hooks.append(st)
    return step


__all__ = ["STEP", "Stage", "build_step", "kernel_args", "launch"]
