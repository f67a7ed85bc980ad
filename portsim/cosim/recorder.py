"""What a fleet's SUMO run logs, for both fleets: one recorder, one result type.

The fleet loop (`portsim.cosim.loop`), for either fleet, feeds a `Recorder` every step: collisions (one row per
vehicle pair and source), every vehicle's speed (emergency stops are found in that trace by the
one rule, `portsim.core.safety.emergency_stops`), the road area the fleet covers, lane occupancy
at a fixed interval, dockings and faults (`portsim.cosim.faults.FaultLog`). `Recorder.result`
returns the one `FleetResult`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable

import numpy as np
import pandas as pd

from portsim.core.safety import EMERGENCY_DECEL_MPS2, emergency_stops
from portsim.cosim.faults import FAULT_COLUMNS, FaultLog

DOCKING_COLUMNS = ["docking_id", "fleet", "time_s", "point_id", "approach", "leader_id", "follower_id", "pos_err_m",
                   "heading_err_rad", "leader_pos_err_m", "leader_heading_err_rad", "follower_pos_err_m",
                   "follower_heading_err_rad", "gap_m", "gap_err_m", "within_tol"]
COLLISION_COLUMNS = ["time_s", "vehicle_a", "vehicle_b", "source", "detail"]
LANE_COLUMNS = ["time_s", "lane_id", "occupancy"]
EMERGENCY_COLUMNS = ["time_s", "vehicle_id", "decel_mps2"]


@dataclass
class FleetResult:
    """One fleet's run: its logs as frames, its totals, and (terminal runs) its job log."""

    fleet: str
    dockings: pd.DataFrame
    lanes: pd.DataFrame
    collisions: pd.DataFrame
    emergency_stops: pd.DataFrame
    road_area_m2s: float  # [m^2 s] footprint of the fleet's AGVs on the road, integrated over time
    sim_time_s: float
    wall_time_s: float = math.nan
    stats: dict = field(default_factory=dict)
    kpis: dict | None = None
    faults: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=FAULT_COLUMNS))


class Recorder:
    """Per-step logs of one fleet in one SUMO run."""

    def __init__(self, fleet: str, lane_ids: list[str], lane_interval_s: float, step_s: float,
                 emergency_decel_mps2: float = EMERGENCY_DECEL_MPS2):
        self.fleet = fleet
        self.step_s = step_s  # [s] between speed samples
        self.emergency_decel_mps2 = emergency_decel_mps2
        self._speed_rows: list[np.ndarray] = []
        self._speed_t_s: list[float] = []
        self.faults = FaultLog()
        self.lane_ids = list(lane_ids)
        self.lane_interval_s = lane_interval_s
        self._next_lane_t_s = 0.0
        self.docking_rows: list[dict] = []
        self.lane_rows: list[dict] = []
        self.collision_rows: list[dict] = []
        self._seen_collisions: set[tuple] = set()
        self.road_area_m2s = 0.0

    def collision(self, t_s: float, vehicle_a: str, vehicle_b: str, source: str, detail: str) -> None:
        """One row per vehicle pair and source ("sumo": SUMO's list, "outline": our body check)."""
        key = (source, *sorted((vehicle_a, vehicle_b)))
        if key not in self._seen_collisions:
            self._seen_collisions.add(key)
            self.collision_rows.append({"time_s": round(t_s, 3), "vehicle_a": vehicle_a, "vehicle_b": vehicle_b,
                                        "source": source, "detail": detail})

    def sumo_collisions(self, t_s: float, collisions: Iterable[tuple]) -> None:
        """SUMO's collision list, (time, a, b, kind) per collision (`SumoBridge.collisions`)."""
        for (_t, a, b, kind) in collisions:
            self.collision(t_s, a, b, "sumo", kind)

    def speeds(self, t_s: float, speed_mps) -> None:
        """Every vehicle's speed now [m/s], in the fleet's id order (0 for one off the road), once
        per step: the trace the emergency stops are read from."""
        self._speed_rows.append(np.array(speed_mps, dtype=float))
        self._speed_t_s.append(t_s)

    def speed_trace(self) -> tuple[np.ndarray, np.ndarray]:
        """(times (T,) [s], speeds (T, N) [m/s]) of every `speeds` sample."""
        return np.asarray(self._speed_t_s), np.vstack(self._speed_rows) if self._speed_rows else np.zeros((0, 0))

    def emergency_frame(self, ids) -> pd.DataFrame:
        """Emergency-stop episodes of the speed trace (`portsim.core.safety`): time, vehicle and
        the deceleration over the step at the onset."""
        if len(self._speed_rows) < 2:
            return pd.DataFrame(columns=EMERGENCY_COLUMNS)
        t, v = self.speed_trace()
        k, i = emergency_stops(v, self.step_s, self.emergency_decel_mps2)
        return pd.DataFrame({"time_s": np.round(t[k], 3), "vehicle_id": [ids[j] for j in i],
                             "decel_mps2": np.round((v[k - 1, i] - v[k, i]) / self.step_s, 3)}, columns=EMERGENCY_COLUMNS)

    def road_area(self, n_on_road: int, footprint_m2s: float) -> None:
        """`n_on_road` AGVs on the road for one step; `footprint_m2s` = length x width x step."""
        self.road_area_m2s += footprint_m2s * n_on_road

    def lanes_due(self, t_s: float) -> bool:
        return t_s + 1e-9 >= self._next_lane_t_s

    def lanes(self, t_s: float, occupancy: dict[str, float]) -> None:
        """Lane occupancy sample (`SumoBridge.lane_occupancy`); call when `lanes_due`."""
        for lane_id in self.lane_ids:
            self.lane_rows.append({"time_s": round(t_s, 3), "lane_id": lane_id, "occupancy": occupancy[lane_id]})
        self._next_lane_t_s += self.lane_interval_s

    def docking(self, row: dict) -> dict:
        """A docking row (the `DOCKING_COLUMNS` but id and fleet, which are set here)."""
        row = {"docking_id": len(self.docking_rows) + 1, "fleet": self.fleet, **row}
        self.docking_rows.append(row)
        return row

    def result(self, sim_time_s: float, wall_time_s: float, stats: dict | None = None, ids=()) -> FleetResult:
        """`ids`: the vehicle ids of the speed samples' columns."""
        return FleetResult(self.fleet, pd.DataFrame(self.docking_rows, columns=DOCKING_COLUMNS),
                           pd.DataFrame(self.lane_rows, columns=LANE_COLUMNS),
                           pd.DataFrame(self.collision_rows, columns=COLLISION_COLUMNS),
                           self.emergency_frame(list(ids)), self.road_area_m2s, sim_time_s, wall_time_s,
                           dict(stats or {}), faults=self.faults.frame())
