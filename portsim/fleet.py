"""Path-driven formation control of a whole fleet, vectorised over units (pure numpy, no SUMO).

A *unit* is a lone small AGV or a leader-follower pair. Every unit has a virtual leader that
runs along the unit's reference path (`PathBank`) at a speed bounded by the path's speed profile,
by the traffic layer's cap (yielding) and by the supervisor; the leader (front-axle control
point) tracks the virtual leader, the follower (rear-axle control point) tracks the virtual
follower P_vf of Eq. 7, with the same controllers and limits as `portsim.formation_sim`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from portsim.controllers import TrackingController, make_controller
from portsim.formation import tracking_error, virtual_follower
from portsim.kinematics import ActuatorLimits, AgvState, integrate_pose, limit_commands
from portsim.paths import Path
from portsim.supervisor import SupervisorConfig

PROFILE_LOOKAHEAD_M = 0.5  # [m]
PATH_GAP_M = 1.0e6  # [m] arc-length offset between units' paths in the bank (keeps it monotonic)


class PathBank:
    """All units' paths in one monotonic table, so one np.interp serves every unit."""

    def __init__(self, n_units: int):
        self.n = n_units
        self.paths: list[Path | None] = [None] * n_units
        self.profiles: list[np.ndarray | None] = [None] * n_units
        self._dirty = True

    def set(self, unit: int, path: Path, speed_profile_mps: np.ndarray) -> None:
        self.paths[unit] = path
        self.profiles[unit] = speed_profile_mps
        self._dirty = True

    def _build(self):
        s, fields = [], []
        for u in range(self.n):
            p = self.paths[u]
            if p is None:  # placeholder: a 1 m stub
                s.append(u * PATH_GAP_M + np.array([0.0, 1.0]))
                fields.append(np.zeros((5, 2)))
                continue
            s.append(u * PATH_GAP_M + p.s_m)
            fields.append(np.vstack([p.x_m, p.y_m, p.heading_rad, p.curvature_per_m, self.profiles[u]]))
        self.s = np.concatenate(s)
        self.table = np.concatenate(fields, axis=1)  # rows: x, y, heading, curvature, profile speed
        self.offset = np.arange(self.n) * PATH_GAP_M
        self._dirty = False

    def _interp(self, s_m, rows):
        """Linear interpolation of table rows at every unit's s (one search for all rows)."""
        if self._dirty:
            self._build()
        s_m = np.asarray(s_m, dtype=float)
        g = self.offset.reshape((-1,) + (1,) * (s_m.ndim - 1)) + s_m  # s may be (N,) or (N, W)
        # np.minimum/np.maximum: np.clip's call overhead dominates at these sizes
        i = np.minimum(np.maximum(np.searchsorted(self.s, g, side="right") - 1, 0), len(self.s) - 2)
        s0, s1 = self.s[i], self.s[i + 1]
        w = np.minimum(np.maximum((g - s0) / (s1 - s0), 0.0), 1.0)
        tab = self.table[rows]
        return tab[..., i] + w * (tab[..., i + 1] - tab[..., i])

    def profile_speed(self, s_m):
        return self._interp(s_m, 4)

    def lookup(self, s_m):
        """(x, y, heading, curvature, profile speed) of every unit at its arc length s."""
        return tuple(self._interp(s_m, slice(None)))


@dataclass(frozen=True)
class FleetSettings:
    controller: str = "smc"
    gains: tuple = ()  # ((name, value), ...) for the controller
    limits: ActuatorLimits = ActuatorLimits()
    supervisor: SupervisorConfig = SupervisorConfig(feedback=True, x_e_upper_m=1.0, x_e_lower_m=-0.5, feedback_accel_mps2=1.0)
    spacing_m: float = 12.2  # [m] L_lvf
    dt_s: float = 0.01  # [s] control period
    cap_brake_mps2: float = 3.0  # [m/s^2] strongest reference braking to obey the traffic cap
    pair_min_gap_m: float = 0.3  # [m] the follower keeps at least this to its leader's body
    body_reach_m: float = 11.2  # [m] leader rear reach + follower front reach from the control points


