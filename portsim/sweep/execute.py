"""Running a sweep's runs on a dask.distributed cluster.

Each run is one Dask task, `run_task`, on a worker process with one thread: libsumo holds one
simulation per process, and a worker runs one task at a time, so a worker's runs follow each
other in it. libsumo restarts cleanly in the same process and a run keeps no state behind
(memory measured per run in `rss_mb`: flat), so runs need neither worker restarts nor a
subprocess each.

Failures:
* a run that raises (any Exception of the simulation or its scenario) is returned as a record
  with status "error" and the error on one line; the sweep goes on, and the next start of the
  same sweep tries it again;
* a lost worker (killed, out of memory, a crash inside SUMO) loses its task: the scheduler
  starts it again on another worker (up to `distributed.scheduler.allowed-failures`), and
  `retries=` re-runs a task that failed outside the simulation; past those the run is
  recorded as an error like any other.

The client stores each result as it arrives (`store.RunStore`), so the workers need no shared
file system with it and an interrupted sweep keeps every finished run.
"""
from __future__ import annotations

import contextlib
import io
import logging
import os
import signal
import socket
import time
import traceback
from pathlib import Path
from typing import Callable

from portsim.sweep.spec import Run, Sweep
from portsim.sweep.store import RunStore
from portsim.util.errors import PortsimInputError

TASK_RETRIES = 2  # Dask retries of a task that failed outside the simulation (lost worker aside)
KEY_PREFIX = "portsim-sweep-"
SCHEDULER_TIMEOUT_S = 10  # [s] to reach a --scheduler before giving up


def _rss_mb() -> float:
    try:
        import psutil

        return psutil.Process().memory_info().rss / 2**20
    except Exception:  # noqa: BLE001 - a measurement, never a reason to fail a run
        return float("nan")


def one_line(exc: BaseException) -> str:
    return " ".join(f"{type(exc).__name__}: {exc}".split())


def run_task(run: dict) -> dict:
    """One run on a worker: {"record": run.json content, "kpis": dict or None, "files": {name: bytes}}."""
    from portsim.sweep import adapter
    from portsim.util.output import write_csv

    t0 = time.perf_counter()
    record = {"run": run, "status": "ok", "error": "", "traceback": "", "metrics": {}, "gross_rate_moves_per_h": None,
              "cranes": None, "fleet_size": None}
    kpis, files = None, {}
    try:
        r = adapter.run_fleet(Path(run["scenario"]), dict(run["overrides"]), run["seed"], run["duration_s"], run["fleet"],
                              logs=run["logs"], fcd=run["fcd"])
        record.update(metrics=r["metrics"], gross_rate_moves_per_h=r["gross_rate_moves_per_h"], cranes=r["cranes"],
                      fleet_size=r["fleet_size"])
        kpis = r["kpis"]
        for name, frame in r["logs"].items():
            buf = io.StringIO()
            write_csv(frame, buf)
            files[f"{name}.csv"] = buf.getvalue().encode()
        if r["fcd_xml"] is not None:
            files["fcd.xml"] = r["fcd_xml"]
    except Exception as exc:  # noqa: BLE001 - recorded, the sweep goes on
        record.update(status="error", error=one_line(exc), traceback=traceback.format_exc())
    record.update(wall_time_s=time.perf_counter() - t0, worker=f"{socket.gethostname()}:{os.getpid()}", rss_mb=_rss_mb())
    return {"record": record, "kpis": kpis, "files": files}


def lost_record(run: Run, exc: BaseException) -> dict:
    """The record of a run whose task never returned (worker lost past the retries)."""
    return {"run": run.to_dict(), "status": "error", "error": one_line(exc), "traceback": "", "metrics": {},
            "gross_rate_moves_per_h": None, "cranes": None, "fleet_size": None, "wall_time_s": None, "worker": "", "rss_mb": None}


def worker_env() -> dict[str, str]:
    """Environment for local worker processes: portsim importable from where this one is."""
    import portsim

    root = str(Path(portsim.__file__).resolve().parent.parent)
    path = os.environ.get("PYTHONPATH", "")
    return {"PYTHONPATH": root + (os.pathsep + path if path else "")}


SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx", "inproc")


