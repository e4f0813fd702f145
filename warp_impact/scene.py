"""Scene files: TOML text -> a validated, typed, frozen :class:`Scene`.

The format is the contract in DESIGN.md ("Scene file (TOML)"). Every key is
checked against a small table-driven schema (key -> check, default); any
problem raises :class:`SceneError` with one line naming the file, the table,
the key and what was expected, e.g.::

    scene.toml: [[body]] "bar": key "spacing": expected a positive number (m), got -0.1

Every key's type, unit, default, bounds and a one-line doc are stated once, in the schema tables below
(``_F(check, default, attr, doc)``); the validator, the dataclass defaults, the defaults echoed into
summary.json (:func:`scene_to_dict`) and the scene reference docs/scene.md (written by
``python tools/scene_reference.py > docs/scene.md``; tests/test_schema.py checks it is current) all come
from them. Rules between keys (what a run cannot do yet, what needs heat conduction, size limits) are
checked in :func:`parse_scene_dict`, so that a scene that loads is one the solver builds.

Resolved on load: wall / symmetry normals are normalised, polygon vertices are
put in counter-clockwise order, mesh file paths are made relative to the scene
file's folder (the current directory for the default scene); ``output.dir``
stays as given (the CLI resolves it).

Overrides (``--set key.path=value``): the value is read as a TOML value
(``-402``, ``[-402,0]``, ``"float32"``, ``true``, ``{type="elastic"}``), else
taken as a bare string. The path starts with a table (``scene``, ``physics``,
``output``, ``numerics``) or an array of tables (``body``, ``material``,
``boundary``, ``contact``, ``initial``) followed by the entry's ``name`` (or its index, 0-based), then
keys, nested tables included: ``material.steel_taylor.strength.yield_stress=1e9``.
A table value may replace a whole table or entry (``boundary.0={type="rigid_wall", ...}``).
An override may add a key the file lacks; everything is validated after the overrides.

Sweep files (``warp-impact sweep``, warp_impact/sweep.py) vary a base scene with these same
override paths: ``[grid]`` and ``[zip]`` lists of values, ``[set]`` fixed values (docs/sweeps.md).
"""

from __future__ import annotations

import contextvars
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


OUTPUT_FIELDS = ("velocity", "pressure", "plastic_strain", "temperature", "density", "stress",
                 "effective_mass", "internal_energy", "body", "material", "neighbours")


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
    """A value check: ``check(v)`` returns the converted value or raises _Bad; ``desc`` says what it wants.

    ``unit`` is the value's unit ("" if none); a nested table keeps its ``schema``, a typed table its
    ``variants`` and ``common`` keys (the scene reference, docs/scene.md, walks them)."""

    def __init__(self, desc: str, fn: Callable[[Any], Any], unit: str = "", schema: Mapping | None = None,
                 variants: Mapping | None = None, common: Mapping | None = None):
        self.desc, self.fn, self.unit = desc, fn, unit
        self.schema, self.variants, self.common = schema, variants, common

    def __call__(self, v: Any) -> Any:
        return self.fn(v)


@dataclass(frozen=True)
class _F:
    """Schema entry: how to check a key, its default (_REQ = required), the attribute it fills, and its one-line
    ``doc`` for the scene reference (docs/scene.md); ``shown`` is the default as the reference prints it where
    the stored one needs words (None: resolved later). The unit is the check's."""
    check: _Check
    default: Any = _REQ
    attr: str | None = None
    doc: str = ""
    shown: str | None = None

    @property
    def unit(self) -> str:
        return self.check.unit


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


def _number(desc: str, ok: Callable[[float], bool] = lambda v: True, unit: str = "") -> _Check:
    def fn(v):
        f = _float(v)
        if f is None or not ok(f):
            raise _Bad(desc, v)
        return f
    return _Check(desc, fn, unit)


def _pos(unit: str = "") -> _Check:
    return _number("a positive number" + _u(unit), lambda v: v > 0, unit)


def _nonneg(unit: str = "") -> _Check:
    return _number("a non-negative number" + _u(unit), lambda v: v >= 0, unit)


# The scene's dimension while it is validated (parse_scene_dict): 3 with [scene] geometry = "3d", else 2. Points,
# directions and velocities are [x, y] in 2D and [x, y, z] in 3D (_vec2 checks the length the scene asks for).
_DIM = contextvars.ContextVar("scene_dim", default=2)
_IN_3D = ' (3 components with geometry = "3d")'


def _vec2(desc: str = "a point [x, y] (m)", ok: Callable[..., bool] = lambda *c: True,
          unit: str = "m", dim: int | None = None) -> _Check:
    """A vector of the scene's dimension (dim: a fixed one, the polygon's 2D vertices); ok(*components)."""
    u = _u(unit)
    head = desc[: -len(u)] if u and desc.endswith(u) else desc
    shown = desc if dim is not None else head + _IN_3D + (u if head != desc else "")  # the unit stays last

    def fn(v):
        n = dim or _DIM.get()
        if isinstance(v, (list, tuple)) and len(v) == n:
            c = tuple(_float(x) for x in v)
            if all(x is not None for x in c) and ok(*c):
                return c
        raise _Bad(desc if n == 2 else desc.replace("[x, y]", "[x, y, z]").replace("[vx, vy]", "[vx, vy, vz]")
                   .replace("[gx, gy]", "[gx, gy, gz]").replace("[nx, ny]", "[nx, ny, nz]")
                   .replace("[dx, dy]", "[dx, dy, dz]").replace("two positive", "three positive"), v)
    return _Check(shown, fn, unit)


def _stress4() -> _Check:
    desc = "a stress [sxx, syy, sxy, szz] of four numbers (Pa)"

    def fn(v):
        if isinstance(v, (list, tuple)) and len(v) == 4:
            xs = tuple(_float(x) for x in v)
            if all(x is not None for x in xs):
                return xs
        raise _Bad(desc, v)
    return _Check(desc, fn, "Pa")


def initial_stress_state(stress, mat) -> tuple[float, tuple[float, float, float], float]:
    """(density, deviator (Sxx, Syy, Sxy), pressure) of a body that starts at the uniform stress
    [sxx, syy, sxy, szz]: P = -tr / 3, S = sigma + P I, and the density at which the linear EOS gives P at e = 0,
    rho = rho0 (1 + P / K) (the EOS is a function of the density, so the pressure is carried by it)."""
    sxx, syy, sxy, szz = stress
    p = -(sxx + syy + szz) / 3.0
    return mat.density * (1.0 + p / mat.eos.bulk_modulus), (sxx + p, syy + p, sxy), p


def _check_initial_stress(stress, mat, strength_on: bool) -> None:
    """An initial stress the kernels can start from: a linear EOS (the density is solved for the pressure), a
    deviator within the yield surface (no plastic flow at t = 0), none without strength."""
    if mat.mixture is not None or mat.eos.type != "linear":
        raise _Bad(f'zero, or a material with a linear EOS (material "{mat.name}" has a '
                   f'{"mixture" if mat.mixture is not None else mat.eos.type} EOS: the initial density would need '
                   "the inverse of its pressure)", list(stress), path=("stress",))
    rho, (a, b, c), p = initial_stress_state(stress, mat)
    if not rho > 0.0:
        raise _Bad(f"a pressure above -K = {-mat.eos.bulk_modulus:g} Pa (the density would not be positive)",
                   list(stress), path=("stress",))
    mises = math.sqrt(1.5 * (a * a + b * b + (a + b) ** 2 + 2.0 * c * c))
    if mises > 0.0 and not strength_on:
        raise _Bad("a pure pressure (sxx = syy = szz, sxy = 0) with [physics] strength = false", list(stress),
                   path=("stress",))
    st = mat.strength
    if mises > 0.0 and st.type != "elastic":
        if st.type not in ("perfectly_plastic", "linear_hardening"):
            raise _Bad(f'a pure pressure with strength "{st.type}" (a deviator is checked against the yield stress '
                       'of "elastic", "perfectly_plastic" and "linear_hardening" only)', list(stress),
                       path=("stress",))
        if mises > st.yield_stress:
            raise _Bad(f"a von Mises stress at most the yield stress {st.yield_stress:g} Pa (it is {mises:g} Pa)",
                       list(stress), path=("stress",))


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


def _num_list(desc: str, ok: Callable[[float], bool], min_len: int, increasing: bool = False,
              unit: str = "") -> _Check:
    def fn(v):
        if isinstance(v, (list, tuple)) and len(v) >= min_len:
            xs = tuple(_float(x) for x in v)
            if all(x is not None and ok(x) for x in xs) and \
                    (not increasing or all(a < b for a, b in zip(xs, xs[1:]))):
                return xs
        raise _Bad(desc, v)
    return _Check(desc, fn, unit)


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
    return _Check(desc, lambda v: build(_fields(v, schema, desc)), schema=schema)


def _variant(variants: Mapping[str, tuple[Mapping[str, _F], Callable[[dict], Any], str]],
             common: Mapping[str, _F] | None = None) -> _Check:
    """A table whose `type` picks the schema: {type: (schema, build(values) -> object, one-line doc)}."""
    type_check = _enum(*variants)
    desc = f"a table {{type = .., ...}} with type {type_check.desc}"

    def fn(v):
        if not isinstance(v, Mapping):
            raise _Bad(desc, v)
        if "type" not in v:
            raise _Bad(type_check.desc, kind="missing", path=("type",))
        try:
            schema, build, _ = variants[type_check(v["type"])]
        except _Bad as e:
            raise e.under("type") from None
        return build(_fields(v, {"type": _F(type_check), **(common or {}), **schema}))
    return _Check(desc, fn, variants=variants, common=common or {})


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
    pair = _vec2(dim=2)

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
    return _Check(desc, fn, unit="m")


def _unit_normal() -> _Check:
    desc = "a nonzero direction [nx, ny]"
    vec = _vec2(desc, lambda *c: math.isfinite(math.hypot(*c)) and math.hypot(*c) > 0)

    def fn(v):
        c = vec(v)
        r = math.hypot(*c)
        return tuple(x / r for x in c)
    return _Check(vec.desc, fn)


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
    "mie_gruneisen": ({
        "c0": _F(_pos("m/s"), doc="bulk sound speed: the intercept of the linear Hugoniot Us = c0 + s up"),
        "s": _F(_pos(), doc="slope of the linear Hugoniot Us = c0 + s up"),
        "gamma0": _F(_nonneg(), doc="Grüneisen coefficient: P = P_H(rho) + gamma0 rho0 e (e specific internal "
                                    "energy, counted from the initial state)"),
    }, lambda d: EOS(**d), "Mie-Grüneisen about the linear Us-up Hugoniot (the Hugoniot in compression, "
                           "K mu in tension, K = rho0 c0^2)"),
    "linear": ({"bulk_modulus": _F(_pos("Pa"), doc="K in P = K (rho / rho0 - 1)")}, lambda d: EOS(**d),
               "P = K (rho / rho0 - 1), independent of the energy"),
})

