"""What accuracy costs in time: error against wall time over methods, resolutions, precisions and options.

    python tools/accuracy_cost.py [--device cpu] [--problems taylor,wave,conduction] [--quick]
                                  [--out docs/accuracy_cost.json] [--png docs/accuracy_cost.png] [--markdown]
    python tools/accuracy_cost.py --plot docs/accuracy_cost.json --png docs/accuracy_cost.png --markdown

Three problems, each with an error measured against a reference that does not come from this code:
  taylor      the study's steel Taylor test at 252 m/s (scenarios/taylor_steel.toml, axisymmetric, 80 us):
              |final length / 19.76 mm - 1| (experiment, Wilkins & Guinan 1973);
  wave        a steel bar (40 x 2 mm, plane strain, between two frictionless walls) hitting a wall at 1 m/s:
              |measured front speed / sqrt((K + 4G/3) / rho) - 1| (uniaxial strain, elastic);
  conduction  a Gaussian hot spot (sigma0 = 6 um, plane strain) diffusing to 1.25 t0, t0 = sigma0^2 / (2 alpha):
              max |T - T_exact| / dT (the analytic 2D solution).
Variants: method (corrected SPH; Wilkins on quads, triangles, polygons), a resolution ladder, float32 / float64,
global / local time steps (Wilkins), thermal on / off (Taylor; the error then still measures the length). The
corrected SPH of this code has one force form (carried masses, eq. 1.34); effective masses only enter contacts,
which none of these problems has, so they are not a variant here.

Time: the stepping loop only (after ``Solver.prime()``, which compiles and loads the kernels), so that the
figure is what a long sweep pays per run; on the CPU the process's CPU time (Warp runs CPU kernels on the calling
thread; other jobs on the machine do not inflate it), on a GPU the wall time. Both are in the JSON. Prints one JSON document; --markdown adds the table of docs/performance.md;
--png draws error against wall time per problem with each problem's Pareto front (needs matplotlib).
"""

import argparse
import json
import math
import sys
import tempfile
import time

import numpy as np
import warp as wp

wp.config.quiet = True
if hasattr(wp, "LOG_WARNING"):
    wp.config.log_level = wp.LOG_WARNING

from warp_impact.runner import run_scene  # noqa: E402
import warp_impact as wi  # noqa: E402
from warp_impact.scene import load_scene  # noqa: E402
from warp_impact.solver import Solver  # noqa: E402

TAYLOR_EXPERIMENT = 19.76e-3  # m, 252 m/s (Wilkins & Guinan 1973, as quoted by the study)
TAYLOR_RADIUS = 3.81e-3

# wave and conduction: an elastic steel-like test material (K, G, rho as tests/test_sph_physics.py)
K_BULK, G_SHEAR, RHO, CP = 160.0e9, 80.0e9, 7800.0, 500.0
C_L = math.sqrt((K_BULK + 4.0 * G_SHEAR / 3.0) / RHO)
K_HEAT = 4.7e4  # W/(m K): a large diffusivity (0.012 m^2/s) so that 1.25 t0 is a few hundred steps
ALPHA = K_HEAT / (RHO * CP)
SIGMA0 = 6e-6
# On the CPU (one thread per process) the process's CPU time, which other jobs sharing the cores do not inflate;
# on a GPU the wall time (the host waits for the device).
TIME_LABEL = {"cpu_time_s": "CPU time of the stepping loop (s)", "wall_time_s": "wall time of the stepping loop (s)"}

TEST_MATERIAL = dict(source="test material: K = 160 GPa, G = 80 GPa, rho = 7800 kg/m3 (steel-like round values)",
                     density=RHO, shear_modulus=G_SHEAR, eos={"type": "linear", "bulk_modulus": K_BULK},
                     strength={"type": "elastic"})


