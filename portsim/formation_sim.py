"""Closed-loop simulation of leader-follower pairs: plan -> supervisor -> controllers -> kinematics.

Per control period (100 Hz by default), for M pairs at once:
1. the supervisor reads the follower's error and sets the virtual leader's acceleration and yaw rate;
2. the leader tracks the virtual leader (its control point: the front axle);
3. the follower tracks the virtual follower P_vf built from the leader's pose (Eq. 7), with the
   leader's rates of this period as reference rates (its control point: the rear axle);
4. actuator limits, frozen actuators (injected faults), exact arc integration.

No SUMO here; `run()` returns a `FormationResult` of arrays, `to_frame()` gives a table.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from portsim.controllers import TrackingController, make_controller, sliding_surfaces
from portsim.formation import tracking_error, virtual_follower
from portsim.geometry import body_corners, polygon_clearance
from portsim.kinematics import ActuatorLimits, AgvState, integrate_pose, limit_commands
from portsim.plans import LeaderPlan
from portsim.supervisor import Mode, SupervisorConfig, supervise


@dataclass(frozen=True)
class BodyGeometry:
    wheelbase_m: float = 5.0  # [m]
    front_overhang_m: float = 0.6  # [m]
    rear_overhang_m: float = 0.6  # [m]
    width_m: float = 2.5  # [m]

    @property
    def length_m(self) -> float:
        return self.wheelbase_m + self.front_overhang_m + self.rear_overhang_m

    def leader_extents(self):
        """(rear, front) reach of the body from the leader's control point (front axle)."""
        return self.wheelbase_m + self.rear_overhang_m, self.front_overhang_m

    def follower_extents(self):
        """(rear, front) reach of the body from the follower's control point (rear axle)."""
        return self.rear_overhang_m, self.wheelbase_m + self.front_overhang_m


@dataclass(frozen=True)
class Fault:
    agent: str  # "leader" or "follower"
    start_s: float
    end_s: float
    reported: bool = False  # True: the AGV tells the supervisor (-> both stop)


@dataclass(frozen=True)
class PairConfig:
    """Everything one formation run needs (built from a scenario file)."""

    leader_pose: tuple[float, float, float]  # control point (x m, y m, theta rad)
    follower_pose: tuple[float, float, float]
    plan: LeaderPlan
    spacing_m: float = 12.2  # [m] L_lvf
    leader_speed_mps: float = 0.0
    follower_speed_mps: float = 0.0
    leader_limits: ActuatorLimits = field(default_factory=ActuatorLimits)
    follower_limits: ActuatorLimits = field(default_factory=ActuatorLimits)
    body: BodyGeometry = field(default_factory=BodyGeometry)
    controller: str = "smc"
    gains: dict = field(default_factory=dict)
    supervisor: SupervisorConfig = field(default_factory=lambda: SupervisorConfig(feedback=False))
    faults: tuple[Fault, ...] = ()
    dt_s: float = 0.01
    duration_s: float = 30.0


@dataclass
class FormationResult:
    """Time series of M pairs: arrays of shape (K+1, M), rates held over [t_k, t_k+1)."""

    config: PairConfig
    series: dict[str, np.ndarray]

    @property
    def t_s(self) -> np.ndarray:
        return self.series["t_s"]

    def __getitem__(self, key: str) -> np.ndarray:
        return self.series[key]

    def to_frame(self, pair: int = 0) -> pd.DataFrame:
        cols = {"t_s": self.t_s}
        for key, arr in self.series.items():
            if key != "t_s":
                cols[key] = arr[:, pair]
        return pd.DataFrame(cols)

    def clearance_m(self) -> np.ndarray:
        """Smallest gap between the two body outlines at every sample, (K+1, M); < 0 = overlap."""
        b = self.config.body
        lr, lf = b.leader_extents()
        fr, ff = b.follower_extents()
        lead = body_corners(self["leader_x_m"], self["leader_y_m"], self["leader_theta_rad"], lr, lf, b.width_m)
        foll = body_corners(self["follower_x_m"], self["follower_y_m"], self["follower_theta_rad"], fr, ff, b.width_m)
        return polygon_clearance(lead, foll)


