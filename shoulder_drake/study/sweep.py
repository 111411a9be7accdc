"""Implant design sweeps: many scenarios from one file, on this machine's workers or a Dask cluster, resumable.

A sweep file (TOML) names a base scenario and what varies::

    [base]                      # any scenario field, as in a scenario file ([base.implant], [base.controller], ...)
    reverse = true
    resolution = "test"
    [grid]                      # each key a scenario field -> a list of values; the cases are their product
    "implant.cor_medial_m" = [0.0, 0.01, 0.019]
    torn = [[], ["ssp", "isp", "tmi"]]
    # [[cases]]                 # or (also) a list of cases, each a table of fields

Besides scenario fields (dotted for tables: ``"implant.cor_offset_G_m"``, ``"controller.activation_weight"``),
four scalars move the implant in the glenoid frame G: ``implant.cor_medial_m`` and ``implant.cor_inferior_m``
(the centre of rotation), ``implant.humerus_medial_m`` and ``implant.humerus_inferior_m`` (negative: lateral,
superior); the other offsets stay the base's (Boileau 2005 by default).

Each case is a scenario with a stable id, the hash of its settings (:func:`case_id`), and runs into its own
folder ``DIR/cases/<id>/``, written atomically (run in a temporary folder, then renamed), with ``case.json``
(its parameters, status, error and outcomes). A sweep started again on the same ``DIR`` with the same file
runs only the cases without a folder or with a failed one (``resume``); one case failing (an error, a dead
worker) is recorded and the sweep goes on. ``DIR/sweep.csv`` has a row per case (parameters, status, the
outcomes of :func:`shoulder_drake.analysis.tables.scenario_outcomes`), ``DIR/maps/`` heat maps of each
outcome over the first two numeric swept parameters (one per value of the others), ``DIR/summary.json``
the versions and wall times.

Engines: the project's process runner (:class:`~shoulder_drake.study.workers.ProcessRunner`: each case in a
fresh process, as the study) or Dask distributed (``dask_address`` or ``dask_local``): ``client.map`` over the
cases with one thread per worker process, each returning a small record (paths and numbers).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import os
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from shoulder_drake.analysis.study_io import STATUS_FAILED, STATUS_OK, load_timeseries, write_csv_atomic, write_json_atomic
from shoulder_drake.analysis.tables import OUTCOME_COLUMNS, scenario_outcomes
from shoulder_drake.paths import read_toml
from shoulder_drake.study.scenario import ScenarioError, scenario_from_table

CASES_DIR = "cases"
CASE_FILE = "case.json"
SWEEP_FILE = "sweep.json"
SWEEP_CSV = "sweep.csv"
MAPS_DIR = "maps"
#: The implant's scalar offsets a sweep may vary: name -> (vector field, index, sign).
IMPLANT_SCALARS = {"implant.cor_medial_m": ("cor_offset_G_m", 0, -1.0),
                   "implant.cor_inferior_m": ("cor_offset_G_m", 1, -1.0),
                   "implant.humerus_medial_m": ("humerus_offset_G_m", 0, -1.0),
                   "implant.humerus_inferior_m": ("humerus_offset_G_m", 1, -1.0)}


class SweepError(ValueError):
    """A sweep file or folder that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class Case:
    """One case of a sweep: its id, the parameters that vary (field -> value) and its scenario table."""

    id: str
    params: dict
    table: dict


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)


def case_id(table: dict) -> str:
    """A case's stable id: the first 12 hex digits of the SHA-1 of its scenario table (sorted keys)."""
    return hashlib.sha1(_canonical(table).encode()).hexdigest()[:12]


def _set(table: dict, key: str, value: Any, where: str) -> None:
    if key in IMPLANT_SCALARS:
        field, index, sign = IMPLANT_SCALARS[key]
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise SweepError(f"{where}: '{key}' values must be numbers (m), got {value!r}")
        implant = table.setdefault("implant", {})
        if field not in implant:
            from shoulder_drake.skeleton.model import ReverseImplant

            implant[field] = list(getattr(ReverseImplant.default(), field))
        implant[field] = list(implant[field])
        implant[field][index] = sign * float(value)
        return
    parts = key.split(".")
    target = table
    for part in parts[:-1]:
        target = target.setdefault(part, {})
        if not isinstance(target, dict):
            raise SweepError(f"{where}: '{key}': '{part}' is not a table")
    target[parts[-1]] = value


