"""`python -m portsim paper`: every scenario of the seed paper, the table and the figures."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from portsim.paper.simulation import FormationResult, PairSimulation, simulate_pair
from portsim.paper.metrics import docking_spread, formation_metrics
from portsim.util.errors import PortsimInputError
from portsim.util.output import atomic_output_dir, write_csv
from portsim.util.progress import progress
from portsim.paper.scenario import PaperScenario

# angular-acceleration limits tried when a scenario asks for the limit the paper's results imply [rad/s^2]
ALPHA_SWEEP_RADPS2 = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 5.0, 10.0, np.inf)
DOCK_POS_TOL_M = 0.02  # [m] port docking requirement (paper Sec. 5)
DOCK_HEADING_TOL_RAD = 0.035  # [rad]

TIMESERIES_COLUMNS = {
    "t_s": "t_s", "x_e_m": "x_e_m", "y_e_m": "y_e_m", "theta_e_rad": "theta_e_rad",
    "leader_v_mps": "leader_v_mps", "leader_omega_radps": "leader_omega_radps",
    "follower_v_mps": "follower_v_mps", "follower_omega_radps": "follower_omega_radps",
    "leader_x_m": "leader_x_m", "leader_y_m": "leader_y_m", "leader_theta_rad": "leader_theta_rad",
    "follower_x_m": "follower_x_m", "follower_y_m": "follower_y_m", "follower_theta_rad": "follower_theta_rad",
    "mode": "supervisor_mode",
}


def with_alpha(config, alpha_radps2: float):
    return replace(config, leader_limits=config.leader_limits.with_(ang_accel_max_radps2=alpha_radps2),
                   follower_limits=config.follower_limits.with_(ang_accel_max_radps2=alpha_radps2))


def implied_alpha(scenario: PaperScenario, controller: str = "smc") -> tuple[float, pd.DataFrame]:
    """Smallest swept angular-acceleration limit from which on the run docks within the port
    tolerance and its turn peaks stay within 20% of the unlimited run's (the paper's S3 shape)."""
    rows = []
    for alpha in ALPHA_SWEEP_RADPS2:
        m = formation_metrics(simulate_pair(with_alpha(scenario.config_for(controller), alpha)),
                              scenario.formed_band_m, scenario.turn_window_s)
        rows.append({"ang_accel_max_radps2": alpha, **{k: m[k][0] for k in (
            "stop_pos_err", "final_theta_e", "max_abs_x_e_turn", "max_abs_y_e_turn", "max_abs_theta_e_turn")}})
    sweep = pd.DataFrame(rows)
    ref = sweep.iloc[-1]
    turn_ok = np.ones(len(sweep), dtype=bool)
    for k in ("max_abs_x_e_turn", "max_abs_y_e_turn", "max_abs_theta_e_turn"):
        turn_ok &= (np.abs(sweep[k] - ref[k]) <= 0.2 * abs(ref[k])).to_numpy()
    ok = ((sweep["stop_pos_err"] <= DOCK_POS_TOL_M) & (sweep["final_theta_e"].abs() <= DOCK_HEADING_TOL_RAD)).to_numpy() & turn_ok
    sweep["reproduces_paper_shape"] = ok
    # smallest value from which every larger one also qualifies
    idx = len(ok)
    while idx > 0 and ok[idx - 1]:
        idx -= 1
    if idx == len(ok):
        return np.inf, sweep
    return float(sweep["ang_accel_max_radps2"].iloc[idx]), sweep


def run_paper(scenarios: list[PaperScenario], quiet: bool = False):
    """Run every scenario x controller. Returns (table, results, sweeps)."""
    table_rows, results, sweeps = [], {}, {}
    jobs = [(s, c) for s in scenarios for c in s.controllers]
    with progress(len(jobs), "paper scenarios", quiet) as bar:
        for s, c in jobs:
            config = s.config_for(c)
            extra = {}
            if s.ang_accel_implied:
                if s.scenario_id not in sweeps:
                    sweeps[s.scenario_id] = implied_alpha(s)
                alpha, _ = sweeps[s.scenario_id]
                config = with_alpha(config, alpha)
                extra["ang_accel_max_radps2"] = (alpha, "rad/s^2")
            result = PairSimulation(config, s.n_pairs).run()
            results[(s.scenario_id, c)] = result
            metrics = {**extra, **formation_metrics(result, s.formed_band_m, s.turn_window_s)}
            if s.n_pairs > 1:  # several seeds in one run: the spread of the docking
                metrics.update(docking_spread(result, DOCK_POS_TOL_M, DOCK_HEADING_TOL_RAD))
            paper = s.paper.get(c, {})
            for name, (value, unit) in metrics.items():
                table_rows.append({"scenario": s.scenario_id, "controller": c, "metric": name, "unit": unit,
                                   "paper": paper.get(name), "ours": value})
            for name in paper:
                if name not in metrics:
                    raise PortsimInputError(f"{s.source}: [paper.{c}] {name}: no such metric "
                                            f"(known: {', '.join(sorted(metrics))})")
            bar.update(1)
    return pd.DataFrame(table_rows, columns=["scenario", "controller", "metric", "unit", "paper", "ours"]), results, sweeps


def write_paper_outputs(out_dir: Path, table: pd.DataFrame, results: dict[tuple[str, str], FormationResult], sweeps, scenarios) -> None:
    from portsim.paper.figures import formation_figure

    titles = {s.scenario_id: s.description for s in scenarios}
    with atomic_output_dir(out_dir) as tmp:
        write_csv(table, tmp / "paper_table.csv")
        (tmp / "timeseries").mkdir()
        (tmp / "figures").mkdir()
        for (sid, c), r in results.items():
            frame = r.to_frame()[list(TIMESERIES_COLUMNS)].rename(columns=TIMESERIES_COLUMNS)
            write_csv(frame, tmp / "timeseries" / f"{sid}_{c}.csv")
            formation_figure(r, f"{sid} ({c}): {titles[sid]}", tmp / "figures" / f"{sid}_{c}.png")
        for sid, (_, sweep) in sweeps.items():
            write_csv(sweep, tmp / f"{sid}_alpha_sweep.csv")


def format_table(table: pd.DataFrame) -> str:
    table = table.assign(paper=pd.to_numeric(table["paper"]))  # None (no [paper] value) prints blank, not "None"
    shown = table[table["paper"].notna() | table["metric"].isin(
        ["final_x_e", "final_y_e", "final_theta_e", "min_clearance", "t_formed", "ang_accel_max_radps2"])]
    return shown.to_string(index=False, float_format=lambda v: f"{v:.4g}", na_rep="")
