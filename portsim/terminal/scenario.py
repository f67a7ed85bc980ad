"""Terminal scenario files (`scenarios/<name>.toml`) -> a validated `TerminalConfig`.

Same strictness as the paper scenarios: an unknown key, a wrong type, a bad value, a network or
handover point that does not exist -> PortsimInputError, one line naming the file and the key.
"""
from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

from portsim.core.controllers import CONTROLLER_NAMES, REGISTRY
from portsim.core.plans import default_reference_yaw_accel
from portsim.config.sections import (RIG_NOISE, check_within_limits, read_duration, read_gains, read_id, read_limits, read_noise, read_seed,
                                     read_supervisor, read_vehicle)
from portsim.cosim.loop import DockingSettings, DrivingSettings, FleetVariant, UnitSpec
from portsim.core.docking import body_centre_behind_front_axle_m
from portsim.core.geometry import BodyGeometry
from portsim.core.vehicle import SINGLE_AGV, SMALL_AGV, VehicleType
from portsim.util import streams
from portsim.util.errors import PortsimInputError
from portsim.util.resources import find, resolve_toml, search_dirs, shipped_dir
from portsim.terminal.config import TerminalConfig
from portsim.terminal.cost import DEFAULT_COST, read_cost
from portsim.terminal.energy import read_energy
from portsim.terminal.dispatch import POLICY_NAMES
from portsim.terminal.workload import DispatchSettings
from portsim.cosim.fleet import FleetSettings
from portsim.network.net import NETWORKS_DIR, load_handover_points, load_net, require_net_file
from portsim.network.zones import lane_zones
from portsim.config.bounds import BODY_MAX_M, DURATION_MAX_S, ID_MAX_CHARS, LENGTH_MAX_M, SUMO_TICK_S
from portsim.config.tables import NON_NEG, POSITIVE, Table, non_neg_upto, positive_upto, read_toml
from portsim.cosim.traffic import YieldSettings

DEFAULT_CONTROLLER = "rac"  # a terminal scenario without [controller] name

SCENARIO_DIR = shipped_dir("scenarios")  # the scenarios that ship with portsim
MAX_CONTROL_SUBSTEPS = 1000  # control steps per SUMO step at most (the shipped scenarios use 10)


def resolve_scenario(name_or_path: str) -> Path:
    """`terminal_a` -> scenarios/terminal_a.toml; a path to a .toml file is taken as it is."""
    return resolve_toml("scenarios", name_or_path, "scenario")


def _check_buffer_room(fl: Table, net_dir: Path, net, points, sizes: dict[str, int], small_length_m: float,
                       single_length_m: float, n_cranes: int) -> None:
    """Each fleet fits where its run will park it (`spots.fleet_parking`): the network's buffer
    bays, or, on a network without [[buffer]] stretches, the depot slots it generates."""
    from portsim.network.net import load_buffers
    from portsim.terminal.spots import DepotFull, fleet_parking

    stretches = load_buffers(net_dir, net)
    for key, fleet, length_m in (("single_agvs", "single", single_length_m), ("small_agvs", "small", small_length_m)):
        n = sizes[key]
        default = "" if key in fl.data else f"; the default, {n // max(n_cranes, 1)} per crane: set [fleets] {key}"
        try:  # where its run will park it (`terminal.run.fleet_bays`), checked now: one line naming the key
            room = len(fleet_parking(stretches, net, points, n, length_m, DRIVING_FLEETS[fleet]))
        except DepotFull as exc:
            hint = (f"; give the network [[buffer]] stretches in {net_dir.name}/handover_points.toml" if exc.slots == 0
                    else default)  # no fleet size fits in no slot
            raise fl.err(key, f"the {fleet} fleet's {n} AGVs do not fit in the depot of {net_dir.name} ({exc.room}"
                              f"{hint})") from None
        if n > room:
            raise fl.err(key, f"the {fleet} fleet's {n} AGVs do not fit in the buffer of {net_dir.name} ({room} bays "
                              f"of {length_m:g} m{default})")


def _whole_steps(period_s: float, step_s: float, tol: float) -> bool:
    """`period_s` is one or more whole `step_s` (within `tol` of a step)."""
    n = period_s / step_s
    return abs(n - round(n)) <= tol and round(n) >= 1


LOOKAHEAD_SAMPLES_MAX = 10_000  # the yielding's samples along one unit's look-ahead, each step
DRIVING_FLEETS = {"small": "dual", "single": "single"}  # [driving.<key>] -> fleet
LIMIT_KIND = {"cruise_speed_mps": "speed", "accel_mps2": "accel", "decel_mps2": "decel",
              "yaw_accel_radps2": "yaw_accel"}  # [driving] key -> the [limits] bound it obeys (`check_within_limits`)


