"""Input fuzzing: mutated scene files and mesh files through the CLI, in process (warp_impact.cli.main).

Every input is either refused with exit code 2 and ONE line on stderr naming the scene file (or the mesh
file), or valid; never a traceback, and a refused input never reaches a kernel: wp.launch, the solver's
step and prime are patched to raise `Launched`, so an input that gets that far counts as "valid", and a
mutation that must be refused (an unknown or misspelt key, a missing required key, a value of another type)
fails the test if it gets there.

Examples: 100 per test (200 in all) by default (derandomized, a few seconds); WARP_IMPACT_FUZZ_EXAMPLES=20000 for a big
run (random seeds).
"""

import contextlib
import io
import itertools
import json
import math
import os
import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

import numpy as np
import pytest
import warp as wp

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from warp_impact import runner  # noqa: E402
from warp_impact.cli import main  # noqa: E402
from warp_impact.solver import Solver  # noqa: E402

from sph_scenes import BLOCK, WALL  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
N_EXAMPLES = int(os.environ.get("WARP_IMPACT_FUZZ_EXAMPLES", "100"))  # per test
BIG = "WARP_IMPACT_FUZZ_EXAMPLES" in os.environ
FUZZ = settings(max_examples=N_EXAMPLES, deadline=None, derandomize=not BIG, database=None,
                suppress_health_check=list(HealthCheck))
MAX_ELEMENTS = 20000  # valid scenes larger than this are not built here (it would only cost time)


class Launched(Exception):
    """The input got past every check: a kernel (or the step) was about to run."""


def _block(method, mesh="quad", geometry="plane_strain"):
    return BLOCK.format(name="fuzz", geometry=geometry, end_time=1e-6, precision="float64",
                        strength='{ type = "perfectly_plastic", yield_stress = 1e9 }', method=method, mesh=mesh,
                        ox=0.0, oy=0.0, lx=4e-3, ly=2e-3, spacing=0.5e-3, vx=-100.0, contact="auto") \
        + WALL.format(px=0.0, py=0.0, nx=1.0, ny=0.0)


def _gmsh(nx=4, ny=2, h=0.5e-3):
    """A small gmsh 2.2 ASCII file of quads (text, so that byte mutations stay meaningful)."""
    pts = [(i * h, j * h) for j in range(ny + 1) for i in range(nx + 1)]
    quads = [(j * (nx + 1) + i, j * (nx + 1) + i + 1, (j + 1) * (nx + 1) + i + 1, (j + 1) * (nx + 1) + i)
             for j in range(ny) for i in range(nx)]
    lines = ["$MeshFormat", "2.2 0 8", "$EndMeshFormat", "$Nodes", str(len(pts))]
    lines += [f"{k + 1} {x!r} {y!r} 0" for k, (x, y) in enumerate(pts)]
    lines += ["$EndNodes", "$Elements", str(len(quads))]
    lines += [f"{k + 1} 3 2 1 1 " + " ".join(str(n + 1) for n in q) for k, q in enumerate(quads)]
    lines += ["$EndElements", ""]
    return "\n".join(lines)


MESH_SCENE = _block("wilkins").replace(
    'shape = { type = "rectangle", origin = [0.0, 0.0], size = [0.004, 0.002] }', 'shape = { type = "mesh", file = "part.msh" }')
SEEDS = {
    "taylor": (ROOT / "scenarios" / "taylor_steel.toml").read_text(),
    "two_bodies": (ROOT / "scenarios" / "bars_rebound.toml").read_text()
    + '\n[[contact]]\nbodies = ["left", "right"]\nfriction = 0.1\ncorner = "study"\nmaster = "left"\n',  # noqa: E131
    "mixture": (ROOT / "scenarios" / "composite_particle.toml").read_text(),
    "sph_block": _block("sph"),
    "wilkins_polygon": _block("wilkins", "polygon", "axisymmetric"),
    "mesh_file": MESH_SCENE,
    "molten_drop": (ROOT / "scenarios" / "hard_molten_drop.toml").read_text(),  # heat, particle shift, contact
    "rings": _block("sph") + "\n[numerics]\nartificial_stress = 0.3\n",  # the numerics keys of the hard cases
    "penalty": (ROOT / "scenarios" / "hard_molten_drop.toml").read_text()
    + '\n[[contact]]\nbodies = ["p", "s"]\nnormal = "penalty"\n',  # the penalty contact (its refusals)
}
SEEDS["two_bodies"] += 'sph_surface = "disks"\n'  # an explicit SPH contact surface (its key is checked too)
assert 'type = "mesh"' in MESH_SCENE

