"""Throughput of the full elastic-plastic SPH step: particle-steps/s and memory bandwidth.

    python tools/bench_sph.py [--sizes 1e4,1e5,1e6,4e6] [--precision float32,float64]
                              [--device cpu|cuda:0] [--geometry axisymmetric|plane_strain|3d]
                              [--flow upsetting|impact] [--artificial-stress EPS] [--particle-shift K]
                              [--skin 0,0.2]
                              [--min-time 1.0] [--ncu [--ncu-steps 3]]
                              [--out FILE]

What is timed: ``Solver.step()``, i.e. the whole step as captured in the graph
(CUDA and CPU): the neighbour build of the solver's builder (``neighbour_builder``
in the results: HashGridList, or CellList: keys, radix sort, ranges, fill),
shape_strain_stress (moment matrix and its inverse, velocity gradient, EOS,
radial return, dt candidate), forces, choose_dt, integrate (walls), commit_dt.
Per case: ``solver.prime()``, the clock's stop time set far ahead (a bare
``step()`` otherwise takes dt = 0; ``advance_to`` would read the clock back),
5 warm-up steps, then K steps between two ``wp.synchronize_device()``. K is
chosen from the warm-up so that the timed loop lasts >= --min-time (1 s), and
K >= --min-steps (3); a loop that came out shorter than --min-time is
repeated (twice at most) with K scaled to the measured rate. Defaults: sizes
1e4,1e5 on CPU, 1e4,1e5,1e6,4e6 on CUDA; both precisions; axisymmetric.

The problem is a real scene (built with warp_impact.Scene): a square steel block of N particles
(spacing 0.1 mm, side sqrt(N) x 0.1 mm, Mie-Gruneisen steel, perfectly
plastic Y = 1.2 GPa, G = 81.4 GPa) against a rigid wall at x = 0, end_time
1 s (never reached). With ``--flow impact`` (the scene as written) the block
moves at -400 m/s and only the particles the plastic front has reached yield
(a thin layer in a short benchmark). The default ``--flow upsetting`` puts
the whole block in plastic flow from the first step, so that the radial
return is active everywhere: after the scene is built, the velocity is set to
homogeneous isochoric compression against the wall, from 0 at the wall to
-400 m/s at the far end (rate 400 m/s / side), v = rate * (-x, y/2) in
axisymmetry (x axial, y radial), rate * (-x, y) in plane strain, and the
deviator to the matching point of the yield surface, S = Y (-2/3, 1/3, 0)
(axisymmetric, Szz = Y/3) or Y / sqrt(3) (-1, 1, 0) (plane strain). Each
result reports ``plastic_fraction``: the fraction of particles whose plastic
strain grew during the timed steps. ``--artificial-stress EPS`` sets the scene's [numerics]
artificial_stress (0, the default: off); ``--particle-shift K`` its particle_shift (0: off; on the
lattice of the benchmark no pair is within the shift's reach, so this times its pass over the neighbours,
not its pair terms); in the upsetting flow the radial stress is tensile, so the
term acts. ``--skin S1,S2`` runs each case once per [numerics] neighbour_skin (default 0: a build every
step; S > 0: Verlet lists), one after the other in the same process (``neighbour_skin``,
``neighbour_builds`` in the results: the builds during the timed loop).

Bytes per step (``bytes_per_step``): the compulsory traffic computed from the
kernels themselves (warp_impact/traffic.py): after the timed loop one more step
runs with plain launches, every launch recorded with its bound arguments, and
each array argument is charged once per kernel for a read and once for a write,
as Warp's code generation marks it (builder option verify_autograd_array_access,
applied to a codegen pass alone: the timed kernels are the production ones); the
neighbour list for its used entries (sum of the counts x 4 B); arrays of O(1)
size (clock, counters, material table) listed in ``o1_arrays``, not counted; the
HashGrid build and the radix sort, which are not Warp kernels, by the model
below. ``bytes_by_kernel`` gives it per group of kernels beside the hand model
(``differs``: more than 10 % apart), ``bytes_by_array`` per kernel and array
([read, written] B per particle-step). ``bytes_per_step_no_reuse`` (computed):
every per-particle array a list-walking kernel reads is taken as read again at
each of its neighbours, the fill's at each cell candidate (an upper bound).
``--ncu`` adds ``dram_measured``: the DRAM bytes (dram__bytes_read.sum,
dram__bytes_write.sum) of --ncu-steps plain steps measured by Nsight Compute
in a child process, per particle-step and per kernel, and measured / model;
ncu replays each kernel with flushed caches, so nothing is reused between
kernels, as the model assumes ("not available" without ncu or on CPU).

The hand-written model (``bytes_per_step_hand``, ``bytes_per_step_no_reuse_hand``;
kept beside the computed one for one release). Each kernel
is charged once for every per-particle array it reads or writes (gathered
neighbour values x[j], v[j], vol[j], B[j], ... are assumed served from cache,
since every particle is also a neighbour of its ~20 neighbours), plus the
neighbour-list reads, 4 B per neighbour per kernel that walks the list, with
the mean neighbour count c measured from p.count at the end of the run.
S is the scalar size (4 or 8 B), positions are vec2d (16 B), ints 4 B:
  neighbour build, CellList (hashed sorted cell list, T >= 2N buckets):
    cell_keys          read x 16, write key 4, index 4
    radix_sort_pairs   68 B (32-bit keys: 4 passes of 8 bits reading and writing key + index, + histograms)
    zero start/end     write 2 x 4 B per bucket
    cell_ranges        read key 4, write start + end 8 per occupied cell
    fill_from_cells    read x 16, body 4, radius 8, sorted index 4, start + end 8; write list 4c, count 4
  neighbour build, HashGridList (wp.HashGrid of dims_x x dims_y buckets):
    to_vec3f           read x 16, write x3 12
    HashGrid.build     read x3 12, write key 4, index 4; radix sort 68; zero 2 x 4 B per bucket;
                       ranges: read key 4, write 8 per occupied cell
    fill_from_hashgrid read x3 12, x 16, body 4, radius 8, sorted index 4, start + end 8;
                       write list 4c, count 4
  shape_strain_stress  read mat_id 4, x 16, count 4, list 4c, mass h v(2) vol dev(3) pres energy eps_p
                       w_plastic peak_p: 12S (+temperature S, peak_t S when present);
                       write vol dev(3) pres energy eps_p w_plastic peak_p B(9) sound switch: 19S (+2S)
  forces               read x 16, count 4, list 4c, mass h v(2) vol dev(3) pres sound switch B(9): 20S;
                       write acc(2) edot av_acc(2): 5S
  integrate            read x 16, acc(2) edot av_acc(2) energy v(2) half_spacing: 9S; write x 16, v(2) energy: 3S
  artificial stress    (--artificial-stress > 0) forces writes art_acc(2) art_edot 3S, integrate reads them 3S
  particle shift       (--particle-shift > 0) shift_positions reads x 16, count 4, list 4c, mass sound vol 3S,
                       writes shift_dx 2S; integrate reads it 2S
  choose_dt, commit_dt, the material table: a few hundred bytes, not counted.
That is about 1.0 kB per particle at S = 8 and c = 20, 0.8 kB at S = 4.
``bandwidth_GBps`` = bytes_per_step (computed) * K / seconds; ``bandwidth_fraction`` is
that over the card's peak (H100 SXM 3.35 TB/s, H100 PCIe 2.0 TB/s, H200
4.8 TB/s; "unknown" for other devices and on CPU). A fraction well below 1
means the step is bound by latency or arithmetic, not by DRAM bandwidth.
``bytes_per_step_no_reuse_hand`` is the opposite bound: every gathered neighbour
value (x, vol, v of j twice in shape_strain_stress; x, h, vol, B, dev, pres,
v, mass, sound, switch of j in forces) and every candidate of the 3x3 cells
(index, body and x: 24 B; ~58 per particle, counted from the actual cell
occupancy) read from memory; the true DRAM traffic lies between the two.

Output: one JSON document on stdout (and in --out FILE):
  {"device": "cuda:0 (NVIDIA H100 80GB HBM3)", "warp": "1.19.0", "peak_bandwidth_GBps": 3350.0,
   "results": [{"particles": N, "precision": ..., "geometry": ..., "flow": ..., "steps": K, "seconds": ...,
                "particle_steps_per_s": ..., "mean_neighbours": ..., "bytes_per_step": ...,
                "bandwidth_GBps": ..., "bandwidth_fraction": ..., ...}, ...]}
Progress goes to stderr. Memory: ``state_bytes`` reports the particle and
neighbour-builder arrays (not the HashGrid's own buffers), ~1 kB per particle
in float64 (4e6 particles: ~4 GB, the neighbour list of 176 ints per particle
the largest part); host memory is a few hundred bytes per particle while
building.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _bench_common as bc  # noqa: E402  (sets up warp_impact imports, wp.config.quiet)

import numpy as np  # noqa: E402
import warp as wp  # noqa: E402

from warp_impact.kernels import sph as ks  # noqa: E402
import warp_impact as wi  # noqa: E402
from warp_impact.solver import Solver  # noqa: E402
from warp_impact.traffic import record_step  # noqa: E402

SPACING = 1.0e-4  # m
SPEED = 400.0  # m/s
YIELD = 1.2e9  # Pa
H_FACTOR = 1.3

def block_builder(n: int, precision: str, geometry: str, device: str, art_stress: float = 0.0, shift: float = 0.0,
                  skin: float = 0.0):
    """The benchmark's scene (a warp_impact.Scene): a square block of ~n particles moving onto a rigid wall at
    x = 0; and the block's side (m)."""
    three = geometry == "3d"
    side = max(4, round(n ** (1.0 / 3.0) if three else math.sqrt(n)))
    s = wi.Scene(f"bench_sph_{n}", geometry=geometry, end_time=1.0,  # s: never reached by the benchmark
                 precision=precision, device=device, cfl=0.3)
    s.physics(strength=True, thermal=False, contact="auto")
    s.output(dir="out/bench_sph")
    s.numerics(artificial_viscosity={"linear": 1.0, "quadratic": 2.0}, smoothing_length=H_FACTOR, singular_guard=1e-6,
               artificial_stress=float(art_stress), particle_shift=float(shift),
               **({"neighbour_skin": float(skin)} if skin else {}))  # (an older tree of bench_ab.py has no key)
    s.material("steel", source="steel of the Taylor test (Wilkins & Guinan 1973); EOS Steinberg (1996) stainless "
               "steel 304", **bc.TAYLOR_STEEL, strength={"type": "perfectly_plastic", "yield_stress": YIELD})
    L = side * SPACING
    shape = {"type": "box", "origin": [0.0, 0.0, 0.0], "size": [L, L, L]} if three else bc.rect(0.0, 0.0, L, L)
    zero = [0.0] * (3 if three else 2)
    s.body("block", material="steel", method="sph", shape=shape, spacing=SPACING,
           velocity=[-SPEED] + zero[1:], temperature=293.0)
    s.boundary("rigid_wall", point=zero, normal=[1.0] + zero[1:])
    return s, side * SPACING


