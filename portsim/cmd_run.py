"""`python -m portsim run NAME`: a terminal scenario co-simulated with SUMO."""
from __future__ import annotations

import sys
from pathlib import Path

from portsim.errors import PortsimInputError
from portsim.output import atomic_output_dir, write_csv
from portsim.progress import progress


def cmd_run(args) -> int:
    from portsim.cosim import Cosimulation
    from portsim.sumo_bridge import SumoBridge
    from portsim.terminal_scenario import load_terminal_scenario, resolve_scenario

    if args.duration is not None and not args.duration > 0:
        raise PortsimInputError(f"--duration: must be > 0 (got {args.duration})")
    path = resolve_scenario(args.scenario)
    config, net, scenario_id = load_terminal_scenario(path, duration_s=args.duration, seed=args.seed)
    out = Path(args.out or f"out/{scenario_id}")
    with atomic_output_dir(out) as tmp:
        with SumoBridge(config.net_file, step_length_s=config.sumo_step_s, out_dir=tmp, seed=config.seed,
                        gui=args.gui, extra_options={"device.fcd.period": config.fcd_period_s}) as bridge:
            with progress(config.duration_s, f"{scenario_id} (simulated s)", args.quiet, unit="s") as bar:
                result = Cosimulation(config, net, bridge).run(progress=bar)
        write_csv(result.dockings, tmp / "dockings.csv")
        write_csv(result.lanes, tmp / "lanes.csv")
        write_csv(result.collisions, tmp / "collisions.csv")
    if not args.quiet:
        d = result.dockings
        dual = d[d.fleet == "dual"]
        print(f"{scenario_id}: {config.duration_s:g} s simulated in {result.wall_time_s:.1f} s wall "
              f"({config.duration_s / result.wall_time_s:.0f}x real time)")
        print(f"dockings: {len(d)} ({len(dual)} dual: {int((dual.approach == 'straight').sum())} straight, "
              f"{int((dual.approach == 'turning').sum())} turning); within tolerance: "
              f"{d.within_tol.mean() * 100 if len(d) else float('nan'):.1f}% all, "
              f"{dual.within_tol.mean() * 100 if len(dual) else float('nan'):.1f}% dual")
        if len(d):
            print(d.groupby(["fleet", "approach"]).agg(n=("pos_err_m", "size"), pos_err_p95_m=("pos_err_m", lambda s: s.quantile(0.95)),
                                                       heading_err_max_rad=("heading_err_rad", lambda s: s.abs().max()))
                  .to_string(float_format=lambda v: f"{v:.4g}"))
        print(f"collisions: {len(result.collisions)}")
        print(f"wrote {out}/dockings.csv, lanes.csv, collisions.csv, portsim.sumocfg, fcd.xml")
    return 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("run", help="co-simulate a terminal scenario with SUMO",
                              description="Run scenarios/NAME.toml (or a .toml path) headless in SUMO and write the logs.")
    p.add_argument("scenario", metavar="NAME", help="scenario name (scenarios/NAME.toml) or path to a .toml file")
    p.add_argument("--out", help="output folder, replaced as a whole [default: out/NAME]")
    p.add_argument("--duration", type=float, help="simulated seconds (overrides the scenario)")
    p.add_argument("--seed", type=int, help="random seed (overrides the scenario)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    p.add_argument("--gui", action="store_true", help="run the same through traci and sumo-gui")
    p.set_defaults(func=cmd_run)
