"""`portsim replay`: an animated GIF of a 120 s run whose frames differ, AGVs coloured by the
carrier state of carriers.csv, containers drawn, the same run giving the same bytes, bad options
refused with one line."""
from __future__ import annotations

import math
import os

import numpy as np
import pandas as pd
import pytest
from PIL import Image, ImageSequence

from fixture_paths import FIXTURE_SCENARIOS_DIR
from hostile import assert_one_line, leftovers
from portsim.cli import main
from portsim.terminal.replay import CONTAINER_COLOUR, STATE_COLOURS, body_polygon, centred_box, last_fcd_time

LOOP_OPS = FIXTURE_SCENARIOS_DIR / "loop_small_ops.toml"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("replay") / "run"
    assert main(["run", str(LOOP_OPS), "--duration", "120", "--out", str(d), "--quiet"]) == 0
    return d


def frames(path):
    with Image.open(path) as im:
        return [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(im)]


def test_body_polygon_and_centred_box_known_answers():
    # front-bumper centre (10, 0), heading +x, 6.2 m x 2.5 m: the body spans x in [3.8, 10], y in [-1.25, 1.25]
    np.testing.assert_allclose(body_polygon(10.0, 0.0, 0.0, 6.2, 2.5),
                               [[10, 1.25], [10, -1.25], [3.8, -1.25], [3.8, 1.25]], atol=1e-12)
    # heading north: the body hangs south of the front
    np.testing.assert_allclose(body_polygon(0.0, 0.0, math.pi / 2, 6.2, 2.5),
                               [[-1.25, 0], [1.25, 0], [1.25, -6.2], [-1.25, -6.2]], atol=1e-12)
    np.testing.assert_allclose(centred_box(5.0, 5.0, 0.0, 12.192, 2.438).mean(axis=0), [5.0, 5.0], atol=1e-12)


def test_replay_of_a_120_s_run_is_an_animated_gif_whose_frames_differ(run_dir, tmp_path, capsys):
    out = tmp_path / "run.gif"
    assert main(["replay", str(run_dir), "--out", str(out)]) == 0
    assert capsys.readouterr().out == f"wrote {out} (121 frames at 10 fps)\n"
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 121 and im.info["duration"] == 100 and im.info["loop"] == 0
    f = frames(out)
    differing = sum(bool((a != b).any()) for a, b in zip(f, f[1:]))
    assert differing == 120  # the clock alone changes every frame
    assert last_fcd_time(run_dir / "sumo_dual" / "fcd.xml") == 120.0
    assert leftovers(tmp_path) == []


def _has_colour(img: np.ndarray, hex_colour: str, tol: int = 12) -> int:
    rgb = np.array([int(hex_colour[i:i + 2], 16) for i in (1, 3, 5)])
    return int((np.abs(img.astype(int) - rgb).max(axis=2) <= tol).sum())


def _legend_free(img: np.ndarray) -> np.ndarray:
    return img[: int(img.shape[0] * 0.85)]  # the legend strip is below the map


def test_agvs_coloured_by_the_logged_state(run_dir, tmp_path):
    carriers = pd.read_csv(run_dir / "carriers.csv")
    single = carriers[carriers.fleet == "single"]
    # a pickup's handover: the carrier comes to it empty (at a dropoff's the box is still aboard)
    after_empty = single.groupby("carrier_id").state.shift(1).ne("loaded")
    for state in ("handover", "loaded"):
        row = single[(single.state == state) & (after_empty if state == "handover" else True)].iloc[0]
        t = math.floor(0.5 * (row.start_s + row.end_s))
        out = tmp_path / f"{state}.gif"
        assert main(["replay", str(run_dir), "--fleet", "single", "--start", str(t), "--end", str(t), "--out", str(out),
                     "--quiet"]) == 0
        (img,) = frames(out)
        others = [s for s in STATE_COLOURS if s != state and s != "idle"]
        assert _has_colour(_legend_free(img), STATE_COLOURS[state]) > 20, state  # the 15 m AGV: ~24 x 5 px
        assert all(_has_colour(_legend_free(img), STATE_COLOURS[s]) == 0 for s in others), state
        # a loaded carrier shows its container, an outline of ~150 px drawn in its exact colour (within 5:
        # an AGV's dark edge over a point marker blends to within 10 of it)
        box_px = _has_colour(_legend_free(img), CONTAINER_COLOUR, tol=5)
        assert (box_px > 50) if state == "loaded" else (box_px == 0), (state, box_px)