# keys whose absence must be refused (a material's own keys not where it names a library entry)
REQUIRED = {("scene",), ("body",), ("scene", "name"), ("scene", "geometry"), ("scene", "end_time"),
            ("scene", "precision"), ("body", "*", "name"), ("body", "*", "material"), ("body", "*", "method"),
            ("body", "*", "shape"), ("body", "*", "shape", "type"), ("material", "*", "name"),
            ("material", "*", "density"), ("material", "*", "shear_modulus"), ("material", "*", "eos"),
            ("material", "*", "strength"), ("material", "*", "eos", "type"), ("material", "*", "strength", "type"),
            ("boundary", "*", "type"), ("boundary", "*", "point"), ("boundary", "*", "normal"),
            ("contact", "*", "bodies")}
# keys that take more than one kind of value
POLYMORPHIC = {("physics", "contact")}


# --------------------------------------------------------------------------- a small TOML writer

def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # JSON escapes are valid TOML basic-string escapes
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def to_toml(doc: dict) -> str:
    out = []
    for k, v in doc.items():  # top-level plain values first (a mutation may put one there)
        if not isinstance(v, dict) and not (isinstance(v, list) and v and all(isinstance(e, dict) for e in v)):
            out.append(f"{json.dumps(k)} = {_toml_value(v)}")
    for k, v in doc.items():
        if isinstance(v, dict):
            out.append(f"[{json.dumps(k)}]")
            out += [f"{json.dumps(a)} = {_toml_value(b)}" for a, b in v.items()]
        elif isinstance(v, list) and v and all(isinstance(e, dict) for e in v):
            for e in v:
                out.append(f"[[{json.dumps(k)}]]")
                out += [f"{json.dumps(a)} = {_toml_value(b)}" for a, b in e.items()]
    return "\n".join(out) + "\n"


def test_toml_writer_round_trips():
    for text in SEEDS.values():
        doc = tomllib.loads(text)
        assert tomllib.loads(to_toml(doc)) == doc


# --------------------------------------------------------------------------- mutations

def _paths(node, path=()):
    yield path, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, path + (i,))


def _schema_path(path):
    """('body', 0, 'shape', 'type') -> ('body', '*', 'shape', 'type')"""
    return tuple("*" if isinstance(p, int) and k == 1 else p for k, p in enumerate(path))


def _kind(v):
    return "number" if isinstance(v, (int, float)) and not isinstance(v, bool) else type(v).__name__


_strings = st.one_of(st.sampled_from(["", "float16", "cuda:7", "wilkins", "sph", "mesh", "elastic", "../x",
                                      "rigid_wall", "steel", "bar", "nan", "\n", "\x00", "é", "x" * 300]),
                     st.text(max_size=12))
_numbers = st.one_of(st.sampled_from([0, -1, -0.0, 1e-300, -1e-300, 1e300, -1e300, math.inf, -math.inf,
                                      math.nan, 2**63 - 1, -(2**63), 3, 0.5, 1.0, 1e9, 1e-9]),
                     st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6))
_scalars = st.one_of(_numbers, _strings, st.booleans())
_values = st.recursive(_scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                          st.dictionaries(st.sampled_from(["type", "x", "name"]),
                                                                          inner, max_size=3)), max_leaves=6)