def load_sweep(path: str | os.PathLike) -> tuple[list[Case], dict]:
    """The cases of a sweep file, and the file's content (for ``sweep.json``).

    Raises:
        SweepError: a missing or malformed file, an unknown section, a grid entry that is not a non-empty
            list, or a case that is not a valid scenario (the scenario's own error, with the file and case).
    """
    path = Path(path)
    config = read_toml(path, SweepError, "the sweep file")
    unknown = set(config) - {"base", "grid", "cases"}
    if unknown:
        raise SweepError(f"{path}: unknown section(s) {', '.join(sorted(unknown))} (known: base, grid, cases)")
    base = config.get("base", {})
    grid = config.get("grid", {})
    listed = config.get("cases", [])
    if not isinstance(base, dict) or not isinstance(grid, dict) or not isinstance(listed, list):
        raise SweepError(f"{path}: [base] and [grid] must be tables, [[cases]] a list of tables")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SweepError(f"{path}: grid entry '{key}' must be a non-empty list of values, got {values!r}")
    combos = [dict(zip(grid, combo)) for combo in itertools.product(*grid.values())] if grid else []
    combos += [dict(c) for c in listed]
    if not combos:
        combos = [{}]
    cases, seen = [], set()
    for k, params in enumerate(combos):
        where = f"{path} case {k + 1} ({_canonical(params)})"
        table = copy.deepcopy(base)
        for key, value in params.items():
            _set(table, key, value, where)
        table.pop("name", None)
        cid = case_id(table)
        if cid in seen:
            continue
        seen.add(cid)
        table["name"] = f"case-{cid}"
        try:
            scenario_from_table(table, where, path.parent)
        except ScenarioError as err:
            raise SweepError(str(err)) from None
        cases.append(Case(cid, params, table))
    return cases, {"file": str(path), "base": base, "grid": grid, "cases": listed}


def _case_folder(out: Path, cid: str) -> Path:
    return out / CASES_DIR / cid


def run_case(case: Case, out_dir: str, base_dir: str) -> dict:
    """Run one case into ``out_dir/cases/<id>/`` (atomically: a temporary folder renamed at the end) and
    return its record (parameters, status, error, outcomes, wall time): small, plain, picklable."""
    from shoulder_drake.study.runner import run_scenario

    out = Path(out_dir)
    final = _case_folder(out, case.id)
    for stale in (out / CASES_DIR).glob(f".tmp-{case.id}-*"):  # an interrupted earlier try of this case
        shutil.rmtree(stale, ignore_errors=True)
    tmp = out / CASES_DIR / f".tmp-{case.id}-{os.getpid()}"
    tmp.mkdir(parents=True)
    start = time.perf_counter()
    record = {"id": case.id, "params": case.params, "status": STATUS_FAILED, "error": None,
              **{k: float("nan") for k in OUTCOME_COLUMNS}}
    if os.environ.get("SHOULDER_DRAKE_INJECT_ABORT") == case.table["name"]:  # test hook: the worker dies
        os.abort()
    try:
        scenario = scenario_from_table(case.table, f"case {case.id}", Path(base_dir))
        result = run_scenario(scenario, tmp)
        record["status"], record["error"] = result.status, result.error
        if result.timeseries is not None and Path(result.timeseries).is_file():
            record.update(scenario_outcomes(load_timeseries(result.timeseries, allow_nan=True)))
        record["simulated_s"] = result.simulated_s
        record["stopped"] = result.info.get("stopped")
    except Exception as err:  # a bad case: recorded, the sweep goes on
        record["error"] = f"{type(err).__name__}: {err}"
    record["wall_time_s"] = time.perf_counter() - start
    write_json_atomic(record, tmp / CASE_FILE)
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    return record


def _done(out: Path, cid: str) -> dict | None:
    path = _case_folder(out, cid) / CASE_FILE
    if not path.is_file():
        return None
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return record if record.get("status") == STATUS_OK else None