_STRENGTH = _variant({
    "elastic": ({}, lambda d: Strength(**d), "no yield: the hypo-elastic deviator (Jaumann rate) alone"),
    "perfectly_plastic": ({"yield_stress": _F(_nonneg("Pa"), doc="von Mises flow stress Y")},
                          lambda d: Strength(**d), "von Mises plasticity at a constant flow stress, radial return"),
    "linear_hardening": ({"yield_stress": _F(_nonneg("Pa"), doc="initial flow stress Y0"),
                          "hardening_modulus": _F(_nonneg("Pa"), doc="H in Y = Y0 + H eps_p (eps_p the "
                                                                     "equivalent plastic strain)")},
                         lambda d: Strength(**d), "Y = Y0 + H eps_p, returned exactly"),
    "johnson_cook": ({
        "A": _F(_pos("Pa"), doc="A in Y = (A + B eps_p^n) (1 + C ln max(rate / eps_rate_ref, 1)) (1 - T*^m)"),
        "B": _F(_nonneg("Pa"), doc="strain hardening coefficient B"),
        "n": _F(_nonneg(), doc="strain hardening exponent n"),
        "C": _F(_nonneg(), doc="strain rate coefficient C"),
        "m": _F(_pos(), doc="thermal softening exponent m; T* = (T - T_ref) / (T_melt - T_ref), clamped to [0, 1]"),
        "T_ref": _F(_pos("K"), 293.0, doc="reference temperature: no softening at or below it"),
        "T_melt": _F(_pos("K"), doc="melting temperature (above T_ref): no strength at or above it"),
        "eps_rate_ref": _F(_pos("1/s"), 1.0, doc="reference plastic strain rate; slower rates count as it"),
    }, _build_jc, "Johnson-Cook flow stress of plastic strain, rate and temperature (without [physics] thermal "
                  "the temperature stays at its initial field)"),
    "tabulated_temperature": ({
        "T": _F(_num_list("a strictly increasing list of at least 2 positive temperatures (K)",
                          lambda x: x > 0, 2, increasing=True, unit="K"),
                doc="the table's temperatures"),
        "yield_stress": _F(_num_list("a list of non-negative yield stresses (Pa), one for each entry of T",
                                     lambda x: x >= 0, 2, unit="Pa"), attr="yield_table",
                           doc="the flow stress at each T: piecewise linear between, constant beyond the ends"),
    }, _build_tabulated, "a flow stress of temperature alone, Y(T) from a table; no strain or rate hardening"),
})

def _conductivity_check() -> _Check:
    desc = ("a non-negative number (W/(m K)) or a tensor [k_xx, k_xy, k_yy] (W/(m K)) with k_xx > 0, k_yy > 0 and "
            "k_xx k_yy > k_xy^2")

    def fn(v):
        f = _float(v)
        if f is not None and f >= 0:
            return f
        if isinstance(v, (list, tuple)) and len(v) == 3:
            k = tuple(_float(x) for x in v)
            if all(x is not None for x in k) and k[0] > 0 and k[2] > 0 and k[0] * k[2] > k[1] * k[1]:
                return k
        raise _Bad(desc, v)
    return _Check(desc, fn, "W/(m K)")


def conductivity_tensor(th) -> tuple[float, float, float] | None:
    """(k_xx, k_xy, k_yy) of an anisotropic thermal table, None for a scalar conductivity (or no table)."""
    k = th.conductivity if th is not None else 0.0
    return tuple(k) if isinstance(k, tuple) else None


def conductivity_scalar(th) -> float:
    """The conductivity of a thermal table as one number: the scalar, or a tensor's largest principal value
    (what the explicit limits and the 'does it conduct' tests read); 0 without a table."""
    if th is None:
        return 0.0
    k = conductivity_tensor(th)
    if k is None:
        return th.conductivity
    mean, dev = 0.5 * (k[0] + k[2]), math.hypot(0.5 * (k[0] - k[2]), k[1])
    return mean + dev


_THERMAL = _table({
    "specific_heat": _F(_pos("J/(kg K)"), doc="specific heat c: heat q per mass raises the temperature by q / c"),
    "conductivity": _F(_conductivity_check(), 0.0,
                       doc="thermal conductivity k; 0: no conduction (with [physics] thermal, > 0 conducts "
                           "within the body and across [[contact]]); or an anisotropic tensor [k_xx, k_xy, k_yy] "
                           "in the scene's axes (symmetric positive definite; not across contacts nor in mixtures)"),
    "taylor_quinney": _F(_number("a number in [0, 1]", lambda v: 0 <= v <= 1), 0.9,
                         doc="Taylor-Quinney coefficient: the fraction of the plastic work that heats"),
}, lambda d: ThermalProps(**d))

_MATERIAL = {
    "name": _F(_text(), doc="the name bodies and mixtures refer to (unique)", shown="required (or the library name)"),
    "library": _F(_text(), "", doc="an entry of warp_impact/data/materials.toml as the defaults: the scene's keys "
                                   "win, nested tables of the same type merge key by key, another type replaces",
                  shown="none"),
    "source": _F(_text("a string", empty_ok=True), "", doc="free-text citation of the constants (echoed)"),
    "density": _F(_pos("kg/m^3"), doc="reference density rho0"),
    "shear_modulus": _F(_nonneg("Pa"), doc="elastic shear modulus G; a yield stress must be below it"),
    "eos": _F(_EOS, doc="equation of state: pressure of density and specific internal energy"),
    "strength": _F(_STRENGTH, doc="deviatoric response: flow stress model (ignored with [physics] strength = false)"),
    "thermal": _F(_THERMAL, None, doc="thermal properties; required for every body's material when [physics] "
                                      "thermal = true", shown="none"),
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
    "components": _F(_names_check(), doc="the [[material]] entries mixed (not mixtures themselves); a "
                                         "one-component mixture is a copy of its component"),
    "volume_fractions": _F(_num_list("a list of positive fractions", lambda x: x > 0, 1), None,
                           doc="volume fractions at the reference state, one per component, summing to 1 "
                               "within 1e-9 (not normalised); exactly one of these or mass_fractions",
                           shown="required (or mass_fractions)"),
    "mass_fractions": _F(_num_list("a list of positive fractions", lambda x: x > 0, 1), None,
                         doc="mass fractions instead of volume_fractions, the same rules",
                         shown="required (or volume_fractions)"),
    "rule": _F(_enum(*_mx.RULES), doc='"equilibrium": one pressure per element, the energy split fixed by the '
                                      'specific heats (needs the components\' thermal); "thermal_equilibrium": '
                                      "one pressure and one temperature solved per element from each component's "
                                      'EOS and specific heat (needs their thermal); "additive_hugoniot": '
                                      "additive-volume Hugoniot (needs mie_gruneisen components)"),
}, _build_mixture)

_MIX_MATERIAL = {
    "name": _MATERIAL["name"],
    "source": _MATERIAL["source"],
    "mixture": _F(_MIXTURE, doc="a fully dense mixture of other materials: density, moduli, eos, strength and "
                                "thermal are derived (warp_impact/mixture.py); only name and source beside it",
                  shown="none"),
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
        if len(comps) > 1 and conductivity_tensor(c.thermal) is not None:
            raise _Bad(f'components with a scalar thermal.conductivity ("{c.name}" has a tensor: mixtures of '
                       "anisotropic conductivities are not available)", kind="text", path=("mixture", "components"))
        if c.thermal is None and (physics.thermal or (d["rule"] != "additive_hugoniot" and len(comps) > 1)):
            why = ("[physics] thermal = true" if physics.thermal else
                   f'rule "{d["rule"]}" needs the specific heats')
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
                               conductivity=_mx.hashin_shtrikman_mean(a, [t.conductivity for t in th]),  # scalars
                               taylor_quinney=math.fsum(ak * t.taylor_quinney for ak, t in zip(a, th)))
    return Material(name=m.name, density=rho0, shear_modulus=_mx.hill(a, [c.shear_modulus for c in comps]),
                    eos=EOS(type="mixture", bulk_modulus=_mx.reuss(a, k), gamma0=gamma),
                    strength=Strength(type="mixture"), thermal=thermal, source=m.source, mixture=mix)


_SIZE = _vec2("a size [dx, dy] of two positive numbers (m)", lambda *c: all(x > 0 for x in c))
_REGION_KINDS = {
    "rectangle": ({"origin": _F(_vec2(), doc="the corner of smallest x and y"),
                   "size": _F(_SIZE, doc="the extents along x and y")}, lambda d: Shape(**d),
                  "an axis-aligned rectangle"),
    "disk": ({"center": _F(_vec2(), doc="the centre; in axisymmetry on the axis (y = 0: a sphere) or at "
                                        "y >= radius (a torus)"),
              "radius": _F(_pos("m"), doc="the radius")}, lambda d: Shape(**d), "a disk"),
    "polygon": ({"vertices": _F(_vertices_check(), doc="the corners in order, either way round (stored "
                                                       "counter-clockwise); edges may not cross or touch")},
                lambda d: Shape(**d), "a simple polygon"),
}
SOLID_SHAPES = ("box", "cylinder", "sphere")  # the shapes of geometry = "3d" (cubic lattices: geometry.py)
_SOLID_KINDS = {
    "box": ({"origin": _F(_vec2(), doc="the corner of smallest x, y, z"),
             "size": _F(_SIZE, doc="the extents along x, y, z")}, lambda d: Shape(**d),
            'an axis-aligned box (geometry = "3d")'),
    "cylinder": ({"base": _F(_vec2(), doc="the centre of one end face"),
                  "axis": _F(_unit_normal(), doc="the direction from base along the axis (normalised on load)"),
                  "radius": _F(_pos("m"), doc="the radius"),
                  "length": _F(_pos("m"), doc="the length along axis")}, lambda d: Shape(**d),
                 'a circular cylinder (geometry = "3d")'),
    "sphere": ({"center": _F(_vec2(), doc="the centre"), "radius": _F(_pos("m"), doc="the radius")},
               lambda d: Shape(**d), 'a sphere (geometry = "3d")'),
}
# regions of [[boundary]] "fixed" and [[initial]]: the 2D shapes, or (geometry = "3d") the solids
_REGION = _variant({**_REGION_KINDS, **_SOLID_KINDS})
_SHAPE = _variant({**_REGION_KINDS, "mesh": ({"file": _F(_text("a mesh file path (string)"),
                                                         doc="a mesh file read through meshio (cells checked, bad "
                                                             "ones refused; .msh is read as Gmsh); relative to the "
                                                             "scene file's folder")},
                                             lambda d: Shape(**d),
                                             "the cells of a mesh file: Wilkins cells as given, SPH one particle "
                                             'per cell; with geometry = "3d" a volume mesh (tetrahedra, hexahedra, '
                                             "wedges, pyramids) filled with a cubic lattice of the body's spacing"),
                   **_SOLID_KINDS})

