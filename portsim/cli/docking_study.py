"""`portsim docking-study`: the rac over generated docking approaches under the literal and looser
angular-acceleration limits and a model mismatch (`portsim.paper.docking_study`)."""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from portsim.util.output import atomic_output_dir, check_output_dir, write_csv


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 1 <= value <= 5000:
        raise argparse.ArgumentTypeError(f"must be in 1..5000 (got {value})")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (got {value})")
    return value


# --settings keys -> `portsim.paper.docking_study.SETTINGS`, in that order
SETTING_KEYS = ("literal", "1", "5", "inf", "mismatch")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("docking-study", help="the rac's docking over generated approaches",
                              description=__doc__)
    p.add_argument("--n", type=_positive_int, default=200, help="approaches (default 200)")
    p.add_argument("--seed", type=_seed, default=2026, help="generator seed (default 2026)")
    p.add_argument("--out", type=Path, default=Path("out/docking_study"),
                   help="output folder [default: out/docking_study]: approaches.csv (a row per approach and setting), summary.csv")
    p.add_argument("--batch", type=_positive_int, default=100, help="pairs per vectorised simulation")
    p.add_argument("--settings", nargs="+", choices=SETTING_KEYS, default=list(SETTING_KEYS), metavar="S",
                   help=f"limit settings to run, of {', '.join(SETTING_KEYS)} [default: all] (each takes about "
                        "1/5 of the time; literal = the printed 0.25 rad/s^2)")
    p.set_defaults(func=run)


def run(args) -> int:
    from portsim.paper.docking_study import SETTINGS, summarise, run_study

    check_output_dir(args.out)  # refused before anything runs
    t0 = time.perf_counter()
    chosen = tuple(st for key, st in zip(SETTING_KEYS, SETTINGS) if key in args.settings)
    per = run_study(args.n, args.seed, settings=chosen, batch=args.batch)
    summary = summarise(per)
    with atomic_output_dir(args.out) as tmp:
        write_csv(per, tmp / "approaches.csv")
        write_csv(summary, tmp / "summary.csv")
    print(summary.to_string(index=False))
    print(f"{args.n} approaches x {summary.shape[0]} settings in {time.perf_counter() - t0:.0f} s -> {args.out}")
    return 0
