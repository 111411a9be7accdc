"""Running scenarios and the study: simulation, logs, failure isolation, tables and figures.

:func:`run_scenario` simulates one scenario and writes ``DIR/<scenario>/timeseries.csv``
(one row per log period; each row is the mean over the plant steps of that period,
the joint-load columns computed from the mean JRF vector); a scenario that
diverges (non-finite state, the scapula sinking into the thorax, a membrane deep in
a wrap surface, a Drake error) stops with a clear error, its log so far kept and
flagged ``failed``. :func:`run_study` runs scenarios in worker processes, prints a
line per finished scenario and live progress of the running ones (:mod:`shoulder_drake.study.progress`),
writes ``summary.json`` and every table and figure
(:mod:`shoulder_drake.analysis.report`); the other scenarios finish when one fails.
Scenarios that differ only in their tears share one set-up (:mod:`shoulder_drake.study.preparation`),
made once in its own worker before them; a failed set-up fails its scenarios only.
Outputs are written atomically. Results do not depend on the number of workers.
"""

from __future__ import annotations

import importlib.metadata
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from shoulder_drake import __version__
from shoulder_drake.analysis.opensim_files import export_scenario, landmark_trajectory, write_landmarks
from shoulder_drake.analysis.outputs import Sample, timeseries_columns
from shoulder_drake.analysis.rom import MIN_TARGET_PEAK_DEG
from shoulder_drake.analysis.study_io import STATUS_FAILED, STATUS_OK, write_json_atomic, write_timeseries
from shoulder_drake.skeleton.scapulothoracic import ScapulothoracicGeometry
from shoulder_drake.study.diagram import build_scenario_diagram
from shoulder_drake.study.preparation import preparation_key, prepare
from shoulder_drake.study.scenario import Scenario
from shoulder_drake.study.progress import Progress, ProgressBoard
from shoulder_drake.study.recording import ReplayRecorder
from shoulder_drake.study.workers import ProcessRunner, report_progress, single_threaded_blas

#: Divergence limits (m), physical arguments: 20 mm of the scapula's contact into the thorax ellipsoid takes
#: 10 kN at the contact's 5e5 N/m (sdf/shoulder.sdf), 15x body weight, far beyond any load of an arm raise, so
#: only a diverging simulation gets there; a membrane node 30 mm inside a wrap surface is deeper than the
#: radius of any wrap cylinder (8-20 mm, sdf/muscles.toml): it has gone through a surface, not pressed on it.
MAX_SCAPULOTHORACIC_PENETRATION = 0.02
MAX_WRAP_DEPTH = 0.03
#: How often the divergence checks run (s of simulated time).
CHECK_PERIOD = 0.05
#: A scenario stops (status ok, ``stopped`` says why) when a humerus landmark (EM or EL) is this far from its
#: target (m): 4x the ROM's 25 mm (shoulder_drake.analysis.rom), the arm no longer follows the motion. What
#: came after was a flailing arm (measured: elbow 0.2-0.5 m off target, the GH joint whipped into the
#: BallRpyJoint's pitch singularity, membranes inverted): no posture of the motion, and no ROM sample.
TRACKING_LOST = 0.10
_HUMERUS_LANDMARKS = ("EM", "EL")


class ScenarioDiverged(RuntimeError):
    """A scenario's simulation left the physically meaningful range; the message says how and when."""


@dataclass
class ScenarioResult:
    """Outcome of one scenario."""

    name: str
    status: str
    wall_time_s: float
    simulated_s: float
    error: str | None = None
    timeseries: Path | None = None
    info: dict = field(default_factory=dict)


def _timeseries(sd, context, upto: float | None = None, finite_prefix: bool = False) -> pd.DataFrame:
    """The logged samples, averaged into bins of the scenario's log period, as ``timeseries.csv``'s table
    (:func:`_samples`)."""
    return pd.DataFrame(timeseries_columns(_samples(sd, context, upto, finite_prefix)))


