"""[output] dissipation (kernels/ledger.py, kernels/sph.py integrate's walls): the kinetic energy the kinematic
contact passes and the rigid walls remove, measured at each step's synchronous velocity, reported in
summary.json and counted in energy_error. It only measures: the run is the same bit for bit with it off."""

import copy

import numpy as np
import pytest

from warp_impact.runner import run_scene
from warp_impact.scene import SceneError, parse_scene_dict
from warp_impact.solver import Solver

# a copper disk (6 um, 1 um spacing) at 500 m/s on a copper block resting on a rigid wall, plane strain, SPH
DISK = {
    "scene": {"name": "ledger_disk", "geometry": "plane_strain", "end_time": 8e-9, "precision": "float64",
              "device": "cpu"},
    "physics": {"strength": True, "thermal": True},
    "output": {"history_every": 4e-9, "dissipation": True},
    "material": [{"library": "copper_ofhc"}],
    "body": [{"name": "block", "material": "copper_ofhc", "method": "sph",
              "shape": {"type": "rectangle", "origin": [-8e-6, -4e-6], "size": [16e-6, 4e-6]}, "spacing": 1e-6},
             {"name": "disk", "material": "copper_ofhc", "method": "sph", "velocity": [0.0, -500.0],
              "shape": {"type": "disk", "center": [0.0, 3.5e-6], "radius": 3e-6}, "spacing": 1e-6}],
    "boundary": [{"type": "rigid_wall", "point": [0.0, -4e-6], "normal": [0.0, 1.0]}],
}


def scene(*sets, data=DISK):
    return parse_scene_dict(copy.deepcopy(data), "<ledger test>", sets)


def test_ledger_closes_the_energy_balance(tmp_path):
    """The kinematic contact and the wall are inelastic: without the ledger energy_error is the loss they make;
    with it the balance closes to the O(dt) of the measurement (kernels/ledger.py: measured at the synchronous
    velocity). Measured on this scene (CPU, 140 steps): energy_error -0.1835 without the ledger, -0.0068 with it
    (contact 6.30e-3 J/m, walls 3.3e-5 J/m). Bounds: the ledger must explain at least 90 % of the loss (a
    regression bound around the measured 96 %); the loss terms are positive (an inelastic correction only removes
    kinetic energy); the summary's energy_error is the unaccounted one plus the ledger (round-off of the sums)."""
    on = run_scene(scene(), tmp_path / "on", progress=False)
    off = run_scene(scene("output.dissipation=false"), tmp_path / "off", progress=False)
    d = on["dissipation"]
    assert "dissipation" not in off and "dissipated_contact" not in off["bodies"]["disk"]
    assert d["contact"] > 0 and d["walls"] >= 0 and d["total"] == d["contact"] + d["walls"]
    e0 = 0.5 * on["bodies"]["disk"]["mass"] * 500.0 ** 2
    loss = -off["energy_error"]
    assert loss > 0.1  # measured 0.18: the contact layer is a large part of a disk of 6 across
    assert abs(on["energy_error"]) < 0.1 * loss, (on["energy_error"], loss, d["total"] / e0)
    # the same run: the ledger's sum is the loss that the unaccounted balance shows, to its own residual
    assert on["energy_error"] == pytest.approx(off["energy_error"] + d["total"] / e0, abs=1e-12)
    sums = sum(b["dissipated_contact"] for b in on["bodies"].values())
    assert sums == pytest.approx(d["contact"], rel=1e-12)


def test_ledger_changes_nothing_else():
    """Every state array but the ledgers' is the same bit for bit with the ledger on and off (tolerance: none;
    the ledger reads velocities and writes only its own arrays)."""
    out = []
    for flag in ("true", "false"):
        s = Solver(scene(f"output.dissipation={flag}", "scene.end_time=3e-9"), device="cpu")
        s.prime()
        s.advance_to(3e-9)
        out.append(s.export_state())
    on, off = out
    assert on["particles/contact_loss"].shape[0] > 0 and off["particles/contact_loss"].shape[0] == 0
    assert on["particles/wall_loss"].any()
    for k in off:
        if k not in ("particles/contact_loss", "particles/wall_loss", "totals"):
            assert on[k].tobytes() == off[k].tobytes(), k


@pytest.mark.parametrize("sets, words", [
    (['body.block.method="wilkins"'], "SPH bodies only"),
    (["boundary.0.friction=0.2"], "frictionless walls"),
    (['numerics.sph_inertia="effective"'], "sph_inertia"),
])
def test_refused(sets, words):
    with pytest.raises(SceneError) as e:
        scene(*sets)
    assert words in str(e.value) and "dissipation" in str(e.value)
