"""Reading (and writing) OpenSim ``.trc`` marker files.

The in-memory form is :class:`MarkerTrajectory`: ``time`` (T,) in s, ``names`` (L,) and
``positions`` (T, L, 3) in **metres** (NaN = missing sample), in the file's lab frame. It
converts to and from a tidy pandas table with the columns ``time, landmark, x, y, z`` (one row per
sample and landmark; :meth:`MarkerTrajectory.to_frame`, :meth:`MarkerTrajectory.from_frame`).

The file layout (OpenSim ``TRCFileAdapter``), tab separated::

    PathFileType  4  (X/Y/Z)  name.trc                         line 1
    DataRate  CameraRate  NumFrames  NumMarkers  Units  ...    line 2 (keys)
    100       100         794        9           mm     ...    line 3 (values)
    Frame#  Time  gu        centelbow ...                      line 4 (marker names, every 3rd column)
                  X1 Y1 Z1  X2 Y2 Z2  ...                      line 5
    0       0     -80.285 ...                                  data (blank lines are skipped)

Units ``mm``, ``cm`` or ``m`` become metres. A malformed file raises :class:`TrcFormatError`
(a ``ValueError``) naming the file, the line and the column. Missing values (empty fields or NaN)
are an error unless ``gaps="interpolate"`` (linear in time, interior gaps only) or ``gaps="keep"``.

>>> import tempfile, pathlib, numpy as np
>>> traj = MarkerTrajectory(np.arange(3) * 0.01, ("ij", "centijc7"),
...                         np.tile([[0.0, 0.0, 0.0], [-0.05, 0.02, 0.0]], (3, 1, 1)))
>>> path = pathlib.Path(tempfile.mkdtemp()) / "demo.trc"
>>> write_trc(path, traj, units="mm")
>>> back = read_trc(path)
>>> back.names, back.positions.shape, back.rate
(('ij', 'centijc7'), (3, 2, 3), 100.0)
>>> isb = back.to_isb()                 # built-in Seth 2019 names -> ISB, derived C7
>>> isb.names
('IJ', 'IJC7', 'C7')
>>> isb["C7"][0].round(3).tolist()
[-0.1, 0.04, 0.0]
>>> isb.to_frame().columns.tolist()
['time', 'landmark', 'x', 'y', 'z']
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, get_args

import numpy as np
import pandas as pd

from shoulder_drake.skeleton.landmarks import LandmarkMap, map_markers

#: Length units a TRC file may declare, in metres.
UNITS_TO_METRES: dict[str, float] = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}

#: Header keys that must be present on line 2.
REQUIRED_KEYS: tuple[str, ...] = ("DataRate", "NumFrames", "NumMarkers", "Units")

GapPolicy = Literal["raise", "interpolate", "keep"]
#: The gap policies, in the order of :data:`GapPolicy`.
GAP_POLICIES: tuple[str, ...] = get_args(GapPolicy)


class TrcFormatError(ValueError):
    """A malformed ``.trc`` file; ``path``, ``line`` (1-based) and ``column`` (1-based or None)."""

    def __init__(self, path: str | os.PathLike, line: int | None, column: int | None,
                 field_name: str | None, message: str):
        self.path = str(path)
        self.line = line
        self.column = column
        self.field_name = field_name
        where = self.path
        if line is not None:
            where += f", line {line}"
        if column is not None:
            where += f", column {column}"
        if field_name:
            where += f" ({field_name})"
        super().__init__(f"{where}: {message}")


@dataclass
class MarkerTrajectory:
    """Marker or landmark positions over time.

    Attributes:
        time: (T,) sample times, s, strictly increasing.
        names: (L,) marker or landmark names.
        positions: (T, L, 3) positions, m, in the file's (lab) frame; NaN = missing.
        rate: sample rate from the file header, Hz (None if unknown).
        source: where the data came from (file path), for messages.
        notes: how landmarks were derived, what was interpolated or skipped.
    """

    time: np.ndarray
    names: tuple[str, ...]
    positions: np.ndarray
    rate: float | None = None
    source: str | None = None
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.time = np.asarray(self.time, dtype=float)
        self.names = tuple(self.names)
        self.positions = np.asarray(self.positions, dtype=float)
        where = self.source or "MarkerTrajectory"
        if self.time.ndim != 1:
            raise ValueError(f"{where}: time must be 1-D, got shape {self.time.shape}")
        expected = (self.time.size, len(self.names), 3)
        if self.positions.shape != expected:
            raise ValueError(f"{where}: positions have shape {self.positions.shape}, "
                             f"expected {expected} (time × names × xyz)")
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"{where}: duplicate names in {self.names}")

    def __getitem__(self, name: str) -> np.ndarray:
        """Positions (T, 3) of one marker, m."""
        try:
            return self.positions[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"{self.source or 'trajectory'}: no marker {name!r} "
                           f"(have {', '.join(self.names)})") from None

    def __contains__(self, name: object) -> bool:
        return name in self.names

    def as_dict(self) -> dict[str, np.ndarray]:
        """``{name: positions (T, 3)}`` (views into :attr:`positions`)."""
        return {n: self.positions[:, i] for i, n in enumerate(self.names)}

    def frame(self, index: int) -> dict[str, np.ndarray]:
        """``{name: position (3,)}`` at one sample index."""
        return {n: self.positions[index, i].copy() for i, n in enumerate(self.names)}

    def select(self, names: Sequence[str]) -> MarkerTrajectory:
        """A trajectory with only ``names`` (in that order); KeyError for an absent name."""
        idx = []
        for n in names:
            if n not in self.names:
                raise KeyError(f"{self.source or 'trajectory'}: no marker {n!r}")
            idx.append(self.names.index(n))
        return MarkerTrajectory(self.time, tuple(names), self.positions[:, idx], self.rate,
                                self.source, list(self.notes))

    def to_isb(self, mapping: LandmarkMap | None = None, *, builtin: bool = True) -> MarkerTrajectory:
        """Rename and derive ISB landmarks (see :func:`shoulder_drake.skeleton.landmarks.map_markers`).

        Args:
            mapping: user map ISB name -> marker or ``{marker: coefficient}``; wins over the
                built-in Seth 2019 map.
            builtin: use the built-in map for the reference trial's names.

        Returns:
            A trajectory named by ISB landmarks, with how each was made in :attr:`notes`.
        """
        lm, notes = map_markers(self.as_dict(), mapping, builtin=builtin)
        names = tuple(lm)
        pos = np.stack([lm[n] for n in names], axis=1) if names else np.zeros((self.time.size, 0, 3))
        return MarkerTrajectory(self.time, names, pos, self.rate, self.source,
                                list(self.notes) + notes)

    def to_frame(self) -> pd.DataFrame:
        """Tidy table: columns ``time`` (s), ``landmark``, ``x``, ``y``, ``z`` (m); one row per
        sample and landmark, sorted by time then by the order of :attr:`names`."""
        n_t, n_l = self.time.size, len(self.names)
        flat = self.positions.reshape(n_t * n_l, 3)
        return pd.DataFrame({
            "time": np.repeat(self.time, n_l),
            "landmark": np.tile(np.array(self.names, dtype=object), n_t),
            "x": flat[:, 0], "y": flat[:, 1], "z": flat[:, 2],
        })

    @classmethod
    def from_frame(cls, frame: pd.DataFrame, *, source: str | None = None) -> MarkerTrajectory:
        """Inverse of :meth:`to_frame`; missing (time, landmark) rows become NaN.

        Raises:
            ValueError: a required column is absent.
        """
        missing = [c for c in ("time", "landmark", "x", "y", "z") if c not in frame.columns]
        if missing:
            raise ValueError(f"{source or 'table'}: missing column(s) {', '.join(missing)}")
        names = tuple(pd.unique(frame["landmark"]))
        wide = frame.pivot_table(index="time", columns="landmark", values=["x", "y", "z"],
                                 aggfunc="first", dropna=False)
        time = wide.index.to_numpy(dtype=float)
        pos = np.stack([np.stack([wide[(ax, n)].to_numpy(dtype=float) for ax in "xyz"], axis=-1)
                        for n in names], axis=1)
        return cls(time, names, pos, None, source)


def read_trc(path: str | os.PathLike, *, gaps: GapPolicy = "raise") -> MarkerTrajectory:
    """Read an OpenSim ``.trc`` file into metres.

    Args:
        path: the file.
        gaps: what to do with missing values (empty fields or NaN): ``"raise"`` (default) an
            error naming the first one; ``"interpolate"`` fill interior gaps linearly in time
            (a gap at the start or end of a marker's record is still an error); ``"keep"``
            leave NaN.

    Returns:
        The trajectory with the file's marker names (use :meth:`MarkerTrajectory.to_isb`).

    Raises:
        TrcFormatError: missing header lines or keys, unknown units, wrong column counts,
            non-numeric or missing values, non-increasing time, frame/marker counts that do not
            match the header.
        FileNotFoundError: no such file.
    """
    path = Path(path)
    if gaps not in GAP_POLICIES:
        raise ValueError(f"gaps must be 'raise', 'interpolate' or 'keep', got {gaps!r}")
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            lines = fh.read().splitlines()
    except UnicodeDecodeError as e:
        raise TrcFormatError(path, None, None, None, f"not UTF-8 text (byte {e.start}): is it a .trc file?") from None

    def err(line: int | None, col: int | None, name: str | None, msg: str) -> TrcFormatError:
        return TrcFormatError(path, line, col, name, msg)

    def fields(i: int) -> list[str]:
        return [f.strip() for f in lines[i].split("\t")]

    def strip_trailing(f: list[str]) -> list[str]:
        while f and f[-1] == "":
            f = f[:-1]
        return f

    # --- header (lines 1-5) ----------------------------------------------------------------
    headers = ("PathFileType", "DataRate/... keys", "header values", "Frame#/Time/marker names",
               "X1/Y1/Z1 axis labels")
    if not lines or fields(0)[0] != "PathFileType":
        got = repr(fields(0)[0]) if lines else "an empty file"
        raise err(1, 1, "PathFileType", f"expected the 'PathFileType' header line, got {got}")
    for i, what in enumerate(headers):
        if len(lines) <= i:
            raise err(i + 1, None, None, f"missing header line ({what}); the file has only "
                      f"{len(lines)} line(s)")
    keys = strip_trailing(fields(1))
    values = strip_trailing(fields(2))
    for key in REQUIRED_KEYS:
        if key not in keys:
            raise err(2, None, key, f"missing header key {key!r} (have {', '.join(keys) or 'none'})")
    header: dict[str, str] = {}
    for j, key in enumerate(keys):
        if j < len(values):
            header[key] = values[j]
        elif key in REQUIRED_KEYS:
            raise err(3, j + 1, key, f"missing header value for {key!r}")

    def header_number(key: str, kind: type) -> float | int:
        col = keys.index(key) + 1
        try:
            value = kind(float(header[key])) if kind is int else float(header[key])
        except ValueError:
            raise err(3, col, key, f"{key} must be a number, got {header[key]!r}") from None
        if not math.isfinite(value) or value < 0 or (key == "DataRate" and value <= 0):
            raise err(3, col, key, f"invalid {key} {header[key]!r}")
        return value

    rate = header_number("DataRate", float)
    n_frames = header_number("NumFrames", int)
    n_markers = header_number("NumMarkers", int)
    units = header["Units"]
    if units not in UNITS_TO_METRES:
        raise err(3, keys.index("Units") + 1, "Units",
                  f"unknown units {units!r} (known: {', '.join(UNITS_TO_METRES)})")
    scale = UNITS_TO_METRES[units]

    name_fields = strip_trailing(fields(3))
    if len(name_fields) < 2 or name_fields[0] != "Frame#" or name_fields[1] != "Time":
        raise err(4, 1, "Frame#", "expected 'Frame#' and 'Time' as the first two columns, got "
                  f"{name_fields[:2]}")
    names: list[str] = []
    for j, value in enumerate(name_fields[2:]):
        col = j + 3
        if j % 3 == 0:
            if not value:
                raise err(4, col, None, "missing marker name (names stand every 3rd column)")
            names.append(value)
        elif value:
            raise err(4, col, value, "marker names must stand every 3rd column "
                      f"(found {value!r} {j % 3} column(s) after {names[-1]!r})")
    if len(names) != n_markers:
        raise err(4, None, "NumMarkers", f"{len(names)} marker names but NumMarkers = {n_markers}")
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise err(4, None, dup[0], f"duplicate marker name(s) {', '.join(dup)}")
    n_cols = 2 + 3 * n_markers
    axis_labels = strip_trailing(fields(4))[2:]
    if len(axis_labels) != 3 * n_markers:
        raise err(5, None, None, f"{len(axis_labels)} axis labels (X1 Y1 Z1 ...) from column 3 "
                  f"on, but {3 * n_markers} expected for {n_markers} markers")
    for j, label in enumerate(axis_labels):
        if not label.upper().startswith("XYZ"[j % 3]):
            raise err(5, j + 3, label or None, f"axis label {label!r} should start with "
                      f"{'XYZ'[j % 3]!r} (marker {names[j // 3]!r})")
    col_names = ["Frame#", "Time"] + [f"{n} {ax}" for n in names for ax in "XYZ"]

    # --- data ------------------------------------------------------------------------------
    rows: list[list[str]] = []
    line_no: list[int] = []
    for i in range(5, len(lines)):
        if not lines[i].strip():
            continue
        f = lines[i].split("\t")
        if len(f) > n_cols:
            extra = [x for x in f[n_cols:] if x.strip()]
            if extra:
                raise err(i + 1, n_cols + 1, None,
                          f"wrong column count: {len(strip_trailing([x.strip() for x in f]))} "
                          f"columns, expected {n_cols} (2 + 3 × {n_markers} markers)")
            f = f[:n_cols]
        elif len(f) < n_cols:
            raise err(i + 1, len(f) + 1, col_names[len(f)],
                      f"wrong column count: {len(f)} columns, expected {n_cols} "
                      f"(2 + 3 × {n_markers} markers)")
        rows.append(f)
        line_no.append(i + 1)
    if not rows:
        raise err(6, None, None, "no data rows")
    if len(rows) != n_frames:
        raise err(3, keys.index("NumFrames") + 1, "NumFrames",
                  f"header says {n_frames} frames, the file has {len(rows)} data rows")

    table = np.array(rows, dtype=object)
    stripped = np.char.strip(table.astype(str))
    blank = stripped == ""
    try:
        data = np.where(blank, "nan", stripped).astype(float)
    except ValueError:
        for r, row in enumerate(stripped):
            for c, cell in enumerate(row):
                if cell:
                    try:
                        float(cell)
                    except ValueError:
                        raise err(line_no[r], c + 1, col_names[c],
                                  f"not a number: {cell!r}") from None
        raise  # pragma: no cover - unreachable: some cell failed above
    nan = np.isnan(data)

    time = data[:, 1]
    if nan[:, 1].any():
        r = int(np.argmax(nan[:, 1]))
        raise err(line_no[r], 2, "Time", "missing time value")
    step = np.diff(time)
    if (step <= 0).any():
        r = int(np.argmax(step <= 0)) + 1
        raise err(line_no[r], 2, "Time", f"time must increase strictly: {time[r - 1]:g} then "
                  f"{time[r]:g} (line {line_no[r - 1]} then {line_no[r]})")

    coords = data[:, 2:]
    notes: list[str] = [f"read {path.name}: {len(rows)} frames, {n_markers} markers, units {units}"]
    if nan[:, 2:].any():
        if gaps == "raise":
            r, c = np.argwhere(nan[:, 2:])[0]
            total = int(nan[:, 2:].sum())
            raise err(line_no[r], c + 3, col_names[c + 2],
                      f"missing value (empty or NaN); {total} missing value(s) in all. "
                      "Pass gaps='interpolate' (scenario field motion_gaps, CLI --motion-gaps) to fill interior "
                      "gaps linearly, or gaps='keep'")
        if gaps == "interpolate":
            coords = coords.copy()
            for c in np.flatnonzero(nan[:, 2:].any(axis=0)):
                bad = np.isnan(coords[:, c])
                good = np.flatnonzero(~bad)
                if good.size == 0 or bad[0] or bad[-1]:
                    r = int(np.flatnonzero(bad)[0] if (good.size == 0 or bad[0])
                            else np.flatnonzero(bad)[-1])
                    raise err(line_no[r], c + 3, col_names[c + 2],
                              "missing value at the start or end of the record cannot be "
                              "interpolated")
                coords[bad, c] = np.interp(time[bad], time[good], coords[good, c])
                notes.append(f"{col_names[c + 2]}: interpolated {int(bad.sum())} missing sample(s)")
        else:
            notes.append(f"{int(nan[:, 2:].sum())} missing value(s) kept as NaN")
    positions = coords.reshape(len(rows), n_markers, 3) * scale
    return MarkerTrajectory(time, tuple(names), positions, rate, str(path), notes)


def trc_text(trajectory: MarkerTrajectory, name: str, *, units: Literal["mm", "cm", "m"] = "mm",
             rate: float | None = None) -> str:
    """A trajectory as the text of an OpenSim ``.trc`` file named ``name`` (NaN as empty fields).

    Args:
        trajectory: positions in metres.
        name: the file name the header gives.
        units: length unit of the file.
        rate: DataRate for the header; default the trajectory's rate, else from the mean step.
    """
    if units not in UNITS_TO_METRES:
        raise ValueError(f"unknown units {units!r} (known: {', '.join(UNITS_TO_METRES)})")
    t = trajectory.time
    if rate is None:
        rate = trajectory.rate or (1.0 / float(np.mean(np.diff(t))) if t.size > 1 else 1.0)
    n_t, n_m = t.size, len(trajectory.names)
    lines = [
        "\t".join(["PathFileType", "4", "(X/Y/Z)", name]),
        "\t".join(["DataRate", "CameraRate", "NumFrames", "NumMarkers", "Units", "OrigDataRate",
                   "OrigDataStartFrame", "OrigNumFrames"]),
        "\t".join([f"{rate:g}", f"{rate:g}", str(n_t), str(n_m), units, f"{rate:g}", "1", str(n_t)]),
        "\t".join(["Frame#", "Time"] + [x for n in trajectory.names for x in (n, "", "")]),
        "\t".join(["", ""] + [f"{ax}{k + 1}" for k in range(n_m) for ax in "XYZ"]),
    ]
    values = trajectory.positions.reshape(n_t, 3 * n_m) / UNITS_TO_METRES[units]
    for i in range(n_t):
        cells = ["" if math.isnan(v) else f"{v:.10g}" for v in values[i]]
        lines.append("\t".join([str(i + 1), f"{t[i]:.10g}"] + cells))
    return "\n".join(lines) + "\n"


def write_trc(path: str | os.PathLike, trajectory: MarkerTrajectory, *,
              units: Literal["mm", "cm", "m"] = "mm", rate: float | None = None) -> None:
    """Write a trajectory as an OpenSim ``.trc`` file (:func:`trc_text`)."""
    path = Path(path)
    path.write_text(trc_text(trajectory, path.name, units=units, rate=rate), encoding="utf-8")


def load_landmarks(path: str | os.PathLike, mapping: LandmarkMap | None = None, *,
                   gaps: GapPolicy = "raise") -> MarkerTrajectory:
    """Read a ``.trc`` file and name its markers as ISB landmarks in one go.

    Args:
        path: the file.
        mapping: optional user landmark map (see :func:`shoulder_drake.skeleton.landmarks.map_markers`).
        gaps: missing-value policy of :func:`read_trc`.

    Returns:
        The ISB-named trajectory (m, lab frame).
    """
    return read_trc(path, gaps=gaps).to_isb(mapping)