def _builder(precision, method, mesh, dx, origin, size, vx=0.0, end=1e-6, thermal=False, contact="off", walls=()):
    """A block "b" of the test material (warp_impact.Scene) at 300 K moving along x at vx; walls: rigid walls
    (px, py, nx, ny)."""
    s = wi.Scene("accuracy_cost", geometry="plane_strain", end_time=end, precision=precision)
    s.physics(thermal=thermal, contact=contact)
    s.output(every=0)
    s.material("m", **TEST_MATERIAL, thermal={"specific_heat": CP, "conductivity": K_HEAT})
    s.body("b", material="m", method=method, mesh=mesh, spacing=dx, velocity=[vx, 0.0], temperature=300.0,
           shape={"type": "rectangle", "origin": list(origin), "size": list(size)})
    for w in walls:
        s.boundary("rigid_wall", point=[w[0], w[1]], normal=[w[2], w[3]])
    return s


def _scene(*args, **kw):
    return _builder(*args, **kw).resolved()


def _elements(solver):
    c = solver.counts
    return c["particles"] + c["cells"]


def _timed(solver, t_end):
    """(wall, process CPU) seconds of advancing to t_end."""
    wp.synchronize_device(solver.device)
    t0, c0 = time.perf_counter(), time.process_time()
    solver.advance_to(t_end)
    wp.synchronize_device(solver.device)
    return np.array([time.perf_counter() - t0, time.process_time() - c0])


def _points(solver):
    """Positions and x-velocities of the particles or mesh nodes."""
    sset = solver.p or solver.mesh
    return sset.x.numpy(), sset.v.numpy()[:, 0]


def _front(x, vx, dx, level):
    """x where the column-averaged v_x crosses `level` (linear interpolation between columns)."""
    cols = np.round(x[:, 0] / dx).astype(int)
    keys = np.unique(cols)
    xs = np.array([x[cols == c, 0].mean() for c in keys])
    vs = np.array([vx[cols == c].mean() for c in keys])
    k = np.nonzero((vs[:-1] - level) * (vs[1:] - level) <= 0)[0][0]
    return xs[k] + (level - vs[k]) * (xs[k + 1] - xs[k]) / (vs[k + 1] - vs[k])


def wave(device, precision, method, mesh, dx):
    h = 2.0e-3
    scene = _scene(precision, method, mesh, dx, (0.0, 0.0), (40e-3, h), vx=-1.0, end=6e-6, contact="auto",
                   walls=[(0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0), (0.0, h, 0.0, -1.0)])
    s = Solver(scene, device)
    s.prime()
    t1, t2 = 2.0e-6, 5.0e-6
    wall = _timed(s, t1)
    x1 = _front(*_points(s), dx, -0.5)
    wall += _timed(s, t2)
    x2 = _front(*_points(s), dx, -0.5)
    c = (x2 - x1) / (t2 - t1)
    return {"error": abs(c / C_L - 1.0), "wall_time_s": wall[0], "cpu_time_s": wall[1], "steps": s.steps(), "elements": _elements(s)}


def conduction(device, precision, method, mesh, dx):
    half = 7 * SIGMA0
    scene = _scene(precision, method, mesh, dx, (-half, -half), (2 * half, 2 * half), end=1.0, thermal=True)
    s = Solver(scene, device)
    sset = s.p or s.mesh
    if s.p:
        x = s.p.x.numpy()
    else:
        x = s.mesh.topology.centroids(s.mesh.x.numpy(), "origin")
    r2 = (x**2).sum(axis=1)
    t0 = SIGMA0**2 / (2 * ALPHA)
    dT = 500.0

    def exact(t):
        return 300.0 + dT * (t0 / (t0 + t)) * np.exp(-r2 / (4 * ALPHA * (t0 + t)))

    sset.temp.assign(exact(0.0).astype(sset.temp.numpy().dtype))
    if sset.peak_t.shape[0]:
        wp.copy(sset.peak_t, sset.temp)
    s.prime()
    wall = _timed(s, 1.25 * t0)
    err = np.abs(sset.temp.numpy() - exact(s.time())).max() / dT
    return {"error": float(err), "wall_time_s": wall[0], "cpu_time_s": wall[1], "steps": s.steps(), "elements": _elements(s)}


