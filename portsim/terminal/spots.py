"""Which handover spot of a station a carrier drives to, and which buffer bay an idle one takes
(pure, no SUMO; both fleets use the same rules).

* **Spots.** A crane or block *station* has one or more handover spots (parallel lanes). A leg
  takes the spot of its station with the fewest carriers assigned to it now (heading there or
  standing there), of those the nearest to its carrier, ties by the order in
  handover_points.toml; the spot is released when the leg's handover is done. Dispatch
  estimates (distance, ETA) measure to that same spot. Networks without stations: every point is its own station with one spot.
* **Buffer bays.** Roadside bays of the network's `[[buffer]]` stretches, one every
  vehicle length + `gap_m`. A carrier with no work takes the free bay nearest to it and to its
  next work (`nearest_free`: the route from where it stands plus the mean route from the bay to
  the next pick-ups, ties by bay order) and keeps it until it is dispatched. A bay next to the
  road's end is no use when the next jobs are a loop round from it.
* **Standstill outside the buffer** (`StandstillMeter`): per vehicle the longest spell of
  speed below `STANDSTILL_SPEED_MPS` while not parked in a bay (waiting at a handover point,
  queued, blocked or stuck all count): a check that no carrier is forgotten on the road.
"""
from __future__ import annotations

import math
from typing import Callable, Mapping, Sequence

import numpy as np

from portsim.network.net import BufferStretch, HandoverPoint
from portsim.util.errors import PortsimInputError

BUFFER_GAP_M = 2.0  # [m] between vehicles in a row of bays
STANDSTILL_SPEED_MPS = 0.01  # [m/s] slower than this: standing still


class SpotBook:
    def __init__(self, points: Mapping[str, HandoverPoint]):
        self.points = dict(points)
        self.spots: dict[str, list[str]] = {}
        for pid, p in self.points.items():
            self.spots.setdefault(p.station_id, []).append(pid)
        self._users: dict[str, int] = {pid: 0 for pid in self.points}
        self._held: dict[str, str] = {}  # task id -> spot
        self.epoch = 0  # counts the changes of who holds which spot (estimates cached by it)

    def first(self, station: str) -> HandoverPoint:
        """The station's first spot (distance estimates)."""
        return self.points[self.spots[station][0]]

    def nearest(self, station: str, distance_fn: Callable[[HandoverPoint], float] | None = None) -> HandoverPoint:
        """The spot `take` would give a new leg: of the spots with the fewest carriers assigned
        the nearest by `distance_fn(point)` (a carrier's route to it), ties by file order.
        Dispatch estimates use it: a carrier standing on a spot of the station (a pair's
        follower after a drop-off, a lone AGV after a load) is there already, not a loop round
        from the station's first spot."""
        order = self.spots[station]
        least = self.least_used(station)
        if distance_fn is None or len(least) == 1:
            return self.points[least[0]]
        return self.points[min(least, key=lambda s: (float(distance_fn(self.points[s])), order.index(s)))]

    def least_used(self, station: str) -> list[str]:
        """The station's spots with the fewest carriers assigned now, in file order (`nearest`
        takes the nearest of them)."""
        order = self.spots[station]
        fewest = min(self._users[s] for s in order)
        return [s for s in order if self._users[s] == fewest]

    def take(self, station: str, task_id: str, distance_fn: Callable[[HandoverPoint], float] | None = None) -> HandoverPoint:
        """The spot `task_id` drives to for its leg at `station` (kept until `release`): `nearest`."""
        held = self._held.get(task_id)
        if held is not None and self.points[held].station_id == station:
            return self.points[held]
        self.release(task_id)
        pid = self.nearest(station, distance_fn).point_id
        self._users[pid] += 1
        self._held[task_id] = pid
        self.epoch += 1
        return self.points[pid]

    def held_by(self, task_id: str) -> str | None:
        """The spot the task holds now (None: none)."""
        return self._held.get(task_id)

    def release(self, task_id: str) -> None:
        pid = self._held.pop(task_id, None)
        if pid is not None:
            self._users[pid] -= 1
            self.epoch += 1


def buffer_bays(stretches: Sequence[BufferStretch], vehicle_length_m: float, gap_m: float = BUFFER_GAP_M) -> list[tuple[str, float]]:
    """(edge id, front-bumper position [m]) of every bay, stretch by stretch."""
    return [(s.edge_id, pos) for s in stretches for pos in s.spots(vehicle_length_m + gap_m, vehicle_length_m)]


