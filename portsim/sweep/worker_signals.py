"""Imported by every local sweep worker process at its start (a Dask `preload`): Ctrl-C at the
terminal reaches the whole foreground process group, workers included, and each worker would
print a KeyboardInterrupt traceback of its own. The workers ignore SIGINT; the client process
handles it, cancels the runs and closes the cluster, which ends the workers."""
import signal
import threading

if threading.current_thread() is threading.main_thread():
    signal.signal(signal.SIGINT, signal.SIG_IGN)
