"""Runs a validated scene: stops for history rows and frames, writes results.

Results contract (DESIGN.md): summary.json, history.csv, frames. A run that
goes unstable writes the state it reached as a last frame and a summary
with "status": "failed" and the fault message, then raises; an interrupted
one (Ctrl-C) writes a summary with "status": "interrupted" and re-raises.
"""

from __future__ import annotations

import math
import platform
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

from . import __version__
from . import checkpoint
from .kernels import sph as ks
from .output import FrameWriter, HistoryWriter, write_summary
from .solver import SimulationFault, Solver
from .stages.symmetry import symmetry_normals

RESULT_FILES = ("summary.json", "history.csv", "frames.vtkhdf", "frames.pvd", checkpoint.NAME)
HISTORY_COLUMNS = ["time", "dt", "steps", "kinetic", "internal", "plastic_work", "heat", "total",
                   "px", "py", "peff_x", "peff_y", "max_temperature"]


class OutputExists(RuntimeError):
    """The output directory holds results of an earlier run (use --force)."""


def prepare_out_dir(out: Path, force: bool) -> None:
    old = [f for f in RESULT_FILES if (out / f).exists()] + (["frames/"] if (out / "frames").is_dir() else [])
    if old and not force:
        raise OutputExists(f"{out}: holds results of an earlier run ({', '.join(old)}); "
                           "choose another --out or pass --force to overwrite them")
    out.mkdir(parents=True, exist_ok=True)
    for f in old:
        p = out / f.rstrip("/")
        if p.is_dir():
            for q in p.iterdir():
                q.unlink()
        else:
            p.unlink()


def device_label(device: str) -> str:
    d = wp.get_device(device)
    if d.is_cuda:
        return f"{device} ({d.name})"
    return f"cpu ({platform.processor() or platform.machine()})"


def stop_times(end: float, every: float, history_every: float):
    """Sorted stop times with flags (history, frame)."""
    h = history_every if history_every > 0 else end / 200.0
    stops = {}
    for k in range(1, int(math.floor(end / h + 1e-9)) + 1):
        stops.setdefault(round(k * h, 15), [False, False])[0] = True
    if every > 0:
        for k in range(1, int(math.floor(end / every + 1e-9)) + 1):
            stops.setdefault(round(k * every, 15), [False, False])[1] = True
    stops.setdefault(end, [False, False])
    stops[end] = [True, every > 0]
    return sorted((t, a, b) for t, (a, b) in stops.items() if t <= end)


class _Progress:
    """Steps, simulated time and ETA on a terminal; silent otherwise."""

    def __init__(self, end: float, enabled: bool):
        self.bar = None
        if enabled and sys.stderr.isatty():
            from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

            self.bar = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("t = {task.completed:.3g} s"),
                                TextColumn("{task.fields[steps]} steps"), TimeRemainingColumn(), transient=True)
            self.bar.start()
            self.task = self.bar.add_task("warp-impact", total=end, steps=0)

    def update(self, t, steps):
        if self.bar:
            self.bar.update(self.task, completed=t, steps=steps)

    def close(self):
        if self.bar:
            self.bar.stop()


