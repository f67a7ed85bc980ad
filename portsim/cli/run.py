"""`python -m portsim run NAME`: a terminal scenario co-simulated with SUMO.

With a `[workload]` the scenario is a terminal-operations run: the small-AGV fleet ("dual") and
the single 15 m AGVs ("single") each work the same job list in their own SUMO run, on one loop, and
the comparison is written (`portsim.terminal.run`). Without one, fixed units cycle through
handover points (`portsim.cosim.loop.MissionDirector`).
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from portsim.cli.options import plain
from portsim.config.bounds import DURATION_MAX_S, SEED_MAX
from portsim.util.errors import PortsimInputError
from portsim.util.output import atomic_output_dir, check_output_dir, refuse_inputs_inside, write_csv
from portsim.util.progress import progress

HANDOVER_POINTS_FILE = "handover_points.csv"  # the network's points, for `portsim replay`
CARRIERS_FILE = "carriers.csv"  # carrier state intervals (idle, empty, loaded, docking, waiting, handover)


def duration_arg(text: str) -> float:
    """--duration: simulated seconds, finite, in (0, DURATION_MAX_S]."""
    try:
        v = plain(text, float)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (math.isfinite(v) and 0 < v <= DURATION_MAX_S):
        raise argparse.ArgumentTypeError(f"must be in (0, {DURATION_MAX_S:g}] s (got {text.strip()})")
    return v


def seed_arg(text: str) -> int:
    """--seed: an integer SUMO accepts, 0 .. 2**31 - 1."""
    try:
        v = plain(text, int)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 0 <= v <= SEED_MAX:
        raise argparse.ArgumentTypeError(f"must be in 0..{SEED_MAX} (got {text.strip()})")
    return v


def write_handover_points(points, path: Path) -> None:
    import pandas as pd

    rows = [(p.point_id, p.kind, p.x_m, p.y_m, p.heading_rad) for p in sorted(points.values(), key=lambda p: p.point_id)]
    write_csv(pd.DataFrame(rows, columns=["point_id", "kind", "x_m", "y_m", "heading_rad"]), path)


def _print_dockings(d) -> None:
    if not len(d):
        print("dockings: 0")
        return
    paired = d[d.follower_id.fillna("").astype(str) != ""]
    print(f"dockings: {len(d)} ({len(paired)} by pairs: {int((paired.approach == 'straight').sum())} straight, "
          f"{int((paired.approach == 'turning').sum())} turning); within tolerance: {d.within_tol.mean() * 100:.1f}%")
    print(d.groupby(["fleet", "approach"]).agg(n=("pos_err_m", "size"), pos_err_p95_m=("pos_err_m", lambda s: s.quantile(0.95)),
                                               heading_err_max_rad=("heading_err_rad", lambda s: s.abs().max()))
          .to_string(float_format=lambda v: f"{v:.4g}"))


def _run_missions(args, config, net, scenario_id, out: Path) -> int:
    from portsim.cosim.loop import Cosimulation
    from portsim.sumo.bridge import SumoBridge

    with atomic_output_dir(out) as tmp:
        with SumoBridge(config.net_file, step_length_s=config.sumo_step_s, out_dir=tmp, seed=config.seed,
                        gui=args.gui, extra_options={"device.fcd.period": config.fcd_period_s}) as bridge:
            with progress(config.duration_s, f"{scenario_id} (simulated s)", args.quiet, unit="s") as bar:
                result = Cosimulation(config, net, bridge).run(progress=bar)
        write_csv(result.dockings, tmp / "dockings.csv")
        write_csv(result.lanes, tmp / "lanes.csv")
        write_csv(result.collisions, tmp / "collisions.csv")
        write_handover_points(config.points, tmp / HANDOVER_POINTS_FILE)
    if not args.quiet:
        print(f"{scenario_id}: {config.duration_s:g} s simulated in {result.wall_time_s:.1f} s wall "
              f"({config.duration_s / result.wall_time_s:.0f}x real time)")
        _print_dockings(result.dockings)
        print(f"collisions: {len(result.collisions)}")
        print(f"wrote {out}/dockings.csv, lanes.csv, collisions.csv, handover_points.csv, portsim.sumocfg, fcd.xml")
    return 0


def _run_operations(args, config, net, scenario_id, out: Path) -> int:
    from portsim.terminal.run import run_fleets, write_outputs
    from portsim.util import forked

    fleets = ("dual", "single") if args.fleet == "both" else (args.fleet,)
    parallel = forked.spare_core() if args.processes is None else args.processes == 2
    with atomic_output_dir(out) as tmp:
        runs = run_fleets(config, net, tmp, fleets, gui=args.gui, parallel=parallel,
                          progress=lambda fleet: progress(config.duration_s, f"{scenario_id} {fleet} fleet (simulated s)",
                                                          args.quiet, unit="s"))
        comparison = write_outputs(tmp, runs, config, net, title=f"portsim run {scenario_id}", parallel=parallel)
        import pandas as pd

        write_csv(pd.concat([r.ops.carrier_frame(r.sim_time_s).assign(fleet=f)[["fleet", "carrier_id", "state", "start_s", "end_s"]]
                             for f, r in runs.items()], ignore_index=True), tmp / CARRIERS_FILE)
        write_handover_points(config.points, tmp / HANDOVER_POINTS_FILE)
    if not args.quiet:
        for fleet, r in runs.items():
            n = config.fleet_size(fleet)
            print(f"{fleet:6s} fleet: {n} AGVs, {r.sim_time_s:g} s simulated in {r.wall_time_s:.1f} s wall, "
                  f"{int(r.ops.jobs_frame().dropoff_done_s.notna().sum())} jobs done, {len(r.collisions)} collisions, "
                  f"{len(r.emergency_stops)} emergency stops, {len(r.faults)} faults")
        print(f"fleet sizes: {config.n_single_agvs} single 15 m AGVs against {config.n_small_agvs} small AGVs"
              + (" (equal carrying capacity)" if config.n_small_agvs == 2 * config.n_single_agvs else ""))
        if comparison is not None:
            print(comparison.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
        import pandas as pd
        _print_dockings(pd.concat([r.dockings.assign(fleet=f) for f, r in runs.items()], ignore_index=True))
        print(f"wrote {out}: comparison.csv, kpis.json, jobs.csv, carriers.csv, formations.csv, dockings.csv, lanes.csv, "
              f"collisions.csv, emergency_stops.csv, faults.csv, handover_points.csv, figures/, sumo_<fleet>/ (.sumocfg, net, fcd.xml)")
    return 0


def cmd_run(args) -> int:
    from portsim.terminal.scenario import load_terminal_scenario, resolve_scenario

    if args.out is not None:
        check_output_dir(args.out)  # refused before the scenario is even read
    path = resolve_scenario(args.scenario)
    config, net, scenario_id = load_terminal_scenario(path, duration_s=args.duration, seed=args.seed)
    out = Path(args.out or f"out/{scenario_id}")
    check_output_dir(out)
    inputs = {"scenario": path, "network folder": Path(config.net_file).parent}
    if config.workload is not None and config.workload.jobs_csv is not None:
        inputs["jobs CSV"] = config.workload.jobs_csv
    refuse_inputs_inside(out, inputs)
    if config.workload is None:
        if args.fleet != "both":
            raise PortsimInputError(f"{path}: --fleet needs a [workload] in the scenario")
        return _run_missions(args, config, net, scenario_id, out)
    return _run_operations(args, config, net, scenario_id, out)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("run", help="co-simulate a terminal scenario with SUMO",
                              description="Run scenarios/NAME.toml (or a .toml path) headless in SUMO and write the logs.")
    p.add_argument("scenario", metavar="NAME", help="scenario name (scenarios/NAME.toml) or path to a .toml file")
    p.add_argument("--out", help="output folder [default: out/NAME]; an existing one is replaced only if portsim "
                                 "wrote it")
    p.add_argument("--duration", type=duration_arg, help="simulated seconds (overrides the scenario)")
    p.add_argument("--seed", type=seed_arg, help=f"random seed, 0..{SEED_MAX} (overrides the scenario)")
    p.add_argument("--fleet", choices=("dual", "single", "both"), default="both",
                   help="which fleet(s) to run on the job list [default: both]")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    p.add_argument("--gui", action="store_true", help="run the same through traci and sumo-gui")
    p.add_argument("--processes", type=int, choices=(1, 2),
                   help="1: everything in this process, the fleets one after the other; 2: the second fleet and half "
                        "the figures in a second process [default: 2 when the load average leaves a core free]; "
                        "the same output either way")
    p.set_defaults(func=cmd_run)
