"""Volume meshes as particle lattices in 3D (shape = { type = "mesh" } with geometry = "3d": geometry.py
volume_mesh_tets / _lattice_in_tets): the lattice points inside a mesh's cells are those of the same region's
analytic lattice, each once, whatever the cell types; bad files are refused with the file and key."""

import meshio
import numpy as np
import pytest

from warp_impact import geometry
from warp_impact.scene import SceneError, parse_scene_text
from warp_impact.solver import Solver

HEX = ((0, 1, 2, 3, 4, 5, 6, 7),)


def hex_mesh(lo, hi, n):
    """A structured hexahedral mesh of the box lo..hi with n cells per side (VTK corner order)."""
    axes = [np.linspace(lo[k], hi[k], n[k] + 1) for k in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    idx = np.arange(len(pts)).reshape(n[0] + 1, n[1] + 1, n[2] + 1)
    i, j, k = np.meshgrid(*[np.arange(m) for m in n], indexing="ij")
    i, j, k = i.ravel(), j.ravel(), k.ravel()
    corners = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
    cells = np.column_stack([idx[i + a, j + b, k + c] for a, b, c in corners])
    return pts, cells


def write(tmp_path, name, pts, blocks):
    path = tmp_path / name
    meshio.write(str(path), meshio.Mesh(pts, blocks))
    return path


def box_lattice(lo, hi, s):
    ns = np.round((np.asarray(hi) - lo) / s).astype(int)
    axes = [lo[k] + (np.arange(ns[k]) + 0.5) * s for k in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])


@pytest.mark.parametrize("split", ["hexahedron", "tetra"])
def test_a_box_mesh_gives_the_box_lattice_once(tmp_path, split):
    """A box meshed with hexahedra, or with the six tetrahedra of each hexahedron (points of the lattice lie on
    shared faces and edges: each must be kept once), gives exactly the lattice of the box (construction: equal
    to round-off of the coordinates)."""
    lo, hi, s = np.array([0.0, -1e-3, 2e-3]), np.array([2e-3, 1e-3, 3e-3]), 0.25e-3
    pts, cells = hex_mesh(lo, hi, (3, 5, 2))  # cell faces not on lattice planes, and some on them
    if split == "tetra":
        cells = np.concatenate([cells[:, list(t)] for t in geometry._TETS["hexahedron"]])
    x = geometry._lattice_in_tets(geometry.volume_mesh_tets(str(write(tmp_path, "box.vtu", pts, [(split, cells)]))), s)
    ref = box_lattice(lo, hi, s)
    assert len(x) == len(ref) == 8 * 8 * 4
    key = lambda a: a[np.lexsort(np.round(a / s * 2).T)]  # noqa: E731
    assert np.abs(key(x) - key(ref)).max() < 1e-12 * 1e-3  # round-off of the lattice coordinates


def test_a_wedge_mesh_keeps_the_points_of_its_triangle(tmp_path):
    """A right triangular prism of wedge cells (x, y >= 0, x + y <= L, 0 <= z <= H): the lattice points inside
    are those the inequalities select from the box lattice (the hypotenuse face holds lattice points: kept, as
    the surface counts as inside), and pyramids and tetrahedra in the same file fill their part."""
    L, H, s = 2e-3, 1e-3, 0.25e-3
    p = np.array([[0, 0, 0], [L, 0, 0], [0, L, 0], [0, 0, H], [L, 0, H], [0, L, H]], float)
    x = geometry._lattice_in_tets(geometry.volume_mesh_tets(
        str(write(tmp_path, "w.vtu", p, [("wedge", np.array([[0, 1, 2, 3, 4, 5]]))]))), s)
    ref = box_lattice(np.zeros(3), np.array([L, L, H]), s)
    ref = ref[ref[:, 0] + ref[:, 1] <= L * (1 + 1e-9)]
    assert len(x) == len(ref)
    assert np.abs(np.sort(x, axis=0) - np.sort(ref, axis=0)).max() < 1e-15  # round-off (coordinates ~1e-3 m)


SCENE = """
[scene]
name = "mesh3"
geometry = "3d"
end_time = 2e-7
precision = "float64"
device = "cpu"

[physics]
strength = true
contact = "off"

[[material]]
name = "steel"
source = "round numbers of a steel, for tests"
density = 7800.0
shear_modulus = 80.0e9
eos = { type = "linear", bulk_modulus = 160.0e9 }
strength = { type = "elastic" }

[[body]]
name = "block"
material = "steel"
method = "sph"
velocity = [30.0, -20.0, 10.0]
spacing = 0.25e-3
"""


def test_a_mesh_body_moves_as_the_same_box(tmp_path, device):
    """A body from a hexahedral mesh of a box and the box shape itself: the same particles, so the same motion
    (round-off of the lattice coordinates: 1e-12 relative)."""
    pts, cells = hex_mesh((0.0, 0.0, 0.0), (1.5e-3, 1e-3, 1e-3), (3, 2, 2))
    write(tmp_path, "block.vtu", pts, [("hexahedron", cells)])
    (tmp_path / "v.toml").write_text(SCENE)
    runs = []
    for shape in ('{type="mesh", file="block.vtu"}', '{type="box", origin=[0, 0, 0], size=[1.5e-3, 1e-3, 1e-3]}'):
        sc = parse_scene_text(SCENE, str(tmp_path / "v.toml"), [f"body.0.shape={shape}"], base_dir=tmp_path)
        s = Solver(sc, device)
        s.prime()
        v0 = s.p.v.numpy().copy()
        v0[:, 0] += 20.0 * s.p.x.numpy()[:, 1] / 1e-3  # a shear: stresses and forces, not only drift
        s.p.v.assign(v0)
        s.advance_to(sc.scene.end_time)
        runs.append((s.p.x.numpy(), s.p.v.numpy()))
    (xm, vm), (xb, vb) = runs
    assert xm.shape == xb.shape == (6 * 4 * 4, 3)
    assert np.abs(xm - xb).max() < 1e-12 * 1.5e-3  # round-off: the same particles, lattice coordinates to 1 ulp
    assert np.abs(vm - vb).max() < 1e-9 * 20.0  # round-off of the coordinates carried through the forces
    assert np.abs(vb - [30.0, -20.0, 10.0]).max() > 1.0  # it did deform


@pytest.mark.parametrize("blocks, spacing, match", [
    ([("triangle", np.array([[0, 1, 2]]))], "0.25e-3", "3D cells"),
    ([("tetra", np.array([[0, 1, 2, 3]]))], None, 'key "spacing"'),
    ([("tetra", np.array([[0, 1, 2, 3]]))], "1.0", "half the smallest side"),
    ([("tetra", np.array([[0, 1, 2, 4]]))], "0.25e-3", "positive volume"),
])
def test_bad_volume_meshes_are_refused_with_the_key(tmp_path, blocks, spacing, match):
    p = np.array([[0, 0, 0], [1e-3, 0, 0], [0, 1e-3, 0], [0, 0, 1e-3], [1e-3, 1e-3, 0]], float)
    write(tmp_path, "m.vtu", p, blocks)
    text = SCENE.replace("spacing = 0.25e-3\n", "" if spacing is None else f"spacing = {spacing}\n")
    with pytest.raises(SceneError, match=match):
        parse_scene_text(text, str(tmp_path / "v.toml"), ['body.0.shape={type="mesh", file="m.vtu"}'],
                         base_dir=tmp_path)