def run_scene(scene, out_dir: str | Path | None = None, device: str | None = None, force: bool = False,
              progress: bool = True, scene_dict: dict | None = None, probe=None,
              restart: str | Path | None = None) -> dict:
    """Run a scene into out_dir; ``probe(solver, "start" | "end")``, if given, is called after the t = 0
    priming step and after the last step (also after a fault), e.g. to read back state (sweep metrics).
    ``restart``: a checkpoint.h5 of this scene to continue from, into the output folder that holds the run's
    results (default: the checkpoint's folder), whose history and frames are continued (no "start" probe)."""
    ck = None
    if restart is not None:  # all checks before any kernel runs
        ck = checkpoint.read(restart)
        checkpoint.check_scene(ck, scene)
        out = Path(out_dir) if out_dir is not None else Path(restart).parent
    else:
        out = Path(out_dir if out_dir is not None else scene.output.dir)
        prepare_out_dir(out, force)
    cols = history_columns(scene)

    def writers():
        return (HistoryWriter(out / "history.csv", cols, resume_rows=ck.n_history_rows if ck else None),
                FrameWriter(out, scene.output.format, resume_frames=ck.n_frames if ck else None)
                if scene.output.every > 0 else None)

    if ck is not None:  # the results to continue must be there before any kernel runs
        try:
            history, frames = writers()
        except (ValueError, OSError) as e:
            raise checkpoint.CheckpointError(f"{restart}: cannot continue the results in {out}: {e}") from None
    solver = Solver(scene, device)
    if ck is None:
        history, frames = writers()
    else:
        checkpoint.restore(ck, solver)
    fields = [f for f in scene.output.fields if f != "temperature" or solver.has_temperature()]
    n_rows = ck.n_history_rows if ck else 0

    def frame(t):
        if frames is not None and (not frames.times or t > frames.times[-1]):
            particles = {"points": solver.p.x.numpy(), "data": solver.fields(fields)} if solver.p else None
            frames.write(t, particles, solver.mesh_frame(fields))

    def row(t, tot, dt):
        nonlocal n_rows
        history.append(history_row(scene, solver, tot, t, dt))
        n_rows += 1

    ck_every = scene.output.checkpoint_every
    if ck is None:
        solver.prime()  # compiles and loads the kernels; B and effective masses at t = 0
        tot0 = solver.body_totals()
        row(0.0, tot0, 0.0)
        frame(0.0)
        if probe is not None:
            probe(solver, "start")
        t_done, wall0, next_ck = 0.0, 0.0, ck_every if ck_every > 0 else math.inf
    else:
        tot0, t_done, wall0 = ck.tot0, ck.time, ck.wall_time_s
        next_ck = (math.floor(t_done / ck_every + 1e-9) + 1) * ck_every if ck_every > 0 else math.inf
    bar = _Progress(scene.scene.end_time, progress)
    status, error = "completed", None
    t_wall = time.perf_counter()
    tot = solver.body_totals() if ck is not None else tot0
    try:
        for t_stop, is_hist, is_frame in stop_times(scene.scene.end_time, scene.output.every, scene.output.history_every):
            if t_stop <= t_done:  # a restart: done before the checkpoint
                continue
            c0 = solver.time()
            s0 = solver.steps()
            solver.advance_to(t_stop)
            tot = solver.body_totals()
            dt_mean = (t_stop - c0) / max(1, solver.steps() - s0)
            if is_hist:
                row(t_stop, tot, dt_mean)
            if is_frame:
                frame(t_stop)
            if t_stop >= next_ck * (1 - 1e-12) or (ck_every > 0 and t_stop == scene.scene.end_time):
                # at a stop (velocities synchronised), after its row and frame: taking it changes nothing
                next_ck = (math.floor(t_stop / ck_every + 1e-9) + 1) * ck_every
                checkpoint.write(out / checkpoint.NAME, solver, tot0, scene, t_stop,
                                 frames.n_frames if frames else 0, n_rows, next_ck,
                                 wall0 + time.perf_counter() - t_wall)
            bar.update(t_stop, solver.steps())
    except SimulationFault as e:
        status, error = "failed", str(e)
        tot = solver.body_totals()
        frame(solver.time())
    except KeyboardInterrupt:  # Ctrl-C: say so in the summary (the state may be mid-step: no totals, no frame)
        status, error = "interrupted", f"interrupted at t = {solver.time():.6g} s"
    finally:
        bar.close()
        wall = wall0 + time.perf_counter() - t_wall
        history.close()
        if frames is not None:
            frames.close()
    if probe is not None:
        probe(solver, "end")
    summary = make_summary(scene, solver, tot0, tot, wall, status, error, scene_dict)
    if ck is not None:
        summary["restarted_from"] = {"file": str(ck.path), "time": ck.time, "steps": ck.steps}
    write_summary(out / "summary.json", summary)
    if status == "interrupted":
        raise KeyboardInterrupt(error + f" (results so far in {out})")
    if error:
        raise SimulationFault(error + f" (results so far in {out})")
    return summary