_VELOCITY = _vec2("a velocity [vx, vy] (m/s)", unit="m/s")
_BODY = {
    "name": _F(_text(), doc="the name boundaries, contacts and --set refer to (unique)"),
    "material": _F(_text("the name of a [[material]]"), doc="the [[material]] it is made of"),
    "method": _F(_enum("sph", "wilkins"), doc='"sph": corrected SPH particles; "wilkins": a Lagrangian mesh of '
                                               "polygon cells (Wilkins' method)"),
    "shape": _F(_SHAPE, doc="the region the body fills at t = 0 (rectangle, disk, polygon or mesh file)"),
    "spacing": _F(_pos("m"), None,  # required unless the shape is a mesh (checked in parse_scene_dict)
                  doc="SPH particle spacing or Wilkins cell size: at most min(size) / 2 (rectangle), radius / 2 "
                      "(disk), half the smaller side of a polygon's bounding box; at most 1e9 particles or cells",
                  shown="required (not for a mesh shape)"),
    "velocity": _F(_VELOCITY, (0.0, 0.0), doc="initial velocity (uniform)"),
    "stress": _F(_stress4(), (0.0, 0.0, 0.0, 0.0),
                 doc="initial stress [sxx, syy, sxy, szz] (uniform; szz the out-of-plane or hoop stress): the body "
                     "starts with the deviator of it and at the density at which the EOS gives its pressure "
                     "(linear EOS, e = 0); elastic or below the yield stress; docs/methods.md: initial stress"),
    "temperature": _F(_pos("K"), 293.0, doc="initial temperature (uniform; [[initial]] regions may differ), the "
                                            "reference of the heat reported"),
    "mesh": _F(_enum("quad", "triangle", "polygon"), "quad",
               doc='Wilkins cells: "quad" (structured, O-grid disks), "triangle" (checkerboard split), "polygon" '
                   "(centroid dual of a triangulation); unused by SPH and mesh shapes"),
}


def _build_fixed(d: dict) -> Boundary:
    if d["velocity"] is None and d["temperature"] is None:
        raise _Bad("velocity = [vx, vy] (m/s) and/or temperature = T (K) on a \"fixed\" boundary",
                   kind="missing", path=("velocity",))
    return Boundary(**d)


_BOUNDARY = _variant({
    "rigid_wall": ({"point": _F(_vec2(), doc="a point of the wall line (plane in 3d)"),
                    "normal": _F(_unit_normal(), doc="the wall's normal, towards the bodies (normalised on load)"),
                    "friction": _F(_nonneg(), 0.0, doc="Coulomb coefficient of the kinematic friction: the wall's "
                                                       "normal impulse brakes the tangential velocity by up to mu "
                                                       "times it; the work heats the element that slid"),
                    "temperature": _F(_pos("K"), None, doc="wall temperature T_w: an element in contact with the "
                                                           "wall gains h (T_w - T) per contact area (needs "
                                                           "conductance and heat conduction); none: adiabatic",
                                      shown="none"),
                    "conductance": _F(_pos("W/(m^2 K)"), None,
                                      doc="contact conductance h of the wall's heat exchange (with temperature); "
                                          "finite: a perfect contact (h -> infinity, the touching surface at T_w) "
                                          "is not offered (docs/methods.md: wall temperature)", shown="none")},
                   lambda d: Boundary(**d), "a fixed plane, frictionless unless friction > 0, adiabatic unless it "
                                            "has a temperature: an element "
                                            "that would pass it is put on it, its normal velocity removed (no "
                                            'wall with [physics] contact = "off")'),
    "fixed": ({"body": _F(_text("the name of a [[body]]"), doc="the [[body]] held"),
               "region": _F(_REGION, doc="the body's elements (particles, cell centroids) inside it are held"),
               "velocity": _F(_VELOCITY, None, doc="a held velocity: the particles (SPH) or nodes (Wilkins) inside "
                                                   "the region start at and keep it; its work and impulse enter the "
                                                   "balances of summary.json", shown="none"),
               "temperature": _F(_pos("K"), None, doc="the held elements start at and keep this temperature (wins "
                                                      "over [[initial]]); needs heat conduction", shown="none")},
              _build_fixed, "elements of a body held at a temperature (needs [physics] thermal = true and a "
                            "material with thermal.conductivity > 0) and/or moved at a velocity"),
    "symmetry": ({"point": _F(_vec2(), doc="a point of the mirror line (plane in 3d)"),
                  "normal": _F(_unit_normal(), doc="the mirror line's normal, towards the bodies (normalised on "
                                                   "load)")},
                 lambda d: Boundary(**d), "a mirror line: the bodies are the half, on its normal's side, of a "
                                          "mirror-symmetric scene (plane_strain: one per scene; the axis of "
                                          "axisymmetry is one already; 3d: up to three orthogonal planes, which "
                                          "cut the bodies; docs/methods.md: symmetry line, 3D)"),
}, common={"name": _F(_text(), "", doc="optional, for --set boundary.NAME.key=...")})

_INITIAL = {"name": _F(_text(), "", doc="optional, for --set initial.NAME.key=..."),
            "body": _F(_text("the name of a [[body]]"), doc="the [[body]] whose elements it sets"),
            "region": _F(_REGION, doc="the body's elements (particles, cell centroids) inside it start at "
                                      "temperature"),
            "temperature": _F(_pos("K"), doc="their initial temperature (later entries win; a fixed boundary's "
                                             "wins over all)")}


def _pair_check() -> _Check:
    desc = "two different body names [\"a\", \"b\"]"

    def fn(v):
        if isinstance(v, list) and len(v) == 2 and all(isinstance(x, str) and x for x in v) and v[0] != v[1]:
            return tuple(v)
        raise _Bad(desc, v)
    return _Check(desc, fn)


def _build_bond(d: dict) -> "Bond":
    if d["plastic_strain"] is None and d["temperature"] is None:
        raise _Bad("plastic_strain = eps (-) and/or temperature = T (K): the criterion under which a contact point "
                   "bonds", kind="missing", path=("plastic_strain",))
    return Bond(**d)


_BOND = _table({
    "plastic_strain": _F(_nonneg(), None, doc="a slave particle in contact bonds once its equivalent plastic strain "
                                              "is at least this (-)", shown="none (no strain criterion)"),
    "temperature": _F(_pos("K"), None, doc="a slave particle in contact bonds once its temperature is at least this "
                                           "(K; needs [physics] thermal); with plastic_strain both must hold",
                      shown="none (no temperature criterion)"),
    "tensile_strength": _F(_pos("Pa"), doc="a bonded point is released for good once the normal tensile traction "
                                           "its tie needs (impulse / (dt x its contact area)) exceeds this (Pa)"),
}, _build_bond)

_CONTACT = {
    "bodies": _F(_pair_check(), doc="the pair these settings are for (one entry per pair)"),
    "friction": _F(_nonneg(), 0.0, doc="Coulomb coefficient of the kinematic correction (0: frictionless)"),
    "corner": _F(_enum("study", "johnson"), "study",
                 doc='"study": distance to the nearest point of the master polyline, corner pseudo-normals; '
                     '"johnson": the original projection onto segments along their normals'),
    "master": _F(_text("the name of one of the pair's bodies", empty_ok=True), "",
                 doc="the body whose surface is master, one pass; default: the mesh body for SPH against a mesh, "
                     "else symmetric (two passes)", shown='"" (the default rule)'),
    "sph_mass": _F(_enum("carried", "effective"), "carried",
                   doc='inertia of SPH points in contact: "carried" rho V; "effective" M of eq. 1.30 (the study\'s; '
                       "breaks the momentum balance of this scheme); with [numerics] sph_inertia = \"effective\" "
                       "always M"),
    "sph_surface": _F(_enum("smooth", "disks"), "smooth",
                      doc='an SPH master\'s surface: "smooth" tangent planes of the outer particles (disks at '
                          'corners, jets); "disks" the union of half-spacing disks'),
    "heat": _F(_enum("perfect", "none"), "",
               doc='"perfect": continuous temperature and flux across touching facets; "none": adiabatic; '
                   '"perfect" needs [physics] thermal and both materials conducting',
               shown='"perfect" where both materials conduct and [physics] thermal, else "none"'),
    "name": _F(_text(), "", doc="optional, for --set contact.NAME.key=..."),
    "normal": _F(_enum("kinematic", "penalty"), "kinematic",
                 doc='"kinematic": Johnson\'s correction of velocities and positions (inelastic); "penalty": a '
                     "conservative potential: between the particles' disks of two SPH bodies, of nodes or "
                     "particles on a mesh body's boundary segments (frictionless, without master, corner, sph_mass, "
                     "sph_surface; with a mesh body cfl <= 0.5); geometry = \"3d\": between particles' spheres, the "
                     "only contact there (docs/methods.md: 3D contact)"),
    "bond": _F(_BOND, None, doc="bonding contact: slave SPH particles that meet the criterion while in contact are "
                                "tied to the master surface (no separating normal, no tangential relative velocity) "
                                "until released (docs/methods.md: bonding contact); kinematic, SPH slaves, one pass",
               shown="none (no bonding)"),
}
# keys of a [[contact]] that the kinematic correction reads and a penalty pair has no use for (refused with it)
# the largest cfl with a penalty pair on a mesh body: its node springs stay within the leapfrog's limit omega dt < 2
# (docs/methods.md: penalty contact)
PENALTY_MESH_CFL = 0.5
_PENALTY_REFUSES = ("master", "corner", "sph_mass", "sph_surface")


def _whole(desc: str, lo: int, hi: int) -> _Check:
    def fn(v):
        if isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi:
            return v
        raise _Bad(desc, v)
    return _Check(desc, fn)


def _build_dist(d: dict) -> "Distribution":
    if d.get("min") is not None:
        if d["min"] > d["max"]:
            raise _Bad(f"max >= min = {d['min']:g}", d["max"], path=("max",))
        centre = d["mean"] if d["type"] == "normal" else d["median"]
        if not d["min"] <= centre <= d["max"]:  # else the redraws may never land inside
            raise _Bad(f"a cut [min, max] = [{d['min']:g}, {d['max']:g}] around the "
                       f"{'mean' if d['type'] == 'normal' else 'median'}", centre,
                       path=("mean" if d["type"] == "normal" else "median",))
    return Distribution(**d)