class PairSimulation:
    """M pairs sharing one configuration (initial poses may differ per pair)."""

    def __init__(self, config: PairConfig, n_pairs: int = 1, leader0: AgvState | None = None, follower0: AgvState | None = None):
        self.cfg = config
        self.m = n_pairs
        c = config
        self.leader = leader0.copy() if leader0 is not None else AgvState(
            np.full(n_pairs, c.leader_pose[0]), np.full(n_pairs, c.leader_pose[1]), np.full(n_pairs, c.leader_pose[2]),
            np.full(n_pairs, c.leader_speed_mps))
        self.follower = follower0.copy() if follower0 is not None else AgvState(
            np.full(n_pairs, c.follower_pose[0]), np.full(n_pairs, c.follower_pose[1]), np.full(n_pairs, c.follower_pose[2]),
            np.full(n_pairs, c.follower_speed_mps))
        # the virtual leader starts where the leader is, at the plan's initial speed
        self.vl = AgvState(self.leader.x_m, self.leader.y_m, self.leader.theta_rad, np.full(n_pairs, c.plan.initial_speed_mps))
        self.leader_ctrl: TrackingController = make_controller(c.controller, c.gains)
        self.follower_ctrl: TrackingController = make_controller(c.controller, c.gains)
        self.leader_ctrl.reset(n_pairs)
        self.follower_ctrl.reset(n_pairs)
        self.latched_stop = np.zeros(n_pairs, dtype=bool)
        self.mode = np.zeros(n_pairs, dtype=np.int8)
        self.k = 0
        # the plan depends on time only: tabulate it once per step (and one past the end)
        n = int(round(c.duration_s / c.dt_s)) + 2
        t_grid = np.arange(n + 1) * c.dt_s
        self._plan_speed = c.plan.speed_at(t_grid)
        self._plan_omega = c.plan.omega_at(t_grid)

    @property
    def t_s(self) -> float:
        return self.k * self.cfg.dt_s

    def _faults(self, t_s: float):
        frozen_l = np.zeros(self.m, dtype=bool)
        frozen_f = np.zeros(self.m, dtype=bool)
        reported = np.zeros(self.m, dtype=bool)
        for f in self.cfg.faults:
            if f.start_s <= t_s < f.end_s:
                if f.agent == "leader":
                    frozen_l[:] = True
                else:
                    frozen_f[:] = True
                reported[:] |= f.reported
        return frozen_l, frozen_f, reported

    def _apply_faults(self, frozen, state: AgvState, speed_mps, omega_radps):
        """Frozen actuators hold their rates. Once a fault is reported (latched stop), both AGVs
        brake at the supervisor's stop deceleration along their current path curvature: the
        healthy one on command, the faulty one by its own fail-safe brake."""
        speed = np.where(frozen, state.speed_mps, speed_mps)
        omega = np.where(frozen, state.omega_radps, omega_radps)
        stop = self.latched_stop
        if stop.any():
            braked = np.maximum(state.speed_mps - self.cfg.supervisor.stop_decel_mps2 * self.cfg.dt_s, 0.0)
            moving = state.speed_mps > 1e-12
            curvature = np.where(moving, state.omega_radps / np.where(moving, state.speed_mps, 1.0), 0.0)
            speed = np.where(stop, braked, speed)
            omega = np.where(stop, braked * curvature, omega)
        return speed, omega

    def step(self) -> dict[str, np.ndarray]:
        """Advance one control period; returns what held over it (for logging)."""
        c, dt, t = self.cfg, self.cfg.dt_s, self.t_s
        L, F, VL = self.leader, self.follower, self.vl
        xvf, yvf, thvf = virtual_follower(L.x_m, L.y_m, L.theta_rad, c.spacing_m)
        err_l = tracking_error(VL.x_m, VL.y_m, VL.theta_rad, L.x_m, L.y_m, L.theta_rad)
        err_f = tracking_error(xvf, yvf, thvf, F.x_m, F.y_m, F.theta_rad)
        frozen_l, frozen_f, reported = self._faults(t)

        k = min(self.k, len(self._plan_speed) - 2)
        accel_vl, omega_vl, self.mode, self.latched_stop = supervise(
            c.supervisor, err_f.x_e, err_f.y_e, err_f.theta_e, VL.speed_mps, self._plan_speed[k], self._plan_speed[k + 1],
            self._plan_omega[k], reported, self.latched_stop, dt)
        speed_vl = VL.speed_mps + 0.5 * accel_vl * dt  # midpoint: exact for constant acceleration

        v_cmd, w_cmd = self.leader_ctrl.command(err_l, speed_vl, omega_vl, dt)
        v_l, w_l = limit_commands(v_cmd, w_cmd, L.speed_mps, L.omega_radps, c.leader_limits, dt)
        v_l, w_l = self._apply_faults(frozen_l, L, v_l, w_l)

        v_cmd, w_cmd = self.follower_ctrl.command(err_f, v_l, w_l, dt)
        v_f, w_f = limit_commands(v_cmd, w_cmd, F.speed_mps, F.omega_radps, c.follower_limits, dt)
        v_f, w_f = self._apply_faults(frozen_f, F, v_f, w_f)

        held = {
            "x_e_m": err_f.x_e, "y_e_m": err_f.y_e, "theta_e_rad": err_f.theta_e,
            "leader_x_e_m": err_l.x_e, "leader_y_e_m": err_l.y_e, "leader_theta_e_rad": err_l.theta_e,
            "leader_x_m": L.x_m, "leader_y_m": L.y_m, "leader_theta_rad": L.theta_rad,
            "follower_x_m": F.x_m, "follower_y_m": F.y_m, "follower_theta_rad": F.theta_rad,
            "vl_x_m": VL.x_m, "vl_y_m": VL.y_m, "vl_theta_rad": VL.theta_rad,
            "leader_v_mps": v_l, "leader_omega_radps": w_l, "follower_v_mps": v_f, "follower_omega_radps": w_f,
            "vl_v_mps": speed_vl, "vl_omega_radps": omega_vl, "mode": self.mode,
            "v_ref_follower_mps": v_l,
        }
        self.leader = AgvState.raw(*integrate_pose(L.x_m, L.y_m, L.theta_rad, v_l, w_l, dt), v_l, w_l)
        self.follower = AgvState.raw(*integrate_pose(F.x_m, F.y_m, F.theta_rad, v_f, w_f, dt), v_f, w_f)
        self.vl = AgvState.raw(*integrate_pose(VL.x_m, VL.y_m, VL.theta_rad, speed_vl, omega_vl, dt),
                               VL.speed_mps + accel_vl * dt, np.broadcast_to(omega_vl, VL.x_m.shape))
        if self.latched_stop.any():
            # after a reported fault the pair parks where the leader stops: its reference sits on it
            stop = self.latched_stop
            for name in ("x_m", "y_m", "theta_rad", "speed_mps", "omega_radps"):
                setattr(self.vl, name, np.where(stop, getattr(self.leader, name), getattr(self.vl, name)))
        self.k += 1
        return held

    def run(self) -> FormationResult:
        n_steps = int(round(self.cfg.duration_s / self.cfg.dt_s))
        rows = []
        times = []
        for _ in range(n_steps):
            times.append(self.t_s)
            rows.append(self.step())
        # the final sample: pose at the end, last rates held
        last = dict(rows[-1])
        L, F, VL = self.leader, self.follower, self.vl
        xvf, yvf, thvf = virtual_follower(L.x_m, L.y_m, L.theta_rad, self.cfg.spacing_m)
        err_f = tracking_error(xvf, yvf, thvf, F.x_m, F.y_m, F.theta_rad)
        err_l = tracking_error(VL.x_m, VL.y_m, VL.theta_rad, L.x_m, L.y_m, L.theta_rad)
        last.update({
            "x_e_m": err_f.x_e, "y_e_m": err_f.y_e, "theta_e_rad": err_f.theta_e,
            "leader_x_e_m": err_l.x_e, "leader_y_e_m": err_l.y_e, "leader_theta_e_rad": err_l.theta_e,
            "leader_x_m": L.x_m, "leader_y_m": L.y_m, "leader_theta_rad": L.theta_rad,
            "follower_x_m": F.x_m, "follower_y_m": F.y_m, "follower_theta_rad": F.theta_rad,
            "vl_x_m": VL.x_m, "vl_y_m": VL.y_m, "vl_theta_rad": VL.theta_rad,
        })
        times.append(self.t_s)
        rows.append(last)
        series = {"t_s": np.asarray(times)}
        for key in rows[0]:
            series[key] = np.stack([r[key] for r in rows])
        s1, s2 = sliding_surfaces(
            _Err(series["x_e_m"], series["y_e_m"], series["theta_e_rad"]), series["v_ref_follower_mps"])
        series["s1"], series["s2"] = s1, s2
        series["lyapunov"] = 0.5 * (s1 ** 2 + s2 ** 2)
        return FormationResult(self.cfg, series)


@dataclass
class _Err:
    x_e: np.ndarray
    y_e: np.ndarray
    theta_e: np.ndarray


def simulate_pair(config: PairConfig) -> FormationResult:
    return PairSimulation(config).run()


__all__ = ["BodyGeometry", "Fault", "PairConfig", "PairSimulation", "FormationResult", "simulate_pair", "Mode"]
