"""Where a fleet loses time: every second an AGV stands or crawls, given to exactly one cause at
one place (pure, no SUMO; the director classifies, this module adds up).

An AGV *stands or crawls* in a loop step when its speed at the step's end is below
`CRAWL_SPEED_MPS` (0.5 m/s: a twelfth of the 6 m/s cruise, slower than walking pace); the step's
seconds then go to one (place, cause) of that AGV. The totals over every place and cause are
therefore the fleet's standstill time: the AGV-seconds below that speed in the loop's own speed
trace (a test holds the two equal). Causes:

* ``junction_held``: a conflict junction ahead is held by another unit (its stop line caps the speed);
* ``car_following``: the gap to a vehicle ahead on its path caps the speed;
* ``spot_occupied``: as car-following, while another task stands at the handover spot it drives to
  (the queue for a spot);
* ``crane_busy``: docked at a crane or block spot, the crane (quay or yard) not yet serving it;
* ``handover``: being served (the crane's handling, the yard crane's service): time a move costs;
* ``forming``: a new pair meeting in the buffer (leader waiting for its follower, the follower
  closing up, the two waiting for a clear lane to come out);
* ``settling``: arrived at its stop, waiting for the docking settle (both AGVs below the settle
  speed, or the settle timeout);
* ``leaving_bay``: dispatched, parked in a bay, waiting for the lane to be clear to come out;
* ``ramp``: a drive's own start and stop below the crawl speed (its reference profile, the
  controller's lag behind it) with no traffic hold in the spell;
* ``fault``: in a fault (`[[faults]]`);
* ``idle``: no task (parked in a bay, or where its task just ended).

A traffic hold binds when its speed cap is below the crawl speed; the spell that follows, until
the AGV is above the crawl speed again, keeps that hold's cause and place (the restart belongs
to the hold). `count` is the number of spells: a new one whenever an AGV's (place, cause) changes
or it has been above the crawl speed in between.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

CRAWL_SPEED_MPS = 0.5  # [m/s] slower than this: the AGV stands or crawls
CAUSES = ("junction_held", "car_following", "spot_occupied", "crane_busy", "handover", "forming", "settling",
          "leaving_bay", "ramp", "fault", "idle")
PLACES = ("junction", "lane", "crane_spot", "block_spot", "buffer")
TRAFFIC_CAUSES = ("junction_held", "car_following", "spot_occupied")
WAIT_COLUMNS = ["fleet", "place", "place_id", "cause", "total_s", "count"]

Wait = tuple[str, str, str]  # (place, place id, cause)


class WaitMeter:
    """Wait seconds per (place, place id, cause) of one fleet; one `step` per loop step."""

    def __init__(self, fleet: str, n: int, crawl_speed_mps: float = CRAWL_SPEED_MPS):
        self.fleet = fleet
        self.crawl_speed_mps = crawl_speed_mps
        self.total_s: dict[Wait, float] = {}
        self.count: dict[Wait, int] = {}
        self._current: list[Wait | None] = [None] * n  # each AGV's spell: what it is counted under now
        self._hold: list[Wait | None] = [None] * n  # the last traffic hold of each AGV's spell
        self._spells: set[int] = set()  # AGVs slow in the last step (their spells are open)
        self._held: set[int] = set()  # AGVs with a hold set (`hold`) since their spell began

    def slow(self, speed_mps) -> np.ndarray:
        """Which AGVs stand or crawl at these speeds [m/s] (indices)."""
        return np.flatnonzero(np.abs(np.asarray(speed_mps, dtype=float)) < self.crawl_speed_mps)

    def hold(self, agv: int, wait: Wait) -> None:
        """A traffic hold binds the AGV now (`wait`: its place and a cause of TRAFFIC_CAUSES)."""
        self._hold[agv] = wait
        self._held.add(agv)

    def held(self, agv: int) -> Wait | None:
        """The last traffic hold of the AGV's current slow spell (None: none yet)."""
        return self._hold[agv]

    def step(self, dt_s: float, speed_mps, waits: dict[int, Wait]) -> None:
        """One step of `dt_s` [s]: `waits` gives the (place, id, cause) of every slow AGV
        (`slow(speed_mps)`, exactly those); the others' spells end."""
        slow = set(self.slow(speed_mps).tolist())
        if slow != waits.keys():
            raise ValueError(f"waits given for {sorted(waits)}, the slow AGVs are {sorted(slow)}")
        self.add(dt_s, waits)

    def add(self, dt_s: float, waits: dict[int, Wait]) -> None:
        """`step` for a caller that took the keys of `waits` from `slow` (no check of them)."""
        slow = set(waits)
        for k in self._spells - slow:  # spells that end: the AGV is above the crawl speed again
            self._current[k] = self._hold[k] = None
        if self._held:
            for k in self._held - slow:
                self._hold[k] = None
            self._held &= slow
        self._spells = slow
        total, count, current = self.total_s, self.count, self._current
        for k, w in waits.items():
            t = total.get(w)
            if t is None:  # a (place, id, cause) not seen before: checked once
                if w[2] not in CAUSES or w[0] not in PLACES:
                    raise ValueError(f"unknown wait {w}")
                t = 0.0
            total[w] = t + dt_s
            if current[k] != w:
                count[w] = count.get(w, 0) + 1
                current[k] = w

    def frame(self) -> pd.DataFrame:
        """fleet, place, place_id, cause, total_s, count; by place, id, cause."""
        rows = [[self.fleet, *w, self.total_s[w], self.count[w]] for w in sorted(self.total_s)]
        return pd.DataFrame(rows, columns=WAIT_COLUMNS)