def check_scheduler_address(address: str) -> str:
    """`--scheduler`: a Dask address `scheme://host:port` (scheme tcp by default). Checked before a
    Client is made: one made on a malformed address fails later in its own finaliser."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, loc = parse_address(address if "://" in address else f"tcp://{address}")
        if scheme not in SCHEDULER_SCHEMES:
            raise ValueError(f"unknown scheme {scheme!r} (known: {', '.join(SCHEDULER_SCHEMES)})")
        if scheme != "inproc":
            host, port = parse_host_port(loc)
            if not host or not 0 < int(port) < 65536:
                raise ValueError("expected host:port")
    except (ValueError, TypeError) as exc:
        raise PortsimInputError(f"--scheduler {address}: not a Dask scheduler address like tcp://host:8786 "
                                f"({' '.join(str(exc).split())})") from None
    return address


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None):
    """A Client on the cluster at `scheduler`, else on a LocalCluster of `workers` (default: the
    machine's cores) single-threaded worker processes, closed on exit."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        check_scheduler_address(scheduler)
        try:
            client = Client(scheduler, set_as_default=False, timeout=SCHEDULER_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as exc:
            raise PortsimInputError(f"--scheduler {scheduler}: no Dask scheduler reached ({one_line(exc)})") from None
        with client:
            yield client
        return
    n = workers or os.cpu_count() or 1
    # Ctrl-C reaches the whole process group: a worker still importing (before its preload,
    # `worker_signals`, makes it ignore SIGINT) printed a KeyboardInterrupt traceback. So SIGINT
    # is blocked in this thread while the cluster starts: the cluster's threads, and the worker
    # processes they spawn, inherit the blocked mask and never take it. Another thread of ours
    # may still take it, so the signal is also held (`signals.hold`) and raised once the cluster
    # is up, which then closes it: no half-started cluster, no leaked semaphores.
    # (multiprocessing's resource tracker, started with the first worker, unblocks SIGINT in the
    # thread that starts it: started here first, it leaves the mask alone.)
    from multiprocessing import resource_tracker

    from portsim.util import signals

    resource_tracker.ensure_running()
    cluster = None
    try:
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        signals.hold()
        try:
            # the cluster's own log only at CRITICAL: a run's failure reaches its future (runs.csv's
            # error column), and what Dask logs at ERROR is its shutdown (a worker still in a run when
            # a Ctrl-C closes the scheduler logs a failed heartbeat with its traceback)
            cluster = LocalCluster(n_workers=n, processes=True, threads_per_worker=1, dashboard_address=":0",
                                   silence_logs=logging.CRITICAL, env=worker_env(), preload=["portsim.sweep.worker_signals"])
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)
            signals.release()  # a Ctrl-C (or SIGTERM) meanwhile is raised here
        with Client(cluster, set_as_default=False) as client:
            yield client
    finally:
        if cluster is not None:
            # a Ctrl-C in the middle of closing would leave worker processes unjoined (the resource
            # tracker then warns of leaked semaphores): held, and raised once the cluster is closed
            signals.hold()
            try:
                cluster.close()
            finally:
                signals.release()


def execute(sweep: Sweep, out_dir: Path, client, bar=None, task: Callable[[dict], dict] = run_task,
            retries: int = TASK_RETRIES) -> dict[str, int]:
    """Run the runs of `sweep` not yet done in `out_dir`. Returns {"done", "failed", "skipped"}.

    task: the function run per run (tests pass one that fails on purpose)."""
    from distributed import as_completed

    store = RunStore(out_dir)
    store.clean_partial()
    runs = sweep.runs()
    todo = [r for r in runs if not store.done(r.key)]
    counts = {"done": 0, "failed": 0, "skipped": len(runs) - len(todo)}
    if bar is not None:
        bar.update(counts["skipped"])
    futures = {client.submit(task, r.to_dict(), key=KEY_PREFIX + r.key, retries=retries): r for r in todo}
    try:
        for fut in as_completed(list(futures), loop=client.loop):
            run = futures[fut]
            if fut.status == "error":
                out = {"record": lost_record(run, fut.exception()), "kpis": None, "files": {}}
            else:
                out = fut.result()
            store.write(run.key, out["record"], out["kpis"], out["files"])
            counts["done" if out["record"]["status"] == "ok" else "failed"] += 1
            fut.release()
            if bar is not None:
                bar.update(1)
    finally:
        for fut in futures:
            if not fut.done():
                fut.cancel()
    return counts