class BufferBays:
    """The buffer's bays for one fleet, who stands in which."""

    def __init__(self, bays: Sequence[tuple[str, float]], fleet: str, n_vehicles: int):
        if n_vehicles > len(bays):
            raise PortsimInputError(f"{fleet} fleet: {n_vehicles} AGVs do not fit in the buffer ({len(bays)} bays)")
        self.bays = list(bays)
        self.occupant: list[str | None] = [None] * len(self.bays)
        self._bay_of: dict[str, int] = {}
        self.epoch = 0  # counts changes of who holds which bay (callers cache on it)
        self._onward: dict[tuple[int, str], float] = {}  # (bay, station) -> route [m]
        self._free: tuple[int, tuple[int, ...]] | None = None  # (epoch, `free()` then)

    def assign_in_order(self, carrier_ids: Sequence[str]) -> list[tuple[str, float]]:
        """Start: carrier k in bay k' (bays spread over the stretches round-robin)."""
        by_edge: dict[str, list[int]] = {}
        for k, (edge, _pos) in enumerate(self.bays):
            by_edge.setdefault(edge, []).append(k)
        order: list[int] = []
        rows = list(by_edge.values())
        depth = 0
        while len(order) < len(self.bays):
            order += [r[depth] for r in rows if depth < len(r)]
            depth += 1
        out = []
        for cid, k in zip(carrier_ids, order):
            self.occupant[k], self._bay_of[cid] = cid, k
            out.append(self.bays[k])
        self.epoch += 1
        return out

    def nearest_free(self, carrier_id: str, distance_fn: Callable[[str, float], float],
                     next_stations: Sequence[str] = (),
                     onward_fn: Callable[[str, float, str], float] | None = None) -> tuple[str, float]:
        """Take the free bay with the least `distance_fn(edge, pos)` (the route to it) plus the
        mean `onward_fn(edge, pos, station)` over `next_stations` (the route on from the bay to
        the next pick-ups; cached, bays and routes do not move); ties: bay order."""
        self.release(carrier_id)
        best, best_d = None, math.inf
        for k in self.free():
            d = distance_fn(*self.bays[k])
            if next_stations and onward_fn is not None:
                d += sum(self._onward_m(k, st, onward_fn) for st in next_stations) / len(next_stations)
            if d < best_d:
                best, best_d = k, d
        if best is None:
            raise RuntimeError(f"{carrier_id}: no free buffer bay")
        self.occupant[best], self._bay_of[carrier_id] = carrier_id, best
        self.epoch += 1
        return self.bays[best]

    def _onward_m(self, k: int, station: str, onward_fn) -> float:
        key = (k, station)
        if key not in self._onward:
            self._onward[key] = float(onward_fn(*self.bays[k], station))
        return self._onward[key]

    def free(self) -> tuple[int, ...]:
        """Indices of the bays nobody holds, in bay order (kept per `epoch`: every change of an
        occupant bumps it)."""
        if self._free is None or self._free[0] != self.epoch:
            self._free = (self.epoch, tuple(k for k, occ in enumerate(self.occupant) if occ is None))
        return self._free[1]

    def behind(self, k: int) -> int | None:
        """The bay right behind bay k in its row (same edge, the next position upstream), if any."""
        if k > 0 and self.bays[k - 1][0] == self.bays[k][0] and self.bays[k - 1][1] < self.bays[k][1]:
            return k - 1
        return None

    def take(self, carrier_id: str, k: int) -> tuple[str, float]:
        """Take free bay k (the carrier's old one is given up)."""
        if self.occupant[k] is not None and self.occupant[k] != carrier_id:
            raise RuntimeError(f"{carrier_id}: buffer bay {self.bays[k]} is held by {self.occupant[k]}")
        self.release(carrier_id)
        self.occupant[k], self._bay_of[carrier_id] = carrier_id, k
        self.epoch += 1
        return self.bays[k]

    def bay_of(self, carrier_id: str) -> int | None:
        return self._bay_of.get(carrier_id)

    def release(self, carrier_id: str) -> None:
        k = self._bay_of.pop(carrier_id, None)
        if k is not None:
            self.occupant[k] = None
            self.epoch += 1

    def holds(self, carrier_id: str) -> bool:
        return carrier_id in self._bay_of


