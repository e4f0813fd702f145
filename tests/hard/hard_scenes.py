"""Scene helpers for the hard cases: bodies from meshio-written gmsh files, the block scene of sph_scenes."""

from pathlib import Path

import numpy as np

import warp_impact as wi
from sph_scenes import ELASTIC, block

K_BULK, G_SHEAR, RHO = 160.0e9, 80.0e9, 7800.0  # sph_scenes' steel
C_L = float(np.sqrt((K_BULK + 4 * G_SHEAR / 3) / RHO))


def write_mesh(path, points, cells):
    """cells: list of node lists (triangles, quads or polygons) -> a gmsh / vtu file meshio reads."""
    import meshio

    pts = np.column_stack([np.asarray(points, dtype=np.float64), np.zeros(len(points))])
    by_size = {}
    for c in cells:
        by_size.setdefault(len(c), []).append(c)
    names = {3: "triangle", 4: "quad"}
    blocks = [(names.get(k, "polygon"), np.array(v)) for k, v in by_size.items()]
    meshio.write(str(path), meshio.Mesh(pts, blocks), file_format="gmsh22" if str(path).endswith(".msh") else None)
    return path


def mesh_builder(mesh_file, method="sph", precision="float64", end_time=1e-6, geometry="plane_strain",
                 strength=ELASTIC, walls=(), name="hard", vx=0.0):
    """sph_scenes.block with the body's shape a mesh file (its cells the particles or cells), contact off;
    walls: rigid walls (px, py, nx, ny)."""
    return block(geometry=geometry, precision=precision, end_time=end_time, strength=strength, walls=walls,
                 name=name, method=method, vx=vx, shape={"type": "mesh", "file": str(mesh_file)}, contact="off")


def mesh_scene(*args, **kw):
    """The resolved scene of :func:`mesh_builder`."""
    return mesh_builder(*args, **kw).resolved()


def squares(centres, side):
    """Separate square cells of the given side around the centres: (points, cells)."""
    pts, cells = [], []
    for cx, cy in centres:
        k = len(pts)
        h = side / 2
        pts += [(cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h), (cx - h, cy + h)]
        cells.append([k, k + 1, k + 2, k + 3])
    return pts, cells


def strip(n, side, y0=0.0):
    """A row of n square cells (a one-cell-thick strip): (points, cells)."""
    pts = [(i * side, y0) for i in range(n + 1)] + [(i * side, y0 + side) for i in range(n + 1)]
    return pts, [[i, i + 1, n + 2 + i, n + 1 + i] for i in range(n)]


def chevrons(nx, ny, a):
    """Non-convex hexagonal chevrons (a V-shaped dent at the bottom, a V-shaped tip at the top), 2a wide and
    a high, tiling a strip of nx x ny cells: (points, cells)."""
    idx = {}
    pts = []

    def node(p):
        if p not in idx:
            idx[p] = len(pts)
            pts.append((p[0] * a, p[1] * a / 2))
        return idx[p]

    cells = []
    for i in range(nx):
        for j in range(ny):
            x, y = 2 * i, 2 * j  # y in half units
            cells.append([node((x, y)), node((x + 1, y + 1)), node((x + 2, y)), node((x + 2, y + 2)),
                          node((x + 1, y + 3)), node((x, y + 2))])
    return pts, cells


def distorted_quads(nx, ny, h, amplitude, seed=3):
    """A quad grid whose interior nodes are moved at random by up to amplitude * h (each cell stays simple
    for amplitude < 0.5): (points, cells)."""
    rng = np.random.default_rng(seed)
    X, Y = np.meshgrid(np.arange(nx + 1) * h, np.arange(ny + 1) * h)
    pts = np.column_stack([X.ravel(), Y.ravel()])
    inner = (X.ravel() > 0) & (X.ravel() < nx * h) & (Y.ravel() > 0) & (Y.ravel() < ny * h)
    pts[inner] += rng.uniform(-amplitude, amplitude, size=(inner.sum(), 2)) * h
    idx = lambda i, j: j * (nx + 1) + i  # noqa: E731
    return pts, [[idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)] for j in range(ny) for i in range(nx)]


def ring_lattice(ri, ro, dx, centre=(0.0, 0.0)):
    """Lattice points (spacing dx, centred on the ring's centre) inside the annulus ri <= r < ro: the
    particle centres of an SPH ring (as PySPH's examples/solid_mech/rings.py builds them)."""
    n = int(np.ceil(ro / dx))
    g = (np.arange(-n, n) + 0.5) * dx
    X, Y = np.meshgrid(g, g)
    r2 = X.ravel() ** 2 + Y.ravel() ** 2
    keep = (r2 >= ri * ri) & (r2 < ro * ro)
    return np.column_stack([X.ravel()[keep] + centre[0], Y.ravel()[keep] + centre[1]])


