"""Each fleet on its own sizes (`[sizes]`) and the sizing answer (sizing.csv), without SUMO.

The sizing tests run the program's own path, `summary_frame` then `sizing_frame`, on hand-made
runs whose curves are linear in the fleet's size, so every crossing has a closed form: two seeds
at m(x) -+ d have mean m(x), std d sqrt(2) and a 95% half-width t(0.975, 1) d (t = 12.706204736,
tables), so the band's edges are lines too.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from fixture_paths import FIXTURE_SCENARIOS_DIR, TESTS_DIR
from hostile import sweep_refused
from portsim.sweep.sizing import BELOW, NO_BAND, NOT_REACHED, first_reach, sizing_frame, sizing_markdown, value_at
from portsim.sweep.spec import load_sweep
from portsim.sweep.summary import summary_frame
from portsim.util.errors import PortsimInputError

SWEEPS = TESTS_DIR / "fixtures" / "sweeps"
T_975_1 = 12.706204736  # t(0.975, 1)
KPIS = [("moves_per_hour", "moves/h"), ("energy_kwh_per_move", "kWh"), ("cost_per_move_eur_low", "EUR"),
        ("cost_per_move_eur_high", "EUR")]
GROSS = 120.0  # [moves/h] the synthetic cranes' summed gross rate
CRANES = 4


# ----- the crossing ---------------------------------------------------------------------------
def test_first_reach_of_a_line_and_its_edges():
    x = np.array([1.0, 2.0, 3.0, 4.0])
    assert first_reach(x, 10.0 * x, 25.0) == (2.5, "")
    assert first_reach(x, 10.0 * x, 10.0) == (1.0, BELOW)  # the first point is there: smaller not swept
    assert first_reach(x, 10.0 * x, 40.0) == (4.0, "")
    x_nan, how = first_reach(x, 10.0 * x, 40.5)
    assert math.isnan(x_nan) and how == NOT_REACHED
    # the first crossing from below, not a later one; points out of order are sorted
    assert first_reach(np.array([4.0, 1.0, 3.0, 2.0]), np.array([40.0, 0.0, 10.0, 30.0]), 20.0) == (pytest.approx(5 / 3), "")
    # a size without a value (every run failed) is left out: the curve runs 10 -> 30 from 1 to 3
    assert first_reach(x, np.array([10.0, np.nan, 30.0, 40.0]), 20.0) == (2.0, "")
    assert value_at(x, 2.0 * x + 1.0, 2.25) == pytest.approx(5.5) and math.isnan(value_at(x, x, 4.5))


def test_first_reach_on_generated_curves():
    """A second method on 300 generated curves (3-9 sizes, rising with noise, some dipping): the
    curve interpolated by np.interp equals the target at the answer and stays below it on a
    dense grid before it; a curve whose points all stay below never reaches."""
    rng = np.random.default_rng(20)
    for _ in range(300):
        n = int(rng.integers(3, 10))
        x = np.cumsum(rng.integers(1, 9, n)).astype(float)
        y = np.cumsum(rng.normal(8.0, 10.0, n)) + 50.0  # steps of 8 -+ 10: some dip
        target = float(rng.uniform(y.min() - 5.0, y.max() + 5.0))
        agvs, how = first_reach(x, y, target)
        if how == NOT_REACHED:
            assert y.max() < target
            continue
        if how == BELOW:
            assert agvs == x[0] and y[0] >= target
            continue
        assert np.interp(agvs, x, y) == pytest.approx(target, abs=1e-9)
        grid = np.linspace(x[0], agvs, 400)[:-1]
        assert (np.interp(grid, x, y) < target).all()


def _runs(curves: dict[str, dict[int, list[float]]], energy, cost_low, cost_high) -> pd.DataFrame:
    """Runs of the loop_sized plan: {fleet: {size: moves/h per seed}}; energy and costs as
    functions of the size (the same in every seed)."""
    sweep = load_sweep(SWEEPS / "loop_sized.toml", check_points=False)
    rows = []
    for point, (overrides, fleets) in enumerate(zip(sweep.points(), sweep.point_fleets())):
        fleet = fleets[0]
        size = next(iter(overrides.values()))
        for seed, mph in zip(sweep.seeds, curves[fleet][size]):
            rows.append({"point": point, "seed": seed, "fleet": fleet, "fleet_size": size, "status": "ok",
                         "moves_per_hour": mph, "energy_kwh_per_move": energy(size), "cost_per_move_eur_low": cost_low(size),
                         "cost_per_move_eur_high": cost_high(size), "gross_rate_moves_per_h": GROSS, "cranes": CRANES})
    frame = pd.DataFrame(rows)
    frame["fleet_size"] = frame.fleet_size.astype("Int64")
    return sweep, frame


def _linear(a: float, b: float, d: float, sizes) -> dict[int, list[float]]:
    return {x: [a + b * x - d, a + b * x + d] for x in sizes}


def test_sizing_of_linear_curves_has_the_closed_form():
    # single: m(x) = 60 + 20 x at 1, 2, 3 AGVs, seeds -+ 0.5: half-width h = 12.706 x 0.5
    # dual: m(x) = 50 + 10 x at 2 and 4 (70, 90 moves/h), seeds -+ 1: never 90% of 120 = 108
    d_single, d_dual = 0.5, 1.0
    sweep, runs = _runs({"single": _linear(60.0, 20.0, d_single, (1, 2, 3)), "dual": _linear(50.0, 10.0, d_dual, (2, 4))},
                        energy=lambda x: 2.0 + 0.5 * x, cost_low=lambda x: 1.0 + 0.1 * x, cost_high=lambda x: 4.0 + 0.3 * x)
    summary = summary_frame(sweep, runs, KPIS)
    flat = sizing_frame(sweep, runs, summary)
    sizing = flat.set_index(["fleet", "share"])
    assert list(sizing.index) == [("dual", 0.90), ("dual", 0.95), ("single", 0.90), ("single", 0.95)]
    h = T_975_1 * d_single
    s90 = sizing.loc[("single", 0.90)]
    x90 = (108.0 - 60.0) / 20.0  # 2.4
    assert s90.target_moves_per_h == pytest.approx(108.0) and s90.gross_rate_moves_per_h == GROSS
    assert s90.agvs == pytest.approx(x90, rel=1e-12)
    # the upper edge m + h reaches 108 first, the lower edge m - h last
    assert (s90.agvs_ci_low, s90.agvs_ci_high) == (pytest.approx((108.0 - h - 60.0) / 20.0, rel=1e-9),
                                                   pytest.approx((108.0 + h - 60.0) / 20.0, rel=1e-9))
    assert s90.agvs_per_crane == pytest.approx(x90 / CRANES, rel=1e-12) and s90.note == ""
    # energy and cost per move: the (linear) curves at 2.4 AGVs
    assert (s90.energy_kwh_per_move, s90.cost_per_move_eur_low, s90.cost_per_move_eur_high) == (
        pytest.approx(2.0 + 0.5 * x90, rel=1e-12), pytest.approx(1.0 + 0.1 * x90, rel=1e-12),
        pytest.approx(4.0 + 0.3 * x90, rel=1e-12))
    # 95%: 114 moves/h at 2.7 AGVs; the lower edge needs (114 + 6.35 - 60) / 20 = 3.02 > 3: open
    s95 = sizing.loc[("single", 0.95)]
    assert s95.agvs == pytest.approx((114.0 - 60.0) / 20.0, rel=1e-12)
    assert (114.0 + h - 60.0) / 20.0 > 3.0 and math.isnan(s95.agvs_ci_high)
    assert s95.agvs_ci_low == pytest.approx((114.0 - h - 60.0) / 20.0, rel=1e-9)
    assert s95.note == "the band's lower edge " + NOT_REACHED
    # dual: the band's top at 4 AGVs is 90 + 12.7 = 102.7 < 108: neither the curve nor its band
    for share in (0.90, 0.95):
        r = sizing.loc[("dual", share)]
        assert math.isnan(r.agvs) and math.isnan(r.agvs_ci_low) and math.isnan(r.agvs_ci_high)
        assert r.note == NOT_REACHED + " (best mean 90.0 moves/h at 4 AGVs)"
        assert math.isnan(r.energy_kwh_per_move) and math.isnan(r.cost_per_move_eur_low)
    md = sizing_markdown(sweep, flat, summary)
    assert "| single 15 m AGVs | 90% of 120 = 108 moves/h | 2.4 (2.1 - 2.7) | 0.6 | 3.20 | 1.24 - 4.72 |  |" in md
    assert "| single 15 m AGVs | 3 | 120.0 (113.6 - 126.4) | 3.50 | 1.30 - 4.90 |" in md
    assert "| single 15 m AGVs | 95% of 120 = 114 moves/h | 2.7 (2.4 - not reached) | 0.7 | 3.35 | 1.27 - 4.81 |" in md
    assert "| small AGVs (pairs for 40 ft) | 90% of 120 = 108 moves/h | not reached | - | - | - |" in md


def test_the_sizing_figure_marks_the_sizing_points():
    """sizing.png's panels on the linear curves: the single fleet's diamonds at (2.4, 108) and
    (2.7, 114), its bars from the band's crossings (the 95% one open to the largest size), the
    targets as lines; the dual fleet, not reached, named in the note; integer ticks."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from portsim.sweep.figures import sizing_plot

    sweep, runs = _runs({"single": _linear(60.0, 20.0, 0.5, (1, 2, 3)), "dual": _linear(50.0, 10.0, 1.0, (2, 4))},
                        energy=lambda x: 2.0, cost_low=lambda x: 1.0 + 0.1 * x, cost_high=lambda x: 4.0 + 0.3 * x)
    summary = summary_frame(sweep, runs, KPIS)
    sizing = sizing_frame(sweep, runs, summary)
    fig = sizing_plot(sweep, runs, summary, sizing)
    ax, ac = fig.axes[:2]
    fig.canvas.draw()
    lines = [(tuple(np.round(ln.get_xdata(), 9)), tuple(np.round(ln.get_ydata(), 9)), ln.get_marker()) for ln in ax.lines]
    h = T_975_1 * 0.5
    assert ((2.4,), (108.0,), "D") in lines and ((2.7,), (114.0,), "D") in lines
    assert (tuple(np.round([(108 - h - 60) / 20, (108 + h - 60) / 20], 9)), (108.0, 108.0), "None") in lines
    assert (tuple(np.round([(114 - h - 60) / 20, 4.0], 9)), (114.0, 114.0), "None") in lines  # open: to the largest size
    assert ((0.0, 1.0), (108.0, 108.0), "None") in lines and ((0.0, 1.0), (120.0, 120.0), "None") in lines  # axhlines
    assert [t.get_text() for t in ax.texts if t.get_text().startswith("not reached")] == [
        "not reached in the swept range: small AGVs (pairs for 40 ft) 90%, 95%"]
    # the costs at 2.4 AGVs: 1.24 - 4.72 EUR per move
    assert ((2.4, 2.4), (1.24, 4.72), "D") in [(tuple(np.round(ln.get_xdata(), 9)), tuple(np.round(ln.get_ydata(), 9)),
                                                 ln.get_marker()) for ln in ac.lines]
    assert list(ac.get_xticks()) == [1, 2, 3, 4]
    plt.close(fig)


