"""What heat across contacts costs per mechanical step (JSON on stdout).

    python tools/bench_contact_heat.py [--n 1e4] [--device cpu|cuda:0] [--precision float64] [--steps 100]
        [--repeat 2] [--pairs sph-sph,sph-wilkins,wilkins-wilkins] [--out FILE]

Two steel blocks of ~N/2 particles (SPH) or quad cells (Wilkins) each, spacing 0.1 um, side by side along
x; the left one (800 K) is driven at 400 m/s into the right one (600 K), so the contact is in force and
heat crosses it. Steel constants (steel_1045 of the library: conductivity 49.8 W/(m K)), but perfectly
plastic at Johnson-Cook's A (553.1 MPa): a temperature-independent strength, so that with thermal off no
temperature array exists. Cases, each timed over the same number of mechanical steps after a warm-up (the fastest of --repeat
runs), the step a captured graph:
- ``thermal_off``: no temperature at all;
- ``heating_only``: plastic and viscous heating, conductivity 0 (no conduction stage, no heat exchange);
- ``heat_none``: heating and conduction within each body, adiabatic contact (``[[contact]] heat = "none"``);
- ``heat_perfect``: the same with perfect thermal contact (the default).
Reported per case: wall and process CPU time, steps, ms per step, the facets in thermal contact at the
end, and the cost relative to ``heat_none`` (``vs_heat_none``: of the CPU time on the CPU, where Warp runs
the kernels on the calling thread and a shared machine's load inflates the wall time, else of the wall
time). The cases are interleaved over the repeats; the fastest run of each counts.
"""

import argparse
import math
import time

import _bench_common as bc  # noqa: F401  (makes warp_impact importable, quiets Warp)
import warp as wp

import warp_impact as wi
from warp_impact.solver import Solver

SPACING = 1.0e-7


def pair_builder(pair, n, precision, device, case):
    """The case's scene (a warp_impact.Scene): block "left" (800 K) at 400 m/s into block "right" (600 K),
    side by side along x, ~n/2 particles or cells each; pair: "left-right" methods."""
    left, right = pair.split("-")
    side = math.sqrt(n / 2) * SPACING
    s = wi.Scene("bench_contact_heat", geometry="plane_strain", end_time=1.0, precision=precision, device=device)
    s.physics(thermal=case != "thermal_off")
    s.output(dir="out/bench_contact_heat")
    s.material(library="steel_1045",  # JC's A: no temperature without thermal
               strength={"type": "perfectly_plastic", "yield_stress": 553.1e6})
    s.body("left", material="steel_1045", method=left, shape=bc.rect(-side, 0.0, side, side), spacing=SPACING,
           velocity=[400.0, 0.0], temperature=800.0)
    s.body("right", material="steel_1045", method=right, shape=bc.rect(0.0, 0.0, side, side), spacing=SPACING,
           temperature=600.0)
    if case == "heat_none":
        s.contact(["left", "right"], heat="none")
    if case == "heating_only":
        s.set("material.steel_1045.thermal.conductivity=0.0")
    return s


def run(pair, n, precision, device, case, steps):
    s = Solver(pair_builder(pair, n, precision, device, case).resolved(), device)
    s.prime()
    dt0 = float(s.clock.numpy()[1]) or s.dt_estimate
    s.advance_to(20 * dt0)  # warm-up: graph captured, kernels loaded, the contact in force
    t0, k0 = s.time(), s.steps()
    wp.synchronize_device(device)
    w0, c0 = time.perf_counter(), time.process_time()
    s.advance_to(t0 + steps * dt0)
    wp.synchronize_device(device)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    done = s.steps() - k0
    facets = int((s.contact.h_a.numpy() >= 0).sum()) if s.contact.heat else 0
    has_t = bool(s.p and s.p.temp.shape[0]) or bool(s.mesh and s.mesh.temp.shape[0])
    return {"elements": s.counts["particles"] + s.counts["cells"], "wall_s": wall, "cpu_s": cpu, "steps": done,
            "ms_per_step": 1e3 * wall / max(1, done), "cpu_ms_per_step": 1e3 * cpu / max(1, done),
            "facets_in_thermal_contact": facets, "temperature_arrays": has_t, "conduction": s.conduction is not None}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=float, default=1e4)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--precision", default="float64")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=2, help="each case is run this many times; the fastest counts")
    ap.add_argument("--pairs", default="sph-sph,sph-wilkins,wilkins-wilkins")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    # CPU kernels run on this thread: its CPU time is the fair figure on a shared machine
    key = "cpu_s" if a.device == "cpu" else "wall_s"
    wp.init()
    out = {"device": bc.device_label(a.device), "precision": a.precision, "spacing_m": SPACING,
           "warp": wp.config.version, "pairs": {}}
    with bc.quiet_stdout():
        for pair in a.pairs.split(","):
            res = {}
            cases = ("thermal_off", "heating_only", "heat_none", "heat_perfect")
            for _ in range(a.repeat):  # interleaved, so that a change of the machine's load hits every case
                for case in cases:
                    r = run(pair, a.n, a.precision, a.device, case, a.steps)
                    if case not in res or r[key] < res[case][key]:
                        res[case] = r
            for v in res.values():
                v["vs_heat_none"] = v[key] / res["heat_none"][key]
            out["pairs"][pair] = res
            bc.log(f"{pair}: done")
    bc.emit(out, a.out)


if __name__ == "__main__":
    main()
