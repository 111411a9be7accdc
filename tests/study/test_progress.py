"""Live progress while a study runs (issue 20, item 5): the worker's messages reach the parent, and the board
shows them as updating lines on a terminal, plain periodic lines elsewhere."""

from __future__ import annotations

import io

import pytest

from shoulder_drake.study.progress import Progress, ProgressBoard
from shoulder_drake.study.workers import ProcessRunner, report_progress


def test_a_workers_progress_reaches_the_parent_before_its_result():
    seen = []
    runner = ProcessRunner(1, on_progress=lambda key, payload: seen.append((key, payload)))
    runner.submit("task", report_progress, {"t": 0.5})  # the task itself reports, then returns None
    results = list(runner.finished())
    assert seen == [("task", {"t": 0.5})]
    assert results == [("task", True, None)]
    report_progress("outside a worker: nothing happens")


def _progress(name, t, wall=10.0):
    return Progress(name, t, 2.0, 30.0 * t, wall, 4.0)


def test_remaining_time_is_the_pace_times_what_is_left():
    p = _progress("intact", 0.5, wall=10.0)  # 6 s of stepping for 0.5 s simulated: 12 s per simulated s
    assert p.remaining_s == pytest.approx(18.0)
    assert Progress("x", 0.0, 2.0, 0.0, 5.0, 5.0).remaining_s != Progress("x", 0.0, 2.0, 0.0, 5.0, 5.0).remaining_s
    assert "remaining ~    18 s" in p.line() and "t = 0.50 / 2.00 s" in p.line() and "flexion  15.0°" in p.line()


def test_plain_lines_are_periodic_per_scenario():
    out = io.StringIO()
    board = ProgressBoard(out, period_s=1000.0)
    for t in (0.1, 0.2, 0.3):
        board.update("a", _progress("a", t))
        board.update("b", _progress("b", t))
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and lines[0].startswith("a ") and lines[1].startswith("b ")  # the first of each only
    board.write("[1/2] a done\n")
    assert out.getvalue().endswith("[1/2] a done\n")


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_a_terminal_gets_one_updating_line_per_running_scenario():
    out = _Terminal()
    board = ProgressBoard(out)
    board.update("a", _progress("a", 0.1))
    board.update("b", _progress("b", 0.1))
    assert out.getvalue().count("\n") == 3  # a; then a, b redrawn after erasing one line
    assert "\x1b[1F\x1b[J" in out.getvalue()
    out.seek(0)
    out.truncate()
    board.done("a")
    board.write("[1/2] a 3.0 s wall\n")  # the board (two lines) is erased, the line written, b redrawn below
    text = out.getvalue()
    assert text.startswith("\x1b[2F\x1b[J[1/2] a 3.0 s wall\n") and text.count("t = ") == 1 and "  b " in text
    board.close()
    assert out.getvalue().endswith("\x1b[1F\x1b[J")