class FleetFormation:
    """State and one control step of N units (P of them pairs)."""

    def __init__(self, settings: FleetSettings, paired: np.ndarray, leader0: AgvState, follower0: AgvState):
        self.cfg = settings
        self.paired = np.asarray(paired, dtype=bool)  # (N,)
        self.pair_units = np.flatnonzero(self.paired)  # unit index of each follower (P,)
        n = len(self.paired)
        self.n = n
        self.leader = leader0.copy()
        self.follower = follower0.copy()  # (P,)
        self.bank = PathBank(n)
        self.s_vl = np.zeros(n)  # [m] virtual leader arc length
        self.v_vl = np.zeros(n)  # [m/s]
        self.s_stop = np.zeros(n)  # [m] where the virtual leader stops
        self.active = np.zeros(n, dtype=bool)  # units with a path (others hold still)
        self.speed_cap = np.full(n, np.inf)  # [m/s] from the traffic layer
        gains = dict(settings.gains)
        self.leader_ctrl: TrackingController = make_controller(settings.controller, gains)
        self.follower_ctrl: TrackingController = make_controller(settings.controller, gains)
        self.leader_ctrl.reset(n)
        self.follower_ctrl.reset(len(self.pair_units))
        self._pair_body_reach_m = settings.body_reach_m
        self.x_e = np.zeros(n)  # follower errors per unit (0 for lone AGVs)
        self.y_e = np.zeros(n)
        self.theta_e = np.zeros(n)

    def assign_path(self, unit: int, path: Path, profile_mps: np.ndarray, s_start_m: float, s_stop_m: float) -> None:
        self.bank.set(unit, path, profile_mps)
        self.s_vl[unit] = s_start_m
        self.s_stop[unit] = s_stop_m
        self.active[unit] = True

    def release(self, unit: int) -> None:
        """The unit holds still (docked, waiting for work)."""
        self.active[unit] = False
        self.v_vl[unit] = 0.0

    def step(self) -> None:
        c, dt = self.cfg, self.cfg.dt_s
        L, F, P = self.leader, self.follower, self.pair_units
        x_vl, y_vl, h_vl, k_vl, v_prof = self.bank.lookup(self.s_vl)
        # follower errors against the rigid virtual follower (Eq. 7, 9)
        xvf, yvf, thvf = virtual_follower(L.x_m[P], L.y_m[P], L.theta_rad[P], c.spacing_m)
        err_f = tracking_error(xvf, yvf, thvf, F.x_m, F.y_m, F.theta_rad)
        self.x_e[P], self.y_e[P], self.theta_e[P] = err_f.x_e, err_f.y_e, err_f.theta_e
        # supervisor on the profile speed (as the plan) and the traffic cap; the profile is read a
        # little ahead too, since it is 0 at a standing start
        v_prof = np.maximum(v_prof, self.bank.profile_speed(self.s_vl + PROFILE_LOOKAHEAD_M))
        target = np.where(self.active, np.minimum(v_prof, self.speed_cap), 0.0)
        # the supervisor's longitudinal rules (as portsim.supervisor.supervise, without its posture
        # and fault branches, which need a time plan): back to the target at most at the feedback
        # rate, slower while the follower lags, faster while it is too close
        sup = c.supervisor
        a_fb = sup.feedback_accel_mps2
        accel = np.minimum(np.maximum((target - self.v_vl) / dt, -a_fb), a_fb)
        if sup.feedback:
            accel = np.where(self.x_e > sup.x_e_upper_m, -a_fb, np.where(self.x_e < sup.x_e_lower_m, a_fb, accel))
        # safety over formation: never faster than the traffic cap (the supervisor's "speed the
        # leader up" rule included), braking towards it at up to `cap_brake_mps2`
        over_cap = (self.speed_cap - self.v_vl) / dt
        accel = np.where(self.v_vl + accel * dt > self.speed_cap, np.maximum(over_cap, -c.cap_brake_mps2), accel)
        v_new = np.maximum(self.v_vl + accel * dt, 0.0)
        v_mid = 0.5 * (self.v_vl + v_new)
        remaining = np.maximum(self.s_stop - self.s_vl, 0.0)
        v_mid = np.minimum(v_mid, remaining / dt)  # never past the stop
        self.v_vl = np.where(remaining <= 1e-9, 0.0, v_new)
        omega_vl = v_mid * k_vl
        # leader tracks the virtual leader
        err_l = tracking_error(x_vl, y_vl, h_vl, L.x_m, L.y_m, L.theta_rad)
        v_cmd, w_cmd = self.leader_ctrl.command(err_l, v_mid, omega_vl, dt)
        v_l, w_l = limit_commands(v_cmd, w_cmd, L.speed_mps, L.omega_radps, c.limits, dt)
        # follower tracks P_vf with the leader's rates of this period as reference rates
        v_cmd, w_cmd = self.follower_ctrl.command(err_f, v_l[P], w_l[P], dt)
        # guard (not in the paper): the follower never closes on its own leader faster than it can
        # stop short of `pair_min_gap_m`; the SMC's y_e * omega_f term can ask for that in transients
        body_gap = c.spacing_m - self._pair_body_reach_m + err_f.x_e
        v_cmd = np.minimum(v_cmd, v_l[P] + np.sqrt(2.0 * c.cap_brake_mps2 * np.maximum(body_gap - c.pair_min_gap_m, 0.0)))
        v_f, w_f = limit_commands(v_cmd, w_cmd, F.speed_mps, F.omega_radps, c.limits, dt)
        self.leader = AgvState.raw(*integrate_pose(L.x_m, L.y_m, L.theta_rad, v_l, w_l, dt), v_l, w_l)
        self.follower = AgvState.raw(*integrate_pose(F.x_m, F.y_m, F.theta_rad, v_f, w_f, dt), v_f, w_f)
        self.s_vl = self.s_vl + v_mid * dt