def _distribution(unit: str) -> _Check:
    """A distribution of a positive quantity (diameter, speed): fixed, or normal / lognormal cut to [min, max]
    (a draw outside is drawn again: warp_impact/buildup.py draws)."""
    cut = {"min": _F(_pos(unit), doc="draws below it are drawn again (a sieve's lower cut)"),
           "max": _F(_pos(unit), doc="draws above it are drawn again (a sieve's upper cut)")}
    return _variant({
        "fixed": ({"value": _F(_pos(unit), doc="every particle's value")}, _build_dist, "one value for all"),
        "normal": ({"mean": _F(_pos(unit), doc="the mean of the normal distribution"),
                    "std": _F(_nonneg(unit), doc="its standard deviation"), **cut}, _build_dist,
                   "normal, cut to [min, max]"),
        "lognormal": ({"median": _F(_pos(unit), doc="the median exp(mu) of the lognormal distribution"),
                       "sigma": _F(_nonneg(), doc="the standard deviation of the logarithm (-)"), **cut},
                      _build_dist, "lognormal, cut to [min, max]"),
    })


_STREAM = {
    "name": _F(_text(), "p", doc='the prefix of the particles\' body names: particle k (0-based, in arrival order) is '
                                 'body "<name><k>"'),
    "count": _F(_whole("a whole number in [1, 10000] (particles)", 1, 10000), doc="how many particles arrive"),
    "material": _F(_text("the name of a [[material]]"), doc="the [[material]] of every particle"),
    "method": _F(_enum("sph"), "sph", doc='"sph": each particle an SPH body (docs/coating.md)'),
    "spacing": _F(_pos("m"), doc="the particles' SPH spacing (one for all, so that the contact surfaces match): at "
                                 "most min diameter / 4 (two particles across the radius)"),
    "diameter": _F(_distribution("m"), doc="the particles' diameters (a distribution table: type = \"fixed\" | "
                                           "\"normal\" | \"lognormal\")"),
    "speed": _F(_distribution("m/s"), doc="their impact speeds (a distribution table, as diameter)"),
    "angle": _F(_number("0 (normal incidence; other angles are not implemented yet)", lambda v: v == 0.0, "deg"),
                0.0, doc="the angle of incidence from the substrate's normal (-y); 0 only for now"),
    "x_range": _F(_vec2("[x_min, x_max] with x_min < x_max (m)", lambda a, b: a < b, dim=2),  # a range, not a vector
                  doc="the particles' centres land uniformly over this lateral range (the coated width)"),
    "z_range": _F(_vec2("[z_min, z_max] with z_min < z_max (m)", lambda a, b: a < b, dim=2), None,
                  doc='geometry = "3d" only (required there): the second lateral range, along z, over which the '
                      "centres land uniformly (the coated area is x_range x z_range)", shown="none (2D)"),
    "seed": _F(_whole("a whole number in [0, 2^63 - 1]", 0, 2 ** 63 - 1), 0,
               doc="the draws of particle k come from numpy's default_rng([seed, k]): reproducible, and the first "
                   "k particles are those of any longer stream"),
    "start": _F(_nonneg("s"), 0.0, doc="the first particle's insertion time"),
    "interval": _F(_pos("s"), doc="particle k is inserted at start + k interval"),
    "gap": _F(_nonneg("m"), None, doc="an inserted particle's lowest point starts this far above the highest "
                                     "element under its lateral footprint", shown="two spacings"),
    "temperature": _F(_pos("K"), 293.0, doc="the particles' initial temperature"),
    "bond": _F(_BOND, None, doc="the bonding contact of every pair a particle forms (with each other body and with "
                                "the particles before it; docs/methods.md: bonding contact)",
               shown="none (no bonding)"),
    "friction": _F(_nonneg(), 0.0, doc="the Coulomb coefficient of those pairs' kinematic contact"),
    "normal": _F(_enum("kinematic", "penalty"), "kinematic",
                 doc='those pairs\' contact ([[contact]] normal): "kinematic" (inelastic, bonds possible) or '
                     '"penalty" (conservative springs between the particles\' disks, spheres in 3D; no bond, no '
                     'friction; the only one with geometry = "3d")'),
    "deposit_cell": _F(_pos("m"), None, doc="the side of the square cells (cubic voxels in 3D) of the porosity count "
                                            "(summary.json stream.deposit)", shown="half the spacing"),
}


def _device_check() -> _Check:
    desc = 'one of "auto", "cpu", "cuda", "cuda:N"'

    def fn(v):
        if isinstance(v, str) and re.fullmatch(r"auto|cpu|cuda(:\d+)?", v):
            return v
        raise _Bad(desc, v)
    return _Check(desc, fn)


def _contact_check() -> _Check:
    desc = 'one of "auto", "on", "listed", "off" (or true / false)'

    def fn(v):
        if isinstance(v, bool):
            return "on" if v else "off"
        if v in ("auto", "on", "listed", "off"):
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
    "name": _F(_text(), doc="the run's name (the default output folder out/<name>)"),
    "geometry": _F(_enum("plane_strain", "axisymmetric", "3d"),
                   doc='"plane_strain" (x, y, per unit depth), "axisymmetric" (x axial, y the radius, bodies at '
                       'y >= 0) or "3d" (x, y, z: SPH bodies only, vectors [x, y, z]; docs/methods.md: 3D)'),
    "end_time": _F(_pos("s"), doc="simulated time of the run"),
    "precision": _F(_enum("float32", "float64"), doc="floating point of the state and kernels (positions are "
                                                     "float64 in both)"),
    "device": _F(_device_check(), "auto", doc='Warp device; "auto": cuda:0 when a CUDA device exists, else cpu'),
    "cfl": _F(_number("a number in (0, 1]", lambda v: 0 < v <= 1), 0.3,
              doc="time-step safety factor: dt = cfl min(element size / (c + |v|))"),
    "time_stepping": _F(_enum("global", "local"), "global",
                        doc='"global": one step for all; "local": per-cell steps of 2^l base steps (l <= 4) for '
                            "Wilkins cells (conduction at the faces' levels; SPH particles and contacts on the base "
                            'step); needs a Wilkins body'),
    "gravity": _F(_vec2("an acceleration [gx, gy] (m/s^2)", unit="m/s^2"), (0.0, 0.0),
                  doc="a uniform body force per mass on every body; its work enters the energy balance "
                      "(summary.json gravity_work), its impulse the momentum balance; in axisymmetry along the "
                      "axis only (gy = 0)"),
}
_PHYSICS = {
    "strength": _F(_boolean(), True, doc="deviatoric stress; false: hydrodynamic (G = 0, elastic model)"),
    "thermal": _F(_boolean(), False, doc="plastic and viscous work heat, and heat conducts where a material has "
                                         "thermal.conductivity > 0 (free surfaces adiabatic); every body's "
                                         "material then needs thermal"),
    "contact": _F(_contact_check(), "auto", doc='"auto" / "on" (true): rigid walls act and every pair of bodies '
                                                'is in contact; "listed": rigid walls act and only the pairs of '
                                                '[[contact]] entries are in contact; "off" (false): neither, no '
                                                '[[contact]] allowed'),
}
_OUTPUT = {
    "dir": _F(_text("a folder path (string)"), None,  # None -> "out/<scene name>"
              doc="output folder, kept as given (the CLI resolves it; --out overrides)",
              shown='"out/<scene name>"'),
    "every": _F(_nonneg("s"), 0.0, doc="simulated time between frames (at most 1e6 frames); 0: no frames"),
    "fields": _F(_fields_check(), ("velocity", "pressure", "plastic_strain"), doc="the fields written in frames"),
    "format": _F(_enum("vtkhdf", "pvd"), "vtkhdf",
                 doc='frames as "vtkhdf" (one temporal frames.vtkhdf) or "pvd" (frames.pvd + a .vtp per frame)'),
    "history_every": _F(_nonneg("s"), 0.0, doc="simulated time between history.csv rows (at most 1e6 rows); 0: end_time / 200",
                        shown="0 (end_time / 200)"),
    "checkpoint_every": _F(_nonneg("s"), 0.0,
                           doc="simulated time between checkpoint.h5 writes (at the first history or frame stop "
                               "at or after each multiple, and at the end); 0: none"),
    "dissipation": _F(_boolean(), False,
                      doc="measure the kinetic energy (J; per unit depth in plane strain) that the kinematic contact "
                          "passes (bond ties included) and the rigid walls remove, at each step's synchronous "
                          "velocity: summary.json \"dissipation\", counted in energy_error (SPH bodies in 2D, "
                          "frictionless walls; docs/methods.md: dissipation)"),
}
_VISCOSITY = _table({
    "linear": _F(_nonneg(), 0.5, doc="linear coefficient alpha in mu_ij"),
    "quadratic": _F(_nonneg(), 1.0, doc="quadratic coefficient beta in mu_ij^2"),
}, lambda d: d)
_MESH_VISCOSITY = _table({
    "linear": _F(_nonneg(), 0.2, doc="linear coefficient Cl: - Cl rho c l div v (l: the cell's thickness)"),
    "quadratic": _F(_nonneg(), 2.0, doc="quadratic coefficient Cq: Cq^2 rho l^2 (div v)^2"),
}, lambda d: d)
_NUMERICS = {
    "artificial_viscosity": _F(_VISCOSITY, _VISCOSITY({}),
                               doc="SPH: Monaghan's pairwise viscosity in approach, times a Balsara-type "
                                   "switch (acts on compression, not on shear); its work heats"),
    "mesh_viscosity": _F(_MESH_VISCOSITY, _MESH_VISCOSITY({}),
                         doc="Wilkins: the bulk q of a compressing cell, length l its thickness (the stable step's); its work heats"),
    "hourglass": _F(_number("a number in [0, 1] (Wilkins anti-hourglass coefficient)", lambda v: 0 <= v <= 1), 0.1,
                    doc="Wilkins: the corner velocities' departure from their linear fit, opposed by "
                        "kappa rho c sqrt(A); 0: off"),
    "hourglass_stiffness": _F(_number("a number in [0, 1] (Wilkins hourglass stiffness / G)", lambda v: 0 <= v <= 1),
                              0.05, doc="Wilkins: the corners' departure from an affine map of the initial cell, "
                                        "opposed by a stiffness of this times G (conservative); 0: off"),
    "subzonal_pressure": _F(_number("a number in [0, 2] (Wilkins sub-zonal pressure coefficient)",
                                    lambda v: 0 <= v <= 2), 0.1,
                            doc="Wilkins: sub-zonal pressures (Caramana & Shashkov 1998), this times rho c^2 "
                                "times each corner sub-zone's density excess; 0: off"),
    "smoothing_length": _F(_number("a number in [1, 3] (SPH h / spacing)", lambda v: 1 <= v <= 3), 1.3,
                           doc="SPH: h / spacing of the Wendland C2 kernel (support 2h)"),
    "singular_guard": _F(_number("a number in (0, 1)", lambda v: 0 < v < 1), 1e-2,
                         doc="SPH: the moment matrix's eigenvalues are floored at this times the largest "
                             "(counted in summary.json singular_moment_fallbacks)"),
    "neighbour_skin": _F(_number("a number in [0, 1] (SPH neighbour list skin / support radius)",
                                 lambda v: 0 <= v <= 1), 0.0,
                         doc="SPH: Verlet lists of radius support x (1 + this), rebuilt when a particle has moved "
                             "half the skin (summary.json neighbour_builds); 0: rebuilt every step"),
    "conduction_substeps": _F(_number("a whole number in [1, 64] (most conduction substeps per mechanical step)",
                                      lambda v: 1 <= v <= 64 and v == int(v)), 8.0,
                              doc="most explicit heat-conduction substeps per mechanical step (the step is kept "
                                  "below that many conduction limits); 1: no sub-cycling"),
    "artificial_stress": _F(_number("a number in [0, 1] (SPH artificial stress coefficient epsilon; 0: off)",
                                    lambda v: 0 <= v <= 1), 0.0,
                            doc="SPH: epsilon of the Monaghan / Gray-Monaghan-Swift artificial stress against the "
                                "tensile instability (0.3 typical; not for strongly compressed flow); 0: off"),
    "sph_inertia": _F(_enum("carried", "effective"), "carried",
                      doc='SPH: the particles\' inertia: "carried" rho V (eq. 1.34), or "effective" M of eq. 1.30 '
                          "recomputed every step, for the forces, walls, contacts (whatever their sph_mass) and "
                          "the reported momentum and kinetic energy (docs/methods.md: free surfaces and effective "
                          "masses)"),
    "particle_shift": _F(_number("a number in [0, 4] (SPH particle shift coefficient; 0: off)",
                                 lambda v: 0 <= v <= 4), 0.0,
                         doc="SPH: pairwise particle shift of pairs nearer than 3/4 of their size, against pairing "
                             "in liquid-like bodies (not for elastic ones); 0: off"),
}

