"""Which effects a scene calls for -> which arrays exist and which stages run.

Decided once per run; kernels are specialised on these flags at build time
(kernels/sph.py: build_sph), so an effect that is off costs nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import warp as wp

from .scene import heat_conducts, temperature_dependent


@dataclass(frozen=True)
class Features:
    scalar: type  # wp.float32 | wp.float64
    axisymmetric: bool
    strength: bool  # deviatoric stress (false: hydrodynamic, G = 0)
    heating: bool  # plastic + viscous work raise the temperature
    use_temperature: bool  # a temperature array exists (heating or T-dependent yield)
    walls: tuple  # rigid walls in force (Boundary entries)
    sph: bool
    wilkins: bool
    local: bool  # local (per-cell) time steps for Wilkins cells
    conduction: bool = False  # heat conducts within bodies (thermal on and some conductivity > 0)
    contact: bool = False  # bodies in contact (more than one body and contact not "off")
    mixture: bool = False  # a body's material is a mixture: kernels with the mixture rules
    art_stress: bool = False  # SPH artificial stress ([numerics] artificial_stress > 0 and an SPH body)
    shift: bool = False  # SPH particle shift ([numerics] particle_shift > 0 and an SPH body)
    eff_inertia: bool = False  # SPH inertia = the effective masses ([numerics] sph_inertia = "effective")
    symmetry: tuple = ()  # symmetry lines (Boundary entries; at most one): mirror particles, sliding nodes
    dim: int = 2  # 3: geometry = "3d" (kernels/sph.py build_sph(dim=3); symmetry: up to three planes)
    dissipation: bool = False  # [output] dissipation: the walls' and contact passes' kinetic-energy ledgers


def features(scene) -> Features:
    used = {b.material for b in scene.bodies}
    by_name = {m.name: m for m in scene.materials}
    t_dep = any(temperature_dependent(by_name[m], by_name) for m in used)
    heating = bool(scene.physics.thermal)
    contact = scene.physics.contact
    walls = tuple(b for b in scene.boundaries if b.type == "rigid_wall") if contact != "off" else ()
    return Features(
        scalar=wp.float64 if scene.scene.precision == "float64" else wp.float32,
        axisymmetric=scene.scene.geometry == "axisymmetric",
        strength=bool(scene.physics.strength),
        heating=heating,
        use_temperature=heating or t_dep,
        walls=walls,
        sph=any(b.method == "sph" for b in scene.bodies),
        wilkins=any(b.method == "wilkins" for b in scene.bodies),
        local=scene.scene.time_stepping == "local",
        conduction=heat_conducts(heating, [by_name[m] for m in used]),
        contact=contact != "off" and len(scene.bodies) > 1,
        mixture=any(scene.material(m).mixture is not None for m in used),
        art_stress=scene.numerics.artificial_stress > 0 and any(b.method == "sph" for b in scene.bodies),
        shift=scene.numerics.particle_shift > 0 and any(b.method == "sph" for b in scene.bodies),
        symmetry=tuple(b for b in scene.boundaries if b.type == "symmetry"),
        eff_inertia=scene.numerics.sph_inertia == "effective" and any(b.method == "sph" for b in scene.bodies),
        dim=3 if scene.scene.geometry == "3d" else 2,
        dissipation=bool(scene.output.dissipation),
    )