def standstill_s(speeds_mps: np.ndarray, dt_s: float, crawl_speed_mps: float = CRAWL_SPEED_MPS) -> float:
    """AGV-seconds below the crawl speed in a speed trace (T, N) sampled every `dt_s` [s] (the
    samples after the first: each stands for the step it ends)."""
    v = np.asarray(speeds_mps, dtype=float)[1:]
    return float(np.count_nonzero(np.abs(v) < crawl_speed_mps)) * dt_s


def by_cause(waits: pd.DataFrame, moves: Sequence[int] | dict | None = None) -> pd.DataFrame:
    """Seconds per cause and fleet (columns: fleets); with `moves` ({fleet: crane moves}) per move."""
    t = waits.pivot_table(index="cause", columns="fleet", values="total_s", aggfunc="sum", fill_value=0.0)
    t = t.reindex([c for c in CAUSES if c in t.index])
    if moves is not None:
        for f in t.columns:
            t[f] = t[f] / max(moves[f], 1)
    return t


def crane_wait_split(jobs: pd.DataFrame) -> pd.DataFrame:
    """Per fleet, what the quay cranes waited for (jobs.csv): wait_s (ready to handover start
    of every move handled), sequence_s (of it, the part with a later move's carrier already
    docked at the crane: the strict sequence), late_moves and mean late_s (the move's carrier
    docked at the crane after it was ready)."""
    rows = []
    for fleet, d in jobs[jobs.crane_start_s.notna()].groupby("fleet", sort=False):
        at = np.where(d.kind == "discharge", d.pickup_docked_s, d.dropoff_docked_s)
        d = d.assign(at_crane_s=at)
        wait = seq = 0.0
        for _crane, g in d.groupby("crane_id"):
            start, ready, docked = g.crane_start_s.to_numpy(), g.crane_ready_s.to_numpy(), g.at_crane_s.to_numpy()
            for k in range(len(g)):
                if start[k] <= ready[k]:
                    continue
                wait += start[k] - ready[k]
                later = (start > start[k]) & (docked < start[k])
                if later.any():
                    seq += start[k] - max(ready[k], docked[later].min())
        late = np.clip(d.at_crane_s - d.crane_ready_s, 0.0, None)
        rows.append([fleet, len(d), wait, seq, int((late > 0).sum()), float(late[late > 0].mean()) if (late > 0).any() else 0.0])
    return pd.DataFrame(rows, columns=["fleet", "moves", "wait_s", "sequence_s", "late_moves", "late_s"])


__all__ = ["crane_wait_split", "WaitMeter", "CRAWL_SPEED_MPS", "CAUSES", "PLACES", "WAIT_COLUMNS", "standstill_s", "by_cause"]
