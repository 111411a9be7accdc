"""The study's tables: ROM per scenario and the mean JRF difference of each scenario from intact.

- ``rom.csv``: ``scenario, torn, reverse, rom_deg`` — ROM by the definition in ``rom`` (degrees).
- ``jrf_difference.csv``: ``scenario, torn, reverse, mean_jrf_difference_pct`` — for each scenario other
  than ``intact`` (the reference itself is left out), the mean over a common flexion grid of
  ``100·(|JRF|_s − |JRF|_intact) / |JRF|_intact`` (%). Every scenario is paired with ``intact``, the
  ``+rev`` scenarios too (so ``ssp+rev`` shows the effect of tear and implant together, not of the implant
  alone). Raising phase only (see ``rom.raising_phase_end``); the grid runs from the larger of the two
  curves' minimum flexions to the smaller of their maxima in 1° steps, both |JRF| curves interpolated
  linearly on it. No overlap → NaN.

``torn`` is the torn muscles joined with ``'+'`` (``''`` for intact), ``reverse`` a bool. A failed
scenario's partial log is used as far as it goes (its ROM is then a lower bound; ``summary.json`` says
which scenarios failed).

>>> import tempfile, pathlib
>>> from shoulder_drake.analysis.study_io import load_study
>>> from shoulder_drake.analysis.synthetic import write_synthetic_study
>>> from shoulder_drake.analysis.tables import jrf_difference_table, rom_table
>>> tmp = tempfile.TemporaryDirectory()
>>> study_dir = pathlib.Path(tmp.name) / "study"
>>> _ = write_synthetic_study(study_dir, scenarios=("intact", "ssp"),
...                           specs={"ssp": {"jrf_scale": 1.2, "stall_deg": 120.0, "gain_after_stall": 0.0}})
>>> study = load_study(study_dir)
>>> rom_table(study).values.tolist()
[['intact', '', False, 150.0], ['ssp', 'supraspinatus', False, 120.0]]
>>> round(float(jrf_difference_table(study)["mean_jrf_difference_pct"].iloc[0]), 6)
20.0
>>> tmp.cleanup()
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from shoulder_drake.analysis.rom import (
    DEFAULT_TOLERANCE_DEG,
    LANDMARK_ERROR_COLUMNS,
    raising_phase_end,
    reaching_mask,
    rom_from_timeseries,
)
from shoulder_drake.analysis.study_io import Study, write_csv_atomic

__all__ = [
    "GRID_STEP_DEG",
    "JRF_DIFFERENCE_COLUMNS",
    "JRF_DIFFERENCE_FILE",
    "OUTCOME_COLUMNS",
    "REFERENCE_SCENARIO",
    "ROM_COLUMNS",
    "ROM_FILE",
    "flexion_curve",
    "jrf_difference_table",
    "mean_jrf_difference_pct",
    "rom_table",
    "scenario_outcomes",
    "write_tables",
]

ROM_FILE = "rom.csv"
JRF_DIFFERENCE_FILE = "jrf_difference.csv"
ROM_COLUMNS = ("scenario", "torn", "reverse", "rom_deg")
JRF_DIFFERENCE_COLUMNS = ("scenario", "torn", "reverse", "mean_jrf_difference_pct")
REFERENCE_SCENARIO = "intact"
#: Spacing of the common flexion grid (issue 6 / brief: 1° steps).
GRID_STEP_DEG = 1.0


def flexion_curve(timeseries: pd.DataFrame, column: str, *, tracked_only: bool = True
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A logged quantity as a function of flexion over the raising phase.

    Takes the raising phase (up to the first peak of ``target_flexion_deg``), with ``tracked_only`` only
    up to its last sample at which the model still reaches its target (the ROM's criterion,
    :func:`shoulder_drake.analysis.rom.reaching_mask`: the loads of an arm that has lost its target are
    not loads of the motion), drops samples with NaN, and keeps only the samples at which ``flexion_deg``
    reaches a new maximum, so the curve is a function of flexion (the value at the first time each
    flexion is reached; a stalled or wobbling arm does not fold the curve back).

    Args:
        timeseries: a validated log (``study_io``), angles in degrees.
        column: the quantity, e.g. ``"jrf_N"``.
        tracked_only: cut the curve where the model last reaches its target.

    Returns:
        (flexion in degrees, strictly increasing; the column's values at those samples).
    """
    n = raising_phase_end(timeseries["target_flexion_deg"].to_numpy(dtype=float))
    if tracked_only:
        present = [c for c in LANDMARK_ERROR_COLUMNS if c in timeseries.columns]
        reach = reaching_mask(timeseries["flexion_deg"].to_numpy(dtype=float)[:n],
                              timeseries["target_flexion_deg"].to_numpy(dtype=float)[:n],
                              landmark_error_mm=timeseries[present].to_numpy(dtype=float)[:n] if present else None)
        n = int(np.flatnonzero(reach)[-1]) + 1 if reach.any() else 0
    flex = timeseries["flexion_deg"].to_numpy(dtype=float)[:n]
    vals = timeseries[column].to_numpy(dtype=float)[:n]
    ok = np.isfinite(flex) & np.isfinite(vals)
    flex, vals = flex[ok], vals[ok]
    if len(flex) == 0:
        return flex, vals
    prev_max = np.concatenate(([-np.inf], np.maximum.accumulate(flex)[:-1]))
    new_max = flex > prev_max
    return flex[new_max], vals[new_max]


