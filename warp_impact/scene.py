"""Scene files: TOML text -> a validated, typed, frozen :class:`Scene`.

The format is the contract in DESIGN.md ("Scene file (TOML)"). Every key is
checked against a small table-driven schema (key -> check, default); any
problem raises :class:`SceneError` with one line naming the file, the table,
the key and what was expected, e.g.::

    scene.toml: [[body]] "bar": key "spacing": expected a positive number (m), got -0.1

Documented defaults (echoed into summary.json through :func:`scene_to_dict`):

- ``[scene]``: ``device = "auto"``, ``cfl = 0.3``, ``time_stepping = "global"``.
  ``name``, ``geometry``, ``end_time`` and ``precision`` are required.
- ``[physics]``: ``strength = true``, ``thermal = false``, ``contact = "auto"``
  (``true``/``false`` mean ``"on"``/``"off"``).
- ``[output]``: ``dir = "out/<scene name>"``, ``every = 0`` (no frames),
  ``fields = ["velocity", "pressure", "plastic_strain"]``, ``format = "vtkhdf"``,
  ``history_every = 0`` which resolves to ``end_time / 200``, ``checkpoint_every = 0`` (s of simulated time
  between checkpoints, 0 = none; taken at the first history / frame stop at or after each multiple, and at
  the end; see warp_impact/checkpoint.py).
- ``[numerics]``: ``artificial_viscosity = {linear = 0.5, quadratic = 1.0}`` (SPH, pairwise),
  ``mesh_viscosity = {linear = 0.2, quadratic = 2.0}`` (Wilkins bulk q), ``hourglass = 0.1``, ``hourglass_stiffness = 0.05``,
  ``subzonal_pressure = 0.1`` (Wilkins),
  ``smoothing_length = 1.3`` (SPH h / spacing), ``singular_guard = 1e-2``,
  ``conduction_substeps = 8`` (most heat-conduction substeps per mechanical step; the step is kept
  below that many explicit conduction limits; 1 = no sub-cycling), ``artificial_stress = 0`` (SPH:
  the coefficient epsilon of the Monaghan / Gray-Monaghan-Swift artificial stress against the tensile
  instability, 0..1; 0 = off, no array and no work; Gray et al. 2001 used 0.3; kernels/sph.py),
  ``particle_shift = 0`` (SPH: the coefficient of the pairwise particle shift against particle pairing,
  0..4; 0 = off, no array and no launch; kernels/sph.py).
- ``[[body]]``: ``velocity = [0, 0]``, ``temperature = 293`` K, ``mesh = "quad"``
  (used by Wilkins bodies only). ``spacing`` may be left out for ``mesh`` shapes.
- ``[[material]]``: ``thermal`` absent is allowed unless ``physics.thermal``;
  ``library = "NAME"`` takes an entry of ``warp_impact/data/materials.toml`` as
  the defaults (nested tables of the same ``type`` are merged key by key, a
  different ``type`` replaces the library's table).
- ``[[material]]`` mixtures: ``mixture = {components = [names], volume_fractions = [..] | mass_fractions
  = [..], rule = "equilibrium" | "additive_hugoniot"}`` (all required but one kind of fractions); then only
  ``name`` and ``source`` may be given beside it. Components: 1-4 distinct names of non-mixture
  materials; fractions positive, one per component, summing to 1 within 1e-9 (not normalised).
  ``equilibrium`` needs the components' ``thermal`` (specific heats), ``additive_hugoniot`` their
  ``mie_gruneisen`` EOS. Density, moduli, EOS, strength and thermal are derived
  (warp_impact/mixture.py); a one-component mixture is a copy of its component.
- Sizes: a body of more than 1e9 particles or cells (area / spacing^2), or more than 1e6 frames or history
  rows (end_time / every), is refused as a mistake.
- thermal: ``conductivity = 0``, ``taylor_quinney = 0.9``; Johnson-Cook:
  ``T_ref = 293`` K, ``eps_rate_ref = 1`` 1/s; walls: ``friction = 0``, adiabatic.
- ``[[boundary]] type = "fixed"``: ``body``, ``region`` (rectangle / disk / polygon) and
  ``velocity`` and/or ``temperature``; the elements of the body inside the region (particles,
  cell centroids) are held at ``temperature`` (needs ``physics.thermal`` and a conductivity > 0;
  ``velocity`` is not applied yet and is refused by the solver). Free surfaces are adiabatic.
- ``[[contact]]``: ``friction = 0``, ``corner = "study"``, ``master = ""`` (the default rule),
  ``sph_mass = "carried"``, ``sph_surface = "smooth"``, ``normal = "kinematic"``, ``heat`` unset: ``"perfect"`` when ``physics.thermal`` and both bodies'
  materials conduct (``thermal.conductivity > 0``), else ``"none"``; an explicit ``"perfect"`` without
  that is refused.
- ``[[initial]]`` (optional, any number): ``body``, ``region`` (rectangle / disk / polygon),
  ``temperature`` (K), ``name = ""``: the body's elements inside the region (particles, cell
  centroids) start at that temperature instead of the body's; later entries win, a "fixed"
  boundary's temperature wins over both. Needs a temperature field (``physics.thermal`` or a
  temperature-dependent strength; refused by the solver otherwise).

Resolved on load: wall / symmetry normals are normalised, polygon vertices are
put in counter-clockwise order, mesh file paths are made relative to the scene
file's folder (the current directory for the default scene); ``output.dir``
stays as given (the CLI resolves it).

Overrides (``--set key.path=value``): the value is read as a TOML value
(``-402``, ``[-402,0]``, ``"float32"``, ``true``, ``{type="elastic"}``), else
taken as a bare string. The path starts with a table (``scene``, ``physics``,
``output``, ``numerics``) or an array of tables (``body``, ``material``,
``boundary``, ``initial``) followed by the entry's ``name`` (or its index, 0-based), then
keys, nested tables included: ``material.steel_taylor.strength.yield_stress=1e9``.
A table value may replace a whole table or entry (``boundary.0={type="symmetry", ...}``).
An override may add a key the file lacks; everything is validated after the overrides.

Sweep files (``warp-impact sweep``, warp_impact/sweep.py) vary a base scene with these same
override paths: ``[grid]`` and ``[zip]`` lists of values, ``[set]`` fixed values (docs/sweeps.md).
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import importlib.resources
import math
import re
import sys
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

from . import mixture as _mx

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "SceneError", "Scene", "SceneSettings", "Physics", "Output", "Numerics", "EOS", "Strength",
    "ThermalProps", "Mixture", "Material", "Shape", "Body", "Boundary", "Contact", "InitialTemperature",
    "load_scene", "parse_scene_text",
    "parse_scene_dict", "scene_to_dict", "material_library", "DEFAULT_SCENE_TOML", "DEFAULT_SOURCE",
    "OUTPUT_FIELDS",
]


class SceneError(Exception):
    """A scene that cannot run. The message is one line: file, table, key, what was expected."""

    def __init__(self, message: str):
        super().__init__(_one_line(str(message)))


def _one_line(s: str) -> str:
    """Escape control characters and line breaks (from odd keys or values) so a message stays one line."""
    return re.sub(r"[\x00-\x1f\x7f\x85\u2028\u2029]",
                  lambda m: f"\\x{ord(m.group()):02x}" if ord(m.group()) < 256 else f"\\u{ord(m.group()):04x}", s)


# --------------------------------------------------------------------------- the typed scene

@dataclass(frozen=True)
class SceneSettings:
    name: str
    geometry: str          # "plane_strain" | "axisymmetric" (x = axial, y = radius)
    end_time: float        # s
    precision: str         # "float32" | "float64"
    device: str            # "auto" | "cpu" | "cuda" | "cuda:N"
    cfl: float = 0.3       # 0 < cfl <= 1
    time_stepping: str = "global"   # "global" | "local" (local: Wilkins bodies only)


@dataclass(frozen=True)
class Physics:
    strength: bool = True
    thermal: bool = False
    contact: str = "auto"  # "auto" | "on" | "off"


OUTPUT_FIELDS = ("velocity", "pressure", "plastic_strain", "temperature", "density", "stress",
                 "effective_mass", "internal_energy", "body", "material", "neighbours")


@dataclass(frozen=True)
class Output:
    dir: str
    every: float = 0.0                 # s between frames, 0 = no frames
    fields: tuple[str, ...] = ("velocity", "pressure", "plastic_strain")
    format: str = "vtkhdf"             # "vtkhdf" | "pvd"
    history_every: float = 0.0         # s between history.csv rows (0 in the file -> end_time / 200)
    checkpoint_every: float = 0.0      # s between checkpoint.h5 writes (0 = none)


@dataclass(frozen=True)
class Numerics:
    artificial_viscosity_linear: float = 0.5
    artificial_viscosity_quadratic: float = 1.0
    smoothing_length: float = 1.3      # SPH h / spacing, 1..3
    singular_guard: float = 1e-2       # SPH moment matrix: eigenvalue floor / lambda_max, (0, 1)
    mesh_viscosity_linear: float = 0.2     # Wilkins bulk q: rho (Cq^2 A div^2 - Cl c sqrt(A) div)
    mesh_viscosity_quadratic: float = 2.0
    hourglass: float = 0.1             # Wilkins anti-hourglass coefficient (0: off)
    hourglass_stiffness: float = 0.05  # Wilkins hourglass stiffness, a fraction of G (0: off)
    subzonal_pressure: float = 0.1     # Wilkins sub-zonal pressure coefficient (Caramana & Shashkov 1998; 0: off)
    conduction_substeps: float = 8.0   # most heat-conduction substeps per mechanical step (1: no sub-cycling)
    artificial_stress: float = 0.0     # SPH artificial stress epsilon (Gray, Monaghan & Swift 2001), 0..1 (0: off)
    particle_shift: float = 0.0        # SPH particle shift coefficient (after Xu, Stansby & Laurence 2009), 0..4 (0: off)


@dataclass(frozen=True)
class EOS:
    type: str                          # "mie_gruneisen" | "linear"
    c0: float = 0.0                    # m/s
    s: float = 0.0
    gamma0: float = 0.0
    bulk_modulus: float = 0.0          # Pa


@dataclass(frozen=True)
class Strength:
    type: str    # "elastic" | "perfectly_plastic" | "linear_hardening" | "johnson_cook" | "tabulated_temperature"
    yield_stress: float = 0.0          # Pa
    hardening_modulus: float = 0.0     # Pa
    A: float = 0.0                     # Pa
    B: float = 0.0                     # Pa
    n: float = 0.0
    C: float = 0.0
    m: float = 0.0
    T_ref: float = 293.0               # K
    T_melt: float = 0.0                # K
    eps_rate_ref: float = 1.0          # 1/s
    T: tuple[float, ...] = ()          # K, strictly increasing (tabulated_temperature)
    yield_table: tuple[float, ...] = ()  # Pa at T (the TOML key "yield_stress" of a tabulated strength)


@dataclass(frozen=True)
class ThermalProps:
    specific_heat: float               # J/(kg K)
    conductivity: float = 0.0          # W/(m K)
    taylor_quinney: float = 0.9        # fraction of plastic work to heat, 0..1


@dataclass(frozen=True)
class Mixture:
    """A fully dense mixture of other materials (warp_impact/mixture.py: the mixing rules)."""
    components: tuple[str, ...]        # names of [[material]] entries that are not mixtures
    rule: str                          # "equilibrium" | "additive_hugoniot"
    volume_fractions: tuple[float, ...]  # at the reference state (resolved from mass fractions if given so)
    mass_fractions: tuple[float, ...]
    given: str = "volume"              # which fractions the scene gave: "volume" | "mass"


@dataclass(frozen=True)
class Material:
    name: str
    density: float                     # kg/m^3
    shear_modulus: float               # Pa
    eos: EOS
    strength: Strength
    thermal: ThermalProps | None
    source: str = ""                   # free-text citation
    library: str = ""                  # library entry it was built on, "" if none
    mixture: Mixture | None = None     # a mixture: density, moduli, eos, strength, thermal derived from it


@dataclass(frozen=True)
class Shape:
    type: str                          # "rectangle" | "disk" | "polygon" | "mesh"
    origin: tuple[float, float] = (0.0, 0.0)
    size: tuple[float, float] = (0.0, 0.0)
    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 0.0
    vertices: tuple[tuple[float, float], ...] = ()   # counter-clockwise
    file: str = ""                     # mesh file, resolved against the scene file's folder


@dataclass(frozen=True)
class Body:
    name: str
    material: str
    method: str                        # "sph" | "wilkins"
    shape: Shape
    spacing: float                     # m; 0.0 for a mesh shape given without spacing
    velocity: tuple[float, float] = (0.0, 0.0)
    temperature: float = 293.0         # K
    mesh: str = "quad"                 # Wilkins: "quad" | "triangle" | "polygon"


@dataclass(frozen=True)
class Boundary:
    type: str                          # "rigid_wall" | "fixed" | "symmetry"
    point: tuple[float, float] = (0.0, 0.0)
    normal: tuple[float, float] = (1.0, 0.0)   # unit
    friction: float = 0.0
    temperature: float | None = None
    body: str = ""
    region: Shape | None = None
    velocity: tuple[float, float] | None = None
    name: str = ""


@dataclass(frozen=True)
class InitialTemperature:
    body: str
    region: Shape                      # rectangle | disk | polygon
    temperature: float                 # K, the initial temperature of the body's elements inside the region
    name: str = ""


@dataclass(frozen=True)
class Contact:
    bodies: tuple[str, str]            # the pair (two body names)
    friction: float = 0.0              # Coulomb coefficient
    corner: str = "study"              # "study" (corrected corners) | "johnson" (the original treatment)
    master: str = ""                   # "" = the default rule (see warp_impact/contact.py); else one of bodies
    sph_mass: str = "carried"          # inertia of SPH points in contact: "carried" (rho V) | "effective" (eq. 1.30)
    sph_surface: str = "smooth"        # an SPH master's surface: "smooth" (tangent planes) | "disks" (union of disks)
    heat: str = ""                     # "perfect" | "none" (adiabatic) | "" = perfect when both conduct (heat_on)
    name: str = ""
    normal: str = "kinematic"          # normal response: "kinematic" (Johnson's correction) | "penalty" (SPH-SPH only)


@dataclass(frozen=True)
class Scene:
    source: str                        # scene file path, or "<default scene>"
    scene: SceneSettings
    physics: Physics
    output: Output
    numerics: Numerics
    materials: tuple[Material, ...]
    bodies: tuple[Body, ...]
    boundaries: tuple[Boundary, ...]
    contacts: tuple[Contact, ...] = ()
    initial: tuple[InitialTemperature, ...] = ()

    def material(self, name: str) -> Material:
        for m in self.materials:
            if m.name == name:
                return m
        raise KeyError(f"no material {name!r}; known: {', '.join(m.name for m in self.materials)}")

    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(f"no body {name!r}; known: {', '.join(b.name for b in self.bodies)}")


# --------------------------------------------------------------------------- checks

_REQ = object()  # "required" default / "no value shown"


def _show(v: Any) -> str:
    """A value the way the user wrote it (TOML-ish), cut short."""
    if isinstance(v, bool):
        s = "true" if v else "false"
    elif isinstance(v, str):
        s = '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    elif isinstance(v, (list, tuple)):
        s = "[" + ", ".join(_show(x) for x in v[:8]) + (", ..." if len(v) > 8 else "") + "]"
    elif isinstance(v, Mapping):
        s = "{" + ", ".join(f"{k} = {_show(x)}" for k, x in list(v.items())[:6]) + "}"
    elif v is None:
        s = "nothing"
    else:
        s = repr(v)
    s = " ".join(s.split())  # one line
    return s if len(s) <= 80 else s[:77] + "..."


class _Bad(Exception):
    """A value failed its check; becomes a SceneError once the table is known."""

    def __init__(self, expected: str, got: Any = _REQ, kind: str = "value", path: Sequence = ()):
        super().__init__(expected)
        self.expected, self.got, self.kind, self.path = expected, got, kind, tuple(path)

    def under(self, key: Any) -> "_Bad":
        self.path = (key, *self.path)
        return self

    def line(self) -> str:
        key = ".".join(str(p) for p in self.path)
        if self.kind == "missing":
            return f'missing key "{key}": expected {self.expected}'
        if self.kind == "unknown":
            return f'unknown key "{key}"{self.expected}'
        head = f'key "{key}": ' if key else ""
        if self.kind == "text":
            return head + self.expected
        got = "" if self.got is _REQ else f", got {_show(self.got)}"
        return f"{head}expected {self.expected}{got}"


class _Check:
    """A value check: ``check(v)`` returns the converted value or raises _Bad; ``desc`` says what it wants."""

    def __init__(self, desc: str, fn: Callable[[Any], Any]):
        self.desc, self.fn = desc, fn

    def __call__(self, v: Any) -> Any:
        return self.fn(v)


@dataclass(frozen=True)
class _F:
    """Schema entry: how to check a key, its default (_REQ = required) and the attribute it fills."""
    check: _Check
    default: Any = _REQ
    attr: str | None = None


def _float(v: Any) -> float | None:
    """A finite float from an int/float (never a bool), else None."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    try:
        f = float(v)
    except OverflowError:
        return None
    return f if math.isfinite(f) else None


