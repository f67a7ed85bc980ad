"""Every emergency stop of one fleet's run with its role and cause, the pairs' worst spacing error
and moves/h (the issue-19 item-4 check).

    python bench/estop_causes.py NAME [--fleet dual|single] [--duration S] [--seed N]

Runs the fleet as `portsim run NAME --fleet F` does (`terminal.run.run_fleet`, same seed, same
numbers) and logs, after each SUMO step's traffic update, every AGV's speed, its driver's virtual
leader speed and traffic cap, the gap ahead and the junction stop line. Per emergency stop
(`core.safety`): the AGV, its role (lone / leader / follower) and a cause read from its driver's
last second:

    fault     the unit brakes for a fault (`[[faults]]`)
    junction  the cap fell below the virtual leader's speed, bound by an unreserved junction's stop line
    traffic   the cap fell below the virtual leader's speed (the gap ahead)
    docking   none of these, within 30 m of its stop
    other     none of these

Spacing error of a driving pair: the follower's along-track error to its point L_lvf behind the
virtual leader minus the leader's to its virtual leader (> 0: the pair longer than L_lvf).
Wraps `Cosimulation._update_traffic` to log (a lab script: nothing here changes the run).
"""
from __future__ import annotations

import portsim  # noqa: F401  (first: the CPU baseline, docs/reproducibility.md)

import argparse
import json
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

from portsim.core.formation import tracking_error
from portsim.cosim import loop
from portsim.terminal.run import fleet_kpis, run_fleet
from portsim.terminal.scenario import load_terminal_scenario, resolve_scenario
from portsim.terminal.spots import carrier_ids

LOOKBACK_STEPS = 10  # SUMO steps before an onset read for its cause
DOCKING_M = 30.0  # [m] to the stop: a docking approach


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("--fleet", choices=("dual", "single"), default="dual")
    ap.add_argument("--duration", type=float)
    ap.add_argument("--seed", type=int)
    ap.add_argument("--dockings", type=Path, help="write the run's docking rows (dockings.csv's columns) here")
    args = ap.parse_args()
    config, net, sid = load_terminal_scenario(resolve_scenario(args.scenario), duration_s=args.duration, seed=args.seed)
    cfg = config.of_fleet(args.fleet)
    log, worst = [], {"err_m": 0.0}
    update = loop.Cosimulation._update_traffic

    def logged_update(sim, xf, yf, hf):
        res, seen = sim.reservations, {}
        update_all = res.update_all

        def spy(*a, **k):
            seen["stops"] = update_all(*a, **k).copy()
            return seen["stops"]

        res.update_all = spy
        gap = sim.fleet.traffic_gap(xf, yf, hf, sim.partner, sim.parked, sim.cfg.geometry, sim.cfg.yielding)
        update(sim, xf, yf, hf)
        res.update_all = update_all
        f, st, n = sim.fleet, sim.fleet.st, len(sim.ids)
        fol = np.flatnonzero(st.leader_of >= 0)
        led = st.leader_of[fol]
        on = st.has_path[led] & (st.s_vl_m[led] >= sim.cfg.fleet.spacing_m)
        if on.any():
            fo, le = fol[on], led[on]
            xl, yl, hl = f.bank.lookup(st.s_vl_m)[:3]
            xq, yq, hq = f.bank.lookup(st.s_vl_m - sim.cfg.fleet.spacing_m)[:3]
            e_l = tracking_error(xl[le], yl[le], hl[le], st.x_m[le], st.y_m[le], st.theta_rad[le]).x_e
            e_f = tracking_error(xq[le], yq[le], hq[le], st.x_m[fo], st.y_m[fo], st.theta_rad[fo]).x_e
            d = e_f - e_l
            j = int(np.argmax(np.abs(d)))
            if abs(d[j]) > abs(worst["err_m"]):
                worst.update(err_m=round(float(d[j]), 4), time_s=round(sim.t_s, 1), follower=sim.ids[fo[j]])
        log.append(dict(t=sim.t_s, v=st.speed_mps.copy(), v_vl=st.v_vl_mps.copy(), cap=st.speed_cap_mps.copy(),
                        leader_of=st.leader_of.copy(), follower=st.follower.copy(), gap=gap.copy(),
                        stops=seen.get("stops", np.full(n, np.inf)), fault=sim.fault_stop_m.copy(),
                        to_stop=np.array([sim.drives[i].s_stop_m - st.s_vl_m[i] if i in sim.drives else np.nan
                                          for i in range(n)])))

    loop.Cosimulation._update_traffic = logged_update
    run = run_fleet(cfg, net, Path(tempfile.mkdtemp()) / "sumo")
    if args.dockings is not None:
        run.dockings.to_csv(args.dockings, index=False)
    ids = carrier_ids(args.fleet, config.fleet_size(args.fleet))
    at = {round(r["t"], 6): k for k, r in enumerate(log)}
    causes = Counter()
    for _, e in run.emergency_stops.iterrows():
        j = ids.index(e.vehicle_id)
        k = at[round(e.time_s, 6)] - 1  # the traffic state the braking step was driven under
        r = log[k]
        lead = r["leader_of"][j]
        role = "follower" if lead >= 0 else ("leader" if r["follower"][j] >= 0 else "lone")
        drv = lead if lead >= 0 else j
        window = log[max(0, k - LOOKBACK_STEPS):k + 1]
        capped = any(q["cap"][drv] < q["v_vl"][drv] for q in window)
        junction = any(q["stops"][drv] + cfg.yielding.standstill_gap_m <= q["gap"][drv] for q in window)
        cause = ("fault" if not np.isnan(r["fault"][drv]) else "junction" if capped and junction else
                 "traffic" if capped else "docking" if r["to_stop"][drv] < DOCKING_M else "other")
        causes[f"{role}/{cause}"] += 1
        print(f"t={e.time_s} {e.vehicle_id} {role} (driver {ids[drv]}) {e.decel_mps2} m/s^2: {cause}")
        for q in log[max(0, k - 6):k + 3]:
            f = q["follower"][drv]
            print(f"   t={q['t']:7.1f} v={q['v'][j]:.3f} driver v={q['v'][drv]:.3f} v_vl={q['v_vl'][drv]:.3f} "
                  f"cap={q['cap'][drv]:.3f} gap={q['gap'][drv]:.2f} stop line={q['stops'][drv]:.2f} "
                  f"to stop={q['to_stop'][drv]:.2f}" + (f" follower v={q['v'][f]:.3f}" if f >= 0 else ""))
    m = fleet_kpis(run, cfg, net)["metrics"]
    print(json.dumps({"scenario": sid, "fleet": args.fleet, "duration_s": config.duration_s,
                      "emergency_stops": len(run.emergency_stops), "causes": dict(sorted(causes.items())),
                      "collisions": len(run.collisions), "moves_per_hour": m["moves_per_hour"],
                      "docking_within_tol": m["docking_within_tol"], "worst_spacing_error": worst}))


if __name__ == "__main__":
    main()
