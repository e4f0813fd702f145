"""The Wilkins bulk q on thin cells (docs/notes/2026-12-18-crater-lip.md).

The crater lip's surface cells of the 32-across coating scenes are stretched along the surface into slivers
(thickness w, length L ~ 50-90 w); with q's length sqrt(A) = sqrt(L w) their quadratic q was L / w times
stiffer than the stable step (set by w) allows, and the cell blew up within five steps. The q's length is the
cell's thickness (twice the smallest centroid-edge distance: Wilkins 1980, the zone's thickness in the
direction of compression), the same length as the stable step's.
"""

import math

import numpy as np
import pytest

from sph_scenes import block_scene
from warp_impact.kernels import clock as kc
from warp_impact.solver import Solver

RHO, K, MU = 7800.0, 160e9, 80e9
C_L = math.sqrt((K + 4 * MU / 3) / RHO)  # the block's longitudinal speed (its linear EOS and shear modulus)


def quad_block(tmp_path, hx, hy, nx, ny, end_time=1e-6):
    """A steel block of nx x ny quads of hx x hy (a gmsh file: the scene format's spacing keeps two cells
    across a body, a sliver needs one), the resolved scene."""
    meshio = pytest.importorskip("meshio")
    X, Y = np.meshgrid(np.arange(nx + 1) * hx, np.arange(ny + 1) * hy)
    pts = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    idx = lambda i, j: j * (nx + 1) + i  # noqa: E731
    quads = [[idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)] for j in range(ny) for i in range(nx)]
    path = tmp_path / f"block_{nx}x{ny}.msh"
    meshio.write(str(path), meshio.Mesh(pts, [("quad", np.array(quads))]), file_format="gmsh22")
    return block_scene(shape={"type": "mesh", "file": str(path)}, method="wilkins", end_time=end_time)


def compressed(scene, rate, device):
    """The block compressed along x at the uniform rate `rate` (1/s, < 0): v_x = rate x, the nodes drifted
    over dt = 1 ns and one cell update: (solver, the q of every cell)."""
    s = Solver(scene, device)
    x = s.mesh.x.numpy().copy()
    v = np.zeros_like(x)
    v[:, 0] = rate * x[:, 0]
    s.mesh.v.assign(v)
    x[:, 0] *= 1 + rate * 1e-9  # x^n after the drift; the cells keep V^(n-1)
    s.mesh.x.assign(x)
    c = s.clock.numpy()
    c[kc.DT_HALF] = 1e-9
    s.clock.assign(c)
    s.stage("wilkins_cells").launch()
    return s, s.mesh.visc.numpy()


@pytest.mark.parametrize("hx, hy, nx, ny", [(0.25e-3, 0.25e-3, 4, 4), (2e-6, 1e-4, 1, 10)])
def test_q_length_is_the_cell_thickness(tmp_path, hx, hy, nx, ny, device):
    """q = rho (Cq^2 l^2 theta^2 - Cl c l theta) with l the cell's thickness across the compression: the side
    of a square cell (as sqrt(A) was), the 2 um thickness of a 2 um x 100 um sliver (not sqrt(A) = 14 um)."""
    rate = -1e5
    s, q = compressed(quad_block(tmp_path, hx, hy, nx, ny), rate, device)
    nu = s.scene.numerics
    thick = hx * (1 + rate * 1e-9)  # across x, after the step's compression
    theta = math.log(1 + rate * 1e-9) / 1e-9  # the kernel's ln(V^n / V^(n-1)) / dt over the step
    rho = RHO / (1 + rate * 1e-9)
    c = math.sqrt((K + 4 * MU / 3) / RHO)  # the cell's sound speed at its (barely changed) density: below
    want = rho * (nu.mesh_viscosity_quadratic ** 2 * thick ** 2 * theta ** 2 - nu.mesh_viscosity_linear * c * thick
                  * theta)
    # 1e-4: c taken at rho0 here, at rho^n in the kernel (measured 1.8e-5 apart); sqrt(A) would be 7x off
    assert np.allclose(q, want, rtol=1e-4), (q[:3] / want - 1)


def test_compressed_sliver_stays_bounded(tmp_path, device):
    """A one-cell-thick steel sliver (2 um x 100 um cells, aspect 50) whose faces approach at 400 m/s: the
    thickness mode rings and the q damps it. Physics: no node can come out faster than the faces went in, and
    the energy (kinetic + internal, q's work included) is kept. With q's length
    sqrt(A) the quadratic q overshoots at the step of the thickness and the velocities grow a hundredfold per
    step (the crater lip's fault): measured, 3e5 m/s."""
    w, v0 = 2e-6, 200.0
    s = Solver(quad_block(tmp_path, w, 1e-4, 1, 10, end_time=40 * w / C_L), device)
    x = s.mesh.x.numpy()
    v = np.zeros_like(x)
    v[:, 0] = np.where(x[:, 0] < 0.5 * w, v0, -v0)
    s.mesh.v.assign(v)
    s.prime()
    e0 = s.body_totals()[0]
    s.advance_to(40 * w / C_L)
    e1 = s.body_totals()[0]
    vmax = np.abs(s.mesh.v.numpy()).max()
    assert vmax <= v0 * (1 + 1e-9), vmax  # physics: a damped, unforced mode
    energy = lambda t: t[kc.TOT_KE] + t[kc.TOT_IE]  # noqa: E731
    # regression bound: measured +5.3 % (this CPU), the leapfrog's error on a shock held by one cell over two
    # steps (q(n) against q's time-centred work; +0.2 % with the linear q alone); with q's length sqrt(A) the
    # energy grew 1.5e6-fold and the nodes reached 3e5 m/s in the same run
    assert abs(energy(e1) / energy(e0) - 1) < 0.1, (energy(e0), energy(e1))
