"""One reader per scenario section shared by paper and terminal scenarios.

The same section means the same keys, types, units, defaults and checks in every scenario file:

| section | keys [unit] (default) |
|---|---|
| `[vehicle]` | wheelbase_m (5.0), front_overhang_m (0.6), rear_overhang_m (0.6), width_m (2.5) [m] |
| `[limits]` | speed_min_mps (0.0), speed_max_mps (10.0) [m/s]; steer_max_deg (35.0) [deg]; accel_min_mps2 (-6.0), accel_max_mps2 (1.0) [m/s^2]; ang_accel_max_radps2 (0.25) [rad/s^2] |
| `[supervisor]` | feedback (false); x_e_upper_m (inf), x_e_lower_m (-inf), lateral_threshold_m (inf) [m]; heading_threshold_rad (inf); feedback_accel_mps2 (0.7), stop_decel_mps2 (1.0) [m/s^2]; posture_omega_scale (0.5) |
| `[noise]` | position_std_m [m], heading_std_deg [deg], delay_s [s], speed_bias [fraction], gust_drift_std_deg [deg], gust_tau_s [s] (2.0), yaw_rate_factor (1.0); defaults: none in paper scenarios, `RIG_NOISE` (1 cm, 0.2 deg, 50 ms, no weather) in terminal scenarios |
| controller gains | the fields of the gains type registered for the controller's name (`portsim.core.controllers.REGISTRY`), checked by that type |

A missing `[supervisor]` table means no supervisor feedback (the `SupervisorConfig` defaults
with feedback off). Paper scenarios may also write `ang_accel_max_radps2 = "implied"` (the limit
the paper's results imply, found by a sweep); a terminal scenario may not.

Every check raises PortsimInputError with one line naming the file and the key.
"""
from __future__ import annotations

import math
import re
from dataclasses import fields

import numpy as np

from portsim.config.bounds import BODY_MAX_M, DURATION_MAX_S, ID_MAX_CHARS, SEED_MAX  # noqa: F401 (here too: the scenario readers' checks)
from portsim.config.tables import POSITIVE, Table, non_neg_upto, positive_upto
from portsim.core.controllers import CONTROLLER_NAMES, REGISTRY
from portsim.core.geometry import BodyGeometry
from portsim.core.kinematics import ActuatorLimits
from portsim.core.noise import NoiseConfig
from portsim.core.supervisor import SupervisorConfig

IMPLIED = "implied"  # [limits] ang_accel_max_radps2 = "implied" (paper scenarios only)
# the seed paper's rig-scale localisation and actuator figures (its S3-noisy setting: 1 cm, 0.2 deg,
# 50 ms), the terminal scenarios' default; weather off
RIG_NOISE = NoiseConfig(position_std_m=0.01, heading_std_rad=math.radians(0.2), delay_s=0.05)
SPEED_BIAS_MAX = 0.5  # |speed_bias| at most (a speed-tracking error beyond 50% is a fault, not a bias)


def read_vehicle(top: Table) -> BodyGeometry:
    """`[vehicle]`: the small AGV's body [m]."""
    veh = top.sub("vehicle", {})
    out = BodyGeometry(
        wheelbase_m=veh.get("wheelbase_m", float, 5.0, *positive_upto(BODY_MAX_M)),
        front_overhang_m=veh.get("front_overhang_m", float, 0.6, *non_neg_upto(BODY_MAX_M)),
        rear_overhang_m=veh.get("rear_overhang_m", float, 0.6, *non_neg_upto(BODY_MAX_M)),
        width_m=veh.get("width_m", float, 2.5, *positive_upto(BODY_MAX_M)),
    )
    veh.done()
    return out