def ring_mesh(ri, ro, nr, nt, centre=(0.0, 0.0)):
    """A conforming polar quad mesh of the annulus ri <= r <= ro, nr cells across and nt around:
    (points, cells), counter-clockwise cells."""
    r = np.linspace(ri, ro, nr + 1)
    a = np.arange(nt) * 2 * np.pi / nt
    pts = [(centre[0] + rr * np.cos(t), centre[1] + rr * np.sin(t)) for rr in r for t in a]
    idx = lambda i, j: i * nt + j % nt  # noqa: E731
    return pts, [[idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)] for i in range(nr) for j in range(nt)]


# Colliding rubber rings of Gray, Monaghan & Swift, "SPH elastic dynamics", Comput. Methods Appl. Mech.
# Engrg. 190 (2001) 6641-6662: inner radius 3 cm, outer 4 cm, each ring moving at 0.059 cm/us towards the
# other, plane strain. Their rubber-like elastic material, in their cm-g-us units, as we read it:
# density 1 g/cm^3, bulk sound speed 1 cm/us (K = rho c0^2 = 1 Mbar) and shear modulus 0.22 Mbar
# (G / K = 0.22); PySPH's rendering of the case (pysph/examples/solid_mech/rings.py) has the same ratios
# (E = 1e7, nu = 0.3975: G / K = 0.22, speed 0.059 c0). In SI: 1000 kg/m^3, K = 1e11 Pa, G = 2.2e10 Pa, 590 m/s.
RUBBER = dict(source="Gray, Monaghan & Swift, CMAME 190 (2001) 6641: rho 1 g/cm^3, c0 1 cm/us, G 0.22 Mbar "
                     "(tests/hard/hard_scenes.py)", density=1000.0, shear_modulus=2.2e10,
              eos={"type": "linear", "bulk_modulus": 1.0e11}, strength=ELASTIC)
RING_IN, RING_OUT, RING_SPEED = 0.03, 0.04, 590.0


RING_ART_STRESS = 0.3  # Gray, Monaghan & Swift's epsilon (their n = 4 is kernels/sph.py's)


def rings_builder(folder, method="sph", dx=2e-3, precision="float64", end_time=170e-6, gap=2e-3,
                  artificial_stress=None, contact=()):
    """Two rings 'left' and 'right', gap apart on the x axis, closing at 2 x 590 m/s: SPH particles on a
    dx lattice (as PySPH builds them) or a conforming polar quad mesh of cells about dx in size (mesh files
    written into folder). SPH rings take Gray et al.'s artificial stress (epsilon RING_ART_STRESS) unless
    artificial_stress says otherwise (0: none, the tensile instability's fragments); contact: [[contact]]
    tables (dicts, or one dict)."""
    if artificial_stress is None:
        artificial_stress = RING_ART_STRESS if method == "sph" else 0.0
    s = wi.Scene("rubber_rings", geometry="plane_strain", end_time=end_time, precision=precision, device="cpu")
    s.physics(strength=True)
    s.output(dir="out/rubber_rings")
    if artificial_stress:
        s.numerics(artificial_stress=artificial_stress)
    s.material("rubber", **RUBBER)
    cx = RING_OUT + gap / 2
    for name, c, vx in (("left", -cx, RING_SPEED), ("right", cx, -RING_SPEED)):
        path = Path(folder) / f"ring_{name}_{method}.msh"
        if method == "sph":
            write_mesh(path, *squares(ring_lattice(RING_IN, RING_OUT, dx, (c, 0.0)), dx))
        else:
            nt = int(round(np.pi * (RING_IN + RING_OUT) / dx))
            write_mesh(path, *ring_mesh(RING_IN, RING_OUT, max(2, round((RING_OUT - RING_IN) / dx)), nt, (c, 0.0)))
        s.body(name, material="rubber", method=method, shape={"type": "mesh", "file": str(path)}, velocity=[vx, 0.0])
    for c in [contact] if isinstance(contact, dict) else contact:
        s.contact(**c)
    return s


def rings_scene(*args, **kw):
    """The resolved scene of :func:`rings_builder`."""
    return rings_builder(*args, **kw).resolved()