def mutate(data, doc, taken):
    """Apply one random mutation in place, away from the paths already mutated (taken, updated); return True
    when the result must be refused."""
    def free(p):
        return not any(p[:len(t)] == t or t[:len(p)] == p for t in taken)
    paths = [(p, n) for p, n in list(_paths(doc))[1:] if free(p)]
    if not paths:
        return False
    path, node = data.draw(st.sampled_from(paths), label="path")
    taken.append(path)
    parent = doc
    for p in path[:-1]:
        parent = parent[p]
    key = path[-1]
    sp = _schema_path(path)
    op = data.draw(st.sampled_from(["delete", "retype", "number", "string", "unknown", "rename", "list", "dup"]),
                   label="op")
    if op == "dup" and isinstance(node, dict) and isinstance(parent, list):  # a second body, material, ...
        entry = json.loads(json.dumps(node))
        if data.draw(st.booleans(), label="rename copy") and "name" in entry:
            entry["name"] = str(entry["name"]) + "_2"
        parent.append(entry)
        taken.append(path[:-1])
        return entry.get("name") == node.get("name") and "name" in entry and path[0] != "boundary"
    if op == "delete":
        del parent[key]
        if isinstance(parent, list):
            return sp[:1] in {("body",)} and not parent  # deleting the only body
        library = path[0] == "material" and len(path) == 3 and "library" in parent  # the library fills it in
        return sp in REQUIRED and not library
    if op == "unknown" and isinstance(node, dict):
        new_key = data.draw(st.sampled_from(["zz_unknown", "spacingg", "Name", " "]), label="new key")
        if new_key in node:
            return False
        node[new_key] = 1
        taken.append(path + (new_key,))
        return True
    if op == "rename" and isinstance(parent, dict):
        new_key = str(key) + data.draw(st.sampled_from(["x", "_", "s", " "]), label="suffix")
        if new_key in parent:
            return False
        parent[new_key] = parent.pop(key)
        taken.append(path[:-1] + (new_key,))
        return True
    if op == "number" and _kind(node) == "number":
        parent[key] = data.draw(_numbers, label="number")
        return False
    if op == "string" and isinstance(node, str):
        parent[key] = data.draw(_strings, label="string")
        return False
    if op == "list" and isinstance(node, list) and node and not isinstance(node[0], dict):
        parent[key] = data.draw(st.one_of(st.just([]), st.just(node[:1]), st.just(node + node[:1]),
                                          st.lists(_scalars, max_size=4)), label="list")
        return False
    new = data.draw(_values, label="value")
    parent[key] = new
    if isinstance(parent, list) and sp[:1] in {("body",), ("material",), ("boundary",), ("contact",)} and len(sp) == 2:
        return not isinstance(new, dict)  # an array-of-tables entry that is not a table
    return _kind(new) != _kind(node) and sp not in POLYMORPHIC and not (
        isinstance(node, list) and isinstance(new, list))


def mutate_text(data, text):
    """Break the TOML text itself: cut it, drop or insert characters."""
    op = data.draw(st.sampled_from(["cut", "drop", "insert", "dup_table"]), label="text op")
    i = data.draw(st.integers(0, max(0, len(text) - 1)), label="position")
    if op == "cut":
        return text[:i]
    if op == "drop":
        return text[:i] + text[i + data.draw(st.integers(1, 20)):]
    if op == "insert":
        return text[:i] + data.draw(st.text(alphabet='[]{}="\',.#\n\\ 0e-+x\x00\x7f', min_size=1, max_size=4)) + text[i:]
    return text + "\n[scene]\nname = \"again\"\n"


def mutate_mesh(data, text):
    op = data.draw(st.sampled_from(["cut", "number", "node_ref", "bytes", "empty", "cell_type", "dup_node"]),
                   label="mesh op")
    lines = text.split("\n")
    if op == "cut":
        return text[:data.draw(st.integers(0, len(text)))]
    if op == "empty":
        return ""
    if op == "bytes":
        return data.draw(st.binary(max_size=64)).decode("latin-1")
    nodes = [k for k, ln in enumerate(lines) if ln.count(" ") == 3 and not ln.startswith("$")]
    elems = [k for k, ln in enumerate(lines) if ln.count(" ") == 8]
    if op == "number":
        k = data.draw(st.sampled_from(nodes))
        f = lines[k].split()
        f[data.draw(st.integers(1, 3))] = data.draw(st.sampled_from(["nan", "inf", "-1e300", "1e300", "0", "-0.001", "x"]))
        lines[k] = " ".join(f)
    elif op == "node_ref":
        k = data.draw(st.sampled_from(elems))
        f = lines[k].split()
        f[data.draw(st.integers(5, 8))] = str(data.draw(st.sampled_from([0, -1, 10**6, 1, 2])))
        lines[k] = " ".join(f)
    elif op == "cell_type":
        k = data.draw(st.sampled_from(elems))
        f = lines[k].split()
        f[1] = str(data.draw(st.sampled_from([1, 2, 4, 5, 15, 99])))
        lines[k] = " ".join(f)
    else:  # a node moved onto another: a zero-area / non-simple cell
        a, b = data.draw(st.sampled_from(nodes)), data.draw(st.sampled_from(nodes))
        lines[a] = lines[a].split()[0] + " " + " ".join(lines[b].split()[1:])
    return "\n".join(lines)


# --------------------------------------------------------------------------- the harness

