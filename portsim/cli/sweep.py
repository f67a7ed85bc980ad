"""`python -m portsim sweep NAME`: a sweep file's runs on Dask, then runs.csv, summary.csv, figures.

The sweep file is validated (every point's scenario loaded) before any output folder or worker
exists. Runs already stored under `<out>/runs/` are skipped, so the same command resumes an
interrupted sweep; the result files are rebuilt from every stored run at the end.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

from portsim.cli.options import int_arg
from portsim.config.bounds import SEEDS_MAX  # --seeds at most
from portsim.cli.run import duration_arg  # the one --duration check, as for `portsim run`
from portsim.util import signals
from portsim.util.errors import PortsimInputError
from portsim.util.output import check_store_dir
from portsim.util.progress import progress

WORKERS_MAX = 1024  # --workers at most (and never more than the machine's cores: capped with a warning)


def machine_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def scheduler_arg(text: str) -> str:
    import argparse

    from portsim.sweep.execute import check_scheduler_address

    try:
        return check_scheduler_address(text)
    except PortsimInputError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix(f"--scheduler {text}: ")) from None


def cmd_sweep(args) -> int:
    from portsim.sweep.spec import load_sweep, resolve_sweep
    from portsim.sweep.outputs import SWEEP_FILE

    if args.workers is not None and args.scheduler is not None:
        raise PortsimInputError("--workers and --scheduler: give one (a local cluster of N workers, or a running one)")
    if args.out is not None:
        check_store_dir(args.out, legacy_file=SWEEP_FILE)
    sweep = load_sweep(resolve_sweep(args.sweep), seeds=args.seeds, duration_s=args.duration)
    out = Path(args.out or f"out/sweeps/{sweep.sweep_id}")
    check_store_dir(out, legacy_file=SWEEP_FILE)
    workers = args.workers
    cores = machine_cores()
    if workers is not None and workers > cores:
        print(f"portsim: warning: --workers {workers}: more than the {cores} cores here (each run takes one); "
              f"using {cores}", file=sys.stderr)
        workers = cores
    if workers is None and args.scheduler is None:
        workers = cores  # the cores this process may use (its affinity), not every core of the machine

    from portsim.sweep.execute import dask_client, execute
    from portsim.sweep.outputs import write_results
    from portsim.sweep.store import RunStore
    from portsim.sweep.summary import other_keys

    runs = sweep.runs()
    try:
        with signals.unwrapped():  # a signal raised inside a C callback comes as a SystemError
            with dask_client(workers, args.scheduler) as client:
                n_workers = len(client.scheduler_info(n_workers=-1)["workers"])
                with progress(len(runs), f"{sweep.sweep_id} (runs)", args.quiet, unit="run") as bar:
                    counts = execute(sweep, out, client, bar)
            runs_csv, summary, breakeven, sizing = write_results(sweep, out)
    except (KeyboardInterrupt, signals.Terminated) as exc:
        store = RunStore(out)
        n = sum(store.done(r.key) for r in runs)
        # what stays: the stored runs (each whole); the main handler prints this after "interrupted; "
        exc.kept = (f"{n} of {len(runs)} runs stored in {out / 'runs'} are kept (the same command resumes and "
                    "rebuilds runs.csv and summary.csv)" if n else "no run finished, nothing written")
        raise
    if not args.quiet:
        fleets = "one fleet each" if sweep.sized else f"{len(sweep.fleets)} fleets"
        print(f"{sweep.sweep_id}: {len(sweep.points())} points ({fleets}) x {len(sweep.seeds)} seeds = "
              f"{len(runs)} runs on {n_workers} workers: {counts['done']} done, {counts['failed']} failed, "
              f"{counts['skipped']} already stored")
        for r in runs_csv[runs_csv.status != "ok"].itertuples():
            print(f"  failed: point {r.point} seed {r.seed} {r.fleet}: {r.error}")
        mph = summary[summary.metric == "moves_per_hour"]
        keys = other_keys(sweep) if sweep.sized else sweep.axis_keys  # with [sizes]: fleet_size says the size
        cols = [*keys, "fleet", "fleet_size", "n", "mean", "ci95_low", "ci95_high"]
        print("moves/h:\n" + mph[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
        for b in breakeven.itertuples():
            print(f"break-even: {sweep.x_key} = {b.x:.3g} at {b.value:.4g} moves/h ({b.ahead_below} ahead below; "
                  + ("intervals apart on both sides)" if b.separated else "within the 95% intervals)"))
        one = lambda v: "-" if v != v else f"{v:.1f}"  # noqa: E731 - NaN: no value
        for r in sizing.itertuples(index=False):
            print(f"sizing: {r.fleet} at {r.share:.0%} of {r.gross_rate_moves_per_h:g} moves/h: {one(r.agvs)} AGVs "
                  f"(band {one(r.agvs_ci_low)} - {one(r.agvs_ci_high)})" + (f"; {r.note}" if r.note else ""))
        print(f"wrote {out}: runs.csv ({len(runs_csv)} rows), summary.csv ({len(summary)} rows), breakeven.csv, "
              "sizing.csv, sizing.md (the README's tables), report.html, sweep.json, figures/, runs/<key>/")
    return 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("sweep", help="many terminal runs over axes and seeds, on Dask",
                              description="Run sweeps/NAME.toml (or a .toml path): every point x seed x fleet on a Dask "
                                          "cluster, then runs.csv, summary.csv (95% CI) and figures.")
    p.add_argument("sweep", metavar="NAME", help="sweep name (sweeps/NAME.toml) or path to a .toml file")
    p.add_argument("--out", help="output folder; runs stored in it are kept and skipped [default: out/sweeps/ID]")
    p.add_argument("--workers", type=int_arg(1, WORKERS_MAX), help="start a local Dask cluster of N single-threaded "
                   "worker processes, at most the machine's cores [default: the machine's cores]")
    p.add_argument("--scheduler", metavar="ADDRESS", type=scheduler_arg,
                   help="use the running Dask cluster at ADDRESS (tcp://host:port)")
    p.add_argument("--seeds", type=int_arg(1, SEEDS_MAX), help=f"seeds 1..N instead of the file's (N at most {SEEDS_MAX})")
    p.add_argument("--duration", type=duration_arg, help="simulated seconds per run (overrides the sweep file and scenario)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    p.set_defaults(func=cmd_sweep)