def history_columns(scene) -> list:
    names = [b.name for b in scene.bodies]
    cols = list(HISTORY_COLUMNS)
    if len(names) > 1:
        cols += [f"{b}.{c}" for b in names for c in ("kinetic", "internal", "plastic_work", "px", "py")]
    return cols


def history_row(scene, solver, tot, t: float, dt: float) -> dict:
    """One history.csv row from the scene's body totals (solver: a Solver, or a batch's view of one scene)."""
    names = [b.name for b in scene.bodies]
    r = {"time": t, "dt": dt, "steps": solver.steps(),
         "kinetic": tot[:, ks.TOT_KE].sum(), "internal": tot[:, ks.TOT_IE].sum(),
         "plastic_work": tot[:, ks.TOT_WP].sum(), "heat": tot[:, ks.TOT_HEAT].sum(),
         "total": tot[:, ks.TOT_KE].sum() + tot[:, ks.TOT_IE].sum(),
         "px": tot[:, ks.TOT_PX].sum(), "py": tot[:, ks.TOT_PY].sum(),
         "peff_x": tot[:, ks.TOT_PEFF_X].sum(), "peff_y": tot[:, ks.TOT_PEFF_Y].sum(),
         "max_temperature": _max_temperature(scene, solver, tot)}
    if len(names) > 1:
        for k, b in enumerate(names):
            r.update({f"{b}.kinetic": tot[k, ks.TOT_KE], f"{b}.internal": tot[k, ks.TOT_IE],
                      f"{b}.plastic_work": tot[k, ks.TOT_WP], f"{b}.px": tot[k, ks.TOT_PX],
                      f"{b}.py": tot[k, ks.TOT_PY]})
    return r


def _max_temperature(scene, solver, tot):
    if solver.has_temperature():
        return float(tot[:, ks.TOT_TMAX].max())
    return max(b.temperature for b in scene.bodies)


