"""Fleet KPIs from the run logs (pure pandas) and the dual-vs-single comparison table.

Inputs are the frames of `portsim.terminal.ops.TerminalOps` (jobs, cranes, carriers, tasks,
queues) and the loop's logs (lanes: time_s, lane_id, occupancy; dockings in
`cosim.recorder.DOCKING_COLUMNS`; collisions). Definitions:

* **moves_per_hour / teu_per_hour** (terminal gross): crane moves (TEU) completed / hours of the
  crane-working period, from the earliest crane start to the latest crane work end (a crane's
  work ends with the cycle of its last move, or at the end of the run while moves remain).
  Per crane the same over its own working period.
* **qc_wait_s**: total crane time ready for a move with no carrier docked; qc_wait_per_move_s
  = that / moves.
* **agv_cycle_time_s**: mean task duration (assigned -> task done) over completed tasks.
* **agv_utilization**: share of carrier time not idle (carrier_frame); split into loaded,
  empty, waiting, docking and handover shares (with idle they sum to 1).
* **occupied length share** (lane occupancy): per sample time and zone, sum(min(occupancy, 1)
  x lane length) / sum(lane length) over the zone's lanes: occupied lane metres per lane metre,
  length-weighted over the zone, so at most 1. SUMO's occupancy of a lane counts the whole length
  of a vehicle whose front is on it (a 15 m AGV on a 0.5 m connector reads 30): capped at 1 per
  lane, a lane is at most full. Mean and p95 (linear interpolation) over sample times; "overall"
  uses every lane, and the zones add up to it (sum over zones of share x zone length = overall
  share x network length, at every sample). A lane's zone is its edge's `zone` param in the
  network (`portsim.network.zones`); the zones are the network's, the same rows for both fleets.
  Every lane is sampled, junction lanes in the zone of the lane they leave from (docs/terminal.md,
  "Zones that add up").
* **road_area_m2s**: sum over vehicles and time of length x width x dt of every vehicle on the
  road (the loop computes it exactly each step and passes it).
* **queues**: per handover point, the number of units (a pair counts once) docking or docked and
  waiting there (ops queue_frame): max over positive-length intervals and time-weighted mean
  over the run; queue_max / queue_mean over points (max of maxima, mean of means).
* **collisions**: rows of the collisions log; **emergency_stops**: episodes of braking harder
  than 4 m/s^2 over one SUMO step in the vehicles' own speed traces, the same rule for both
  fleets (`portsim.core.safety.emergency_stops`; the count passed in).
* **faults** (faults.csv, `portsim.cosim.faults`): n_faults = rows; fault_downtime_s = sum of
  (end, or the run's end while open) - start; reassigned = rows whose task went to other carriers.
* **docking** by approach: n, mean and p95 pos_err_m, max |heading_err_rad|, within_tol share.
* **unfinished_early_jobs**: jobs dispatched at least `EARLY_MARGIN_S` (10 min) before the run's
  end (the first 50 minutes of an hour) whose drop-off did not end within the run: a job that
  waits for a deadlock, a starved pair or a stuck task shows here.
* **cost** (`portsim.terminal.cost`, `[cost]`): cost per move and per TEU, the fleet's cost a
  year and its capital cost, each low / high over the ranges of the inputs.
* **max_standstill_outside_buffer_s**: the longest time any vehicle stood still (slower than
  `spots.STANDSTILL_SPEED_MPS`) while not parked in a buffer bay (the fleet loop's meter).
"""
from __future__ import annotations

import json
import math
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from portsim.network.zones import UNZONED, zone_names
from portsim.terminal.cost import COST_METRICS, DEFAULT_COST, CostSettings, cost_kpis

BUSY_STATES = ("loaded", "empty", "waiting", "docking", "handover")