def _u(unit: str) -> str:
    return f" ({unit})" if unit else ""


def _number(desc: str, ok: Callable[[float], bool] = lambda v: True) -> _Check:
    def fn(v):
        f = _float(v)
        if f is None or not ok(f):
            raise _Bad(desc, v)
        return f
    return _Check(desc, fn)


def _pos(unit: str = "") -> _Check:
    return _number("a positive number" + _u(unit), lambda v: v > 0)


def _nonneg(unit: str = "") -> _Check:
    return _number("a non-negative number" + _u(unit), lambda v: v >= 0)


def _vec2(desc: str = "a point [x, y] (m)", ok: Callable[[float, float], bool] = lambda x, y: True) -> _Check:
    def fn(v):
        if isinstance(v, (list, tuple)) and len(v) == 2:
            x, y = _float(v[0]), _float(v[1])
            if x is not None and y is not None and ok(x, y):
                return (x, y)
        raise _Bad(desc, v)
    return _Check(desc, fn)


def _enum(*choices: str) -> _Check:
    desc = "one of " + ", ".join(f'"{c}"' for c in choices)

    def fn(v):
        if isinstance(v, str) and v in choices:
            return v
        raise _Bad(desc, v)
    return _Check(desc, fn)


def _text(desc: str = "a non-empty string", empty_ok: bool = False) -> _Check:
    def fn(v):
        if isinstance(v, str) and (empty_ok or v.strip()):
            return v
        raise _Bad(desc, v)
    return _Check(desc, fn)