_TABLES = {"scene": _SETTINGS, "physics": _PHYSICS, "output": _OUTPUT, "numerics": _NUMERICS}
_ARRAYS = ("material", "body", "boundary", "contact", "initial", "stream")
# what each table / array of tables is for (the scene reference's section lines)
_SECTION_DOCS = {
    "scene": "The run: name, geometry, duration, precision, device and time step.",
    "physics": "Which effects are on.",
    "output": "What is written, and how often (simulated time).",
    "numerics": "Method coefficients; the defaults suit the reference scenes.",
    "material": "Materials, by name; a body names one. A material is either given (its own keys, or a library "
                "entry and keys over it) or a mixture of other materials.",
    "body": "The bodies, each one material and one method.",
    "boundary": "Walls and held regions; the table's type picks its keys.",
    "contact": "Settings of one pair of bodies in contact (every pair is in contact unless [physics] contact = "
               '"off"; pairs without an entry take these defaults).',
    "initial": "Regions of a body that start at another temperature (needs a temperature field: [physics] "
               "thermal = true or a temperature-dependent strength).",
    "stream": "A stream of particles inserted one after another onto the bodies (a coating; plane strain or 3d, at "
              "most one stream; docs/coating.md). Each particle becomes an SPH body when it is due.",
}
_TOP_KEYS = (*_TABLES, *_ARRAYS)


# --------------------------------------------------------------------------- the schema, walked

@dataclass(frozen=True)
class _Section:
    """One section of the scene reference: a table, an array of tables, a nested table or one type of a typed
    table; ``rows`` are (key, entry), a ``type`` key as (key, None) with ``types`` its choices and their docs."""
    title: str
    doc: str
    rows: tuple[tuple[str, _F | None], ...]
    types: tuple[tuple[str, str], ...] = ()
    see: tuple[tuple[str, str], ...] = ()   # (key, the section its types' keys are in) where that is another


def _reference_sections() -> list[_Section]:
    """Every table of the schema, each key once, in the order of docs/scene.md (tools/scene_reference.py).

    A nested table or typed table gets its own sections after its parent's; a type whose keys were shown
    already (the regions of [[boundary]] and [[initial]] are [[body]] shapes) is not repeated."""
    out: list[_Section] = []
    seen: dict[int, str] = {}

    def table(title: str, doc: str, schema: Mapping[str, _F]) -> None:
        at = len(out)
        out.append(_Section(title, doc, tuple(schema.items())))
        for key, f in schema.items():
            nested(f"{title} {key}", f.check)
        see = tuple((key, seen[id(f.check.variants[t][0])]) for key, f in schema.items()
                    if f.check.variants is not None for t in list(f.check.variants)[:1]
                    if seen[id(f.check.variants[t][0])] != f"{title} {key}")
        out[at] = dataclasses.replace(out[at], see=see)

    def nested(title: str, check: _Check) -> None:
        if check.schema is not None:
            table(title, "The keys of this inline table.", check.schema)
        elif check.variants is not None:
            variant(title, check)

    def variant(title: str, check: _Check, doc: str = "") -> None:
        if doc or check.common:
            out.append(_Section(title, doc, (("type", None), *check.common.items()),
                                tuple((t, v[2]) for t, v in check.variants.items())))
            for key, f in check.common.items():
                nested(f"{title} {key}", f.check)
        for t, (schema, _, tdoc) in check.variants.items():
            if id(schema) in seen:
                continue
            seen[id(schema)] = title
            table(f'{title} type = "{t}"', tdoc, schema)

    for name, schema in _TABLES.items():
        table(f"[{name}]", _SECTION_DOCS[name], schema)
    table("[[material]]", _SECTION_DOCS["material"],
          {**_MATERIAL, **{k: f for k, f in _MIX_MATERIAL.items() if k not in _MATERIAL}})
    table("[[body]]", _SECTION_DOCS["body"], _BODY)
    variant("[[boundary]]", _BOUNDARY, _SECTION_DOCS["boundary"])
    table("[[contact]]", _SECTION_DOCS["contact"], _CONTACT)
    table("[[initial]]", _SECTION_DOCS["initial"], _INITIAL)
    table("[[stream]]", _SECTION_DOCS["stream"], _STREAM)
    return out


def _undocumented() -> list[str]:
    """The schema's keys and types without a one-line doc ("[[body]] velocity", ...); tests/test_schema.py."""
    missing = []
    for sec in _reference_sections():
        missing += [f"{sec.title} {k}" for k, f in sec.rows if f is not None and not f.doc.strip()]
        missing += [f'{sec.title} type = "{t}"' for t, doc in sec.types if not doc.strip()]
        if not sec.doc.strip():
            missing.append(sec.title)
    return missing


# --------------------------------------------------------------------------- the typed scene
# Each field that a schema key fills takes its default from that key (_d): the schema above is the one place
# the defaults are stated (docs/scene.md and summary.json echo them from there).

def _d(schema: Mapping[str, _F], key: str) -> Any:
    default = schema[key].default
    assert default is not _REQ, key
    return default


_JC = _STRENGTH.variants["johnson_cook"][0]
_WALL = _BOUNDARY.variants["rigid_wall"][0]


@dataclass(frozen=True)
class SceneSettings:
    name: str
    geometry: str          # "plane_strain" | "axisymmetric" (x = axial, y = radius)
    end_time: float        # s
    precision: str         # "float32" | "float64"
    device: str = _d(_SETTINGS, "device")
    cfl: float = _d(_SETTINGS, "cfl")
    time_stepping: str = _d(_SETTINGS, "time_stepping")
    gravity: tuple[float, float] = _d(_SETTINGS, "gravity")  # m/s^2


@dataclass(frozen=True)
class Physics:
    strength: bool = _d(_PHYSICS, "strength")
    thermal: bool = _d(_PHYSICS, "thermal")
    contact: str = _d(_PHYSICS, "contact")


@dataclass(frozen=True)
class Output:
    dir: str                           # resolved: "out/<scene name>" when not given
    every: float = _d(_OUTPUT, "every")
    fields: tuple[str, ...] = _d(_OUTPUT, "fields")
    format: str = _d(_OUTPUT, "format")
    history_every: float = _d(_OUTPUT, "history_every")   # resolved: end_time / 200 for 0 in the file
    checkpoint_every: float = _d(_OUTPUT, "checkpoint_every")
    dissipation: bool = _d(_OUTPUT, "dissipation")


@dataclass(frozen=True)
class Numerics:
    artificial_viscosity_linear: float = _d(_NUMERICS, "artificial_viscosity")["linear"]
    artificial_viscosity_quadratic: float = _d(_NUMERICS, "artificial_viscosity")["quadratic"]
    smoothing_length: float = _d(_NUMERICS, "smoothing_length")
    singular_guard: float = _d(_NUMERICS, "singular_guard")
    neighbour_skin: float = _d(_NUMERICS, "neighbour_skin")
    mesh_viscosity_linear: float = _d(_NUMERICS, "mesh_viscosity")["linear"]
    mesh_viscosity_quadratic: float = _d(_NUMERICS, "mesh_viscosity")["quadratic"]
    hourglass: float = _d(_NUMERICS, "hourglass")
    hourglass_stiffness: float = _d(_NUMERICS, "hourglass_stiffness")
    subzonal_pressure: float = _d(_NUMERICS, "subzonal_pressure")
    conduction_substeps: float = _d(_NUMERICS, "conduction_substeps")
    artificial_stress: float = _d(_NUMERICS, "artificial_stress")
    particle_shift: float = _d(_NUMERICS, "particle_shift")
    sph_inertia: str = _d(_NUMERICS, "sph_inertia")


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
    T_ref: float = _d(_JC, "T_ref")     # K
    T_melt: float = 0.0                # K
    eps_rate_ref: float = _d(_JC, "eps_rate_ref")  # 1/s
    T: tuple[float, ...] = ()          # K, strictly increasing (tabulated_temperature)
    yield_table: tuple[float, ...] = ()  # Pa at T (the TOML key "yield_stress" of a tabulated strength)


@dataclass(frozen=True)
class ThermalProps:
    specific_heat: float               # J/(kg K)
    conductivity: float | tuple = _d(_THERMAL.schema, "conductivity")  # W/(m K); (k_xx, k_xy, k_yy): anisotropic
    taylor_quinney: float = _d(_THERMAL.schema, "taylor_quinney")   # fraction of plastic work to heat


@dataclass(frozen=True)
class Bond:
    """[[contact]] bond: when a contact point bonds, and the traction that releases it."""
    tensile_strength: float            # Pa
    plastic_strain: float | None = None  # eps_bond (-); None: no strain criterion
    temperature: float | None = None   # T_bond (K); None: no temperature criterion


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
    source: str = _d(_MATERIAL, "source")    # free-text citation
    library: str = _d(_MATERIAL, "library")  # library entry it was built on, "" if none
    mixture: Mixture | None = None     # a mixture: density, moduli, eos, strength, thermal derived from it


@dataclass(frozen=True)
class Shape:
    type: str                          # "rectangle" | "disk" | "polygon" | "mesh"; 3d: "box" | "cylinder" | "sphere"
    origin: tuple[float, ...] = (0.0, 0.0)
    size: tuple[float, ...] = (0.0, 0.0)
    center: tuple[float, ...] = (0.0, 0.0)
    radius: float = 0.0
    vertices: tuple[tuple[float, float], ...] = ()   # counter-clockwise
    file: str = ""                     # mesh file, resolved against the scene file's folder
    base: tuple[float, ...] = ()       # cylinder: the centre of an end face
    axis: tuple[float, ...] = ()       # cylinder: unit axis from base
    length: float = 0.0                # cylinder: length along axis