OCCUPANCY_UNIT = "occupied m / lane m"  # length-weighted over the lanes, each lane capped at 1
# (metric, unit) in comparison.csv order; the zones' occupancy rows follow the network's zones
# (`zone_metrics`) after road_area_m2s
METRICS: list[tuple[str, str]] = [
    ("jobs_completed", "jobs"), ("teu_completed", "TEU"), ("moves_per_hour", "moves/h"), ("teu_per_hour", "TEU/h"),
    ("crane_work_period_h", "h"), ("qc_wait_s", "s"), ("qc_wait_per_move_s", "s"), ("agv_count", "vehicles"),
    ("agv_cycle_time_s", "s"), ("agv_utilization", "share"), ("agv_loaded_share", "share"),
    ("agv_empty_share", "share"), ("agv_waiting_share", "share"), ("agv_docking_share", "share"),
    ("agv_handover_share", "share"), ("mean_occupied_length_share", OCCUPANCY_UNIT),
    ("p95_occupied_length_share", OCCUPANCY_UNIT), ("road_area_m2s", "m^2 s"),
    ("queue_max", "units"), ("queue_mean", "units"), ("collisions", "count"), ("emergency_stops", "count"),
    ("docking_n", "count"), ("docking_pos_err_mean_m", "m"), ("docking_pos_err_p95_m", "m"),
    ("docking_within_tol", "share"), ("agvs_per_crane", "vehicles"), ("empty_travel_per_move_m", "m"),
    ("energy_kwh", "kWh"), ("energy_kwh_per_move", "kWh"), ("energy_kwh_per_teu", "kWh"),
    ("unfinished_early_jobs", "jobs"), ("max_standstill_outside_buffer_s", "s"),
    ("n_faults", "count"), ("fault_downtime_s", "s"), ("reassigned", "count"), *COST_METRICS,
]
EARLY_MARGIN_S = 600.0  # [s] a job dispatched this long before the run's end should be done by it
COMPARISON_COLUMNS = ["metric", "unit", "dual", "single", "ratio"]


def _q95(values) -> float:
    v = np.asarray(values, dtype=float)
    return float(np.quantile(v, 0.95)) if v.size else math.nan


def crane_kpis(cranes: pd.DataFrame) -> pd.DataFrame:
    """Per crane: moves, teu, working hours, moves/h, TEU/h, wait_s, wait per move."""
    c = cranes.copy()
    hours = (c.work_end_s - c.work_start_s) / 3600.0
    c["work_h"] = hours
    c["moves_per_hour"] = np.where(hours > 0, c.moves / hours.where(hours > 0, 1.0), np.nan)
    c["teu_per_hour"] = np.where(hours > 0, c.teu / hours.where(hours > 0, 1.0), np.nan)
    c["wait_per_move_s"] = np.where(c.moves > 0, c.wait_s / c.moves.where(c.moves > 0, 1), np.nan)
    return c[["crane_id", "moves", "teu", "work_h", "moves_per_hour", "teu_per_hour", "wait_s", "wait_per_move_s",
              "busy_s", "idle_s"]]


def zone_occupancy_series(lanes: pd.DataFrame, lane_lengths: Mapping[str, float],
                          lane_zone: Mapping[str, str]) -> dict[str, pd.Series]:
    """{"overall" and each zone of `lane_zone` (sorted): occupied length share per sample time}
    (sum of min(occupancy, 1) x lane length / sum of lane length over the zone's lanes); an
    empty series where there are no samples. A lane not in `lane_zone` is in `UNZONED`."""
    zones = zone_names(dict(lane_zone))
    empty = pd.Series(dtype=float)
    if lanes.empty:
        return {z: empty for z in ["overall", *zones]}
    df = lanes[["time_s", "lane_id", "occupancy"]].copy()
    df["length_m"] = df.lane_id.map(lambda l: float(lane_lengths[l]))
    df["zone"] = df.lane_id.map(lambda l: lane_zone.get(l, UNZONED))
    df["veh_m"] = df.occupancy.clip(upper=1.0) * df.length_m  # a lane is at most full
    groups = {"overall": df, **{z: df[df.zone == z] for z in zones}}
    out = {}
    for z, g in groups.items():
        if g.empty:
            out[z] = empty
            continue
        s = g.groupby("time_s", sort=True)[["veh_m", "length_m"]].sum()
        out[z] = s.veh_m / s.length_m
    return out


