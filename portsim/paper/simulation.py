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

import copy
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from portsim.core.controllers import TrackingController, make_controller, sliding_surfaces
from portsim.core.formation import TrackingError, tracking_error, virtual_follower
from portsim.core.geometry import BodyGeometry, body_corners, polygon_clearance
from portsim.core.geometry import wrap_angle
from portsim.core.kinematics import ActuatorLimits, AgvState, integrate_pose, limit_commands
from portsim.core.path_follow import PathBuffer, path_reference
from portsim.core.plans import LeaderPlan
from portsim.core.supervisor import Mode, SupervisorConfig, supervise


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
    # beyond the paper (defaults reproduce the paper's setting exactly)
    formation_mode: str = "rigid"  # "rigid": P_vf of Eq. 7; "path": the leader's travelled path (portsim.core.path_follow)
    dock_blend_m: float | None = None  # [m] path mode: virtual-leader distance to go over which the rigid geometry (with a planned docking path: the measured-minus-predicted leader term) is blended in (None: L_lvf / 4)
    position_noise_m: float = 0.0  # [m] std of Gaussian noise on each measured x, y (both AGVs)
    heading_noise_rad: float = 0.0  # [rad] std of Gaussian noise on each measured heading
    noise_seed: int = 0  # numpy default_rng seed; pair i of M draws its own stream
    actuator_delay_s: float = 0.0  # [s] commands reach the actuators this late (FIFO, multiple of dt_s)

    def __post_init__(self):
        if self.formation_mode not in FORMATION_MODES:
            raise ValueError(f"formation_mode must be one of {FORMATION_MODES} (got {self.formation_mode!r})")


FORMATION_MODES = ("rigid", "path")


def docking_start_s(plan: LeaderPlan) -> float:
    """Start of the plan's final deceleration to rest (inf when the plan does not end at rest)."""
    starts, speeds = plan._edges()
    if abs(speeds[-1]) > 1e-9:
        return np.inf
    for i in range(len(plan.segments) - 1, -1, -1):
        if plan.segments[i].accel_mps2 < 0:
            return float(starts[i])
    return np.inf