def _samples(sd, context, upto: float | None = None, finite_prefix: bool = False) -> Sample:
    """The logged samples, averaged into bins of the scenario's log period.

    With ``finite_prefix`` (a failed run) only the rows before the first one holding a non-finite logged
    value are kept: a blow-up can reach the logs between two divergence checks, and its rows are no
    posture (nor can the joint-load columns be computed from them)."""
    logs = {name: log.FindLog(context) for name, log in sd.logs.items()}
    t = logs["jrf_G"].sample_times()
    data = {name: log.data() for name, log in logs.items()}
    n = min(len(log.sample_times()) for log in logs.values())
    t = t[:n]
    if upto is not None:
        keep = t <= upto + 1e-12
        t, n = t[keep], int(keep.sum())
    period = sd.scenario.log_period_s
    bins = np.floor((t + 1e-9) / period).astype(int)
    edges = np.flatnonzero(np.diff(bins)) + 1
    starts = np.concatenate([[0], edges]) if n else np.zeros(0, int)

    def binned_mean(name):
        x = data[name][:, :n]
        return np.add.reduceat(x, starts, axis=1) / np.diff(np.concatenate([starts, [n]]))[None, :] if n else x

    times = (bins[starts] + 1) * period if n else np.zeros(0)
    means = {name: binned_mean(name) for name in data}
    if finite_prefix and n:
        finite = np.logical_and.reduce([np.isfinite(m).all(axis=0) for m in means.values()])
        rows = int(np.argmin(finite)) if not finite.all() else len(finite)
        means = {name: m[:, :rows] for name, m in means.items()}
        times = times[:rows]

    return Sample(np.minimum(times, t[-1] if n else 0.0), means, sd.muscles.segment_names, sd.landmark_names,
                  sd.model.glenoid_outline, sd.model.body_weight)


def _write_opensim_files(sd, sample: Sample, folder: Path) -> None:
    """``landmarks.trc`` from the logged landmarks, then the Storage files (:mod:`analysis.opensim_files`)."""
    names = sd.monitor.landmark_names
    positions = sample.means["landmarks"].T.reshape(-1, len(names), 3)
    write_landmarks(folder, landmark_trajectory(sample.time, names, positions))
    export_scenario(folder)


def _check(sd, context) -> None:
    """Raise :class:`ScenarioDiverged` if the state left the meaningful range."""
    plant = sd.model.plant
    pc = plant.GetMyContextFromRoot(context)
    t = context.get_time()
    x = plant.GetPositionsAndVelocities(pc)
    if not np.all(np.isfinite(x)):
        raise ScenarioDiverged(f"non-finite skeleton state at t = {t:.3f} s")
    mstate = sd.membranes.membrane_state(sd.membranes.GetMyContextFromRoot(context))
    if not (np.all(np.isfinite(mstate.x)) and np.all(np.isfinite(mstate.v))):
        raise ScenarioDiverged(f"non-finite membrane state at t = {t:.3f} s")
    geometry = getattr(sd, "_st_geometry", None)
    if geometry is None:
        geometry = sd._st_geometry = ScapulothoracicGeometry.from_model(sd.model)
    gaps, _, _ = geometry.gaps(plant.EvalBodyPoseInWorld(pc, sd.model.bodies["thorax"]),
                               plant.EvalBodyPoseInWorld(pc, sd.model.bodies["scapula"]))
    if gaps.min() < -MAX_SCAPULOTHORACIC_PENETRATION:
        raise ScenarioDiverged(f"the scapula sank {-gaps.min() * 1e3:.0f} mm into the thorax at t = {t:.3f} s")
    diag = sd.membranes.GetOutputPort("diagnostics").Eval(sd.membranes.GetMyContextFromRoot(context)).reshape(-1, 6)
    if diag[:, 5].max(initial=0.0) > MAX_WRAP_DEPTH:
        k = int(np.argmax(diag[:, 5]))
        raise ScenarioDiverged(f"membrane {sd.muscles.segment_names[k]} is {diag[k, 5] * 1e3:.0f} mm inside a wrap "
                               f"surface at t = {t:.3f} s")


