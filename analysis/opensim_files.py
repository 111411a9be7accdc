"""A scenario's results as the files OpenSim and its users' scripts read.

Per scenario folder (written by :func:`shoulder_drake.study.runner.run_scenario` after each run, or again
from the recorded files by :func:`export_scenario`, ``shoulder-drake export RUN_DIR``):

    landmarks.trc        the model's landmarks (ISB names) in the world = thorax frame, mm, at the log period
    kinematics.mot       ISB angles from those landmarks (Wu et al. 2005), degrees: thoracohumeral elevation,
                         plane of elevation and axial rotation; scapulothoracic and sternoclavicular angles
    activations.sto      the activation of every muscle segment
    joint_reaction.sto   the GH reaction: force of the humerus on the glenoid in the glenoid frame G, N

``.mot`` and ``.sto`` are OpenSim Storage files, version 1: a name line, ``version=1``, ``nRows=``,
``nColumns=`` (time included), ``inDegrees=yes|no``, ``endheader``, then a tab-separated table with
``time`` first (:func:`write_storage`, :func:`read_storage`).

>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> _ = write_storage(d / "a.sto", {"time": [0.0, 0.01], "x": [1.0, 2.5]}, name="example")
>>> print((d / "a.sto").read_text().splitlines()[:7])
['example', 'version=1', 'nRows=2', 'nColumns=2', 'inDegrees=no', 'endheader', 'time\\tx']
>>> read_storage(d / "a.sto").table["x"].tolist()
[1.0, 2.5]
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from shoulder_drake.analysis.study_io import TIMESERIES_FILE, load_timeseries, write_text_atomic
from shoulder_drake.motion.trc import MarkerTrajectory, read_trc, trc_text
from shoulder_drake.skeleton import isb

LANDMARKS_FILE = "landmarks.trc"
KINEMATICS_FILE = "kinematics.mot"
ACTIVATIONS_FILE = "activations.sto"
JOINT_REACTION_FILE = "joint_reaction.sto"

#: The columns of ``kinematics.mot`` (the names of :func:`shoulder_drake.skeleton.isb.isb_angles`), in order.
KINEMATICS_COLUMNS = (
    "humerothoracic_elevation", "ht_plane_of_elevation", "ht_elevation_isb", "ht_axial_rotation",
    "scapular_upward_rotation", "st_protraction", "st_medial_rotation", "st_posterior_tilt",
    "sc_protraction", "sc_depression", "sc_posterior_rotation",
)
#: The columns of ``joint_reaction.sto`` and the timeseries columns they come from.
JOINT_REACTION_COLUMNS = {"glenohumeral_on_glenoid_in_glenoid_fx": "jrf_x_N",
                          "glenohumeral_on_glenoid_in_glenoid_fy": "jrf_y_N",
                          "glenohumeral_on_glenoid_in_glenoid_fz": "jrf_z_N"}


class StorageFormatError(ValueError):
    """A Storage file that is not one (the message names the file and what is wrong)."""


@dataclass(frozen=True)
class Storage:
    """A Storage file read back: its name line, header fields (``version``, ``nRows``, ...) and table."""

    name: str
    header: dict[str, str]
    table: pd.DataFrame

    @property
    def in_degrees(self) -> bool:
        return self.header.get("inDegrees", "no").lower() == "yes"


def storage_text(columns: Mapping[str, Sequence[float]], *, name: str, in_degrees: bool = False) -> str:
    """The text of a Storage (version 1) file: ``columns`` (``time`` first, equal lengths)."""
    names = list(columns)
    if not names or names[0] != "time":
        raise ValueError(f"storage '{name}': the first column must be 'time', got {names[:1]}")
    data = np.column_stack([np.asarray(columns[c], dtype=float) for c in names])
    if data.ndim != 2 or data.shape[1] != len(names):
        raise ValueError(f"storage '{name}': columns of unequal length")
    bad = [c for c in names if any(ch in c for ch in "\t\n ")]
    if bad:
        raise ValueError(f"storage '{name}': column names must not contain whitespace: {bad}")
    lines = [name, "version=1", f"nRows={data.shape[0]}", f"nColumns={data.shape[1]}",
             f"inDegrees={'yes' if in_degrees else 'no'}", "endheader", "\t".join(names)]
    lines += ["\t".join(f"{v:.10g}" for v in row) for row in data]
    return "\n".join(lines) + "\n"


def write_storage(path: str | os.PathLike, columns: Mapping[str, Sequence[float]], *, name: str,
                  in_degrees: bool = False) -> Path:
    """Write an OpenSim Storage file atomically (:func:`storage_text`); returns the path."""
    return write_text_atomic(storage_text(columns, name=name, in_degrees=in_degrees), path)


def read_storage(path: str | os.PathLike) -> Storage:
    """Read an OpenSim Storage file (version 1; the header lines up to ``endheader``).

    Raises:
        StorageFormatError: no ``endheader``, a header without ``nRows``/``nColumns``, or a table that
            does not match them (the file and the field named).
    """
    path = Path(path)
    lines = path.read_text(encoding="utf-8").splitlines()
    try:
        end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
    except StopIteration:
        raise StorageFormatError(f"{path}: no 'endheader' line (not an OpenSim Storage file)") from None
    header = {}
    for line in lines[1:end]:
        key, sep, value = line.partition("=")
        if sep:
            header[key.strip()] = value.strip()
    for key in ("nRows", "nColumns"):
        if key not in header or not header[key].isdigit():
            raise StorageFormatError(f"{path}: header field '{key}' missing or not a count")
    names = lines[end + 1].split("\t") if len(lines) > end + 1 else []
    rows = [line.split("\t") for line in lines[end + 2:] if line.strip()]
    n_rows, n_cols = int(header["nRows"]), int(header["nColumns"])
    if len(names) != n_cols or any(len(r) != n_cols for r in rows):
        raise StorageFormatError(f"{path}: nColumns={n_cols} but the table has {len(names)} column labels "
                                 f"and rows of {sorted({len(r) for r in rows})} values")
    if len(rows) != n_rows:
        raise StorageFormatError(f"{path}: nRows={n_rows} but the table has {len(rows)} rows")
    table = pd.DataFrame(np.array(rows, dtype=float).reshape(n_rows, n_cols), columns=names)
    return Storage(lines[0] if lines else "", header, table)


def increasing(time: Sequence[float]) -> np.ndarray:
    """Mask of the samples whose time exceeds every earlier one: OpenSim's files need strictly increasing
    times, and a run's last log period may hold a single sample stamped with the previous period's end
    (``timeseries.csv`` keeps it). Times are compared as the files write them (10 significant digits)."""
    t = np.array([float(f"{v:.10g}") for v in np.asarray(time, dtype=float)])  # as the files write them
    return t > np.maximum.accumulate(np.concatenate([[-np.inf], t[:-1]]))


def landmark_trajectory(time: np.ndarray, names: Sequence[str], positions: np.ndarray) -> MarkerTrajectory:
    """The landmarks (T, L, 3) [m] at ``time`` as a trajectory for ``landmarks.trc`` (samples at a repeated
    time left out: :func:`increasing`)."""
    keep = increasing(time)
    return MarkerTrajectory(np.asarray(time, dtype=float)[keep], tuple(names),
                            np.asarray(positions, dtype=float)[keep], source=LANDMARKS_FILE)


def write_landmarks(folder: str | os.PathLike, trajectory: MarkerTrajectory) -> Path:
    """``folder/landmarks.trc`` (mm), atomically."""
    path = Path(folder) / LANDMARKS_FILE
    return write_text_atomic(trc_text(trajectory, LANDMARKS_FILE, units="mm"), path)


def kinematics_columns(trajectory: MarkerTrajectory) -> dict[str, np.ndarray]:
    """``time`` and the ISB angles of :data:`KINEMATICS_COLUMNS` from the landmarks, degrees."""
    landmarks = {n: trajectory.positions[:, k] for k, n in enumerate(trajectory.names)}
    angles = isb.isb_angles(landmarks)
    missing = [c for c in KINEMATICS_COLUMNS if c not in angles]
    if missing:
        raise ValueError(f"{trajectory.source}: the landmarks do not define {', '.join(missing)}")
    return {"time": trajectory.time, **{c: np.degrees(angles[c]) for c in KINEMATICS_COLUMNS}}


def export_scenario(folder: str | os.PathLike) -> dict[str, Path]:
    """Write ``kinematics.mot``, ``activations.sto`` and ``joint_reaction.sto`` of a scenario folder from its
    ``landmarks.trc`` and ``timeseries.csv``; returns name -> path (``landmarks`` included).

    Raises:
        FileNotFoundError: a folder without ``timeseries.csv`` or ``landmarks.trc`` (named).
    """
    folder = Path(folder)
    for needed in (TIMESERIES_FILE, LANDMARKS_FILE):
        if not (folder / needed).is_file():
            raise FileNotFoundError(f"{folder}: no {needed} (run the scenario first)")
    ts = load_timeseries(folder / TIMESERIES_FILE, allow_nan=True)
    ts = ts[increasing(ts["time"])]
    trajectory = read_trc(folder / LANDMARKS_FILE, gaps="keep")
    scenario = folder.name
    written = {"landmarks": folder / LANDMARKS_FILE}
    written["kinematics"] = write_storage(folder / KINEMATICS_FILE, kinematics_columns(trajectory),
                                          name=f"{scenario} ISB kinematics", in_degrees=True)
    activations = [c for c in ts.columns if c.startswith("activation_")]
    written["activations"] = write_storage(
        folder / ACTIVATIONS_FILE, {"time": ts["time"], **{c.removeprefix("activation_"): ts[c] for c in activations}},
        name=f"{scenario} activations")
    written["joint_reaction"] = write_storage(
        folder / JOINT_REACTION_FILE, {"time": ts["time"], **{k: ts[v] for k, v in JOINT_REACTION_COLUMNS.items()}},
        name=f"{scenario} GH joint reaction on the glenoid, glenoid frame (N)")
    return written