def lane_occupancy_kpis(lanes: pd.DataFrame, lane_lengths: Mapping[str, float],
                        lane_zone: Mapping[str, str]) -> dict[str, dict[str, float]]:
    """{zone or "overall": {"mean", "p95", "length_m"}} of the occupied length share series."""
    out = {}
    for z, series in zone_occupancy_series(lanes, lane_lengths, lane_zone).items():
        length_m = float(sum(lane_lengths[l] for l, zz in lane_zone.items() if z in ("overall", zz)))
        stats = {"mean": math.nan, "p95": math.nan} if series.empty else {"mean": float(series.mean()), "p95": _q95(series)}
        out[z] = {**stats, "length_m": length_m}
    return out


def zone_metrics(zones) -> list[tuple[str, str]]:
    """The (metric, unit) rows of each zone's occupied length share."""
    return [(f"{stat}_occupied_length_share_{z}", OCCUPANCY_UNIT) for z in zones for stat in ("mean", "p95")]


def queue_kpis(queues: pd.DataFrame, start_s: float, end_s: float,
               points: Sequence[str] | None = None) -> dict[str, dict[str, float]]:
    """{point: {"max": ..., "mean": ...}} from the (time_s, point_id, queue) change log."""
    ids = list(points) if points is not None else sorted(set(queues.point_id))
    out = {}
    span = end_s - start_s
    for pid in ids:
        rows = queues[queues.point_id == pid]
        times = [start_s] + [float(t) for t in rows.time_s] + [end_s]
        values = [0] + [int(q) for q in rows.queue]
        area, mx = 0.0, 0
        for k, v in enumerate(values):
            a, b = max(times[k], start_s), min(times[k + 1], end_s)
            if b > a:
                area += v * (b - a)
                mx = max(mx, v)
        out[pid] = {"max": float(mx), "mean": area / span if span > 0 else math.nan}
    return out


def docking_kpis(dockings: pd.DataFrame) -> dict[str, dict[str, float]]:
    """{approach or "all": {n, pos_err_mean_m, pos_err_p95_m, heading_err_max_rad, within_tol}}."""
    out = {}
    groups = [("all", dockings)] + [(str(a), g) for a, g in dockings.groupby("approach", sort=True)]
    for name, g in groups:
        n = len(g)
        out[name] = {"n": float(n),
                     "pos_err_mean_m": float(g.pos_err_m.mean()) if n else math.nan,
                     "pos_err_p95_m": _q95(g.pos_err_m) if n else math.nan,
                     "heading_err_max_rad": float(g.heading_err_rad.abs().max()) if n else math.nan,
                     "within_tol": float(g.within_tol.astype(bool).mean()) if n else math.nan}
    return out


def fault_kpis(faults: pd.DataFrame | None, end_s: float) -> dict[str, float]:
    """n_faults, fault_downtime_s (a fault still open at `end_s` counts up to it), reassigned."""
    if faults is None or faults.empty:
        return {"n_faults": 0.0, "fault_downtime_s": 0.0, "reassigned": 0.0}
    end = faults.end_s.astype(float).fillna(end_s).clip(upper=end_s)
    return {"n_faults": float(len(faults)), "fault_downtime_s": float((end - faults.start_s.astype(float)).sum()),
            "reassigned": float((faults.outcome == "reassigned").sum())}


def unfinished_early_jobs(jobs: pd.DataFrame, end_s: float) -> pd.DataFrame:
    """The jobs dispatched at least `EARLY_MARGIN_S` before `end_s` whose drop-off did not end by it."""
    early = jobs[jobs.assigned_s.notna() & (jobs.assigned_s <= end_s - EARLY_MARGIN_S + 1e-9)]
    return early[~(early.dropoff_done_s <= end_s + 1e-9)]