def read_single_agv(top: Table) -> VehicleType:
    """`[single_agv]`: the 15 m AGV's body as its equivalent front-steered bicycle (coordinated
    all-wheel steering, `portsim.core.vehicle`) and its steering bound; defaults `SINGLE_AGV`."""
    d = SINGLE_AGV
    t = top.sub("single_agv", {})
    body = BodyGeometry(t.get("wheelbase_m", float, d.body.wheelbase_m, *positive_upto(BODY_MAX_M)),
                        t.get("front_overhang_m", float, d.body.front_overhang_m, *non_neg_upto(BODY_MAX_M)),
                        t.get("rear_overhang_m", float, d.body.rear_overhang_m, *non_neg_upto(BODY_MAX_M)),
                        t.get("width_m", float, d.body.width_m, *positive_upto(BODY_MAX_M)))
    steer_deg = t.get("steer_max_deg", float, math.degrees(d.steer_max_rad), lambda v: 0 < v < 90, "in (0, 90)")
    twin = t.get("twin_20ft", bool, d.twin_20ft)
    t.done()
    return replace(d, body=body, steer_max_rad=math.radians(steer_deg), twin_20ft=twin)


def read_driving(top: Table, limits, controller: str = "rac") -> dict[str, DrivingSettings]:
    """`[driving]`: the driving envelope of every fleet (cruise speed, acceleration, service
    braking, lateral acceleration, v^2 |dkappa/ds| bound), one set of defaults for all; a
    `[driving.small]` or `[driving.single]` table overrides any key for that fleet alone (an
    asymmetry: say its source and which way it biases the comparison, docs/fairness.md).
    The yaw-acceleration bound defaults, for the rac, to half of `[limits] ang_accel_max_radps2`
    (`plans.default_reference_yaw_accel`: the other half is the controller's); other controllers
    keep the unbounded profile they were measured with. Every value is checked against
    `[limits]`, both keys named."""
    drv = top.sub("driving", {})
    base = {"cruise_speed_mps": 6.0, "accel_mps2": 1.0, "decel_mps2": 0.5, "lateral_accel_mps2": 1.0,
            "yaw_accel_radps2": default_reference_yaw_accel(limits.ang_accel_max_radps2) if controller == "rac" else math.inf}
    shared = {k: drv.get(k, float, v, *POSITIVE) for k, v in base.items()}
    out = {}
    for key, fleet in DRIVING_FLEETS.items():
        t = drv.sub(key, {})
        values = {k: t.get(k, float, shared[k], *POSITIVE) for k in base}
        t.done()
        for k, kind in LIMIT_KIND.items():  # a bound broken by a shared value names [driving], by an override [driving.<fleet>]
            check_within_limits(t if k in t.data else drv, limits, **{kind: {k: values[k]}})
        out[fleet] = DrivingSettings(**values)
    drv.done()
    return out


def _check_network_fit(top: Table, net_dir: Path, net, net_file: Path, points, small: VehicleType,
                       single: VehicleType | None, spacing_m: float) -> None:
    """`portsim net check`'s checks 1-4 (`network.check`) for this scenario's vehicles, before
    anything runs: every handover point reaches every other and a buffer stretch (a run would fail
    mid-way with no route); lanes as wide as the widest AGV and its margins; no corner tighter
    than an AGV can steer; every point straight under a docked carrier. On a network that fails
    them the run would go on with AGVs swinging into other lanes, colliding and docking metres
    off, and report that as results. `single` None: only small AGVs run (a mission scenario)."""
    from portsim.network.check import LATERAL_MARGIN_M, check_network
    from portsim.network.net import HANDOVER_FILE_NAME

    runs = [("the small AGV's", small)] + ([("the 15 m AGV's", single)] if single is not None else [])
    radius = {who: v.body.wheelbase_m / math.tan(v.steer_max_rad) for who, v in runs}
    who = max(radius, key=radius.get)
    rep = check_network(net_dir, net=net, points=points, small_min_radius_m=radius[who], min_radius_of=who,
                        lane_width_needed_m=max(v.body.width_m for _, v in runs) + 2 * LATERAL_MARGIN_M,
                        docked_half_span_m=0.5 * max(spacing_m + small.body.front_overhang_m + small.body.rear_overhang_m,
                                                     single.length_m if single is not None else 0.0))
    if rep.unreachable:
        a, b = rep.unreachable[0]
        raise top.err("network", f"{net_dir / HANDOVER_FILE_NAME}: {a} cannot reach {b} along the network's lanes "
                                 f"({len(rep.unreachable)} unreachable pairs; `portsim net check {net_dir}` lists them)")
    error = rep.fit_error()
    if error is not None:
        where = net_dir / HANDOVER_FILE_NAME if rep.bent and not (rep.narrow_lanes or rep.too_tight) else net_file
        raise top.err("network", f"{where}: {error.removeprefix(rep.network + ': ')} (`portsim net check {net_dir}`)")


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