@dataclass(frozen=True)
class Body:
    name: str
    material: str
    method: str                        # "sph" | "wilkins"
    shape: Shape
    spacing: float                     # m; 0.0 for a mesh shape given without spacing
    velocity: tuple[float, float] = _d(_BODY, "velocity")
    stress: tuple[float, float, float, float] = _d(_BODY, "stress")  # Pa, initial (sxx, syy, sxy, szz)
    temperature: float = _d(_BODY, "temperature")   # K
    mesh: str = _d(_BODY, "mesh")                   # Wilkins: "quad" | "triangle" | "polygon"


@dataclass(frozen=True)
class Boundary:
    type: str                          # "rigid_wall" | "fixed" | "symmetry"
    point: tuple[float, float] = (0.0, 0.0)
    normal: tuple[float, float] = (1.0, 0.0)   # unit
    friction: float = _d(_WALL, "friction")
    temperature: float | None = _d(_WALL, "temperature")
    conductance: float | None = _d(_WALL, "conductance")   # W/(m^2 K), with a wall temperature
    body: str = ""
    region: Shape | None = None
    velocity: tuple[float, float] | None = _d(_BOUNDARY.variants["fixed"][0], "velocity")
    name: str = _d(_BOUNDARY.common, "name")


@dataclass(frozen=True)
class InitialTemperature:
    body: str
    region: Shape                      # rectangle | disk | polygon
    temperature: float                 # K, the initial temperature of the body's elements inside the region
    name: str = _d(_INITIAL, "name")


@dataclass(frozen=True)
class Contact:
    bodies: tuple[str, str]            # the pair (two body names)
    friction: float = _d(_CONTACT, "friction")
    corner: str = _d(_CONTACT, "corner")
    master: str = _d(_CONTACT, "master")             # "" = the default rule (see warp_impact/contact.py)
    sph_mass: str = _d(_CONTACT, "sph_mass")
    sph_surface: str = _d(_CONTACT, "sph_surface")
    heat: str = _d(_CONTACT, "heat")                 # "" = perfect when both conduct (contact.py: heat_on)
    name: str = _d(_CONTACT, "name")
    normal: str = _d(_CONTACT, "normal")
    bond: Bond | None = None           # bonding contact (kernels/contact.py: bond_tie); None: off


@dataclass(frozen=True)
class Distribution:
    """A [[stream]] diameter or speed distribution (warp_impact/buildup.py: draw)."""
    type: str                          # "fixed" | "normal" | "lognormal"
    value: float = 0.0                 # fixed
    mean: float = 0.0                  # normal
    std: float = 0.0
    median: float = 0.0                # lognormal: exp(mu)
    sigma: float = 0.0                 # lognormal: std of ln
    min: float | None = None           # the cut (normal, lognormal)
    max: float | None = None


@dataclass(frozen=True)
class Stream:
    """[[stream]]: particles inserted one after another (warp_impact/buildup.py)."""
    count: int
    material: str
    spacing: float                     # m
    diameter: Distribution             # m
    speed: Distribution                # m/s
    x_range: tuple[float, float]       # m
    interval: float                    # s
    z_range: tuple[float, float] | None = None  # m; geometry = "3d" only
    name: str = _d(_STREAM, "name")
    method: str = _d(_STREAM, "method")
    angle: float = _d(_STREAM, "angle")
    seed: int = _d(_STREAM, "seed")
    start: float = _d(_STREAM, "start")
    gap: float | None = _d(_STREAM, "gap")        # m; None: two spacings
    temperature: float = _d(_STREAM, "temperature")
    bond: Bond | None = None
    friction: float = _d(_STREAM, "friction")
    normal: str = _d(_STREAM, "normal")
    deposit_cell: float | None = _d(_STREAM, "deposit_cell")  # m; None: half the spacing

    def arrival(self, k: int) -> float:
        """Particle k's insertion time (s)."""
        return self.start + k * self.interval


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
    streams: tuple[Stream, ...] = ()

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
    """The shape's area, or its volume for a 3D shape (elements = measure / spacing^dim)."""
    if shape.type == "box":
        return math.prod(shape.size)
    if shape.type == "cylinder":
        return math.pi * shape.radius * shape.radius * shape.length
    if shape.type == "sphere":
        return 4.0 / 3.0 * math.pi * shape.radius ** 3
    if shape.type == "rectangle":
        return shape.size[0] * shape.size[1]
    if shape.type == "disk":
        return math.pi * shape.radius * shape.radius  # inf, not OverflowError, for absurd radii
    v = shape.vertices
    return 0.5 * abs(sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(v, v[1:] + v[:1])))


def _spacing_limit(shape: Shape) -> tuple[float, str]:
    if shape.type == "box":
        return min(shape.size) / 2, "min(shape.size)/2"
    if shape.type == "cylinder":
        return min(shape.radius, shape.length) / 2, "min(shape.radius, shape.length)/2"
    if shape.type == "sphere":
        return shape.radius / 2, "shape.radius/2"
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


def _signed_distances(shape: Shape, point, normal) -> list[float]:
    """The signed distances to a line (point, unit normal) of what bounds a shape's side: corners, vertices,
    the disk's nearest and farthest points, a mesh file's nodes."""
    def g(q):
        return sum((a - b) * c for a, b, c in zip(q, point, normal))
    if shape.type == "box":
        return [g([o + (k >> a & 1) * d for a, (o, d) in enumerate(zip(shape.origin, shape.size))]) for k in range(8)]
    if shape.type == "sphere":
        return [g(shape.center) - shape.radius, g(shape.center) + shape.radius]
    if shape.type == "cylinder":  # the end disks' nearest and farthest points
        na = sum(a * b for a, b in zip(normal, shape.axis))
        r = shape.radius * math.sqrt(max(0.0, 1.0 - na * na))
        ends = [g(shape.base), g(shape.base) + shape.length * na]
        return [e + sgn * r for e in ends for sgn in (-1.0, 1.0)]
    if shape.type == "rectangle":
        (x, y), (w, h) = shape.origin, shape.size
        return [g((x, y)), g((x + w, y)), g((x, y + h)), g((x + w, y + h))]
    if shape.type == "disk":
        return [g(shape.center) - shape.radius, g(shape.center) + shape.radius]
    if shape.type == "polygon":
        return [g(q) for q in shape.vertices]
    import meshio  # a mesh file: its nodes (read here only for a symmetry line)

    return [g(q) for q in meshio.read(shape.file).points[:, :len(point)]]


def _check_symmetry(b: Boundary, boundaries, bodies: Mapping[str, Body], physics, conduction: bool) -> None:
    """A symmetry line (stages/symmetry.py): one per scene, every body on the side its normal points to (a
    half model), and only with the effects its mirror particles take part in."""
    if any(o.type == "symmetry" for o in boundaries):
        raise _Bad("one symmetry line per scene (the corner of two mirror lines is not available yet)",
                   kind="text", path=("type",))
    for body in bodies.values():
        d = _signed_distances(body.shape, b.point, b.normal)
        tol = 1e-9 * max(body.spacing, max(d) - min(d))  # round-off of a boundary on the line
        if min(d) < -tol:
            where = (f'the line cuts through body "{body.name}"' if max(d) > tol else
                     f'body "{body.name}" lies behind the line')
            raise _Bad(f"{where}: every body must lie on the side its normal points to (a half model, its cut "
                       "edge on the line)", kind="text", path=("normal",))
    if physics.contact != "off" and len(bodies) > 1:
        raise _Bad('one body, or [physics] contact = "off" (contact with a symmetry line is not available yet: '
                   "its mirror particles and sliding nodes do not enter the contact passes)", kind="text",
                   path=("type",))
    sph = [n for n, body in bodies.items() if body.method == "sph"]
    if conduction and sph:
        raise _Bad(f'no heat conduction with SPH bodies (body "{sph[0]}"): the mirror particles do not enter the '
                   "conduction sums yet (a Wilkins body conducts: its cut edge on the line is adiabatic, as the "
                   "symmetry asks)", kind="text", path=("type",))


# strength models whose flow stress depends on temperature (validation and physics.features read it)
TEMPERATURE_DEPENDENT = frozenset({"johnson_cook", "tabulated_temperature"})


def temperature_dependent(m: Material, materials: Mapping[str, Material]) -> bool:
    """Whether a material's yield depends on temperature (a mixture's: any component's)."""
    if m.mixture is not None and len(m.mixture.components) > 1:
        return any(materials[c].strength.type in TEMPERATURE_DEPENDENT for c in m.mixture.components)
    return m.strength.type in TEMPERATURE_DEPENDENT


def heat_conducts(thermal: bool, used: Sequence[Material]) -> bool:
    """Whether heat conducts in a run: [physics] thermal and some material of a body with conductivity > 0."""
    return bool(thermal) and any(conductivity_scalar(m.thermal) > 0 for m in used)


def _check_bond(c: Contact, bodies: Mapping[str, Body], physics) -> None:
    """A bond ties slave SPH particles to a master surface in one kinematic pass (kernels/contact.py: bond_tie):
    the SPH particle's plastic strain and temperature are its criterion; a mesh node has neither."""
    if c.normal == "penalty":
        raise _Bad('no bond with normal = "penalty" (the bond ties the kinematic correction\'s contact points)',
                   kind="text", path=("bond",))
    methods = {n: bodies[n].method for n in c.bodies}
    a, b = c.bodies
    if c.master:
        slave = b if c.master == a else a
    elif methods[a] != methods[b]:
        slave = a if methods[a] == "sph" else b  # SPH against a mesh: the mesh is master
    else:
        raise _Bad("a master (a bond needs one pass with SPH slaves; a symmetric pair has two)", kind="text",
                   path=("bond",))
    if methods[slave] != "sph":
        raise _Bad(f"SPH slave particles (body {slave!r}, the slave of this pair, has method = "
                   f'"{methods[slave]}": a bond tests the slave particles\' plastic strain and temperature)',
                   kind="text", path=("bond",))
    if c.bond.temperature is not None and not physics.thermal:
        raise _Bad("[physics] thermal = true for a temperature criterion (else the temperature does not change)",
                   kind="text", path=("bond", "temperature"))


