"""The rac's docking over generated approaches (`portsim docking-study`): per limit setting one
vectorised pair simulation over all approaches (`PairSimulation` with a plan per pair), the
feasibility check before the run, per-approach errors and a summary table.

The leader's plan is shaped the same way in every setting (the base scenario's shaping,
`PairConfig.shaping_yaw_accel_radps2`: the default rule at its printed limit, 0.125 rad/s^2; its
yaw-rate steps become ramps), so a setting changes only what the actuators can do. The approaches
(`portsim.paper.approaches`): straight, one turn, S-bends, successive turns of equal and opposite
sign. Feasibility, before the run: the controller's necessary conditions (`rac.docking_feasibility`:
steering bound, speed and braking limits, the turn exit on the final straight) and, where the
follower needs a docking path off the leader's path, that path as the run plans it
(`PairSimulation.docking_demand`): within the follower's steering bound and angular-acceleration
limit, and ending at the docking pose.

Settings: the paper's printed angular-acceleration limit (0.25 rad/s^2), 1 and 5 rad/s^2, none
(inf), and the literal limit with a model mismatch (the leader's true speed and final deceleration
10% off, each sign drawn per approach, while the follower's docking prediction assumes the plan).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from portsim.core.controllers.rac import docking_feasibility
from portsim.core.formation import virtual_follower
from portsim.core.geometry import wrap_angle
from portsim.core.kinematics import AgvState
from portsim.paper.approaches import Approach, generate_approaches
from portsim.paper.metrics import lateral_dev_from_leader_path
from portsim.paper.scenario import PAPER_SCENARIO_DIR, load_paper_scenario
from portsim.paper.simulation import PairConfig, PairSimulation
from portsim.util import signals, streams

BASE_SCENARIO = "S3-literal"  # limits, geometry, rac settings (path mode) of the study
TIGHT_TOL = (0.005, 0.005)  # [m, rad] the rac's own target
NETWORK_TOL = (0.020, 0.035)  # [m, rad] the terminal's docking tolerance
LATERAL_RADIUS_M = 15.0  # lateral deviation reported on turns of at least this radius
LATERAL_TARGET_M = 0.1
MISMATCH = 0.10  # the leader's true speed and final deceleration this far off the plan


@dataclass(frozen=True)
class Setting:
    name: str
    ang_accel_max_radps2: float  # [rad/s^2] both AGVs
    mismatch: bool = False


SETTINGS = (Setting("literal 0.25", 0.25), Setting("1 rad/s^2", 1.0), Setting("5 rad/s^2", 5.0),
            Setting("none (inf)", np.inf), Setting("literal + 10% mismatch", 0.25, mismatch=True))


def base_config() -> PairConfig:
    return load_paper_scenario(PAPER_SCENARIO_DIR / f"{BASE_SCENARIO}.toml").config_for("rac")


def mismatch_scales(approaches: list[Approach], seed: int) -> np.ndarray:
    """(n, 2): the true leader's speed and deceleration factors, 1 +- MISMATCH, signs drawn from the seed."""
    signs = [streams.rng(seed, streams.MISMATCH, a.index).choice((-1.0, 1.0), size=2) for a in approaches]
    return 1.0 + MISMATCH * np.array(signs).reshape(-1, 2)


def docking_path_reason(overshoot_m: float, curvature_per_m: float, yaw_accel_radps2: float, limits,
                        final_straight_m: float) -> str:
    """Can the follower drive its planned docking path (`PairSimulation.docking_demand`) with `limits`
    (its `ActuatorLimits`)? "" if so, else the reason (first the name, then ': ' and figures)."""
    note = ""
    if overshoot_m > 1e-6:
        name, figures = "docking path ends past the docking pose", f"by {overshoot_m:.2f} m"
        note = "the follower's way is shorter than the leader's; "
    elif curvature_per_m > 1.0 / limits.min_turn_radius_m:
        name = "docking path tighter than the steering bound"
        figures = f"R = {1.0 / curvature_per_m:.2f} m < {limits.min_turn_radius_m:.2f} m"
    elif yaw_accel_radps2 > limits.ang_accel_max_radps2:
        name = "docking path beyond the follower's yaw acceleration"
        figures = f"{yaw_accel_radps2:.2f} > {limits.ang_accel_max_radps2:.3g} rad/s^2"
    else:
        return ""
    return f"{name}: {figures} ({note}final straight {final_straight_m:.1f} m < L_lvf)"


