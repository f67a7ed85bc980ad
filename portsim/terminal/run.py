"""Terminal operations run: the small-AGV fleet and the 15 m baseline on the same job list, each in
its own SUMO simulation of the same terminal; KPIs, the comparison table and figures.

One path for data: scenario -> `CosimConfig` (+ workload) -> two simulations -> frames ->
`compute_kpis` -> comparison.csv / kpis.json / CSV logs -> figures (plotting reads the frames).
"""
from __future__ import annotations

from pathlib import Path

import pandas as pd

from portsim.core.approach import ApproachSettings
from portsim.terminal.baseline import BaselineConfig, baseline_carrier_ids, depot_slots, run_baseline
from portsim.cosim.loop import Cosimulation, CosimConfig, DrivingSettings
from portsim.cosim.recorder import FleetResult
from portsim.terminal.dual_fleet import OpsDirector, slot_front_axle
from portsim.terminal.kpis import comparison_frame, compute_kpis
from portsim.util.output import write_csv
from portsim.network.net import load_buffers
from portsim.sumo.bridge import SINGLE_AGV, SMALL_AGV, SumoBridge
from portsim.terminal.spots import buffer_bays
from portsim.terminal.ops import TerminalOps, TravelTime, make_policy

FLEETS = ("dual", "single")


def small_agv_ids(n: int) -> list[str]:
    width = max(2, len(str(n)))
    return [f"A{i + 1:0{width}d}" for i in range(n)]


def _cranes_blocks(config: CosimConfig):
    wl = config.workload
    return list(wl.cranes), list(wl.blocks)


def fleet_bays(config: CosimConfig, net, n: int, vehicle_length_m: float) -> list[tuple[str, float]]:
    """The buffer bays (edge, front-bumper position) of the scenario's network for vehicles of
    this length; a network without `[[buffer]]` stretches gets n generated depot slots instead."""
    stretches = load_buffers(config.net_file.parent, net)
    if stretches:
        return buffer_bays(stretches, vehicle_length_m)
    return depot_slots(net, config.points, n, vehicle_length_m, fleet="single" if vehicle_length_m == SINGLE_AGV.length_m else "small")


def small_agv_travel(driving: DrivingSettings) -> TravelTime:
    """The small AGVs' travel times: their reference profile's cruise speed, acceleration and braking."""
    return TravelTime(min(driving.cruise_speed_mps, SMALL_AGV.max_speed_mps), driving.accel_mps2, driving.decel_mps2)


def single_agv_travel() -> TravelTime:
    """The 15 m AGVs' travel times: SUMO drives them by their vehicle type."""
    return TravelTime(SINGLE_AGV.max_speed_mps, SINGLE_AGV.accel_mps2, SINGLE_AGV.decel_mps2)


def run_dual(config: CosimConfig, net, sumo_dir: Path, gui: bool = False, progress=None) -> FleetResult:
    cranes, blocks = _cranes_blocks(config)
    ids = small_agv_ids(config.n_small_agvs)
    dp = config.workload.dispatch
    travel = small_agv_travel(config.driving)
    ops = TerminalOps(config.workload.jobs, cranes, blocks, "dual", ids, policy=make_policy(dp.policy, travel),
                      horizon_s=dp.horizon_s, travel=travel, slack_s=dp.slack_s, keep_slack_s=dp.keep_slack_s)
    slots = slot_front_axle(fleet_bays(config, net, len(ids), SMALL_AGV.length_m), config.geometry.front_overhang_m)
    director = OpsDirector(ops, slots, points=config.points, energy=config.workload.energy.small,
                           container_mass_kg=config.workload.energy.container_mass_kg,
                           keep_pairs=config.workload.dispatch.keep_pairs,
                           reassign_after_s=config.fault_settings.reassign_after_s)
    with SumoBridge(config.net_file, step_length_s=config.sumo_step_s, out_dir=sumo_dir, seed=config.seed, gui=gui,
                    extra_options={"device.fcd.period": config.fcd_period_s}) as bridge:
        r = Cosimulation(config, net, bridge, director=director).run(progress=progress)
    r.ops, r.formations = ops, director.formations_frame()
    return r