def read_faults(path: Path, raw: dict, top: Table, fleet_ids: dict[str, list[str]], seed: int, duration_s: float,
                max_decel_mps2: float, duration_key: str = "[simulation] duration_s"):
    """`[[faults]]` (agv: an id or "random", drawn with the run's seed; fleet: dual / single /
    both; start_s; duration_s) and `[fault_handling]` (decel_mps2, reassign_after_s) ->
    ((fleet, FaultSpec), ...), FaultSettings. `fleet_ids`: every AGV id per fleet."""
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
        start = t.get("start_s", float, check=lambda v: 0 <= v < duration_s, what=f"in [0, {duration_key} {duration_s:g}) (a start outside the run)")
        dur = t.get("duration_s", float, ..., *positive_upto(DURATION_MAX_S))  # required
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
            who = agv if agv != "random" else ids[int(streams.rng(seed, streams.FAULTS, k, j).integers(len(ids)))]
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
        if net_dir.exists():
            raise top.err("network", f"{net_dir} is a file, not a network folder")
        if "/" in network:
            raise top.err("network", f"network folder {net_dir} not found")
        beside = path.parent / network
        hint = f"; the folder beside the scenario is network = \"./{network}\"" if beside.is_dir() else ""
        raise top.err("network", f"network folder {network!r} not found in "
                                 f"{' or '.join(str(d) for d in search_dirs('networks'))}{hint}")
    try:
        net_file = require_net_file(net_dir)
        net = load_net(net_file)
    except PortsimInputError as exc:
        raise top.err("network", str(exc)) from None
    points = {p.point_id: p for p in load_handover_points(net_dir, net)}
    lane_zones(net, str(net_file))  # a zone name the KPIs cannot carry: one line now, not after the run

    sim = top.sub("simulation")
    dur = read_duration(sim)
    sumo_step = sim.get("sumo_step_s", float, 0.1, *POSITIVE)
    if not sumo_step >= SUMO_TICK_S or not _whole_steps(sumo_step, SUMO_TICK_S, 1e-6):
        raise sim.err("sumo_step_s", f"{sumo_step:g}: SUMO steps in whole milliseconds: give a multiple of {SUMO_TICK_S:g} s")
    control_step = sim.get("control_step_s", float, 0.01, *POSITIVE)
    substeps = sumo_step / control_step
    if not substeps <= MAX_CONTROL_SUBSTEPS:
        raise sim.err("control_step_s", f"at most {MAX_CONTROL_SUBSTEPS} control steps per sumo_step_s ({sumo_step})")
    if not _whole_steps(sumo_step, control_step, 1e-9):
        raise sim.err("control_step_s", f"must divide sumo_step_s ({sumo_step}) into whole steps")
    if sumo_step > dur:
        raise sim.err("sumo_step_s", f"longer than duration_s ({dur})")
    sd = read_seed(sim)
    lane_interval = sim.get("lane_output_interval_s", float, 10.0, lambda v: sumo_step <= v <= DURATION_MAX_S,
                            f"in [sumo_step_s ({sumo_step:g}), {DURATION_MAX_S:g}] s")
    # unset: the fewest whole steps that make at least 1 s (SUMO writes FCD at its steps)
    fcd_period = sim.get("fcd_period_s", float, sumo_step * max(1, math.ceil(1.0 / sumo_step - 1e-9)),
                         lambda v: 0 < v <= DURATION_MAX_S, f"in (0, {DURATION_MAX_S:g}] s")
    if not _whole_steps(fcd_period, sumo_step, 1e-6):
        raise sim.err("fcd_period_s", f"{fcd_period:g}: SUMO writes FCD at its steps: give a multiple of sumo_step_s "
                                      f"({sumo_step:g})")
    sim.done()

    geom = read_vehicle(top)
    limits, _ = read_limits(top, geom.wheelbase_m)

    # unset: the rac, the controller that docks under the printed limits with its defaults
    # (docs/paper.md, "Defaults that dock"); the paper's smc and pid stay a scenario's choice
    ctrl = top.sub("controller", {})
    name = ctrl.get("name", str, DEFAULT_CONTROLLER, check=lambda v: v in CONTROLLER_NAMES,
                    what=f"one of {', '.join(CONTROLLER_NAMES)}")
    gains = tuple(read_gains(ctrl.sub("gains", {}), name).items())
    ctrl.done()

    form = top.sub("formation", {})
    spacing = form.get("spacing_m", float, 12.2, *positive_upto(BODY_MAX_M))
    if spacing <= geom.length_m:
        raise form.err("spacing_m", f"{spacing:g} does not exceed the AGV's length from [vehicle] ({geom.length_m:g} m = "
                                    "wheelbase_m + front_overhang_m + rear_overhang_m): the pair's bodies would overlap")
    # unset: the controller's own (`Law.formation_mode`: the rac on the leader's path)
    formation_mode = form.get("mode", str, REGISTRY[name].formation_mode, lambda v: v in ("rigid", "path"),
                              "'rigid' or 'path'")
    form.done()

    supervisor = read_supervisor(top, limits.speed_max_mps, limits)
    noise = read_noise(top, RIG_NOISE, control_step)  # on by default: the paper's rig-scale figures

    small_vehicle = replace(SMALL_AGV, body=geom, steer_max_rad=limits.steer_max_rad)
    single_vehicle = read_single_agv(top)
    _check_network_fit(top, net_dir, net, net_file, list(points.values()), small_vehicle,
                       single_vehicle if "workload" in raw else None, spacing)  # missions: small AGVs only
    driving = read_driving(top, limits, name)

    yl = top.sub("yielding", {})
    yielding = YieldSettings(**{k: yl.get(k, float, getattr(YieldSettings(), k),
                                          *(POSITIVE if k == "brake_mps2" else positive_upto(LENGTH_MAX_M)))
                                for k in YieldSettings.__dataclass_fields__})
    check_within_limits(yl, limits, decel={"brake_mps2": yielding.brake_mps2})
    if yielding.sample_step_m > yielding.lookahead_m:
        raise yl.err("sample_step_m", f"{yielding.sample_step_m:g} exceeds lookahead_m ({yielding.lookahead_m:g})")
    if yielding.lookahead_m / yielding.sample_step_m > LOOKAHEAD_SAMPLES_MAX:
        raise yl.err("sample_step_m", f"{yielding.sample_step_m:g} cuts lookahead_m ({yielding.lookahead_m:g}) into more "
                                      f"than {LOOKAHEAD_SAMPLES_MAX} samples")
    yl.done()

    dk = top.sub("docking", {})
    seconds, at_most = positive_upto(DURATION_MAX_S), non_neg_upto(DURATION_MAX_S)
    docking = DockingSettings(dk.get("pos_tol_m", float, 0.02, *POSITIVE), dk.get("heading_tol_rad", float, 0.035, *POSITIVE),
                              dk.get("settle_speed_mps", float, 0.005, *POSITIVE), dk.get("settle_timeout_s", float, 20.0, *seconds),
                              {"crane": dk.get("crane_dwell_s", float, 15.0, *at_most), "block": dk.get("block_dwell_s", float, 10.0, *at_most)})
    check_within_limits(dk, limits, speed={"settle_speed_mps": docking.settle_speed_mps})
    dk.done()

    workload = None
    n_single = n_small = 0
    cost = DEFAULT_COST
    if "workload" in raw:
        from portsim.terminal.workload import WORKLOAD_TOP_KEYS, parse_workload
        workload = parse_workload(path, raw, points, seed=seed, default_seed=sd)
        top.seen.update(WORKLOAD_TOP_KEYS)
        from portsim.terminal.workload import read_yard_crane
        workload = replace(workload, dispatch=read_dispatch(top), energy=read_energy(top), yard_crane=read_yard_crane(top))
        cost = read_cost(top)
        fl = top.sub("fleets", {})
        n_cranes = len(workload.cranes)  # terminal.md: 4.6-6 AGVs per crane; 2 small AGVs carry what one 15 m does
        n_single = fl.get("single_agvs", int, 5 * n_cranes, lambda v: v >= 1, ">= 1 (a fleet of zero cannot work)")
        n_small = fl.get("small_agvs", int, 10 * n_cranes, lambda v: v >= 2, ">= 2 (40 ft jobs need a pair)")
        fl.done()
        _check_buffer_room(fl, net_dir, net, points, {"single_agvs": n_single, "small_agvs": n_small}, geom.length_m,
                           single_vehicle.length_m, n_cranes)
    top.seen.add("units")
    rows = raw.get("units", [])
    if workload is None and (not isinstance(rows, list) or not rows):
        raise top.err("units", "expected one or more [[units]] tables (or a [workload])")
    units = []
    seen = set()
    starts: dict[str, tuple[str, float, float]] = {}  # unit id -> (start edge, rear, front [m])
    for i, row in enumerate(rows):
        t = Table(path, row, f"units.{i}")
        uid = t.get("id", str, check=lambda v: bool(re.fullmatch(r"[A-Za-z0-9_-]+", v)) and len(v) <= ID_MAX_CHARS,
                    what=f"letters, digits, _ - (a SUMO vehicle id; '.L' and '.F' are added), at most {ID_MAX_CHARS}")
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
        # the unit's extent along its start edge [m]: its front bumper to its rear bumper, or a
        # pair's follower's (whose rear axle is spacing_m behind the leader's front axle)
        extent = (pos - (spacing if kind == "pair" else geom.wheelbase_m) - geom.rear_overhang_m, pos + geom.front_overhang_m)
        for other, (other_edge, lo, hi) in starts.items():
            if other_edge == edge and extent[0] < hi and lo < extent[1]:
                raise t.err("start_pos_m", f"unit {uid!r} would start on top of unit {other!r} on {edge!r} "
                                           f"({extent[0]:.1f}..{extent[1]:.1f} m against {lo:.1f}..{hi:.1f} m)")
        starts[uid] = (edge, *extent)
        missions = t.get("missions", list, check=lambda v: bool(v) and all(isinstance(m, str) for m in v),
                         what="a non-empty list of handover point ids")
        for m in missions:
            if m not in points:
                raise t.err("missions", f"handover point {m!r} is not in {net_dir / 'handover_points.toml'}")
        t.done()
        units.append(UnitSpec(uid, kind == "pair", edge, pos, tuple(missions)))
    run_seed = sd if seed is None else int(seed)
    run_duration = dur if duration_s is None else float(duration_s)
    if duration_s is not None and not run_duration >= sumo_step:
        raise PortsimInputError(f"--duration {run_duration:g}: shorter than one SUMO step ({path}: [simulation] "
                                f"sumo_step_s = {sumo_step:g}); the run would simulate nothing")
    if workload is not None:
        from portsim.terminal.spots import carrier_ids
        fleet_ids = {"dual": carrier_ids("dual", n_small), "single": carrier_ids("single", n_single)}
    else:
        fleet_ids = {"dual": [a for u in units for a in ((f"{u.unit_id}.L", f"{u.unit_id}.F") if u.paired else (u.unit_id,))],
                     "single": []}
    # starts are checked against the run's duration (--duration when given): a start outside the run exits 2
    faults, fault_settings = read_faults(path, raw, top, fleet_ids, run_seed, run_duration, -limits.accel_min_mps2,
                                         "[simulation] duration_s =" if duration_s is None else "--duration")
    top.done()

    def fleet_settings(vehicle: VehicleType) -> FleetSettings:
        """The same controller, limits, supervisor, noise and delay for every fleet; the wheelbase
        and steering bound are the vehicle's own."""
        g = vehicle.body
        return FleetSettings(controller=name, gains=gains,
                             limits=replace(limits, wheelbase_m=g.wheelbase_m, steer_max_rad=vehicle.steer_max_rad),
                             supervisor=supervisor, spacing_m=spacing, dt_s=control_step,
                             body_reach_m=2.0 * g.wheelbase_m + g.front_overhang_m + g.rear_overhang_m,
                             formation_mode=formation_mode, noise=noise, noise_seed=run_seed,
                             load_lever_m=body_centre_behind_front_axle_m(g))

    variants = (FleetVariant(single_vehicle, fleet_settings(single_vehicle), driving["single"]),)
    config = TerminalConfig(net_file=net_file, points=points, units=tuple(units),
                         duration_s=run_duration,
                         sumo_step_s=sumo_step, control_substeps=int(round(substeps)), seed=run_seed,
                         lane_interval_s=lane_interval, fcd_period_s=fcd_period, vehicle=small_vehicle,
                         fleet=fleet_settings(small_vehicle), driving=driving["dual"], yielding=yielding,
                         docking=docking, workload=workload, n_small_agvs=n_small, n_single_agvs=n_single,
                         faults=faults, fault_settings=fault_settings, variants=variants, cost=cost)
    return config, net, scenario_id
