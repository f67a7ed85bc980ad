"""Terminal scenario files (`scenarios/<name>.toml`) -> a validated `CosimConfig`.

Same strictness as the paper scenarios: an unknown key, a wrong type, a bad value, a network or
handover point that does not exist -> PortsimInputError, one line naming the file and the key.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path


from portsim.core.controllers import CONTROLLER_NAMES, REGISTRY
from portsim.core.plans import default_reference_yaw_accel
from portsim.config.sections import (RIG_NOISE, read_duration, read_gains, read_id, read_limits, read_noise, read_seed,
                                     read_supervisor, read_vehicle)
from portsim.cosim.loop import CosimConfig, DockingSettings, DrivingSettings, UnitSpec
from portsim.util.resources import find, resolve_toml, shipped_dir
from portsim.terminal.energy import read_energy
from portsim.terminal.ops import POLICY_NAMES
from portsim.terminal.workload import DispatchSettings
from portsim.cosim.fleet import FleetSettings
from portsim.network.net import NETWORKS_DIR, load_handover_points, load_net, net_file_of
from portsim.config.tables import NON_NEG, POSITIVE, Table, read_toml
from portsim.cosim.traffic import YieldSettings

SCENARIO_DIR = shipped_dir("scenarios")  # the scenarios that ship with portsim
MAX_CONTROL_SUBSTEPS = 1000  # control steps per SUMO step at most (the shipped scenarios use 10)


def resolve_scenario(name_or_path: str) -> Path:
    """`terminal_a` -> scenarios/terminal_a.toml; a path to a .toml file is taken as it is."""
    return resolve_toml("scenarios", name_or_path, "scenario")


def _check_buffer_room(fl: Table, net_dir: Path, net, points, sizes: dict[str, int], small_length_m: float) -> None:
    """Each fleet fits in the network's buffer bays. A network without [[buffer]] stretches gets
    generated depot slots when its fleet starts (`baseline.depot_slots`), checked there."""
    from portsim.network.net import load_buffers
    from portsim.sumo.bridge import SINGLE_AGV
    from portsim.terminal.spots import buffer_bays

    stretches = load_buffers(net_dir, net)
    for key, fleet, length_m in (("single_agvs", "single", SINGLE_AGV.length_m), ("small_agvs", "small", small_length_m)):
        n = sizes[key]
        if stretches:
            room = len(buffer_bays(stretches, length_m))
            if n > room:
                raise fl.err(key, f"the {fleet} fleet's {n} AGVs do not fit in the buffer of {net_dir.name} ({room} bays "
                                  f"of {length_m:g} m)")


def read_dispatch(top: Table) -> DispatchSettings:
    """`[dispatch]` of a terminal scenario: policy "nearest" (default) | "assignment",
    horizon_s, slack_s and keep_slack_s (> 0, inf allowed: no limit), keep_pairs (true)."""
    dp = top.sub("dispatch", {})
    policy = dp.get("policy", str, DispatchSettings.policy, lambda v: v in POLICY_NAMES,
                    " | ".join(f"{n!r}" for n in POLICY_NAMES))
    limits = {}
    for key, what in (("horizon_s", "no horizon"), ("slack_s", "no slack rule"), ("keep_slack_s", "no slack rule")):
        dp.seen.add(key)
        value = dp.data.get(key, getattr(DispatchSettings, key))
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise dp.err(key, f"must be a number > 0 (inf: {what}), got {value!r}")
        limits[key] = float(value)
    keep = dp.get("keep_pairs", bool, DispatchSettings.keep_pairs)
    dp.done()
    return DispatchSettings(policy, limits["horizon_s"], limits["slack_s"], keep, limits["keep_slack_s"])
FAULT_FLEETS = ("dual", "single", "both")
FAULT_SEED_SALT = 11  # the fault draws' own stream of the run's seed (the job list has another)


def read_faults(path: Path, raw: dict, top: Table, fleet_ids: dict[str, list[str]], seed: int, duration_s: float,
                max_decel_mps2: float):
    """`[[faults]]` (agv: an id or "random", drawn with the run's seed; fleet: dual / single /
    both; start_s; duration_s) and `[fault_handling]` (decel_mps2, reassign_after_s) ->
    ((fleet, FaultSpec), ...), FaultSettings. `fleet_ids`: every AGV id per fleet."""
    import numpy as np

    from portsim.cosim.faults import FaultSettings, FaultSpec

    defaults = FaultSettings()
    fh = top.sub("fault_handling", {})
    settings = FaultSettings(fh.get("decel_mps2", float, defaults.decel_mps2, lambda v: 0 < v <= max_decel_mps2,
                                    f"in (0, {max_decel_mps2:g}] (-[limits] accel_min_mps2)"),
                             fh.get("reassign_after_s", float, defaults.reassign_after_s, *POSITIVE))
    fh.done()
    top.seen.add("faults")
    rows = raw.get("faults", [])
    if not isinstance(rows, list):
        raise top.err("faults", "expected [[faults]] tables")
    out = []
    for k, row in enumerate(rows):
        t = Table(path, row, f"faults.{k}")
        agv = t.get("agv", str, check=bool, what="an AGV id or \"random\"")
        fleet = t.get("fleet", str, "both" if agv == "random" else "", lambda v: v in FAULT_FLEETS or (v == "" and agv != "random"),
                      " or ".join(map(repr, FAULT_FLEETS)))
        start = t.get("start_s", float, check=lambda v: 0 <= v < duration_s, what=f"in [0, [simulation] duration_s = {duration_s:g})")
        dur = t.get("duration_s", float, check=POSITIVE[0], what="> 0")
        t.done()
        if agv == "random":
            fleets = [f for f in ("dual", "single") if fleet in (f, "both")]
        else:
            fleets = [f for f, ids in fleet_ids.items() if agv in ids and fleet in ("", f)]
            if not fleets:
                known = "; ".join(f"{f}: {ids[0]} .. {ids[-1]}" for f, ids in fleet_ids.items() if ids)
                raise t.err("agv", f"no AGV {agv!r}" + (f" in the {fleet} fleet" if fleet in ("dual", "single") else "")
                            + f" (AGVs: {known})")
        for j, f in enumerate(fleets):
            ids = fleet_ids.get(f, [])
            if not ids:
                raise t.err("fleet", f"the {f} fleet has no AGVs here")
            who = agv if agv != "random" else ids[int(np.random.default_rng([seed, FAULT_SEED_SALT, k, j]).integers(len(ids)))]
            out.append((f, FaultSpec(who, start, dur)))
    return tuple(out), settings


def load_terminal_scenario(path: Path, duration_s: float | None = None, seed: int | None = None):
    """Returns (config, net, scenario_id)."""
    path = Path(path)
    raw = read_toml(path)
    top = Table(path, raw, "")
    scenario_id = read_id(top)
    top.get("description", str, "")
    network = top.get("network", str)
    # a bare name is looked up like `portsim net` does (working directory, then the shipped
    # networks); anything with a slash is relative to the scenario file
    if "/" in network:
        net_dir = (path.parent / network).resolve()
    else:
        net_dir = find("networks", network) or NETWORKS_DIR / network
    if not net_dir.is_dir():
        raise top.err("network", f"network folder {net_dir} not found")
    net_file = net_file_of(net_dir)
    if not net_file.is_file():
        raise top.err("network", f"{net_file} not found")
    net = load_net(net_file)
    points = {p.point_id: p for p in load_handover_points(net_dir, net)}

    sim = top.sub("simulation")
    dur = read_duration(sim)
    sumo_step = sim.get("sumo_step_s", float, 0.1, *POSITIVE)
    control_step = sim.get("control_step_s", float, 0.01, *POSITIVE)
    substeps = sumo_step / control_step
    if not substeps <= MAX_CONTROL_SUBSTEPS:
        raise sim.err("control_step_s", f"at most {MAX_CONTROL_SUBSTEPS} control steps per sumo_step_s ({sumo_step})")
    if abs(substeps - round(substeps)) > 1e-9 or round(substeps) < 1:
        raise sim.err("control_step_s", f"must divide sumo_step_s ({sumo_step}) into whole steps")
    if sumo_step > dur:
        raise sim.err("sumo_step_s", f"longer than duration_s ({dur})")
    sd = read_seed(sim)
    lane_interval = sim.get("lane_output_interval_s", float, 10.0, *POSITIVE)
    fcd_period = sim.get("fcd_period_s", float, 1.0, *POSITIVE)
    sim.done()

    geom = read_vehicle(top)
    limits, _ = read_limits(top, geom.wheelbase_m)

    ctrl = top.sub("controller")
    name = ctrl.get("name", str, check=lambda v: v in CONTROLLER_NAMES, what=f"one of {', '.join(CONTROLLER_NAMES)}")
    gains = tuple(read_gains(ctrl.sub("gains", {}), name).items())
    ctrl.done()

    form = top.sub("formation", {})
    spacing = form.get("spacing_m", float, 12.2, *POSITIVE)
    # unset: the controller's own (`Law.formation_mode`: the rac on the leader's path)
    formation_mode = form.get("mode", str, REGISTRY[name].formation_mode, lambda v: v in ("rigid", "path"),
                              "'rigid' or 'path'")
    form.done()

    supervisor = read_supervisor(top, limits.speed_max_mps)
    noise = read_noise(top, RIG_NOISE, control_step)  # on by default: the paper's rig-scale figures

    drv = top.sub("driving", {})
    driving = DrivingSettings(drv.get("cruise_speed_mps", float, 6.0, *POSITIVE), drv.get("accel_mps2", float, 1.0, *POSITIVE),
                              drv.get("decel_mps2", float, 0.5, *POSITIVE), drv.get("lateral_accel_mps2", float, 1.0, *POSITIVE),
                              # unset, for the rac: half the angular-acceleration limit (`plans.default_reference_yaw_accel`)
                              drv.get("yaw_accel_radps2", float, default_reference_yaw_accel(limits.ang_accel_max_radps2)
                                      if name == "rac" else math.inf, *POSITIVE))
    drv.done()
    if driving.accel_mps2 > limits.accel_max_mps2:
        raise drv.err("accel_mps2", f"exceeds [limits] accel_max_mps2 ({limits.accel_max_mps2})")

    yl = top.sub("yielding", {})
    yielding = YieldSettings(**{k: yl.get(k, float, getattr(YieldSettings(), k), *POSITIVE) for k in YieldSettings.__dataclass_fields__})
    yl.done()

    dk = top.sub("docking", {})
    docking = DockingSettings(dk.get("pos_tol_m", float, 0.02, *POSITIVE), dk.get("heading_tol_rad", float, 0.035, *POSITIVE),
                              dk.get("settle_speed_mps", float, 0.005, *POSITIVE), dk.get("settle_timeout_s", float, 20.0, *POSITIVE),
                              {"crane": dk.get("crane_dwell_s", float, 15.0, *NON_NEG), "block": dk.get("block_dwell_s", float, 10.0, *NON_NEG)})
    dk.done()

    workload = None
    n_single = n_small = 0
    if "workload" in raw:
        from portsim.terminal.workload import WORKLOAD_TOP_KEYS, parse_workload
        workload = parse_workload(path, raw, points, seed=seed, default_seed=sd)
        top.seen.update(WORKLOAD_TOP_KEYS)
        workload = replace(workload, dispatch=read_dispatch(top), energy=read_energy(top))
        fl = top.sub("fleets", {})
        n_cranes = len(workload.cranes)  # terminal.md: 4.6-6 AGVs per crane; 2 small AGVs carry what one 15 m does
        n_single = fl.get("single_agvs", int, 5 * n_cranes, lambda v: v >= 1, ">= 1 (a fleet of zero cannot work)")
        n_small = fl.get("small_agvs", int, 10 * n_cranes, lambda v: v >= 2, ">= 2 (40 ft jobs need a pair)")
        fl.done()
        _check_buffer_room(fl, net_dir, net, points, {"single_agvs": n_single, "small_agvs": n_small}, geom.length_m)
    top.seen.add("units")
    rows = raw.get("units", [])
    if workload is None and (not isinstance(rows, list) or not rows):
        raise top.err("units", "expected one or more [[units]] tables (or a [workload])")
    units = []
    seen = set()
    for i, row in enumerate(rows):
        t = Table(path, row, f"units.{i}")
        uid = t.get("id", str, check=lambda v: bool(v) and "." not in v, what="a non-empty id without '.'")
        if uid in seen:
            raise t.err("id", f"duplicate unit id {uid!r}")
        seen.add(uid)
        kind = t.get("kind", str, check=lambda v: v in ("pair", "lone"), what="'pair' or 'lone'")
        edge = t.get("start_edge", str)
        if not net.hasEdge(edge):
            raise t.err("start_edge", f"edge {edge!r} is not in {net_file}")
        pos = t.get("start_pos_m", float, check=NON_NEG[0], what=">= 0")
        lane_len = net.getEdge(edge).getLength()
        if pos > lane_len:
            raise t.err("start_pos_m", f"beyond the end of {edge!r} ({lane_len:.1f} m)")
        if kind == "pair" and pos < spacing:
            raise t.err("start_pos_m", f"a pair needs start_pos_m >= spacing_m ({spacing}) so the follower starts on {edge!r}")
        if kind == "pair":
            from portsim.network.net import lane_pose_at
            lane = net.getEdge(edge).getLane(0)
            turn = abs(lane_pose_at(lane, pos)[2] - lane_pose_at(lane, pos - spacing)[2])
            if min(turn, 2 * math.pi - turn) > 0.02:
                raise t.err("start_pos_m", f"the pair would start on a bend of {edge!r} ({turn:.2f} rad between its AGVs); "
                                           "start it on a straight stretch")
        missions = t.get("missions", list)
        for m in missions:
            if m not in points:
                raise t.err("missions", f"handover point {m!r} is not in {net_dir / 'handover_points.toml'}")
        t.done()
        units.append(UnitSpec(uid, kind == "pair", edge, pos, tuple(missions)))
    run_seed = sd if seed is None else int(seed)
    run_duration = dur if duration_s is None else float(duration_s)
    if workload is not None:
        from portsim.terminal.baseline import baseline_carrier_ids
        from portsim.terminal.run import small_agv_ids
        fleet_ids = {"dual": small_agv_ids(n_small), "single": baseline_carrier_ids(n_single)}
    else:
        fleet_ids = {"dual": [a for u in units for a in ((f"{u.unit_id}.L", f"{u.unit_id}.F") if u.paired else (u.unit_id,))],
                     "single": []}
    # starts are checked against the scenario's own duration: a shorter --duration runs the faults that fall in it
    faults, fault_settings = read_faults(path, raw, top, fleet_ids, run_seed, dur, -limits.accel_min_mps2)
    top.done()

    fleet = FleetSettings(controller=name, gains=gains, limits=limits, supervisor=supervisor, spacing_m=spacing, dt_s=control_step,
                          body_reach_m=2.0 * geom.wheelbase_m + geom.front_overhang_m + geom.rear_overhang_m,
                          formation_mode=formation_mode, noise=noise, noise_seed=sd if seed is None else int(seed))
    config = CosimConfig(net_file=net_file, points=points, units=tuple(units),
                         duration_s=run_duration,
                         sumo_step_s=sumo_step, control_substeps=int(round(substeps)), seed=run_seed,
                         lane_interval_s=lane_interval, fcd_period_s=fcd_period, geometry=geom, fleet=fleet, driving=driving, yielding=yielding,
                         docking=docking, workload=workload, n_small_agvs=n_small, n_single_agvs=n_single,
                         faults=faults, fault_settings=fault_settings)
    return config, net, scenario_id