def study_simulation(approaches: list[Approach], setting: Setting, seed: int, cfg: PairConfig | None = None,
                     backend: str = "kernel", scales: np.ndarray | None = None):
    """The vectorised pair simulation of all approaches under `setting`, as the study runs it: returns
    (simulation, the plans driven, the predicted (nominal) plans, scales (n, 2) of the driven plans'
    speed and deceleration, the run's configuration). scales: a mismatch setting's true speed and
    deceleration factors (default: `mismatch_scales` of the seed)."""
    cfg = cfg or base_config()
    # the reference is the base scenario's in every setting (its limits' rule, pinned before they change)
    cfg = replace(cfg, reference_yaw_accel_radps2=cfg.shaping_yaw_accel_radps2)
    lim_l = cfg.leader_limits.with_(ang_accel_max_radps2=setting.ang_accel_max_radps2)
    lim_f = cfg.follower_limits.with_(ang_accel_max_radps2=setting.ang_accel_max_radps2)
    spacing = cfg.spacing_m
    nominal = tuple(a.plan() for a in approaches)
    if setting.mismatch:
        scales = mismatch_scales(approaches, seed) if scales is None else np.asarray(scales, float)
        plans = tuple(a.plan(s, d) for a, (s, d) in zip(approaches, scales))
    else:
        scales = np.ones((len(approaches), 2))
        plans = nominal
    duration = max(p.end_s for p in plans) + max(a.duration_s() - a.plan().end_s for a in approaches)
    run_cfg = replace(cfg, leader_limits=lim_l, follower_limits=lim_f, duration_s=float(np.ceil(duration)))
    n = len(approaches)
    lp = np.array([a.leader_pose() for a in approaches])
    fp = np.array([a.follower_pose(spacing) for a in approaches])
    v0 = np.array([p.initial_speed_mps for p in plans])
    leader0 = AgvState(lp[:, 0], lp[:, 1], lp[:, 2], v0)
    follower0 = AgvState(fp[:, 0], fp[:, 1], fp[:, 2], v0)
    sim = PairSimulation(run_cfg, n, leader0, follower0, backend=backend, plans=plans, predicted_plans=nominal)
    return sim, plans, nominal, scales, run_cfg


def run_setting(approaches: list[Approach], setting: Setting, seed: int, cfg: PairConfig | None = None,
                backend: str = "kernel", scales: np.ndarray | None = None) -> pd.DataFrame:
    """One vectorised simulation of all approaches under `setting` (`study_simulation`): a row per
    approach (final errors of the follower against the rigid docking pose L_lvf behind the leader,
    largest distance to the leader's path, the feasibility verdict)."""
    sim, plans, nominal, scales, run_cfg = study_simulation(approaches, setting, seed, cfg, backend, scales)
    lim_f, spacing, n = run_cfg.follower_limits, run_cfg.spacing_m, len(approaches)
    # before the run: what the follower's docking path would need, against what its actuators have
    demand = sim.docking_demand()
    # under a mismatch, the same check on the plans the leaders really drive (what the vehicles could
    # do, had the prediction been exact; the verdict `feasible` is on the predicted plans, as the run knows them)
    true_demand = demand if plans is nominal else PairSimulation(
        run_cfg, n, sim.leader, sim.follower, backend=backend, plans=plans).docking_demand()
    res = sim.run()
    xd, yd, thd = virtual_follower(res["leader_x_m"][-1], res["leader_y_m"][-1], res["leader_theta_rad"][-1], spacing)
    fx, fy, fth = res["follower_x_m"][-1], res["follower_y_m"][-1], res["follower_theta_rad"][-1]
    pos = np.hypot(fx - xd, fy - yd)
    head = np.abs(wrap_angle(fth - thd))
    # lateral deviation from the leader entering its turn on (the follower has had the lead-in to
    # remove its initial offset)
    lateral_dev = np.stack([lateral_dev_from_leader_path(res, i) for i in range(n)], axis=1)
    t_turn = [int(np.searchsorted(res.t_s, p.segments[0].duration_s)) for p in plans]
    rows = []
    for i, a in enumerate(approaches):
        reason = docking_feasibility(
            speed_mps=plans[i].initial_speed_mps, decel_mps2=a.decel_mps2 * scales[i, 1], radius_m=a.radius_m,
            turn_rad=a.turn_rad, final_straight_m=a.final_straight_m, spacing_m=spacing, limits=lim_f,
            tol_pos_m=TIGHT_TOL[0], tol_heading_rad=TIGHT_TOL[1], reference_yaw_accel_radps2=run_cfg.shaping_yaw_accel_radps2,
            arcs=a.arcs)
        if not reason:
            reason = docking_path_reason(demand["overshoot_m"][i], demand["curvature_per_m"][i],
                                         demand["yaw_accel_radps2"][i], lim_f, a.final_straight_m)
        true_reason = docking_path_reason(true_demand["overshoot_m"][i], true_demand["curvature_per_m"][i],
                                          true_demand["yaw_accel_radps2"][i], lim_f, a.final_straight_m)
        row = a.row()
        row.update(true_plan_docking_reason=true_reason, setting=setting.name, ang_accel_max_radps2=setting.ang_accel_max_radps2,
                   speed_scale=scales[i, 0], decel_scale=scales[i, 1], feasible=reason == "", reason=reason,
                   stop_pos_err_m=pos[i], stop_heading_err_rad=head[i],
                   max_lateral_dev_m=float(lateral_dev[t_turn[i]:, i].max()),
                   leader_stop_speed_mps=float(res["leader_v_mps"][-1, i]), spacing_m=spacing,
                   docking_path=bool(sim.docking_path_due[i]), docking_yaw_accel_radps2=demand["yaw_accel_radps2"][i],
                   docking_min_radius_m=1.0 / max(demand["curvature_per_m"][i], 1e-12))
        rows.append(row)
    return pd.DataFrame(rows)


