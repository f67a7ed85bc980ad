"""A function run in a forked child process beside the caller, its result pickled back.

For work that shares nothing with what the caller does meanwhile (portsim run's second fleet, half
of the figures): the child is a fork, so it starts with every module the parent imported and every
object it built, and pays no start-up. The result comes back as data: a function defined inside
another (a closure, a lambda: a callback into the child's finished work, such as a director's
look-ups into its closed simulation) is sent as None. An exception in the child (a bad input,
Ctrl-C, SIGTERM) is raised again in the parent by `result()`; leaving the block early ends the
child (SIGTERM: it unwinds, SUMO closed) and waits for it. POSIX only (`available()`); elsewhere
callers run the function in-process.
"""
from __future__ import annotations

import io
import os
import pickle
import signal
import traceback
from typing import Any, Callable

from portsim.util import signals


def available() -> bool:
    """fork exists here (Linux, macOS)."""
    return hasattr(os, "fork")


def spare_core() -> bool:
    """A second process would find a core to itself: two cores or more, and the 1-minute load
    average (this process counts in it) below the cores less one half. Where other work holds
    the cores a second process gains no wall time and costs CPU (docs/performance.md, `warm`)."""
    cores = os.cpu_count() or 1
    return available() and cores > 1 and os.getloadavg()[0] < cores - 0.5


class ChildFailed(RuntimeError):
    """The child died without a result (killed, or its exception could not be pickled)."""


class Forked:
    """`with Forked(fn, *args) as child: ...; value = child.result()`."""

    def __init__(self, fn: Callable[..., Any], *args: Any):
        import multiprocessing

        ctx = multiprocessing.get_context("fork")
        self._conn, child_conn = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_child, args=(child_conn, fn, args), daemon=True)
        self._proc.start()
        child_conn.close()

    def result(self) -> Any:
        """The child's return value (waits for it); its exception raised here."""
        try:
            kind, value = pickle.loads(self._conn.recv_bytes())
        except EOFError:
            self._proc.join()
            raise ChildFailed(f"child process ended with exit code {self._proc.exitcode} and no result") from None
        self._proc.join()
        if kind == "error":
            raise value
        return value

    def __enter__(self) -> "Forked":
        return self

    def __exit__(self, *exc) -> None:
        if self._proc.is_alive():
            self._proc.terminate()  # SIGTERM: the child's handlers unwind it (portsim.util.signals)
        self._proc.join()
        self._conn.close()


def _child(conn, fn, args) -> None:
    try:
        value = ("ok", fn(*args))
    except BaseException as exc:  # every way out goes back to the parent, KeyboardInterrupt included
        value = ("error", signals.unwrap(exc))  # exceptions pickle without their cause
    for signum in (signal.SIGINT, signal.SIGTERM):  # nothing left to unwind: a signal now just ends the child
        signal.signal(signum, signal.SIG_DFL)
    try:
        data = _dumps(value)
    except Exception:  # an unpicklable result or exception: the parent gets ChildFailed
        traceback.print_exc()
        os._exit(1)
    try:
        conn.send_bytes(data)
    except OSError:  # the parent stopped listening (it is unwinding, and ends this child): nothing to tell
        pass
    conn.close()


class _DataPickler(pickle.Pickler):
    def reducer_override(self, obj):
        if isinstance(obj, type(_child)) and "<locals>" in obj.__qualname__:
            return type(None), ()  # a closure or lambda: None
        return NotImplemented


def _dumps(value) -> bytes:
    buf = io.BytesIO()
    _DataPickler(buf, pickle.HIGHEST_PROTOCOL).dump(value)
    return buf.getvalue()


__all__ = ["Forked", "ChildFailed", "available", "spare_core"]
