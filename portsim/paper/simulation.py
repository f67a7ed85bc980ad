"""Closed-loop simulation of leader-follower pairs: plan -> supervisor -> controllers -> kinematics.

Per control period (100 Hz by default), for M pairs at once:
1. the supervisor reads the follower's error and sets the virtual leader's acceleration and yaw rate;
2. the leader tracks the virtual leader (its control point: the front axle);
3. the follower tracks the virtual follower P_vf built from the leader's pose (Eq. 7), with the
   leader's rates of this period as reference rates (its control point: the rear axle);
4. actuator limits, frozen actuators (injected faults), exact arc integration.
Steps 2-4 are the control step the network fleet uses too (`portsim.core.control.control_step`,
compiled in `portsim.core.kernel`). The state is explicit (`PairState`, plain arrays): the docking
planner predicts the leader as its virtual leader on the plan (`_predict_leader`).

No SUMO here; `run()` returns a `FormationResult` of arrays, `to_frame()` gives a table.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from portsim.core.control import control_step
from portsim.core.controllers import Controller, make_controller, sliding_surfaces
from portsim.core.formation import TrackingError, tracking_error, virtual_follower
from portsim.core.geometry import BodyGeometry, body_corners, polygon_clearance
from portsim.core.geometry import wrap_angle
from portsim.core.kinematics import ActuatorLimits, AgvState, integrate_pose
from portsim.core.noise import NoiseConfig, NoiseSource
from portsim.util import streams
from portsim.core.path_follow import PathBuffer, path_reference
from portsim.core.plans import LeaderPlan, default_reference_yaw_accel, shape_yaw_rate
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
    # beyond the paper (defaults reproduce the paper's setting exactly, except the plan's shaping: see
    # `shaping_yaw_accel_radps2`; inf reproduces the printed plan)
    formation_mode: str = "rigid"  # "rigid": P_vf of Eq. 7; "path": the leader's travelled path (portsim.core.path_follow)
    dock_blend_m: float | None = None  # [m] path mode: virtual-leader distance to go over which the rigid geometry (with a planned docking path: the measured-minus-predicted leader term) is blended in (None: L_lvf / 4)
    noise: NoiseConfig = field(default_factory=NoiseConfig)  # localisation noise, actuator delay, weather ([noise])
    noise_seed: int = 0  # numpy default_rng seed; pair i of M draws its own stream
    # [rad/s^2] the virtual leader's yaw rate changes at no more than this: the plan's yaw-rate steps
    # become centred ramps before the run (`plans.shape_yaw_rate`); inf: the plan's steps as printed
    # (the paper). None (default): derived from the limits, `shaping_yaw_accel_radps2`
    reference_yaw_accel_radps2: float | None = None

    @property
    def actuator_delay_s(self) -> float:
        return self.noise.delay_s

    @property
    def shaping_yaw_accel_radps2(self) -> float:
        """[rad/s^2] what the plan is shaped to: `reference_yaw_accel_radps2` where set, else the default
        rule `plans.default_reference_yaw_accel`: half the smaller of the leader's and the follower's
        `ang_accel_max_radps2` (0.125 under the printed 0.25; an infinite limit: no shaping), so a plan
        with yaw-rate steps is one the leader can drive under the scenario's own limits."""
        if self.reference_yaw_accel_radps2 is not None:
            return float(self.reference_yaw_accel_radps2)
        return default_reference_yaw_accel(self.leader_limits.ang_accel_max_radps2,
                                           self.follower_limits.ang_accel_max_radps2)

    def __post_init__(self):
        if self.reference_yaw_accel_radps2 is not None and not self.reference_yaw_accel_radps2 > 0:
            raise ValueError(f"reference_yaw_accel_radps2 must be > 0 (got {self.reference_yaw_accel_radps2})")
        if self.formation_mode not in FORMATION_MODES:
            raise ValueError(f"formation_mode must be one of {FORMATION_MODES} (got {self.formation_mode!r})")


FORMATION_MODES = ("rigid", "path")


def final_braking_m(plan: LeaderPlan) -> float:
    """[m] the travel of the plan's final deceleration to rest (0 when it does not end at rest)."""
    t = docking_start_s(plan)
    if not np.isfinite(t):
        return 0.0
    return float(plan.speed_at(t) ** 2 / (2.0 * abs(plan.segments[int(plan.segment_index(t))].accel_mps2)))


def docking_start_s(plan: LeaderPlan) -> float:
    """Start of the plan's final deceleration to rest (inf when the plan does not end at rest)."""
    starts, speeds = plan._edges()
    if abs(speeds[-1]) > 1e-9:
        return np.inf
    for i in range(len(plan.segments) - 1, -1, -1):
        if plan.segments[i].accel_mps2 < 0:
            return float(starts[i])
    return np.inf


def final_straight_m(omega_radps, left_m) -> np.ndarray:
    """[m] per pair, the travel after the last turning step: omega_radps (K, M) the (shaped) plan's yaw
    rate per step, left_m (K, M) its travel still to go from each step (all of it for no turn)."""
    turning = np.abs(omega_radps) > 1e-12
    any_turn = turning.any(axis=0)
    last = len(turning) - 1 - np.argmax(turning[::-1], axis=0)  # the last turning step of each pair
    after = np.minimum(last + 1, len(left_m) - 1)
    return np.where(any_turn, left_m[after, np.arange(left_m.shape[1])], left_m[0])


