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
from .solver import SimulationFault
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


class _Case:
    """One scene of a run and its results: writers, stops, status (the driver's bookkeeping)."""

    def __init__(self, scene, out: Path, probe, scene_dict, ck=None):
        self.scene, self.out, self.probe, self.scene_dict, self.ck = scene, out, probe, scene_dict, ck
        self.view = self.history = self.frames = None
        self.stops = stop_times(scene.scene.end_time, scene.output.every, scene.output.history_every)
        self.at = 0  # the next stop
        self.status, self.error = "running", None
        self.n_rows = ck.n_history_rows if ck else 0
        self.t_done = ck.time if ck else 0.0  # the last stop reached
        self.steps_done = ck.steps if ck else 0
        self.wall0 = ck.wall_time_s if ck else 0.0
        every = scene.output.checkpoint_every
        self.next_ck = math.inf if every <= 0 else \
            (math.floor(self.t_done / every + 1e-9) + 1) * every  # a restart may change checkpoint_every
        self.tot0 = ck.tot0 if ck else None
        self.tot = None
        self.wall = 0.0  # its share of the stepping time (s)

    def open_writers(self):
        ck = self.ck
        self.history = HistoryWriter(self.out / "history.csv", history_columns(self.scene),
                                     resume_rows=ck.n_history_rows if ck else None)
        if self.scene.output.every > 0:
            self.frames = FrameWriter(self.out, self.scene.output.format, resume_frames=ck.n_frames if ck else None)

    def close_writers(self):
        for w in (self.history, self.frames):
            if w is not None:
                w.close()
        self.history = self.frames = None

    def row(self, t: float, dt: float):
        self.history.append(history_row(self.scene, self.view, self.tot, t, dt))
        self.n_rows += 1

    def frame(self, t: float):
        v, fr = self.view, self.frames
        if fr is not None and (not fr.times or t > fr.times[-1]):
            fields = [f for f in self.scene.output.fields if f != "temperature" or v.has_temperature()]
            particles = {"points": v.p.x.numpy(), "data": v.fields(fields)} if v.p else None
            fr.write(t, particles, v.mesh_frame(fields))

    def checkpoint(self, t: float, wall: float):
        every = self.scene.output.checkpoint_every
        self.next_ck = (math.floor(t / every + 1e-9) + 1) * every
        checkpoint.write(self.out / checkpoint.NAME, self.view, self.tot0, self.scene, t,
                         self.frames.n_frames if self.frames else 0, self.n_rows, self.next_ck, wall)

    def probe_at(self, when: str):
        """The probe sees the Solver in a run of one scene (it may change the state), else the scene's view."""
        if self.probe is not None:
            v = self.view
            self.probe(v.solver if v.batch.layout.n == 1 else v, when)

    def start(self):
        """After the priming step (t = 0): the totals of t = 0, the first row and frame, the "start" probe."""
        self.tot0 = self.tot = self.view.body_totals()
        self.row(0.0, 0.0)
        self.frame(0.0)
        self.probe_at("start")

    def first_stop(self):
        """The first stop not reached yet (a restart: those before its time are done), or None."""
        while self.at < len(self.stops) and self.stops[self.at][0] <= self.t_done:
            self.at += 1
        return self.stops[self.at][0] if self.at < len(self.stops) else None

    def finish(self, status: str, error: str | None = None):
        self.status, self.error = status, error
        self.probe_at("end")