def mean_jrf_difference_pct(
    flexion_deg: ArrayLike,
    jrf_N: ArrayLike,
    ref_flexion_deg: ArrayLike,
    ref_jrf_N: ArrayLike,
    *,
    step_deg: float = GRID_STEP_DEG,
) -> float:
    """Mean relative difference of a |JRF| curve from a reference curve over their common flexion range.

    Args:
        flexion_deg: the scenario's flexion, strictly increasing, degrees.
        jrf_N: its |JRF| at those flexions, N.
        ref_flexion_deg: the reference (intact) flexion, strictly increasing, degrees.
        ref_jrf_N: the reference |JRF|, N (> 0 on the common range).
        step_deg: grid spacing, degrees.

    Returns:
        mean over the grid ``lo, lo+step, … ≤ hi`` (lo = larger of the two minima, hi = smaller of the two
        maxima) of ``100·(jrf − ref)/ref`` with both curves interpolated linearly, in %; NaN if the
        curves do not overlap (or either is empty).
    """
    curves = []
    inputs = {"flexion_deg": (flexion_deg, jrf_N), "ref_flexion_deg": (ref_flexion_deg, ref_jrf_N)}
    for name, (x, y) in inputs.items():
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if x.ndim != 1 or y.shape != x.shape:
            raise ValueError(
                f"{name}: expected 1-D flexion and |JRF| arrays of equal length, got {x.shape}, {y.shape}"
            )
        if np.any(np.diff(x) <= 0.0) or not np.all(np.isfinite(x)):
            raise ValueError(f"{name}: flexion must be finite and strictly increasing (use flexion_curve)")
        curves.append((x, y))
    if not step_deg > 0.0:
        raise ValueError(f"step_deg: must be > 0, got {step_deg}")
    (x, y), (xr, yr) = curves
    if len(x) == 0 or len(xr) == 0:
        return float("nan")
    lo, hi = max(x[0], xr[0]), min(x[-1], xr[-1])
    if hi < lo:
        return float("nan")
    grid = lo + step_deg * np.arange(int(np.floor((hi - lo) / step_deg + 1e-9)) + 1)
    grid = np.minimum(grid, hi)  # guard the last point against round-off past hi
    s = np.interp(grid, x, y)
    r = np.interp(grid, xr, yr)
    return float(np.mean(100.0 * (s - r) / r))


def rom_table(study: Study, *, tolerance_deg: float = DEFAULT_TOLERANCE_DEG) -> pd.DataFrame:
    """ROM of every scenario in the study (columns ``scenario, torn, reverse, rom_deg``, rom in degrees)."""
    rows = [
        (log.name, log.torn_label, bool(log.reverse),
         rom_from_timeseries(log.timeseries, tolerance_deg=tolerance_deg, source=str(log.path)))
        for log in study.scenarios.values()
    ]
    return pd.DataFrame(rows, columns=list(ROM_COLUMNS)).astype({"reverse": bool, "rom_deg": float})