def _streams(raw, source, settings, physics, output, materials, bodies, boundaries) -> tuple:
    """The [[stream]] entries (at most one), checked against the rest of the scene: what the insertion
    (warp_impact/buildup.py) cannot do is refused here."""
    out = []
    for i, entry in enumerate(_array(raw, "stream", source)):
        with _at(source, _label("stream", entry, i)):
            if i > 0:
                raise _Bad("one [[stream]] per scene (several streams are not implemented)", kind="text",
                           path=("count",))
            st = Stream(**_fields(entry, _STREAM))
            if st.material not in materials:
                raise _Bad("the name of a [[material]]: " + ", ".join(materials), st.material, path=("material",))
            in_3d = settings.geometry == "3d"
            if in_3d and st.z_range is None:
                raise _Bad('a z_range with geometry = "3d" (the second lateral range of the centres, m)',
                           kind="missing", path=("z_range",))
            if not in_3d and st.z_range is not None:
                raise _Bad('no z_range outside geometry = "3d" (a plane-strain particle is a cylinder along z)',
                           list(st.z_range), path=("z_range",))
            if in_3d and st.normal != "penalty":
                raise _Bad(f'"penalty" with geometry = "3d" (the kinematic contact, the default, and so its bond '
                           f"are {NOT_3D}: in 3D the particles meet through the conservative pair springs)",
                           st.normal, path=("normal",))
            if in_3d and (st.bond is not None or st.friction > 0):
                raise _Bad(f"no {'bond' if st.bond is not None else 'friction'} with geometry = \"3d\" (the bonding "
                           f"contact and friction need the kinematic contact, {NOT_3D})", kind="text",
                           path=("bond" if st.bond is not None else "friction",))
            if in_3d:
                conducts = heat_conducts(physics.thermal, [materials[st.material]])
                _check_3d_material(source, st.material, materials[st.material], conducts)
                if conducts:  # its generated pairs would carry heat across the contact, which is 2D only
                    with _at(source, f'[[material]] "{st.material}"'):
                        raise _Bad(f'0, or [physics] thermal = false (heat across a 3D stream\'s contacts is '
                                   f"{NOT_3D}; plastic and viscous heating without conduction is available)",
                                   kind="text", path=("thermal", "conductivity"))
            if settings.geometry not in ("plane_strain", "3d"):
                raise _Bad('a stream in plane_strain or "3d" geometry (a particle off the axis would be a ring)',
                           kind="text", path=("count",))
            if physics.contact == "off":
                raise _Bad('[physics] contact on: the particles land through contact', kind="text", path=("count",))
            if any(settings.gravity):
                raise _Bad("no [scene] gravity with a stream (the momentum balance of particles inserted later is "
                           "not implemented)", kind="text", path=("count",))
            if settings.time_stepping != "global":
                raise _Bad('[scene] time_stepping = "global" with a stream (insertion rebuilds the step)',
                           kind="text", path=("count",))
            if output.checkpoint_every > 0:
                raise _Bad("[output] checkpoint_every = 0 with a stream (a restart of a stream is not implemented: "
                           "its bodies change at each insertion)", kind="text", path=("count",))
            if any(b.type == "symmetry" for b in boundaries):
                raise _Bad("no symmetry plane with a stream (the particles' random lateral draws are not "
                           "mirror-symmetric: a half model would be the half of no full run)" if in_3d else
                           "no symmetry line with a stream (it allows no contact between bodies)", kind="text",
                           path=("count",))
            for key in ("diameter", "speed"):
                d = getattr(st, key)
                if d.type != "fixed" and d.min is None:
                    raise _Bad("min and max of a normal or lognormal distribution", kind="missing",
                               path=(key, "min"))
            d_min = st.diameter.value if st.diameter.type == "fixed" else st.diameter.min
            if st.spacing > d_min / 4:
                raise _Bad(f"at most the smallest diameter / 4 = {d_min / 4:g} m (two particles across the radius)",
                           st.spacing, path=("spacing",))
            clash = sorted(set(bodies) & {f"{st.name}{k}" for k in range(st.count)})
            if clash:
                raise _Bad(f"a prefix whose particle names ({st.name}0 .. {st.name}{st.count - 1}) no [[body]] has "
                           f"(body {clash[0]!r})", st.name, path=("name",))
            last = st.arrival(st.count - 1)
            if settings.end_time < last:
                raise _Bad(f"an end_time at or after the last arrival, start + (count - 1) interval = {last:g} s "
                           f"([scene] end_time = {settings.end_time:g} s)", st.interval, path=("interval",))
            if st.normal == "penalty" and (st.bond is not None or st.friction > 0):
                raise _Bad('no bond and no friction with normal = "penalty" (the bond ties the kinematic '
                           "correction's contact points; the springs are frictionless)", kind="text",
                           path=("bond" if st.bond is not None else "friction",))
            if st.bond is not None and st.bond.temperature is not None and not physics.thermal:
                raise _Bad("[physics] thermal = true for a temperature criterion (else the temperature does not "
                           "change)", kind="text", path=("bond", "temperature"))
            out.append(st)
    return tuple(out)


def _check_dissipation(source, settings, numerics, bodies, boundaries) -> None:
    """[output] dissipation: what its measurement (kernels/ledger.py, the SPH integrate's walls) covers."""
    with _at(source, "[output]"):
        why = ("SPH bodies only (the mesh nodes' share is not measured yet)"
               if any(b.method != "sph" for b in bodies.values()) else
               f"geometry plane_strain or axisymmetric (it is {NOT_3D})" if settings.geometry == "3d" else
               '[numerics] sph_inertia = "carried"' if numerics.sph_inertia != "carried" else
               "frictionless walls (a wall's friction heat is already internal energy)"
               if any(b.type == "rigid_wall" and b.friction > 0 for b in boundaries) else None)
        if why:
            raise _Bad(f"false, or {why}", True, path=("dissipation",))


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
                           "(docs/methods.md: mixture materials)", kind="text", path=(key,))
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
    sc = raw.get("scene")
    token = _DIM.set(3 if isinstance(sc, Mapping) and sc.get("geometry") == "3d" else 2)
    try:
        return _parse_scene(raw, source, base_dir)
    finally:
        _DIM.reset(token)


NOT_3D = 'not available with geometry = "3d" yet'  # the refusals of a 3D scene (docs/methods.md: 3D)


def _check_body_dim(v: dict, dim: int) -> None:
    """A body's method, shape and stress against the scene's dimension."""
    shape = v["shape"]
    if dim == 2 and shape.type in SOLID_SHAPES:
        raise _Bad('rectangle, disk, polygon or mesh (box, cylinder and sphere need [scene] geometry = "3d")',
                   shape.type, path=("shape", "type"))
    if dim == 3:
        if v["method"] != "sph":
            raise _Bad(f'"sph" (mesh (Wilkins) bodies are {NOT_3D})', v["method"], path=("method",))
        if shape.type not in SOLID_SHAPES + ("mesh",):
            raise _Bad(f"box, cylinder, sphere or mesh (a volume mesh file; {shape.type} is a 2D shape)", shape.type,
                       path=("shape", "type"))
        if any(v["stress"]):
            raise _Bad(f"no initial stress (it is {NOT_3D})", list(v["stress"]), path=("stress",))


def _check_region_dim(region: Shape, dim: int) -> None:
    """A region of the scene's dimension: rectangle, disk or polygon in 2D; box, cylinder or sphere in 3D."""
    if (region.type in SOLID_SHAPES) != (dim == 3):
        want = ("box, cylinder or sphere" if dim == 3 else
                'rectangle, disk or polygon (box, cylinder and sphere need [scene] geometry = "3d")')
        raise _Bad(want, region.type, path=("region", "type"))


def _check_volume_mesh(v: dict, path: Path) -> None:
    """A 3D body's volume mesh file (geometry.volume_mesh_tets): readable, 3D cells of positive volume, a spacing
    that puts at least two lattice points across it and at most MAX_ELEMENTS in it."""
    import numpy as np

    from .geometry import tet_volumes, volume_mesh_tets

    try:
        tets = volume_mesh_tets(str(path))
    except ValueError as e:
        raise _Bad(str(e), str(path), path=("shape", "file")) from None
    except Exception as e:  # meshio's own errors: an unknown format, a truncated file
        raise _Bad(f"a volume mesh file meshio can read ({type(e).__name__}: {e})", str(path),
                   path=("shape", "file")) from None
    if v["spacing"] is None:
        raise _Bad("the lattice spacing of a 3D mesh shape (m): the mesh's cells are filled with a cubic lattice",
                   kind="missing", path=("spacing",))
    ext = tets.reshape(-1, 3).max(axis=0) - tets.reshape(-1, 3).min(axis=0)
    if v["spacing"] > ext.min() / 2:
        raise _Bad(f"at most half the smallest side of the mesh's bounding box = {ext.min() / 2:g} m", v["spacing"],
                   path=("spacing",))
    n = float(np.abs(tet_volumes(tets)).sum()) / v["spacing"] ** 3
    if n > MAX_ELEMENTS:
        raise _Bad(f"a larger spacing (the body would have {n:.3g} particles, at most {MAX_ELEMENTS:.0e})",
                   v["spacing"], path=("spacing",))


def _check_symmetry_3d(b: Boundary, boundaries, bodies: Mapping[str, Body]) -> None:
    """Symmetry planes of a 3D scene: at most three, mutually orthogonal (a half, quarter or eighth model). A
    plane may cut a body (its particles on the normal's side are kept: geometry.particles_for_solid); a body
    wholly behind one is refused."""
    planes = [o for o in boundaries if o.type == "symmetry"]
    if len(planes) >= 3:
        raise _Bad("at most three symmetry planes", kind="text", path=("type",))
    for o in planes:
        if abs(sum(a * c for a, c in zip(o.normal, b.normal))) > 1e-12:
            raise _Bad("a normal orthogonal to the other symmetry planes' (the mirror images of orthogonal planes "
                       "commute)", list(b.normal), path=("normal",))
    for body in bodies.values():
        d = _signed_distances(body.shape, b.point, b.normal)
        if max(d) <= 1e-9 * max(body.spacing, max(d) - min(d)):
            raise _Bad(f'body "{body.name}" lies behind the plane: the model is the part on the side its normal '
                       "points to", kind="text", path=("normal",))


def _check_3d_material(source: str, name: str, m, conduction: bool) -> None:
    """A material of a 3D scene (a body's or a [[stream]]'s)."""
    with _at(source, f'[[material]] "{name}"'):
        if m.mixture is not None:
            raise _Bad(f"a pure material (mixtures are {NOT_3D})", kind="text", path=("mixture",))
        if conduction and conductivity_tensor(m.thermal) is not None:
            raise _Bad(f"a scalar (anisotropic conductivities are {NOT_3D})", list(m.thermal.conductivity),
                       path=("thermal", "conductivity"))


