"""Small scenes for the physics tests (SI units), built with warp_impact.Scene.

BLOCK / WALL: the TOML text of the block scene, kept for the tests that vary scene *text* (tests/test_fuzz.py)
and for tests/test_scene_builders.py, which checks that :func:`block` builds the scene this text gives.
"""

import warp_impact as wi

STEEL = dict(source="round numbers of a steel, for tests", density=7800.0, shear_modulus=80.0e9,
             eos={"type": "linear", "bulk_modulus": 160.0e9})
ELASTIC = {"type": "elastic"}


def rect(ox, oy, lx, ly):
    return {"type": "rectangle", "origin": [ox, oy], "size": [lx, ly]}


def block(geometry="plane_strain", precision="float64", lx=4e-3, ly=2e-3, ox=0.0, oy=0.0, spacing=0.25e-3,
          vx=0.0, end_time=1e-6, strength=ELASTIC, walls=(), name="block", method="sph", mesh="quad", shape=None,
          contact=None):
    """A steel block (body "block", material "steel") at rest or moving along x; walls: (px, py, nx, ny).
    shape: the body's shape instead of the rectangle, without a spacing (a mesh shape: its cells are the
    particles or cells); contact: [physics] contact (default "auto" with walls, else "off")."""
    s = wi.Scene(name, geometry=geometry, end_time=end_time, precision=precision, device="cpu", cfl=0.3)
    s.physics(strength=True, contact=contact or ("auto" if walls else "off"))
    s.output(dir="out/test")
    s.material("steel", **STEEL, strength=strength)
    where = {"shape": rect(ox, oy, lx, ly), "spacing": spacing} if shape is None else {"shape": shape}
    s.body("block", material="steel", method=method, mesh=mesh, velocity=[vx, 0.0], **where)
    for (px, py, nx, ny) in walls:
        s.boundary("rigid_wall", point=[px, py], normal=[nx, ny])
    return s


def block_scene(**kw):
    """The resolved scene of :func:`block`."""
    return block(**kw).resolved()


BLOCK = """
[scene]
name = "{name}"
geometry = "{geometry}"
end_time = {end_time}
precision = "{precision}"
device = "cpu"
cfl = 0.3

[physics]
strength = true
contact = "{contact}"

[output]
dir = "out/test"

[[material]]
name = "steel"
source = "round numbers of a steel, for tests"
density = 7800.0
shear_modulus = 80.0e9
eos = {{ type = "linear", bulk_modulus = 160.0e9 }}
strength = {strength}

[[body]]
name = "block"
material = "steel"
method = "{method}"
mesh = "{mesh}"
shape = {{ type = "rectangle", origin = [{ox}, {oy}], size = [{lx}, {ly}] }}
spacing = {spacing}
velocity = [{vx}, 0.0]
"""

WALL = """
[[boundary]]
type = "rigid_wall"
point = [{px}, {py}]
normal = [{nx}, {ny}]
"""