def run_scenes(scenes, outs, device: str | None = None, force: bool = False, progress: bool = False,
               scene_dicts=None, probes=None, restart: str | Path | None = None, max_chunk: int = 1000,
               slots: int | None = None, on_done=None, durable: bool = True, probe_stops: bool = False) -> list:
    """The run driver: one scene, or several advanced together by one Solver (a batch: warp_impact/batch.py).
    Each scene gets in its out folder the results of its own run (summary.json, history.csv, frames,
    checkpoints) and its probe(view, "start" | "end") calls (with ``probe_stops``, also probe(view, "stop") after
    each history row but the first: metrics over time, warp_impact/window.py); a batch's scene equals its run
    alone bit for bit.
    A scene that goes unstable gets "status": "failed", its fault message and a last frame, and stops alone.
    ``slots``: at most that many scenes at a time, streamed: the scenes fill the slots in order, and a slot
    whose scene has finished (end time or fault) takes the next waiting scene of its stream key
    (batch.stream_key: cases of a speed / temperature sweep share theirs; Batch.refill), the others going on;
    scenes of a key that no slot holds get a batch of their own when the slots are done. A scene's results
    are the same whether it started in the first fill or in a freed slot. ``on_done(index, summary)``: called
    as each scene finishes, its results written (the sweep commits it then). ``durable=False``: summaries
    without fsync (scratch results read back at once: the sweep's).
    ``restart`` (one scene): a checkpoint.h5 to continue from (out: default the checkpoint's folder).
    Returns the summaries in the scenes' order; raises KeyboardInterrupt after writing them when interrupted."""
    from .batch import check, stream_key

    n = len(scenes)
    outs = [None] * n if outs is None else list(outs)
    probes = list(probes or [None] * n)
    scene_dicts = list(scene_dicts or [None] * n)
    if any(sc.streams for sc in scenes):  # a coating: its own driver (warp_impact/buildup.py)
        from .buildup import run_buildup
        from .scene import SceneError

        if n != 1 or restart is not None:
            raise SceneError(f"{scenes[0].source}: a scene with a [[stream]] runs alone: not batched, swept in "
                             "slots or restarted (its bodies change at each insertion)")
        out = Path(outs[0] if outs[0] is not None else scenes[0].output.dir)
        prepare_out_dir(out, force)
        summary = run_buildup(scenes[0], out, device, scene_dicts[0], probes[0], durable=durable)
        if on_done is not None:
            on_done(0, summary)
        return [summary]
    ck = None
    if restart is not None:  # all checks before any kernel runs
        if n != 1:
            raise ValueError("a restart continues one scene")
        ck = checkpoint.read(restart)
        checkpoint.check_scene(ck, scenes[0])
        outs = [Path(outs[0]) if outs[0] is not None else Path(restart).parent]
    else:
        if n > 1:
            check(scenes, device)  # before any folder is made
        outs = [Path(o if o is not None else sc.output.dir) for o, sc in zip(outs, scenes)]
        for out in outs:
            prepare_out_dir(out, force)
    cases = [_Case(sc, out, pr, sd, ck) for sc, out, pr, sd in zip(scenes, outs, probes, scene_dicts)]
    if ck is not None:  # the results to continue must be there before any kernel runs
        try:
            cases[0].open_writers()
        except (ValueError, OSError) as e:
            raise checkpoint.CheckpointError(f"{restart}: cannot continue the results in {outs[0]}: {e}") from None
    slots = n if not slots or slots >= n else int(slots)
    waiting = _Waiting(scenes, stream_key if slots < n else None)
    summaries = [None] * n
    progress = progress and n == 1
    while waiting.left:
        _drive(waiting.take(slots), cases, waiting, summaries, device, ck, progress, max_chunk, on_done, durable,
               probe_stops)
    return summaries


class _Waiting:
    """The scenes not started yet, in order, and by stream key (only when streaming)."""

    def __init__(self, scenes, key):
        self.key = key
        self.order = list(range(len(scenes)))
        self.keys = [key(sc) for sc in scenes] if key else None
        self.by_key = {}
        for i in self.order:
            self.by_key.setdefault(self.keys[i] if key else None, []).append(i)
        for q in self.by_key.values():
            q.reverse()  # pop() from the end: the first waiting scene
        self.taken = set()
        self.left = len(scenes)

    def _pop(self, q):
        while q:
            i = q.pop()
            if i not in self.taken:
                self.taken.add(i)
                self.left -= 1
                return i
        return None

    def take(self, m: int) -> list:
        """The next m scenes (or all that are left), in order: a new fill."""
        out = []
        while self.order and len(out) < m:
            i = self.order.pop(0)
            if i not in self.taken:
                self.taken.add(i)
                self.left -= 1
                out.append(i)
        return out

    def like(self, i: int):
        """The next waiting scene of scene i's stream key, or None."""
        if self.key is None:
            return None
        return self._pop(self.by_key.get(self.keys[i], []))


