"""Reading C3D motion-capture files (the labs' format) with ``ezc3d``, an optional extra
(``pip install shoulder-drake[c3d]``).

:func:`read_c3d` gives the same :class:`~shoulder_drake.motion.trc.MarkerTrajectory` as
:func:`~shoulder_drake.motion.trc.read_trc` (metres, lab frame, NaN = missing) from the file's 3-D points:
the labels ``POINT:LABELS`` (``LABELS2``, ... continued), the unit ``POINT:UNITS`` (mm, cm or m), the rate
``POINT:RATE`` and the points themselves; a point with a negative residual, or NaN, is missing. The gap policy
is that of TRC files. :func:`read_markers` reads either format by the file's suffix.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from shoulder_drake.motion.trc import GAP_POLICIES, UNITS_TO_METRES, GapPolicy, MarkerTrajectory, read_trc


class C3dFormatError(ValueError):
    """A C3D file this reader cannot use; the message names the file and the field, marker or frame."""


def _parameter(c3d, where: str, group: str, name: str, *, required: bool = True):
    params = c3d["parameters"]
    if group in params and name in params[group]:
        return params[group][name]["value"]
    if required:
        raise C3dFormatError(f"{where}: parameter {group}:{name} missing")
    return None


def read_c3d(path: str | os.PathLike, *, gaps: GapPolicy = "raise") -> MarkerTrajectory:
    """Read the 3-D points of a C3D file as marker trajectories in metres.

    Args:
        path: the ``.c3d`` file.
        gaps: missing values: ``"raise"`` (an error naming the first marker and frame), ``"interpolate"``
            (interior gaps linearly in time) or ``"keep"`` (NaN), as for TRC files.

    Raises:
        ImportError: ezc3d is not installed (the message says how to install it).
        C3dFormatError: an unreadable file, unknown units, no points, duplicate labels, or a gap the policy
            does not allow.
    """
    if gaps not in GAP_POLICIES:
        raise ValueError(f"gaps must be 'raise', 'interpolate' or 'keep', got {gaps!r}")
    try:
        import ezc3d
    except ImportError:
        raise ImportError("reading C3D files needs the optional package ezc3d: "
                          "pip install 'shoulder-drake[c3d]' (or pip install ezc3d)") from None
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise C3dFormatError(f"{where}: no such file")
    try:
        c3d = ezc3d.c3d(str(path))
    except Exception as err:  # ezc3d raises RuntimeError / IOError for what it cannot parse
        raise C3dFormatError(f"{where}: not a readable C3D file ({type(err).__name__}: {err})") from None
    labels = list(_parameter(c3d, where, "POINT", "LABELS"))
    for k in range(2, 100):  # LABELS2, LABELS3, ...: more than 255 points
        more = _parameter(c3d, where, "POINT", f"LABELS{k}", required=False)
        if more is None:
            break
        labels += list(more)
    labels = [str(label).strip() for label in labels]
    units = str((_parameter(c3d, where, "POINT", "UNITS") or [""])[0]).strip()
    if units not in UNITS_TO_METRES:
        raise C3dFormatError(f"{where}: POINT:UNITS is {units!r}; expected one of {', '.join(UNITS_TO_METRES)}")
    rate = float(np.asarray(_parameter(c3d, where, "POINT", "RATE")).ravel()[0])
    if not rate > 0:
        raise C3dFormatError(f"{where}: POINT:RATE must be positive, got {rate}")
    points = np.asarray(c3d["data"]["points"], dtype=float)  # (4, n_points, n_frames), homogeneous
    if points.ndim != 3 or points.shape[1] == 0 or points.shape[2] == 0:
        raise C3dFormatError(f"{where}: no 3-D points")
    if points.shape[1] != len(labels):
        raise C3dFormatError(f"{where}: {points.shape[1]} points but {len(labels)} POINT:LABELS")
    duplicate = sorted({n for n in labels if labels.count(n) > 1})
    if duplicate:
        raise C3dFormatError(f"{where}: duplicate point label(s) {', '.join(duplicate)}")
    xyz = np.transpose(points[:3], (2, 1, 0)).copy()  # (frames, points, 3)
    residuals = c3d["data"]["meta_points"]["residuals"] if "meta_points" in c3d["data"] else None
    if residuals is not None:
        res = np.asarray(residuals, dtype=float).reshape(points.shape[1], points.shape[2]).T
        xyz[res < 0] = np.nan
    first = int(np.asarray(c3d["header"]["points"]["first_frame"]).ravel()[0])
    time = (first + np.arange(xyz.shape[0])) / rate
    notes = [f"read {path.name}: {xyz.shape[0]} frames, {len(labels)} markers, units {units}"]
    missing = np.isnan(xyz).any(axis=2)
    if missing.any():
        if gaps == "raise":
            f, m = np.argwhere(missing)[0]
            raise C3dFormatError(f"{where}: marker {labels[m]} missing at frame {first + f} (t = {time[f]:g} s); "
                                 f"{int(missing.sum())} missing sample(s) in all. Pass gaps='interpolate' (scenario "
                                 "field motion_gaps, CLI --motion-gaps) to fill interior gaps linearly, or gaps='keep'")
        if gaps == "interpolate":
            for m in np.flatnonzero(missing.any(axis=0)):
                bad = missing[:, m]
                if bad[0] or bad[-1]:
                    f = int(np.flatnonzero(bad)[0] if bad[0] else np.flatnonzero(bad)[-1])
                    raise C3dFormatError(f"{where}: marker {labels[m]} missing at frame {first + f}, at the start or "
                                         "end of the record: it cannot be interpolated")
                good = np.flatnonzero(~bad)
                for axis in range(3):
                    xyz[bad, m, axis] = np.interp(time[bad], time[good], xyz[good, m, axis])
                notes.append(f"{labels[m]}: interpolated {int(bad.sum())} missing sample(s)")
        else:
            notes.append(f"{int(missing.sum())} missing sample(s) kept as NaN")
    return MarkerTrajectory(time, tuple(labels), xyz * UNITS_TO_METRES[units], rate, where, notes)


def read_markers(path: str | os.PathLike, *, gaps: GapPolicy = "raise") -> MarkerTrajectory:
    """A ``.trc`` or ``.c3d`` file's marker trajectories (by its suffix).

    Raises:
        ValueError: another suffix (named).
    """
    suffix = Path(path).suffix.lower()
    if suffix == ".trc":
        return read_trc(path, gaps=gaps)
    if suffix == ".c3d":
        return read_c3d(path, gaps=gaps)
    raise ValueError(f"{path}: a motion file must be .trc (OpenSim) or .c3d, not {suffix or 'without a suffix'!r}")