def block_scene(n: int, precision: str, geometry: str, device: str, art_stress: float = 0.0, shift: float = 0.0,
                skin: float = 0.0):
    """The resolved scene of :func:`block_builder`, and the block's side (m)."""
    s, side = block_builder(n, precision, geometry, device, art_stress, shift, skin)
    return s.resolved(), side


def set_upsetting(solver: Solver, side: float, axisym: bool):
    """Homogeneous isochoric compression against the wall, deviator on the yield surface. 3D (x the axis): v =
    rate (-x, y / 2, z / 2), S = Y (-2/3, 1/3, 1/3, 0, 0, 0) (Sxx, Syy, Szz, Sxy, Syz, Sxz), as in axisymmetry."""
    p = solver.p
    x = p.x.numpy()
    rate = SPEED / side
    v = np.empty_like(x)
    v[:, 0] = -rate * x[:, 0]
    three = x.shape[1] == 3
    v[:, 1:] = rate * x[:, 1:] * (0.5 if axisym or three else 1.0)
    if three:
        s = YIELD * np.array([-2.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0, 0.0, 0.0, 0.0])
    elif axisym:
        s = YIELD * np.array([-2.0 / 3.0, 1.0 / 3.0, 0.0])
    else:
        s = YIELD / math.sqrt(3.0) * np.array([-1.0, 1.0, 0.0])
    f = np.float64 if solver.scalar == wp.float64 else np.float32
    p.v.assign(v.astype(f))
    p.dev.assign(np.tile(s, (p.n, 1)).astype(f))


