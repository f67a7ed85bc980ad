"""`portsim sweep`: sweep files, overrides, statistics, and sweeps on a Dask cluster (loop fixture).

The cluster tests share one LocalCluster of two single-threaded worker processes started here
and passed to the CLI with --scheduler; the runs are short (150 s simulated on the loop).
"""
from __future__ import annotations

import functools
import json
import logging
import math
import os
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fixture_paths import FIXTURE_SCENARIOS_DIR, SCENARIOS_DIR, TESTS_DIR
from hostile import sweep_refused
from portsim.cli import main
from portsim.sweep import adapter, execute
from portsim.sweep.overrides import apply_overrides, dumps
from portsim.sweep.spec import load_sweep
from portsim.sweep.store import RunStore
from portsim.sweep.summary import TAIL_COLUMNS, crossings, mean_ci
from portsim.util.errors import PortsimInputError

SWEEPS = TESTS_DIR / "fixtures" / "sweeps"
KPI_NAMES = [m for m, _ in adapter.kpi_columns()]


def read(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, keep_default_na=False, na_values=[""])


# ----- overrides ------------------------------------------------------------------------------
def test_toml_writer_round_trips_the_terminal_scenario():
    raw = tomllib.loads((SCENARIOS_DIR / "terminal_a.toml").read_text())
    assert tomllib.loads(dumps(raw)) == raw


def test_overrides_by_dotted_key_and_array_index():
    raw = tomllib.loads((SCENARIOS_DIR / "terminal_a.toml").read_text())
    out = apply_overrides(raw, {"fleets.single_agvs": 12, "workload.mix.40": 0.6, "cranes.*.handling_s": 12.0,
                                "cranes.1.gross_rate_moves_per_h": 30.0, "limits.new_table.x": 1})
    assert out["fleets"]["single_agvs"] == 12 and out["workload"]["mix"]["40"] == 0.6
    assert [c["handling_s"] for c in out["cranes"]] == [12.0] * 4
    assert [c["gross_rate_moves_per_h"] for c in out["cranes"]] == [35.0, 30.0, 35.0, 35.0]
    assert out["limits"]["new_table"] == {"x": 1}
    assert raw["fleets"]["single_agvs"] == 20  # the input is not changed
    with pytest.raises(ValueError, match=r"cranes\.9\.handling_s: '9' is not an index of an array of 4"):
        apply_overrides(raw, {"cranes.9.handling_s": 1.0})
    with pytest.raises(ValueError, match="would replace a table"):
        apply_overrides(raw, {"workload.mix": 0.5})


def test_override_validated_by_the_scenario_loader():
    path = FIXTURE_SCENARIOS_DIR / "loop_ops.toml"
    config, _, _ = adapter.load_scenario(path, {"fleets.single_agvs": 3}, seed=5, duration_s=42.0)
    assert (config.n_single_agvs, config.n_small_agvs, config.seed, config.duration_s) == (3, 4, 5, 42.0)
    with pytest.raises(PortsimInputError) as exc:
        adapter.load_scenario(path, {"fleets.single_agvs": 0})
    msg = str(exc.value)
    assert msg.startswith(f"{path} (with fleets.single_agvs = 0): [fleets] single_agvs: must be >= 1")
    assert "portsim-sweep-" not in msg  # the temporary copy is never named


# ----- statistics -----------------------------------------------------------------------------
def test_mean_ci_is_the_t_interval():
    n, mean, std, lo, hi = mean_ci(np.array([1.0, 2.0, 3.0, 4.0, 5.0, math.nan]))
    # t(0.975, 4) = 2.776445105 (tables); std = sqrt(2.5)
    half = 2.776445105 * math.sqrt(2.5) / math.sqrt(5)
    assert (n, mean) == (5, 3.0)
    assert std == pytest.approx(math.sqrt(2.5), rel=1e-12)
    assert (lo, hi) == (pytest.approx(3.0 - half, rel=1e-9), pytest.approx(3.0 + half, rel=1e-9))
    assert mean_ci(np.array([7.0]))[:2] == (1, 7.0) and math.isnan(mean_ci(np.array([7.0]))[3])
    assert mean_ci(np.array([]))[0] == 0


