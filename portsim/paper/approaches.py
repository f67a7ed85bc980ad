"""Generated docking approaches: a seeded family of leader plans ending at rest, each with the
follower's initial pose, for the rate-aware controller's docking study (`portsim docking-study`).

One approach: the pair cruises at `speed_mps` along a lead-in straight, optionally turns a first
arc (`first_turn_rad` on `first_radius_m`) and runs `gap_m` of straight, turns `turn_rad` (signed,
left > 0; 0 for a straight approach) on an arc of `radius_m`, then runs a final straight of
`final_straight_m` (from the arc's end to the leader's stop) on whose last v^2 / (2 a) it
decelerates to rest at `decel_mps2`. Kinds (`kind`): "straight", "turn" (one arc), "s-bend" (two
arcs of opposite sign, no straight between: the yaw rate reverses), "turns-same" and
"turns-opposite" (two arcs with a straight between, of equal / opposite sign). The follower starts at the rigid formation pose (Eq. 7)
L_lvf behind the leader, shifted by `offset_along_m` / `offset_lat_m` and turned by
`offset_heading_rad`. Pure: the same seed gives the same approaches.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from portsim.core.formation import virtual_follower
from portsim.core.plans import LeaderPlan, Segment
from portsim.util import streams

# the family's ranges (issue 11; issue 19: two-arc kinds, speeds from 1 m/s)
RADIUS_M = (12.0, 40.0)
TURN_DEG = (30.0, 180.0)  # a single turn
TURN2_DEG = (20.0, 90.0)  # each arc of a two-arc approach
GAP_M = (3.0, 20.0)  # [m] straight between the two arcs of "turns-same" / "turns-opposite"
SPEED_MPS = (1.0, 6.0)
FINAL_STRAIGHT_M = (5.0, 40.0)
DECEL_MPS2 = (0.5, 1.5)
OFFSET_POS_M = 0.5  # [m] largest initial position offset of the follower (either axis)
OFFSET_HEADING_RAD = 0.1  # [rad] largest initial heading offset
LEAD_IN_M = (15.0, 30.0)  # [m] straight before the turn (the follower removes its initial offset there)
KINDS = ("straight", "turn", "s-bend", "turns-same", "turns-opposite")
KIND_SHARES = (0.15, 0.35, 0.2, 0.15, 0.15)
STRAIGHT_SHARE = KIND_SHARES[0]  # share of straight approaches (no turn)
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
    kind: str = "turn"  # one of KINDS ("straight" where turn_rad == 0)
    first_turn_rad: float = 0.0  # [rad] signed, the first of two arcs (0: one arc or none)
    first_radius_m: float = np.inf  # [m]
    gap_m: float = 0.0  # [m] straight between the two arcs

    @property
    def braking_m(self) -> float:
        """[m] v^2 / (2 a), the part of the final straight spent decelerating."""
        return self.speed_mps ** 2 / (2.0 * self.decel_mps2)

    @property
    def turning(self) -> bool:
        return self.turn_rad != 0.0

    @property
    def arcs(self) -> tuple[tuple[float, float], ...]:
        """(turn_rad, radius_m) of each arc, in driving order."""
        out = ((self.first_turn_rad, self.first_radius_m),) if self.first_turn_rad else ()
        return out + (((self.turn_rad, self.radius_m),) if self.turning else ())

    @property
    def min_radius_m(self) -> float:
        return min((r for _, r in self.arcs), default=np.inf)

    @property
    def total_turn_rad(self) -> float:
        return float(sum(t for t, _ in self.arcs))

    def plan(self, speed_scale: float = 1.0, decel_scale: float = 1.0) -> LeaderPlan:
        """The leader's plan. speed_scale / decel_scale != 1: the same path driven at the speed and with
        the final deceleration scaled (so it stops further on or short of the nominal stop): a leader
        that does not do what the nominal plan says (the model-mismatch case)."""
        v, a = self.speed_mps * speed_scale, self.decel_mps2 * decel_scale
        segs = [Segment(self.lead_in_m / v)]
        for k, (turn, radius) in enumerate(self.arcs):
            if k == 1 and self.gap_m > 0:
                segs.append(Segment(self.gap_m / v))
            omega = np.sign(turn) * v / radius
            segs.append(Segment(abs(turn / omega), omega_radps=float(omega)))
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
        out["total_turn_deg"] = float(np.degrees(self.total_turn_rad))
        out["min_radius_m"] = self.min_radius_m
        out["braking_m"] = self.braking_m
        return out


def _turn(rng, deg_range) -> float:
    return float(np.radians(rng.uniform(*deg_range)) * rng.choice((-1.0, 1.0)))


def generate_approaches(n: int, seed: int) -> list[Approach]:
    """n approaches drawn uniformly in the family's ranges (`portsim.util.streams.APPROACHES`), the
    kind with KIND_SHARES."""
    rng = streams.rng(seed, streams.APPROACHES)
    out = []
    for i in range(n):
        v = rng.uniform(*SPEED_MPS)
        a = rng.uniform(*DECEL_MPS2)
        kind = KINDS[rng.choice(len(KINDS), p=KIND_SHARES)]
        first_turn, first_radius, gap = 0.0, np.inf, 0.0
        if kind == "straight":
            radius, turn = np.inf, 0.0
        elif kind == "turn":
            radius, turn = rng.uniform(*RADIUS_M), _turn(rng, TURN_DEG)
        else:
            first_radius, first_turn = rng.uniform(*RADIUS_M), _turn(rng, TURN2_DEG)
            radius, turn = rng.uniform(*RADIUS_M), _turn(rng, TURN2_DEG)
            turn = abs(turn) * (np.sign(first_turn) if kind == "turns-same" else -np.sign(first_turn))
            gap = 0.0 if kind == "s-bend" else rng.uniform(*GAP_M)
        # the final straight holds the braking distance (at most 6^2 / (2 0.5) = 36 m < 40 m)
        final = rng.uniform(max(FINAL_STRAIGHT_M[0], v * v / (2.0 * a)), FINAL_STRAIGHT_M[1])
        out.append(Approach(
            index=i, speed_mps=float(v), decel_mps2=float(a), lead_in_m=float(rng.uniform(*LEAD_IN_M)),
            radius_m=float(radius), turn_rad=float(turn), final_straight_m=float(final),
            offset_along_m=float(rng.uniform(-OFFSET_POS_M, OFFSET_POS_M)),
            offset_lat_m=float(rng.uniform(-OFFSET_POS_M, OFFSET_POS_M)),
            offset_heading_rad=float(rng.uniform(-OFFSET_HEADING_RAD, OFFSET_HEADING_RAD)),
            kind=kind, first_turn_rad=float(first_turn), first_radius_m=float(first_radius), gap_m=float(gap)))
    return out