def _drive(slot, cases, waiting, summaries, device, ck, progress, max_chunk, on_done, durable,
           probe_stops=False) -> None:
    """Run the scenes cases[i] for i in slot as one batch, each slot taking the next waiting scene of its key
    when its own is done (Batch.refill), until every slot is done; each scene's summary is written as it
    finishes."""
    from .batch import Batch

    batch = Batch([cases[i].scene for i in slot], device)
    if waiting.keys:
        batch._keys = [waiting.keys[i] for i in slot]
    solver = batch.solver
    n = len(slot)
    for k, i in enumerate(slot):
        cases[i].view = batch.views[k]
    if ck is None:
        for i in slot:
            cases[i].open_writers()
        if solver.steps() == 0:
            solver.step()  # t = 0, dt = 0: B, sound speeds and effective masses of t = 0 (compiles the kernels)
        batch.invalidate()
        for i in slot:
            cases[i].start()
    else:
        checkpoint.restore(ck, solver)
        batch.invalidate()
        cases[slot[0]].tot = cases[slot[0]].view.body_totals()

    def finalize(i, k):
        case = cases[i]
        case.close_writers()
        summary = make_summary(case.scene, case.view, case.tot0, case.tot, case.wall0 + case.wall, case.status,
                               case.error, case.scene_dict)
        if n > 1:
            # the batch's stepping time until this scene finished (its scenes' shares add up to it)
            summary["batch"] = {"size": n, "position": k, "wall_time_s": t_prev - t_wall,
                                "graph": solver.graph is not None}
        if ck is not None:
            summary["restarted_from"] = {"file": str(ck.path), "time": ck.time, "steps": ck.steps}
        write_summary(case.out / "summary.json", summary, durable)
        summaries[i] = summary
        if on_done is not None:
            on_done(i, summary)

    def first_stops(ks_):
        c = solver.clock.numpy()
        for k in ks_:
            t = cases[slot[k]].first_stop()
            if t is None:
                cases[slot[k]].finish("completed")
                finalize(slot[k], k)
            else:
                c[k * ks.N_CLOCK + ks.T_STOP] = t
        solver.clock.assign(c)  # one small host->device copy per stop, not per step

    first_stops(range(n))
    bar = _Progress(cases[slot[0]].scene.scene.end_time, progress)
    t_wall = t_prev = time.perf_counter()
    try:
        while True:
            c, _ = batch.clock_values()
            changed = False
            freed = []
            for k, i in enumerate(slot):
                case = cases[i]
                if case.status != "running":
                    continue
                msg = batch.fault(k)
                if msg:
                    case.tot = case.view.body_totals()
                    case.frame(case.view.time())
                    case.finish("failed", msg)
                    finalize(i, k)
                    freed.append(k)
                    continue
                cs = c[k * ks.N_CLOCK:(k + 1) * ks.N_CLOCK]
                if not (cs[ks.T_NOW] >= cs[ks.T_STOP] and cs[ks.DT_HALF] == 0.0):
                    continue
                t_stop, is_hist, is_frame = case.stops[case.at]
                steps = case.view.steps()
                case.tot = case.view.body_totals()
                if is_hist:
                    case.row(t_stop, (t_stop - case.t_done) / max(1, steps - case.steps_done))
                    if probe_stops and t_stop < case.scene.scene.end_time:  # the end: the "end" call
                        case.probe_at("stop")
                if is_frame:
                    case.frame(t_stop)
                every = case.scene.output.checkpoint_every
                if every > 0 and (t_stop >= case.next_ck * (1 - 1e-12) or t_stop == case.scene.scene.end_time):
                    # at a stop (velocities synchronised), after its row and frame: taking it changes nothing
                    case.checkpoint(t_stop, case.wall0 + case.wall)
                case.t_done, case.steps_done = t_stop, steps
                case.at += 1
                bar.update(t_stop, steps)
                if case.at == len(case.stops):
                    case.finish("completed")
                    finalize(i, k)
                    freed.append(k)
                else:
                    c[k * ks.N_CLOCK + ks.T_STOP] = case.stops[case.at][0]
                    changed = True
            if changed:
                solver.clock.assign(c)
            refilled = []
            for k in freed:  # streaming: a freed slot takes the next waiting scene of its key
                j = waiting.like(slot[k])
                if j is not None:
                    batch.refill(k, cases[j].scene, waiting.keys[j])
                    slot[k] = j
                    cases[j].view = batch.views[k]
                    cases[j].open_writers()
                    refilled.append(k)
            if refilled:  # their priming step (at their t = 0 stop: dt = 0); the others take one step on
                batch.step(1)
                for k in refilled:
                    cases[slot[k]].start()
                first_stops(refilled)
                batch.invalidate()
                t_prev = _share(cases, slot, t_prev)
                continue
            running = [k for k, i in enumerate(slot) if cases[i].status == "running"]
            if not running:
                break
            needs = []
            for k in running:  # steps until the first scene may reach its stop
                cs = c[k * ks.N_CLOCK:(k + 1) * ks.N_CLOCK]
                dt = cs[ks.DT_HALF] if cs[ks.DT_HALF] > 0 else solver.dt_estimates[k]
                needs.append(max(1, math.ceil((cs[ks.T_STOP] - cs[ks.T_NOW]) / dt) + 1))
            batch.step(int(min(max_chunk, min(needs))))
            t_prev = _share(cases, slot, t_prev)
    except KeyboardInterrupt:  # Ctrl-C: say so in the summaries (the state may be mid-step: no new totals or frame)
        batch.invalidate()
        for k, i in enumerate(slot):
            case = cases[i]
            if case.status == "running":
                case.status, case.error = "interrupted", f"interrupted at t = {case.view.time():.6g} s"
                finalize(i, k)
        stopped = [cases[i] for i in slot if cases[i].status == "interrupted"]
        if not stopped:
            raise
        raise KeyboardInterrupt(stopped[0].error + f" (results so far in {stopped[0].out})") from None
    finally:
        bar.close()
        for i in slot:
            cases[i].close_writers()


