"""Range of motion (ROM) of a logged flexion: the highest humerothoracic flexion the model still reaches.

Definition (issue 6, item 4; also in the README):

    ROM = the highest achieved humerothoracic flexion (column ``flexion_deg``) over the samples of the
    raising phase at which the model still **reaches**, i.e. at which the achieved flexion is within
    ``tolerance_deg`` of the target flexion (column ``target_flexion_deg``):
    ``|target_flexion_deg − flexion_deg| ≤ tolerance_deg``, and, where the log has the humerus
    landmarks' tracking errors (columns ``tracking_error_EM_mm``, ``tracking_error_EL_mm``), both are at
    most ``max_landmark_error_mm`` (default 25 mm: an arc of 5° at the 28.4 cm from GH to the epicondyles,
    2 · 284 mm · sin 2.5° = 24.8 mm). The landmark condition matters where the arm has lost its target:
    a flailing arm passes through the target *angle* with the elbow 20 cm away (measured, ssp-ssc); an
    overshoot beyond the tolerance is not reaching either.
    The raising phase is the log from its first sample up to and including the first sample at which the
    target flexion reaches its maximum over the log.

- The tolerance defaults to 5°: about the accuracy of skin-marker humerothoracic elevation angles.
  Hamming et al. 2012 (J Biomech 45:1161, "The accuracy of measuring glenohumeral motion with a surface
  humeral cuff"; bone pins vs surface sensors, 19 subjects) found average absolute errors of 0–4° in humeral
  elevation; a lag below ~5° cannot be told apart from measurement error of the motion the model tracks.
- Runs that stop early (a diverged scenario's partial log) use the samples they have: the raising phase
  then ends at the highest target in the log, and the ROM is the highest flexion reached before the log
  ends — a lower bound of the ROM the full run would have had. Samples with NaN flexion or target never
  count as reaching. A log without any reaching sample (or without samples) has ROM = NaN.
- The ROM is read off the samples (no interpolation between them), so its resolution is the flexion
  change per logged sample.

>>> import numpy as np
>>> from shoulder_drake.analysis.rom import range_of_motion
>>> target = np.linspace(10.0, 150.0, 141)               # 1° per sample
>>> achieved = np.minimum(target, 100.0)                  # the arm stalls at 100°
>>> range_of_motion(achieved, target)                     # still "reaching" up to target 105°
100.0
>>> range_of_motion(target, target)                       # tracking fine: ROM = the peak
150.0
>>> range_of_motion(achieved[:60], target[:60])           # partial log (stopped at target 69°)
69.0
>>> flung = np.where(target > 60, target + 20.0, target)  # past its target: not reaching
>>> range_of_motion(flung, target)
60.0
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DEFAULT_MAX_LANDMARK_ERROR_MM",
    "DEFAULT_TOLERANCE_DEG",
    "LANDMARK_ERROR_COLUMNS",
    "MIN_TARGET_PEAK_DEG",
    "raising_phase_end",
    "range_of_motion",
    "reaching_mask",
    "rom_from_timeseries",
]

#: Largest lag of the achieved behind the target flexion at which the model still "reaches", degrees.
#: Source: Hamming et al. 2012 (J Biomech 45:1161): skin/surface humeral elevation errors of 0–4° on
#: average against bone pins, so a lag up to ~5° is within the accuracy of the tracked motion itself.
DEFAULT_TOLERANCE_DEG = 5.0
#: Largest humerus landmark (EM, EL) tracking error at which the model still reaches, mm: the 5° arc at the
#: model's GH-epicondyle distance (284 mm, sdf/shoulder.sdf), 2 · 284 · sin(2.5°) = 24.8 mm.
DEFAULT_MAX_LANDMARK_ERROR_MM = 25.0
#: The ROM measures the model's limit only when the target flexion goes at least this high, degrees (the study
#: tracks a flexion to 150°, issue 6; active flexion reaches 160-180° in vivo): below it the ROM is bounded by
#: the target (the study's runner says so in its progress line and in ``summary.json``).
MIN_TARGET_PEAK_DEG = 150.0
#: The landmark-error columns used (extra columns of the timeseries).
LANDMARK_ERROR_COLUMNS = ("tracking_error_EM_mm", "tracking_error_EL_mm")


def _arrays(flexion_deg: ArrayLike, target_flexion_deg: ArrayLike) -> tuple[NDArray, NDArray]:
    flex = np.asarray(flexion_deg, dtype=float)
    target = np.asarray(target_flexion_deg, dtype=float)
    if flex.ndim != 1 or target.shape != flex.shape:
        raise ValueError(
            f"flexion_deg and target_flexion_deg: expected two 1-D arrays of equal length, got shapes "
            f"{flex.shape} and {target.shape}"
        )
    return flex, target


def raising_phase_end(target_flexion_deg: ArrayLike) -> int:
    """Number of samples in the raising phase: up to and including the first maximum of the target.

    Args:
        target_flexion_deg: target humerothoracic flexion per sample, in log (time) order, degrees.

    Returns:
        n such that samples ``[:n]`` form the raising phase; 0 for an empty log or an all-NaN target.
    """
    target = np.asarray(target_flexion_deg, dtype=float)
    if target.ndim != 1:
        raise ValueError(f"target_flexion_deg: expected a 1-D array, got shape {target.shape}")
    finite = np.isfinite(target)
    if not finite.any():
        return 0
    return int(np.argmax(np.where(finite, target, -np.inf))) + 1


def reaching_mask(
    flexion_deg: ArrayLike,
    target_flexion_deg: ArrayLike,
    *,
    tolerance_deg: float = DEFAULT_TOLERANCE_DEG,
    landmark_error_mm: ArrayLike | None = None,
    max_landmark_error_mm: float = DEFAULT_MAX_LANDMARK_ERROR_MM,
) -> NDArray[np.bool_]:
    """Samples at which the model reaches (NaN → False): ``|target − achieved| ≤ tolerance_deg`` and, if
    given, every landmark error ≤ ``max_landmark_error_mm``.

    Args:
        flexion_deg: achieved humerothoracic flexion per sample, degrees.
        target_flexion_deg: target humerothoracic flexion per sample, degrees.
        tolerance_deg: largest difference that still counts as reaching, degrees (≥ 0).
        landmark_error_mm: optional (N,) or (N, k) humerus landmark tracking errors, mm.
        max_landmark_error_mm: the largest landmark error that still counts as reaching, mm.

    Returns:
        bool array, one entry per sample (all phases; combine with :func:`raising_phase_end`).
    """
    flex, target = _arrays(flexion_deg, target_flexion_deg)
    if not (np.isfinite(tolerance_deg) and tolerance_deg >= 0.0):
        raise ValueError(f"tolerance_deg: must be a finite angle ≥ 0 in degrees, got {tolerance_deg}")
    ok = np.abs(target - flex) <= tolerance_deg  # False where either is NaN
    if landmark_error_mm is not None:
        err = np.asarray(landmark_error_mm, dtype=float).reshape(len(flex), -1)
        ok &= np.all(err <= max_landmark_error_mm, axis=1)
    return ok


def range_of_motion(
    flexion_deg: ArrayLike,
    target_flexion_deg: ArrayLike,
    *,
    tolerance_deg: float = DEFAULT_TOLERANCE_DEG,
    landmark_error_mm: ArrayLike | None = None,
    max_landmark_error_mm: float = DEFAULT_MAX_LANDMARK_ERROR_MM,
) -> float:
    """ROM of one run, by the module's definition.

    Args:
        flexion_deg: achieved humerothoracic flexion per sample, in time order, degrees.
        target_flexion_deg: target humerothoracic flexion per sample, degrees.
        tolerance_deg: largest difference that still counts as reaching, degrees (default 5°, see
            :data:`DEFAULT_TOLERANCE_DEG`).
        landmark_error_mm, max_landmark_error_mm: see :func:`reaching_mask`.

    Returns:
        ROM in degrees; NaN if no sample of the raising phase reaches (or the log is empty).
    """
    flex, target = _arrays(flexion_deg, target_flexion_deg)
    n = raising_phase_end(target)
    err = None
    if landmark_error_mm is not None:
        err = np.asarray(landmark_error_mm, dtype=float).reshape(len(flex), -1)[:n]
    ok = reaching_mask(flex[:n], target[:n], tolerance_deg=tolerance_deg, landmark_error_mm=err,
                       max_landmark_error_mm=max_landmark_error_mm)
    if not ok.any():
        return float("nan")
    return float(np.max(flex[:n][ok]))


def rom_from_timeseries(
    timeseries: pd.DataFrame,
    *,
    tolerance_deg: float = DEFAULT_TOLERANCE_DEG,
    source: str = "timeseries",
) -> float:
    """ROM of a logged run from its table (columns ``flexion_deg`` and ``target_flexion_deg``; the humerus
    landmark errors :data:`LANDMARK_ERROR_COLUMNS` where the log has them).

    Args:
        timeseries: one row per sample in time order (see ``study_io``), angles in degrees.
        tolerance_deg: see :func:`range_of_motion`.
        source: the file the table came from, for error messages.

    Returns:
        ROM in degrees (NaN if none of the raising phase reaches).

    Raises:
        ValueError: a needed column is missing (the message names ``source`` and the column).
    """
    for col in ("flexion_deg", "target_flexion_deg"):
        if col not in timeseries.columns:
            raise ValueError(f"{source}: missing column '{col}' (needed for the range of motion)")
    present = [c for c in LANDMARK_ERROR_COLUMNS if c in timeseries.columns]
    return range_of_motion(
        timeseries["flexion_deg"].to_numpy(dtype=float),
        timeseries["target_flexion_deg"].to_numpy(dtype=float),
        tolerance_deg=tolerance_deg,
        landmark_error_mm=timeseries[present].to_numpy(dtype=float) if present else None,
    )