def compute_kpis(fleet: str, jobs: pd.DataFrame, cranes: pd.DataFrame, carriers: pd.DataFrame, tasks: pd.DataFrame,
                 queues: pd.DataFrame, lanes: pd.DataFrame, lane_lengths: Mapping[str, float], dockings: pd.DataFrame,
                 collisions: pd.DataFrame, duration_s: float, *, road_area_m2s: float, start_s: float = 0.0,
                 emergency_stops: int = 0, lane_zone: Mapping[str, str] | None = None,
                 points: Sequence[str] | None = None, energy: Mapping[str, float] | None = None,
                 n_cranes: int | None = None, faults: pd.DataFrame | None = None,
                 cost: CostSettings = DEFAULT_COST) -> dict:
    """All KPIs of one fleet's run: {"fleet", "metrics" (flat, see METRICS), "cranes", "zones",
    "queues", "docking"}. duration_s: simulated time of the run from start_s; road_area_m2s: the
    loop's measured road area (`Recorder.road_area`).
    Only jobs whose drop-off handover ended within the run count as completed. energy: the fleet
    loop's totals (energy_kwh, empty_travel_m); cost: `[cost]` (`portsim.terminal.cost`)."""
    end_s = start_s + duration_s
    m: dict[str, float] = {}
    done = jobs[jobs.dropoff_done_s.notna() & (jobs.dropoff_done_s <= end_s + 1e-9)]
    m["jobs_completed"] = float(len(done))
    m["teu_completed"] = float(done.teu.sum()) if "teu" in done else float((done.size_ft.map(lambda s: 1 if s == 20 else 2)).sum())
    ck = crane_kpis(cranes)
    moves, teu = float(cranes.moves.sum()), float(cranes.teu.sum())
    period_h = (float(cranes.work_end_s.max()) - float(cranes.work_start_s.min())) / 3600.0 if len(cranes) else 0.0
    m["crane_work_period_h"] = period_h
    m["moves_per_hour"] = moves / period_h if period_h > 0 else math.nan
    m["teu_per_hour"] = teu / period_h if period_h > 0 else math.nan
    m["qc_wait_s"] = float(cranes.wait_s.sum())
    m["qc_wait_per_move_s"] = m["qc_wait_s"] / moves if moves > 0 else math.nan
    m["agv_count"] = float(carriers.carrier_id.nunique()) if len(carriers) else 0.0
    finished = tasks[tasks.done_s.notna()]
    m["agv_cycle_time_s"] = float((finished.done_s - finished.assigned_s).mean()) if len(finished) else math.nan
    dur = carriers.end_s - carriers.start_s
    total = float(dur.sum())
    by_state = dur.groupby(carriers.state).sum()
    m["agv_utilization"] = (total - float(by_state.get("idle", 0.0))) / total if total > 0 else math.nan
    for s in BUSY_STATES:
        m[f"agv_{s}_share"] = float(by_state.get(s, 0.0)) / total if total > 0 else math.nan
    lane_zone = {l: UNZONED for l in lane_lengths} if lane_zone is None else lane_zone
    occ = lane_occupancy_kpis(lanes, lane_lengths, lane_zone)
    m["mean_occupied_length_share"], m["p95_occupied_length_share"] = occ["overall"]["mean"], occ["overall"]["p95"]
    for z in zone_names(dict(lane_zone)):
        m[f"mean_occupied_length_share_{z}"], m[f"p95_occupied_length_share_{z}"] = occ[z]["mean"], occ[z]["p95"]
    m["road_area_m2s"] = float(road_area_m2s)
    qk = queue_kpis(queues, start_s, end_s, points)
    m["queue_max"] = max((v["max"] for v in qk.values()), default=0.0)
    m["queue_mean"] = float(np.mean([v["mean"] for v in qk.values()])) if qk else 0.0
    m["collisions"] = float(len(collisions))
    m["emergency_stops"] = float(emergency_stops)
    dk = docking_kpis(dockings)
    m["docking_n"] = dk["all"]["n"]
    m["docking_pos_err_mean_m"] = dk["all"]["pos_err_mean_m"]
    m["docking_pos_err_p95_m"] = dk["all"]["pos_err_p95_m"]
    m["docking_within_tol"] = dk["all"]["within_tol"]
    nc = n_cranes if n_cranes is not None else len(cranes)
    m["agvs_per_crane"] = m["agv_count"] / nc if nc else math.nan
    e = dict(energy or {})
    m["empty_travel_per_move_m"] = float(e.get("empty_travel_m", math.nan)) / moves if moves > 0 else math.nan
    m["energy_kwh"] = float(e.get("energy_kwh", math.nan))
    m["energy_kwh_per_move"] = m["energy_kwh"] / moves if moves > 0 else math.nan
    m["energy_kwh_per_teu"] = m["energy_kwh"] / teu if teu > 0 else math.nan
    m["unfinished_early_jobs"] = float(len(unfinished_early_jobs(jobs, end_s)))
    m["max_standstill_outside_buffer_s"] = float(e.get("max_standstill_outside_buffer_s", math.nan))
    m.update(fault_kpis(faults, end_s))
    m.update(cost_kpis(m, int(m["agv_count"]), fleet, cost))
    standstill = {"s": m["max_standstill_outside_buffer_s"], "vehicle": str(e.get("max_standstill_vehicle", "")),
                  "start_s": float(e.get("max_standstill_start_s", math.nan))}
    return {"fleet": fleet, "metrics": m, "longest_standstill": standstill,
            "cranes": {r.crane_id: {k: float(getattr(r, k)) for k in ck.columns if k != "crane_id"} for r in ck.itertuples()},
            "zones": occ, "queues": qk, "docking": dk}