def simulate_scenario(sd, *, progress: Callable[[float, float, float], None] | None = None,
                      end_time: float | None = None, recorder: ReplayRecorder | None = None,
                      stop_when_tracking_lost: bool = True, phases: dict | None = None):
    """Simulate a built :class:`~shoulder_drake.study.diagram.ScenarioDiagram`.

    Args:
        sd: the scenario diagram.
        progress: called at every check with the simulated time [s], the end time [s] and the flexion [deg].
        end_time: s (default: the motion's end).
        stop_when_tracking_lost: stop when EM or EL is :data:`TRACKING_LOST` from its target.
        recorder: if given, captures a replay frame at the start and at every check
            (:class:`~shoulder_drake.study.recording.ReplayRecorder`).
        phases: if given, receives the wall times (s) of the two parts: ``settle_s`` (the initial context: the
            membranes settled under the holding activations; set before the first step) and ``simulate_s``.

    Returns:
        (context, error message or None, simulated time, why it stopped early or None).
    """
    start = time.perf_counter()
    context = sd.create_initial_context()
    settled = time.perf_counter()
    if phases is not None:
        phases["settle_s"] = settled - start
    simulator = sd.create_simulator(context)
    simulator.Initialize()
    if recorder is not None:
        recorder.capture(context)
    end = sd.end_time if end_time is None else end_time
    error = stopped = None
    names = list(sd.landmark_names)
    humerus = [names.index(n) for n in _HUMERUS_LANDMARKS if n in names]
    controller_context = sd.controller.GetMyContextFromRoot(context)
    inject = os.environ.get("SHOULDER_DRAKE_INJECT_NAN")  # test hook: "<scenario>@<time>"
    try:
        t = 0.0
        while t < end - 1e-12:
            if inject and inject.split("@")[0] == sd.scenario.name and t + CHECK_PERIOD > float(inject.split("@")[1]):
                # one membrane node velocity, as a blow-up would start; it spreads until the next check
                mc = sd.membranes.GetMyMutableContextFromRoot(context)
                state = sd.membranes.membrane_state(mc)
                free = np.setdiff1d(np.arange(len(state.v)), sd.muscles.membranes.attached)
                state.v[free[-1], 0] = np.nan
                sd.membranes.set_membrane_state(mc, state)
                inject = None
            t = min(end, t + CHECK_PERIOD)
            simulator.AdvanceTo(t)
            _check(sd, context)
            if recorder is not None:
                recorder.capture(context)
            if progress is not None:
                flexion = sd.monitor.GetOutputPort("flexion").Eval(sd.monitor.GetMyContextFromRoot(context))[0]
                progress(t, end, float(np.degrees(flexion)))
            if stop_when_tracking_lost and humerus:
                err = sd.controller.GetOutputPort("tracking_error").Eval(controller_context)[humerus]
                if err.max() > TRACKING_LOST:
                    k = int(np.argmax(err))
                    stopped = (f"tracking lost at t = {t:.2f} s: {_HUMERUS_LANDMARKS[k]} {1e3 * err[k]:.0f} mm from "
                               f"its target (> {1e3 * TRACKING_LOST:.0f} mm)")
                    break
    except (ScenarioDiverged, FloatingPointError, RuntimeError, ValueError) as err:
        error = f"{type(err).__name__}: {err}"
    except SystemExit as err:  # a Drake assertion (DRAKE_THROW_UNLESS / DRAKE_DEMAND) on non-finite numbers
        error = f"Drake assertion: {err}"
    if phases is not None:
        phases.update(settle_s=settled - start, simulate_s=time.perf_counter() - settled)
    return context, error, context.get_time(), stopped