def _share(cases, slot, t_prev: float) -> float:
    """Each running scene's share of the wall time since t_prev (its elements over the running scenes'):
    a batch's scene's wall_time_s is its share of the stepping time."""
    now = time.perf_counter()
    run = [cases[i] for i in slot if cases[i].status == "running"]
    work = [c.view.counts["particles"] + c.view.counts["cells"] for c in run]
    total = max(sum(work), 1)
    for c, w in zip(run, work):
        c.wall += (now - t_prev) * w / total
    return now


def run_scene(scene, out_dir: str | Path | None = None, device: str | None = None, force: bool = False,
              progress: bool = True, scene_dict: dict | None = None, probe=None,
              restart: str | Path | None = None) -> dict:
    """Run a scene into out_dir (run_scenes with one scene); ``probe(solver, "start" | "end")``, if given, is
    called after the t = 0 priming step and after the last step (also after a fault), e.g. to read back state
    (sweep metrics). ``restart``: a checkpoint.h5 of this scene to continue from, into the output folder that
    holds the run's results (default: the checkpoint's folder), whose history and frames are continued (no
    "start" probe). A run that goes unstable raises SimulationFault after writing its results."""
    summary = run_scenes([scene], [out_dir], device, force, progress, [scene_dict], [probe], restart)[0]
    if summary["status"] == "failed":
        out = out_dir if out_dir is not None else Path(restart).parent if restart is not None else scene.output.dir
        raise SimulationFault(summary["error"] + f" (results so far in {out})")
    return summary