def summarise(per_approach: pd.DataFrame) -> pd.DataFrame:
    """One row per setting: shares within the tolerances among the feasible approaches (and within 20 mm
    among those also feasible on the plans the leaders drive: `feasible_true_plan`), stop-error
    percentiles, the largest lateral deviation on turns of radius >= 15 m where the follower stays on
    the leader's path (no docking path: where there is one, it leaves the path by construction), the
    infeasible count with reasons."""
    out = []
    for name, g in per_approach.groupby("setting", sort=False):
        f = g[g["feasible"]]
        tight = (f["stop_pos_err_m"] <= TIGHT_TOL[0]) & (f["stop_heading_err_rad"] <= TIGHT_TOL[1])
        loose = (f["stop_pos_err_m"] <= NETWORK_TOL[0]) & (f["stop_heading_err_rad"] <= NETWORK_TOL[1])
        lat = f[(f["min_radius_m"] >= LATERAL_RADIUS_M) & np.isfinite(f["min_radius_m"]) & ~f["docking_path"]]
        reasons = g.loc[~g["feasible"], "reason"].str.split(":").str[0].value_counts()
        ft = f[f["true_plan_docking_reason"].fillna("") == ""]  # feasible on the plans driven, too
        loose_t = (ft["stop_pos_err_m"] <= NETWORK_TOL[0]) & (ft["stop_heading_err_rad"] <= NETWORK_TOL[1])
        out.append({
            "setting": name, "n": len(g), "feasible": len(f),
            "within_5mm_5mrad": float(tight.mean()) if len(f) else np.nan,
            "within_20mm_35mrad": float(loose.mean()) if len(f) else np.nan,
            "p50_stop_err_m": float(f["stop_pos_err_m"].median()) if len(f) else np.nan,
            "p95_stop_err_m": float(f["stop_pos_err_m"].quantile(0.95)) if len(f) else np.nan,
            "max_stop_err_m": float(f["stop_pos_err_m"].max()) if len(f) else np.nan,
            "max_heading_err_rad": float(f["stop_heading_err_rad"].max()) if len(f) else np.nan,
            "max_lateral_dev_R15_m": float(lat["max_lateral_dev_m"].max()) if len(lat) else np.nan,
            "feasible_true_plan": len(ft),
            "within_20mm_35mrad_true_plan": float(loose_t.mean()) if len(ft) else np.nan,
            "infeasible": int((~g["feasible"]).sum()),
            "infeasible_reasons": "; ".join(f"{k} ({v})" for k, v in reasons.items()),
        })
    return pd.DataFrame(out)


def run_study(n: int, seed: int, settings=SETTINGS, batch: int = 100, backend: str = "kernel", progress=None) -> pd.DataFrame:
    """All settings over the n approaches of `seed` (simulated in batches of `batch` pairs).
    progress: a bar updated by one per batch (len(settings) * ceil(n / batch) in all)."""
    approaches = generate_approaches(n, seed)
    cfg = base_config()
    frames = []
    for st in settings:
        for lo in range(0, n, batch):
            frames.append(run_setting(approaches[lo:lo + batch], st, seed, cfg, backend))
            if progress is not None:
                progress.update(1)
            signals.check()
    return pd.concat(frames, ignore_index=True)
