"""Leader motion plans: piecewise-constant acceleration and yaw rate, as the paper states them
("accelerate at 0.7 m/s^2 for 10 s, cruise, turn at pi/20 rad/s, decelerate to a stop")."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Segment:
    duration_s: float  # [s]
    accel_mps2: float = 0.0  # [m/s^2] constant over the segment
    omega_radps: float = 0.0  # [rad/s] leader yaw rate over the segment


@dataclass(frozen=True)
class LeaderPlan:
    initial_speed_mps: float
    segments: tuple[Segment, ...]

    @property
    def end_s(self) -> float:
        return float(sum(s.duration_s for s in self.segments))

    def _edges(self):
        starts = np.concatenate([[0.0], np.cumsum([s.duration_s for s in self.segments])])
        speeds = [self.initial_speed_mps]
        for s in self.segments:
            speeds.append(speeds[-1] + s.accel_mps2 * s.duration_s)
        return starts, np.asarray(speeds)

    def segment_index(self, t_s):
        """Index of the segment active at t (len(segments) after the end)."""
        starts, _ = self._edges()
        return np.searchsorted(starts[1:], np.asarray(t_s, dtype=float), side="right")

    def speed_at(self, t_s):
        """Planned speed [m/s] at t; the final speed holds after the plan ends."""
        t = np.asarray(t_s, dtype=float)
        starts, speeds = self._edges()
        accel = np.array([s.accel_mps2 for s in self.segments] + [0.0])
        i = np.minimum(self.segment_index(t), len(self.segments))
        tau = t - starts[np.minimum(i, len(starts) - 1)]
        tau = np.where(i < len(self.segments), tau, 0.0)
        return speeds[i] + accel[i] * tau

    def omega_at(self, t_s):
        """Planned yaw rate [rad/s] at t; 0 after the end."""
        omega = np.array([s.omega_radps for s in self.segments] + [0.0])
        return omega[self.segment_index(t_s)]

    def at_speed(self, scale: float) -> "LeaderPlan":
        """The same path driven at `scale` times the speed (each segment's duration / scale, yaw rate and
        acceleration * scale and * scale^2), except its final deceleration to rest, kept at the plan's
        rate (from scale times the speed: it stops scale^2 as far on): a leader that runs off its plan's
        speed and brakes as planned."""
        starts, speeds = self._edges()
        final = len(self.segments) if abs(speeds[-1]) > 1e-9 else max(
            (i for i, sg in enumerate(self.segments) if sg.accel_mps2 < 0), default=len(self.segments))
        segs = []
        for i, sg in enumerate(self.segments):
            if i == final:
                segs.append(Segment(sg.duration_s * scale, sg.accel_mps2, sg.omega_radps))
            else:
                segs.append(Segment(sg.duration_s / scale, sg.accel_mps2 * scale * scale, sg.omega_radps * scale))
        return LeaderPlan(self.initial_speed_mps * scale, tuple(segs))

    def curvature_at(self, t_s):
        """Planned path curvature omega / v [1/m]; 0 where the plan stands still."""
        v = self.speed_at(t_s)
        w = self.omega_at(t_s)
        return np.where(np.abs(v) > 1e-9, w / np.where(np.abs(v) > 1e-9, v, 1.0), 0.0)


def shape_yaw_rate(omega_radps, dt_s: float, yaw_accel_max_radps2: float) -> np.ndarray:
    """A plan's yaw rate tabulated in time (K, M) (or (K,)), made feasible for an angular-acceleration
    limit: the centred moving average over T = (max - min) / yaw_accel_max of each column. Its slope
    (f(t + T/2) - f(t - T/2)) / T never exceeds the limit, and each step becomes a linear ramp
    centred on it, so the heading turned is unchanged (the plan is known ahead, so the ramp can start
    before the step: a clothoid-like entry and exit in time). Identity for an infinite limit."""
    w = np.asarray(omega_radps, float)
    if not np.isfinite(yaw_accel_max_radps2):
        return w.copy()
    flat = w.reshape(len(w), -1)
    out = np.empty_like(flat)
    for j in range(flat.shape[1]):
        col = flat[:, j]
        n = int(np.ceil((col.max() - col.min()) / (yaw_accel_max_radps2 * dt_s)))
        if n < 1:
            out[:, j] = col
            continue
        # window of n + 1 samples with half weights at its two ends: exactly T = n dt wide
        pad = n // 2 + 1
        padded = np.concatenate([np.full(pad, col[0]), col, np.full(pad, col[-1])])
        kern = np.ones(n + 1)
        kern[0] = kern[-1] = 0.5
        out[:, j] = np.convolve(padded, kern / n, mode="same")[pad:pad + len(col)]
    return out.reshape(w.shape)


# The default shaping rule: a plan's yaw rate changes at no more than this share of the angular-acceleration
# limit (the smaller of the AGVs' that drive it). Half: the rac's psi loop plans with the other half
# (`RacGains.ang_accel_frac` = 0.5), so a leader on the shaped plan never needs more than its limit.
REFERENCE_YAW_ACCEL_SHARE = 0.5


def default_reference_yaw_accel(*ang_accel_max_radps2: float) -> float:
    """[rad/s^2] the yaw acceleration a plan is shaped to when the scenario does not say:
    REFERENCE_YAW_ACCEL_SHARE x the smallest of the given angular-acceleration limits (inf when
    every limit is inf: no shaping)."""
    return REFERENCE_YAW_ACCEL_SHARE * float(min(ang_accel_max_radps2))
