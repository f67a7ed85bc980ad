"""Terminal operations run: the small-AGV fleet and the single 15 m AGV fleet on the same job list,
each in its own SUMO simulation of the same terminal, through the same loop; KPIs, the comparison
table and figures.

One path for data: scenario -> `TerminalConfig` -> two simulations -> frames ->
`compute_kpis` -> comparison.csv / kpis.json / CSV logs -> figures (plotting reads the frames).
"""
from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from portsim.cosim.loop import Cosimulation, CosimConfig, DrivingSettings
from portsim.terminal.config import TerminalConfig, TerminalFleetRun
from portsim.terminal.dual_fleet import OpsDirector, slot_front_axle
from portsim.terminal.kpis import comparison_frame, compute_kpis
from portsim.util.output import write_csv
from portsim.network.net import load_buffers
from portsim.network.zones import network_lanes
from portsim.sumo.bridge import SumoBridge
from portsim.terminal.spots import carrier_ids, fleet_parking
from portsim.terminal.ops import TerminalOps
from portsim.terminal.dispatch import TravelTime, make_policy
from portsim.terminal.workload import yard_service_s

FLEETS = ("dual", "single")


def fleet_bays(config: CosimConfig, net, n: int) -> list[tuple[str, float]]:
    """The buffer bays (edge, front-bumper position) of the scenario's network for the fleet's
    vehicles; a network without `[[buffer]]` stretches gets n generated depot slots instead."""
    return fleet_parking(load_buffers(config.net_file.parent, net), net, config.points, n, config.vehicle.length_m,
                         config.fleet_name)


def driving_travel(driving: DrivingSettings, speed_max_mps: float = math.inf) -> TravelTime:
    """Travel times for the dispatcher from a driving envelope: cruise speed (at most the speed
    limit), acceleration and service braking."""
    return TravelTime(min(driving.cruise_speed_mps, speed_max_mps), driving.accel_mps2, driving.decel_mps2)


def fleet_travel(config: CosimConfig) -> TravelTime:
    """The fleet's travel times: its own driving envelope under its speed limit."""
    return driving_travel(config.driving, config.fleet.limits.speed_max_mps)


def run_fleet(config: TerminalConfig, net, sumo_dir: Path, gui: bool = False, progress=None) -> TerminalFleetRun:
    """One fleet (`config.vehicle.fleet`: "dual" small AGVs or "single" 15 m AGVs) on the
    scenario's job list, in its own SUMO run; both fleets go through the same loop
    (`Cosimulation`) and the same director (`OpsDirector`)."""
    fleet = config.fleet_name
    wl, dp = config.workload, config.workload.dispatch
    ids = carrier_ids(fleet, config.fleet_size())
    travel = fleet_travel(config)
    ops = TerminalOps(wl.jobs, list(wl.cranes), list(wl.blocks), fleet, ids, policy=make_policy(dp.policy, travel),
                      horizon_s=dp.horizon_s, travel=travel, slack_s=dp.slack_s, keep_slack_s=dp.keep_slack_s,
                      vehicle=config.vehicle, yard_service_s=yard_service_s(wl.jobs, wl.yard_crane, config.seed))
    slots = slot_front_axle(fleet_bays(config, net, len(ids)), config.geometry.front_overhang_m)
    director = OpsDirector(ops, slots, points=config.points, energy=wl.energy.of(fleet),
                           container_mass_kg=wl.energy.container_mass_kg, keep_pairs=dp.keep_pairs,
                           reassign_after_s=config.fault_settings.reassign_after_s)
    with SumoBridge(config.net_file, step_length_s=config.sumo_step_s, out_dir=sumo_dir, seed=config.seed, gui=gui,
                    vehicle_types=(config.vehicle,), extra_options={"device.fcd.period": config.fcd_period_s}) as bridge:
        r = Cosimulation(config, net, bridge, director=director).run(progress=progress)
    return TerminalFleetRun(**vars(r), ops=ops, formations=director.formations_frame() if fleet == "dual" else None,
                            waits=director.waits_frame())


def run_fleets(config: TerminalConfig, net, out_dir: Path, fleets, gui: bool = False, progress=None,
               parallel: bool = True) -> dict[str, TerminalFleetRun]:
    """`run_fleet` for each of `fleets` into `out_dir/sumo_<fleet>`. The fleets share nothing
    (each its own SUMO, seed, job list and ops), so with `parallel` (two fleets, no GUI, fork
    available) the last runs in a forked child beside the others, on the machine's second core:
    the same bytes either way (tests/test_parallel_run.py). `progress(fleet)`: a context manager
    giving that fleet's progress callback; the child's fleet shows none."""
    from contextlib import nullcontext

    from portsim.util import forked

    bar = progress or (lambda fleet: nullcontext())
    fleets = list(fleets)
    child = None
    if parallel and len(fleets) > 1 and not gui and forked.available():
        _load_before_fork(config)
        last = fleets.pop()
        child = forked.Forked(run_fleet, config.of_fleet(last), net, out_dir / f"sumo_{last}")
    with child or nullcontext():
        runs = {}
        for fleet in fleets:
            with bar(fleet) as cb:
                runs[fleet] = run_fleet(config.of_fleet(fleet), net, out_dir / f"sumo_{fleet}", gui=gui, progress=cb)
        if child is not None:
            runs[last] = child.result()
    return runs


