"""Figures a planner reads: map labels that do not overlap, one colour scale for both fleets'
maps, the same fleet colours in `portsim run` and `portsim sweep` figures."""
from __future__ import annotations

import itertools

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

from fixture_paths import NETWORKS_DIR  # noqa: E402
from portsim.network.net import load_handover_points, net_file_of  # noqa: E402
from portsim.network.netmap import draw_network, station_labels  # noqa: E402

TERMINAL_A = NETWORKS_DIR / "terminal_a"


def test_map_labels_do_not_overlap():
    """terminal_a: one label per station (4 cranes with 3 lanes, 6 blocks with 2 loops), no two
    label boxes touching, as drawn at the size the run writes."""
    points = load_handover_points(TERMINAL_A)
    fig, ax = plt.subplots(figsize=(12, 6), dpi=150)
    labels = draw_network(fig, ax, net_file_of(TERMINAL_A), points)
    fig.canvas.draw()
    boxes = [t.get_window_extent() for t in labels]
    plt.close(fig)
    assert sorted(t.get_text() for t in labels) == sorted({p.station_id for p in points}) and len(labels) == 10
    for (a, ta), (b, tb) in itertools.combinations(zip(boxes, labels), 2):
        assert not a.overlaps(b), (ta.get_text(), tb.get_text())


def test_station_label_at_its_points():
    points = load_handover_points(TERMINAL_A)
    at = {name: (x, y) for name, x, y in station_labels(points)}
    crane = [p for p in points if p.station_id == "crane_2"]
    assert at["crane_2"] == (pytest.approx(sum(p.x_m for p in crane) / 3), max(p.y_m for p in crane))


def test_one_colour_scale_for_both_fleets():
    """The scale tops at the larger fleet's busiest lane of at least 15 m; a 0.5 m connector
    read at 0.9 stays out of it (it takes the top colour)."""
    from portsim.terminal.figures import map_value_range

    lengths = {"long_a": 100.0, "long_b": 40.0, "stub": 0.5}
    means = {"dual": {"long_a": 0.05, "long_b": 0.02, "stub": 0.9}, "single": {"long_a": 0.03, "long_b": 0.08, "stub": 0.4}}
    assert map_value_range(means, lengths) == (0.0, 0.08)
    assert map_value_range({"dual": {"stub": 0.9}}, lengths) == (0.0, 1.0)  # nothing to scale by: the full range


def test_fleets_coloured_alike_in_run_and_sweep_figures():
    from portsim.sweep.figures import FLEET_STYLE
    from portsim.terminal import figures

    assert figures.FLEET_COLOURS == {f: c for f, (c, _name) in FLEET_STYLE.items()} == {"dual": "tab:orange",
                                                                                       "single": "tab:blue"}


def _sweep_summary(sweep, moves):
    """A hand-made summary.csv of `sweep`: moves/h per point and fleet as given, 2 seeds."""
    import pandas as pd

    from portsim.sweep import adapter
    from portsim.sweep.summary import summary_frame

    rows = [{"point": p, **pt, "seed": seed, "fleet": f, "fleet_size": pt.get(adapter.SIZE_KEYS[f]), "status": "ok",
             "moves_per_hour": moves[p] + 3.0 * seed}
            for p, (pt, fleets) in enumerate(zip(sweep.points(), sweep.point_fleets())) for seed in (1, 2) for f in fleets]
    return summary_frame(sweep, pd.DataFrame(rows), [("moves_per_hour", "moves/h")])


def test_sweep_x_ticks_are_the_fleet_sizes_and_the_label_reads():
    """fleet_size.toml's sizes (each fleet its own) are the ticks, whole numbers, as they are in
    the tied form's six sizes; a key without [figures] x_label is named in words."""
    from fixture_paths import ROOT
    from portsim.sweep.figures import _plot_metric, key_label, x_label
    from portsim.sweep.spec import load_sweep

    def ticks_of(sweep):
        fig, ax = plt.subplots()
        moves = [50.0 + 10.0 * i for i in range(len(sweep.points()))]
        _plot_metric(ax, sweep, _sweep_summary(sweep, moves), "moves_per_hour")
        fig.canvas.draw()
        ticks = list(ax.get_xticks())
        plt.close(fig)
        return ticks

    sweep = load_sweep(ROOT / "sweeps" / "fleet_size.toml", check_points=False)
    sizes = sorted({v for p in sweep.points() for v in p.values()})
    assert sweep.sized and len(sizes) <= 12 and ticks_of(sweep) == sizes
    assert x_label(sweep) == "AGVs in the fleet (each fleet its own sizes)"
    loop = load_sweep(ROOT / "tests" / "fixtures" / "sweeps" / "loop_sizes.toml")  # tied, no x_label
    assert ticks_of(loop) == [1, 2]
    assert x_label(loop) == "single 15 m AGVs (with small AGVs)" and key_label("workload.n_jobs") == "jobs"


@pytest.mark.parametrize("top", [0.5, 2.0])  # 2.0: the second map has a lane above the scale, its colour bar an arrow
def test_maps_drawn_once_equal_maps_drawn_anew(tmp_path, top):
    """`plot_networks` draws the network once and re-colours it for the next fleet: each PNG is
    byte for byte the one `plot_network` draws alone, on generated lane values."""
    import numpy as np

    from portsim.network.net import load_net
    from portsim.network.netmap import plot_network, plot_networks

    net_file = net_file_of(TERMINAL_A)
    points = load_handover_points(TERMINAL_A)
    lanes = [lane.getID() for edge in load_net(net_file).getEdges(withInternal=True) for lane in edge.getLanes()]
    rng = np.random.default_rng(7)
    values = [dict(zip(lanes, rng.uniform(0.0, 1.0, len(lanes)))), dict(zip(lanes, rng.uniform(0.0, top, len(lanes))))]
    maps = [(tmp_path / f"series_{k}.png", v, f"fleet {k}") for k, v in enumerate(values)]
    plot_networks(net_file, points, maps, value_label="share", value_range=(0.0, 1.0))
    for k, v in enumerate(values):
        alone = plot_network(net_file, points, tmp_path / f"alone_{k}.png", lane_values=v, title=f"fleet {k}",
                             value_label="share", value_range=(0.0, 1.0))
        assert (tmp_path / f"series_{k}.png").read_bytes() == alone.read_bytes(), k
    assert maps[0][0].read_bytes() != maps[1][0].read_bytes()  # the colours did change