def _boolean() -> _Check:
    def fn(v):
        if isinstance(v, bool):
            return v
        raise _Bad("true or false", v)
    return _Check("true or false", fn)


def _num_list(desc: str, ok: Callable[[float], bool], min_len: int, increasing: bool = False) -> _Check:
    def fn(v):
        if isinstance(v, (list, tuple)) and len(v) >= min_len:
            xs = tuple(_float(x) for x in v)
            if all(x is not None and ok(x) for x in xs) and \
                    (not increasing or all(a < b for a, b in zip(xs, xs[1:]))):
                return xs
        raise _Bad(desc, v)
    return _Check(desc, fn)


def _allowed(key: Any, names: Sequence[str]) -> str:
    close = difflib.get_close_matches(str(key), list(names), n=1)
    hint = f' (did you mean "{close[0]}"?)' if close else ""
    return f"{hint}; allowed keys: {', '.join(names) if names else '(none)'}"


def _fields(raw: Any, schema: Mapping[str, _F], what: str = "a table") -> dict[str, Any]:
    """Check a table against its schema: no unknown keys, required keys present, each value checked."""
    if not isinstance(raw, Mapping):
        raise _Bad(what, raw)
    for key in raw:
        if key not in schema:
            raise _Bad(_allowed(key, list(schema)), kind="unknown", path=(key,))
    out = {}
    for key, f in schema.items():
        if key not in raw:
            if f.default is _REQ:
                raise _Bad(f.check.desc, kind="missing", path=(key,))
            out[f.attr or key] = f.default
            continue
        try:
            out[f.attr or key] = f.check(raw[key])
        except _Bad as e:
            raise e.under(key) from None
    return out


def _table(schema: Mapping[str, _F], build: Callable[[dict], Any]) -> _Check:
    """A nested (inline) table with a fixed schema."""
    desc = "a table {" + ", ".join(f"{k} = .." for k in schema) + "}"
    return _Check(desc, lambda v: build(_fields(v, schema, desc)))


def _variant(variants: Mapping[str, tuple[Mapping[str, _F], Callable[[dict], Any]]],
             common: Mapping[str, _F] | None = None) -> _Check:
    """A table whose `type` picks the schema: {type: (schema, build(values) -> object)}."""
    type_check = _enum(*variants)
    desc = f"a table {{type = .., ...}} with type {type_check.desc}"

    def fn(v):
        if not isinstance(v, Mapping):
            raise _Bad(desc, v)
        if "type" not in v:
            raise _Bad(type_check.desc, kind="missing", path=("type",))
        try:
            schema, build = variants[type_check(v["type"])]
        except _Bad as e:
            raise e.under("type") from None
        return build(_fields(v, {"type": _F(type_check), **(common or {}), **schema}))
    return _Check(desc, fn)


# --------------------------------------------------------------------------- geometry helpers

def _orient(a, b, c) -> int:
    d = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    return (d > 0) - (d < 0)


def _on_segment(a, b, c) -> bool:
    return min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])


def _segments_meet(p, q, r, s) -> bool:
    d1, d2, d3, d4 = _orient(r, s, p), _orient(r, s, q), _orient(p, q, r), _orient(p, q, s)
    if d1 * d2 < 0 and d3 * d4 < 0:
        return True
    return ((d1 == 0 and _on_segment(r, s, p)) or (d2 == 0 and _on_segment(r, s, q))
            or (d3 == 0 and _on_segment(p, q, r)) or (d4 == 0 and _on_segment(p, q, s)))