def run_sweep(config_path: str | os.PathLike, out_dir: str | os.PathLike, *, workers: int = 2,
              dask_address: str | None = None, dask_local: int | None = None, resume: bool = True,
              case_index: int | None = None, stream=sys.stdout) -> pd.DataFrame:
    """Run a sweep (the cases not done yet) and write its table, maps and summary; returns the table.

    Args:
        config_path: the sweep file.
        out_dir: the sweep folder.
        workers: processes at a time of the local engine.
        dask_address, dask_local: run on a Dask cluster at that scheduler address, or on a local one of that
            many worker processes (needs ``pip install 'shoulder-drake[dask]'``).
        resume: skip the cases whose folder holds a finished ``ok`` run (the default); False runs every case.
        case_index: run only this case (1-based, in the file's order) and write nothing else: a job array's
            task (``$SLURM_ARRAY_TASK_ID``); a later call without it collects the table.

    Raises:
        SweepError: a bad file, or ``out_dir`` holding a sweep of another file's content.
    """
    config_path = Path(config_path)
    cases, config = load_sweep(config_path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    recorded = out / SWEEP_FILE
    fingerprint = hashlib.sha1(_canonical(config | {"file": None}).encode()).hexdigest()
    if recorded.is_file():
        earlier = json.loads(recorded.read_text())
        if earlier.get("fingerprint") != fingerprint:
            raise SweepError(f"{out}: holds a sweep of another configuration ({earlier.get('config', {}).get('file')});"
                             " use another folder")
    else:
        write_json_atomic({"fingerprint": fingerprint, "config": config, "case_ids": [c.id for c in cases]}, recorded)
    if case_index is not None:
        if not 1 <= case_index <= len(cases):
            raise SweepError(f"{config_path}: case index {case_index} out of 1..{len(cases)}")
        record = run_case(cases[case_index - 1], str(out), str(config_path.parent))
        stream.write(f"case {case_index}/{len(cases)} {record['id']}: {record['status']}\n")
        return pd.DataFrame([record])
    start = time.perf_counter()
    todo = [c for c in cases if not (resume and _done(out, c.id))]
    stream.write(f"shoulder-drake sweep: {len(cases)} case(s), {len(cases) - len(todo)} done before, "
                 f"{len(todo)} to run -> {out}\n")
    stream.flush()
    engine = "local"
    if todo and (dask_address or dask_local):
        engine = f"dask {dask_address or f'local x {dask_local}'}"
        records = _run_dask(todo, out, config_path.parent, dask_address, dask_local, stream)
    elif todo:
        records = _run_local(todo, out, config_path.parent, workers, stream)
    else:
        records = []
    wall = time.perf_counter() - start
    table = sweep_table(out, cases)
    write_csv_atomic(table, out / SWEEP_CSV)
    maps = write_maps(table, out / MAPS_DIR)
    from shoulder_drake.study.runner import _versions

    write_json_atomic({"created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "versions": _versions(),
                       "engine": engine, "workers": dask_local or workers, "wall_time_s": wall,
                       "cases_run": len(todo), "cases": len(cases),
                       "case_wall_time_s": {r["id"]: r.get("wall_time_s") for r in records},
                       "failed": [r["id"] for r in records if r.get("status") != STATUS_OK],
                       "maps": [str(p) for p in maps]}, out / "summary.json")
    stream.write(f"done in {wall:.1f} s: {int((table['status'] == STATUS_OK).sum())}/{len(table)} ok; "
                 f"{out / SWEEP_CSV}\n")
    stream.flush()
    return table


def _line(stream, k: int, n: int, record: dict) -> None:
    tail = "ok" if record.get("status") == STATUS_OK else f"FAILED: {str(record.get('error')).splitlines()[0]}"
    stream.write(f"[{k}/{n}] {record['id']} {_canonical(record['params'])}: {tail} "
                 f"({record.get('wall_time_s', float('nan')):.1f} s)\n")
    stream.flush()


def _run_local(todo: list[Case], out: Path, base: Path, workers: int, stream) -> list[dict]:
    from shoulder_drake.study.workers import ProcessRunner, single_threaded_blas

    runner = ProcessRunner(workers)
    by_id = {c.id: c for c in todo}
    for case in todo:
        runner.submit(case.id, run_case, case, str(out), str(base))
    records = []
    with single_threaded_blas():
        for key, ok, value in runner.finished():
            if not ok:  # the worker died: record the case as failed, its folder as well
                value = _failed_record(out, by_id[key], value)
            records.append(value)
            _line(stream, len(records), len(todo), value)
    return records


def _failed_record(out: Path, case: Case, error: str) -> dict:
    record = {"id": case.id, "params": case.params, "status": STATUS_FAILED, "error": error,
              **{k: float("nan") for k in OUTCOME_COLUMNS}, "wall_time_s": float("nan")}
    folder = _case_folder(out, case.id)
    folder.mkdir(parents=True, exist_ok=True)
    write_json_atomic(record, folder / CASE_FILE)
    return record


def _run_dask(todo: list[Case], out: Path, base: Path, address: str | None, local: int | None, stream) -> list[dict]:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise SweepError("--dask needs the optional dask.distributed: pip install 'shoulder-drake[dask]'") from None
    cluster = None
    if address is None:
        cluster = LocalCluster(n_workers=int(local), threads_per_worker=1, processes=True, dashboard_address=None,
                               env={"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})
    client = Client(address if address is not None else cluster)
    try:
        futures = client.map(run_case, todo, out_dir=str(out), base_dir=str(base), pure=False,
                             key=[f"case-{c.id}" for c in todo])
        by_key = {f.key: c for f, c in zip(futures, todo)}
        records = []
        for future in as_completed(futures):
            try:
                record = future.result()
            except Exception as err:  # a lost worker, a killed task: the case fails, the sweep goes on
                record = _failed_record(out, by_key[future.key], f"{type(err).__name__}: {err}")
            records.append(record)
            _line(stream, len(records), len(todo), record)
        return records
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def sweep_table(out: Path, cases: list[Case]) -> pd.DataFrame:
    """``sweep.csv``: one row per case (in the file's order) from its ``case.json``: the swept parameters,
    status, error and outcomes (a case not run yet: status ``missing``)."""
    rows = []
    for case in cases:
        path = _case_folder(out, case.id) / CASE_FILE
        record = json.loads(path.read_text()) if path.is_file() else {"status": "missing"}
        row = {"case": case.id}
        for key, value in case.params.items():
            row[key] = "+".join(value) if isinstance(value, list) and all(isinstance(v, str) for v in value) \
                else (json.dumps(value) if isinstance(value, (list, dict)) else value)
        row["status"] = record.get("status")
        row.update({k: record.get(k, float("nan")) for k in OUTCOME_COLUMNS})
        row["error"] = (str(record.get("error")).splitlines()[0] if record.get("error") else "")
        rows.append(row)
    table = pd.DataFrame(rows)
    if "torn" in table:  # no tear: the cuff is intact
        table["torn"] = table["torn"].replace("", "intact")
    return table


def write_maps(table: pd.DataFrame, folder: Path) -> list[Path]:
    """Heat maps of each outcome over the first two numeric swept parameters, one per combination of the
    other swept parameters (e.g. per tear); none when fewer than two numeric parameters vary."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from shoulder_drake.analysis.study_io import write_figure_atomic

    fixed = {"case", "status", "error", *OUTCOME_COLUMNS}
    params = [c for c in table.columns if c not in fixed]
    numeric = [c for c in params if pd.api.types.is_numeric_dtype(table[c]) and table[c].nunique() > 1]
    if len(numeric) < 2:
        return []
    x_key, y_key = numeric[:2]
    others = [c for c in params if c not in (x_key, y_key)]
    written = []
    groups = table.groupby(others, dropna=False) if others else [((), table)]
    for group_key, group in groups:
        label = "_".join(str(v) for v in (group_key if isinstance(group_key, tuple) else (group_key,))) or "all"
        xs, ys = np.sort(group[x_key].unique()), np.sort(group[y_key].unique())
        for outcome in OUTCOME_COLUMNS:
            grid = np.full((len(ys), len(xs)), np.nan)
            for _, row in group.iterrows():
                grid[np.searchsorted(ys, row[y_key]), np.searchsorted(xs, row[x_key])] = row[outcome]
            fig = Figure(figsize=(5.0, 4.0), layout="constrained")
            FigureCanvasAgg(fig)
            ax = fig.subplots()
            image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs])
            ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
            for (i, j), v in np.ndenumerate(grid):
                if np.isfinite(v):
                    ax.text(j, i, f"{v:.3g}", ha="center", va="center", fontsize=7, color="w")
            ax.set_xlabel(x_key)
            ax.set_ylabel(y_key)
            fig.colorbar(image, ax=ax, label=outcome)
            ax.set_title(f"{outcome} ({', '.join(others)} = {label})" if others else outcome, fontsize=8)
            written.append(write_figure_atomic(fig, folder / f"{outcome}__{label}.png".replace("/", "-")))
    return written
