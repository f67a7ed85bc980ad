"""Path-driven formation control of a fleet of small AGVs, vectorised over AGVs (pure numpy).

Every AGV is either a *driver* (alone, or the leader of a pair) or a *follower* coupled to a
driver. A driver's control point is its front axle; it tracks a virtual leader that runs along
its reference path (`PathBank`) at a speed bounded by the path's speed profile, the traffic
layer's cap (yielding) and the supervisor. A follower's control point is its rear axle; it tracks
the virtual follower P_vf of Eq. 7 built from its leader's pose. Pairs are coupled and uncoupled
at rest (`couple`, `uncouple`), which moves the follower's control point between its axles.

One controller call serves all AGVs per step; a follower's reference rates are its leader's rates
of the previous period (what a 100 Hz link delivers). Same controllers and limits as
`portsim.paper.simulation`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from portsim.core.controllers import TrackingController, make_controller
from portsim.core.formation import tracking_error, virtual_follower
from portsim.core.kinematics import ActuatorLimits, AgvState, integrate_pose, limit_commands
from portsim.core.paths import Path
from portsim.core.supervisor import SupervisorConfig

PROFILE_LOOKAHEAD_M = 0.5  # [m]
CAP_EXCESS_HARD_MPS = 0.5  # [m/s] above the traffic cap by more than this: brake at cap_brake_mps2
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
    cap_soft_brake_mps2: float = 1.2  # [m/s^2] braking to follow a cap that fell a little
    lag_creep_mps: float = 0.5  # [m/s] the slowest a lagging follower makes its leader go
    formation_mode: str = "rigid"  # "rigid" (Eq. 7) or "path" (the leader's path, L_lvf behind)
    pair_min_gap_m: float = 0.3  # [m] the follower keeps at least this to its leader's body
    body_reach_m: float = 11.2  # [m] leader rear reach + follower front reach from the control points


class AgvFleet:
    """State and one control step of N small AGVs."""

    def __init__(self, settings: FleetSettings, state0: AgvState):
        self.cfg = settings
        n = state0.n
        self.n = n
        self.state = state0.copy()  # control-point poses (front axle for drivers, rear for followers)
        self.leader_of = np.full(n, -1, dtype=int)  # -1: drives itself
        self.bank = PathBank(n)
        self.s_vl = np.zeros(n)  # [m] virtual leader arc length (drivers)
        self.v_vl = np.zeros(n)  # [m/s]
        self.s_stop = np.zeros(n)  # [m] where the virtual leader stops
        self.active = np.zeros(n, dtype=bool)  # drivers with somewhere to go
        self.has_path = np.zeros(n, dtype=bool)  # drivers whose reference is on a path (else: hold)
        self.speed_cap = np.full(n, np.inf)  # [m/s] from the traffic layer
        self.hold = self.state.copy()  # where pathless drivers hold
        self.ctrl: TrackingController = make_controller(settings.controller, dict(settings.gains))
        self.ctrl.reset(n)
        self.x_e = np.zeros(n)  # a driver's follower's errors (0 without follower)
        self.y_e = np.zeros(n)
        self.theta_e = np.zeros(n)
        self.distance_m = np.zeros(n)  # [m] odometer of every AGV
        self.hard_brake = np.zeros(n, dtype=bool)  # a driver braked hard for traffic since the last reset

    # ------------------------------------------------------------------ roles
    @property
    def followers(self) -> np.ndarray:
        return np.flatnonzero(self.leader_of >= 0)

    def follower_of(self, leader: int) -> int | None:
        f = np.flatnonzero(self.leader_of == leader)
        return int(f[0]) if f.size else None

    def _move_control_point(self, i: int, to_rear: bool) -> None:
        L = self.cfg.limits.wheelbase_m * (-1.0 if to_rear else 1.0)
        st = self.state
        st.x_m[i] += L * np.cos(st.theta_rad[i])
        st.y_m[i] += L * np.sin(st.theta_rad[i])

    def couple(self, leader: int, follower: int) -> None:
        """`follower` follows `leader` from now on (both at rest, both drivers)."""
        if self.leader_of[leader] >= 0 or self.leader_of[follower] >= 0 or self.follower_of(leader) is not None:
            raise ValueError(f"cannot couple {follower} behind {leader}")
        self._move_control_point(follower, to_rear=True)
        self.leader_of[follower] = leader
        self.active[follower] = False
        self.has_path[follower] = False

    def uncouple(self, follower: int) -> None:
        """The follower drives itself again, holding where it stands."""
        self.leader_of[follower] = -1
        self._move_control_point(follower, to_rear=False)
        self.release(follower)

    # ------------------------------------------------------------------ references
    def assign_path(self, agv: int, path: Path, profile_mps: np.ndarray, s_start_m: float, s_stop_m: float) -> None:
        self.bank.set(agv, path, profile_mps)
        self.s_vl[agv] = s_start_m
        self.v_vl[agv] = 0.0
        self.s_stop[agv] = s_stop_m
        self.active[agv] = True
        self.has_path[agv] = True

    def release(self, agv: int) -> None:
        """The driver holds still where it is (docked, parked, waiting for work)."""
        self.active[agv] = False
        self.has_path[agv] = False
        self.v_vl[agv] = 0.0
        for name in ("x_m", "y_m", "theta_rad"):
            getattr(self.hold, name)[agv] = getattr(self.state, name)[agv]

    def stopped(self, agv: int, speed_mps: float) -> bool:
        """The AGV and its follower (if any) move slower than `speed_mps`."""
        f = self.follower_of(agv)
        v = abs(self.state.speed_mps[agv])
        return v < speed_mps and (f is None or abs(self.state.speed_mps[f]) < speed_mps)

    # ------------------------------------------------------------------ control step
    def step(self) -> None:
        c, dt = self.cfg, self.cfg.dt_s
        A = self.state
        fol = np.flatnonzero(self.leader_of >= 0)
        led = self.leader_of[fol]
        x_vl, y_vl, h_vl, k_vl, v_prof = self.bank.lookup(self.s_vl)
        hp = self.has_path
        ref_x = np.where(hp, x_vl, self.hold.x_m)
        ref_y = np.where(hp, y_vl, self.hold.y_m)
        ref_h = np.where(hp, h_vl, self.hold.theta_rad)
        # followers: the rigid virtual follower of their leader (Eq. 7), or in "path" mode the point
        # of the leader's path L_lvf behind its virtual leader (stays in lane through turns; where
        # the path's last L_lvf are straight, as before every handover point, both are the same)
        ref_x[fol], ref_y[fol], ref_h[fol] = virtual_follower(A.x_m[led], A.y_m[led], A.theta_rad[led], c.spacing_m)
        k_fol = np.zeros(fol.size)
        if c.formation_mode == "path" and fol.size:
            s_q = self.s_vl.copy()
            s_q[led] = self.s_vl[led] - c.spacing_m
            px, py, ph, pk, _ = self.bank.lookup(s_q)
            on_path = self.has_path[led] & (s_q[led] >= 0.0)
            ref_x[fol] = np.where(on_path, px[led], ref_x[fol])
            ref_y[fol] = np.where(on_path, py[led], ref_y[fol])
            ref_h[fol] = np.where(on_path, ph[led], ref_h[fol])
            k_fol = np.where(on_path, pk[led], np.nan)
        err = tracking_error(ref_x, ref_y, ref_h, A.x_m, A.y_m, A.theta_rad)  # Eq. 9, all AGVs
        self.x_e[:] = 0.0
        self.y_e[:] = 0.0
        self.theta_e[:] = 0.0
        self.x_e[led], self.y_e[led], self.theta_e[led] = err.x_e[fol], err.y_e[fol], err.theta_e[fol]
        # drivers' virtual leaders: profile speed (read a little ahead: it is 0 at a standing
        # start) under the traffic cap, with the supervisor's longitudinal rules (as
        # portsim.core.supervisor.supervise, without its posture and fault branches, which need a plan)
        v_prof = np.maximum(v_prof, self.bank.profile_speed(self.s_vl + PROFILE_LOOKAHEAD_M))
        target = np.where(self.active, np.minimum(v_prof, self.speed_cap), 0.0)
        sup = c.supervisor
        a_fb = sup.feedback_accel_mps2
        accel = np.minimum(np.maximum((target - self.v_vl) / dt, -a_fb), a_fb)
        if sup.feedback:
            accel = np.where(self.x_e > sup.x_e_upper_m, -a_fb, np.where(self.x_e < sup.x_e_lower_m, a_fb, accel))
        # safety over formation: never faster than the traffic cap (the "speed the leader up" rule
        # included), braking towards it at up to `cap_brake_mps2`
        # (the cap comes in steps at the traffic layer's rate: small excesses are shed gently, only
        # a large one, an obstacle that appeared close, brakes hard)
        over_cap = (self.speed_cap - self.v_vl) / dt
        hard = self.v_vl - self.speed_cap > CAP_EXCESS_HARD_MPS
        self.hard_brake |= hard  # an emergency stop: traffic forced braking beyond the gentle rate
        brake = np.where(hard, c.cap_brake_mps2, c.cap_soft_brake_mps2)
        accel = np.where(self.v_vl + accel * dt > self.speed_cap, np.maximum(over_cap, -brake), accel)
        v_new = np.maximum(self.v_vl + accel * dt, 0.0)
        if sup.feedback:
            # a lagging follower slows its leader, but not to a standstill: at v_vf = 0 the
            # follower has no lateral authority left (s1 = theta_e) and the pair would wait forever
            lag = self.x_e > sup.x_e_upper_m
            v_new = np.where(lag, np.maximum(v_new, np.minimum(c.lag_creep_mps, target)), v_new)
        v_mid = 0.5 * (self.v_vl + v_new)
        remaining = np.maximum(self.s_stop - self.s_vl, 0.0)
        v_mid = np.where(self.active, np.minimum(v_mid, remaining / dt), 0.0)  # never past the stop
        self.v_vl = np.where(self.active & (remaining > 1e-9), v_new, 0.0)
        ref_v = v_mid
        ref_w = v_mid * k_vl
        ref_v[fol] = A.speed_mps[led]
        # rigid: the leader's yaw rate; path: speed times the path's curvature at the follower's point
        ref_w[fol] = np.where(np.isnan(k_fol), A.omega_radps[led], A.speed_mps[led] * np.nan_to_num(k_fol))
        v_cmd, w_cmd = self.ctrl.command(err, ref_v, ref_w, dt)
        # guard (not in the paper): a follower never closes on its own leader faster than it can
        # stop short of `pair_min_gap_m`; the SMC's y_e * omega_f term can ask for that in transients
        body_gap = c.spacing_m - c.body_reach_m + err.x_e[fol]
        v_cmd[fol] = np.minimum(v_cmd[fol], A.speed_mps[led] + np.sqrt(
            2.0 * c.cap_brake_mps2 * np.maximum(body_gap - c.pair_min_gap_m, 0.0)))
        v, w = limit_commands(v_cmd, w_cmd, A.speed_mps, A.omega_radps, c.limits, dt)
        self.state = AgvState.raw(*integrate_pose(A.x_m, A.y_m, A.theta_rad, v, w, dt), v, w)
        self.distance_m += np.abs(v) * dt
        self.s_vl = self.s_vl + v_mid * dt