def smoothstep(u):
    """3u^2 - 2u^3 on [0, 1] and its derivative."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u)


DOCK_PLAN_SPACINGS = 2.0  # the docking path is planned when the plan has this many L_lvf of travel left
DOCK_STRAIGHT_SPACINGS = 0.1  # the planned transition ends with this many L_lvf of straight to go
DOCK_GRID = 4000  # samples of the planned docking path
DOCK_IRLS = 30  # reweighting passes (the first is least squares)
DOCK_BASIS = 12  # curvature shapes of the transition (two fix its end, the rest minimise the yaw acceleration)


def plan_docking_path(p0, kappa_base, dock_pose, sig_tr, v_tr, t_tr):
    """Docking path from the pose p0 = (x, y, theta) onto the line through dock_pose = (x, y, theta)
    along its heading, ending at dock_pose (one pair). kappa_base: the curvature of the leader's
    path (recorded, then predicted) at the transition's samples.

    The transition is sampled uniformly in time t_tr (the reference's arc length sig_tr and speed
    v_tr there, from the predicted leader), with curvature
        kappa(u) = kappa_base (1 - q(u)) + u^2 (1-u)^2 sum_i c_i T_i(2u - 1)   (Chebyshev T_i),   u = (t - t_0) / T,
        q(u) = 10u^3 - 15u^4 + 6u^5,
    so kappa and dkappa/dt are continuous at both ends (the yaw acceleration starts and ends at 0).
    c minimises the peak (L^6, reweighted least squares) of the yaw acceleration d(v kappa)/dt the
    transition adds to the leader path's own, d(v kappa_base)/dt, subject to the two
    end conditions (on the docking line, parallel to it), by Newton on the linearised conditions
    (equality-constrained weighted least squares per pass); then straight along the line to dock_pose.
    Returns (sigma, x, y, theta, kappa, alpha) with alpha that added yaw acceleration."""
    sig_tr, v_tr, t_tr, kappa0 = (np.asarray(a, float) for a in (sig_tr, v_tr, t_tr, kappa_base))
    u = (t_tr - t_tr[0]) / (t_tr[-1] - t_tr[0])
    h = np.diff(sig_tr)
    xd, yd, thd = dock_pose
    cd, sd = np.cos(thd), np.sin(thd)
    q = u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)
    basis = u[:, None] ** 2 * (1.0 - u[:, None]) ** 2 * np.polynomial.chebyshev.chebvander(2.0 * u - 1.0, DOCK_BASIS - 1)

    def cumtrapz(f):
        return np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * h)])

    def curve(c):
        kap = kappa0 * (1.0 - q) + basis @ c
        th = p0[2] + cumtrapz(kap)
        return p0[0] + cumtrapz(np.cos(th)), p0[1] + cumtrapz(np.sin(th)), th, kap

    def resid(c):
        x, y, th, _ = curve(c)
        return np.array([-sd * (x[-1] - xd) + cd * (y[-1] - yd), wrap_angle(th[-1] - thd)])

    def yaw_accel(kap):
        return np.gradient(v_tr * kap, t_tr)

    a_path = yaw_accel(kappa0)  # what following the leader's path would need
    a0 = yaw_accel(kappa0 * (1.0 - q)) - a_path
    amat = np.stack([yaw_accel(basis[:, i]) for i in range(DOCK_BASIS)], axis=1)
    n = DOCK_BASIS
    c = np.zeros(n)
    wts = np.ones(len(u))
    for it in range(DOCK_IRLS):
        r = resid(c)
        if it > 0:  # iteratively reweighted: from the least-squares shape towards the smallest peak (L^p, p = 6)
            alpha = np.abs(a0 + amat @ c)
            wts = 0.5 * wts + 0.5 * (alpha / alpha.max()) ** 4 + 1e-4
        jac = np.empty((2, n))
        for i in range(n):
            dc = np.zeros(n)
            dc[i] = 1e-7
            jac[:, i] = (resid(c + dc) - r) / 1e-7
        aw = amat * wts[:, None]
        kkt = np.block([[2.0 * aw.T @ amat, jac.T], [jac, np.zeros((2, 2))]])
        rhs = np.concatenate([-2.0 * aw.T @ a0, jac @ c - r])
        c = np.linalg.solve(kkt, rhs)[:n]
    x, y, th, kap = curve(c)
    alpha = a0 + amat @ c  # the yaw acceleration the transition adds to the leader path's own
    along = cd * (xd - x[-1]) + sd * (yd - y[-1])  # the straight on the docking line to the docking pose
    sig = sig_tr
    if along > 0:
        sig, x, y = np.append(sig, sig_tr[-1] + along), np.append(x, xd), np.append(y, yd)
        th, kap, alpha = np.append(th, th[-1]), np.append(kap, 0.0), np.append(alpha, 0.0)
    return sig, x, y, th, kap, alpha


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
        self.leader_ctrl: TrackingController = make_controller(c.controller, c.gains, c.leader_limits)
        self.follower_ctrl: TrackingController = make_controller(c.controller, c.gains, c.follower_limits)
        for ctrl in (self.leader_ctrl, self.follower_ctrl):
            if getattr(ctrl, "uses_context", False) and c.actuator_delay_s > 0 and "delay_s" not in c.gains:
                ctrl.gains = replace(ctrl.gains, delay_s=c.actuator_delay_s)  # a controller may know its actuators
        self.leader_ctrl.reset(n_pairs)
        self.follower_ctrl.reset(n_pairs)
        # beyond the paper: path mode, docking blend, sensor noise, actuator delay
        self.leader_s = np.zeros(n_pairs)  # [m] arc length of the leader's control point
        self.path = PathBuffer(int(round(c.duration_s / c.dt_s)) + 2, n_pairs) if c.formation_mode == "path" else None
        self._t_dock = docking_start_s(c.plan)
        self._vl_accel = np.zeros(n_pairs)  # the virtual leader's acceleration of the previous step
        self._dock_len = c.dock_blend_m if c.dock_blend_m is not None else 0.25 * c.spacing_m
        self._docked = np.zeros(n_pairs, dtype=bool)
        # path mode: the docking path is planned once, when the plan has DOCK_PLAN_SPACINGS L_lvf of travel
        # left, onto the leader's predicted final straight (needs a leader that does not depend on the follower)
        self._dock_plan = None
        self._can_plan = (self.path is not None and np.isfinite(self._t_dock) and not c.faults
                          and not c.supervisor.feedback)
        self._noisy = c.position_noise_m > 0 or c.heading_noise_rad > 0
        self._rngs = [np.random.default_rng([c.noise_seed, i]) for i in range(n_pairs)] if self._noisy else None
        n_delay = int(round(c.actuator_delay_s / c.dt_s))
        self._fifo_l = [(self.leader.speed_mps.copy(), self.leader.omega_radps.copy())] * n_delay
        self._fifo_f = [(self.follower.speed_mps.copy(), self.follower.omega_radps.copy())] * n_delay
        self.latched_stop = np.zeros(n_pairs, dtype=bool)
        self.mode = np.zeros(n_pairs, dtype=np.int8)
        self.k = 0
        # the plan depends on time only: tabulate it once per step (and one past the end)
        n = int(round(c.duration_s / c.dt_s)) + 2
        t_grid = np.arange(n + 1) * c.dt_s
        self._plan_speed = c.plan.speed_at(t_grid)
        self._plan_omega = c.plan.omega_at(t_grid)
        step_m = 0.5 * (self._plan_speed[1:] + self._plan_speed[:-1]) * c.dt_s
        n_end = int(round(c.duration_s / c.dt_s))
        self._plan_left_m = np.concatenate([np.cumsum(step_m[:n_end][::-1])[::-1], np.zeros(len(t_grid) - n_end)])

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

    def _measured(self, state: AgvState) -> AgvState:
        """The pose the controllers see: the true one plus Gaussian sensor noise (rates exact)."""
        if not self._noisy:
            return state
        c = self.cfg
        draw = np.array([r.standard_normal(3) for r in self._rngs])  # (M, 3), one stream per pair
        return AgvState.raw(state.x_m + c.position_noise_m * draw[:, 0], state.y_m + c.position_noise_m * draw[:, 1],
                            state.theta_rad + c.heading_noise_rad * draw[:, 2], state.speed_mps, state.omega_radps)

    def _delayed(self, fifo: list, v_cmd, w_cmd):
        """Actuator delay: the command issued now acts len(fifo) steps later."""
        if not fifo:
            return v_cmd, w_cmd
        fifo.append((np.asarray(v_cmd, float).copy(), np.asarray(w_cmd, float).copy()))
        return fifo.pop(0)

    def _dock_weight(self, t_s: float, vl_speed_mps, vl_accel_mps2):
        """Path mode: weight of the rigid geometry in the follower's reference (0: on the leader's path,
        1: docked) and its time derivative. In the plan's final deceleration to rest (or a reported-fault
        stop) the virtual leader's distance to go is d = v^2 / (2 |a|); the weight rises smoothly as d
        falls from `dock_blend_m` to 0. Late on purpose: while the leader is still near a turn the rigid
        point is far inside the path (2.9 m at S3's turn exit); over the last metres it is within
        centimetres of the path point, so the blend asks for a feasible correction."""
        if self.path is None:
            return 0.0, 0.0
        docking = (t_s >= self._t_dock - 1e-9) | self.latched_stop
        v = np.maximum(np.asarray(vl_speed_mps, float), 0.0)
        braking = np.asarray(vl_accel_mps2, float) < -1e-9
        d_go = np.where(braking, v * v / (2.0 * np.abs(np.where(braking, vl_accel_mps2, -1.0))), np.where(v < 1e-9, 0.0, np.inf))
        self._docked = getattr(self, "_docked", np.zeros(self.m, bool)) | (docking & (d_go <= 1e-9))
        u = np.where(docking, 1.0 - d_go / self._dock_len, 0.0)
        u = np.where(self._docked, 1.0, u)
        w, dw_du = smoothstep(u)
        return w, np.where(docking & (u < 1.0), dw_du * v / self._dock_len, 0.0)

    def _plan_docking(self, xp, yp, thp, kp) -> None:
        """Predict the leader to the end of the run (a noise-free copy of this simulation: the leader
        tracks the time plan and does not depend on the follower) and plan, per pair, the follower's
        docking path from its current path reference onto the backward extension of the leader's
        predicted final straight, ending L_lvf behind the leader's predicted final pose."""
        c = self.cfg
        pred = copy.copy(self)
        pred.leader, pred.follower, pred.vl = self.leader.copy(), self.follower.copy(), self.vl.copy()
        pred.leader_ctrl, pred.follower_ctrl = copy.deepcopy(self.leader_ctrl), copy.deepcopy(self.follower_ctrl)
        pred._fifo_l, pred._fifo_f = list(self._fifo_l), list(self._fifo_f)
        pred.latched_stop, pred.mode = self.latched_stop.copy(), self.mode.copy()
        pred._vl_accel = self._vl_accel.copy()
        pred.path, pred._noisy, pred._can_plan = None, False, False
        n_end = int(round(c.duration_s / c.dt_s))
        rows = []
        while pred.k < n_end:
            held = pred.step()
            rows.append((held["leader_x_m"], held["leader_y_m"], held["leader_theta_rad"],
                         held["leader_v_mps"], held["leader_omega_radps"]))
        L = pred.leader
        rows.append((L.x_m, L.y_m, L.theta_rad, L.speed_mps, L.omega_radps))
        lx, ly, lth, lv, lw = (np.stack(a) for a in zip(*rows))  # (steps to the end + 1, M)
        dist = pred.leader_s - self.leader_s  # the leader's remaining travel
        xd, yd, thd = virtual_follower(L.x_m, L.y_m, L.theta_rad, c.spacing_m)
        paths = []
        travelled = np.concatenate([np.zeros((1, self.m)), np.cumsum(lv[:-1] * c.dt_s, axis=0)])  # (steps + 1, M)
        t_rel = np.arange(travelled.shape[0]) * c.dt_s
        sb, _, _, _, vb, wb = self.path.view()
        kb = np.where(vb > 1e-12, wb / np.where(vb > 1e-12, vb, 1.0), 0.0)  # recorded curvature
        kl = np.where(lv > 1e-12, lw / np.where(lv > 1e-12, lv, 1.0), 0.0)  # predicted curvature
        for i in range(self.m):
            # the transition is uniform in time (the yaw acceleration is what is bounded), until the
            # leader has DOCK_STRAIGHT_SPACINGS L_lvf left
            t1 = np.interp(dist[i] - DOCK_STRAIGHT_SPACINGS * c.spacing_m, travelled[:, i], t_rel)
            t_tr = np.linspace(0.0, t1, DOCK_GRID + 1)
            sig_tr = np.interp(t_tr, t_rel, travelled[:, i])
            v_tr = np.interp(t_tr, t_rel, lv[:, i])
            # the leader's path ahead of the reference point: recorded up to the leader, then predicted
            s_all = np.concatenate([sb[:, i], self.leader_s[i] + travelled[:, i]])
            k_all = np.concatenate([kb[:, i], kl[:, i]])
            k_tr = np.interp(self.leader_s[i] - c.spacing_m + sig_tr, s_all, k_all)
            paths.append(plan_docking_path((xp[i], yp[i], thp[i]), k_tr, (xd[i], yd[i], thd[i]), sig_tr, v_tr, t_tr))
        ratio = np.array([p[0][-1] for p in paths]) / np.maximum(dist, 1e-12)
        self._dock_plan = dict(k0=self.k, s0=self.leader_s.copy(), ratio=ratio, paths=paths,
                               lead=(lx, ly, lth, lv, lw))

    def _plan_reference(self):
        """Point of the planned docking path for the leader's progress since the plan (x, y, theta,
        kappa, ratio) and the predicted leader of this step (x, y, theta, v, omega)."""
        p = self._dock_plan
        sig = (self.leader_s - p["s0"]) * p["ratio"]
        out = np.empty((4, self.m))
        for i, (s, x, y, th, kap, _) in enumerate(p["paths"]):
            out[:, i] = [np.interp(sig[i], s, x), np.interp(sig[i], s, y), np.interp(sig[i], s, th), np.interp(sig[i], s, kap)]
        j = min(self.k - p["k0"], p["lead"][0].shape[0] - 1)
        return out, tuple(a[j] for a in p["lead"])

    def step(self) -> dict[str, np.ndarray]:
        """Advance one control period; returns what held over it (for logging)."""
        c, dt, t = self.cfg, self.cfg.dt_s, self.t_s
        L, F, VL = self.leader, self.follower, self.vl
        Lm, Fm = self._measured(L), self._measured(F)
        xvf, yvf, thvf = virtual_follower(Lm.x_m, Lm.y_m, Lm.theta_rad, c.spacing_m)
        err_l = tracking_error(VL.x_m, VL.y_m, VL.theta_rad, Lm.x_m, Lm.y_m, Lm.theta_rad)
        dock_w, dock_dw = self._dock_weight(t, VL.speed_mps, self._vl_accel)
        pl = None  # the predicted leader of this step, when a docking path is planned
        if self.path is not None:
            if self.path.n == 0:  # no leader history yet: the straight line behind the leader
                xp, yp, thp, kp = xvf, yvf, thvf, np.zeros(self.m)
            else:
                xp, yp, thp, kp = path_reference(self.path, self.leader_s, c.spacing_m)
            if self._can_plan and self._dock_plan is None and self._plan_left_m[self.k] <= DOCK_PLAN_SPACINGS * c.spacing_m:
                self._plan_docking(xp, yp, thp, kp)
            if self._dock_plan is not None:
                # the planned docking path, plus (blended in as before) the real leader's rigid point
                # minus the predicted leader's: zero when the prediction is exact (no noise)
                (xp, yp, thp, kp), pl = self._plan_reference()
                xvp, yvp, thvp = virtual_follower(pl[0], pl[1], pl[2], c.spacing_m)
                xref = xp + dock_w * (xvf - xvp)
                yref = yp + dock_w * (yvf - yvp)
                thref = thp + dock_w * wrap_angle(thvf - thvp)
            else:
                dth = wrap_angle(thvf - thp)
                xref, yref, thref = xp + dock_w * (xvf - xp), yp + dock_w * (yvf - yp), thp + dock_w * dth
        else:
            xref, yref, thref = xvf, yvf, thvf
        err_f = tracking_error(xref, yref, thref, Fm.x_m, Fm.y_m, Fm.theta_rad)
        frozen_l, frozen_f, reported = self._faults(t)

        k = min(self.k, len(self._plan_speed) - 2)
        accel_vl, omega_vl, self.mode, self.latched_stop = supervise(
            c.supervisor, err_f.x_e, err_f.y_e, err_f.theta_e, VL.speed_mps, self._plan_speed[k], self._plan_speed[k + 1],
            self._plan_omega[k], reported, self.latched_stop, dt)
        speed_vl = VL.speed_mps + 0.5 * accel_vl * dt  # midpoint: exact for constant acceleration
        self._vl_accel = np.broadcast_to(np.asarray(accel_vl, float), (self.m,)).copy()

        if getattr(self.leader_ctrl, "uses_context", False):
            v_cmd, w_cmd = self.leader_ctrl.command(err_l, speed_vl, omega_vl, dt, speed_mps=L.speed_mps, omega_radps=L.omega_radps)
        else:
            v_cmd, w_cmd = self.leader_ctrl.command(err_l, speed_vl, omega_vl, dt)
        v_cmd, w_cmd = self._delayed(self._fifo_l, v_cmd, w_cmd)
        v_l, w_l = limit_commands(v_cmd, w_cmd, L.speed_mps, L.omega_radps, c.leader_limits, dt)
        v_l, w_l = self._apply_faults(frozen_l, L, v_l, w_l)

        # reference rates: P_vf is rigid with the leader (velocity (v_l, -L_lvf omega_l) in the leader's
        # frame); on the path the point moves along its heading at v_l with yaw rate v_l kappa
        cl, sl = np.cos(thvf), np.sin(thvf)
        vrx, vry = v_l * cl + c.spacing_m * w_l * sl, v_l * sl - c.spacing_m * w_l * cl
        if pl is not None:
            u, r = dock_dw, self._dock_plan["ratio"]
            cp, sp = np.cos(thvp), np.sin(thvp)
            vpx, vpy = pl[3] * cp + c.spacing_m * pl[4] * sp, pl[3] * sp - c.spacing_m * pl[4] * cp
            vx = r * v_l * np.cos(thp) + dock_w * (vrx - vpx) + u * (xvf - xvp)
            vy = r * v_l * np.sin(thp) + dock_w * (vry - vpy) + u * (yvf - yvp)
            w_ref = r * v_l * kp + dock_w * (w_l - pl[4]) + u * wrap_angle(thvf - thvp)
        elif self.path is not None:
            u = dock_dw  # d(weight)/dt
            vx = (1 - dock_w) * v_l * np.cos(thp) + dock_w * vrx + u * (xvf - xp)
            vy = (1 - dock_w) * v_l * np.sin(thp) + dock_w * vry + u * (yvf - yp)
            w_ref = (1 - dock_w) * v_l * kp + dock_w * w_l + u * dth
        else:
            vx, vy, w_ref = vrx, vry, w_l
        speed_course = np.hypot(vx, vy)
        course_offset = np.where(speed_course > 1e-9, wrap_angle(np.arctan2(vy, vx) - thref), 0.0)
        if getattr(self.follower_ctrl, "uses_context", False):
            v_cmd, w_cmd = self.follower_ctrl.command(
                err_f, v_l, w_ref, dt, speed_mps=F.speed_mps, omega_radps=F.omega_radps,
                course_offset_rad=course_offset, course_speed_mps=speed_course)
        else:
            v_cmd, w_cmd = self.follower_ctrl.command(err_f, v_l, w_ref, dt)
        v_cmd, w_cmd = self._delayed(self._fifo_f, v_cmd, w_cmd)
        v_f, w_f = limit_commands(v_cmd, w_cmd, F.speed_mps, F.omega_radps, c.follower_limits, dt)
        v_f, w_f = self._apply_faults(frozen_f, F, v_f, w_f)
        if self.path is not None:
            self.path.append(self.leader_s, Lm.x_m, Lm.y_m, Lm.theta_rad, v_l, w_l)
        self.leader_s = self.leader_s + v_l * dt

        if self._noisy:  # log the true errors, not the measured ones
            if self.path is None:
                xref, yref, thref = virtual_follower(L.x_m, L.y_m, L.theta_rad, c.spacing_m)
            elif pl is not None:
                xr, yr, thr = virtual_follower(L.x_m, L.y_m, L.theta_rad, c.spacing_m)
                xref, yref, thref = xp + dock_w * (xr - xvp), yp + dock_w * (yr - yvp), thp + dock_w * wrap_angle(thr - thvp)
            else:
                xr, yr, thr = virtual_follower(L.x_m, L.y_m, L.theta_rad, c.spacing_m)
                xref, yref, thref = xp + dock_w * (xr - xp), yp + dock_w * (yr - yp), thp + dock_w * wrap_angle(thr - thp)
            err_f = tracking_error(xref, yref, thref, F.x_m, F.y_m, F.theta_rad)
            err_l = tracking_error(VL.x_m, VL.y_m, VL.theta_rad, L.x_m, L.y_m, L.theta_rad)
        held = {
            "x_e_m": err_f.x_e, "y_e_m": err_f.y_e, "theta_e_rad": err_f.theta_e,
            "leader_x_e_m": err_l.x_e, "leader_y_e_m": err_l.y_e, "leader_theta_e_rad": err_l.theta_e,
            "leader_x_m": L.x_m, "leader_y_m": L.y_m, "leader_theta_rad": L.theta_rad,
            "follower_x_m": F.x_m, "follower_y_m": F.y_m, "follower_theta_rad": F.theta_rad,
            "vl_x_m": VL.x_m, "vl_y_m": VL.y_m, "vl_theta_rad": VL.theta_rad,
            "leader_v_mps": v_l, "leader_omega_radps": w_l, "follower_v_mps": v_f, "follower_omega_radps": w_f,
            "vl_v_mps": speed_vl, "vl_omega_radps": omega_vl, "mode": self.mode,
            "v_ref_follower_mps": v_l,
            "ref_x_m": xref, "ref_y_m": yref, "ref_theta_rad": thref, "dock_weight": np.broadcast_to(dock_w, (self.m,)),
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
        if self.path is not None and not np.all(self._docked):  # final sample: the reference of that moment
            w, _ = self._dock_weight(self.t_s, VL.speed_mps, self._vl_accel)
            if self._dock_plan is not None:
                (xp, yp, thp, _), pl = self._plan_reference()
                xvp, yvp, thvp = virtual_follower(pl[0], pl[1], pl[2], self.cfg.spacing_m)
                xvf, yvf, thvf = xp + w * (xvf - xvp), yp + w * (yvf - yvp), thp + w * wrap_angle(thvf - thvp)
            else:
                xp, yp, thp, _ = path_reference(self.path, self.leader_s, self.cfg.spacing_m)
                xvf, yvf, thvf = xp + w * (xvf - xp), yp + w * (yvf - yp), thp + w * wrap_angle(thvf - thp)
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
            TrackingError(series["x_e_m"], series["y_e_m"], series["theta_e_rad"]), series["v_ref_follower_mps"])
        series["s1"], series["s2"] = s1, s2
        series["lyapunov"] = 0.5 * (s1 ** 2 + s2 ** 2)
        return FormationResult(self.cfg, series)


def simulate_pair(config: PairConfig) -> FormationResult:
    return PairSimulation(config).run()


__all__ = ["BodyGeometry", "Fault", "PairConfig", "PairSimulation", "FormationResult", "simulate_pair", "Mode"]
