"""Tracking controllers behind one interface: the paper's SMC (Con1) and incremental PID (Con2).

Every controller maps the tracking error of N AGVs against their references to commanded
(speed, yaw rate); the actuator limits are applied afterwards by `portsim.core.kinematics`.
A controller never sees poses or SUMO, so the supervisor and the SUMO bridge do not care which
one runs.

Paper symbols (Zhang et al. 2025, Sec. 4), mapped once:

    x_e, y_e, theta_e    -> TrackingError.x_e, .y_e, .theta_e (body frame, Eq. 9)
    v_vf, omega_vf       -> speed_ref_mps, omega_ref_radps (the reference's rates)
    v_f, omega_f         -> the returned speed_cmd_mps, omega_cmd_radps
    s1, s2               -> sliding surfaces: s1 = theta_e + atan(v_vf y_e), s2 = x_e (Eq. 11)
    eps_i, xi_i, k_i     -> SmcGains.eps1/eps2, .xi1/.xi2, .k1/.k2 of the reaching law
                            s_i' = -eps_i s_i / (|s_i| + xi_i) - k_i s_i (Eq. 13)
    Kp, Ki, Kd (v, omega)-> PidGains.kp_long/ki_long/kd_long and kp_lat/ki_lat/kd_lat (Con2)
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from portsim.core.controllers.pid import IncrementalPidController, PidGains
from portsim.core.controllers.rac import RacGains, RateAwareController
from portsim.core.controllers.smc import SlidingModeController, SmcGains, lyapunov, sliding_surfaces
from portsim.core.formation import TrackingError


class TrackingController(Protocol):
    name: str

    def reset(self, n_agents: int) -> None: ...

    def command(self, err: TrackingError, speed_ref_mps, omega_ref_radps, dt_s: float) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class ControllerEntry:
    """One registered controller: its gains type and how to build it from gains and limits."""

    gains_type: type
    build: Callable  # (gains, limits) -> TrackingController


REGISTRY: dict[str, ControllerEntry] = {
    "smc": ControllerEntry(SmcGains, lambda gains, limits: SlidingModeController(gains)),
    "pid": ControllerEntry(PidGains, lambda gains, limits: IncrementalPidController(gains)),
    "rac": ControllerEntry(RacGains, lambda gains, limits: RateAwareController(gains, limits)),
}
CONTROLLER_NAMES = tuple(REGISTRY)


def make_controller(name: str, gains: dict | None = None, limits=None) -> TrackingController:
    """Controller by scenario name. `limits` (ActuatorLimits) is used by controllers that plan
    with the actuator limits (the rate-aware "rac"); the paper's SMC and PID ignore it."""
    if name not in REGISTRY:
        raise ValueError(f"unknown controller {name!r} (known: {', '.join(CONTROLLER_NAMES)})")
    entry = REGISTRY[name]
    return entry.build(entry.gains_type(**(gains or {})), limits)


__all__ = ["TrackingController", "REGISTRY", "CONTROLLER_NAMES", "make_controller", "SmcGains", "PidGains", "RacGains",
           "SlidingModeController", "IncrementalPidController", "RateAwareController", "sliding_surfaces", "lyapunov",
           "TrackingError"]
