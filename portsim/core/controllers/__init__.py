"""Tracking controllers behind one interface: the paper's SMC (Con1), incremental PID (Con2) and
the rate-aware controller ("rac").

Every controller is a pure function of explicit arrays: it maps the tracking error of N AGVs
against their references, the reference rates and the context (the AGV's own rates, the
reference's course offset and speed) plus its own state array (N, k) to commanded
(speed, yaw rate) and the next state. Gains and actuator limits are packed once into a flat
parameter vector (`Law.params(gains, limits, dt)`), the same way for every controller and every
caller, so the rac on the network gets the scenario's limits exactly as the paper simulation's
does. The actuator limits themselves are applied afterwards (`portsim.core.control`).
A controller never sees poses or SUMO, so the supervisor and the SUMO bridge do not care which
one runs. Each has a compiled twin in `portsim.core.kernel`, selected by `Law.code`.

Paper symbols (Zhang et al. 2025, Sec. 4), mapped once:

    x_e, y_e, theta_e    -> x_e, y_e, theta_e (body frame, Eq. 9; `TrackingError`)
    v_vf, omega_vf       -> speed_ref_mps, omega_ref_radps (the reference's rates)
    v_f, omega_f         -> the returned speed_cmd_mps, omega_cmd_radps
    s1, s2               -> sliding surfaces: s1 = theta_e + atan(v_vf y_e), s2 = x_e (Eq. 11)
    eps_i, xi_i, k_i     -> SmcGains.eps1/eps2, .xi1/.xi2, .k1/.k2 of the reaching law
                            s_i' = -eps_i s_i / (|s_i| + xi_i) - k_i s_i (Eq. 13)
    Kp, Ki, Kd (v, omega)-> PidGains.kp_long/ki_long/kd_long and kp_lat/ki_lat/kd_lat (Con2)
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Protocol

import numpy as np

from portsim.core.controllers import pid, rac, smc
from portsim.core.controllers.pid import PidGains
from portsim.core.controllers.rac import RacGains
from portsim.core.controllers.smc import SmcGains, lyapunov, sliding_surfaces
from portsim.core.formation import TrackingError
from portsim.core.kinematics import ActuatorLimits, limits_array
from portsim.core.noise import NoiseConfig


class ControlLaw(Protocol):
    """What every controller provides (one registry entry each)."""

    name: str
    code: int  # selects the compiled twin in `portsim.core.kernel`
    gains_type: type

    def params(self, gains, limits_arr: np.ndarray, dt_s: float) -> np.ndarray: ...

    def state_size(self, params: np.ndarray) -> int: ...

    def command(self, params, state, x_e, y_e, theta_e, speed_ref_mps, omega_ref_radps, speed_mps, omega_radps,
                course_offset_rad, course_speed_mps, dt_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class Law:
    name: str
    code: int
    gains_type: type
    params: Callable
    state_size: Callable
    command: Callable
    uses_actuator_delay: bool = False  # the law predicts over the actuator delay (gets delay_s from the scenario)
    # the formation mode a scenario that names none runs it in: the paper's laws on the paper's rigid
    # geometry (Eq. 7); the rac docks on the leader's path (on the rigid geometry no follower holds a
    # turn under the printed limit, docs/paper.md)
    formation_mode: str = "rigid"
    # [s] the error-filter time constant (gains key filter_s) a scenario with localisation noise gets when
    # its gains do not set one (0: the law has no filter)
    noise_filter_s: float = 0.0
    # the law estimates the side-slip drift (gets its model from the scenario's [noise]: `rac` section 5)
    observes_drift: bool = False
    # the state column of a unit's load lever (`rac` section 6), or None: the law steers its control point only
    lever_column: Callable | None = None


CODE_SMC, CODE_PID, CODE_RAC = 0, 1, 2
REGISTRY: dict[str, Law] = {
    "smc": Law("smc", CODE_SMC, SmcGains, smc.params, smc.state_size, smc.command),
    "pid": Law("pid", CODE_PID, PidGains, pid.params, pid.state_size, pid.command),
    "rac": Law("rac", CODE_RAC, RacGains, rac.params, rac.state_size, rac.command, uses_actuator_delay=True,
               formation_mode="path", noise_filter_s=rac.NOISE_FILTER_S, observes_drift=True,
               lever_column=rac.lever_column),
}
CONTROLLER_NAMES = tuple(REGISTRY)


@dataclass(frozen=True)
class Controller:
    """A law with its parameter vector: `init_state(n)` and `command(state, ...)` are pure."""

    law: Law
    params: np.ndarray
    gains: object

    @property
    def name(self) -> str:
        return self.law.name

    @property
    def code(self) -> int:
        return self.law.code

    def init_state(self, n_agents: int) -> np.ndarray:
        return np.zeros((n_agents, self.law.state_size(self.params)))

    def set_lever(self, state: np.ndarray, units, lever_m: float) -> None:
        """Set the load lever [m] of `units` in `state` (a law without one ignores it)."""
        if self.law.lever_column is not None:
            state[units, self.law.lever_column(self.params)] = lever_m

    def command(self, state, err: TrackingError, speed_ref_mps, omega_ref_radps, dt_s: float, *, speed_mps,
                omega_radps, course_offset_rad=0.0, course_speed_mps=None):
        """(speed_cmd, omega_cmd, next state); course speed defaults to the reference speed."""
        course_speed = speed_ref_mps if course_speed_mps is None else course_speed_mps
        return self.law.command(self.params, state, err.x_e, err.y_e, err.theta_e, speed_ref_mps, omega_ref_radps,
                                speed_mps, omega_radps, course_offset_rad, course_speed, dt_s)


def make_controller(name: str, gains: dict | None = None, limits: ActuatorLimits | None = None, dt_s: float = 0.01,
                    actuator_delay_s: float = 0.0, measurement_noise: bool = False,
                    noise: NoiseConfig | None = None) -> Controller:
    """Controller by scenario name, its gains checked by its own gains type. `limits` (default
    `ActuatorLimits()`) reach every law the same way; a law that predicts over the actuator delay
    gets `actuator_delay_s` unless its gains set `delay_s` themselves; a law with an error filter
    gets its `Law.noise_filter_s` where the measurements are noisy (`measurement_noise`) unless its
    gains set `filter_s` themselves; a law that observes the drift gets the model of it from `noise` (the
    scenario's [noise]: gust std and correlation time, localisation noise) where the gust is on, for
    every key its gains do not set."""
    if name not in REGISTRY:
        raise ValueError(f"unknown controller {name!r} (known: {', '.join(CONTROLLER_NAMES)})")
    law = REGISTRY[name]
    g = law.gains_type(**(gains or {}))
    if law.uses_actuator_delay and actuator_delay_s > 0 and "delay_s" not in (gains or {}):
        g = replace(g, delay_s=actuator_delay_s)
    if law.noise_filter_s > 0 and measurement_noise and "filter_s" not in (gains or {}):
        g = replace(g, filter_s=law.noise_filter_s)
    if law.observes_drift and noise is not None and noise.gust_drift_std_rad > 0:
        model = {"drift_std_rad": noise.gust_drift_std_rad, "drift_tau_s": noise.gust_tau_s,
                 "position_std_m": noise.position_std_m, "heading_std_rad": noise.heading_std_rad}
        g = replace(g, **{k: v for k, v in model.items() if k not in (gains or {})})
    lim = limits_array(limits if limits is not None else ActuatorLimits())
    return Controller(law, law.params(g, lim, dt_s), g)


__all__ = ["ControlLaw", "Law", "Controller", "REGISTRY", "CONTROLLER_NAMES", "make_controller", "SmcGains",
           "PidGains", "RacGains", "sliding_surfaces", "lyapunov", "TrackingError"]