def run_scenario(scenario: Scenario, out_dir: str | Path, *, progress: Callable[[Progress], None] | None = None,
                 preparation=None) -> ScenarioResult:
    """Build, simulate and log one scenario into ``out_dir/<scenario.name>/``.

    Args:
        scenario: the scenario.
        out_dir: the study folder.
        progress: called with a :class:`~shoulder_drake.study.progress.Progress` at every divergence check.
        preparation: its tear-independent set-up (:func:`shoulder_drake.study.preparation.prepare`, shared
            with other scenarios); made here when None (and then counted in the wall time).

    Never raises for a failed simulation: the result has ``status == "failed"`` and the error; the
    partial log is written (flagged in ``summary.json`` by :func:`run_study`).
    """
    start = time.perf_counter()
    folder = Path(out_dir) / scenario.name
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "timeseries.csv").unlink(missing_ok=True)  # an earlier run's log must not pass for this one's
    try:
        sd = build_scenario_diagram(scenario, preparation=preparation)
    except Exception as err:  # bad input: no log, a clear error
        return ScenarioResult(scenario.name, STATUS_FAILED, time.perf_counter() - start, 0.0,
                              f"{type(err).__name__}: {err}")
    built = time.perf_counter()
    phases = {"build_s": built - start}

    def report(t: float, end: float, flexion_deg: float) -> None:
        wall = time.perf_counter() - start
        progress(Progress(scenario.name, t, end, flexion_deg, wall, phases["build_s"] + phases.get("settle_s", 0.0)))

    recorder = ReplayRecorder(sd)
    context, error, simulated, stopped = simulate_scenario(sd, progress=report if progress is not None else None,
                                                           phases=phases, recorder=recorder)
    failed = error is not None
    sample = _samples(sd, context, finite_prefix=failed)  # a failed run: the rows before the blow-up
    path = write_timeseries(pd.DataFrame(timeseries_columns(sample)), folder / "timeseries.csv", allow_nan=failed)
    try:
        _write_opensim_files(sd, sample, folder)
        opensim_error = None
    except Exception as err:  # the run and its log stand; the OpenSim files are made from them (export)
        opensim_error = f"{type(err).__name__}: {err}"
    try:
        recorder.save(folder)
        replay_error = None
    except Exception as err:  # the run and its log stand without a replay
        replay_error = f"{type(err).__name__}: {err}"
    info = {
        "motion": sd.motion.source,
        "motion_residual_rms_mm": sd.motion.paths.rms_residual_mm,
        "segments": list(sd.muscles.segment_names),
        "nodes": int(sd.muscles.membranes.n_nodes),
        "elements": int(sd.muscles.membranes.elements.n_elements),
        "resolution": list(scenario.mesh_resolution),
        "qp_failures": int(sd.controller.GetOutputPort("failures").Eval(sd.controller.GetMyContextFromRoot(context))[0]),
        "stopped": stopped,
        "opensim_files_error": opensim_error,
        "replay_data_error": replay_error,
        "target_peak_deg": float(np.degrees(np.max(sd.motion.flexion))),  # of the motion, not of the log
    }
    info["rom_bounded_by_target"] = round(info["target_peak_deg"]) < MIN_TARGET_PEAK_DEG
    wall = time.perf_counter() - start
    info["real_time_factor"] = simulated / wall if wall > 0 else float("nan")
    info["peak_rss_mib"] = _peak_rss_mib()
    info["phase_wall_s"] = {**phases, "write_s": wall - sum(phases.values())}
    return ScenarioResult(scenario.name, STATUS_FAILED if failed else STATUS_OK, wall, simulated, error, path, info)


def _peak_rss_mib() -> float:
    """Peak resident memory of this process so far (MiB; NaN where unsupported)."""
    try:
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB
    except (ImportError, OSError):
        return float("nan")


def _worker(scenario: Scenario, out_dir: str, preparation=None) -> ScenarioResult:
    """One scenario in a worker process; an exception (a bug, not a divergence) is reported by the
    :class:`~shoulder_drake.study.workers.ProcessRunner` and fails this scenario only."""
    if os.environ.get("SHOULDER_DRAKE_INJECT_ABORT") == scenario.name:  # test hook: the worker dies (C++ abort)
        os.abort()
    return run_scenario(scenario, out_dir, preparation=preparation, progress=report_progress)


def installed_version(distribution: str) -> str | None:
    """The installed version of a Python distribution (``pip show``'s), or None if it is not installed."""
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        module = {"drake": "pydrake"}.get(distribution, distribution)
        return getattr(sys.modules.get(module), "__version__", None)


def _versions() -> dict:
    versions = {"shoulder_drake": __version__, "shoulder_drake_commit": code_commit()}
    versions.update({name: installed_version(name) for name in ("drake", "numpy", "scipy", "pandas", "matplotlib")})
    versions.update({"python": sys.version.split()[0], "platform": platform.platform(), "cpu_count": os.cpu_count()})
    return versions