def baseline_docking(config: CosimConfig) -> dict:
    """The baseline's final approach settings from the scenario: the small AGVs' controller, limits,
    noise, control period, braking and settle rule, and the run's seed (`BaselineConfig`)."""
    f, dk = config.fleet, config.docking
    return dict(controller=f.controller, gains=f.gains, limits=f.limits, noise=f.noise, seed=config.seed,
                approach=ApproachSettings(decel_mps2=config.driving.decel_mps2, settle_speed_mps=dk.settle_speed_mps,
                                          settle_timeout_s=dk.settle_timeout_s, dt_s=f.dt_s))


def run_single(config: CosimConfig, net, sumo_dir: Path, gui: bool = False, progress=None) -> FleetResult:
    cranes, blocks = _cranes_blocks(config)
    ids = baseline_carrier_ids(config.n_single_agvs)
    dp = config.workload.dispatch
    travel = single_agv_travel()
    ops = TerminalOps(config.workload.jobs, cranes, blocks, "single", ids, policy=make_policy(dp.policy, travel),
                      horizon_s=dp.horizon_s, travel=travel, slack_s=dp.slack_s, keep_slack_s=dp.keep_slack_s)
    energy = config.workload.energy
    bc = BaselineConfig(config.net_file, config.points, config.n_single_agvs, duration_s=config.duration_s,
                        sumo_step_s=config.sumo_step_s, lane_interval_s=config.lane_interval_s,
                        pos_tol_m=config.docking.pos_tol_m, heading_tol_rad=config.docking.heading_tol_rad,
                        bays=tuple(fleet_bays(config, net, config.n_single_agvs, SINGLE_AGV.length_m)),
                        energy=energy.single, container_mass_kg=dict(energy.container_mass_kg),
                        faults=config.faults_of("single"), fault_settings=config.fault_settings,
                        **baseline_docking(config))
    with SumoBridge(config.net_file, step_length_s=config.sumo_step_s, out_dir=sumo_dir, seed=config.seed, gui=gui,
                    extra_options={"device.fcd.period": config.fcd_period_s}) as bridge:
        r = run_baseline(bc, net, ops, bridge, progress=progress)
    r.ops = ops
    return r


def fleet_kpis(run: FleetResult, config: CosimConfig, lane_lengths: dict[str, float]) -> dict:
    ops, t_end = run.ops, run.sim_time_s
    return compute_kpis(run.fleet, ops.jobs_frame(), ops.crane_frame(t_end), ops.carrier_frame(t_end), ops.tasks_frame(),
                        ops.queue_frame(), run.lanes, lane_lengths, run.dockings, run.collisions, t_end,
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


def write_outputs(out: Path, runs: dict[str, FleetResult], config: CosimConfig, net) -> pd.DataFrame | None:
    """CSV logs, kpis.json, comparison.csv (both fleets) and figures into `out`."""
    from portsim.terminal.kpis import kpis_json
    from portsim.util.environment import ENVIRONMENT_KEY, environment

    lane_lengths = {lane.getID(): lane.getLength() for e in net.getEdges(withInternal=False) for lane in e.getLanes()}
    for run in runs.values():
        run.kpis = fleet_kpis(run, config, lane_lengths)
    order = [f for f in FLEETS if f in runs]
    write_csv(pd.concat([_with_fleet(runs[f].ops.jobs_frame(), f) for f in order], ignore_index=True), out / "jobs.csv")
    write_csv(pd.concat([_with_fleet(runs[f].dockings, f) for f in order], ignore_index=True), out / "dockings.csv")
    write_csv(pd.concat([_with_fleet(runs[f].lanes, f) for f in order], ignore_index=True), out / "lanes.csv")
    write_csv(pd.concat([_with_fleet(runs[f].collisions, f) for f in order], ignore_index=True), out / "collisions.csv")
    write_csv(pd.concat([_with_fleet(runs[f].emergency_stops, f) for f in order], ignore_index=True),
              out / "emergency_stops.csv")
    write_csv(pd.concat([_with_fleet(runs[f].faults, f) for f in order], ignore_index=True), out / "faults.csv")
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
    from portsim.terminal.figures import terminal_figures

    (out / "figures").mkdir(exist_ok=True)
    terminal_figures(out / "figures", runs, config, lane_lengths, comparison)
    return comparison


__all__ = ["run_dual", "run_single", "write_outputs", "FleetResult"]