def test_a_band_above_the_target_from_the_smallest_size():
    # single m(x) = 100 + 5 x, seeds -+ 1 (h = 12.7): the upper edge is above 108 at 1 AGV already,
    # the curve reaches 108 at 1.6, its lower edge at 1.6 + 12.7 / 5 = 4.14 > 3: open
    sweep, runs = _runs({"single": _linear(100.0, 5.0, 1.0, (1, 2, 3)), "dual": _linear(100.0, 2.0, 0.1, (2, 4))},
                        energy=lambda x: 1.0, cost_low=lambda x: 1.0, cost_high=lambda x: 2.0)
    sizing = sizing_frame(sweep, runs, summary_frame(sweep, runs, KPIS)).set_index(["fleet", "share"])
    r = sizing.loc[("single", 0.90)]
    assert r.agvs == pytest.approx(1.6, rel=1e-12) and r.agvs_ci_low == 1.0 and math.isnan(r.agvs_ci_high)
    assert r.note == f"the band's lower edge {NOT_REACHED}; the band's upper edge {BELOW}"
    # dual: 104 and 108 moves/h: 90% (108) first reached at the last size, exactly
    assert sizing.loc[("dual", 0.90)].agvs == pytest.approx(4.0, rel=1e-12)


def test_one_seed_has_a_sizing_point_and_no_band():
    sweep, runs = _runs({"single": {1: [80.0], 2: [100.0], 3: [120.0]}, "dual": {2: [110.0], 4: [119.0]}},
                        energy=lambda x: 3.0, cost_low=lambda x: 1.0, cost_high=lambda x: 2.0)
    sizing = sizing_frame(sweep, runs, summary_frame(sweep, runs, KPIS)).set_index(["fleet", "share"])
    r = sizing.loc[("single", 0.90)]
    assert r.agvs == pytest.approx(2.4, rel=1e-12) and math.isnan(r.agvs_ci_low) and math.isnan(r.agvs_ci_high)
    assert r.note == NO_BAND
    # dual reaches 108 at its first size: that size, said so
    assert sizing.loc[("dual", 0.90)].agvs == 2.0 and sizing.loc[("dual", 0.90)].note == f"{BELOW}; {NO_BAND}"
    assert sizing.loc[("dual", 0.95)].agvs == pytest.approx(2.0 + 2.0 * (114.0 - 110.0) / 9.0, rel=1e-12)