def _check_3d(source: str, physics, numerics, materials, used, bodies, boundaries, contacts, initial,
              conduction: bool) -> None:
    """What geometry = "3d" does not do yet is refused here (docs/methods.md: 3D)."""
    in_contact = physics.contact != "off" and len(bodies) > 1
    if in_contact:  # every pair a penalty pair (kernels/contact3d.py; the kinematic correction is 2D only)
        names = list(bodies)
        given = {frozenset(c.bodies) for c in contacts}  # their normal is checked below
        for a in range(len(names)):
            for b in range(a + 1, len(names)):
                if frozenset((names[a], names[b])) not in given and physics.contact != "listed":
                    with _at(source, "[physics]"):
                        raise _Bad(f'"off", or a [[contact]] with normal = "penalty" for bodies "{names[a]}" and '
                                   f'"{names[b]}" (in 3D bodies touch through the penalty pair forces only; the '
                                   f"kinematic correction is {NOT_3D})", physics.contact, path=("contact",))
    with _at(source, "[numerics]"):
        for key, off in (("sph_inertia", "carried"),):
            if getattr(numerics, key) != off:
                raise _Bad(f"{off!r} (the {key.replace('_', ' ')} is {NOT_3D})", getattr(numerics, key),
                           path=(key,))
    for name in used:
        _check_3d_material(source, name, materials[name], conduction)
    for i, b in enumerate(boundaries):
        with _at(source, _label("boundary", {"name": b.name}, i)):
            if b.type == "rigid_wall" and b.friction > 0:
                raise _Bad(f"0 (wall friction is {NOT_3D})", b.friction, path=("friction",))
            if b.type == "rigid_wall" and b.temperature is not None:
                raise _Bad(f"no temperature (a wall's heat exchange is {NOT_3D})", b.temperature,
                           path=("temperature",))
            if b.type == "symmetry" and conduction:
                raise _Bad("no symmetry plane with heat conduction (the mirror particles do not enter the conduction "
                           "sums yet; as in 2D)", kind="text", path=("type",))
    for i, c in enumerate(contacts):
        with _at(source, _label("contact", {"name": c.name}, i)):
            if c.normal != "penalty":
                raise _Bad(f'"penalty" (the kinematic correction of velocities and positions is {NOT_3D}: set '
                           'normal = "penalty" for a conservative pair force)', c.normal, path=("normal",))
            both = all(conductivity_scalar(materials[bodies[n].material].thermal) > 0 for n in c.bodies)
            if c.heat == "perfect" or (not c.heat and physics.thermal and both):  # unset: "perfect" where both conduct
                raise _Bad(f'"none" (heat across contacts is {NOT_3D})', c.heat or "unset (perfect: both conduct)",
                           path=("heat",))


def _parse_scene(raw: dict, source: str, base_dir) -> Scene:
    dim = _DIM.get()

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
    if dim == 3 and len(tables["scene"]["gravity"]) == 2:  # the default
        tables["scene"]["gravity"] = (0.0, 0.0, 0.0)
    settings = SceneSettings(**tables["scene"])
    if settings.geometry == "axisymmetric" and settings.gravity[1] != 0.0:
        with _at(source, "[scene]"):
            raise _Bad("[gx, 0] in axisymmetry (a body force on rings acts along the axis x only)",
                       list(settings.gravity), path=("gravity",))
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
            if dim == 3 and len(v["velocity"]) == 2:  # the default
                v["velocity"] = (0.0, 0.0, 0.0)
            _check_body_dim(v, dim)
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
                if dim == 3:  # a volume mesh filled with a lattice: the spacing is the lattice's
                    _check_volume_mesh(v, p)
                v["spacing"] = 0.0 if v["spacing"] is None else v["spacing"]
            else:
                if v["spacing"] is None:
                    raise _Bad(_BODY["spacing"].check.desc, kind="missing", path=("spacing",))
                limit, how = _spacing_limit(shape)
                if v["spacing"] > limit:
                    raise _Bad(f"at most {how} = {limit:g} m (at least two particles or cells across the body)",
                               v["spacing"], path=("spacing",))
                area = _shape_area(shape)
                if area / v["spacing"] ** dim > MAX_ELEMENTS:
                    raise _Bad(f"at least {(area / MAX_ELEMENTS) ** (1 / dim):.3g} m (the body would have "
                               f"{area / v['spacing'] ** dim:.3g} particles or cells, at most {MAX_ELEMENTS:.0e})",
                               v["spacing"], path=("spacing",))
                if settings.geometry == "axisymmetric":
                    _check_axisymmetric(shape)
            if any(v["stress"]):
                _check_initial_stress(v["stress"], materials[v["material"]], physics.strength)
            bodies[v["name"]] = Body(**v)
        if v["material"] not in used:
            used.append(v["material"])

    if physics.thermal:
        for name in used:
            if materials[name].thermal is None:
                with _at(source, f'[[material]] "{name}"'):
                    raise _Bad(f"{_THERMAL.desc} (required because [physics] thermal = true)",
                               kind="missing", path=("thermal",))
    # what the run will build (warp_impact/physics.py: features computes the same from the Scene)
    conduction = heat_conducts(physics.thermal, [materials[n] for n in used])
    temperature_field = physics.thermal or any(temperature_dependent(materials[n], materials) for n in used)
    if settings.time_stepping == "local" and not any(b.method == "wilkins" for b in bodies.values()):
        with _at(source, "[scene]"):  # levels are the cells' (SPH particles advance on the base step)
            raise _Bad('"global" without a Wilkins body ("local" steps give Wilkins cells steps of their own; '
                       "SPH particles take the base step)", settings.time_stepping, path=("time_stepping",))
    boundaries: list[Boundary] = []
    for i, entry in enumerate(_array(raw, "boundary", source)):
        with _at(source, _label("boundary", entry, i)):
            b = _BOUNDARY(entry)
            if b.name and any(o.name == b.name for o in boundaries):
                raise _Bad("a name not used by another [[boundary]]", b.name, path=("name",))
            if b.type == "fixed" and b.body not in bodies:
                raise _Bad("the name of a [[body]]: " + ", ".join(bodies), b.body, path=("body",))
            if b.type == "fixed":
                _check_region_dim(b.region, dim)
            if b.type == "symmetry" and settings.geometry == "axisymmetric":
                raise _Bad('"symmetry" needs plane_strain geometry (in axisymmetry the axis y = 0 is '
                           "the symmetry line already)", kind="text", path=("type",))
            if b.type == "symmetry" and dim == 3:
                _check_symmetry_3d(b, boundaries, bodies)
            elif b.type == "symmetry":
                _check_symmetry(b, boundaries, bodies, physics, conduction)
            if b.type == "fixed" and b.temperature is not None and not conduction:
                raise _Bad('a held temperature needs heat conduction: [physics] thermal = true and a material with '
                           "thermal.conductivity > 0", kind="text", path=("temperature",))
            if b.type == "rigid_wall" and (b.temperature is None) != (b.conductance is None):
                key = "conductance" if b.conductance is None else "temperature"
                raise _Bad(f"a wall temperature and its conductance together (no {key} given)", kind="text",
                           path=(key,))
            if b.type == "rigid_wall" and b.temperature is not None and not conduction:
                raise _Bad("a wall temperature needs heat conduction: [physics] thermal = true and a material with "
                           "thermal.conductivity > 0", kind="text", path=("temperature",))
            boundaries.append(b)
    if settings.time_stepping == "local" and any(b.type == "rigid_wall" and b.temperature is not None
                                                 for b in boundaries):
        with _at(source, "[scene]"):  # a cell skips the conduction substeps where no face of its is due
            raise _Bad('"global" with a wall temperature (local steps do not exchange heat with walls yet)',
                       settings.time_stepping, path=("time_stepping",))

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
                if settings.cfl > PENALTY_MESH_CFL and any(bodies[n].method == "wilkins" for n in c.bodies):
                    raise _Bad(f'"kinematic", or [scene] cfl <= {PENALTY_MESH_CFL} (the node springs of normal = '
                               f'"penalty" with a mesh body are stable to cfl {PENALTY_MESH_CFL}: docs/methods.md, '
                               f'penalty contact; cfl is {settings.cfl})', c.normal, path=("normal",))
                if c.friction > 0:
                    raise _Bad('0 with normal = "penalty" (its pair forces are frictionless; friction is the '
                               'kinematic contact\'s)', c.friction, path=("friction",))
                for key in _PENALTY_REFUSES:
                    if isinstance(entry, Mapping) and key in entry:
                        raise _Bad(f'no {key} with normal = "penalty" (it sets the kinematic correction; a penalty '
                                   "pair is symmetric and acts between the particles' disks with their carried masses)",
                                   kind="text", path=(key,))
            if c.bond is not None:
                _check_bond(c, bodies, physics)
            if c.heat == "perfect":
                ths = [materials[bodies[n].material].thermal for n in c.bodies]
                if not physics.thermal or any(conductivity_scalar(t) <= 0 for t in ths):
                    raise _Bad('"none", or "perfect" with [physics] thermal = true and thermal.conductivity > 0 '
                               "in both bodies' materials", c.heat, path=("heat",))
            contacts.append(c)
    if physics.thermal and physics.contact != "off":  # an anisotropic conductivity does not cross contacts
        for name, body in bodies.items():
            th = materials[body.material].thermal
            if conductivity_tensor(th) is None:
                continue
            for other in bodies:
                c = next((c for c in contacts if set(c.bodies) == {name, other}), None)
                heat = c.heat if c is not None else ""
                th2 = materials[bodies[other].material].thermal
                if other != name and (heat == "perfect" or (heat == "" and conductivity_scalar(th2) > 0)):
                    with _at(source, f'[[material]] "{body.material}"'):
                        raise _Bad(f'a scalar conductivity: a tensor does not cross contacts yet (body "{name}" '
                                   f'touches "{other}"; set heat = "none" in their [[contact]])', kind="text",
                                   path=("thermal", "conductivity"))

    initial: list[InitialTemperature] = []
    for i, entry in enumerate(_array(raw, "initial", source)):
        with _at(source, _label("initial", entry, i)):
            v = _fields(entry, _INITIAL)
            if v["body"] not in bodies:
                raise _Bad("the name of a [[body]]: " + ", ".join(bodies), v["body"], path=("body",))
            if not temperature_field:
                raise _Bad("[[initial]] temperatures need a temperature field: [physics] thermal = true or a "
                           "temperature-dependent strength (johnson_cook, tabulated_temperature)", kind="text",
                           path=("temperature",))
            _check_region_dim(v["region"], dim)
            initial.append(InitialTemperature(**v))
    if dim == 3:
        _check_3d(source, physics, numerics, materials, used, bodies, boundaries, contacts, initial, conduction)

    if output.dissipation:
        _check_dissipation(source, settings, numerics, bodies, boundaries)
    streams = _streams(raw, source, settings, physics, output, materials, bodies, boundaries)
    return Scene(source=source, scene=settings, physics=physics, output=output, numerics=numerics,
                 materials=tuple(materials.values()), bodies=tuple(bodies.values()), boundaries=tuple(boundaries),
                 contacts=tuple(contacts), initial=tuple(initial), streams=streams)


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
artificial_viscosity = { linear = 0.5, quadratic = 1.0 }   # pairwise (Monaghan), with a shear switch; docs/methods.md: artificial viscosity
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