class StandstillMeter:
    """Longest standstill outside the buffer per vehicle [s], one `step` per simulation step."""

    def __init__(self, n: int, speed_mps: float = STANDSTILL_SPEED_MPS, ids: Sequence[str] | None = None,
                 compiled: bool = True):
        """`compiled`: `step` runs `meter_kernel.standstill_step` (the same bits as `_step_numpy`)."""
        self.speed_mps, self.compiled = speed_mps, compiled
        self.ids = list(ids) if ids is not None else [str(k) for k in range(n)]
        self.since_s = np.full(n, np.nan)  # start of the current standstill outside a bay
        self.max_s = np.zeros(n)
        self.max_start_s = np.full(n, np.nan)  # when each vehicle's longest one began
        self._t_prev_s = 0.0

    def step(self, t_s: float, speed_mps, in_buffer) -> None:
        """Speeds at time t_s and whether each vehicle stands parked in a bay."""
        if not self.compiled:
            return self._step_numpy(t_s, speed_mps, in_buffer)
        from portsim.terminal import meter_kernel

        meter_kernel.standstill_step(float(t_s), float(self._t_prev_s), np.ascontiguousarray(speed_mps, dtype=float),
                                     np.ascontiguousarray(in_buffer, dtype=bool), self.speed_mps, self.since_s,
                                     self.max_s, self.max_start_s)
        self._t_prev_s = t_s

    def _step_numpy(self, t_s: float, speed_mps, in_buffer) -> None:
        """`step` in numpy: the reference of the kernel."""
        still = (np.abs(np.asarray(speed_mps, dtype=float)) < self.speed_mps) & ~np.asarray(in_buffer, dtype=bool)
        # a spell goes on (began before t_prev) or begins at t_prev (nan: none open); nan when not still
        self.since_s = np.where(still, np.fmin(self.since_s, self._t_prev_s), np.nan)
        lasted_s = t_s - self.since_s
        longer = lasted_s > self.max_s  # False where nan: not still
        self.max_s = np.where(longer, lasted_s, self.max_s)
        self.max_start_s = np.where(longer, self.since_s, self.max_start_s)
        self._t_prev_s = t_s

    def totals(self) -> dict[str, float]:
        """The longest standstill [s], the vehicle and when it began [s]."""
        if not self.max_s.size or not self.max_s.max() > 0.0:
            return {"max_standstill_outside_buffer_s": 0.0, "max_standstill_vehicle": "", "max_standstill_start_s": math.nan}
        k = int(np.argmax(self.max_s))
        return {"max_standstill_outside_buffer_s": float(self.max_s[k]), "max_standstill_vehicle": self.ids[k],
                "max_standstill_start_s": float(self.max_start_s[k])}


CARRIER_PREFIX = {"dual": "A", "single": "S"}  # vehicle ids: A01.. small AGVs, S01.. 15 m AGVs


def carrier_ids(fleet: str, n_agvs: int) -> list[str]:
    """The fleet's vehicle ids, A01, A02, ... (small AGVs) or S01, S02, ... (15 m AGVs)."""
    if n_agvs < 1:
        raise PortsimInputError(f"{fleet} fleet: n_agvs must be >= 1 (got {n_agvs})")
    width = max(2, len(str(n_agvs)))
    return [f"{CARRIER_PREFIX[fleet]}{i + 1:0{width}d}" for i in range(n_agvs)]


def depot_slots(net, points: Mapping[str, HandoverPoint], n: int, vehicle_length_m: float, spacing_m: float = 20.0,
                margin_m: float = 10.0, edges: Sequence[str] | None = None, fleet: str = "single") -> list[tuple[str, float]]:
    """n parking slots (edge id, front position [m]): along `edges` (default: every normal edge
    without a handover point, longest first, ties by id), every `spacing_m`, `margin_m` free at
    both ends, taken round-robin over the edges so the fleet is spread out."""
    if edges is None:
        busy = {p.edge_id for p in points.values()}
        cand = [e for e in net.getEdges(withInternal=False) if e.getID() not in busy]
        cand.sort(key=lambda e: (-e.getLength(), e.getID()))
        edges = [e.getID() for e in cand]
    per_edge: list[list[tuple[str, float]]] = []
    for eid in edges:
        length = net.getEdge(eid).getLength()
        pos = margin_m + vehicle_length_m
        row = []
        while pos <= length - margin_m + 1e-9:
            row.append((eid, round(pos, 3)))
            pos += spacing_m
        if row:
            per_edge.append(row)
    slots: list[tuple[str, float]] = []
    k = 0
    while len(slots) < n and any(k < len(r) for r in per_edge):
        slots += [r[k] for r in per_edge if k < len(r)]
        k += 1
    if len(slots) < n:
        raise DepotFull(fleet, n, f"{len(slots)} slots of {spacing_m:g} m on {len(per_edge)} edges without a handover "
                                  "point", len(slots))
    return slots[:n]


class DepotFull(PortsimInputError):
    """More AGVs than a generated depot has slots; `room` says what it has, `slots` how many."""

    def __init__(self, fleet: str, n: int, room: str, slots: int):
        super().__init__(f"{fleet} fleet: {n} AGVs do not fit in the depot ({room})")
        self.room, self.slots = room, slots


def fleet_parking(stretches: Sequence[BufferStretch], net, points: Mapping[str, HandoverPoint], n: int,
                  vehicle_length_m: float, fleet: str) -> list[tuple[str, float]]:
    """Where a fleet of n vehicles parks: every bay of the network's `[[buffer]]` stretches cut at
    the vehicle's length (`buffer_bays`; the caller checks there are n), or, on a network without
    stretches, n generated depot slots (`depot_slots`; DepotFull when there are fewer)."""
    if stretches:
        return buffer_bays(stretches, vehicle_length_m)
    return depot_slots(net, points, n, vehicle_length_m, fleet=fleet)