def _is_simple(pts: Sequence[tuple[float, float]]) -> bool:
    n = len(pts)
    area2 = sum(pts[i][0] * pts[(i + 1) % n][1] - pts[(i + 1) % n][0] * pts[i][1] for i in range(n))
    if area2 == 0.0:
        return False
    for i in range(n):
        a, b, c = pts[i], pts[(i + 1) % n], pts[(i + 2) % n]
        if a == b:
            return False
        # adjacent edges folding back onto each other
        if _orient(a, b, c) == 0 and (b[0] - a[0]) * (c[0] - b[0]) + (b[1] - a[1]) * (c[1] - b[1]) < 0:
            return False
        for j in range(i + 2, n):
            if (j + 1) % n == i:
                continue  # adjacent through the closing edge
            if _segments_meet(a, b, pts[j], pts[(j + 1) % n]):
                return False
    return True


def _vertices_check() -> _Check:
    desc = "a list of at least 3 points [[x, y], ...] (m) forming a simple polygon (edges neither cross nor touch)"
    pair = _vec2()

    def fn(v):
        if not isinstance(v, (list, tuple)) or len(v) < 3:
            raise _Bad(desc, v)
        try:
            pts = [pair(p) for p in v]
        except _Bad:
            raise _Bad(desc, v) from None
        if not _is_simple(pts):
            raise _Bad(desc, v)
        area2 = sum(pts[i][0] * pts[(i + 1) % len(pts)][1] - pts[(i + 1) % len(pts)][0] * pts[i][1]
                    for i in range(len(pts)))
        return tuple(pts if area2 > 0 else pts[::-1])  # counter-clockwise
    return _Check(desc, fn)


def _unit_normal() -> _Check:
    desc = "a nonzero direction [nx, ny]"
    vec = _vec2(desc, lambda x, y: math.isfinite(math.hypot(x, y)) and math.hypot(x, y) > 0)

    def fn(v):
        x, y = vec(v)
        r = math.hypot(x, y)
        return (x / r, y / r)
    return _Check(desc, fn)


# --------------------------------------------------------------------------- schema

def _build_jc(d: dict) -> Strength:
    if d["T_melt"] <= d["T_ref"]:
        raise _Bad(f"a temperature above T_ref = {d['T_ref']:g} K", d["T_melt"], path=("T_melt",))
    return Strength(**d)


def _build_tabulated(d: dict) -> Strength:
    if len(d["yield_table"]) != len(d["T"]):
        raise _Bad(f"a list of {len(d['T'])} yield stresses, one for each entry of T",
                   list(d["yield_table"]), path=("yield_stress",))
    return Strength(**d)


_EOS = _variant({
    "mie_gruneisen": ({"c0": _F(_pos("m/s")), "s": _F(_pos()), "gamma0": _F(_nonneg())}, lambda d: EOS(**d)),
    "linear": ({"bulk_modulus": _F(_pos("Pa"))}, lambda d: EOS(**d)),
})

_STRENGTH = _variant({
    "elastic": ({}, lambda d: Strength(**d)),
    "perfectly_plastic": ({"yield_stress": _F(_nonneg("Pa"))}, lambda d: Strength(**d)),
    "linear_hardening": ({"yield_stress": _F(_nonneg("Pa")), "hardening_modulus": _F(_nonneg("Pa"))},
                         lambda d: Strength(**d)),
    "johnson_cook": ({
        "A": _F(_pos("Pa")), "B": _F(_nonneg("Pa")), "n": _F(_nonneg()), "C": _F(_nonneg()),
        "m": _F(_pos()), "T_ref": _F(_pos("K"), 293.0), "T_melt": _F(_pos("K")),
        "eps_rate_ref": _F(_pos("1/s"), 1.0)}, _build_jc),
    "tabulated_temperature": ({
        "T": _F(_num_list("a strictly increasing list of at least 2 positive temperatures (K)",
                          lambda x: x > 0, 2, increasing=True)),
        "yield_stress": _F(_num_list("a list of non-negative yield stresses (Pa), one for each entry of T",
                                     lambda x: x >= 0, 2), attr="yield_table")}, _build_tabulated),
})

_THERMAL = _table({
    "specific_heat": _F(_pos("J/(kg K)")),
    "conductivity": _F(_nonneg("W/(m K)"), 0.0),
    "taylor_quinney": _F(_number("a number in [0, 1]", lambda v: 0 <= v <= 1), 0.9),
}, lambda d: ThermalProps(**d))

_MATERIAL = {
    "name": _F(_text()),
    "library": _F(_text(), ""),
    "source": _F(_text("a string", empty_ok=True), ""),
    "density": _F(_pos("kg/m^3")),
    "shear_modulus": _F(_nonneg("Pa")),
    "eos": _F(_EOS),
    "strength": _F(_STRENGTH),
    "thermal": _F(_THERMAL, None),
}

def _names_check() -> _Check:
    desc = f"a list of 1 to {_mx.MAX_COMPONENTS} distinct [[material]] names"

    def fn(v):
        if isinstance(v, (list, tuple)) and 1 <= len(v) <= _mx.MAX_COMPONENTS and \
                all(isinstance(x, str) and x.strip() for x in v) and len(set(v)) == len(v):
            return tuple(v)
        raise _Bad(desc, v)
    return _Check(desc, fn)


def _build_mixture(d: dict) -> dict:
    given = [k for k in ("volume_fractions", "mass_fractions") if d[k] is not None]
    if not given:
        raise _Bad("a list of fractions (or mass_fractions = [..])", kind="missing", path=("volume_fractions",))
    if len(given) > 1:
        raise _Bad("either volume_fractions or mass_fractions, not both", kind="text", path=("mass_fractions",))
    key = given[0]
    f = d[key]
    n = len(d["components"])
    if len(f) != n:
        raise _Bad(f"{n} fractions, one for each component", list(f), path=(key,))
    if abs(math.fsum(f) - 1.0) > _mx.FRACTION_TOLERANCE:
        raise _Bad(f"fractions summing to 1 (within {_mx.FRACTION_TOLERANCE:g}; sum = {math.fsum(f):.12g})",
                   list(f), path=(key,))
    return {"components": d["components"], "rule": d["rule"], "fractions": f, "given": key.split("_")[0]}


_MIXTURE = _table({
    "components": _F(_names_check()),
    "volume_fractions": _F(_num_list("a list of positive fractions", lambda x: x > 0, 1), None),
    "mass_fractions": _F(_num_list("a list of positive fractions", lambda x: x > 0, 1), None),
    "rule": _F(_enum(*_mx.RULES)),
}, _build_mixture)

_MIX_MATERIAL = {
    "name": _F(_text()),
    "source": _F(_text("a string", empty_ok=True), ""),
    "mixture": _F(_MIXTURE),
}


