"""Live progress of the running scenarios: one updating line per worker on a terminal, plain periodic lines
otherwise (CI, log files).

A scenario's worker sends a :class:`Progress` at every divergence check (:func:`run_scenario`'s
``progress``, through :func:`shoulder_drake.study.workers.report_progress`); the parent's
:class:`ProgressBoard` shows, per running scenario, the simulated time against the end time, the current
flexion, the wall time since it started and an estimate of what remains (the simulation's pace so far
times the simulated time left; the settle before the first step is not in the pace).

>>> import io
>>> out = io.StringIO()
>>> board = ProgressBoard(out, period_s=0.0)
>>> board.update("intact", Progress("intact", 0.5, 2.7, 45.2, 20.0, 8.0))
>>> print(out.getvalue().strip())
  intact              t = 0.50 / 2.70 s  flexion  45.2°  elapsed    20 s  remaining ~    53 s
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass
from typing import TextIO

#: Seconds between two plain progress lines of one scenario when the output is not a terminal.
PLAIN_PERIOD_S = 15.0


@dataclass(frozen=True)
class Progress:
    """Where a running scenario is.

    Attributes:
        name: the scenario.
        time_s: simulated time reached [s].
        end_s: simulated end time [s].
        flexion_deg: humerothoracic flexion now [deg].
        wall_s: wall time since the scenario started [s].
        setup_wall_s: of which its diagram and settle before the first step [s].
    """

    name: str
    time_s: float
    end_s: float
    flexion_deg: float
    wall_s: float
    setup_wall_s: float

    @property
    def remaining_s(self) -> float:
        """Estimated wall time left [s]: the simulation's pace so far times the simulated time left."""
        stepping = self.wall_s - self.setup_wall_s
        if self.time_s <= 0 or stepping <= 0:
            return float("nan")
        return stepping / self.time_s * max(self.end_s - self.time_s, 0.0)

    def line(self) -> str:
        remaining = self.remaining_s
        eta = f"~{remaining:6.0f} s" if remaining == remaining else "     ? s"
        return (f"  {self.name:18s}  t = {self.time_s:.2f} / {self.end_s:.2f} s  flexion {self.flexion_deg:5.1f}°  "
                f"elapsed {self.wall_s:5.0f} s  remaining {eta}")


class ProgressBoard:
    """Shows the running scenarios' :class:`Progress` on ``stream``.

    On a terminal (``stream.isatty()``) the board is one line per running scenario below the permanent
    lines, redrawn in place at every update; :meth:`write` prints a permanent line (a finished scenario)
    above it and :meth:`done` removes a scenario's line. Otherwise each scenario prints a plain line at most
    every ``period_s`` seconds.
    """

    def __init__(self, stream: TextIO, *, period_s: float = PLAIN_PERIOD_S, tty: bool | None = None):
        self._stream = stream
        self._tty = bool(stream.isatty()) if tty is None and hasattr(stream, "isatty") else bool(tty)
        self._period = float(period_s)
        self._rows: dict[str, Progress] = {}
        self._drawn = 0  # lines of the board on the terminal now
        self._last: dict[str, float] = {}

    def update(self, key, progress: Progress) -> None:
        """A scenario's new progress."""
        name = progress.name
        if self._tty:
            self._rows[name] = progress
            self._redraw()
            return
        now = time.monotonic()
        if now - self._last.get(name, -float("inf")) >= self._period:
            self._last[name] = now
            self._stream.write(progress.line().lstrip() + "\n")
            self._stream.flush()

    def done(self, name: str) -> None:
        """The scenario ended: its line goes (the caller writes its result with :meth:`write`)."""
        self._rows.pop(name, None)
        self._last.pop(name, None)

    def write(self, text: str) -> None:
        """A permanent line (or lines), above the board."""
        if self._tty:
            self._erase()
            self._stream.write(text)
            self._redraw()
        else:
            self._stream.write(text)
            self._stream.flush()

    def close(self) -> None:
        """Remove the board from the terminal."""
        if self._tty:
            self._erase()
            self._stream.flush()
        self._rows.clear()

    def _erase(self) -> None:
        if self._drawn:
            # up to the board's first line, then clear to the end of the screen
            self._stream.write(f"\x1b[{self._drawn}F\x1b[J")
            self._drawn = 0

    def _redraw(self) -> None:
        self._erase()
        width = max(shutil.get_terminal_size().columns - 1, 20)  # a wrapped line would break the redraw
        for progress in self._rows.values():
            self._stream.write(progress.line()[:width] + "\n")
        self._drawn = len(self._rows)
        self._stream.flush()