def neighbour_build_bytes(cells, n: int, c: float, occupied: int, candidates: float) -> tuple[float, float]:
    """(compulsory, no-reuse) bytes of one neighbour build by the solver's builder (CellList or HashGridList)."""
    X, I = 16, 4
    sort = 68 * n  # 32-bit keys + 32-bit indices: 4 passes of 8 bits, read + write 16 B, + histograms
    ranges = I * n + 2 * I * occupied
    if hasattr(cells, "mask"):  # CellList: hashed table of mask + 1 buckets
        buckets = cells.mask + 1
        build = (X + 2 * I) * n + sort + 2 * I * buckets + ranges
        fill = (X + I + 8 + I + 2 * I + I * c + I) * n
        fill_nr = (X + I + 8 + 9 * 2 * I + candidates * (I + I + X) + I * c + I) * n
        return build + fill, build + fill_nr
    # HashGridList: float32 copy of x, wp.HashGrid.build over dims_x x dims_y buckets, query fill
    g = cells.grid
    buckets = getattr(g, "_dim_x", 128) * getattr(g, "_dim_y", 128)
    x3 = 12
    build = (X + x3) * n + (x3 + 2 * I) * n + sort + 2 * I * buckets + ranges
    fill = (x3 + X + I + 8 + I + 2 * I + I * c + I) * n
    fill_nr = (x3 + X + I + 8 + 9 * 2 * I + candidates * (I + I + X) + I * c + I) * n
    return build + fill, build + fill_nr