def test_same_run_same_gif_bytes(run_dir, tmp_path):
    for name in ("a.gif", "b.gif"):
        assert main(["replay", str(run_dir), "--start", "30", "--end", "60", "--out", str(tmp_path / name), "--quiet"]) == 0
    assert (tmp_path / "a.gif").read_bytes() == (tmp_path / "b.gif").read_bytes()


@pytest.mark.parametrize("args,message", [
    (["--fleet", "both"], "argument --fleet: invalid choice: 'both' (choose from 'dual', 'single')"),
    (["--start", "-1"], "argument --start: must be a finite number of seconds >= 0 (got -1)"),
    (["--end", "inf"], "argument --end: must be a finite number of seconds >= 0 (got inf)"),
    (["--start", "50", "--end", "10"], "--end 10: must not be before --start (50)"),
    (["--start", "500", "--end", "600"], "sumo_dual/fcd.xml: no FCD timestep in [500, 600] s"),
    (["--out", "{tmp}/x.avi"], "--out {tmp}/x.avi: expected a .gif or .mp4 file name"),
])
def test_bad_replay_options_one_line(run_dir, tmp_path, capsys, args, message):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    if "--out" not in args:
        args += ["--out", str(tmp_path / "r.gif")]
    before = sorted(os.listdir(run_dir))
    rc = main(["replay", str(run_dir), *args, "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    assert message.replace("{tmp}", str(tmp_path)) in assert_one_line(err)
    assert os.listdir(tmp_path) == [] and sorted(os.listdir(run_dir)) == before


def test_out_naming_a_folder_is_refused(run_dir, tmp_path, capsys):
    (tmp_path / "d.gif").mkdir()
    assert main(["replay", str(run_dir), "--out", str(tmp_path / "d.gif")]) == 2
    assert assert_one_line(capsys.readouterr().err) == f"portsim: error: --out {tmp_path / 'd.gif'}: is a folder, expected a file name"
    assert os.listdir(tmp_path) == ["d.gif"] and os.listdir(tmp_path / "d.gif") == []


def test_not_a_run_folder(tmp_path, capsys):
    rc = main(["replay", str(tmp_path), "--out", str(tmp_path / "r.gif")])
    assert rc == 2
    assert assert_one_line(capsys.readouterr().err) == (
        f"portsim: error: {tmp_path}: no fcd.xml or sumo_<fleet>/fcd.xml: not a portsim run folder")


def test_mp4_without_a_writer_is_refused_or_written(run_dir, tmp_path, capsys):
    from portsim.terminal.replay import mp4_available

    out = tmp_path / "r.mp4"
    rc = main(["replay", str(run_dir), "--start", "0", "--end", "5", "--out", str(out), "--quiet"])
    if mp4_available():
        assert rc == 0 and out.stat().st_size > 0
    else:
        assert rc == 2 and "no MP4 writer installed (pip install imageio-ffmpeg)" in assert_one_line(capsys.readouterr().err)
        assert os.listdir(tmp_path) == []


def test_replay_of_a_mission_run(tmp_path, capsys):
    """A mission run (no job model): fcd.xml at the top, no carriers.csv: one colour, no --fleet."""
    run = tmp_path / "run"
    assert main(["run", str(FIXTURE_SCENARIOS_DIR / "straight_pair.toml"), "--duration", "10", "--out", str(run), "--quiet"]) == 0
    assert main(["replay", str(run), "--out", str(tmp_path / "m.gif"), "--quiet"]) == 0
    assert len(frames(tmp_path / "m.gif")) == 11
    assert main(["replay", str(run), "--fleet", "dual", "--out", str(tmp_path / "x.gif")]) == 2
    assert assert_one_line(capsys.readouterr().err) == (
        f"portsim: error: --fleet dual: {run} is a mission run (one fleet, fcd.xml at the top)")
