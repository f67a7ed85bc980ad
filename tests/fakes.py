"""A stand-in for `portsim.sumo.bridge.SumoBridge` with the calls the co-simulation loop makes.

No SUMO: it keeps each vehicle's placed front-bumper pose and reports nothing collides and
every lane is empty. With it the loop (fleet control, traffic, the director) runs without SUMO,
so directors are tested on their own decisions.
"""
from __future__ import annotations

import numpy as np


class FakeBridge:
    def __init__(self):
        self.vehicles: dict[str, tuple[float, float, float]] = {}  # id -> front x, y, heading
        self.added: list[tuple[str, str]] = []  # (id, first edge) in order
        self.removed: list[str] = []
        self.steps = 0

    def add_vehicle(self, veh_id, type_id, route_edges, depart_pos_m=0.0, controlled=True, depart_lane="first"):
        if veh_id in self.vehicles:
            raise ValueError(f"{veh_id} added twice")
        self.vehicles[veh_id] = (np.nan, np.nan, np.nan)
        self.added.append((veh_id, route_edges[0]))

    def remove_vehicle(self, veh_id):
        del self.vehicles[veh_id]
        self.removed.append(veh_id)

    def place(self, veh_ids, front_x_m, front_y_m, heading_rad, edge_ids=None, lane_indices=None, speed_mps=None):
        for k, vid in enumerate(veh_ids):
            if vid not in self.vehicles:
                raise KeyError(f"{vid} placed but not in the (fake) network")
            self.vehicles[vid] = (float(front_x_m[k]), float(front_y_m[k]), float(heading_rad[k]))

    def step(self):
        self.steps += 1
        return self.steps * 0.1

    def collisions(self):
        return []

    def lane_occupancy(self, lane_ids=None):
        return {lane_id: 0.0 for lane_id in (lane_ids or [])}