@pytest.fixture(scope="module")
def harness(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz")
    mp = pytest.MonkeyPatch()

    def launched(*a, **k):
        raise Launched

    mp.setattr(wp, "launch", launched)
    mp.setattr(wp, "capture_launch", launched)
    mp.setattr(Solver, "prime", launched)
    mp.setattr(Solver, "step", launched)
    real_init = Solver.__init__

    def init(self, scene, *a, **k):
        n = 0.0
        for b in scene.bodies:
            s, sh = b.spacing, b.shape
            if sh.type == "mesh" or not s:
                continue
            area = (sh.size[0] * sh.size[1] if sh.type == "rectangle" else math.pi * sh.radius**2
                    if sh.type == "disk" else 0.5 * abs(sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1)
                                                            in zip(sh.vertices, sh.vertices[1:] + sh.vertices[:1]))))
            n += area / s / s
        if n > MAX_ELEMENTS:
            raise Launched  # valid and large: building it would only cost time
        real_init(self, scene, *a, **k)

    mp.setattr(Solver, "__init__", init)
    counter = itertools.count()
    stats = {"refused": 0, "valid": 0}

    def run(text, mesh_text=None):
        d = root / f"case{next(counter)}"
        d.mkdir()
        path = d / "scene.toml"
        path.write_text(text, encoding="utf-8", errors="surrogateescape")
        if mesh_text is not None:
            (d / "part.msh").write_text(mesh_text, encoding="latin-1", errors="replace")
        err, out = io.StringIO(), io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                rc = main(["run", str(path), "--out", str(d / "out"), "--device", "cpu", "--quiet"])
            except Launched:
                stats["valid"] += 1
                return "valid", ""
        stats["refused"] += 1
        return rc, err.getvalue(), path

    yield run, stats
    mp.undo()
    print(f"\nfuzz: {stats}")


def check_refused(result, must_refuse, mesh=False):
    if result[0] == "valid":
        assert not must_refuse, "a mutation that must be refused reached the solver"
        return
    rc, err, path = result
    assert rc == 2, (rc, err)
    lines = err.strip("\n").split("\n")
    assert len(lines) == 1 and lines[0].startswith("warp-impact: "), err
    assert str(path) in err or (mesh and "part.msh" in err), err


@FUZZ
@given(data=st.data())
def test_mutated_scenes_are_refused_cleanly(harness, data):
    run, _ = harness
    seed = data.draw(st.sampled_from(sorted(SEEDS)), label="seed")
    doc = tomllib.loads(SEEDS[seed])
    must, taken = False, []
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        must |= mutate(data, doc, taken)
    text = to_toml(doc)
    check_refused(run(text, _gmsh() if seed == "mesh_file" else None), must, mesh=seed == "mesh_file")


@FUZZ
@given(data=st.data())
def test_broken_toml_and_mesh_files_are_refused_cleanly(harness, data):
    run, _ = harness
    if data.draw(st.booleans(), label="mesh"):
        result = run(MESH_SCENE, mutate_mesh(data, _gmsh()))
        check_refused(result, False, mesh=True)
    else:
        seed = data.draw(st.sampled_from(sorted(SEEDS)), label="seed")
        check_refused(run(mutate_text(data, SEEDS[seed]), _gmsh() if seed == "mesh_file" else None), False,
                      mesh=seed == "mesh_file")


# Found by the big run (WARP_IMPACT_FUZZ_EXAMPLES=20000): Python's float ** 2 raises OverflowError past
# 1.34e154 where a product gives inf (a traceback, once, in the scene check and the bulk modulus); and deleting a
# library material's own key, which the library fills in (the harness thought it must be refused).
FOUND = [("mixture", ("body", 0, "shape", "radius"), 1.3407807929942597e154),
         ("taylor", ("material", 0, "eos", "c0"), 1.3407807929942597e154),
         ("molten_drop", ("material", 0, "strength"), None)]


@pytest.mark.parametrize("seed,path,value", FOUND)
def test_inputs_found_by_the_big_run(harness, seed, path, value):
    run, _ = harness
    doc = tomllib.loads(SEEDS[seed])
    node = doc
    for p in path[:-1]:
        node = node[p]
    if value is None:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    check_refused(run(to_toml(doc)), False)


def test_seeds_are_valid(harness):
    run, _ = harness
    for name, text in SEEDS.items():
        assert run(text, _gmsh() if name == "mesh_file" else None)[0] == "valid", name


def test_output_dir_is_never_overwritten_without_force(tmp_path):
    """Each result file (or frames/) of an earlier run makes --out refuse without --force; --force clears them."""
    for name in runner.RESULT_FILES + ("frames/",):
        d = tmp_path / name.strip("/").replace(".", "_")
        (d / "frames").mkdir(parents=True) if name == "frames/" else (d.mkdir(), (d / name).write_text("old"))
        if name == "frames/":
            (d / "frames" / "particles_00000.vtp").write_text("old")
        with pytest.raises(runner.OutputExists, match=str(d).replace("\\", "\\\\") + ".*--force"):
            runner.prepare_out_dir(d, force=False)
        assert any(d.iterdir())
        runner.prepare_out_dir(d, force=True)
        assert not (d / name.strip("/")).exists() or not any((d / "frames").iterdir())