def _load_before_fork(config: TerminalConfig) -> None:
    """What a fleet's run loads at its start, loaded once here so that a forked child inherits it
    instead of loading it again: numba's target and the assignment's scipy.optimize (about 0.5
    and 0.3 s of CPU per process)."""
    import scipy.optimize  # noqa: F401  (terminal.dispatch imports it at its first round)

    if config.fleet.backend == "kernel":
        from portsim.core import kernel

        kernel.load_target()


def fleet_kpis(run: TerminalFleetRun, config: TerminalConfig, net) -> dict:
    ops, t_end = run.ops, run.sim_time_s
    lane_lengths, lane_zone = network_lanes(net, str(config.net_file))
    return compute_kpis(run.fleet, ops.jobs_frame(), ops.crane_frame(t_end), ops.carrier_frame(t_end), ops.tasks_frame(),
                        ops.queue_frame(), run.lanes, lane_lengths, run.dockings, run.collisions, t_end, lane_zone=lane_zone,
                        cost=config.cost,
                        emergency_stops=len(run.emergency_stops), road_area_m2s=run.road_area_m2s, energy=run.stats,
                        faults=run.faults,
                        n_cranes=len(config.workload.cranes),
                        points=sorted({hp.station_id for hp in config.points.values() if hp.kind in ("crane", "block")}))


def _with_fleet(frame: pd.DataFrame, fleet: str) -> pd.DataFrame:
    out = frame.copy()
    if "fleet" in out.columns:
        out["fleet"] = fleet
        return out
    out.insert(0, "fleet", fleet)
    return out


def write_outputs(out: Path, runs: dict[str, TerminalFleetRun], config: TerminalConfig, net,
                  title: str = "portsim run", parallel: bool = True) -> pd.DataFrame | None:
    """CSV logs, kpis.json, comparison.csv (both fleets), figures and report.html into `out`.
    With `parallel` (and fork) the figures that read the runs alone are drawn in a forked child
    while this process computes the KPIs, writes the tables and draws the rest: the same files."""
    from contextlib import nullcontext

    from portsim.terminal import figures as figs
    from portsim.terminal.kpis import kpis_json
    from portsim.terminal.report import run_report_html
    from portsim.util import forked
    from portsim.util.environment import ENVIRONMENT_KEY, environment

    (out / "figures").mkdir(exist_ok=True)
    child = (forked.Forked(figs.run_figures, out / "figures", runs, config, net)
             if parallel and forked.available() else None)
    with child or nullcontext():
        for run in runs.values():
            run.kpis = fleet_kpis(run, config, net)
        order = [f for f in FLEETS if f in runs]
        write_csv(pd.concat([_with_fleet(runs[f].ops.jobs_frame(), f) for f in order], ignore_index=True), out / "jobs.csv")
        write_csv(pd.concat([_with_fleet(runs[f].dockings, f) for f in order], ignore_index=True), out / "dockings.csv")
        write_csv(pd.concat([_with_fleet(runs[f].lanes, f) for f in order], ignore_index=True), out / "lanes.csv")
        write_csv(pd.concat([_with_fleet(runs[f].collisions, f) for f in order], ignore_index=True), out / "collisions.csv")
        write_csv(pd.concat([_with_fleet(runs[f].emergency_stops, f) for f in order], ignore_index=True),
                  out / "emergency_stops.csv")
        write_csv(pd.concat([_with_fleet(runs[f].faults, f) for f in order], ignore_index=True), out / "faults.csv")
        write_csv(pd.concat([runs[f].waits for f in order], ignore_index=True), out / "waits.csv")
        if "dual" in runs:
            write_csv(runs["dual"].formations, out / "formations.csv")
        note = (f"fleet sizes: {config.n_single_agvs} single 15 m AGVs against {config.n_small_agvs} small AGVs"
                + (" (equal carrying capacity: N against 2N)" if config.n_small_agvs == 2 * config.n_single_agvs else ""))
        kp = {"note": note, "workload": config.workload.source, "jobs": len(config.workload.jobs),
              "duration_s": config.duration_s, **{f: runs[f].kpis for f in order},
              ENVIRONMENT_KEY: environment()}  # the machine and versions: compare runs without it (docs/reproducibility.md)
        (out / "kpis.json").write_text(kpis_json(kp))
        comparison = None
        if len(order) == 2:
            comparison = comparison_frame(runs["dual"].kpis, runs["single"].kpis)
            write_csv(comparison, out / "comparison.csv")
        if child is None:
            figures = figs.terminal_figures(out / "figures", runs, config, net, comparison)
        else:
            figures = figs.comparison_figures(out / "figures", runs, net, comparison) + child.result()
    about = (f"{note}; {len(config.workload.jobs)} jobs ({config.workload.source}), {config.duration_s:g} s simulated, "
             f"seed {config.seed}.")
    (out / "report.html").write_text(run_report_html(title, about, {f: runs[f].kpis for f in order}, config.cost,
                                                     comparison, figures), encoding="utf-8")
    return comparison


__all__ = ["run_fleet", "run_fleets", "write_outputs", "TerminalFleetRun"]