def hand_bytes_model(solver: Solver, mean_nbr: float, occupied: int, candidates: float) -> tuple[dict, dict]:
    """The hand-written model of the module docstring (kept beside the computed one for one release):
    ({group: compulsory bytes per step}, {group: no-reuse bytes per step}), the groups of HAND_GROUPS."""
    n = solver.p.n
    S = 8 if solver.scalar == wp.float64 else 4
    X, I = 16, 4
    f = solver.features
    c = mean_nbr
    extra_r = (S if f.use_temperature else 0) + (S if f.heating else 0)
    extra_w = extra_r
    nb, nb_nr = neighbour_build_bytes(solver.cells, n, c, occupied, candidates)
    # shape, strain, stress
    shape = (I + X + I + I * c + 12 * S + extra_r + 19 * S + extra_w) * n
    shape_nr = shape + c * ((X + S) + (I + X + S + 2 * S)) * n  # two passes over x[j], vol[j]; v[j]; list again
    # forces
    forces = (X + I + I * c + 20 * S + 5 * S) * n
    forces_nr = forces + c * (X + 19 * S) * n  # x h vol B(9) dev(3) pres v(2) mass sound switch of j
    # integrate
    integ = (X + 9 * S + X + 3 * S + 2 * extra_r) * n
    if f.art_stress:  # forces writes, integrate reads art_acc(2) and art_edot
        forces += 3 * S * n
        forces_nr += 3 * S * n
        integ += 3 * S * n
    if f.shift:  # shift_positions, and integrate reads shift_dx(2)
        forces += (X + I + I * c + 5 * S) * n
        forces_nr += (X + I + I * c + 5 * S) * n + c * (X + 3 * S) * n
        integ += 2 * S * n
    return ({"neighbour_build": nb, "shape_strain_stress": shape, "forces": forces, "integrate": integ},
            {"neighbour_build": nb_nr, "shape_strain_stress": shape_nr, "forces": forces_nr, "integrate": integ})


# The hand model's groups, by the kernels (and library operations) the counter sees; the rest: "other".
HAND_GROUPS = {
    "neighbour_build": ("to_vec3f", "HashGrid.build", "fill_from_hashgrid", "cell_keys", "radix_sort_pairs",
                        "zero_", "cell_ranges", "fill_from_cells"),
    "shape_strain_stress": ("shape_strain_stress",),
    "forces": ("forces", "tensile_stress", "shift_positions"),  # the hand model charges the shift here
    "integrate": ("integrate",),
}


