"""Path-driven formation control of a fleet of small AGVs: the state, the roles and one call per SUMO step.

Every AGV is either a *driver* (alone, or the leader of a pair) or a *follower* coupled to a
driver. A driver's control point is its front axle; it tracks a virtual leader that runs along
its reference path (`PathBank`) at a speed bounded by the path's speed profile, the traffic
layer's cap (yielding) and the supervisor. A follower's control point is its rear axle; it tracks
the virtual follower P_vf of Eq. 7 built from its leader's pose (or, in path mode, the leader's
path L_lvf behind). Pairs are coupled and uncoupled at rest (`couple`, `uncouple`), which moves
the follower's control point between its axles.

The control step itself is `portsim.core.control.fleet_substep` (numpy reference) and its compiled
twin `portsim.core.kernel.fleet_advance`, which runs every AGV through all control periods of a
SUMO step in one call (`AgvFleet.advance`). This module owns the explicit state
(`portsim.core.control.FleetState`), the roles (`leader_of`, `follower`, arrays) and the bank.
Same controllers, limits and supervisor as `portsim.paper.simulation`.

Noise and weather (`FleetSettings.noise`, `portsim.core.noise`): the draws of each SUMO step are
made here with numpy, seeded by `noise_seed`, and handed to whichever backend runs, so the
kernel and the numpy reference see the same ones. `state` is always the TRUE pose (what SUMO,
the traffic layer and the docking log get); the controllers see the measured one.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from portsim.core.control import FleetLaw, FleetState, bank_interp, fleet_constants, fleet_substep
from portsim.core.controllers import make_controller
from portsim.core.kinematics import ActuatorLimits, AgvState
from portsim.core.noise import NoiseConfig, NoiseSource
from portsim.util import streams
from portsim.core.paths import Path
from portsim.core.supervisor import SupervisorConfig
from portsim.cosim import traffic

PATH_GAP_M = 1.0e6  # [m] arc-length offset between units' paths in the bank (keeps it monotonic)
NO_BOUND_MPS = 1.0e9  # [m/s] the bound row where there is none (finite: the bank interpolates it)
_STUB_ROWS = np.vstack([np.zeros((5, 2)), np.full((1, 2), NO_BOUND_MPS)])  # x, y, heading, curvature, profile, bound
BACKENDS = ("kernel", "numpy")
KERNEL_PARAMS_LEN = 32  # a controller's parameters as the kernel gets them, padded (the rac has 24, smc and pid 7)


class PathBank:
    """All units' paths in one monotonic table, so one look-up serves every unit."""

    def __init__(self, n_units: int):
        self.n = n_units
        self.paths: list[Path | None] = [None] * n_units
        self.profiles: list[np.ndarray | None] = [None] * n_units
        # each unit's part of the bank, (s, rows), made once per path: a rebuild only concatenates
        self._parts = [(u * PATH_GAP_M + np.array([0.0, 1.0]), _STUB_ROWS) for u in range(n_units)]  # 1 m stubs
        self._dirty = True

    def set(self, unit: int, path: Path, speed_profile_mps: np.ndarray, speed_bound_mps: np.ndarray | None = None) -> None:
        """`speed_bound_mps`: the envelope's static bound along the path (`core.paths.speed_bound`);
        None: no bound (`NO_BOUND_MPS`)."""
        self.paths[unit] = path
        self.profiles[unit] = speed_profile_mps
        bound = np.full(len(path.s_m), NO_BOUND_MPS) if speed_bound_mps is None else speed_bound_mps
        self._parts[unit] = (unit * PATH_GAP_M + path.s_m,
                             np.vstack([path.x_m, path.y_m, path.heading_rad, path.curvature_per_m, speed_profile_mps, bound]))
        self._dirty = True

    def _build(self):
        s, fields = [a for a, _ in self._parts], [b for _, b in self._parts]
        self.start_index = np.concatenate([[0], np.cumsum([len(a) for a in s])[:-1]]).astype(np.int64)
        self.s = np.concatenate(s)
        self.table = np.ascontiguousarray(np.concatenate(fields, axis=1))  # rows: x, y, heading, curvature, profile, bound
        self.offset = np.arange(self.n) * PATH_GAP_M
        self._dirty = False

    def arrays(self):
        """(s, table, offset) of the current bank; rebuilt after `set`. Returns (arrays, rebuilt)."""
        rebuilt = self._dirty
        if rebuilt:
            self._build()
        return (self.s, self.table, self.offset), rebuilt

    def _interp(self, s_m, rows):
        return bank_interp(*self.arrays()[0], s_m, rows)

    def profile_speed(self, s_m):
        return self._interp(s_m, 4)

    def lookup(self, s_m):
        """(x, y, heading, curvature, profile speed, bound) of every unit at its arc length s ((N,) or (N, W))."""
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
    backend: str = "kernel"  # "kernel" (compiled, portsim.core.kernel) or "numpy" (the reference)
    noise: NoiseConfig = NoiseConfig()  # localisation noise, actuator delay, weather (default: none)
    noise_seed: int = 0  # the scenario's seed
    # [m] a lone driver's load centre behind its control point (`core.docking.body_centre_behind_front_axle_m`):
    # the rac docks the load, not the control point (`rac` section 6); a pair's and a follower's is 0
    load_lever_m: float = 0.0

    def __post_init__(self):
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS} (got {self.backend!r})")
        self.noise.delay_steps(self.dt_s)  # a whole number of control periods