def taylor(device, precision, method, mesh, dx, stepping="global", thermal=False):
    scene = load_scene(None, [f"body.bar.spacing={dx}", f"scene.precision={precision}", "output.every=0",
                              f'body.bar.method="{method}"', f'body.bar.mesh="{mesh}"',
                              f'scene.time_stepping="{stepping}"', f"physics.thermal={str(thermal).lower()}"])
    clocks = {}

    def probe(solver, when):
        wp.synchronize_device(solver.device)
        clocks[when] = time.process_time()

    with tempfile.TemporaryDirectory() as out:
        s = run_scene(scene, out, device, progress=False, probe=probe)
    if s["status"] != "completed":
        raise RuntimeError(s.get("error"))
    length = s["bodies"]["bar"]["length"]
    return {"error": abs(length / TAYLOR_EXPERIMENT - 1.0), "final_length": length, "wall_time_s": s["wall_time_s"],
            "cpu_time_s": clocks["end"] - clocks["start"], "steps": s["steps"], "elements": s["counts"]["particles"] + s["counts"]["cells"],
            "energy_error": s["energy_error"]}


def cases(problems, quick):
    """(problem, variant label, kwargs) in the order they run; the ladder's first rung also compiles the variant."""
    out = []
    if "taylor" in problems:
        ladder = [6, 12] if quick else [6, 12, 24]
        for n in ladder:
            out.append(("taylor", "SPH f64", dict(method="sph", precision="float64", n=n)))
            out.append(("taylor", "Wilkins quad f64", dict(method="wilkins", precision="float64", n=n)))
        out += [("taylor", "SPH f32", dict(method="sph", precision="float32", n=12)),
                ("taylor", "Wilkins quad f32", dict(method="wilkins", precision="float32", n=12)),
                ("taylor", "Wilkins quad f64 local steps", dict(method="wilkins", precision="float64", n=12,
                                                                 stepping="local")),
                ("taylor", "Wilkins triangle f64", dict(method="wilkins", mesh="triangle", precision="float64", n=12)),
                ("taylor", "Wilkins polygon f64", dict(method="wilkins", mesh="polygon", precision="float64", n=12)),
                ("taylor", "SPH f64 thermal on", dict(method="sph", precision="float64", n=12, thermal=True)),
                ("taylor", "Wilkins quad f64 thermal on", dict(method="wilkins", precision="float64", n=12,
                                                                thermal=True))]
    for prob, ladder in (("wave", [0.5e-3, 0.25e-3] + ([] if quick else [0.125e-3])),
                         ("conduction", [2e-6, 1e-6] + ([] if quick else [0.5e-6]))):
        if prob not in problems:
            continue
        for dx in ladder:
            for method in ("sph", "wilkins"):
                for precision in ("float64", "float32"):
                    name = f"{'SPH' if method == 'sph' else 'Wilkins quad'} {precision.replace('float', 'f')}"
                    out.append((prob, name, dict(method=method, precision=precision, dx=dx)))
    return out


def run_case(prob, kw, device):
    kw = dict(kw)
    mesh = kw.pop("mesh", "quad")
    if prob == "taylor":
        n = kw.pop("n")
        r = taylor(device, kw.pop("precision"), kw.pop("method"), mesh, TAYLOR_RADIUS / n, **kw)
        r["resolution"] = f"{n} across the radius"
        r["spacing"] = TAYLOR_RADIUS / n
        return r
    fn = wave if prob == "wave" else conduction
    r = fn(device, kw["precision"], kw["method"], mesh, kw["dx"])
    r["spacing"] = kw["dx"]
    r["resolution"] = f"dx = {kw['dx'] * (1e3 if prob == 'wave' else 1e6):g} {'mm' if prob == 'wave' else 'um'}"
    return r