def model_comparison(traffic, hand: dict, n: int) -> dict:
    """{group: {"computed", "hand" (B per particle-step), "kernels"}} and the groups whose two differ by
    more than 10 % (a per-kernel breakdown of the counter's figure beside the hand one)."""
    per = traffic.per_kernel()
    out = {}
    for group, names in HAND_GROUPS.items():
        out[group] = {"computed": sum(per.get(k, 0.0) for k in names) / n, "hand": hand[group] / n,
                      "kernels": {k: per[k] / n for k in names if k in per}}
    grouped = {k for names in HAND_GROUPS.values() for k in names}
    other = {k: v / n for k, v in per.items() if k not in grouped}
    out["other"] = {"computed": sum(other.values()), "hand": 0.0, "kernels": other}
    for row in out.values():
        row["differs"] = abs(row["computed"] - row["hand"]) > 0.1 * max(row["hand"], 1e-30)
    return out


def state_bytes(solver: Solver) -> int:
    p = solver.p  # every array of its Model, State and Scratch (warp_impact/state.py)
    arrays = [getattr(p, f.name) for part in p.PARTS for f in dataclasses.fields(getattr(p, part))]
    arrays = [a for a in arrays if isinstance(a, wp.array)]
    arrays += [v for v in vars(solver.cells).values() if isinstance(v, wp.array)]
    return int(sum(a.capacity for a in arrays))


def n_builds(solver) -> int:
    """The neighbour-list builds so far (a tree before neighbour_skin, under tools/bench_ab.py: one a step)."""
    nb = solver.stage("sph_neighbours")
    return nb.n_builds() if hasattr(nb, "n_builds") else solver.steps()


