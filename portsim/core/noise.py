"""Localisation noise, actuator delay and weather (the `[noise]` section), pure numpy.

What the controllers see: the measured pose, the true one plus Gaussian noise (std
`position_std_m` on x and on y, `heading_std_rad` on the heading), a fresh draw every control
period. What the plant does: the actuators' rates (after the delay line and the limits) move the
true pose disturbed (`kinematics.integrate_plant`): speed (1 + `speed_bias`) v, yaw rate
`yaw_rate_factor` w (a wet road: 0.9 = 10% less yaw than commanded), and a gust: its side force
on the vehicle and box makes the tyres run at a drift angle g, so the vehicle moves sideways at
(1 + bias) v g (a lateral velocity that vanishes at rest, where the tyres hold; at 6 m/s, 0.3 deg
is 31 mm/s). g is an Ornstein-Uhlenbeck process of std `gust_drift_std_rad` and correlation time
`gust_tau_s`: exact discretisation g' = a g + sqrt(1 - a^2) sigma xi, a = exp(-dt / tau), started
from its stationary law, so it is zero-mean with std sigma at every step.

Every draw is made here, with numpy generators seeded by (scenario seed, stream, kind), outside
the compiled kernel: the kernel and its numpy reference are handed the same draws, and the same
seed gives the same draws.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_KIND_POSE, _KIND_GUST = 0, 1


@dataclass(frozen=True)
class NoiseConfig:
    """The disturbances of one scenario (defaults: none)."""

    position_std_m: float = 0.0  # [m] localisation noise, each of x and y
    heading_std_rad: float = 0.0  # [rad] localisation noise of the heading
    delay_s: float = 0.0  # [s] commands reach the actuators this late
    speed_bias: float = 0.0  # achieved speed = (1 + bias) x the actuator's (0.02: 2% fast)
    gust_drift_std_rad: float = 0.0  # [rad] std of the drift angle a gust's side force causes
    gust_tau_s: float = 2.0  # [s] its correlation time
    yaw_rate_factor: float = 1.0  # achieved / commanded yaw rate (wet-road slip; 1 = dry)

    def __post_init__(self):
        for k in ("position_std_m", "heading_std_rad", "delay_s", "gust_drift_std_rad"):
            if not getattr(self, k) >= 0:
                raise ValueError(f"{k} must be >= 0")
        if not self.gust_tau_s > 0:
            raise ValueError("gust_tau_s must be > 0")
        if not -1 < self.speed_bias < 1:
            raise ValueError("speed_bias must be in (-1, 1)")
        if not 0 < self.yaw_rate_factor <= 1:
            raise ValueError("yaw_rate_factor must be in (0, 1]")

    @property
    def sensing(self) -> bool:
        """The measured pose differs from the true one."""
        return self.position_std_m > 0 or self.heading_std_rad > 0

    @property
    def plant(self) -> tuple[float, float]:
        """(speed factor, yaw-rate factor) of the plant."""
        return 1.0 + self.speed_bias, self.yaw_rate_factor

    def delay_steps(self, dt_s: float) -> int:
        """The delay in control periods (it must be a whole number of them)."""
        n = self.delay_s / dt_s
        if abs(n - round(n)) > 1e-9:
            raise ValueError(f"delay_s ({self.delay_s}) must be a multiple of the control period ({dt_s})")
        return int(round(n))


def gust_coefficient(dt_s: float, tau_s: float) -> float:
    """a = exp(-dt / tau): the OU process' correlation over one period."""
    return math.exp(-dt_s / tau_s)


class NoiseSource:
    """The draws for n AGVs: pose noise and the gust, each from its own generator (key..., kind)
    with key = (seed, stream) or (seed, stream, index), so switching the gust on or off leaves the
    pose draws as they were."""

    def __init__(self, cfg: NoiseConfig, n: int, key: tuple[int, ...], dt_s: float):
        self.cfg, self.n, self.dt_s = cfg, n, dt_s
        self._pose_rng = np.random.default_rng([*key, _KIND_POSE])
        self._gust_rng = np.random.default_rng([*key, _KIND_GUST])
        self._a = gust_coefficient(dt_s, cfg.gust_tau_s)
        self.gust_rad = cfg.gust_drift_std_rad * self._gust_rng.standard_normal(n) if cfg.gust_drift_std_rad > 0 else np.zeros(n)

    def pose(self, n_steps: int) -> np.ndarray:
        """(n_steps, n, 3): x, y [m] and heading [rad] to add to the true pose; (0, n, 3) when noise-free."""
        c = self.cfg
        if not c.sensing:
            return np.zeros((0, self.n, 3))
        draw = self._pose_rng.standard_normal((n_steps, self.n, 3))
        return draw * np.array([c.position_std_m, c.position_std_m, c.heading_std_rad])

    def gust(self, n_steps: int) -> np.ndarray:
        """(n_steps, n) the gust's drift angle [rad] of each period (the process runs on between calls);
        (0, n) when calm."""
        c = self.cfg
        if not c.gust_drift_std_rad > 0:
            return np.zeros((0, self.n))
        a = self._a
        xi = self._gust_rng.standard_normal((n_steps, self.n)) * (math.sqrt(1.0 - a * a) * c.gust_drift_std_rad)
        out = np.empty((n_steps, self.n))
        g = self.gust_rad
        for k in range(n_steps):
            out[k] = g
            g = a * g + xi[k]
        self.gust_rad = g
        return out