def read_limits(top: Table, wheelbase_m: float, implied_allowed: bool = False) -> tuple[ActuatorLimits, bool]:
    """`[limits]` -> (ActuatorLimits, implied). implied: ang_accel_max_radps2 = "implied" (then
    the limit is inf until the caller fills it in); only where `implied_allowed`."""
    lim = top.sub("limits", {})
    v_min = lim.get("speed_min_mps", float, 0.0)
    v_max = lim.get("speed_max_mps", float, 10.0, *POSITIVE)
    if v_min > v_max:
        raise lim.err("speed_min_mps", f"must be <= speed_max_mps ({v_max})")
    steer_deg = lim.get("steer_max_deg", float, 35.0, lambda v: 0 < v < 90, "in (0, 90)")
    a_min = lim.get("accel_min_mps2", float, -6.0, lambda v: v < 0, "< 0")
    a_max = lim.get("accel_max_mps2", float, 1.0, *POSITIVE)
    lim.seen.add("ang_accel_max_radps2")
    alpha = lim.data.get("ang_accel_max_radps2", 0.25)
    implied = alpha == IMPLIED
    if implied and not implied_allowed:
        raise lim.err("ang_accel_max_radps2", f"\"{IMPLIED}\" is for paper scenarios only: give a number > 0")
    if implied:
        alpha = np.inf
    elif isinstance(alpha, bool) or not isinstance(alpha, (int, float)) or not alpha > 0 or not math.isfinite(alpha):
        what = "a finite number > 0" + (f" or \"{IMPLIED}\"" if implied_allowed else "")
        raise lim.err("ang_accel_max_radps2", f"must be {what} (got {alpha!r})")
    lim.done()
    return ActuatorLimits(wheelbase_m, v_min, v_max, math.radians(steer_deg), np.inf, a_min, a_max, float(alpha)), implied


def read_supervisor(top: Table, speed_max_mps: float, limits: ActuatorLimits | None = None) -> SupervisorConfig:
    """`[supervisor]` (absent: no feedback) -> SupervisorConfig; its speed cap is [limits]' speed_max_mps.
    With `limits`, its accelerations are checked against [limits]' (`check_within_limits`)."""
    d = SupervisorConfig(feedback=False)
    sup = top.sub("supervisor", {})
    feedback = sup.get("feedback", bool, False)
    upper = sup.get("x_e_upper_m", float, d.x_e_upper_m)
    lower = sup.get("x_e_lower_m", float, d.x_e_lower_m)
    if not lower < upper:
        raise sup.err("x_e_lower_m", f"must be < x_e_upper_m ({upper})")
    out = SupervisorConfig(
        feedback=feedback, x_e_upper_m=upper, x_e_lower_m=lower,
        lateral_threshold_m=sup.get("lateral_threshold_m", float, d.lateral_threshold_m, *POSITIVE),
        heading_threshold_rad=sup.get("heading_threshold_rad", float, d.heading_threshold_rad, *POSITIVE),
        feedback_accel_mps2=sup.get("feedback_accel_mps2", float, d.feedback_accel_mps2, *POSITIVE),
        posture_omega_scale=sup.get("posture_omega_scale", float, d.posture_omega_scale, lambda v: 0 <= v <= 1, "in [0, 1]"),
        stop_decel_mps2=sup.get("stop_decel_mps2", float, d.stop_decel_mps2, *POSITIVE),
        speed_max_mps=speed_max_mps,
    )
    if limits is not None:
        check_within_limits(sup, limits, accel={"feedback_accel_mps2": out.feedback_accel_mps2},
                            decel={"stop_decel_mps2": out.stop_decel_mps2})
    sup.done()
    return out


def check_within_limits(table: Table, limits: ActuatorLimits, speed: dict[str, float] | None = None,
                        accel: dict[str, float] | None = None, decel: dict[str, float] | None = None,
                        yaw_accel: dict[str, float] | None = None) -> None:
    """Cross-section bounds: a section's speeds, accelerations, decelerations (> 0) and yaw
    accelerations against the AGV's `[limits]`. The message names both keys, e.g.
    `[driving] decel_mps2: 9 exceeds -[limits] accel_min_mps2 (6)`. An infinite yaw
    acceleration means "no bound" and passes."""
    for k, v in (speed or {}).items():
        if v > limits.speed_max_mps:
            raise table.err(k, f"{v:g} exceeds [limits] speed_max_mps ({limits.speed_max_mps:g})")
        if v < limits.speed_min_mps:
            raise table.err(k, f"{v:g} is below [limits] speed_min_mps ({limits.speed_min_mps:g})")
    for k, v in (accel or {}).items():
        if v > limits.accel_max_mps2:
            raise table.err(k, f"{v:g} exceeds [limits] accel_max_mps2 ({limits.accel_max_mps2:g})")
    for k, v in (decel or {}).items():
        if v > -limits.accel_min_mps2:
            raise table.err(k, f"{v:g} exceeds -[limits] accel_min_mps2 ({-limits.accel_min_mps2:g})")
    for k, v in (yaw_accel or {}).items():
        if math.isfinite(v) and v > limits.ang_accel_max_radps2:
            raise table.err(k, f"{v:g} exceeds [limits] ang_accel_max_radps2 ({limits.ang_accel_max_radps2:g})")


