"""Run tasks each in a fresh worker process, a few at a time; a worker that dies fails its own task only.

The study runs every scenario (and every shared set-up) in a fresh "spawn" process: its numbers then do
not depend on what ran before in the same process, and its peak memory is its own. A process pool
(``concurrent.futures``) would do that too, but when one of its workers dies abruptly (a C++ abort, a
segmentation fault, the out-of-memory killer) the pool breaks and every running and queued task fails
with it. Here each task has its own process and pipe: a dead process is seen as the end of its pipe
without a result, and only its task fails, with the exit code (and signal) in the message.

>>> import math
>>> runner = ProcessRunner(workers=2)
>>> runner.submit("five", math.factorial, 5)
>>> runner.submit("bad", math.factorial, -1)
>>> done = {key: (ok, value if ok else value.splitlines()[0]) for key, ok, value in runner.finished()}
>>> done["five"], done["bad"]
((True, 120), (False, 'ValueError: factorial() not defined for negative values'))
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import traceback
from collections import deque
from contextlib import contextmanager
from multiprocessing.connection import wait
from typing import Any, Callable, Hashable, Iterator

#: How long a worker may take to exit after it has sent its result (s) before it is killed.
EXIT_TIMEOUT = 60.0
#: The tag of a progress message on a task's pipe (the result is an ``(ok, value)`` pair with a bool first).
PROGRESS = "progress"

_progress_conn = None  # in a worker process: its task's pipe


def report_progress(payload: Any) -> None:
    """In a task run by :class:`ProcessRunner`: send ``payload`` (picklable, small) to the parent's
    ``on_progress`` while the task runs. Elsewhere (a task run in the calling process) it does nothing."""
    if _progress_conn is not None:
        _progress_conn.send((PROGRESS, payload))


def _child(conn, fn: Callable, args: tuple) -> None:
    global _progress_conn
    _progress_conn = conn
    try:
        out = (True, fn(*args))
    except BaseException as err:  # noqa: BLE001 - everything is reported to the parent, nothing raised here
        out = (False, f"{type(err).__name__}: {err}\n{traceback.format_exc()}")
    try:
        conn.send(out)
    except Exception as err:  # e.g. a result that cannot be pickled: say so rather than die silently
        conn.send((False, f"the worker's result could not be sent: {type(err).__name__}: {err}"))
    conn.close()


#: The BLAS thread settings a worker process inherits from the parent's environment.
BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def single_threaded_blas():
    """Within the block, processes started inherit single-threaded BLAS (the numbers then do not depend on
    the number of workers, and the workers do not compete for the cores); the environment is restored after."""
    saved = {var: os.environ.get(var) for var in BLAS_THREAD_VARIABLES}
    os.environ.update({var: "1" for var in BLAS_THREAD_VARIABLES})
    try:
        yield
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


def exit_description(code: int | None) -> str:
    """A worker's exit code in words: ``exit code 3`` or, killed by a signal, ``exit code -6 (SIGABRT)``.

    >>> exit_description(-6), exit_description(1)
    ('exit code -6 (SIGABRT)', 'exit code 1')
    """
    if code is not None and code < 0:
        try:
            return f"exit code {code} ({signal.Signals(-code).name})"
        except ValueError:
            pass
    return f"exit code {code}"


class ProcessRunner:
    """Runs submitted functions, each in a fresh spawned process, at most ``workers`` at a time.

    Args:
        workers: processes at a time (at least 1).
        on_progress: called in the parent as ``on_progress(key, payload)`` for every :func:`report_progress`
            of a running task, while :meth:`finished` waits.

    Functions and their arguments must be picklable (module-level functions); so must the results. The
    children inherit the parent's environment at the time they start.
    """

    def __init__(self, workers: int, on_progress: Callable[[Hashable, Any], None] | None = None):
        self._on_progress = on_progress
        self._context = multiprocessing.get_context("spawn")
        self._workers = max(1, int(workers))
        self._queue: deque = deque()
        self._running: dict = {}  # the parent's end of a task's pipe -> (key, process)

    def submit(self, key: Hashable, fn: Callable, *args: Any) -> None:
        """Queue ``fn(*args)`` under ``key``; it starts when a worker is free (also while :meth:`finished` runs)."""
        self._queue.append((key, fn, args))

    def _start(self) -> list[tuple[Hashable, bool, Any]]:
        """Start queued tasks while workers are free; returns the tasks that could not even start."""
        failed = []
        while self._queue and len(self._running) < self._workers:
            key, fn, args = self._queue.popleft()
            receive, send = self._context.Pipe(duplex=False)
            process = self._context.Process(target=_child, args=(send, fn, args), daemon=True)
            try:
                process.start()  # pickles fn and args for the child
            except Exception as err:
                receive.close()
                failed.append((key, False, f"the worker could not start: {type(err).__name__}: {err}"))
                continue
            finally:
                send.close()  # the child holds the only sending end now: its death ends the pipe
            self._running[receive] = (key, process)
        return failed

    def _collect(self, conn) -> tuple[Hashable, bool, Any] | None:
        """The task's result, or None after a progress message (the task still runs)."""
        key, process = self._running[conn]
        try:
            message = conn.recv()
        except Exception as err:  # no (whole) result: the process died, or its result cannot be read
            del self._running[conn]
            self._end(process, wait=EXIT_TIMEOUT)
            conn.close()
            how = (f"worker process died ({exit_description(process.exitcode)})" if isinstance(err, EOFError)
                   else f"the worker's result could not be read: {type(err).__name__}: {err} "
                        f"({exit_description(process.exitcode)})")
            return key, False, how
        if isinstance(message, tuple) and len(message) == 2 and message[0] == PROGRESS:
            if self._on_progress is not None:
                self._on_progress(key, message[1])
            return None
        del self._running[conn]
        self._end(process, wait=EXIT_TIMEOUT)  # the result is in: a process that hangs on its way out is ended
        conn.close()
        ok, value = message
        return key, ok, value

    @staticmethod
    def _end(process, *, wait: float) -> None:
        process.join(wait)
        if process.exitcode is None:
            process.kill()
            process.join()

    def close(self) -> None:
        """Drop what is queued and end what is running (terminate, join, close the pipes)."""
        self._queue.clear()
        for conn, (_, process) in list(self._running.items()):
            process.terminate()
            process.join(5.0)
            if process.exitcode is None:
                process.kill()
                process.join()
            conn.close()
        self._running.clear()

    def finished(self) -> Iterator[tuple[Hashable, bool, Any]]:
        """Yield ``(key, ok, value)`` as the tasks finish, until none is queued or running: ``value`` is the
        result, or with ``ok`` False the error (its type, message and traceback, or how the process died).

        If the caller stops early (an exception in its loop, Ctrl-C, leaving the loop), the queued tasks
        are dropped and the running ones terminated."""
        try:
            yield from self._start()
            while self._running:
                for conn in wait(list(self._running)):
                    done = self._collect(conn)
                    if done is not None:
                        yield done
                        yield from self._start()
        finally:
            self.close()
