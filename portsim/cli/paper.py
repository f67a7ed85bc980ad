"""`python -m portsim paper`: every scenario of the seed paper, the table and the figures."""
from __future__ import annotations

from pathlib import Path

from portsim.util.errors import PortsimInputError
from portsim.util.output import check_output_dir, refuse_inputs_inside


def cmd_paper(args) -> int:
    # imported here, not at the top: `portsim --help` and the other commands do not load them
    from portsim.paper.reproduce import format_table, run_paper, write_paper_outputs
    from portsim.paper.scenario import PAPER_SCENARIO_DIR, load_paper_scenarios

    check_output_dir(args.out)  # refused before anything runs
    folder = PAPER_SCENARIO_DIR if args.scenarios is None else Path(args.scenarios)
    scenarios = load_paper_scenarios(folder)  # all validated before anything runs
    refuse_inputs_inside(args.out, {"scenario folder": folder})
    if args.only:
        known = {s.scenario_id for s in scenarios}
        for sid in args.only:
            if sid not in known:
                raise PortsimInputError(f"--only: unknown scenario {sid!r} (known: {', '.join(sorted(known))})")
        scenarios = [s for s in scenarios if s.scenario_id in args.only]
    table, results, sweeps = run_paper(scenarios, args.quiet)
    write_paper_outputs(Path(args.out), table, results, sweeps, scenarios)
    if not args.quiet:
        print(format_table(table))
        print(f"\nwrote {Path(args.out) / 'paper_table.csv'} ({len(table)} rows), timeseries/ and figures/")
    return 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("paper", help="reproduce every scenario of the seed paper",
                              description="Run the seed paper's scenarios; write paper_table.csv, time series and figures.")
    p.add_argument("--out", default="out/paper", help="output folder [default: out/paper]; an existing one is replaced only if portsim wrote it")
    p.add_argument("--scenarios", default=None, help="folder of scenario TOML files [default: the shipped paper scenarios]")
    p.add_argument("--only", nargs="+", metavar="ID", help="run only these scenario ids")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no table")
    p.set_defaults(func=cmd_paper)