def run_case(n_req: int, precision: str, geometry: str, device: str, flow: str, args, peak, skin: float = 0.0):
    scene, side = block_scene(n_req, precision, geometry, device, args.artificial_stress, args.particle_shift, skin)
    t0 = time.perf_counter()
    solver = Solver(scene, device)
    p = solver.p
    axisym = geometry == "axisymmetric"
    if flow == "upsetting":
        set_upsetting(solver, side, axisym)
    solver.prime()  # graph capture (and kernel compilation) happen here
    c = solver.clock.numpy()
    c[ks.T_STOP] = scene.scene.end_time
    solver.clock.assign(c)
    wp.synchronize_device(device)
    setup_s = time.perf_counter() - t0

    # warm-up; its timing picks K
    warm = max(1, args.warmup)
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    for _ in range(warm):
        solver.step()
    wp.synchronize_device(device)
    per_step = (time.perf_counter() - t0) / warm
    k = max(args.min_steps, math.ceil(1.1 * args.min_time / max(per_step, 1e-9)))
    k = min(k, args.max_steps)

    for attempt in range(3):
        eps0 = np.array(p.eps_p.numpy(), copy=True)  # on CPU numpy() is a view of the live array
        steps0 = solver.steps()
        builds0 = n_builds(solver)
        wp.synchronize_device(device)
        t0 = time.perf_counter()
        for _ in range(k):
            solver.step()
        wp.synchronize_device(device)
        seconds = time.perf_counter() - t0
        if seconds >= args.min_time or k >= args.max_steps or attempt == 2:
            break
        # the warm-up over-estimated the step time: once more, with K scaled to the measured rate
        k = min(args.max_steps, math.ceil(1.1 * k * args.min_time / seconds))

    clock, counters = solver.clock_values()
    eps1 = np.array(p.eps_p.numpy(), copy=True)
    count = p.count.numpy()
    mean_nbr = float(count.mean())
    occupied, candidates = bc.cell_stats(p.x.numpy(), float(p.radius.numpy().max()))
    three = geometry == "3d"  # the hand model is the 2D kernels' (vec2d positions): 3D reports the computed one
    hand, hand_nr = (None, None) if three else hand_bytes_model(solver, mean_nbr, occupied, candidates)
    taken = solver.steps() - steps0
    builds = n_builds(solver) - builds0
    fault = int(counters[ks.FAULT])
    overflow = int(p.overflow.numpy()[0])
    traffic = record_step(solver, candidates)  # one more step, plain launches, after everything read above
    bytes_step, bytes_nr = traffic.bytes, traffic.bytes_no_reuse
    report = traffic.report(p.n)["per_kernel"]
    healthy = fault == ks.FAULT_NONE and overflow == 0 and taken == k
    if not healthy:
        bc.log(f"  WARNING: N={p.n} {precision}: fault code {fault}, overflow {overflow}, "
               f"{taken} steps of dt > 0 out of {k}: the timing is not of a healthy run")
    bw = bytes_step * k / seconds
    res = {
        "particles": int(p.n),
        "precision": precision,
        "geometry": geometry,
        "flow": flow,
        "artificial_stress": args.artificial_stress,
        "particle_shift": args.particle_shift,
        "neighbour_skin": skin,
        "neighbour_builds": int(builds),
        "steps": int(k),
        "seconds": seconds,
        "particle_steps_per_s": p.n * k / seconds,
        "seconds_per_step": seconds / k,
        "mean_neighbours": mean_nbr,
        "bytes_per_step": bytes_step,
        "bytes_per_step_hand": None if three else sum(hand.values()),
        "bandwidth_GBps": bw / 1e9,
        "bandwidth_fraction": (bw / peak) if peak else "unknown",
        "bytes_per_step_no_reuse": bytes_nr,
        "bytes_per_step_no_reuse_hand": None if three else sum(hand_nr.values()),
        "bytes_per_particle_step": bytes_step / p.n,
        "bytes_per_particle_step_hand": None if three else sum(hand.values()) / p.n,
        "bytes_by_kernel": ({k: v / p.n for k, v in traffic.per_kernel().items()} if three else
                            model_comparison(traffic, hand, p.n)),
        "bytes_by_array": {k: v["arrays"] for k, v in report.items()},
        "o1_arrays": {k: v["o1"] for k, v in report.items() if v["o1"]},
        "plastic_fraction": float(np.mean(eps1 > eps0)),
        "mean_cell_candidates": candidates,
        "graph": solver.graph is not None,
        "neighbour_builder": type(solver.cells).__name__,
        "dt_s": float(clock[ks.DT_HALF]),
        "simulated_time_s": float(clock[ks.T_NOW]),
        "setup_s": setup_s,
        "healthy": healthy,
        "state_bytes": state_bytes(solver),
        "device_memory_used_GB": bc.device_memory_used_gb(device),
    }
    bc.log(f"  N={p.n:>9d} {precision} {geometry} skin {skin}: {k} steps ({builds} builds) in {seconds:.3f} s -> "
           f"{res['particle_steps_per_s']:.3e} particle-steps/s, {res['bandwidth_GBps']:.1f} GB/s, "
           f"plastic {res['plastic_fraction']:.2f}, {mean_nbr:.1f} neighbours")
    del solver, p
    gc.collect()
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", help="particle counts, comma-separated (default: 1e4,1e5 on CPU, "
                                    "1e4,1e5,1e6,4e6 on CUDA)")
    ap.add_argument("--precision", default="float32,float64", help="float32,float64 (default both)")
    ap.add_argument("--device", default="auto", help="cpu | cuda:0 (default: cuda:0 when present)")
    ap.add_argument("--geometry", default="axisymmetric", choices=["axisymmetric", "plane_strain", "3d"],
                    help="3d: a cube of N particles (side round(N^(1/3))) on a wall (issue 19's figure)")
    ap.add_argument("--flow", default="upsetting", choices=["upsetting", "impact"],
                    help="upsetting: the whole block in plastic flow (default); impact: the scene as written")
    ap.add_argument("--artificial-stress", type=float, default=0.0,
                    help="[numerics] artificial_stress of the scene (default 0: off)")
    ap.add_argument("--particle-shift", type=float, default=0.0,
                    help="[numerics] particle_shift of the scene (default 0: off)")
    ap.add_argument("--skin", default="0", help="[numerics] neighbour_skin values, comma-separated, each case "
                    "run once per value (default 0: a build every step)")
    ap.add_argument("--min-time", type=float, default=1.0, help="the timed loop lasts at least this long (s)")
    ap.add_argument("--min-steps", type=int, default=3)
    ap.add_argument("--max-steps", type=int, default=200000)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--out", help="also write the JSON here")
    ap.add_argument("--ncu", action="store_true",
                    help="per case, also DRAM bytes measured by Nsight Compute over --ncu-steps plain steps "
                         "(\"not available\" where ncu is not found or on CPU)")
    ap.add_argument("--ncu-steps", type=int, default=3)
    ap.add_argument("--ncu-timeout", type=float, default=300.0, help="s, per case")
    ap.add_argument("--ncu-child", action="store_true", help=argparse.SUPPRESS)  # the process ncu profiles
    args = ap.parse_args(argv)
    if args.ncu_child:
        with bc.quiet_stdout():
            ncu_child(args)
        return
    with bc.quiet_stdout():
        doc = run(args)
    bc.emit(doc, args.out)