def fleet_law(settings: FleetSettings) -> FleetLaw:
    """The control step's constants: the controller built with the fleet's limits, delay and noise,
    as the pair simulation builds it (where the poses are noisy the rac gets its error filter)."""
    c = settings
    ctrl = make_controller(c.controller, dict(c.gains), c.limits, c.dt_s, c.noise.delay_s, c.noise.sensing, noise=c.noise)
    return FleetLaw(ctrl, c.limits.as_array(), c.supervisor, c.spacing_m, c.dt_s, c.cap_brake_mps2,
                    c.cap_soft_brake_mps2, c.lag_creep_mps, c.formation_mode == "path", c.pair_min_gap_m,
                    c.body_reach_m, c.noise.plant)


class AgvFleet:
    """State and control of N small AGVs."""

    def __init__(self, settings: FleetSettings, state0: AgvState):
        self.cfg = settings
        n = state0.n
        self.n = n
        self.law = fleet_law(settings)
        z = np.zeros(n)
        s0 = state0.copy()
        self.st = FleetState(
            x_m=s0.x_m, y_m=s0.y_m, theta_rad=s0.theta_rad, speed_mps=s0.speed_mps, omega_radps=s0.omega_radps,
            leader_of=np.full(n, -1, dtype=np.int64), follower=np.full(n, -1, dtype=np.int64),
            s_vl_m=z.copy(), v_vl_mps=z.copy(), s_stop_m=z.copy(), active=np.zeros(n, dtype=bool),
            has_path=np.zeros(n, dtype=bool), speed_cap_mps=np.full(n, np.inf), hold_x_m=s0.x_m.copy(),
            hold_y_m=s0.y_m.copy(), hold_theta_rad=s0.theta_rad.copy(), x_e_m=z.copy(), y_e_m=z.copy(),
            theta_e_rad=z.copy(), distance_m=z.copy(), hard_brake=np.zeros(n, dtype=bool),
            ctrl_state=self.law.ctrl.init_state(n), seg_index=np.zeros((n, 2), dtype=np.int64),
            fifo=np.zeros((n, 2 * settings.noise.delay_steps(settings.dt_s))))  # at rest: the line holds zeros
        self.law.ctrl.set_lever(self.st.ctrl_state, slice(None), settings.load_lever_m)  # every unit starts alone
        self.noise = NoiseSource(settings.noise, n, streams.key(settings.noise_seed, streams.FLEET_NOISE), settings.dt_s)
        self.bank = PathBank(n)
        # the kernel's read-only numbers (the controller's parameters, limits, supervisor, fleet) as
        # tuples: passed by value, they cost the compiled loop no reference counting
        # (`kernel.fleet_advance`); the parameters padded to one length, one compiled loop for every law
        params = self.law.ctrl.params.tolist()
        if len(params) > KERNEL_PARAMS_LEN:
            raise ValueError(f"controller {settings.controller!r}: {len(params)} parameters, the kernel takes {KERNEL_PARAMS_LEN}")
        self._constants = (tuple(params) + (0.0,) * (KERNEL_PARAMS_LEN - len(params)),) + tuple(
            tuple(a.tolist()) for a in (self.law.limits, self.law.supervisor.as_array(), fleet_constants(self.law)))

    # ------------------------------------------------------------------ views of the state
    @property
    def state(self) -> AgvState:
        """Control-point poses and rates: a snapshot (the kernel advances the arrays in place, so a
        caller that keeps them, as the loop's recorded poses do, must not see them move on)."""
        st = self.st
        return AgvState.raw(st.x_m.copy(), st.y_m.copy(), st.theta_rad.copy(), st.speed_mps.copy(), st.omega_radps.copy())

    @property
    def leader_of(self) -> np.ndarray:
        return self.st.leader_of

    @property
    def s_vl(self) -> np.ndarray:
        return self.st.s_vl_m

    @property
    def v_vl(self) -> np.ndarray:
        return self.st.v_vl_mps

    @property
    def s_stop(self) -> np.ndarray:
        return self.st.s_stop_m

    @property
    def active(self) -> np.ndarray:
        return self.st.active

    @property
    def distance_m(self) -> np.ndarray:
        return self.st.distance_m

    @property
    def hard_brake(self) -> np.ndarray:
        return self.st.hard_brake

    @property
    def speed_cap(self) -> np.ndarray:
        return self.st.speed_cap_mps

    @speed_cap.setter
    def speed_cap(self, cap_mps) -> None:
        self.st.speed_cap_mps[:] = cap_mps

    @property
    def x_e(self) -> np.ndarray:
        return self.st.x_e_m

    # ------------------------------------------------------------------ roles
    @property
    def followers(self) -> np.ndarray:
        return np.flatnonzero(self.st.leader_of >= 0)

    def follower_of(self, leader: int) -> int | None:
        f = int(self.st.follower[leader])
        return f if f >= 0 else None

    def _move_control_point(self, i: int, to_rear: bool) -> None:
        L = self.cfg.limits.wheelbase_m * (-1.0 if to_rear else 1.0)
        st = self.st
        st.x_m[i] += L * np.cos(st.theta_rad[i])
        st.y_m[i] += L * np.sin(st.theta_rad[i])

    def couple(self, leader: int, follower: int) -> None:
        """`follower` follows `leader` from now on (both at rest, both drivers)."""
        st = self.st
        if st.leader_of[leader] >= 0 or st.leader_of[follower] >= 0 or st.follower[leader] >= 0:
            raise ValueError(f"cannot couple {follower} behind {leader}")
        self._move_control_point(follower, to_rear=True)
        self.law.ctrl.set_lever(st.ctrl_state, [leader, follower], 0.0)  # the container lies between them
        st.leader_of[follower] = leader
        st.follower[leader] = follower
        st.active[follower] = False
        st.has_path[follower] = False

    def uncouple(self, follower: int) -> None:
        """The follower drives itself again, holding where it stands."""
        st = self.st
        st.follower[st.leader_of[follower]] = -1
        self.law.ctrl.set_lever(st.ctrl_state, [st.leader_of[follower], follower], self.cfg.load_lever_m)
        st.leader_of[follower] = -1
        self._move_control_point(follower, to_rear=False)
        self.release(follower)

    # ------------------------------------------------------------------ references
    def assign_path(self, agv: int, path: Path, profile_mps: np.ndarray, s_start_m: float, s_stop_m: float,
                    bound_mps: np.ndarray | None = None) -> None:
        self.bank.set(agv, path, profile_mps, bound_mps)
        st = self.st
        st.s_vl_m[agv] = s_start_m
        st.v_vl_mps[agv] = 0.0
        st.s_stop_m[agv] = s_stop_m
        st.active[agv] = True
        st.has_path[agv] = True

    def release(self, agv: int) -> None:
        """The driver holds still where it is (docked, parked, waiting for work)."""
        st = self.st
        st.active[agv] = False
        st.has_path[agv] = False
        st.v_vl_mps[agv] = 0.0
        st.hold_x_m[agv], st.hold_y_m[agv], st.hold_theta_rad[agv] = st.x_m[agv], st.y_m[agv], st.theta_rad[agv]

    def stopped(self, agv: int, speed_mps: float) -> bool:
        """The AGV and its follower (if any) move slower than `speed_mps`."""
        f = self.follower_of(agv)
        v = abs(self.st.speed_mps[agv])
        return v < speed_mps and (f is None or abs(self.st.speed_mps[f]) < speed_mps)

    # ------------------------------------------------------------------ control
    def _bank(self):
        bank, rebuilt = self.bank.arrays()
        if rebuilt:  # the cached segment indices point into the old table: restart at each unit's path
            self.st.seg_index[:] = self.bank.start_index[:, None]
        return bank

    def advance(self, n_substeps: int) -> None:
        """Run every AGV through `n_substeps` control periods (one SUMO step)."""
        bank = self._bank()
        pose_noise, gust = self.noise.pose(n_substeps), self.noise.gust(n_substeps)
        if self.cfg.backend == "numpy":
            for k in range(n_substeps):
                self.st = fleet_substep(self.law, self.st, bank, pose_noise[k] if len(pose_noise) else None,
                                        gust[k] if len(gust) else 0.0)
            return
        from portsim.core import kernel  # compiled on first use (cached on disk)

        law, st = self.law, self.st
        kernel.fleet_advance(n_substeps, law.ctrl.code, *self._constants, *bank, st.x_m, st.y_m, st.theta_rad, st.speed_mps, st.omega_radps,
                             st.leader_of, st.follower, st.s_vl_m, st.v_vl_mps, st.s_stop_m, st.active, st.has_path,
                             st.speed_cap_mps, st.hold_x_m, st.hold_y_m, st.hold_theta_rad, st.x_e_m, st.y_e_m,
                             st.theta_e_rad, st.distance_m, st.hard_brake, st.ctrl_state, st.seg_index, st.fifo,
                             pose_noise, gust)

    def step(self) -> None:
        """One control period."""
        self.advance(1)

    def traffic_gap(self, x_front_m, y_front_m, heading_rad, partner, parked, geometry,
                    settings: traffic.YieldSettings) -> np.ndarray:
        """Free distance [m] ahead of every active driver on the road along its path (inf: clear or
        not driving), against the bodies of other owners on the road: front bumpers (x, y, heading)
        of every AGV, `partner` (N,) a joining follower's leader (-1 none: its body belongs to the
        leader it joins, not an obstacle to it), `parked` (N,) off the road. The kernel backend
        runs it as one call (`kernel.fleet_gap_ahead`); numpy composes `traffic.body_samples` and
        `gap_ahead`."""
        st, g = self.st, geometry
        if self.cfg.backend == "kernel":
            from portsim.core import kernel

            return kernel.fleet_gap_ahead(*self._bank(), st.seg_index[:, 0], x_front_m, y_front_m, heading_rad, st.s_vl_m,
                                          st.leader_of, partner, parked, st.active, g.length_m, g.front_overhang_m,
                                          0.5 * g.width_m, traffic.body_sample_segments(g.length_m),
                                          settings.lookahead_m, settings.sample_step_m, settings.corridor_margin_m,
                                          st.x_m, st.y_m, st.theta_rad, st.follower, g.wheelbase_m, g.rear_overhang_m,
                                          self.cfg.spacing_m, self.swept_reach_m(g, settings), traffic.SWEPT_CLOSER_M)
        n = self.n
        owner = np.where(st.leader_of >= 0, st.leader_of, np.arange(n))  # the driver each body belongs to
        owner = np.where(partner >= 0, partner, owner)  # a joining follower and its leader
        on_road = ~parked
        sx, sy, sv = traffic.body_samples(x_front_m[on_road], y_front_m[on_road], heading_rad[on_road],
                                          np.full(int(on_road.sum()), g.length_m))
        s_owner = owner[np.flatnonzero(on_road)[sv]] if sv.size else sv
        drive = st.active & (st.leader_of < 0) & on_road
        half_width, sample_half_width = np.full(n, 0.5 * g.width_m), np.full(sx.size, 0.5 * g.width_m)
        gap = self.gap_ahead(st.s_vl_m + g.front_overhang_m, half_width, sx, sy, sample_half_width, s_owner, settings,
                             active=drive, row_owner=owner)
        on = np.flatnonzero(on_road & ~st.active[owner])  # bodies of units without a trip: docked, in service, waiting
        bodies = traffic.body_segments(x_front_m[on], y_front_m[on], heading_rad[on], g.length_m, 0.0)
        swept = traffic.swept_gap(*self.swept_segments(geometry, settings), half_width, *bodies,
                                  np.full(on.size, 0.5 * g.width_m), owner[on], owner, drive, settings,
                                  self.swept_reach_m(geometry, settings))
        return np.minimum(gap, swept)

    def swept_reach_m(self, geometry, settings: traffic.YieldSettings) -> float:
        """`traffic.swept_reach_m` of a pair of `geometry` bodies (the longest unit) against a body
        of the same kind."""
        return traffic.swept_reach_m(settings, self.cfg.spacing_m + 1.5 * geometry.length_m + 2.0 * geometry.width_m
                                     + settings.corridor_margin_m)

    def swept_segments(self, geometry, settings: traffic.YieldSettings):
        """Every driver's predicted bodies along its window (`traffic.swept_gap`'s `segments` and
        `has_segments`): its own, front axle on its path, and its follower's, rear axle on the path
        `spacing_m` behind, each body along the path's tangent at its control point (the control
        points are driven as unicycles); column 0 where they are now."""
        st, g = self.st, geometry
        steps = np.arange(1, int(settings.lookahead_m / settings.sample_step_m) + 1) * settings.sample_step_m
        x, y, th = st.x_m, st.y_m, st.theta_rad
        col0 = lambda a, rest: np.hstack([a[:, None], rest])  # noqa: E731
        wx, wy, wh = self.bank.lookup(st.s_vl_m[:, None] + steps[None, :])[:3]
        lead = traffic.body_segments(col0(x, wx), col0(y, wy), col0(th, wh), g.wheelbase_m + g.rear_overhang_m,
                                     g.front_overhang_m)
        has_follower = st.follower >= 0
        f = np.where(has_follower, st.follower, np.arange(self.n))
        px, py, ph = self.bank.lookup(np.maximum(st.s_vl_m[:, None] + steps[None, :] - self.cfg.spacing_m, 0.0))[:3]
        fol = traffic.body_segments(col0(x[f], px), col0(y[f], py), col0(th[f], ph), g.rear_overhang_m,
                                    g.wheelbase_m + g.front_overhang_m)
        return [lead, fol], [np.ones(self.n, dtype=bool), has_follower]

    def gap_ahead(self, s_front_m, half_width_m, obstacle_x, obstacle_y, obstacle_half_width_m, obstacle_owner_unit,
                  settings: traffic.YieldSettings, active, row_owner):
        """`traffic.gap_ahead` along every unit's own path in the bank (compiled: a grid of the samples)."""
        if self.cfg.backend == "numpy":
            return traffic.gap_ahead(self.bank.lookup, s_front_m, half_width_m, obstacle_x, obstacle_y,
                                     obstacle_half_width_m, obstacle_owner_unit, settings, active=active,
                                     row_owner=row_owner)
        from portsim.core import kernel

        f64 = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
        return kernel.gap_ahead(*self._bank(), self.st.seg_index[:, 0], f64(s_front_m), f64(half_width_m),
                                f64(obstacle_x), f64(obstacle_y), f64(obstacle_half_width_m),
                                np.ascontiguousarray(obstacle_owner_unit, dtype=np.int64),
                                np.ascontiguousarray(row_owner, dtype=np.int64), np.ascontiguousarray(active, dtype=bool),
                                settings.lookahead_m, settings.sample_step_m, settings.corridor_margin_m)