def read_gains(table: Table, name: str) -> dict[str, float]:
    """The gains of controller `name` from `table` (every key a field of its registered gains
    type; the type's own checks run on each value). Returns {field: value} in the type's field
    order. Read any other key of `table` first: the rest are reported as unknown."""
    if name not in REGISTRY:
        raise table.err("name", f"unknown controller {name!r} (known: {', '.join(CONTROLLER_NAMES)})")
    gains_type = REGISTRY[name].gains_type
    known = [f.name for f in fields(gains_type)]
    gains: dict[str, float] = {}
    for k in known:
        if k not in table.data:
            continue
        v = table.get(k, float)
        try:
            gains_type(**{k: v})
        except ValueError as exc:
            # the type's message ("SMC gain k2 must be > 0") without its own naming of the key
            what = re.sub(rf"^.*?\b{re.escape(k)}\b\s*", "", str(exc)) or str(exc)
            raise table.err(k, f"{what} (got {v!r})") from None
        gains[k] = v
    extra = sorted(set(table.data) - set(known) - table.seen)
    if extra:
        raise table.err(extra[0], f"unknown key (gains of {name!r}: {', '.join(known)})")
    try:
        gains_type(**gains)
    except ValueError as exc:
        raise table.err(next(iter(gains), "gains"), str(exc)) from None
    return gains


def read_id(top: Table) -> str:
    """The scenario's `id` (it names the default output folder): letters, digits, . _ -, not
    starting with a dot."""
    return top.get("id", str, check=lambda v: bool(re.fullmatch(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*", v)) and len(v) <= ID_MAX_CHARS,
                   what=f"letters, digits, . _ - (not starting with '.'), at most {ID_MAX_CHARS}")


def read_duration(table: Table, key: str = "duration_s") -> float:
    """A simulated duration [s]: > 0 and at most DURATION_MAX_S."""
    return table.get(key, float, check=lambda v: 0 < v <= DURATION_MAX_S, what=f"in (0, {DURATION_MAX_S:g}] s")


def read_seed(table: Table, key: str = "seed", default: int = 1) -> int:
    """A random seed SUMO accepts: 0 .. 2**31 - 1."""
    return table.get(key, int, default, lambda v: 0 <= v <= SEED_MAX, f"in 0..{SEED_MAX}")


def _upto(hi: float):
    """A check for [0, hi] (noise beyond it is a fault or a typo, not a sensor)."""
    return (lambda v: 0 <= v <= hi, f"in [0, {hi:g}]")


def read_noise(top: Table, default: NoiseConfig, dt_s: float) -> NoiseConfig:
    """`[noise]` -> NoiseConfig: localisation noise, actuator delay (a multiple of the control period
    `dt_s`), speed-tracking bias and the weather (lateral gust, wet-road yaw-rate factor). A key
    left out keeps `default`'s value; `[noise] enabled = false` is no noise at all."""
    nz = top.sub("noise", {})
    if not nz.get("enabled", bool, True):
        nz.done()
        return NoiseConfig()
    out = NoiseConfig(
        position_std_m=nz.get("position_std_m", float, default.position_std_m, *_upto(1.0)),
        heading_std_rad=math.radians(nz.get("heading_std_deg", float, math.degrees(default.heading_std_rad), *_upto(10.0))),
        delay_s=nz.get("delay_s", float, default.delay_s, *_upto(1.0)),
        speed_bias=nz.get("speed_bias", float, default.speed_bias, lambda v: abs(v) <= SPEED_BIAS_MAX,
                          f"in [-{SPEED_BIAS_MAX}, {SPEED_BIAS_MAX}]"),
        gust_drift_std_rad=math.radians(nz.get("gust_drift_std_deg", float, math.degrees(default.gust_drift_std_rad),
                                               *_upto(5.0))),
        gust_tau_s=nz.get("gust_tau_s", float, default.gust_tau_s, lambda v: 0 < v <= 1e4, "in (0, 1e4]"),
        yaw_rate_factor=nz.get("yaw_rate_factor", float, default.yaw_rate_factor, lambda v: 0 < v <= 1, "in (0, 1]"),
    )
    try:
        out.delay_steps(dt_s)
    except ValueError:
        raise nz.err("delay_s", f"must be a multiple of the control period ({dt_s} s)") from None
    nz.done()
    return out