# ----- [sizes] --------------------------------------------------------------------------------
def test_each_fleet_runs_only_over_its_own_sizes(tmp_path):
    s = load_sweep(SWEEPS / "loop_sized.toml")
    assert s.sized and s.x_key == "fleet_size" and s.fleets == ("dual", "single")
    assert s.points() == [{"fleets.small_agvs": 2}, {"fleets.small_agvs": 4}, {"fleets.single_agvs": 1},
                          {"fleets.single_agvs": 2}, {"fleets.single_agvs": 3}]
    runs = s.runs()
    # 2 + 3 sizes x 2 seeds = 10 runs; tied, the 3 single sizes would run at each small size
    assert len(runs) == 10 and len({r.key for r in runs}) == 10
    assert [(r.fleet, dict(r.overrides), r.seed) for r in runs[:2]] == [("dual", {"fleets.small_agvs": 2}, 1),
                                                                         ("dual", {"fleets.small_agvs": 2}, 2)]
    assert all(dict(r.overrides).keys() == {"fleets.single_agvs" if r.fleet == "single" else "fleets.small_agvs"}
               for r in runs)
    # a shared axis multiplies each fleet's sizes
    p = tmp_path / "two.toml"
    p.write_text(SIZED.replace("single = [1, 2]", "single = [1, 2, 3]") + '[[axis]]\n"cranes.*.handling_s" = [10.0, 15.0]\n')
    two = load_sweep(p)
    assert len(two.runs()) == 20 and two.points()[:2] == [{"fleets.small_agvs": 2, "cranes.*.handling_s": 10.0},
                                                           {"fleets.small_agvs": 2, "cranes.*.handling_s": 15.0}]


