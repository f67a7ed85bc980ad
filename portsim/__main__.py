import os
import signal
import sys

try:
    from portsim.cli import EXIT_INTERRUPTED, EXIT_TERMINATED, main
except KeyboardInterrupt:  # Ctrl-C while the modules load: nothing has started
    print("portsim: interrupted; nothing written", file=sys.stderr)
    sys.exit(130)

code = main()
# main has returned: its outputs are whole or removed. A Ctrl-C from here on would only cut the
# interpreter's teardown short (Dask's and SUMO's finalisers) and end the process by SIGINT (exit -2).
signal.signal(signal.SIGINT, signal.SIG_IGN)
if code in (EXIT_INTERRUPTED, EXIT_TERMINATED) or (code == 0 and sys.argv[1:2] == ["run"]):
    # Everything is cleaned up by now (SUMO closed, temp folders removed). Leave at once: a
    # KeyboardInterrupt that once passed through an extension's callback can make the interpreter
    # kill itself with SIGINT at shutdown (exit -2 instead of 130; seen under load in CI). A
    # finished `run` has closed SUMO and renamed its output folder: the interpreter's teardown
    # (every module's objects, SUMO's and LLVM's static destructors) would add about 0.6 s to a
    # warm 10 s run and write nothing (docs/performance.md, branch `warm`).
    sys.stdout.flush()
    sys.stderr.flush()
    import ctypes

    ctypes.CDLL(None).fflush(None)  # C's stdio too (SUMO's messages): os._exit does not flush it
    os._exit(code)
sys.exit(code)