def _resolve_mixture(m: Material, materials: Mapping[str, Material], physics: Physics) -> Material:
    """The mixture's constants from its components (warp_impact/mixture.py)."""
    d = m.mixture
    comps = []
    for c in d["components"]:
        if c not in materials or materials[c].mixture is not None:
            known = ", ".join(k for k, v in materials.items() if v.mixture is None) or "(none defined)"
            raise _Bad(f"names of [[material]] entries that are not mixtures: {known}", c,
                       path=("mixture", "components"))
        comps.append(materials[c])
    rho = [c.density for c in comps]
    a, y, rho0 = _mx.fractions(rho, d["fractions"], d["given"])
    mix = Mixture(components=d["components"], rule=d["rule"], volume_fractions=tuple(a), mass_fractions=tuple(y),
                  given=d["given"])
    for c in comps:
        if d["rule"] == "additive_hugoniot" and c.eos.type != "mie_gruneisen":
            raise _Bad(f'components with a mie_gruneisen eos for rule "additive_hugoniot" ("{c.name}" has '
                       f'"{c.eos.type}")', kind="text", path=("mixture", "rule"))
        if c.thermal is None and (physics.thermal or (d["rule"] == "equilibrium" and len(comps) > 1)):
            why = ("[physics] thermal = true" if physics.thermal else
                   'rule "equilibrium" splits the energy by the specific heats')
            raise _Bad(f'component "{c.name}" to have a thermal table ({why})', kind="text",
                       path=("mixture", "components"))
    if len(comps) == 1:  # exactly the component
        return dataclasses.replace(comps[0], name=m.name, source=m.source or comps[0].source, mixture=mix)
    k = [c.density * c.eos.c0 * c.eos.c0 if c.eos.type == "mie_gruneisen" else c.eos.bulk_modulus for c in comps]
    gamma = _mx.grueneisen(y, rho, [c.eos.gamma0 for c in comps]) if d["rule"] == "additive_hugoniot" else 0.0
    thermal = None
    if all(c.thermal is not None for c in comps):
        th = [c.thermal for c in comps]
        thermal = ThermalProps(specific_heat=math.fsum(yk * t.specific_heat for yk, t in zip(y, th)),
                               conductivity=_mx.hashin_shtrikman_mean(a, [t.conductivity for t in th]),
                               taylor_quinney=math.fsum(ak * t.taylor_quinney for ak, t in zip(a, th)))
    return Material(name=m.name, density=rho0, shear_modulus=_mx.hill(a, [c.shear_modulus for c in comps]),
                    eos=EOS(type="mixture", bulk_modulus=_mx.reuss(a, k), gamma0=gamma),
                    strength=Strength(type="mixture"), thermal=thermal, source=m.source, mixture=mix)


_SIZE = _vec2("a size [dx, dy] of two positive numbers (m)", lambda x, y: x > 0 and y > 0)
_REGION_KINDS = {
    "rectangle": ({"origin": _F(_vec2()), "size": _F(_SIZE)}, lambda d: Shape(**d)),
    "disk": ({"center": _F(_vec2()), "radius": _F(_pos("m"))}, lambda d: Shape(**d)),
    "polygon": ({"vertices": _F(_vertices_check())}, lambda d: Shape(**d)),
}
_REGION = _variant(_REGION_KINDS)
_SHAPE = _variant({**_REGION_KINDS, "mesh": ({"file": _F(_text("a mesh file path (string)"))}, lambda d: Shape(**d))})

_VELOCITY = _vec2("a velocity [vx, vy] (m/s)")
_BODY = {
    "name": _F(_text()),
    "material": _F(_text("the name of a [[material]]")),
    "method": _F(_enum("sph", "wilkins")),
    "shape": _F(_SHAPE),
    "spacing": _F(_pos("m"), None),  # required unless the shape is a mesh (checked below)
    "velocity": _F(_VELOCITY, (0.0, 0.0)),
    "temperature": _F(_pos("K"), 293.0),
    "mesh": _F(_enum("quad", "triangle", "polygon"), "quad"),
}


def _build_fixed(d: dict) -> Boundary:
    if d["velocity"] is None and d["temperature"] is None:
        raise _Bad("velocity = [vx, vy] (m/s) and/or temperature = T (K) on a \"fixed\" boundary",
                   kind="missing", path=("velocity",))
    return Boundary(**d)


_BOUNDARY = _variant({
    "rigid_wall": ({"point": _F(_vec2()), "normal": _F(_unit_normal()),
                    "friction": _F(_nonneg(), 0.0), "temperature": _F(_pos("K"), None)},
                   lambda d: Boundary(**d)),
    "fixed": ({"body": _F(_text("the name of a [[body]]")), "region": _F(_REGION),
               "velocity": _F(_VELOCITY, None), "temperature": _F(_pos("K"), None)}, _build_fixed),
    "symmetry": ({"point": _F(_vec2()), "normal": _F(_unit_normal())}, lambda d: Boundary(**d)),
}, common={"name": _F(_text(), "")})

_INITIAL = {"name": _F(_text(), ""), "body": _F(_text("the name of a [[body]]")), "region": _F(_REGION),
            "temperature": _F(_pos("K"))}


def _pair_check() -> _Check:
    desc = "two different body names [\"a\", \"b\"]"

    def fn(v):
        if isinstance(v, list) and len(v) == 2 and all(isinstance(x, str) and x for x in v) and v[0] != v[1]:
            return tuple(v)
        raise _Bad(desc, v)
    return _Check(desc, fn)


_CONTACT = {
    "bodies": _F(_pair_check()),
    "friction": _F(_nonneg(), 0.0),
    "corner": _F(_enum("study", "johnson"), "study"),
    "master": _F(_text("the name of one of the pair's bodies", empty_ok=True), ""),
    "sph_mass": _F(_enum("carried", "effective"), "carried"),
    "sph_surface": _F(_enum("smooth", "disks"), "smooth"),
    "heat": _F(_enum("perfect", "none"), ""),
    "name": _F(_text(), ""),
    "normal": _F(_enum("kinematic", "penalty"), "kinematic"),
}
# keys of a [[contact]] that the kinematic correction reads and a penalty pair has no use for (refused with it)
_PENALTY_REFUSES = ("master", "corner", "sph_mass", "sph_surface")


def _device_check() -> _Check:
    desc = 'one of "auto", "cpu", "cuda", "cuda:N"'

    def fn(v):
        if isinstance(v, str) and re.fullmatch(r"auto|cpu|cuda(:\d+)?", v):
            return v
        raise _Bad(desc, v)
    return _Check(desc, fn)


def _contact_check() -> _Check:
    desc = 'one of "auto", "on", "off" (or true / false)'

    def fn(v):
        if isinstance(v, bool):
            return "on" if v else "off"
        if v in ("auto", "on", "off"):
            return v
        raise _Bad(desc, v)
    return _Check(desc, fn)


def _fields_check() -> _Check:
    desc = "a list of distinct field names from " + ", ".join(f'"{f}"' for f in OUTPUT_FIELDS)

    def fn(v):
        if isinstance(v, (list, tuple)) and all(isinstance(x, str) and x in OUTPUT_FIELDS for x in v) \
                and len(set(v)) == len(v):
            return tuple(v)
        raise _Bad(desc, v)
    return _Check(desc, fn)


_SETTINGS = {
    "name": _F(_text()),
    "geometry": _F(_enum("plane_strain", "axisymmetric")),
    "end_time": _F(_pos("s")),
    "precision": _F(_enum("float32", "float64")),
    "device": _F(_device_check(), "auto"),
    "cfl": _F(_number("a number in (0, 1]", lambda v: 0 < v <= 1), 0.3),
    "time_stepping": _F(_enum("global", "local"), "global"),
}
_PHYSICS = {
    "strength": _F(_boolean(), True),
    "thermal": _F(_boolean(), False),
    "contact": _F(_contact_check(), "auto"),
}
_OUTPUT = {
    "dir": _F(_text("a folder path (string)"), None),  # None -> "out/<scene name>"
    "every": _F(_nonneg("s"), 0.0),
    "fields": _F(_fields_check(), ("velocity", "pressure", "plastic_strain")),
    "format": _F(_enum("vtkhdf", "pvd"), "vtkhdf"),
    "history_every": _F(_nonneg("s"), 0.0),
    "checkpoint_every": _F(_nonneg("s"), 0.0),
}
_NUMERICS = {
    "artificial_viscosity": _F(_table({"linear": _F(_nonneg(), 0.5), "quadratic": _F(_nonneg(), 1.0)},
                                      lambda d: d), {"linear": 0.5, "quadratic": 1.0}),
    "mesh_viscosity": _F(_table({"linear": _F(_nonneg(), 0.2), "quadratic": _F(_nonneg(), 2.0)},
                                lambda d: d), {"linear": 0.2, "quadratic": 2.0}),
    "hourglass": _F(_number("a number in [0, 1] (Wilkins anti-hourglass coefficient)", lambda v: 0 <= v <= 1), 0.1),
    "hourglass_stiffness": _F(_number("a number in [0, 1] (Wilkins hourglass stiffness / G)", lambda v: 0 <= v <= 1),
                              0.05),
    "subzonal_pressure": _F(_number("a number in [0, 2] (Wilkins sub-zonal pressure coefficient)",
                                    lambda v: 0 <= v <= 2), 0.1),
    "smoothing_length": _F(_number("a number in [1, 3] (SPH h / spacing)", lambda v: 1 <= v <= 3), 1.3),
    "singular_guard": _F(_number("a number in (0, 1)", lambda v: 0 < v < 1), 1e-2),
    "conduction_substeps": _F(_number("a whole number in [1, 64] (most conduction substeps per mechanical step)",
                                      lambda v: 1 <= v <= 64 and v == int(v)), 8.0),
    "artificial_stress": _F(_number("a number in [0, 1] (SPH artificial stress coefficient epsilon; 0: off)",
                                    lambda v: 0 <= v <= 1), 0.0),
    "particle_shift": _F(_number("a number in [0, 4] (SPH particle shift coefficient; 0: off)",
                                 lambda v: 0 <= v <= 4), 0.0),
}

