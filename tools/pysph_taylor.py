"""PySPH's 2D Taylor bar (pysph/examples/solid_mech/taylor_bar.py) run by PySPH and by warp_impact, side by side.

    python tools/pysph_taylor.py [--venv DIR] [--skip-pysph] [--device cpu] [--tf 25e-6]

PySPH is never a dependency of this project: the tool makes a virtual
environment (default ~/.cache/warp_impact/pysph-venv) and runs
``pip install pysph`` into it the first time (Cython builds it: minutes), then
runs PySPH's own example class there (its Cython kernels are generated and
compiled in ``setup()``, which is not timed). Prints one JSON document.

The problem, as in PySPH's example (read from its source, pysph 1.0b2):
1407 particles (21 across x 67 along) on a square lattice dx = 0.384848 mm, the
first row 4 dx above a plate at y = 0; rho0 = 7850 kg/m3, G = 80 GPa, von Mises
yield 0.6 GPa (perfectly plastic), Mie-Gruneisen C = 3630 m/s, S = 1.8,
Gamma0 = 1.81; v = 200 m/s onto the plate; 2D plane strain; end at 25 us.
We use the same particle positions (PySPH's y is our x, the impact axis; PySPH's
x is our y), material, speed and end time. Differences, by design of the two
codes: PySPH uses standard SPH (Wendland quintic, h = 2 dx, continuity
density, XSPH eps = 0.5, Monaghan viscosity alpha = beta = 0.5, a fixed
dt = 1 ns, PEC integrator) and a plate of particles pushing the bar with
Monaghan's repulsive boundary force; we use corrected SPH (Wendland C2,
h = 1.3 dx, the same viscosity coefficients with our shear switch, dt from the
CFL condition) and a kinematic rigid wall at x = 0 (a particle touches it with
its half spacing). Both codes step on one CPU thread; wall and process CPU times
of the stepping loop are reported (CPU time is the fairer figure on a shared
machine). Our run is repeated with the CFL number chosen so that our
first step is PySPH's 1 ns (the same number of steps, to compare cost per step).
Final length = particle extent along the impact axis, max - min of the
centres plus dx, the same for both codes (their initial length: 67 dx = 25.785 mm).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import venv
from pathlib import Path

DX = 0.000384848
NX, NY = 21, 67  # across, along (1407)
BAR_HALF_WIDTH = 0.0076 / 2
V = 200.0
C0 = 3630.0

PYSPH_RUNNER = r'''
import json, sys, time
import pysph
from pysph.examples.solid_mech.taylor_bar import TaylorBar, dx
out, tf = sys.argv[1], float(sys.argv[2])
app = TaylorBar()
t0 = time.perf_counter()
app.setup(["-d", out, "--disable-output", "-q", "--tf", repr(tf)])   # builds the Cython kernels
t1, c1 = time.perf_counter(), time.process_time()
app.solve()
t2, c2 = time.perf_counter(), time.process_time()
bar = [pa for pa in app.particles if pa.name == "bar"][0]
print(json.dumps({"code": "pysph " + pysph.__version__, "particles": int(bar.get_number_of_particles()),
                  "steps": int(app.solver.count), "end_time": float(app.solver.t), "setup_s": t1 - t0,
                  "wall_time_s": t2 - t1, "cpu_time_s": c2 - c1, "final_length": float(bar.y.max() - bar.y.min()) + dx,
                  "final_width": float(bar.x.max() - bar.x.min()) + dx}))
'''

def bar_builder(tf: float, precision: str, device: str, cfl: float):
    """Our side of the problem (a warp_impact.Scene): PySPH's bar, its particle positions, onto a rigid wall at
    x = 0."""
    import warp_impact as wi

    s = wi.Scene("pysph_taylor", geometry="plane_strain", end_time=tf, precision=precision, device=device, cfl=cfl)
    s.physics(strength=True)
    s.output(every=0.0)
    s.numerics(artificial_viscosity={"linear": 0.5, "quadratic": 0.5})  # PySPH example: alpha = beta = 0.5
    s.material("pysph_taylor_steel", source="PySPH examples/solid_mech/taylor_bar.py (r0, G, Yo, C, S, gamma)",
               density=7850.0, shear_modulus=8.0e10,
               eos={"type": "mie_gruneisen", "c0": 3630.0, "s": 1.8, "gamma0": 1.81},
               strength={"type": "perfectly_plastic", "yield_stress": 6.0e8})
    s.body("bar", material="pysph_taylor_steel", method="sph", spacing=DX, velocity=[-V, 0.0],
           shape={"type": "rectangle", "origin": [3.5 * DX, -BAR_HALF_WIDTH - 0.5 * DX], "size": [NY * DX, NX * DX]})
    return s.boundary("rigid_wall", point=[0.0, 0.0], normal=[1.0, 0.0])


def pysph_python(venv_dir: Path) -> Path:
    py = venv_dir / "bin" / "python"
    if not py.exists():
        print(f"pysph_taylor: making {venv_dir} and installing PySPH from PyPI (minutes)", file=sys.stderr)
        venv.create(venv_dir, with_pip=True)
        subprocess.run([str(py), "-m", "pip", "install", "-q", "pysph"], check=True)
    return py


def run_pysph(venv_dir: Path, tf: float) -> dict:
    py = pysph_python(venv_dir)
    with tempfile.TemporaryDirectory() as tmp:
        script = Path(tmp) / "run_pysph.py"
        script.write_text(PYSPH_RUNNER)
        r = subprocess.run([str(py), str(script), str(Path(tmp) / "out"), repr(tf)], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"PySPH failed (exit {r.returncode}): {r.stderr.strip()[-2000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def run_ours(tf: float, device: str, precision: str, cfl: float) -> dict:
    import warp as wp

    wp.config.quiet = True
    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING
    from warp_impact import __version__
    from warp_impact.runner import run_scene

    scene = bar_builder(tf, precision, device, cfl).resolved()
    cpu = {}  # process CPU time of the stepping loop: robust to other load on a shared machine (one thread)
    with tempfile.TemporaryDirectory() as out:
        s = run_scene(scene, out, None if device == "auto" else device, progress=False,
                      probe=lambda solver, when: cpu.update({when: time.process_time()}))
    b = s["bodies"]["bar"]
    return {"code": f"warp_impact {__version__} (warp {wp.config.version})", "particles": s["counts"]["particles"],
            "steps": s["steps"], "end_time": s["end_time"], "cfl": cfl, "wall_time_s": s["wall_time_s"],
            "cpu_time_s": cpu["end"] - cpu["start"], "final_length": b["x_max"] - b["x_min"], "final_width": b["y_max"] - b["y_min"],
            "energy_error": s["energy_error"], "device": s["device"], "precision": precision}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--venv", default=str(Path.home() / ".cache" / "warp_impact" / "pysph-venv"),
                    help="virtual environment for PySPH (made and filled on first use)")
    ap.add_argument("--skip-pysph", action="store_true", help="run our side only")
    ap.add_argument("--tf", type=float, default=25e-6, help="end time (s); PySPH's example: 25e-6")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--precision", default="float64")
    a = ap.parse_args(argv)
    rows = []
    for cfl in (0.3, None):
        if cfl is None:  # PySPH's dt = 1 ns at the start: dt = cfl spacing / (c + |v|), c = the longitudinal speed
            from warp_impact.materials import longitudinal_speed

            m = bar_builder(a.tf, a.precision, a.device, 0.3).resolved().materials[0]
            cfl = 1e-9 * (longitudinal_speed(m) + V) / DX
        rows.append(run_ours(a.tf, a.device, a.precision, cfl))
        print(json.dumps(rows[-1]), file=sys.stderr)
    result = {"problem": "PySPH examples/solid_mech/taylor_bar.py: 2D plane strain, 1407 particles, 200 m/s, 25 us",
              "initial_length": NY * DX, "cpu": os.cpu_count(), "warp_impact": rows}
    if not a.skip_pysph:
        try:
            result["pysph"] = run_pysph(Path(a.venv).expanduser(), a.tf)
        except (RuntimeError, subprocess.CalledProcessError, OSError) as e:
            result["pysph_error"] = str(e)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
