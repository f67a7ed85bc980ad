import os
import sys

try:
    from portsim.cli import EXIT_INTERRUPTED, EXIT_TERMINATED, main
except KeyboardInterrupt:  # Ctrl-C while the modules load: nothing has started
    print("portsim: interrupted; nothing written", file=sys.stderr)
    sys.exit(130)

code = main()
if code in (EXIT_INTERRUPTED, EXIT_TERMINATED):
    # Everything is cleaned up by now (SUMO closed, temp folders removed). Leave at once: a
    # KeyboardInterrupt that once passed through an extension's callback can make the interpreter
    # kill itself with SIGINT at shutdown (exit -2 instead of 130; seen under load in CI).
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
sys.exit(code)