_TABLES = {"scene": _SETTINGS, "physics": _PHYSICS, "output": _OUTPUT, "numerics": _NUMERICS}
_ARRAYS = ("material", "body", "boundary", "contact", "initial")
_TOP_KEYS = (*_TABLES, *_ARRAYS)


# --------------------------------------------------------------------------- material library

@functools.lru_cache(maxsize=1)
def _library() -> dict[str, Any]:
    text = importlib.resources.files("warp_impact.data").joinpath("materials.toml").read_text("utf-8")
    return tomllib.loads(text)


def material_library() -> dict[str, dict]:
    """The raw entries of warp_impact/data/materials.toml, by name (a copy)."""
    return copy.deepcopy(_library())


def _merge(base: Mapping, over: Mapping) -> dict:
    """Scene keys over library keys; nested tables of the same type (or none) merge, another type replaces."""
    out = dict(base)
    for k, v in over.items():
        b = out.get(k)
        if isinstance(b, Mapping) and isinstance(v, Mapping) and v.get("type", b.get("type")) == b.get("type"):
            out[k] = _merge(b, v)
        else:
            out[k] = v
    return out


# --------------------------------------------------------------------------- overrides

def _parse_value(text: str) -> Any:
    text = text.strip()
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except (tomllib.TOMLDecodeError, KeyError):
        return text


def _entry_name(kind: str, entry: Any) -> Any:
    if not isinstance(entry, Mapping):
        return None
    name = entry.get("name")
    if name is None and kind == "material":
        name = entry.get("library")
    return name


def _apply_override(raw: dict, arg: Any, source: str) -> None:
    def fail(msg: str) -> SceneError:
        return SceneError(f'{source}: --set "{arg}": {msg}' if isinstance(arg, str) else
                          f"{source}: --set {_show(arg)}: {msg}")

    if not isinstance(arg, str) or "=" not in arg:
        raise fail("expected key.path=value, e.g. body.bar.velocity=[-402,0]")
    path, text = arg.split("=", 1)
    keys = [k.strip() for k in path.strip().split(".")]
    if not all(keys):
        raise fail("the key path has an empty element")
    head, rest = keys[0], keys[1:]
    value = _parse_value(text)
    if head in _TABLES:
        if not rest and isinstance(value, dict):  # scene={...}: the whole table
            raw[head] = value
            return
        node = raw.setdefault(head, {})
    elif head in _ARRAYS:
        entries = raw.get(head, [])
        entries = entries if isinstance(entries, list) else []
        if not rest:
            raise fail(f"expected {head}.NAME.key=value")
        names = [_entry_name(head, e) for e in entries]
        if rest[0] in names:
            index = names.index(rest[0])
        elif rest[0].isdigit() and int(rest[0]) < len(entries):
            index = int(rest[0])
        else:
            known = ", ".join(f'"{n}"' for n in names if isinstance(n, str)) or "none"
            raise fail(f'no [[{head}]] named "{rest[0]}" (known: {known}; or a 0-based index)')
        if len(rest) == 1 and isinstance(value, dict):  # boundary.0={...}: the whole entry
            entries[index] = value
            return
        node, rest = entries[index], rest[1:]
    else:
        raise fail(f'unknown table "{head}"; expected one of {", ".join(_TOP_KEYS)}')
    if not rest:
        raise fail("expected a key after the table (or a table {..} as the value), e.g. scene.end_time=1e-4")
    for i, k in enumerate(rest):
        if not isinstance(node, dict):
            raise fail(f'"{".".join(keys[:len(keys) - len(rest) + i])}" is not a table')
        if i == len(rest) - 1:
            node[k] = value
        else:
            node = node.setdefault(k, {})


# --------------------------------------------------------------------------- parsing

@contextmanager
def _at(source: str, label: str) -> Iterator[None]:
    try:
        yield
    except _Bad as e:
        raise SceneError(f"{source}: {label}: {e.line()}") from None


def _label(kind: str, entry: Any, index: int) -> str:
    name = _entry_name(kind, entry)
    return f'[[{kind}]] "{name}"' if isinstance(name, str) and name else f"[[{kind}]] #{index}"


MAX_ELEMENTS = 1e9  # particles or cells of one body: int32 indices, and more than any one GPU holds
MAX_STOPS = 1e6  # frames or history rows of a run


def _shape_area(shape: Shape) -> float:
    if shape.type == "rectangle":
        return shape.size[0] * shape.size[1]
    if shape.type == "disk":
        return math.pi * shape.radius * shape.radius  # inf, not OverflowError, for absurd radii
    v = shape.vertices
    return 0.5 * abs(sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(v, v[1:] + v[:1])))


def _spacing_limit(shape: Shape) -> tuple[float, str]:
    if shape.type == "rectangle":
        return min(shape.size) / 2, "min(shape.size)/2"
    if shape.type == "disk":
        return shape.radius / 2, "shape.radius/2"
    xs, ys = [p[0] for p in shape.vertices], [p[1] for p in shape.vertices]
    return min(max(xs) - min(xs), max(ys) - min(ys)) / 2, "half the smaller side of the polygon's bounding box"


def _check_axisymmetric(shape: Shape) -> None:
    why = "in axisymmetric geometry (y is the radius)"
    if shape.type == "rectangle" and shape.origin[1] < 0:
        raise _Bad(f"y >= 0 {why}", list(shape.origin), path=("shape", "origin"))
    if shape.type == "disk" and not (shape.center[1] == 0 or shape.center[1] >= shape.radius):
        raise _Bad(f"y = 0 (a sphere on the axis) or y >= radius {why}", list(shape.center),
                   path=("shape", "center"))
    if shape.type == "polygon" and min(p[1] for p in shape.vertices) < 0:
        raise _Bad(f"all y >= 0 {why}", [list(p) for p in shape.vertices], path=("shape", "vertices"))


def _yield_key(s: Strength) -> tuple[str | None, float]:
    return {"perfectly_plastic": ("yield_stress", s.yield_stress),
            "linear_hardening": ("yield_stress", s.yield_stress),
            "johnson_cook": ("A", s.A),
            "tabulated_temperature": ("yield_stress", max(s.yield_table, default=0.0))}.get(s.type, (None, 0.0))