def ncu_child(args):
    """Under ncu: the case of --sizes / --precision built as run_case builds it, primed, 2 steps, then
    --ncu-steps plain steps (no graph) inside the profiled range."""
    device = bc.resolve_device(args.device)
    n, pr = bc.parse_sizes(args.sizes)[0], args.precision.split(",")[0]
    scene, side = block_scene(n, pr, args.geometry, device, args.artificial_stress, args.particle_shift)
    solver = Solver(scene, device, use_graph=False)
    if args.flow == "upsetting":
        set_upsetting(solver, side, args.geometry == "axisymmetric")
    solver.prime()
    c = solver.clock.numpy()
    c[ks.T_STOP] = scene.scene.end_time
    solver.clock.assign(c)
    for _ in range(2):
        solver.step()
    with bc.profiled(device):
        for _ in range(args.ncu_steps):
            solver.step()


def ncu_case(n_req: int, precision: str, device: str, flow: str, args, n: int, model: float) -> dict:
    """DRAM bytes per particle-step measured by ncu for one case (a child process of this script), beside
    the computed model's (bytes_per_particle_step); {"status": why} where it cannot be measured."""
    if not wp.get_device(device).is_cuda:
        return {"status": "not available (CPU device)"}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--ncu-child", "--sizes", str(n_req), "--precision",
           precision, "--device", device, "--geometry", args.geometry, "--flow", flow,
           "--artificial-stress", str(args.artificial_stress), "--particle-shift", str(args.particle_shift),
           "--ncu-steps", str(args.ncu_steps)]
    m = bc.ncu_dram(cmd, args.ncu_timeout)
    if m["status"] == "ok":
        per = 1.0 / (args.ncu_steps * n)
        m.update(steps=args.ncu_steps, read_per_particle_step=m["read"] * per,
                 write_per_particle_step=m["write"] * per,
                 bytes_per_particle_step=(m["read"] + m["write"]) * per,
                 by_kernel={k: v * per for k, v in m["by_kernel"].items()})
        m["measured_over_model"] = m["bytes_per_particle_step"] / model
    return m


def run(args) -> dict:
    device = bc.resolve_device(args.device)
    on_cuda = wp.get_device(device).is_cuda
    sizes = bc.parse_sizes(args.sizes or ("1e4,1e5,1e6,4e6" if on_cuda else "1e4,1e5"))
    precisions = [s.strip() for s in args.precision.split(",") if s.strip()]
    for pr in precisions:
        if pr not in ("float32", "float64"):
            raise SystemExit(f"--precision: expected float32 and/or float64, got {pr!r}")
    peak = bc.peak_bandwidth(device)
    bc.log(f"bench_sph on {bc.device_label(device)}, warp {wp.config.version}")
    results = []
    for pr in precisions:
        for n, skin in ((n, skin) for n in sizes for skin in (float(v) for v in args.skin.split(","))):
            res = run_case(n, pr, args.geometry, device, args.flow, args, peak, skin)
            if args.ncu:
                res["dram_measured"] = ncu_case(n, pr, device, args.flow, args, res["particles"],
                                                res["bytes_per_particle_step"])
                bc.log(f"  ncu: {res['dram_measured'].get('bytes_per_particle_step', res['dram_measured']['status'])}")
            results.append(res)
    return {
        "device": bc.device_label(device),
        "warp": wp.config.version,
        "peak_bandwidth_GBps": peak / 1e9 if peak else "unknown",
        "bytes_model": "compulsory traffic computed from the kernels one step launches (warp_impact/traffic.py): "
                       "per kernel each array it reads / writes charged once, the neighbour list for its used "
                       "entries; bytes_per_step_hand: the hand-written model (see tools/bench_sph.py)",
        "results": results,
    }


if __name__ == "__main__":
    main()