def history_columns(scene) -> list:
    names = [b.name for b in scene.bodies]
    cols = list(HISTORY_COLUMNS)
    if scene.scene.geometry == "3d":
        cols[cols.index("py") + 1:cols.index("py") + 1] = ["pz"]
        cols[cols.index("peff_y") + 1:cols.index("peff_y") + 1] = ["peff_z"]
    if scene.output.dissipation:  # the ledger's sums so far (J), all bodies (summary.json "dissipation")
        cols += ["dissipated_contact", "dissipated_walls"]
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
    if scene.scene.geometry == "3d":
        r.update({"pz": tot[:, ks.TOT_PZ].sum(), "peff_z": tot[:, ks.TOT_PEFF_Z].sum()})
    if scene.output.dissipation:
        d = dissipation_sums(solver)
        r.update({"dissipated_contact": float(d["contact"].sum()) if d else 0.0,
                  "dissipated_walls": float(d["walls"].sum()) if d else 0.0})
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


def boundary_sums(solver) -> dict:
    """Per body (the run's or a batch's scene's own bodies): the heat received from walls with a temperature
    (J), the impulse (N s) and work (J) of the held velocities; zeros where the arrays are empty."""
    nb = len(solver.body_names)
    out = {"wall_heat": np.zeros(nb), "hold_work": np.zeros(nb), "hold_impulse": np.zeros((nb, solver.features.dim)),
           "has_wall_heat": False, "has_held": False}
    for sset, body in ((solver.p, "body"), (solver.mesh, "cell_body"), (solver.mesh, "node_body")):
        if sset is None:
            continue
        b = getattr(sset, body).numpy()
        if body != "node_body" and sset.wall_heat.shape[0]:
            out["wall_heat"] += np.bincount(b, sset.wall_heat.numpy(), minlength=nb)
            out["has_wall_heat"] = True
        if body != "cell_body" and sset.hold_work.shape[0]:
            out["hold_work"] += np.bincount(b, sset.hold_work.numpy(), minlength=nb)
            j = sset.hold_impulse.numpy()
            out["hold_impulse"] += np.column_stack([np.bincount(b, j[:, a], minlength=nb) for a in range(j.shape[1])])
            out["has_held"] = True
    return out


def dissipation_sums(solver) -> dict | None:
    """[output] dissipation: per body (the run's bodies) the kinetic energy the contact passes and the rigid walls
    took from its particles (J, summed in index order: kernels/ledger.py); None when not measured."""
    p = solver.p
    if not solver.features.dissipation or p is None:
        return None
    nb = len(solver.body_names)
    b = p.body.numpy()
    return {k: np.bincount(b, getattr(p, a).numpy(), minlength=nb) if getattr(p, a).shape[0] else np.zeros(nb)
            for k, a in (("contact", "contact_loss"), ("walls", "wall_loss"))}