def _array(raw: Mapping, kind: str, source: str) -> list:
    entries = raw.get(kind, [])
    if not isinstance(entries, list):
        raise SceneError(f"{source}: top level: key \"{kind}\": expected an array of tables [[{kind}]], "
                         f"got {_show(entries)}")
    return entries


def _material(entry: Any) -> Material:
    if not isinstance(entry, Mapping):
        raise _Bad("a table", entry)
    if "mixture" in entry:  # resolved against its components by _resolve_mixture once all are read
        for key in ("library", "density", "shear_modulus", "eos", "strength", "thermal"):
            if key in entry:
                raise _Bad(f'no "{key}" in a mixture material: it is derived from the components '
                           "(README: Scene file, mixtures)", kind="text", path=(key,))
        v = _fields(entry, _MIX_MATERIAL)
        return Material(name=v["name"], density=0.0, shear_modulus=0.0, eos=EOS(type="mixture"),
                        strength=Strength(type="mixture"), thermal=None, source=v["source"], mixture=v["mixture"])
    lib = entry.get("library")
    if lib is not None:
        known = _library()
        if not (isinstance(lib, str) and lib in known):
            raise _Bad("the name of a library material: " + ", ".join(known), lib, path=("library",))
        entry = _merge(known[lib], entry)
        entry.setdefault("name", lib)
    return Material(**_fields(entry, _MATERIAL))


def parse_scene_dict(data: Mapping, source: str = "<dict>", overrides: Sequence[str] = (),
                     base_dir: str | Path | None = None) -> Scene:
    """Validate an already-parsed TOML document (a dict) and return the Scene.

    ``base_dir`` is where relative mesh files are looked for (default: the current directory).
    The input is not modified.
    """
    if isinstance(overrides, str):
        overrides = (overrides,)
    if not isinstance(data, Mapping):
        raise SceneError(f"{source}: expected a TOML document (a table), got {_show(data)}")
    raw = copy.deepcopy(dict(data))
    for arg in overrides:
        _apply_override(raw, arg, source)

    with _at(source, "top level"):
        for key in raw:
            if key not in _TOP_KEYS:
                raise _Bad(_allowed(key, _TOP_KEYS), kind="unknown", path=(key,))
        if "scene" not in raw:
            raise _Bad("a table [scene] with " + ", ".join(k for k, f in _SETTINGS.items() if f.default is _REQ),
                       kind="missing", path=("scene",))
    tables = {}
    for name, schema in _TABLES.items():
        with _at(source, f"[{name}]"):
            tables[name] = _fields(raw.get(name, {}), schema, f"a table [{name}]")
    settings = SceneSettings(**tables["scene"])
    physics = Physics(**tables["physics"])
    out = tables["output"]
    if out["dir"] is None:
        out["dir"] = f"out/{settings.name}"
    if out["history_every"] == 0.0:
        out["history_every"] = settings.end_time / 200
    for key, every in (("every", out["every"]), ("history_every", out["history_every"])):
        if every > 0 and settings.end_time / every > MAX_STOPS:
            with _at(source, "[output]"):
                raise _Bad(f"at least end_time / {MAX_STOPS:.0e} = {settings.end_time / MAX_STOPS:g} s "
                           f"(at most {MAX_STOPS:.0e} frames or rows)", every, path=(key,))
    output = Output(**out)
    num = tables["numerics"]
    av = num.pop("artificial_viscosity")
    mv = num.pop("mesh_viscosity")
    numerics = Numerics(artificial_viscosity_linear=av["linear"], artificial_viscosity_quadratic=av["quadratic"],
                        mesh_viscosity_linear=mv["linear"], mesh_viscosity_quadratic=mv["quadratic"], **num)

    materials: dict[str, Material] = {}
    for i, entry in enumerate(_array(raw, "material", source)):
        with _at(source, _label("material", entry, i)):
            m = _material(entry)
            if m.name in materials:
                raise _Bad("a name not used by another [[material]]", m.name, path=("name",))
            key, y = _yield_key(m.strength)
            if key and m.shear_modulus > 0 and y >= m.shear_modulus:
                raise _Bad(f"a yield stress below shear_modulus = {m.shear_modulus:g} Pa (non-physical otherwise)",
                           y, path=("strength", key))
            materials[m.name] = m
    for name, m in list(materials.items()):
        if m.mixture is not None:
            with _at(source, f'[[material]] "{name}"'):
                materials[name] = _resolve_mixture(m, materials, physics)

    raw_bodies = _array(raw, "body", source)
    if not raw_bodies:
        raise SceneError(f"{source}: top level: expected at least one [[body]]")
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    bodies: dict[str, Body] = {}
    used: list[str] = []  # materials used by a body, in order
    for i, entry in enumerate(raw_bodies):
        with _at(source, _label("body", entry, i)):
            v = _fields(entry, _BODY)
            shape = v["shape"]
            if v["name"] in bodies:
                raise _Bad("a name not used by another [[body]]", v["name"], path=("name",))
            if v["material"] not in materials:
                raise _Bad("the name of a [[material]]: " + (", ".join(materials) or "(none defined)"),
                           v["material"], path=("material",))
            if shape.type == "mesh":
                p = Path(shape.file).expanduser()
                p = p if p.is_absolute() else base / p
                if not p.is_file():
                    raise _Bad(f"an existing mesh file (relative paths are read from {base})", shape.file,
                               path=("shape", "file"))
                v["shape"] = dataclasses.replace(shape, file=str(p))
                v["spacing"] = 0.0 if v["spacing"] is None else v["spacing"]
            else:
                if v["spacing"] is None:
                    raise _Bad(_BODY["spacing"].check.desc, kind="missing", path=("spacing",))
                limit, how = _spacing_limit(shape)
                if v["spacing"] > limit:
                    raise _Bad(f"at most {how} = {limit:g} m (at least two particles or cells across the body)",
                               v["spacing"], path=("spacing",))
                area = _shape_area(shape)
                if area / v["spacing"] / v["spacing"] > MAX_ELEMENTS:
                    raise _Bad(f"at least {math.sqrt(area / MAX_ELEMENTS):.3g} m (the body would have "
                               f"{area / v['spacing'] / v['spacing']:.3g} particles or cells, at most {MAX_ELEMENTS:.0e})",
                               v["spacing"], path=("spacing",))
                if settings.geometry == "axisymmetric":
                    _check_axisymmetric(shape)
            bodies[v["name"]] = Body(**v)
        if v["material"] not in used:
            used.append(v["material"])

    if physics.thermal:
        for name in used:
            if materials[name].thermal is None:
                with _at(source, f'[[material]] "{name}"'):
                    raise _Bad(f"{_THERMAL.desc} (required because [physics] thermal = true)",
                               kind="missing", path=("thermal",))

    boundaries: list[Boundary] = []
    for i, entry in enumerate(_array(raw, "boundary", source)):
        with _at(source, _label("boundary", entry, i)):
            b = _BOUNDARY(entry)
            if b.name and any(o.name == b.name for o in boundaries):
                raise _Bad("a name not used by another [[boundary]]", b.name, path=("name",))
            if b.type == "fixed" and b.body not in bodies:
                raise _Bad("the name of a [[body]]: " + ", ".join(bodies), b.body, path=("body",))
            if b.type == "symmetry" and settings.geometry == "axisymmetric":
                raise _Bad('"symmetry" needs plane_strain geometry (in axisymmetry the axis y = 0 is '
                           "the symmetry line already)", kind="text", path=("type",))
            boundaries.append(b)

    contacts: list[Contact] = []
    for i, entry in enumerate(_array(raw, "contact", source)):
        with _at(source, _label("contact", entry, i)):
            c = Contact(**_fields(entry, _CONTACT))
            for name in c.bodies:
                if name not in bodies:
                    raise _Bad("the names of two [[body]] entries: " + ", ".join(bodies), list(c.bodies),
                               path=("bodies",))
            if c.master and c.master not in c.bodies:
                raise _Bad(f'"" or one of the pair {list(c.bodies)}', c.master, path=("master",))
            if any(set(o.bodies) == set(c.bodies) for o in contacts):
                raise _Bad("a pair not given by another [[contact]]", list(c.bodies), path=("bodies",))
            if physics.contact == "off":
                raise _Bad('no [[contact]] while [physics] contact = "off"', kind="text", path=("bodies",))
            if c.normal == "penalty":
                for name in c.bodies:
                    if bodies[name].method != "sph":
                        raise _Bad(f'"kinematic" (normal = "penalty" is implemented between two SPH bodies only; body '
                                   f'{name!r} has method = "{bodies[name].method}")', c.normal, path=("normal",))
                if c.friction > 0:
                    raise _Bad('0 with normal = "penalty" (its pair forces are frictionless; friction is the '
                               'kinematic contact\'s)', c.friction, path=("friction",))
                for key in _PENALTY_REFUSES:
                    if isinstance(entry, Mapping) and key in entry:
                        raise _Bad(f'no {key} with normal = "penalty" (it sets the kinematic correction; a penalty '
                                   "pair is symmetric and acts between the particles' disks with their carried masses)",
                                   kind="text", path=(key,))
            if c.heat == "perfect":
                ths = [materials[bodies[n].material].thermal for n in c.bodies]
                if not physics.thermal or any(t is None or t.conductivity <= 0 for t in ths):
                    raise _Bad('"none", or "perfect" with [physics] thermal = true and thermal.conductivity > 0 '
                               "in both bodies' materials", c.heat, path=("heat",))
            contacts.append(c)

    initial: list[InitialTemperature] = []
    for i, entry in enumerate(_array(raw, "initial", source)):
        with _at(source, _label("initial", entry, i)):
            v = _fields(entry, _INITIAL)
            if v["body"] not in bodies:
                raise _Bad("the name of a [[body]]: " + ", ".join(bodies), v["body"], path=("body",))
            initial.append(InitialTemperature(**v))

    return Scene(source=source, scene=settings, physics=physics, output=output, numerics=numerics,
                 materials=tuple(materials.values()), bodies=tuple(bodies.values()), boundaries=tuple(boundaries),
                 contacts=tuple(contacts), initial=tuple(initial))