def smoothstep(u):
    """3u^2 - 2u^3 on [0, 1] and its derivative."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u)


DOCK_NEEDS_SPACINGS = 1.0  # a docking path is planned when the final straight is shorter than this many L_lvf
DOCK_PLAN_SPACINGS = 2.0  # the docking path is planned when the plan has this many L_lvf of travel left
DOCK_STRAIGHT_SPACINGS = 0.1  # the planned transition ends with this many L_lvf of straight to go
DOCK_GRID = 4000  # samples of the planned docking path
DOCK_IRLS = 30  # reweighting passes (the first is least squares)
DOCK_NEWTON = 20  # at most this many Newton passes after them, with the weights fixed
DOCK_RESID = 1e-9  # [m, rad] the end conditions hold to this
DOCK_BASIS = 12  # curvature shapes of the transition (two fix its end, the rest minimise the yaw acceleration)
SPEED_SCALE_TOL = 1e-3  # a virtual leader off its predicted speed by more than this share is predicted at its own
REPLAN_TOL_M = 1e-3  # [m] the docking path is re-planned on the measured braking where the docking pose moves more


def prediction_tables(plans, t_grid, dt_s: float, yaw_accel_radps2: float) -> dict[str, np.ndarray]:
    """The leader plans a docking prediction assumes, tabulated on t_grid (a column per plan): speed,
    yaw rate shaped to yaw_accel_radps2 (`shape_yaw_rate`), travel (trapezoidal), the path's curvature
    (at a standstill: the last moving step's), each (steps, n), and `end_k` (1, n), each plan's last step."""
    speed = np.stack([p.speed_at(t_grid) for p in plans], axis=1)
    omega = shape_yaw_rate(np.stack([p.omega_at(t_grid) for p in plans], axis=1), dt_s, yaw_accel_radps2)
    travel = np.concatenate([np.zeros((1, len(plans))), np.cumsum(0.5 * (speed[1:] + speed[:-1]) * dt_s, axis=0)])
    moving = speed > 1e-9
    kappa = np.where(moving, omega / np.where(moving, speed, 1.0), np.nan)
    kappa[0] = np.where(moving[0], kappa[0], 0.0)
    kappa = pd.DataFrame(kappa).ffill().to_numpy()
    end_k = np.array([[int(np.ceil(p.end_s / dt_s)) for p in plans]])  # (1, n)
    return dict(speed=speed, omega=omega, travel=travel, kappa=kappa, end_k=end_k)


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
    for it in range(DOCK_IRLS + DOCK_NEWTON):
        r = resid(c)
        if it >= DOCK_IRLS and np.all(np.abs(r) < DOCK_RESID):
            break
        if 0 < it < DOCK_IRLS:  # iteratively reweighted: from the least-squares shape towards the smallest peak (L^p, p = 6)
            alpha = np.abs(a0 + amat @ c)
            wts = 0.5 * wts + 0.5 * (alpha / alpha.max()) ** 4 + 1e-4
        # (then, with the weights fixed, Newton until the end conditions hold: a transition that ends
        # off the docking line would send the reference sideways along the final straight)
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


@dataclass
class PairState:
    """Everything a pair simulation changes from step to step: plain arrays over M pairs."""

    leader: AgvState  # control point: front axle
    follower: AgvState  # control point: rear axle
    vl: AgvState  # the virtual leader
    ctrl_leader: np.ndarray  # (M, k) the leaders' controller state
    ctrl_follower: np.ndarray
    fifo_leader: np.ndarray  # (M, 2 d) commands in the actuator delay line (speeds, then yaw rates; oldest first)
    fifo_follower: np.ndarray
    latched_stop: np.ndarray  # bool: a reported fault stopped the pair
    mode: np.ndarray  # int8: the supervisor's mode
    vl_accel_mps2: np.ndarray  # the virtual leader's acceleration of the previous step
    leader_s_m: np.ndarray  # [m] arc length of the leader's control point
    docked: np.ndarray  # bool: path mode, the docking blend has reached the rigid geometry
    k: int = 0  # steps done


BACKENDS = ("kernel", "numpy")


class PairSimulation:
    """M pairs sharing one configuration (initial poses and leader plans may differ per pair).

    `plans`: one leader plan per pair (default: `config.plan` for all). `predicted_plans`: what the
    docking prediction assumes the leaders run (default: the plans themselves; a model mismatch
    when they differ).

    `backend`: "kernel" runs the control step compiled (`portsim.core.kernel.control_step`, the
    network fleet's kernel), "numpy" the reference (`portsim.core.control.control_step`)."""

    def __init__(self, config: PairConfig, n_pairs: int = 1, leader0: AgvState | None = None, follower0: AgvState | None = None,
                 backend: str = "kernel", plans: tuple[LeaderPlan, ...] | None = None,
                 predicted_plans: tuple[LeaderPlan, ...] | None = None):
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS} (got {backend!r})")
        self.cfg = config
        self.m = n_pairs
        self.backend = backend
        c = config
        leader = leader0.copy() if leader0 is not None else AgvState(
            np.full(n_pairs, c.leader_pose[0]), np.full(n_pairs, c.leader_pose[1]), np.full(n_pairs, c.leader_pose[2]),
            np.full(n_pairs, c.leader_speed_mps))
        follower = follower0.copy() if follower0 is not None else AgvState(
            np.full(n_pairs, c.follower_pose[0]), np.full(n_pairs, c.follower_pose[1]), np.full(n_pairs, c.follower_pose[2]),
            np.full(n_pairs, c.follower_speed_mps))
        # the virtual leader starts where the leader is, at the plan's initial speed
        plans = tuple(plans) if plans is not None else (c.plan,) * n_pairs
        predicted_plans = tuple(predicted_plans) if predicted_plans is not None else plans
        if len(plans) != n_pairs or len(predicted_plans) != n_pairs:
            raise ValueError(f"need one plan per pair ({n_pairs}), got {len(plans)} / {len(predicted_plans)}")
        vl = AgvState(leader.x_m, leader.y_m, leader.theta_rad, np.array([p.initial_speed_mps for p in plans]))
        # one controller per role, built the same way as the network fleet's (limits, delay, dt)
        self.leader_ctrl: Controller = make_controller(c.controller, c.gains, c.leader_limits, c.dt_s, c.actuator_delay_s,
                                                         c.noise.sensing, c.noise)
        self.follower_ctrl: Controller = make_controller(c.controller, c.gains, c.follower_limits, c.dt_s, c.actuator_delay_s,
                                                           c.noise.sensing, c.noise)
        self._lim_l, self._lim_f = c.leader_limits.as_array(), c.follower_limits.as_array()
        n_delay = int(round(c.actuator_delay_s / c.dt_s))

        def fifo(st: AgvState):
            return np.concatenate([np.repeat(st.speed_mps[:, None], n_delay, 1), np.repeat(st.omega_radps[:, None], n_delay, 1)], 1)

        self.state = PairState(leader, follower, vl, self.leader_ctrl.init_state(n_pairs),
                               self.follower_ctrl.init_state(n_pairs), fifo(leader), fifo(follower),
                               np.zeros(n_pairs, dtype=bool), np.zeros(n_pairs, dtype=np.int8), np.zeros(n_pairs),
                               np.zeros(n_pairs), np.zeros(n_pairs, dtype=bool))
        # beyond the paper: path mode, docking blend, sensor noise, actuator delay
        self.path = PathBuffer(int(round(c.duration_s / c.dt_s)) + 2, n_pairs) if c.formation_mode == "path" else None
        self._t_dock = np.array([docking_start_s(p) for p in plans])  # (M,)
        self._dock_len = c.dock_blend_m if c.dock_blend_m is not None else 0.25 * c.spacing_m
        # path mode: a docking path is planned, per pair where one is due (`_needs_plan`, below), when
        # the plan has DOCK_PLAN_SPACINGS L_lvf of travel left, onto the leader's predicted final straight
        self._dock_plans: list[dict | None] = [None] * n_pairs
        # the virtual leader's speed over its predicted plan's at the same progress, measured until the
        # docking path is planned or the leader brakes (`_measure_speed`), and the predicted plans'
        # final braking distances: a leader at scale times its plan's speed stops scale^2 as far on
        self._speed_scale = np.ones(n_pairs)
        self._pred_braking_m = np.array([final_braking_m(p) for p in predicted_plans])
        self._noisy = c.noise.sensing
        self._rngs = [streams.rng(c.noise_seed, streams.PAIR_NOISE, i) for i in range(n_pairs)] if self._noisy else None
        # the lateral gust on the leaders (first M) and the followers (last M); its own generator
        self._gust = NoiseSource(c.noise, 2 * n_pairs, streams.key(c.noise_seed, streams.PAIR_GUST), c.dt_s)
        # the plans depend on time only: tabulate them once per step (and one past the end), (steps, M)
        n = int(round(c.duration_s / c.dt_s)) + 2
        t_grid = np.arange(n + 1) * c.dt_s
        self._plan_speed = np.stack([p.speed_at(t_grid) for p in plans], axis=1)
        self._plan_omega = np.stack([p.omega_at(t_grid) for p in plans], axis=1)
        # the plans made feasible for an angular-acceleration limit, ahead of the run
        self._plan_omega = shape_yaw_rate(self._plan_omega, c.dt_s, c.shaping_yaw_accel_radps2)
        # the predicted plans likewise, with their travel and curvature (`prediction_tables`): the
        # prediction is synchronised to the leader's measured progress along the path, not to the clock
        # (a leader faster or slower than its plan is on the same path, elsewhere in time)
        self._t_grid = t_grid
        self._predicted_plans = predicted_plans
        self._pred = prediction_tables(predicted_plans, t_grid, c.dt_s, c.shaping_yaw_accel_radps2)
        n_end = int(round(c.duration_s / c.dt_s))
        # path mode: a docking path is due only where the leader's (shaped) path cannot hold the docking
        # pose: its final straight is shorter than DOCK_NEEDS_SPACINGS L_lvf, so at the stop the
        # follower's path reference would still be on (or just off) the turn while the rigid docking pose
        # is on the straight's line. On a longer straight the path reference at the stop is the docking
        # pose itself, and leaving the path earlier would only cut the turn. It needs a leader that does
        # not depend on the follower
        can_plan = self.path is not None and not c.faults and not c.supervisor.feedback
        left_m = self._pred["travel"][n_end] - self._pred["travel"][:n_end]  # the predicted travel still to go
        straight_m = final_straight_m(self._pred["omega"][:n_end], left_m)
        self._needs_plan = can_plan & np.isfinite(self._t_dock) & (straight_m < DOCK_NEEDS_SPACINGS * c.spacing_m)

    # views of the state (read by tests and the reproduction)
    @property
    def leader(self) -> AgvState:
        return self.state.leader

    @property
    def follower(self) -> AgvState:
        return self.state.follower

    @property
    def vl(self) -> AgvState:
        return self.state.vl

    @property
    def k(self) -> int:
        return self.state.k

    @property
    def latched_stop(self) -> np.ndarray:
        return self.state.latched_stop

    @property
    def t_s(self) -> float:
        return self.state.k * self.cfg.dt_s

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

    def _measured(self, state: AgvState, noisy: bool) -> AgvState:
        """The pose the controllers see: the true one plus Gaussian sensor noise (rates exact)."""
        if not noisy:
            return state
        nz = self.cfg.noise
        draw = np.array([r.standard_normal(3) for r in self._rngs])  # (M, 3), one stream per pair
        return AgvState.raw(state.x_m + nz.position_std_m * draw[:, 0], state.y_m + nz.position_std_m * draw[:, 1],
                            state.theta_rad + nz.heading_std_rad * draw[:, 2], state.speed_mps, state.omega_radps)

    def _control(self, ctrl: Controller, ctrl_state, lim, agv: AgvState, err, v_ref, w_ref, course_offset, course_speed,
                 fifo, frozen, stop, gust_rad, plant):
        """The control step (one implementation for both simulations, compiled or numpy)."""
        m, dt = self.m, self.cfg.dt_s
        arr = lambda a: np.ascontiguousarray(np.broadcast_to(np.asarray(a, float), (m,)))  # noqa: E731
        args = (agv.x_m, agv.y_m, agv.theta_rad, agv.speed_mps, agv.omega_radps, arr(err.x_e), arr(err.y_e),
                arr(err.theta_e), arr(v_ref), arr(w_ref), arr(course_offset), arr(course_speed))
        if self.backend == "numpy":
            return control_step(ctrl, ctrl_state, lim, *args, dt, actuator_fifo=fifo, frozen=frozen, stop=stop,
                                stop_decel_mps2=self.cfg.supervisor.stop_decel_mps2, plant=plant, gust_rad=gust_rad)
        from portsim.core import kernel  # compiled on first use (cached on disk)

        x, y, th, v, w = (a.copy() for a in args[:5])
        ctrl_state, fifo = ctrl_state.copy(), fifo.copy()
        kernel.control_step(ctrl.code, ctrl.params, ctrl_state, lim, x, y, th, v, w, *args[5:], dt, np.full(m, np.inf),
                            fifo, frozen, stop, self.cfg.supervisor.stop_decel_mps2, np.array(plant), arr(gust_rad))
        return x, y, th, v, w, ctrl_state, fifo

    def _dock_weight(self, s: PairState, path, t_s: float, vl_speed_mps, vl_accel_mps2):
        """Path mode: weight of the rigid geometry in the follower's reference (0: on the leader's path,
        1: docked) and its time derivative, and the new `docked` flags. In the plan's final deceleration
        to rest (or a reported-fault stop) the virtual leader's distance to go is d = v^2 / (2 |a|); the
        weight rises smoothly as d falls from `dock_blend_m` to 0. Late on purpose: while the leader is
        still near a turn the rigid point is far inside the path (2.9 m at S3's turn exit); over the last
        metres it is within centimetres of the path point, so the blend asks for a feasible correction."""
        if path is None:
            return 0.0, 0.0, s.docked
        docking = (t_s >= self._t_dock - 1e-9) | s.latched_stop
        v = np.maximum(np.asarray(vl_speed_mps, float), 0.0)
        braking = np.asarray(vl_accel_mps2, float) < -1e-9
        d_go = np.where(braking, v * v / (2.0 * np.abs(np.where(braking, vl_accel_mps2, -1.0))), np.where(v < 1e-9, 0.0, np.inf))
        docked = s.docked | (docking & (d_go <= 1e-9))
        u = np.where(docking, 1.0 - d_go / self._dock_len, 0.0)
        u = np.where(docked, 1.0, u)
        w, dw_du = smoothstep(u)
        return w, np.where(docking & (u < 1.0), dw_du * v / self._dock_len, 0.0), docked

    def _braking(self, s: PairState) -> np.ndarray:
        """(M,) bool: the virtual leader's last step was wholly in its plan's final deceleration to rest,
        so its deceleration (`s.vl_accel_mps2`) and with it its stop are measured."""
        return ((s.k - 1) * self.cfg.dt_s >= self._t_dock - 1e-9) & (s.vl_accel_mps2 < -1e-9)

    def _tables(self, idx, scale):
        """The prediction tables of the pairs `idx` (`prediction_tables`): their predicted plans, those
        with scale != 1 driven at scale times the speed (`LeaderPlan.at_speed`)."""
        out = {k: v[:, idx].copy() for k, v in self._pred.items()}
        off = np.flatnonzero(scale != 1.0)
        if off.size:
            c = self.cfg
            tab = prediction_tables([self._predicted_plans[idx[j]].at_speed(scale[j]) for j in off], self._t_grid,
                                    c.dt_s, c.shaping_yaw_accel_radps2)
            for k in out:
                out[k][:, off] = tab[k]
        return out

    def _measured_braking(self, s: PairState, idx):
        """For the pairs `idx` whose virtual leader brakes (`_braking`): (v0, a, s_from), its speed and
        deceleration now and the leader's travel, for `_predict_leader`; a = 0 for the others."""
        a_m = np.where(self._braking(s)[idx], s.vl_accel_mps2[idx], 0.0)
        return s.vl.speed_mps[idx], a_m, s.leader_s_m[idx]

    def _measure_speed(self, s: PairState) -> None:
        """`_speed_scale` of the pairs that will plan a docking path and have not yet, while their virtual
        leaders do not brake: its speed over the predicted plan's at the leader's progress, 1 within
        SPEED_SCALE_TOL (a leader on its plan)."""
        idx = np.flatnonzero(self._needs_plan & ~self._braking(s) & np.array([p is None for p in self._dock_plans]))
        if idx.size == 0:
            return
        v_pred = self._pred["speed"][self._progress_step(idx, s.leader_s_m[idx]), idx]
        moving = v_pred > 1e-9
        scale = np.where(moving, s.vl.speed_mps[idx] / np.where(moving, v_pred, 1.0), 1.0)
        self._speed_scale[idx] = np.where(np.abs(scale - 1.0) > SPEED_SCALE_TOL, scale, 1.0)

    def _plan_docking(self, s: PairState, idx: np.ndarray, xp, yp, thp) -> None:
        """For the pairs `idx`: plan the follower's docking path from its current path reference
        (xp, yp, thp, (M,)) (`_docking_paths`) on the leader's prediction: the predicted plan, at the
        virtual leader's measured speed where it runs off the plan's by more than SPEED_SCALE_TOL, and
        braking as measured where it already brakes (`_measured_braking`)."""
        sb, _, _, _, vb, wb = self.path.view()
        vl = s.vl
        scale = self._speed_scale[idx]
        braking = self._braking(s)[idx]
        tab = self._tables(idx, scale)
        plans = self._docking_paths(s.k, idx, (vl.x_m[idx], vl.y_m[idx], vl.theta_rad[idx]), s.leader_s_m[idx],
                                    sb[:, idx], vb[:, idx], wb[:, idx], xp[idx], yp[idx], thp[idx], tab,
                                    self._measured_braking(s, idx) if braking.any() else None)
        for j, (i, plan) in enumerate(zip(idx, plans)):
            self._dock_plans[i] = dict(plan, scale=float(scale[j]), measured=bool(braking[j]))

    def _replan_docking(self, s: PairState, idx: np.ndarray) -> None:
        """For the pairs `idx`, planned before their leaders braked and now braking: the leader predicted
        again with its measured braking (`_measured_braking`); where it now stops with a docking pose
        more than REPLAN_TOL_M from the planned one, the docking path is re-planned on it. The transition
        stays (the follower is on it), only its straight changes: onto the measured docking pose's
        projection on the transition's end line, run from the follower's reference now to it over the
        leader's measured travel to go (a new `ratio`), the leader's prediction replaced by the measured
        one. The docking pose's offset from that line (the measured pose against the predicted) is left
        to the docking blend (`offset`: the anchor carries it, so the blend ends on the measured pose).
        A docking pose behind the transition's end: the path is cut at the transition's point nearest it
        (the follower stops there: what a braking shorter than predicted costs)."""
        c = self.cfg
        tab = self._tables(idx, np.array([self._dock_plans[i]["scale"] for i in idx]))
        braking = self._measured_braking(s, idx)
        v0, a_m, s_l = braking
        n_steps = int(np.ceil((v0 / np.abs(a_m)).max() / c.dt_s)) + int(round(2.0 / c.dt_s))
        lx, ly, lth, lv, lw = self._predict_leader(tab, np.zeros(len(idx), dtype=int), s.vl.x_m[idx], s.vl.y_m[idx],
                                                   s.vl.theta_rad[idx], n_steps, braking)
        travelled = np.concatenate([np.zeros((1, len(idx))), np.cumsum(lv[:-1] * c.dt_s, axis=0)])
        xd, yd, thd = virtual_follower(lx[-1], ly[-1], lth[-1], c.spacing_m)
        for j, i in enumerate(idx):
            p = self._dock_plans[i]
            p["measured"] = True
            px, py, _ = virtual_follower(*(p["lead"][r, -1] for r in range(3)), c.spacing_m)
            if np.hypot(xd[j] - px, yd[j] - py) <= REPLAN_TOL_M:
                continue
            ss, x, y, th, kap, alpha = p["path"]
            n_tr = DOCK_GRID + 1  # the transition's samples (then at most one more: the straight's end)
            ce, se = np.cos(th[n_tr - 1]), np.sin(th[n_tr - 1])
            along = ce * (xd[j] - x[n_tr - 1]) + se * (yd[j] - y[n_tr - 1])
            if along >= 0.0:
                path = (np.append(ss[:n_tr], ss[n_tr - 1] + along), np.append(x[:n_tr], x[n_tr - 1] + ce * along),
                        np.append(y[:n_tr], y[n_tr - 1] + se * along), np.append(th[:n_tr], th[n_tr - 1]),
                        np.append(kap[:n_tr], 0.0), np.append(alpha[:n_tr], 0.0))
            else:
                ahead = np.cos(thd[j]) * (xd[j] - x[:n_tr]) + np.sin(thd[j]) * (yd[j] - y[:n_tr])
                path = tuple(a[:max(int(np.argmax(ahead <= 0.0)), 2)] for a in (ss, x, y, th, kap, alpha))
            sig_now = p["sig0"] + (s_l[j] - p["s0"]) * p["ratio"]
            ratio = max(path[0][-1] - sig_now, 0.0) / max(travelled[-1, j], 1e-12)
            offset = np.array([path[1][-1] - xd[j], path[2][-1] - yd[j], wrap_angle(path[3][-1] - thd[j])])
            self._dock_plans[i] = dict(p, s0=float(s_l[j]), sig0=float(sig_now), ratio=ratio, path=path, offset=offset,
                                       lead=np.stack([lx[:, j], ly[:, j], lth[:, j], lv[:, j], lw[:, j]]),
                                       lead_travel=travelled[:, j])

    def _progress_step(self, idx, leader_s_m) -> np.ndarray:
        """The step at which each pair's predicted plan has the leader's progress (the prediction is
        synchronised by travel)."""
        return np.array([int(np.searchsorted(self._pred["travel"][:, i], s_l)) for i, s_l in zip(idx, leader_s_m)])

    def _docking_paths(self, k: int, idx, vl0, leader_s_m, sb, vb, wb, xp, yp, thp, tab, braking=None) -> list[dict]:
        """The docking path of each pair in `idx`, planned at step k: predict the leader to the end of its
        plan (`_predict_leader` on the tables `tab` of `idx`, from the virtual leaders' poses vl0 = (x, y,
        theta); with `braking`, as measured) and plan from the
        follower's path reference (xp, yp, thp) onto the backward extension of the leader's predicted
        final straight, ending L_lvf behind the leader's predicted final pose (`plan_docking_path`).
        leader_s_m: the leaders' arc length now; sb, vb, wb (steps, len(idx)): their recorded path
        (arc length, speed, yaw rate). Each result a dict (k0, s0, sig0 (the path's arc length at s0: 0),
        ratio, path, offset (of the anchor: 0), lead: the predicted
        leader's rows and their travel, and what the follower needs on the path: yaw_accel_radps2 (its
        peak), curvature_per_m (its largest), overshoot_m (how far the path ends from the docking pose))."""
        c = self.cfg
        # where the predicted plan has the leader's progress; from there to its end (the leader is at
        # rest once its plan has ended and it has settled: no need to predict further)
        k_from = np.array([int(np.searchsorted(tab["travel"][:, j], s_l)) for j, s_l in enumerate(leader_s_m)])
        n_steps = int((tab["end_k"] - k_from).max()) + int(round(2.0 / c.dt_s))
        if braking is not None:
            v0, a_m, _ = braking
            t_stop = np.where(a_m < 0, v0 / np.abs(np.where(a_m < 0, a_m, -1.0)), 0.0)
            n_steps = max(n_steps, int(np.ceil(t_stop.max() / c.dt_s)) + int(round(2.0 / c.dt_s)))
        lx, ly, lth, lv, lw = self._predict_leader(tab, k_from, *vl0, n_steps, braking)  # (n_steps + 1, len(idx))
        xd, yd, thd = virtual_follower(lx[-1], ly[-1], lth[-1], c.spacing_m)
        travelled = np.concatenate([np.zeros((1, len(idx))), np.cumsum(lv[:-1] * c.dt_s, axis=0)])  # (steps + 1, .)
        dist = travelled[-1]  # the leader's remaining travel (a cumulative sum: the same bits for any batch)
        t_rel = np.arange(travelled.shape[0]) * c.dt_s
        kb = np.where(vb > 1e-12, wb / np.where(vb > 1e-12, vb, 1.0), 0.0)  # recorded curvature
        kl = np.where(lv > 1e-12, lw / np.where(lv > 1e-12, lv, 1.0), 0.0)  # predicted curvature
        out = []
        for j in range(len(idx)):
            # the transition is uniform in time (the yaw acceleration is what is bounded), until the
            # leader has DOCK_STRAIGHT_SPACINGS L_lvf left
            t1 = np.interp(dist[j] - DOCK_STRAIGHT_SPACINGS * c.spacing_m, travelled[:, j], t_rel)
            t_tr = np.linspace(0.0, t1, DOCK_GRID + 1)
            sig_tr = np.interp(t_tr, t_rel, travelled[:, j])
            v_tr = np.interp(t_tr, t_rel, lv[:, j])
            # the leader's path ahead of the reference point: recorded up to the leader, then predicted
            s_all = np.concatenate([sb[:, j], leader_s_m[j] + travelled[:, j]])
            k_all = np.concatenate([kb[:, j], kl[:, j]])
            k_tr = np.interp(leader_s_m[j] - c.spacing_m + sig_tr, s_all, k_all)
            path = plan_docking_path((xp[j], yp[j], thp[j]), k_tr, (xd[j], yd[j], thd[j]), sig_tr, v_tr, t_tr)
            ratio = path[0][-1] / max(dist[j], 1e-12)  # the follower's speed along the path over the leader's
            yaw_accel = float(np.abs(np.gradient(ratio * v_tr * path[4][:len(t_tr)], t_tr)).max())
            out.append(dict(k0=k, s0=float(leader_s_m[j]), sig0=0.0, ratio=ratio, path=path, offset=np.zeros(3),
                            lead=np.stack([lx[:, j], ly[:, j], lth[:, j], lv[:, j], lw[:, j]]),
                            lead_travel=travelled[:, j], yaw_accel_radps2=yaw_accel,
                            curvature_per_m=float(np.abs(path[4]).max()),
                            overshoot_m=float(np.hypot(path[1][-1] - xd[j], path[2][-1] - yd[j]))))
        return out

    @property
    def docking_path_due(self) -> np.ndarray:
        """(M,) bool: pairs whose follower leaves the leader's path on a planned docking path."""
        return self._needs_plan.copy()

    def docking_demand(self) -> dict[str, np.ndarray]:
        """Before the run, per pair ((M,) arrays): what its follower would need on its docking path, the
        peak yaw acceleration (`yaw_accel_radps2`) and the largest curvature (`curvature_per_m`), and how
        far the path ends from the docking pose (`overshoot_m`: the transition has the leader's travel for
        its length; where the follower's way is shorter it runs past the pose). Where one is due
        (`docking_path_due`) it is planned as in the run, at the step the run plans it, from the noise-free prediction of the leader from its initial state and
        the follower's reference on that predicted path; elsewhere the follower drives the leader's
        (shaped) path and both are reported as 0."""
        c, vl = self.cfg, self.state.vl
        keys = ("yaw_accel_radps2", "curvature_per_m", "overshoot_m")
        out = {k: np.zeros(self.m) for k in keys}
        idx = np.flatnonzero(self._needs_plan)
        if idx.size == 0:
            return out
        n_all = int(round(c.duration_s / c.dt_s))
        tab = self._tables(idx, np.ones(len(idx)))
        lx, ly, lth, lv, lw = self._predict_leader(tab, np.zeros(len(idx), dtype=int), vl.x_m[idx], vl.y_m[idx],
                                                   vl.theta_rad[idx], n_all)
        s_m = np.concatenate([np.zeros((1, len(idx))), np.cumsum(lv[:-1] * c.dt_s, axis=0)])
        for j, i in enumerate(idx):
            k = int(np.argmax(s_m[-1, j] - s_m[:, j] <= DOCK_PLAN_SPACINGS * c.spacing_m))
            buf = PathBuffer(k + 1, 1)  # the leader's path up to step k, as the run records it
            for r in range(k):
                buf.append(*(a[r:r + 1, j] for a in (s_m, lx, ly, lth, lv, lw)))
            xp, yp, thp, _ = path_reference(buf, s_m[k:k + 1, j], c.spacing_m)
            sb, _, _, _, vb, wb = buf.view()
            plan, = self._docking_paths(k, idx[j:j + 1], tuple(a[k:k + 1, j] for a in (lx, ly, lth)), s_m[k:k + 1, j],
                                        sb, vb, wb, xp, yp, thp, {key: v[:, j:j + 1] for key, v in tab.items()})
            for k in keys:
                out[k][i] = plan[k]
        return out

    def _predict_leader(self, tab, k_from: np.ndarray, x, y, th, n_steps: int, braking=None):
        """Leaders predicted over n_steps as their virtual leaders on the prediction tables `tab` (of
        `prediction_tables`, a column per leader) from the tables' steps k_from on (the supervisor without
        feedback, exact arcs), starting at the pose x, y, th at the tables' speed there: the leader tracks a
        reference that is feasible for it (`shaping_yaw_accel_radps2`), and its tracking residual is what the
        docking blend's measured-minus-predicted term takes up. `braking` (v0, a, s_from), where a < 0:
        that leader brakes as measured instead, from v0 at a to rest, on the tables' path (their curvature
        at the travel from s_from on). Returns (x, y, theta, v, omega), each (n_steps + 1, n): row r the
        pose after r steps and the rates held over the step after it."""
        c, dt = self.cfg, self.cfg.dt_s
        n = len(k_from)
        no = np.zeros(n, dtype=bool)
        sup = replace(c.supervisor, feedback=False)
        speed_tab, omega_tab = tab["speed"], tab["omega"]
        last = len(speed_tab) - 2
        cols = np.arange(n)
        v = speed_tab[np.minimum(k_from, last), cols]
        if braking is not None:
            v0, a_m, s_from = braking
            meas = a_m < 0
            r_s = np.arange(n_steps + 1)[:, None] * dt
            v_tab = np.maximum(v0 + a_m * r_s, 0.0)  # (steps + 1, n)
            trav = np.concatenate([np.zeros((1, n)), np.cumsum(0.5 * (v_tab[1:] + v_tab[:-1]) * dt, axis=0)])
            k_tab = np.stack([np.interp(s_from[j] + trav[:, j], tab["travel"][:, j], tab["kappa"][:, j]) for j in range(n)],
                             axis=1)
            v = np.where(meas, v0, v)
        rows = []
        for r in range(n_steps):
            kk = np.minimum(k_from + r, last)
            sp, sp1, om = speed_tab[kk, cols], speed_tab[kk + 1, cols], omega_tab[kk, cols]
            if braking is not None:
                sp, sp1, om = (np.where(meas, v_tab[r], sp), np.where(meas, v_tab[r + 1], sp1),
                               np.where(meas, k_tab[r] * v_tab[r], om))
            accel, omega, _, _ = supervise(sup, no, no, no, v, sp, sp1, om, no, no, dt)
            v_mid = v + 0.5 * accel * dt
            omega = np.broadcast_to(omega, x.shape)
            rows.append((x, y, th, v_mid, omega))
            x, y, th = integrate_pose(x, y, th, v_mid, omega, dt)
            v = v + accel * dt
        rows.append((x, y, th, np.zeros_like(x), np.zeros_like(x)))
        return tuple(np.stack(a) for a in zip(*rows))

    def _anchor(self, s: PairState, xp, yp, thp, kp):
        """The follower's reference before the docking blend, per pair: the planned docking path where
        one is planned (at the leader's progress since the plan), else the leader's path (xp, yp, thp, kp).
        Returns ((x, y, theta, kappa), ratio, (x, y, theta, v, omega) of the predicted leader (NaN for
        unplanned pairs; shifted by a re-planned path's `offset`, so its rigid point ends on the path's
        end), planned mask, the heading offset the anchor adds (rad; 0 but on a re-planned path))."""
        ref = np.stack([xp, yp, thp, kp]).astype(float)
        ratio = np.ones(self.m)
        lead = np.full((5, self.m), np.nan)
        head_off = np.zeros(self.m)
        planned = np.array([p is not None for p in self._dock_plans])
        for i in np.flatnonzero(planned):
            p = self._dock_plans[i]
            ss, x, y, th, kap, _ = p["path"]
            sig = p["sig0"] + (s.leader_s_m[i] - p["s0"]) * p["ratio"]
            ref[:, i] = [np.interp(sig, ss, x), np.interp(sig, ss, y), np.interp(sig, ss, th), np.interp(sig, ss, kap)]
            ratio[i] = p["ratio"]
            # the predicted leader at the real leader's progress since the plan (interpolated: one step
            # of the prediction is v dt, centimetres)
            d = s.leader_s_m[i] - p["s0"]
            lead[:, i] = [np.interp(d, p["lead_travel"], row) for row in p["lead"]]
            lead[:2, i] += p["offset"][:2]  # a translation: the rigid point moves by as much
            head_off[i] = p["offset"][2]
        return ref, ratio, lead, planned, head_off

    def step(self) -> dict[str, np.ndarray]:
        """Advance one control period; returns what held over it (for logging)."""
        self.state, held = self.advance(self.state)
        return held

    def advance(self, s: PairState) -> tuple[PairState, dict[str, np.ndarray]]:
        """One control period from state `s`: (next state, what held over it)."""
        c, dt, t = self.cfg, self.cfg.dt_s, s.k * self.cfg.dt_s
        path = self.path
        noisy = self._noisy
        m = self.m
        L, F, VL = s.leader, s.follower, s.vl
        Lm, Fm = self._measured(L, noisy), self._measured(F, noisy)
        xvf, yvf, thvf = virtual_follower(Lm.x_m, Lm.y_m, Lm.theta_rad, c.spacing_m)
        err_l = tracking_error(VL.x_m, VL.y_m, VL.theta_rad, Lm.x_m, Lm.y_m, Lm.theta_rad)
        dock_w, dock_dw, docked = self._dock_weight(s, path, t, VL.speed_mps, s.vl_accel_mps2)
        if path is not None:
            if path.n == 0:  # no leader history yet: the straight line behind the leader
                xp, yp, thp, kp = xvf, yvf, thvf, np.zeros(m)
            else:
                xp, yp, thp, kp = path_reference(path, s.leader_s_m, c.spacing_m)
            # the predicted plan's travel left from the leader's progress (at the leader's measured speed)
            self._measure_speed(s)
            left_m = self._pred["travel"][-1] - s.leader_s_m + (self._speed_scale ** 2 - 1.0) * self._pred_braking_m
            due = self._needs_plan & (left_m <= DOCK_PLAN_SPACINGS * c.spacing_m)
            due &= np.array([p is None for p in self._dock_plans])
            if due.any():
                self._plan_docking(s, np.flatnonzero(due), xp, yp, thp)
            # planned before the leader braked, and it now brakes: its measured stop (`_replan_docking`)
            replan = self._braking(s) & np.array([p is not None and not p["measured"] for p in self._dock_plans])
            if replan.any():
                self._replan_docking(s, np.flatnonzero(replan))
            # the reference: the planned docking path (or the leader's path), plus, blended in over the
            # virtual leader's last dock_blend_m, the real leader's rigid point minus the anchor's: the
            # predicted leader's rigid point on a docking path (zero when the prediction is exact), the
            # path point itself elsewhere (the blend path -> rigid geometry)
            (xp, yp, thp, kp), ratio, pl, planned, head_off = self._anchor(s, xp, yp, thp, kp)
            xvp, yvp, thvp = virtual_follower(pl[0], pl[1], pl[2], c.spacing_m)
            xa, ya, tha = np.where(planned, xvp, xp), np.where(planned, yvp, yp), np.where(planned, thvp + head_off, thp)
            xref = xp + dock_w * (xvf - xa)
            yref = yp + dock_w * (yvf - ya)
            thref = thp + dock_w * wrap_angle(thvf - tha)
        else:
            xref, yref, thref = xvf, yvf, thvf
        err_f = tracking_error(xref, yref, thref, Fm.x_m, Fm.y_m, Fm.theta_rad)
        frozen_l, frozen_f, reported = self._faults(t)

        k = min(s.k, len(self._plan_speed) - 2)
        speed_tab, omega_tab = self._plan_speed, self._plan_omega
        # the weather of this period (the noise-free prediction: calm, as the plan assumes)
        gust = self._gust.gust(1)[0] if c.noise.gust_drift_std_rad > 0 else np.zeros(2 * m)
        plant = c.noise.plant
        accel_vl, omega_vl, mode, latched = supervise(
            c.supervisor, err_f.x_e, err_f.y_e, err_f.theta_e, VL.speed_mps, speed_tab[k], speed_tab[k + 1],
            omega_tab[k], reported, s.latched_stop, dt)
        speed_vl = VL.speed_mps + 0.5 * accel_vl * dt  # midpoint: exact for constant acceleration
        vl_accel = np.broadcast_to(np.asarray(accel_vl, float), (m,)).copy()

        # the leader tracks the virtual leader (its velocity points along its heading)
        xl, yl, thl, v_l, w_l, ctrl_l, fifo_l = self._control(
            self.leader_ctrl, s.ctrl_leader, self._lim_l, L, err_l, speed_vl, omega_vl, 0.0, speed_vl, s.fifo_leader,
            frozen_l, latched, gust[:m], plant)

        # reference rates: P_vf is rigid with the leader (velocity (v_l, -L_lvf omega_l) in the leader's
        # frame); on the path the point moves along its heading at v_l with yaw rate v_l kappa
        cl, sl = np.cos(thvf), np.sin(thvf)
        vrx, vry = v_l * cl + c.spacing_m * w_l * sl, v_l * sl - c.spacing_m * w_l * cl
        if path is not None:
            # the anchor's velocity and yaw rate: the predicted leader's rigid point on a docking path,
            # the path point (speed v_l, yaw rate v_l kappa) elsewhere
            # (the predicted leader is indexed by the real leader's progress, so its point moves at the
            # real leader's speed along the predicted path: v_l times the predicted curvature)
            cp, sp = np.cos(thvp), np.sin(thvp)
            k_pred = np.where(np.abs(pl[3]) > 1e-9, pl[4] / np.where(np.abs(pl[3]) > 1e-9, pl[3], 1.0), 0.0)
            vax = np.where(planned, v_l * (cp + c.spacing_m * k_pred * sp), v_l * np.cos(thp))
            vay = np.where(planned, v_l * (sp - c.spacing_m * k_pred * cp), v_l * np.sin(thp))
            wa = np.where(planned, v_l * k_pred, v_l * kp)
            u = dock_dw  # d(weight)/dt
            vx = ratio * v_l * np.cos(thp) + dock_w * (vrx - vax) + u * (xvf - xa)
            vy = ratio * v_l * np.sin(thp) + dock_w * (vry - vay) + u * (yvf - ya)
            w_ref = ratio * v_l * kp + dock_w * (w_l - wa) + u * wrap_angle(thvf - tha)
        else:
            vx, vy, w_ref = vrx, vry, w_l
        speed_course = np.hypot(vx, vy)
        course_offset = np.where(speed_course > 1e-9, wrap_angle(np.arctan2(vy, vx) - thref), 0.0)
        xf, yf, thf, v_f, w_f, ctrl_f, fifo_f = self._control(
            self.follower_ctrl, s.ctrl_follower, self._lim_f, F, err_f, v_l, w_ref, course_offset, speed_course,
            s.fifo_follower, frozen_f, latched, gust[m:], plant)
        if path is not None:
            path.append(s.leader_s_m, Lm.x_m, Lm.y_m, Lm.theta_rad, v_l, w_l)

        if noisy:  # log the true errors, not the measured ones
            xr, yr, thr = virtual_follower(L.x_m, L.y_m, L.theta_rad, c.spacing_m)
            if path is None:
                xref, yref, thref = xr, yr, thr
            else:
                xref, yref, thref = xp + dock_w * (xr - xa), yp + dock_w * (yr - ya), thp + dock_w * wrap_angle(thr - tha)
            err_f = tracking_error(xref, yref, thref, F.x_m, F.y_m, F.theta_rad)
            err_l = tracking_error(VL.x_m, VL.y_m, VL.theta_rad, L.x_m, L.y_m, L.theta_rad)
        held = {
            "x_e_m": err_f.x_e, "y_e_m": err_f.y_e, "theta_e_rad": err_f.theta_e,
            "leader_x_e_m": err_l.x_e, "leader_y_e_m": err_l.y_e, "leader_theta_e_rad": err_l.theta_e,
            "leader_x_m": L.x_m, "leader_y_m": L.y_m, "leader_theta_rad": L.theta_rad,
            "follower_x_m": F.x_m, "follower_y_m": F.y_m, "follower_theta_rad": F.theta_rad,
            "vl_x_m": VL.x_m, "vl_y_m": VL.y_m, "vl_theta_rad": VL.theta_rad,
            "leader_v_mps": v_l, "leader_omega_radps": w_l, "follower_v_mps": v_f, "follower_omega_radps": w_f,
            "vl_v_mps": speed_vl, "vl_omega_radps": omega_vl, "mode": mode,
            "v_ref_follower_mps": v_l,
            "ref_x_m": xref, "ref_y_m": yref, "ref_theta_rad": thref, "dock_weight": np.broadcast_to(dock_w, (m,)),
        }
        leader = AgvState.raw(xl, yl, thl, v_l, w_l)
        vl = AgvState.raw(*integrate_pose(VL.x_m, VL.y_m, VL.theta_rad, speed_vl, omega_vl, dt),
                          VL.speed_mps + accel_vl * dt, np.broadcast_to(omega_vl, VL.x_m.shape))
        if latched.any():
            # after a reported fault the pair parks where the leader stops: its reference sits on it
            for name in ("x_m", "y_m", "theta_rad", "speed_mps", "omega_radps"):
                setattr(vl, name, np.where(latched, getattr(leader, name), getattr(vl, name)))
        nxt = PairState(leader, AgvState.raw(xf, yf, thf, v_f, w_f), vl, ctrl_l, ctrl_f, fifo_l, fifo_f, latched, mode,
                        vl_accel, s.leader_s_m + v_l * dt, docked, s.k + 1)
        return nxt, held

    def run(self) -> FormationResult:
        n_steps = int(round(self.cfg.duration_s / self.cfg.dt_s))
        rows = []
        times = []
        for _ in range(n_steps):
            times.append(self.t_s)
            rows.append(self.step())
        # the final sample: pose at the end, last rates held
        last = dict(rows[-1])
        s = self.state
        L, F, VL = s.leader, s.follower, s.vl
        xvf, yvf, thvf = virtual_follower(L.x_m, L.y_m, L.theta_rad, self.cfg.spacing_m)
        if self.path is not None and not np.all(s.docked):  # final sample: the reference of that moment
            w, _, _ = self._dock_weight(s, self.path, self.t_s, VL.speed_mps, s.vl_accel_mps2)
            (xp, yp, thp, _), _, pl, planned, head_off = self._anchor(s, *path_reference(self.path, s.leader_s_m, self.cfg.spacing_m))
            xvp, yvp, thvp = virtual_follower(pl[0], pl[1], pl[2], self.cfg.spacing_m)
            xa, ya, tha = np.where(planned, xvp, xp), np.where(planned, yvp, yp), np.where(planned, thvp + head_off, thp)
            xvf, yvf, thvf = xp + w * (xvf - xa), yp + w * (yvf - ya), thp + w * wrap_angle(thvf - tha)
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


__all__ = ["BodyGeometry", "Fault", "PairConfig", "PairSimulation", "PairState", "FormationResult", "simulate_pair", "Mode"]