def make_summary(scene, solver, tot0, tot, wall, status, error, scene_dict):
    # stationary rigid walls do no work (their friction's work stays in the bodies as internal energy); their
    # impulse, normal and tangential, enters the momentum balance. Gravity g is an external force: its work
    # g . sum m (x - x0) (the first mass moments) and its impulse g M t enter the balances.
    g = np.asarray(getattr(scene.scene, "gravity", (0.0, 0.0)), dtype=np.float64)
    dim = 3 if scene.scene.geometry == "3d" else 2  # the slots of each axis (kernels/clock.py: TOT_P, ...)
    P, PEFF, J, M = (list(a[:dim]) for a in (ks.TOT_P, ks.TOT_PEFF, ks.TOT_J, ks.TOT_M))
    w_gravity = float(g @ (tot[:, M] - tot0[:, M]).sum(axis=0))
    # the heat of walls with a temperature and the work of held velocities come from outside (since t = 0;
    # a restart's accumulators come with its checkpoint)
    bnd = boundary_sums(solver)
    w_bnd = float(bnd["wall_heat"].sum() + bnd["hold_work"].sum())
    e0 = tot0[:, ks.TOT_KE].sum() + tot0[:, ks.TOT_IE].sum()
    e1 = tot[:, ks.TOT_KE].sum() + tot[:, ks.TOT_IE].sum() - w_gravity - w_bnd
    diss = dissipation_sums(solver)  # [output] dissipation: the named losses join the balance
    if diss is not None:
        e1 += float(diss["contact"].sum() + diss["walls"].sum())
    axes = [0] if solver.features.axisymmetric else list(range(dim))  # radial momentum of rings is not conserved
    p0 = tot0[:, P].sum(axis=0)
    p1 = tot[:, P].sum(axis=0)
    j = (tot[:, J] - tot0[:, J]).sum(axis=0)
    hold = bnd["hold_impulse"].sum(axis=0)  # (dim,)
    j = j + g * tot0[:, ks.TOT_MASS].sum() * solver.time() + np.pad(hold, (0, dim - len(hold)))  # tot0: at t = 0
    scale = max(np.abs(tot0[:, P]).sum(), 1e-300)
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
            **({"z_min": tot[k, ks.TOT_ZMIN], "z_max": tot[k, ks.TOT_ZMAX]} if dim == 3 else {}),
            "mass": tot[k, ks.TOT_MASS], "momentum": [tot[k, a] for a in P],
            "effective_mass_momentum": [tot[k, a] for a in PEFF],
            "kinetic_energy": tot[k, ks.TOT_KE], "internal_energy": tot[k, ks.TOT_IE],
            "plastic_work": tot[k, ks.TOT_WP], "heat": tot[k, ks.TOT_HEAT],
            "max_temperature": tot[k, ks.TOT_TMAX] if has_t else t_temp[b],
            "max_plastic_strain": tot[k, ks.TOT_EPSMAX],
            "peak_pressure": tot[k, ks.TOT_PEAK_P],
            "peak_temperature": tot[k, ks.TOT_PEAK_T] if has_t else t_temp[b],
            "wall_impulse": [tot[k, a] for a in J],
            **({"wall_heat": float(bnd["wall_heat"][k])} if bnd["has_wall_heat"] else {}),
            **({"held_impulse": bnd["hold_impulse"][k].tolist(), "held_work": float(bnd["hold_work"][k])}
               if bnd["has_held"] else {}),
            **({"dissipated_contact": float(diss["contact"][k]), "dissipated_walls": float(diss["walls"][k])}
               if diss is not None else {}),
            "centre_of_mass": [tot[k, a] / tot[k, ks.TOT_MASS] for a in M],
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
        # relative to the energy there was and that gravity brought (a body that starts at rest and falls)
        "energy_error": (e1 - e0) / (e0 + abs(w_gravity) + abs(w_bnd)) if e0 + abs(w_gravity) + abs(w_bnd) != 0
        else 0.0,
        "momentum_error": mom_err,
        "gravity_work": w_gravity,  # J (per unit depth in plane strain): in energy_error's balance
        "boundary_work": w_bnd,  # J: the walls' heat plus the held velocities' work, in energy_error's balance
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
    if diss is not None:
        summary["dissipation"] = {
            "contact": float(diss["contact"].sum()), "walls": float(diss["walls"].sum()),
            "total": float(diss["contact"].sum() + diss["walls"].sum()),
            "measured": "kinetic energy (J) removed by the kinematic contact passes (bond ties included) and the "
                        "rigid walls at each step's synchronous velocity; counted in energy_error. Per body "
                        "(dissipated_contact): the passes' change of its particles' kinetic energy (a master's "
                        "share may be negative: it gains what its slaves push)"}
    summary.update(solver.stage_summaries())  # what each stage adds (the contact stage: "contacts")
    if error:
        summary["error"] = error
    if scene_dict is not None:
        summary["resolved_scene"] = scene_dict
    return summary
