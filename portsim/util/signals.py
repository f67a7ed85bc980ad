"""Ctrl-C and SIGTERM as exceptions, held back while a compiled kernel loads.

`installed()` makes SIGINT raise KeyboardInterrupt and SIGTERM raise `Terminated` in the main
thread, so a run unwinds (SUMO closed, temp folders removed) either way. Between `hold()` and
`release()` (numba compiling or loading a kernel: `portsim.core.kernel` calls them) a signal is
only noted and raised at the outermost `release()`. Otherwise it would be raised inside the ctypes
callbacks LLVM makes into Python there, where the exception is printed and dropped: Ctrl-C lost
and the run writing its output, or numba left half-built. Blocking the signal instead does not
work: any thread may take it (SUMO starts threads of its own) while Python raises it in the main
thread.

A signal's exception raised in Python code that C calls back outside those locks (numba boxes a
kernel's arrays through `numba.core.serialize._numba_unpickle` on every call) leaves that C
function as a SystemError caused by it. `unwrap` / `unwrapped()` give the signal's exception back,
so the run ends as interrupted or terminated (exit 130 / 143), not as a crash (exit 1). One
raised where Python can only print and drop it (a finaliser, a weakref or ctypes callback:
`sys.unraisablehook`) is noted instead, and `check()`, which the long loops call once a step,
raises it.
"""
from __future__ import annotations

import signal
import sys
import threading
from contextlib import contextmanager


class Terminated(BaseException):
    """SIGTERM arrived: unwinds like KeyboardInterrupt."""


_held = threading.local()  # the depth of hold() in this thread (the compiler's locks nest)
_pending: list[type[BaseException]] = []  # a signal noted while the main thread held, or dropped
_host_unraisablehook = sys.unraisablehook  # the hook `installed()` replaced


def hold() -> None:
    _held.depth = getattr(_held, "depth", 0) + 1


def release() -> None:
    _held.depth -= 1
    check()  # the outermost release raises what was noted meanwhile


def _note(exc_type: type[BaseException]) -> None:
    """Keep the first signal noted until `check()` raises it."""
    if not _pending:
        _pending.append(exc_type)


def _deliver(exc_type: type[BaseException]) -> None:
    if getattr(_held, "depth", 0) > 0:  # handlers run in the main thread: its depth
        _note(exc_type)
        return
    raise exc_type()


SIGNAL_EXCEPTIONS = (KeyboardInterrupt, Terminated)


def unwrap(exc: BaseException) -> BaseException:
    """The KeyboardInterrupt or Terminated that a chain of SystemErrors starting at `exc` was caused
    by; otherwise `exc` itself."""
    seen = set()
    e: BaseException | None = exc
    while isinstance(e, SystemError) and id(e) not in seen:
        seen.add(id(e))
        e = e.__cause__ if e.__cause__ is not None else e.__context__
        if isinstance(e, SIGNAL_EXCEPTIONS):
            return e
    return exc


@contextmanager
def unwrapped():
    """Inside the block, a SystemError caused by a signal's exception is raised as that exception."""
    try:
        yield
    except SystemError as exc:
        signal_exc = unwrap(exc)
        if signal_exc is exc:
            raise
        raise signal_exc from None


def check() -> None:
    """Raise the signal's exception noted since: held back, or dropped by Python (see the module's
    docstring); only in the main thread, outside every `hold()`."""
    if _pending and getattr(_held, "depth", 0) == 0 and threading.current_thread() is threading.main_thread():
        raise _pending.pop()()


def _dropped(unraisable) -> None:
    if issubclass(unraisable.exc_type, SIGNAL_EXCEPTIONS) and threading.current_thread() is threading.main_thread():
        _note(unraisable.exc_type)
        return
    _host_unraisablehook(unraisable)


def _on_sigint(signum, frame):
    _deliver(KeyboardInterrupt)


def _on_sigterm(signum, frame):
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # one unwinding at a time
    _deliver(Terminated)


@contextmanager
def installed():
    """SIGINT and SIGTERM handled as above inside the block (main thread only; elsewhere the
    host's handlers stay)."""
    try:
        previous = {signal.SIGINT: signal.signal(signal.SIGINT, _on_sigint),
                    signal.SIGTERM: signal.signal(signal.SIGTERM, _on_sigterm)}
    except ValueError:  # not the main thread
        yield
        return
    global _host_unraisablehook
    outer_host, outer_hook = _host_unraisablehook, sys.unraisablehook  # (a nested block restores them)
    if outer_hook is not _dropped:
        _host_unraisablehook, sys.unraisablehook = outer_hook, _dropped
    try:
        yield
    finally:
        _host_unraisablehook, sys.unraisablehook = outer_host, outer_hook
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        _pending.clear()