def test_mean_ci_of_skewed_samples_is_the_mean_not_the_median():
    # 1, 2, 9: mean 4 (median 2), std sqrt((9 + 4 + 25) / 2) = sqrt(19), t(0.975, 2) = 4.302652730 (tables)
    n, mean, std, lo, hi = mean_ci(np.array([1.0, 2.0, 9.0]))
    half = 4.302652730 * math.sqrt(19.0) / math.sqrt(3.0)
    assert (n, mean) == (3, 4.0) and std == pytest.approx(math.sqrt(19.0), rel=1e-12)
    assert (lo, hi) == (pytest.approx(4.0 - half, rel=1e-9), pytest.approx(4.0 + half, rel=1e-9))
    # 10, 10, 10, 50: mean 20 (median 10), std sqrt((3 x 100 + 900) / 3) = 20, t(0.975, 3) = 3.182446305
    n, mean, std, lo, hi = mean_ci(np.array([10.0, 50.0, 10.0, 10.0]))
    assert (n, mean, std) == (4, 20.0, 20.0)
    assert (lo, hi) == (pytest.approx(20.0 - 3.182446305 * 10.0, rel=1e-9), pytest.approx(20.0 + 3.182446305 * 10.0, rel=1e-9))


def test_summary_frame_of_hand_made_runs():
    # loop_single: 4 points x seeds 1, 2, 3, fleet single. Point 0: 10, 10, 40 (mean 20, std
    # sqrt((100 + 100 + 400) / 2) = sqrt(300)); point 1: 1, 2 and a failed run (mean 1.5, std
    # sqrt(0.5), t(0.975, 1) = 12.706204736); points 2 and 3: every run failed
    from portsim.sweep.summary import summary_frame

    sweep = load_sweep(SWEEPS / "loop_single.toml")
    values = {0: [10.0, 10.0, 40.0], 1: [1.0, 2.0, math.nan], 2: [math.nan] * 3, 3: [math.nan] * 3}
    runs = pd.DataFrame([{"point": p, "seed": seed, "fleet": "single", "status": "ok" if math.isfinite(v) else "error",
                          "fleet_size": 1 + p // 2 if math.isfinite(v) else None, "moves_per_hour": v}
                         for p, vs in values.items() for seed, v in zip((1, 2, 3), vs)])
    s = summary_frame(sweep, runs, [("moves_per_hour", "moves/h")]).set_index("point")
    # the fleet's size: what its runs reported, else (every run failed) the point's override
    assert list(s.fleet_size) == [1, 1, 2, 2]
    assert list(s.n) == [3, 2, 0, 0] and list(s.n_failed) == [0, 1, 3, 3] and set(s.unit) == {"moves/h"}
    half0 = 4.302652730 * math.sqrt(300.0) / math.sqrt(3.0)
    assert (s.loc[0, "mean"], s.loc[0, "std"]) == (20.0, pytest.approx(math.sqrt(300.0), rel=1e-12))
    # 20 - 43.0 and 1.5 - 6.35 reach below 0 moves/h: the low ends are clipped at 0, the high ends are the t interval's
    assert 20.0 - half0 < 0 and (s.loc[0, "ci95_low"], s.loc[0, "ci95_high"]) == (0.0, pytest.approx(20.0 + half0, rel=1e-9))
    half1 = 12.706204736 * math.sqrt(0.5) / math.sqrt(2.0)
    assert 1.5 - half1 < 0 and (s.loc[1, "mean"], s.loc[1, "ci95_low"], s.loc[1, "ci95_high"]) == (
        1.5, 0.0, pytest.approx(1.5 + half1, rel=1e-9))
    assert s.loc[[2, 3], ["mean", "std", "ci95_low", "ci95_high"]].isna().all().all()


def test_a_failed_run_is_stored_but_not_done(tmp_path):
    # resume runs what is not done: nothing stored, a failed run, a half-written run.json
    store = RunStore(tmp_path)
    assert store.read("k1") is None and not store.done("k1")
    store.write("k1", {"status": "error", "error": "RuntimeError: boom"})
    assert store.read("k1") == {"status": "error", "error": "RuntimeError: boom"} and not store.done("k1")
    store.write("k1", {"status": "ok", "error": ""}, kpis={"metrics": {"moves_per_hour": 12.5}})
    assert store.done("k1") and store.read("k1")["status"] == "ok"
    assert json.loads((store.path("k1") / "kpis.json").read_text()) == {"metrics": {"moves_per_hour": 12.5}}
    store.path("k2").mkdir()
    (store.path("k2") / "run.json").write_text('{"status": "ok"')
    assert store.read("k2") is None and not store.done("k2")
    assert sorted(p.name for p in store.runs_dir.iterdir()) == ["k1", "k2"]  # no temporary folder left


def test_crossings():
    x = np.array([1.0, 2.0, 3.0, 4.0])
    # dual behind, then ahead: they cross at 1.5 (d = -1 -> +1), at the single value 2.5
    assert crossings(x, np.array([1.0, 4.0, 6.0, 7.0]), np.array([2.0, 3.0, 4.0, 5.0])) == [(1.5, 2.5, "single", 0, 1)]
    # equal at x = 2 between opposite leaders; equal everywhere is no crossing
    assert crossings(x, np.array([3.0, 3.0, 3.0, 3.0]), np.array([2.0, 3.0, 4.0, 5.0])) == [(2.0, 3.0, "dual", 0, 2)]
    assert crossings(x, np.zeros(4), np.zeros(4)) == []
    assert crossings(x, np.array([1.0, np.nan, 5.0, 6.0]), np.array([2.0, 3.0, 4.0, 5.0])) == []  # a gap breaks it


# ----- sweep files ----------------------------------------------------------------------------
GOOD = f'''id = "t"
scenario = "{FIXTURE_SCENARIOS_DIR / 'loop_ops.toml'}"
seeds = 2
[[axis]]
fleets.single_agvs = [1, 2]
fleets.small_agvs = [2, 4]
'''


def _bad_sweep(tmp_path, old, new):
    assert old in GOOD
    p = tmp_path / "bad.toml"
    p.write_text(GOOD.replace(old, new))
    with pytest.raises(PortsimInputError) as exc:
        load_sweep(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}: ") and "\n" not in msg
    return msg


def test_sweep_file_plan():
    s = load_sweep(SWEEPS / "loop_single.toml")
    assert s.points() == [{"fleets.single_agvs": a, "cranes.*.handling_s": h} for a in (1, 2) for h in (10.0, 15.0)]
    runs = s.runs()
    assert len(runs) == 4 * 3 and {r.fleet for r in runs} == {"single"} and [r.seed for r in runs[:3]] == [1, 2, 3]
    assert len({r.key for r in runs}) == len(runs)
    assert load_sweep(SWEEPS / "loop_single.toml").runs() == runs  # keys are stable
    quick = s.with_options(seeds=1, duration_s=20.0)
    assert quick.seeds == (1,) and {r.duration_s for r in quick.runs()} == {20.0}
    assert not {r.key for r in quick.runs()} & {r.key for r in runs}  # another duration, another run


@pytest.mark.parametrize("old,new,expected", [
    ('id = "t"', 'id = "t"\nthreads = 2', ": threads: unknown key"),
    ("seeds = 2", "seeds = 0", ": seeds: a count must be in 1..10000 (got 0)"),
    ("seeds = 2", "seeds = [1, 1]", ": seeds: repeated seed in [1, 1]"),
    ('id = "t"', 'id = "t"\nfleets = ["dual", "triple"]', ": fleets: expected a non-empty list of distinct fleets"),
    ("small_agvs = [2, 4]", "small_agvs = [2, 4, 6]",
     ": [axis.0] fleets.small_agvs: 3 values, but fleets.single_agvs on the same axis has 2"),
    ("small_agvs = [2, 4]", "small_agvs = 4", ": [axis.0] fleets.small_agvs: expected a non-empty list of values"),
    ("fleets.small_agvs = [2, 4]", "simulation.seed = [1, 2]", "simulation.seed: set by the sweep itself: use the sweep's seeds"),
    ("fleets.small_agvs = [2, 4]", "fleets.small_agv = [2, 4]",
     ": point 0: " + str(FIXTURE_SCENARIOS_DIR / "loop_ops.toml") + " (with fleets.single_agvs = 1, fleets.small_agv = 2): "
     "[fleets] small_agv: unknown key"),
    ("single_agvs = [1, 2]", "single_agvs = [1, 0]", ": point 1: "),
    ("fleets.small_agvs = [2, 4]", '"cranes.3.handling_s" = [2.0, 4.0]', "cranes.3.handling_s: '3' is not an index of an array of 1"),
    ('scenario = "', 'scenario = "nowhere.toml"\n#', ": scenario: "),
])
def test_sweep_file_validation_by_message(tmp_path, old, new, expected):
    assert expected in _bad_sweep(tmp_path, old, new)


def test_bad_sweep_file_exit_2_one_line_no_output(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(GOOD.replace("small_agvs = [2, 4]", "small_agvs = [2, 0]"))
    line = sweep_refused(p, tmp_path / "out")
    assert "bad.toml: point 1: " in line and "[fleets] small_agvs: must be >= 2" in line


@pytest.mark.parametrize("duration", ["inf", "nan", "0", "1e7"])
def test_sweep_duration_checked_as_for_run(tmp_path, duration, capsys):
    out = tmp_path / "out"
    assert main(["sweep", str(SWEEPS / "loop_sizes.toml"), "--duration", duration, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "argument --duration: must be in (0, 1e+06] s" in err[0]
    assert not out.exists()


# ----- on a cluster ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def scheduler():
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0",
                      silence_logs=logging.ERROR, env=execute.worker_env()) as cluster:
        yield cluster.scheduler_address


@pytest.fixture(scope="module")
def sizes(scheduler, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "sizes"
    assert main(["sweep", str(SWEEPS / "loop_sizes.toml"), "--scheduler", scheduler, "--out", str(out), "--quiet"]) == 0
    return out


def test_sweep_on_a_running_cluster(sizes):
    runs = read(sizes / "runs.csv")
    assert list(runs.columns) == ["point", "fleets.single_agvs", "fleets.small_agvs", "seed", "fleet", "fleet_size", "status",
                                  "error", *KPI_NAMES, "gross_rate_moves_per_h", "cranes", *TAIL_COLUMNS]
    # 2 points x 2 seeds x 2 fleets, in plan order
    assert list(zip(runs.point, runs.seed, runs.fleet)) == [(p, s, f) for p in (0, 1) for s in (1, 2) for f in ("dual", "single")]
    assert (runs.status == "ok").all() and runs.error.isna().all()
    assert list(runs.fleet_size) == [2, 1, 2, 1, 4, 2, 4, 2]
    assert (runs.agv_count == runs.fleet_size).all() and (runs.gross_rate_moves_per_h == 120.0).all()
    assert (runs.cranes == 1).all()
    # each run is the terminal's own KPIs: the same as the fleet run in this process (the seed
    # draws the job list, issue 12: seed 1's and seed 2's differ)
    two = runs[runs.point == 1]
    scenario = (SWEEPS / "loop_sizes.toml").parent / "../scenarios/loop_ops.toml"
    direct = [adapter.run_fleet(scenario.resolve(), {"fleets.single_agvs": 2, "fleets.small_agvs": 4}, seed, 150.0,
                                fleet)["metrics"]["moves_per_hour"] for seed in (1, 2) for fleet in ("dual", "single")]
    assert list(two.moves_per_hour) == pytest.approx(direct, rel=1e-12)
    assert direct[:2] != direct[2:]  # seed 2 draws another job list
    assert list(runs.crane_work_period_h) == pytest.approx([150 / 3600] * 8)
    assert len(set(runs.worker)) == 2  # both worker processes ran some
    # no SUMO output, no logs: run.json and kpis.json only
    for d in (sizes / "runs").iterdir():
        assert sorted(p.name for p in d.iterdir()) == ["kpis.json", "run.json"], d


def test_summary_has_the_t_intervals(sizes):
    runs, summary = read(sizes / "runs.csv"), read(sizes / "summary.csv")
    assert list(summary.columns) == ["point", "fleets.single_agvs", "fleets.small_agvs", "fleet", "fleet_size", "metric",
                                     "unit", "n", "n_failed", "mean", "std", "ci95_low", "ci95_high"]
    assert list(summary.drop_duplicates(["point", "fleet"]).fleet_size) == [2, 1, 4, 2]
    assert len(summary) == 2 * 2 * len(KPI_NAMES)
    s = summary.set_index(["point", "fleet", "metric"])
    for (p, f), g in runs.groupby(["point", "fleet"]):
        v = g.qc_wait_s.to_numpy()
        half = 12.706204736 * v.std(ddof=1) / math.sqrt(2)  # t(0.975, 1)
        row = s.loc[(p, f, "qc_wait_s")]
        assert row.n == 2 and row.n_failed == 0 and row["mean"] == pytest.approx(v.mean(), rel=1e-8)
        assert row.ci95_low == pytest.approx(max(v.mean() - half, 0.0), rel=1e-8, abs=1e-9)  # clipped at 0
        assert row.ci95_high == pytest.approx(v.mean() + half, rel=1e-8, abs=1e-9)
    # the SUMO seed moves the single fleet, so its interval has a width
    assert s.loc[(0, "single", "qc_wait_s")]["std"] > 0
    for png in ("sizing.png", "moves_per_hour.png", "crane_waiting.png", "lane_occupancy.png"):
        assert (sizes / "figures" / png).stat().st_size > 10000, png


def test_sweep_report_in_a_browser(sizes, tmp_path):
    """report.html of the sweep in headless Chromium: one table per reported KPI with a row per
    point and the summary's means, every figure decoded, a full-page screenshot."""
    from browser import open_report
    from portsim.sweep.outputs import REPORT_METRICS

    seen = open_report(sizes / "report.html", tmp_path / "sweep.png")
    assert seen["title"] == "portsim sweep fx_loop_sizes"
    assert len(seen["tables"]) >= len(REPORT_METRICS) + 1
    # first the sizing answer (the tied sizes give each fleet its own curve too), then the curves
    sizing = read(sizes / "sizing.csv")
    assert seen["tables"][0]["head"][:3] == ["fleet", "target", "target [moves/h]"]
    assert [float(r[2]) for r in seen["tables"][0]["rows"]] == pytest.approx(list(sizing.target_moves_per_h), rel=1e-3)
    moves = seen["tables"][1]
    assert moves["head"][:3] == ["fleets.single_agvs", "fleets.small_agvs", "small AGVs (pairs for 40 ft): mean"]
    summary = read(sizes / "summary.csv").set_index(["point", "fleet", "metric"])
    for point, row in enumerate(moves["rows"]):
        assert [int(row[0]), int(row[1])] == [[1, 2], [2, 4]][point]
        assert float(row[2]) == pytest.approx(summary.loc[(point, "dual", "moves_per_hour"), "mean"], rel=1e-3)
    assert len(seen["images"]) == 4 and all(w > 500 for w in seen["images"])
    assert (tmp_path / "sweep.png").stat().st_size > 50_000


@pytest.fixture(scope="module")
def sized(scheduler, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "sized"
    assert main(["sweep", str(SWEEPS / "loop_sized.toml"), "--scheduler", scheduler, "--out", str(out), "--quiet"]) == 0
    return out


def test_each_fleet_on_its_own_sizes_on_a_cluster(sized, sizes):
    """[sizes]: 2 small sizes and 3 single sizes x 2 seeds = 10 runs, each fleet only over its own
    sizes; a fleet's run is the same whatever the other fleet's size (the tied sweep's runs)."""
    runs = read(sized / "runs.csv")
    assert list(runs.columns[:6]) == ["point", "fleets.small_agvs", "fleets.single_agvs", "seed", "fleet", "fleet_size"]
    assert list(zip(runs.fleet, runs.fleet_size, runs.seed)) == [
        ("dual", 2, 1), ("dual", 2, 2), ("dual", 4, 1), ("dual", 4, 2),
        ("single", 1, 1), ("single", 1, 2), ("single", 2, 1), ("single", 2, 2), ("single", 3, 1), ("single", 3, 2)]
    assert (runs.status == "ok").all() and (runs.agv_count == runs.fleet_size).all()
    dual, single = runs[runs.fleet == "dual"], runs[runs.fleet == "single"]
    assert dual["fleets.single_agvs"].isna().all() and single["fleets.small_agvs"].isna().all()
    assert list(dual["fleets.small_agvs"]) == list(dual.fleet_size) and list(single["fleets.single_agvs"]) == list(single.fleet_size)
    tied = read(sizes / "runs.csv")
    for fleet in ("dual", "single"):
        a = runs[runs.fleet == fleet].set_index(["fleet_size", "seed"]).sort_index()
        b = tied[tied.fleet == fleet].set_index(["fleet_size", "seed"]).sort_index()
        common = a.index.intersection(b.index)
        assert len(common) == 4  # sizes 2, 4 (small) and 1, 2 (single), 2 seeds
        pd.testing.assert_frame_equal(a.loc[common, KPI_NAMES], b.loc[common, KPI_NAMES])
    summary = read(sized / "summary.csv")
    assert len(summary) == 5 * len(KPI_NAMES) and list(summary.drop_duplicates("point").fleet) == ["dual"] * 2 + ["single"] * 3
    # the sizing answer from the summary: 90% / 95% of the loop's 120 moves/h
    sizing = read(sized / "sizing.csv")
    assert list(zip(sizing.fleet, sizing.share)) == [("dual", 0.9), ("dual", 0.95), ("single", 0.9), ("single", 0.95)]
    assert list(sizing.target_moves_per_h) == pytest.approx([108.0, 114.0] * 2)
    mph = summary[summary.metric == "moves_per_hour"]
    for r in sizing.itertuples():
        curve = mph[mph.fleet == r.fleet].sort_values("fleet_size")
        best = curve["mean"].max()
        if best < r.target_moves_per_h:  # 150 s runs make a move or two: the loop's cranes are far from it
            assert math.isnan(r.agvs) and r.note.startswith("not reached in the swept range (best mean "
                                                            f"{best:.1f} moves/h")
        else:  # a rising curve: the size where its mean is the target, the inverse by np.interp
            assert r.agvs == pytest.approx(np.interp(r.target_moves_per_h, curve["mean"], curve.fleet_size), rel=1e-9)
    assert list(read(sized / "breakeven.csv").columns) == ["metric", "x", "value", "ahead_below", "separated"]
    assert len(read(sized / "breakeven.csv")) == 0  # no common x: each fleet on its own sizes
    assert (sized / "figures" / "sizing.png").stat().st_size > 20000
    md = (sized / "sizing.md").read_text()
    assert md.count("| small AGVs (pairs for 40 ft) | 90% of 120 = 108 moves/h |") == 1
    assert md.count("| single 15 m AGVs | ") == 2 + 3  # two targets, three sizes


def test_second_invocation_skips_completed_runs(sizes, scheduler, capsys):
    before = {d.name: (d / "run.json").stat().st_mtime_ns for d in (sizes / "runs").iterdir()}
    runs_csv, summary_csv = (sizes / "runs.csv").read_bytes(), (sizes / "summary.csv").read_bytes()
    capsys.readouterr()
    assert main(["sweep", str(SWEEPS / "loop_sizes.toml"), "--scheduler", scheduler, "--out", str(sizes)]) == 0
    assert "8 runs on 2 workers: 0 done, 0 failed, 8 already stored" in capsys.readouterr().out
    assert {d.name: (d / "run.json").stat().st_mtime_ns for d in (sizes / "runs").iterdir()} == before
    assert (sizes / "runs.csv").read_bytes() == runs_csv and (sizes / "summary.csv").read_bytes() == summary_csv
    # an interrupted sweep: one run missing, a half-written one left behind
    missing = sorted(k for k in before if k.startswith("single-"))[0]  # a cheap one to run again
    (sizes / "runs" / missing / "run.json").unlink()
    (sizes / "runs" / f".tmp-{missing}-x").mkdir()
    assert main(["sweep", str(SWEEPS / "loop_sizes.toml"), "--scheduler", scheduler, "--out", str(sizes)]) == 0
    assert "1 done, 0 failed, 7 already stored" in capsys.readouterr().out
    assert sorted(p.name for p in (sizes / "runs").iterdir()) == sorted(before)
    assert (sizes / "summary.csv").read_bytes() == summary_csv


def test_a_point_that_does_not_fit_is_refused_before_any_run(tmp_path):
    """A point whose fleet does not fit in the network's depot: refused when the sweep is read, one
    line naming the sweep file, the point and the key (it used to fail at run time, as a run)."""
    line = sweep_refused(SWEEPS / "loop_overflow.toml", tmp_path / "overflow")
    assert line == (f"portsim: error: {SWEEPS / 'loop_overflow.toml'}: point 1: {FIXTURE_SCENARIOS_DIR / 'loop_ops.toml'} "
                    "(with fleets.single_agvs = 60): [fleets] single_agvs: the single fleet's 60 AGVs do not fit in "
                    "the depot of loop (8 slots of 20 m on 2 edges without a handover point)")


def _raise_for_three(run: dict) -> dict:
    """A task whose run of 3 AGVs raises inside the run (as a defect in the simulation would)."""
    if dict(run["overrides"]).get("fleets.single_agvs") == 3:
        def broken(*args, **kwargs):
            raise RuntimeError("a defect inside the run")
        real, adapter.run_fleet = adapter.run_fleet, broken
        try:
            return execute.run_task(run)
        finally:
            adapter.run_fleet = real
    return execute.run_task(run)


def test_a_run_that_raises_is_recorded_and_the_sweep_finishes(scheduler, tmp_path):
    from distributed import Client

    from portsim.sweep.outputs import write_results

    out = tmp_path / "raises"
    sweep = load_sweep(SWEEPS / "loop_two_sizes.toml")
    with Client(scheduler, set_as_default=False) as client:
        counts = execute.execute(sweep, out, client, task=_raise_for_three)
    assert counts == {"done": 1, "failed": 1, "skipped": 0}
    write_results(sweep, out)
    runs = read(out / "runs.csv")
    assert list(runs.status) == ["ok", "error"]
    assert runs.error[1] == "RuntimeError: a defect inside the run"
    assert pd.isna(runs.error[0]) and runs.agv_count[0] == 2 and runs[KPI_NAMES].iloc[1].isna().all()
    s = read(out / "summary.csv")
    mph = s[s.metric == "moves_per_hour"].set_index("fleets.single_agvs")
    assert (mph.loc[2, "n"], mph.loc[2, "n_failed"], mph.loc[3, "n"], mph.loc[3, "n_failed"]) == (1, 0, 0, 1)
    failed = [d for d in (out / "runs").iterdir() if "Traceback" in (d / "run.json").read_text()]
    assert len(failed) == 1 and not (failed[0] / "kpis.json").exists()


def test_same_bytes_with_one_or_two_workers(scheduler, tmp_path):
    one, two = tmp_path / "one", tmp_path / "two"
    assert main(["sweep", str(SWEEPS / "loop_single.toml"), "--workers", "1", "--out", str(one), "--quiet"]) == 0
    assert main(["sweep", str(SWEEPS / "loop_single.toml"), "--scheduler", scheduler, "--out", str(two), "--quiet"]) == 0
    r1, r2 = read(one / "runs.csv"), read(two / "runs.csv")
    assert len(r1) == 12 and (r1.status == "ok").all() and r1.qc_wait_s.nunique() > 1
    assert len(set(r2.worker)) == 2
    pd.testing.assert_frame_equal(r1.drop(columns=TAIL_COLUMNS), r2.drop(columns=TAIL_COLUMNS))
    strip = lambda p: [",".join(line.split(",")[:-3]) for line in p.read_text().splitlines()]  # noqa: E731
    assert strip(one / "runs.csv") == strip(two / "runs.csv")
    assert (one / "summary.csv").read_bytes() == (two / "summary.csv").read_bytes()


def _crash_first_attempt(run: dict, marker_dir: str) -> dict:
    """A task whose worker dies on the first run it gets (as in a crash inside SUMO)."""
    marker = Path(marker_dir) / "crashed"
    if not marker.exists():
        marker.write_text(run["key"])
        os._exit(1)
    return execute.run_task(run)


def test_a_lost_worker_is_replaced_and_its_run_retried(scheduler, tmp_path):
    from distributed import Client

    sweep = load_sweep(SWEEPS / "loop_two_sizes.toml").with_options(duration_s=10.0)
    with Client(scheduler, set_as_default=False) as client:
        counts = execute.execute(sweep, tmp_path / "out", client,
                                 task=functools.partial(_crash_first_attempt, marker_dir=str(tmp_path)))
    assert (tmp_path / "crashed").exists()
    assert counts == {"done": 2, "failed": 0, "skipped": 0}  # the crashed run is rerun
    crashed = (tmp_path / "crashed").read_text()
    rec = RunStore(tmp_path / "out").read(crashed)
    assert rec is not None and rec["run"]["key"] == crashed


def test_only_the_adapter_knows_the_terminal_layer():
    import ast

    offenders = []
    for path in sorted((TESTS_DIR.parent / "portsim" / "sweep").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            if any(n.startswith("portsim.terminal") or n.startswith("portsim.cosim") for n in names) and path.name != "adapter.py":
                offenders.append(path.name)
    assert offenders == []


SWEEP_BASE = (f'id = "s"\nscenario = "{FIXTURE_SCENARIOS_DIR / "loop_ops.toml"}"\nfleets = ["single"]\nseeds = 1\n'
              'duration_s = 30.0\n\n[[axis]]\nfleets.single_agvs = [2, 3]\n')


@pytest.mark.parametrize("old, new, message", [
    ('id = "s"', 'id = "a\\u0000b"', "id: must be letters, digits, . _ - (not starting with '.'), at most 100 (got 'a\\x00b')"),
    ('id = "s"', 'id = "a\\nb"', "id: must be letters, digits, . _ - (not starting with '.'), at most 100 (got 'a\\nb')"),
    ('id = "s"', f'id = "{"x" * 300}"', "id: must be letters, digits, . _ - (not starting with '.'), at most 100 (got "
                                       f"'{'x' * 300}')"),
    ("seeds = 1", "seeds = 100000000", "seeds: a count must be in 1..10000 (got 100000000)"),
    ("seeds = 1", "seeds = [4294967296]", "seeds: expected integers in 0..2147483647 (SUMO's seeds), got [4294967296]"),
    ("duration_s = 30.0", "duration_s = 1e300", "duration_s: must be in (0, 1e+06] s (got 1e+300)"),
])
def test_sweep_file_values_out_of_bounds_are_refused(tmp_path, old, new, message):
    """Each was a traceback (a NUL or a 300-character id as a folder name), a MemoryError, a sweep
    of failed runs (a seed SUMO refuses) or a hang, with no line naming the key."""
    f = tmp_path / "s.toml"
    f.write_text(SWEEP_BASE.replace(old, new))
    with pytest.raises(PortsimInputError) as info:
        load_sweep(f, check_points=False)
    assert str(info.value).replace("\n", "\\n") == f"{f}: {message}"
