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

    def curvature_at(self, t_s):
        """Planned path curvature omega / v [1/m]; 0 where the plan stands still."""
        v = self.speed_at(t_s)
        w = self.omega_at(t_s)
        return np.where(np.abs(v) > 1e-9, w / np.where(np.abs(v) > 1e-9, v, 1.0), 0.0)