def make_summary(scene, solver, tot0, tot, wall, status, error, scene_dict):
    e0 = tot0[:, ks.TOT_KE].sum() + tot0[:, ks.TOT_IE].sum()
    e1 = tot[:, ks.TOT_KE].sum() + tot[:, ks.TOT_IE].sum()
    # stationary rigid walls do no work; their impulse enters the momentum balance
    axes = [0] if solver.features.axisymmetric else [0, 1]  # radial momentum of rings is not conserved
    p0 = tot0[:, [ks.TOT_PX, ks.TOT_PY]].sum(axis=0)
    p1 = tot[:, [ks.TOT_PX, ks.TOT_PY]].sum(axis=0)
    j = (tot[:, [ks.TOT_JX, ks.TOT_JY]] - tot0[:, [ks.TOT_JX, ks.TOT_JY]]).sum(axis=0)
    scale = max(np.abs(tot0[:, [ks.TOT_PX, ks.TOT_PY]]).sum(), 1e-300)
    imbalance = p1 - p0 - j
    for n in symmetry_normals(scene):  # a symmetry line takes momentum along its normal: only the rest is kept
        imbalance = imbalance - n * (imbalance @ n)
    mom_err = float(np.linalg.norm(imbalance[axes]) / scale)
    steps = solver.steps()
    bodies = {}
    t_temp = {b.name: b.temperature for b in scene.bodies}
    has_t = solver.has_temperature()
    for k, b in enumerate(solver.body_names):
        bodies[b] = {
            "x_min": tot[k, ks.TOT_XMIN], "x_max": tot[k, ks.TOT_XMAX],
            "y_min": tot[k, ks.TOT_YMIN], "y_max": tot[k, ks.TOT_YMAX],
            "mass": tot[k, ks.TOT_MASS], "momentum": [tot[k, ks.TOT_PX], tot[k, ks.TOT_PY]],
            "effective_mass_momentum": [tot[k, ks.TOT_PEFF_X], tot[k, ks.TOT_PEFF_Y]],
            "kinetic_energy": tot[k, ks.TOT_KE], "internal_energy": tot[k, ks.TOT_IE],
            "plastic_work": tot[k, ks.TOT_WP], "heat": tot[k, ks.TOT_HEAT],
            "max_temperature": tot[k, ks.TOT_TMAX] if has_t else t_temp[b],
            "max_plastic_strain": tot[k, ks.TOT_EPSMAX],
            "peak_pressure": tot[k, ks.TOT_PEAK_P],
            "peak_temperature": tot[k, ks.TOT_PEAK_T] if has_t else t_temp[b],
            "wall_impulse": [tot[k, ks.TOT_JX], tot[k, ks.TOT_JY]],
            "length": tot[k, ks.TOT_XMAX] - tot[k, ks.TOT_XMIN],
        }
    nu = scene.numerics
    summary = {
        "scene": scene.scene.name, "status": status, "device": device_label(solver.device),
        "precision": scene.scene.precision, "geometry": scene.scene.geometry,
        "end_time": solver.time(), "steps": steps, "wall_time_s": wall,
        "counts": solver.counts,
        "throughput": {"particle_steps_per_s": solver.counts["particles"] * steps / wall if wall > 0 else 0.0,
                       "cell_steps_per_s": solver.counts["cells"] * steps / wall if wall > 0 else 0.0},
        "energy_error": (e1 - e0) / e0 if e0 != 0 else 0.0,
        "momentum_error": mom_err,
        "momentum_conserved": "sum(rho V v) (carried masses); effective_mass_momentum is reported per body"
                              + ("; along the symmetry line only (it takes the normal impulse)"
                                 if symmetry_normals(scene) else ""),
        "singular_moment_fallbacks": solver.singular_fallbacks(),
        "mixture_eos": solver.mixture_stats(),  # element solves over the limit; 0s without mixtures
        "numerics": {"cfl": scene.scene.cfl, "kernel": "wendland_c2", "smoothing_length": nu.smoothing_length,
                     "artificial_viscosity": {"type": "pairwise_monaghan_switched",
                                              "linear": nu.artificial_viscosity_linear,
                                              "quadratic": nu.artificial_viscosity_quadratic},
                     "singular_guard": nu.singular_guard,
                     "artificial_stress": {"type": "gray_monaghan_swift_2001", "epsilon": nu.artificial_stress,
                                           "exponent": ks.ART_STRESS_EXPONENT, "on": bool(solver.features.art_stress)},
                     "particle_shift": {"type": "pairwise_truncated_xu_2009", "coefficient": nu.particle_shift,
                                        "reach": ks.SHIFT_REACH, "on": bool(solver.features.shift)},
                     "mesh_viscosity": {"type": "wilkins_bulk_q", "linear": nu.mesh_viscosity_linear,
                                        "quadratic": nu.mesh_viscosity_quadratic},
                     "hourglass": nu.hourglass, "hourglass_stiffness": nu.hourglass_stiffness,
                     "subzonal_pressure": nu.subzonal_pressure,
                     "conduction": {"type": "explicit_subcycled", "max_substeps": int(nu.conduction_substeps),
                                    "on": bool(solver.features.conduction)}},
        "contacts": [],  # the contact stage fills it (its summary())
        "bodies": bodies,
        "version": {"warp_impact": __version__, "warp": wp.config.version},
    }
    for stage in getattr(solver, "stages", ()):  # what each stage adds (a batch's scene view has none)
        summary.update(stage.summary())
    if error:
        summary["error"] = error
    if scene_dict is not None:
        summary["resolved_scene"] = scene_dict
    return summary
