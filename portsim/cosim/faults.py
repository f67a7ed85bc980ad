"""Faults in traffic, for both fleets: the schedule, the braking rule and the one fault log.

A fault takes one AGV out of service from `start_s` for `duration_s`: it brakes smoothly to a
stop at `FaultSettings.decel_mps2` (a pair brakes as one: the fault of either half stops its
driver), stands, and moves again when the fault ends; vehicles behind it yield by their own
rules (the gap ahead for the small AGVs, SUMO's car-following for the 15 m AGVs). A fault that
lasts longer than `reassign_after_s` while its carrier has no box on board hands the task to
other carriers; the repaired AGV then returns to service. The loops apply the motion
(`portsim.cosim.loop`, both fleets), the directors the task side; both log here.

faults.csv (`FAULT_COLUMNS`): agv, start_s, end_s, where (the road it stood on: an edge id,
"buffer" when parked in a bay), x_m, y_m (where it stopped), task (the task it had, "" none),
outcome: "resumed" (its task, or its service, went on after the fault), "reassigned" (the task
went to other carriers), "open" (the run ended during the fault).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import pandas as pd

FAULT_COLUMNS = ["agv", "start_s", "end_s", "where", "x_m", "y_m", "task", "outcome"]
FAULT_OUTCOMES = ("resumed", "reassigned", "open")


@dataclass(frozen=True)
class FaultSpec:
    agv_id: str
    start_s: float  # [s]
    duration_s: float  # [s]

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s


@dataclass(frozen=True)
class FaultSettings:
    decel_mps2: float = 1.0  # [m/s^2] smooth stop: the yielding cap's braking, below the -6 m/s^2 limit
    reassign_after_s: float = 120.0  # [s] a fault this long hands an empty carrier's task to others


def active_faults(faults, t_s: float) -> set[str]:
    """Ids of the AGVs in a fault at time t_s (start <= t < end)."""
    return {f.agv_id for f in faults if f.start_s <= t_s < f.end_s}


def braking_distance_m(speed_mps, decel_mps2: float):
    """[m] to stop from `speed_mps` at constant `decel_mps2`: v^2 / (2 a)."""
    return speed_mps * speed_mps / (2.0 * decel_mps2)


class FaultLog:
    """One row per fault: begun by the loop where the AGV is, ended when the fault ends."""

    def __init__(self):
        self.rows: list[dict] = []
        self._open: dict[str, dict] = {}

    def begin(self, agv_id: str, t_s: float, where: str, x_m: float, y_m: float, task: str) -> None:
        row = {"agv": agv_id, "start_s": round(t_s, 3), "end_s": math.nan, "where": where, "x_m": round(float(x_m), 3),
               "y_m": round(float(y_m), 3), "task": task, "outcome": "open"}
        self.rows.append(row)
        self._open[agv_id] = row

    def reassigned(self, agv_id: str) -> None:
        self._open[agv_id]["outcome"] = "reassigned"

    def end(self, agv_id: str, t_s: float) -> None:
        row = self._open.pop(agv_id)
        row["end_s"] = round(t_s, 3)
        if row["outcome"] == "open":
            row["outcome"] = "resumed"

    def frame(self) -> pd.DataFrame:
        return pd.DataFrame(self.rows, columns=FAULT_COLUMNS)
