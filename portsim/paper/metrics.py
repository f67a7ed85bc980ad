"""Scalar metrics of a formation run (one pair), as reported in `paper_table.csv`."""
from __future__ import annotations

import numpy as np

from portsim.paper.simulation import FormationResult
from portsim.core.path_follow import distance_to_polyline

THETA_BAND_RAD = 0.01  # [rad] "theta_e converged to 0" in the paper's figures, read as |theta_e| < 0.01


def settle_index(inside: np.ndarray) -> int | None:
    """First index from which `inside` stays True to the end; None if the last sample is outside."""
    if not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    return 0 if outside.size == 0 else int(outside[-1] + 1)


def formation_metrics(result: FormationResult, band_m: float, turn_window_s=None, pair: int = 0) -> dict[str, tuple[float | None, str]]:
    """Metric name -> (value, unit). Value None where a metric does not exist (never formed)."""
    r = result
    t = r.t_s
    x_e, y_e, th_e = r["x_e_m"][:, pair], r["y_e_m"][:, pair], r["theta_e_rad"][:, pair]
    v_f = r["follower_v_mps"][:, pair]
    dt = r.config.dt_s
    follower_dist = np.concatenate([[0.0], np.cumsum(np.abs(v_f[:-1]) * dt)])
    out: dict[str, tuple[float | None, str]] = {}

    def put(name, value, unit):
        out[name] = (None if value is None else float(value), unit)

    put("initial_x_e", x_e[0], "m")
    put("initial_y_e", y_e[0], "m")
    put("final_x_e", x_e[-1], "m")
    put("final_y_e", y_e[-1], "m")
    put("final_theta_e", th_e[-1], "rad")
    put("max_abs_x_e", np.abs(x_e).max(), "m")
    put("max_abs_y_e", np.abs(y_e).max(), "m")
    put("max_abs_theta_e", np.abs(th_e).max(), "rad")
    put("min_x_e", x_e.min(), "m")
    put("min_clearance", r.clearance_m()[:, pair].min(), "m")
    i = settle_index((np.abs(x_e) < band_m) & (np.abs(y_e) < band_m))
    put("t_formed", None if i is None else t[i], "s")
    put("dist_formed", None if i is None else follower_dist[i], "m")
    for name, err, band in (("t_x_formed", x_e, band_m), ("t_y_formed", y_e, band_m), ("t_theta_formed", th_e, THETA_BAND_RAD)):
        j = settle_index(np.abs(err) < band)
        put(name, None if j is None else t[j], "s")
    if turn_window_s is not None:
        w = (t >= turn_window_s[0]) & (t <= turn_window_s[1])
        put("max_abs_x_e_turn", np.abs(x_e[w]).max(), "m")
        put("max_abs_y_e_turn", np.abs(y_e[w]).max(), "m")
        put("max_abs_theta_e_turn", np.abs(th_e[w]).max(), "rad")
        put("max_lateral_dev_from_leader_path", lateral_dev_from_leader_path(r, pair)[w].max(), "m")
    put("stop_pos_err", np.hypot(x_e[-1], y_e[-1]), "m")
    lx, ly, lth = r["leader_x_m"][-1, pair], r["leader_y_m"][-1, pair], r["leader_theta_rad"][-1, pair]
    fx, fy, fth = r["follower_x_m"][-1, pair], r["follower_y_m"][-1, pair], r["follower_theta_rad"][-1, pair]
    put("leader_stop_pos_err", np.hypot(r["leader_x_e_m"][-1, pair], r["leader_y_e_m"][-1, pair]), "m")
    separation = np.hypot(lx - fx, ly - fy)
    heading_diff = float(np.angle(np.exp(1j * (lth - fth))))
    put("final_separation", separation, "m")
    put("final_heading_diff", heading_diff, "rad")
    put("docking_gap_err", abs(separation - r.config.spacing_m), "m")
    put("docking_heading_err_deg", np.degrees(abs(heading_diff)), "deg")
    for who, (x, y, th) in (("leader", (lx, ly, lth)), ("follower", (fx, fy, fth))):
        put(f"{who}_final_x", x, "m")
        put(f"{who}_final_y", y, "m")
        put(f"{who}_final_theta", th, "rad")
    moving = (np.abs(r["leader_v_mps"][:, pair]) > 1e-3) | (np.abs(v_f) > 1e-3)
    k = settle_index(~moving)
    put("t_parked", None if k is None else t[k], "s")
    put("follower_distance", follower_dist[-1], "m")
    return out


def lateral_dev_from_leader_path(result: FormationResult, pair: int = 0) -> np.ndarray:
    """Distance of the follower's control point to the leader's travelled path (its control-point
    polyline, extended backwards from the start along the leader's initial heading), per sample."""
    r = result
    lx, ly, lth = r["leader_x_m"][:, pair], r["leader_y_m"][:, pair], r["leader_theta_rad"][0, pair]
    back = 1e3  # [m] the straight line behind the start
    lx = np.concatenate([[lx[0] - back * np.cos(lth)], lx])
    ly = np.concatenate([[ly[0] - back * np.sin(lth)], ly])
    return distance_to_polyline(r["follower_x_m"][:, pair], r["follower_y_m"][:, pair], lx, ly)


def docking_spread(result: FormationResult, pos_tol_m: float, heading_tol_rad: float) -> dict[str, tuple[float, str]]:
    """Over all M pairs of a run (e.g. noise seeds): the share that docks within the tolerances and
    the 95th percentiles of the final position and heading errors."""
    pos = np.hypot(result["x_e_m"][-1], result["y_e_m"][-1])
    th = np.abs(result["theta_e_rad"][-1])
    return {
        "within_tol_fraction": (float(np.mean((pos <= pos_tol_m) & (th <= heading_tol_rad))), "1"),
        "p95_pos_err": (float(np.percentile(pos, 95)), "m"),
        "p95_heading_err": (float(np.percentile(th, 95)), "rad"),
        "n_runs": (float(pos.size), "1"),
    }