def jrf_difference_table(study: Study, *, reference: str = REFERENCE_SCENARIO) -> pd.DataFrame:
    """Mean |JRF| difference of each scenario from the reference (intact), in % (see the module docstring).

    Raises:
        ValueError: the reference scenario is not in the study.
    """
    if reference not in study:
        raise ValueError(
            f"{study.directory}: the JRF difference needs the reference scenario {reference!r}, "
            f"which is not in the study (present: {list(study.names)})"
        )
    ref = study[reference]
    xr, yr = flexion_curve(ref.timeseries, "jrf_N")
    rows = []
    for log in study.scenarios.values():
        if log.name == reference:
            continue
        x, y = flexion_curve(log.timeseries, "jrf_N")
        rows.append((log.name, log.torn_label, bool(log.reverse), mean_jrf_difference_pct(x, y, xr, yr)))
    return pd.DataFrame(rows, columns=list(JRF_DIFFERENCE_COLUMNS)).astype(
        {"reverse": bool, "mean_jrf_difference_pct": float}
    )


def write_tables(
    study: Study,
    out_dir: str | os.PathLike | None = None,
    *,
    tolerance_deg: float = DEFAULT_TOLERANCE_DEG,
) -> dict[str, Path]:
    """Write ``rom.csv`` and (if ``intact`` is present) ``jrf_difference.csv`` atomically; without
    ``intact`` an earlier ``jrf_difference.csv`` in ``out_dir`` is removed.

    Args:
        study: the loaded study.
        out_dir: destination folder (default: the study folder).
        tolerance_deg: ROM tolerance, degrees.

    Returns:
        ``{"rom": path, "jrf_difference": path}`` (the latter only when the reference scenario is present).
    """
    out = Path(out_dir) if out_dir is not None else study.directory
    written = {"rom": write_csv_atomic(rom_table(study, tolerance_deg=tolerance_deg), out / ROM_FILE)}
    if REFERENCE_SCENARIO in study:
        written["jrf_difference"] = write_csv_atomic(jrf_difference_table(study), out / JRF_DIFFERENCE_FILE)
    else:  # an earlier study's table must not pass for this one's
        (out / JRF_DIFFERENCE_FILE).unlink(missing_ok=True)
    return written


#: The outcome columns of :func:`scenario_outcomes` (a sweep's ``sweep.csv``), in order.
OUTCOME_COLUMNS = ("rom_deg", "mean_jrf_N", "mean_jrf_bw_pct", "peak_jrf_N", "peak_jrf_bw_pct", "stable_fraction",
                   "peak_jsf_N", "max_upward_rotation_deg")


def scenario_outcomes(timeseries: pd.DataFrame, *, tolerance_deg: float = DEFAULT_TOLERANCE_DEG) -> dict[str, float]:
    """One run's outcomes over its tracked raise (:func:`flexion_curve`, as the study's figures and tables):
    ROM (deg), mean and peak |JRF| (N and %BW), the stable fraction of the raise, the peak shear (N) and the
    largest scapular upward rotation (deg); NaN where the run tracked no raise.

    >>> from shoulder_drake.analysis.synthetic import synthetic_timeseries
    >>> out = scenario_outcomes(synthetic_timeseries())
    >>> list(out) == list(OUTCOME_COLUMNS), out["stable_fraction"] <= 1.0
    (True, True)
    """
    out = {"rom_deg": rom_from_timeseries(timeseries, tolerance_deg=tolerance_deg)}
    _, jrf = flexion_curve(timeseries, "jrf_N")
    _, bw = flexion_curve(timeseries, "jrf_bw_pct")
    _, stable = flexion_curve(timeseries, "stable")
    _, jsf = flexion_curve(timeseries, "jsf_N")
    _, up = flexion_curve(timeseries, "scapula_upward_rotation_deg")

    def stat(values, fn):
        return float(fn(values)) if len(values) else float("nan")

    out.update(mean_jrf_N=stat(jrf, np.mean), mean_jrf_bw_pct=stat(bw, np.mean), peak_jrf_N=stat(jrf, np.max),
               peak_jrf_bw_pct=stat(bw, np.max), stable_fraction=stat(np.asarray(stable, float), np.mean),
               peak_jsf_N=stat(jsf, np.max), max_upward_rotation_deg=stat(up, np.max))
    return out
