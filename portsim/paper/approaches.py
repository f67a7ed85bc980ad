"""Generated docking approaches: a seeded family of leader plans ending at rest, each with the
follower's initial pose, for the rate-aware controller's docking study (`portsim docking-study`).

One approach: the pair cruises at `speed_mps` along a lead-in straight, turns `turn_rad` (signed,
left > 0; 0 for a straight approach) on an arc of `radius_m`, then runs a final straight of
`final_straight_m` (from the arc's end to the leader's stop) on whose last v^2 / (2 a) it
decelerates to rest at `decel_mps2`. The follower starts at the rigid formation pose (Eq. 7)
L_lvf behind the leader, shifted by `offset_along_m` / `offset_lat_m` and turned by
`offset_heading_rad`. Pure: the same seed gives the same approaches.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from portsim.core.formation import virtual_follower
from portsim.core.plans import LeaderPlan, Segment
from portsim.util import streams

# the family's ranges (issue 11)
RADIUS_M = (12.0, 40.0)
TURN_DEG = (30.0, 180.0)
SPEED_MPS = (2.0, 6.0)
FINAL_STRAIGHT_M = (5.0, 40.0)
DECEL_MPS2 = (0.5, 1.5)
OFFSET_POS_M = 0.5  # [m] largest initial position offset of the follower (either axis)
OFFSET_HEADING_RAD = 0.1  # [rad] largest initial heading offset
LEAD_IN_M = (15.0, 30.0)  # [m] straight before the turn (the follower removes its initial offset there)
STRAIGHT_SHARE = 0.2  # share of straight approaches (no turn)
SETTLE_S = 4.0  # [s] simulated after the leader's stop


@dataclass(frozen=True)
class Approach:
    index: int
    speed_mps: float  # [m/s] cruise
    decel_mps2: float  # [m/s^2] final deceleration (magnitude)
    lead_in_m: float  # [m]
    radius_m: float  # [m] inf for a straight approach
    turn_rad: float  # [rad] signed (left > 0), 0 for a straight approach
    final_straight_m: float  # [m] from the arc's end to the stop (>= the braking distance)
    offset_along_m: float  # [m] follower ahead (+) of its rigid formation pose
    offset_lat_m: float  # [m] follower left (+) of it
    offset_heading_rad: float  # [rad]

    @property
    def braking_m(self) -> float:
        """[m] v^2 / (2 a), the part of the final straight spent decelerating."""
        return self.speed_mps ** 2 / (2.0 * self.decel_mps2)

    @property
    def turning(self) -> bool:
        return self.turn_rad != 0.0

    def plan(self, speed_scale: float = 1.0, decel_scale: float = 1.0) -> LeaderPlan:
        """The leader's plan. speed_scale / decel_scale != 1: the same path driven at the speed and with
        the final deceleration scaled (so it stops further on or short of the nominal stop): a leader
        that does not do what the nominal plan says (the model-mismatch case)."""
        v, a = self.speed_mps * speed_scale, self.decel_mps2 * decel_scale
        segs = [Segment(self.lead_in_m / v)]
        if self.turning:
            omega = np.sign(self.turn_rad) * v / self.radius_m
            segs.append(Segment(abs(self.turn_rad / omega), omega_radps=float(omega)))
        cruise_m = self.final_straight_m - self.braking_m
        if cruise_m > 1e-9:
            segs.append(Segment(cruise_m / v))
        segs.append(Segment(v / a, accel_mps2=-a))
        return LeaderPlan(v, tuple(segs))

    def duration_s(self) -> float:
        return self.plan().end_s + SETTLE_S

    def leader_pose(self) -> tuple[float, float, float]:
        return (0.0, 0.0, 0.0)

    def follower_pose(self, spacing_m: float) -> tuple[float, float, float]:
        x, y, th = (float(v) for v in virtual_follower(0.0, 0.0, 0.0, spacing_m))
        c, s = np.cos(th), np.sin(th)
        return (x + c * self.offset_along_m - s * self.offset_lat_m, y + s * self.offset_along_m + c * self.offset_lat_m,
                th + self.offset_heading_rad)

    def row(self) -> dict:
        out = asdict(self)
        out["turn_deg"] = float(np.degrees(self.turn_rad))
        out["braking_m"] = self.braking_m
        return out


def generate_approaches(n: int, seed: int) -> list[Approach]:
    """n approaches drawn uniformly in the family's ranges (numpy default_rng(seed))."""
    rng = streams.rng(seed, streams.APPROACHES)
    out = []
    for i in range(n):
        v = rng.uniform(*SPEED_MPS)
        a = rng.uniform(*DECEL_MPS2)
        straight = rng.uniform() < STRAIGHT_SHARE
        radius = np.inf if straight else rng.uniform(*RADIUS_M)
        turn = 0.0 if straight else float(np.radians(rng.uniform(*TURN_DEG)) * rng.choice((-1.0, 1.0)))
        # the final straight holds the braking distance (at most 6^2 / (2 0.5) = 36 m < 40 m)
        final = rng.uniform(max(FINAL_STRAIGHT_M[0], v * v / (2.0 * a)), FINAL_STRAIGHT_M[1])
        out.append(Approach(
            index=i, speed_mps=float(v), decel_mps2=float(a), lead_in_m=float(rng.uniform(*LEAD_IN_M)),
            radius_m=float(radius), turn_rad=turn, final_straight_m=float(final),
            offset_along_m=float(rng.uniform(-OFFSET_POS_M, OFFSET_POS_M)),
            offset_lat_m=float(rng.uniform(-OFFSET_POS_M, OFFSET_POS_M)),
            offset_heading_rad=float(rng.uniform(-OFFSET_HEADING_RAD, OFFSET_HEADING_RAD))))
    return out