def comparison_metrics(kpis_dual: dict, kpis_single: dict) -> list[tuple[str, str]]:
    """`METRICS` with each zone's rows after road_area_m2s (the zones of both fleets' networks)."""
    zones = sorted((set(kpis_dual.get("zones", {})) | set(kpis_single.get("zones", {}))) - {"overall"})
    k = [n for n, _ in METRICS].index("road_area_m2s") + 1
    return METRICS[:k] + zone_metrics(zones) + METRICS[k:]


def comparison_frame(kpis_dual: dict, kpis_single: dict) -> pd.DataFrame:
    """metric,unit,dual,single,ratio (ratio = dual / single; NaN when single is 0 or NaN)."""
    rows = []
    for name, unit in comparison_metrics(kpis_dual, kpis_single):
        d = float(kpis_dual["metrics"].get(name, math.nan))
        s = float(kpis_single["metrics"].get(name, math.nan))
        ratio = d / s if (s != 0 and not math.isnan(s) and not math.isnan(d)) else math.nan
        rows.append([name, unit, d, s, ratio])
    return pd.DataFrame(rows, columns=COMPARISON_COLUMNS)


def _clean(obj):
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return None if not math.isfinite(v) else float(f"{v:.9g}")
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def kpis_json(kpis: dict) -> str:
    """Deterministic JSON (NaN -> null, 9 significant digits, sorted keys, trailing newline)."""
    return json.dumps(_clean(kpis), indent=2, sort_keys=True) + "\n"


def zone_series(lanes: pd.DataFrame, lane_lengths: Mapping[str, float], lane_zone: Mapping[str, str]) -> pd.DataFrame:
    """Occupied length share per zone and sample time: columns time_s, zone, occupancy."""
    parts = [pd.DataFrame({"time_s": series.index, "zone": zone, "occupancy": series.to_numpy()})
             for zone, series in zone_occupancy_series(lanes, lane_lengths, lane_zone).items() if not series.empty]
    if not parts:
        return pd.DataFrame(columns=["time_s", "zone", "occupancy"])
    return pd.concat(parts, ignore_index=True)


def mean_lane_occupancy(lanes: pd.DataFrame) -> dict[str, float]:
    """{lane id: mean over samples of min(occupancy, 1)} (the maps' colours)."""
    return lanes.occupancy.clip(upper=1.0).groupby(lanes.lane_id).mean().to_dict() if not lanes.empty else {}