def parse_scene_text(text: str, source: str, overrides: Sequence[str] = (),
                     base_dir: str | Path | None = None) -> Scene:
    """Parse TOML text. ``source`` names it in messages; relative mesh files are read from
    ``base_dir`` (default: the folder of ``source``, or the current directory for "<...>" sources)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        msg = str(e)
        m = re.search(r"\s*\((at line (\d+), column (\d+)|at end of document)\)\s*$", msg)
        where = ("" if m is None else f" line {m.group(2)}, column {m.group(3)}:" if m.group(2)
                 else " end of file:")
        msg = msg[:m.start()] if m else msg
        raise SceneError(f"{source}:{where} invalid TOML: {' '.join(msg.split())}") from None
    if base_dir is None:
        base_dir = Path.cwd() if source.startswith("<") else Path(source).parent
    return parse_scene_dict(data, source, overrides, base_dir)


def load_scene(path: str | Path | None, overrides: Sequence[str] = ()) -> Scene:
    """Read and validate a scene file; ``path=None`` gives the embedded default scene (the 252 m/s steel Taylor test)."""
    if path is None:
        return parse_scene_text(DEFAULT_SCENE_TOML, DEFAULT_SOURCE, overrides)
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SceneError(f"{path}: no such scene file") from None
    except IsADirectoryError:
        raise SceneError(f"{path}: is a folder, expected a scene file (.toml)") from None
    except UnicodeDecodeError as e:
        raise SceneError(f"{path}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    except OSError as e:
        raise SceneError(f"{path}: cannot read the scene file ({e.strerror or e})") from None
    return parse_scene_text(text, str(path), overrides, base_dir=p.parent)


def _plain(x: Any) -> Any:
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, (tuple, list)):
        return [_plain(v) for v in x]
    return x


def scene_to_dict(scene: Scene) -> dict:
    """The resolved, validated scene as a plain JSON-able dict (lists, not tuples)."""
    return _plain(scene)


DEFAULT_SOURCE = "<default scene>"

# The same text as scenarios/taylor_steel.toml (tests/test_scene.py checks they parse alike).
DEFAULT_SCENE_TOML = '''\
# Taylor test of the study: a steel cylinder against a rigid wall, axisymmetric SPH.
# Cylinder D = 7.62 mm, L = 23.47 mm; mu = 0.814 Mbar, Y = 0.012 Mbar, rho = 7.86 g/cm3
# (the dissertation's Taylor test, after Wilkins & Guinan, J. Appl. Phys. 44 (1973) 1200).
# Final length after rebound, 252 m/s: experiment 1.976 cm, SPH of the study 2.015 cm.
#
# Run:     warp-impact run scenarios/taylor_steel.toml
# 402 m/s: warp-impact run scenarios/taylor_steel.toml --set body.bar.velocity=[-402,0]
#          (experiment 1.493 cm; end_time = 80e-6 is still long enough)
# SI units throughout.

[scene]
name = "taylor_steel"
geometry = "axisymmetric"        # x = axial, y = radius
end_time = 80e-6                 # s
precision = "float64"
device = "auto"                  # auto | cpu | cuda | cuda:N
cfl = 0.3

[physics]
strength = true
thermal = false                  # no plastic heating / conduction in this test
contact = "auto"

[output]
dir = "out/taylor_steel"
every = 10e-6                    # s between frames
fields = ["velocity", "pressure", "plastic_strain"]

[numerics]                       # the documented defaults, spelled out
artificial_viscosity = { linear = 0.5, quadratic = 1.0 }   # pairwise (Monaghan), with a shear switch; README: numerics
smoothing_length = 1.3           # SPH h / spacing
singular_guard = 1e-2            # SPH moment matrix: eigenvalues floored at this * lambda_max

[[material]]
name = "steel_taylor"
source = "The study's Taylor test (Wilkins & Guinan 1973 data); EOS: Steinberg (1996), stainless steel 304"
density = 7860.0                 # kg/m3: rho = 7.86 g/cm3 (the study)
shear_modulus = 81.4e9           # Pa: mu = 0.814 Mbar (the study)
eos = { type = "mie_gruneisen", c0 = 4570.0, s = 1.49, gamma0 = 1.93 }   # Steinberg (1996), stainless steel 304
strength = { type = "perfectly_plastic", yield_stress = 1.2e9 }          # Pa: Y = 0.012 Mbar (the study)
thermal = { specific_heat = 477.0, conductivity = 50.0, taylor_quinney = 0.9 }   # typical steel; used only if physics.thermal = true

[[body]]
name = "bar"
material = "steel_taylor"
method = "sph"
shape = { type = "rectangle", origin = [0.0, 0.0], size = [23.47e-3, 3.81e-3] }   # L x (D/2)
spacing = 0.3175e-3              # m: 12 particles across the radius
velocity = [-252.0, 0.0]         # m/s, towards the wall
temperature = 293.0              # K

[[boundary]]
type = "rigid_wall"              # frictionless, adiabatic
point = [0.0, 0.0]
normal = [1.0, 0.0]
'''
