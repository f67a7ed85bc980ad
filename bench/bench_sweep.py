"""The same sweep on a local Dask cluster of 1 and of 2 worker processes: speed-up, and the
same runs.csv (wall time, worker and memory aside) and summary.csv bytes from both.

    python bench/bench_sweep.py [--sweep NAME_OR_PATH] [--seeds N] [--duration S] [--workers 1 2]

Default: `sweeps/fleet_size.toml` (terminal_a, each fleet on its own sizes: 16 to 80 small
AGVs, 8 to 40 15 m AGVs) with 2 seeds of 120 simulated seconds: 16 runs. Times the runs alone
(cluster up, every run submitted, last result stored) and the cluster start separately, and
prints the load average: on a shared machine other processes take cores from the workers, and
the speed-up says so. "busy" is the sum of the runs' own wall times: busy / (workers x wall)
is how much of the wall time the workers spent running.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import pandas as pd

from portsim.sweep.execute import dask_client, execute
from portsim.sweep.outputs import write_results
from portsim.sweep.spec import load_sweep, resolve_sweep
from portsim.sweep.summary import TAIL_COLUMNS



def timed(sweep, out: Path, workers: int) -> tuple[float, float, dict]:
    t0 = time.perf_counter()
    with dask_client(workers=workers) as client:
        client.wait_for_workers(workers)
        t1 = time.perf_counter()
        counts = execute(sweep, out, client)
        t2 = time.perf_counter()
    write_results(sweep, out)
    return t1 - t0, t2 - t1, counts


def strip_tail(path: Path) -> list[str]:
    return [",".join(line.split(",")[: -len(TAIL_COLUMNS)]) for line in path.read_text().splitlines()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", default="fleet_size", help="sweep name or .toml path [default: fleet_size]")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_sweep-") as tmp:
        tmp = Path(tmp)
        sweep = load_sweep(resolve_sweep(args.sweep), seeds=args.seeds, duration_s=args.duration)
        print(f"{sweep.sweep_id}: {len(sweep.points())} points x {len(sweep.seeds)} seeds = {len(sweep.runs())} runs, "
              f"{sweep.duration_s} s simulated each")
        times = {}
        for n in args.workers:
            load = os.getloadavg()[0]
            start, runs_s, counts = timed(sweep, tmp / f"w{n}", n)
            times[n] = runs_s
            busy = float(pd.read_csv(tmp / f"w{n}" / "runs.csv").wall_time_s.sum())
            print(f"{n} worker(s): runs {runs_s:.1f} s wall (cluster start {start:.1f} s), busy {busy:.1f} s "
                  f"({busy / (n * runs_s):.0%} of {n} x wall); load average {load:.1f} -> {os.getloadavg()[0]:.1f} "
                  f"on {os.cpu_count()} cores; {counts}")
        base = args.workers[0]
        for n in args.workers[1:]:
            print(f"speed-up {base} -> {n} workers: {times[base] / times[n]:.2f}")
            same_runs = strip_tail(tmp / f"w{base}" / "runs.csv") == strip_tail(tmp / f"w{n}" / "runs.csv")
            same_summary = (tmp / f"w{base}" / "summary.csv").read_bytes() == (tmp / f"w{n}" / "summary.csv").read_bytes()
            print(f"same runs.csv (less {', '.join(TAIL_COLUMNS)}): {same_runs}; same summary.csv bytes: {same_summary}")


if __name__ == "__main__":
    main()