def code_commit(folder: str | Path | None = None) -> str | None:
    """The git commit of the code that runs (of ``folder``, default this package's checkout), with "+dirty"
    if its tracked files have uncommitted changes; None outside a git checkout or without git. Recorded in
    ``summary.json`` so that a result can be traced to the code that made it."""
    import subprocess

    where = Path(folder) if folder is not None else Path(__file__).resolve().parent

    def git(*args):
        return subprocess.run(["git", "-C", str(where), *args], capture_output=True, text=True, timeout=10)

    try:
        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return None
        dirty = git("status", "--porcelain", "--untracked-files=no")
        return head.stdout.strip() + ("+dirty" if dirty.returncode == 0 and dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def _settings(s: Scenario) -> dict:
    import dataclasses

    d = dataclasses.asdict(s)
    d["motion"] = str(s.motion) if s.motion else "synthetic anterior flexion"
    d["mesh_dir"] = str(s.mesh_dir) if s.mesh_dir else None
    d["muscles"] = str(s.muscles) if s.muscles else "sdf/muscles.toml (built in)"
    return d


def run_study(scenarios: list[Scenario], out_dir: str | Path, *, workers: int = 2, report: bool = True,
              validate: bool = True, stream=sys.stdout) -> dict:
    """Run scenarios (in ``workers`` processes), write ``summary.json`` and the tables and figures.

    Args:
        scenarios: the scenarios (unique names).
        out_dir: the study folder; ``<scenario>/timeseries.csv`` each, the tables, ``figures/``.
        workers: worker processes.
        report: write the tables and figures (:func:`shoulder_drake.analysis.report.make_report`).
        validate: with ``report``, also ``validation.md`` / ``validation.csv`` when ``intact`` ran
            (:func:`shoulder_drake.analysis.validation.validate_study`); otherwise an earlier
            validation in the folder is removed.

    Returns:
        The summary (also written to ``out_dir/summary.json``); ``summary["validation"]`` the validation's
        outcome (``passed``, the counts) when it was made.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = [s.name for s in scenarios]
    if len(set(names)) != len(names):
        raise ValueError(f"duplicate scenario names: {names}")
    start = time.perf_counter()
    results: dict[str, ScenarioResult] = {}
    # scenarios that differ only in their tears (and controller settings) share one set-up
    groups: dict[str, list[Scenario]] = {}
    for s in scenarios:
        groups.setdefault(preparation_key(s), []).append(s)
    preparations: dict[int, dict] = {}  # group -> its set-up's record

    board = ProgressBoard(stream)  # live lines of the running scenarios, above them the finished ones

    def line(r: ScenarioResult) -> None:
        tail = f"ok, {r.simulated_s:.2f} s simulated" if r.status == STATUS_OK else f"FAILED: {r.error.splitlines()[0]}"
        if r.info.get("stopped"):
            tail += f" (stopped: {r.info['stopped']})"
        if r.info.get("rom_bounded_by_target"):
            tail += (f" (target peaks at {r.info['target_peak_deg']:.0f}° < {MIN_TARGET_PEAK_DEG:.0f}°: its ROM "
                     f"is bounded by the target)")
        board.done(r.name)
        board.write(f"[{len(results)}/{len(scenarios)}] {r.name:18s} {r.wall_time_s:7.1f} s wall "
                    f"(elapsed {time.perf_counter() - start:6.1f} s)  {tail}\n")

    def prep_line(record: dict) -> None:
        what = (f"{record['wall_time_s']:7.1f} s wall" if record["error"] is None
                else f"FAILED: {record['error'].splitlines()[0]}")
        board.write(f"[set-up] {', '.join(record['scenarios'])}: meshes, motion, passive membranes {what} "
                    f"(elapsed {time.perf_counter() - start:6.1f} s)\n")

    # Every set-up and every scenario runs in a fresh ("spawn") worker process of its own with
    # single-threaded BLAS, also for one worker: the numbers then do not depend on the number of workers or
    # on what a worker ran before (serial = parallel, bit for bit), the workers do not compete for the
    # cores, each scenario's peak memory is its own, and a worker that dies fails its own task only
    # (shoulder_drake.study.workers). The children inherit the BLAS settings from the environment,
    # which is restored afterwards.
    with single_threaded_blas():
        for s in scenarios:  # an earlier run's log must not pass for this one's (also if this one never starts)
            (out / s.name / "timeseries.csv").unlink(missing_ok=True)
        try:
            runner = ProcessRunner(workers, on_progress=board.update)
            tasks = {}
            for k, group in enumerate(groups.values()):  # each group's set-up first, its scenarios when it is done
                tasks[("set-up", k)] = group
                runner.submit(("set-up", k), prepare, group[0])
            for key, ok, value in runner.finished():
                task = tasks.pop(key)
                if key[0] == "set-up":
                    # not ok: bad input (a motion file, a muscle data file) or a dead worker; its scenarios fail
                    preparation, error = (value, None) if ok else (None, value)
                    record = {"scenarios": [s.name for s in task], "error": error,
                              "wall_time_s": preparation.wall_time_s if preparation is not None else None}
                    preparations[key[1]] = record
                    prep_line(record)
                    for s in task:
                        if preparation is None:
                            r = ScenarioResult(s.name, STATUS_FAILED, 0.0, 0.0, f"preparation failed: {error}")
                            results[r.name] = r
                            line(r)
                        else:
                            tasks[("scenario", s.name)] = s
                            runner.submit(("scenario", s.name), _worker, s, str(out), preparation)
                    continue
                # a scenario; not ok: its worker process died (a C++ abort, out of memory, ...), the others go on
                r = value if ok else ScenarioResult(task.name, STATUS_FAILED, 0.0, 0.0, value)
                results[r.name] = r
                line(r)
        finally:
            board.close()
    summary = {
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "versions": _versions(),
        "workers": workers,
        "wall_time_s": time.perf_counter() - start,
        "preparations": [preparations[k] for k in sorted(preparations)],
        "scenarios": {
            s.name: {
                "status": results[s.name].status,
                "torn": list(s.torn),
                "reverse": s.reverse,
                "wall_time_s": results[s.name].wall_time_s,
                "preparation_wall_time_s": next((p["wall_time_s"] for p in preparations.values()
                                                 if s.name in p["scenarios"]),
                                                None),
                "simulated_s": results[s.name].simulated_s,
                "error": results[s.name].error,
                "settings": _settings(s),
                **results[s.name].info,
            }
            for s in scenarios
        },
    }
    write_json_atomic(summary, out / "summary.json")
    if report:
        from shoulder_drake.analysis.report import make_report

        try:
            summary["report"] = {k: str(v) for k, v in make_report(out).items()}
        except Exception as err:  # a report that cannot be made (e.g. intact failed) must not lose the runs
            summary["report_error"] = f"{type(err).__name__}: {err}"
        _validation_into(summary, out, validate and "intact" in results)
        if "report" in summary:
            from shoulder_drake.analysis.report_html import write_report_html

            try:
                summary["report"]["report_html"] = str(write_report_html(out))
            except Exception as err:  # the tables, figures and runs stand
                summary["report_error"] = f"{type(err).__name__}: {err}"
        write_json_atomic(summary, out / "summary.json")
    return summary


def _validation_into(summary: dict, out: Path, validate: bool) -> None:
    """Write the validation of the intact run into the study folder (or remove an earlier one)."""
    from shoulder_drake.analysis.validation import VALIDATION_CSV, VALIDATION_MD, validate_study, write_validation

    for name in (VALIDATION_MD, VALIDATION_CSV):  # an earlier run's validation must not pass for this one's
        (out / name).unlink(missing_ok=True)
    if not validate:
        return
    try:
        validation = validate_study(out)
        summary.setdefault("report", {}).update({k: str(v) for k, v in write_validation(validation, out).items()})
        summary["validation"] = {"passed": validation.passed, "counts": validation.counts}
    except Exception as err:  # as for the report: the runs are kept
        summary["validation_error"] = f"{type(err).__name__}: {err}"