SIZED = f'''id = "t"
scenario = "{FIXTURE_SCENARIOS_DIR / 'loop_ops.toml'}"
seeds = 2
[sizes]
dual = [2, 4]
single = [1, 2]
'''


@pytest.mark.parametrize("old,new,expected", [
    ("single = [1, 2]", "single = [1, 1]", ": [sizes] single: repeated size in [1, 1]"),
    ("single = [1, 2]", "single = [1, 2.5]", ": [sizes] single: expected a non-empty list of whole numbers of AGVs"),
    ("single = [1, 2]", "single = []", ": [sizes] single: expected a non-empty list of whole numbers of AGVs"),
    ("single = [1, 2]", "single = 2", ": [sizes] single: expected list, got int 2"),
    ("single = [1, 2]", "small = [1, 2]", ": [sizes] small: unknown fleet (known: dual, single)"),
    ("seeds = 2", 'seeds = 2\nfleets = ["dual", "single"]', ""),  # both sized: fine
    ("single = [1, 2]\n", "", None),  # one fleet sized: that fleet's sweep (below)
    ("seeds = 2", 'seeds = 2\nfleets = ["single"]', ": [sizes] dual: not one of fleets = ['single']"),
    ("single = [1, 2]\n", '[[axis]]\n"cranes.*.handling_s" = [10.0]\n', None),
    ("single = [1, 2]", 'single = [1, 2]\n[[axis]]\nfleets.single_agvs = [3]',
     ": [axis.0] fleets.single_agvs: already on [sizes] (each fleet's own sizes)"),
    ("single = [1, 2]", 'single = [1, 2]\n[figures]\nx = "fleets.single_agvs"',
     ': [figures] x: must be "fleet_size" with [sizes]'),
    ("dual = [2, 4]", "dual = [2, 1]", ": [sizes] dual = 1: " + str(FIXTURE_SCENARIOS_DIR / "loop_ops.toml")
     + " (with fleets.small_agvs = 1): [fleets] small_agvs: must be >= 2"),
])
def test_sizes_validation_by_message(tmp_path, old, new, expected):
    assert old in SIZED
    p = tmp_path / "s.toml"
    p.write_text(SIZED.replace(old, new))
    if expected is None:
        assert load_sweep(p).fleets == ("dual",)
        return
    if expected == "":
        assert len(load_sweep(p).runs()) == 8
        return
    with pytest.raises(PortsimInputError) as exc:
        load_sweep(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}: ") and "\n" not in msg and expected in msg, msg


def test_sizes_missing_a_fleet_of_fleets(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SIZED.replace("single = [1, 2]\n", "").replace("seeds = 2", 'seeds = 2\nfleets = ["dual", "single"]'))
    with pytest.raises(PortsimInputError, match=r"s\.toml: \[sizes\] single: missing: every fleet of fleets"):
        load_sweep(p)


def test_bad_size_exit_2_one_line_no_output(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(SIZED.replace("single = [1, 2]", "single = [1, 0]"))
    line = sweep_refused(p, tmp_path / "out")
    assert "bad.toml: [sizes] single = 0: " in line and "[fleets] single_agvs: must be >= 1" in line
