"""A warm start: `python -m portsim run terminal_a --duration 10 --out D --quiet` and
`python -m portsim --help`, wall clock and the child's CPU (user + sys, `RUSAGE_CHILDREN`, which
counts a forked child of the run too), each command in a fresh process, `--runs` times; with
`--against CHECKOUT` the same commands from that checkout (PYTHONPATH) alternated with this one's,
so both see the same load; each run with `--processes 2` (the second fleet and half the figures
in a second process), with `--serial-too` also with `--processes 1` (all in one process; the
other checkout's runs take its own default). One warm-up run of each first (numba's cache, the OS's file
cache).

    python bench/bench_startup.py [--runs 5] [--against /path/to/other/checkout] [--serial-too] [--duration 10]

Timings only, no assertions: on a shared machine the wall clock holds other sessions' work; the
load average is printed before and after.
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent


def timed(cmd: list[str], checkout: Path) -> tuple[float, float]:
    """(wall, CPU) [s] of one command run from `checkout`."""
    env = dict(os.environ, PYTHONPATH=str(checkout))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds of the run")
    ap.add_argument("--against", type=Path, help="another checkout, run alternately with this one")
    ap.add_argument("--serial-too", action="store_true", help="this checkout's run with --processes 1 as well")
    args = ap.parse_args()
    checkouts = {"this": HERE} | ({"serial": HERE} if args.serial_too else {}) | \
        ({"other": args.against.resolve()} if args.against else {})
    results = {(name, what): [] for name in checkouts for what in ("run", "help")}
    print(f"load average at the start {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        def run_cmd(name):
            extra = {"this": ["--processes", "2"], "serial": ["--processes", "1"]}.get(name, [])
            return [sys.executable, "-m", "portsim", "run", "terminal_a", "--duration", f"{args.duration:g}",
                    "--out", str(Path(tmp) / name), "--quiet", *extra]

        for name, checkout in checkouts.items():  # warm-up
            timed(run_cmd(name), checkout)
        for _ in range(args.runs):
            for name, checkout in checkouts.items():
                results[(name, "run")].append(timed(run_cmd(name), checkout))
                if name != "serial":
                    results[(name, "help")].append(timed([sys.executable, "-m", "portsim", "--help"], checkout))
    for (name, what), rows in results.items():
        if not rows:
            continue
        walls, cpus = [w for w, _ in rows], [c for _, c in rows]
        print(f"{name:5s} {checkouts[name]}  {what:4s} wall median {statistics.median(walls):5.2f} s "
              f"({', '.join(f'{w:.2f}' for w in walls)}), CPU median {statistics.median(cpus):5.2f} s "
              f"({', '.join(f'{c:.2f}' for c in cpus)})")
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