def pareto(rows, key="wall_time_s"):
    """Rows not beaten in both error and time by another row."""
    front, best = [], math.inf
    for r in sorted(rows, key=lambda r: (r[key], r["error"])):
        if r["error"] < best:
            front.append(r)
            best = r["error"]
    return front


def markdown(doc):
    key = doc["time_key"]
    print(f"\nDevice: {doc['device']}; time: {TIME_LABEL[key]}\n")
    print("| problem | variant | resolution | elements | steps | time (s) | error | Pareto |")
    print("|---|---|---|---|---|---|---|---|")
    for prob in ("taylor", "wave", "conduction"):
        rows = [r for r in doc["rows"] if r["problem"] == prob]
        front = {id(r) for r in pareto(rows, key)}
        for r in rows:
            print(f"| {prob} | {r['variant']} | {r['resolution']} | {r['elements']} | {r['steps']} | "
                  f"{r[key]:.2f} | {100 * r['error']:.2f} % | {'yes' if id(r) in front else ''} |")


def plot(doc, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    probs = [p for p in ("taylor", "wave", "conduction") if any(r["problem"] == p for r in doc["rows"])]
    fig, axes = plt.subplots(1, len(probs), figsize=(5.2 * len(probs), 4.4), squeeze=False)
    titles = {"taylor": "Taylor 252 m/s vs experiment", "wave": "elastic wave speed vs analytic",
              "conduction": "Gaussian hot spot vs analytic"}
    key = doc["time_key"]
    for ax, prob in zip(axes[0], probs):
        rows = [r for r in doc["rows"] if r["problem"] == prob]
        for variant in dict.fromkeys(r["variant"] for r in rows):
            sel = sorted((r for r in rows if r["variant"] == variant), key=lambda r: r[key])
            ax.plot([r[key] for r in sel], [100 * max(r["error"], 1e-6) for r in sel], "o-",
                    label=variant, ms=5)
        front = pareto(rows, key)
        ax.step([r[key] for r in front], [100 * max(r["error"], 1e-6) for r in front], "k--", where="post",
                lw=1, label="Pareto front")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(TIME_LABEL[key])
        ax.set_ylabel("error (%)")
        ax.set_title(titles[prob], fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"warp_impact: error against time ({doc['device']})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--problems", default="taylor,wave,conduction")
    ap.add_argument("--quick", action="store_true", help="two rungs per ladder, no 24-across Taylor runs")
    ap.add_argument("--out", default=None, help="write the JSON document here too")
    ap.add_argument("--png", default=None)
    ap.add_argument("--plot", default=None, help="draw/print from an existing JSON document, run nothing")
    ap.add_argument("--markdown", action="store_true")
    a = ap.parse_args(argv)
    if a.plot:
        with open(a.plot) as f:
            doc = json.load(f)
    else:
        wp.init()
        label = wp.get_device(a.device).name if a.device != "cpu" else "cpu"
        if a.device == "cpu":
            import platform
            label = f"CPU ({platform.processor() or platform.machine()}, 1 thread)"
        doc = {"device": label, "time_key": "cpu_time_s" if a.device == "cpu" else "wall_time_s", "rows": []}
        for prob, variant, kw in cases(a.problems.split(","), a.quick):
            r = {"problem": prob, "variant": variant, **run_case(prob, kw, a.device)}
            doc["rows"].append(r)
            print(json.dumps(r), file=sys.stderr, flush=True)
        if a.out:
            with open(a.out, "w") as f:
                json.dump(doc, f, indent=1)
    print(json.dumps(doc, indent=1))
    if a.markdown:
        markdown(doc)
    if a.png:
        plot(doc, a.png)


if __name__ == "__main__":
    main()
