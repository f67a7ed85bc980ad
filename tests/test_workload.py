"""Workload: job generation, the jobs CSV and [workload] / [[cranes]] / [[blocks]] validation."""
from __future__ import annotations

import tomllib
from collections import Counter

import pytest

from portsim.util.errors import PortsimInputError
from portsim.network.net import HandoverPoint
from portsim.terminal.workload import (BlockSpec, CraneSpec, Job, generate_jobs, parse_workload, read_jobs_csv,
                              write_jobs_csv)

POINTS = {p.point_id: p for p in [HandoverPoint("crane_0", "crane", "quay", 0, 10.0),
                                  HandoverPoint("crane_1", "crane", "quay", 0, 50.0),
                                  HandoverPoint("block_0", "block", "yard", 0, 10.0),
                                  HandoverPoint("block_1", "block", "yard", 0, 30.0)]}
CRANES = [CraneSpec("crane_0"), CraneSpec("crane_1")]
BLOCKS = [BlockSpec("block_0"), BlockSpec("block_1")]


def test_job_points_and_teu():
    d = Job("J1", "discharge", 40, "crane_0", "block_1")
    l = Job("J2", "load", 20, "crane_1", "block_0")
    assert (d.pickup_point, d.dropoff_point, d.teu) == ("crane_0", "block_1", 2)
    assert (l.pickup_point, l.dropoff_point, l.teu) == ("block_0", "crane_1", 1)
    assert Job("J3", "load", 45, "crane_0", "block_0").teu == 2
    assert CraneSpec("c", 36.0, 10.0).cycle_s == 100.0


def test_generate_is_deterministic_round_robin_and_follows_the_mix():
    a = generate_jobs(3000, {20: 0.4, 40: 0.57, 45: 0.03}, 0.5, CRANES, BLOCKS, seed=7)
    b = generate_jobs(3000, {20: 0.4, 40: 0.57, 45: 0.03}, 0.5, CRANES, BLOCKS, seed=7)
    c = generate_jobs(3000, {20: 0.4, 40: 0.57, 45: 0.03}, 0.5, CRANES, BLOCKS, seed=8)
    assert a == b and a != c
    assert [j.crane_id for j in a[:4]] == ["crane_0", "crane_1", "crane_0", "crane_1"]
    assert a[0].job_id == "J0001" and len({j.job_id for j in a}) == 3000
    sizes = Counter(j.size_ft for j in a)
    assert sizes[20] / 3000 == pytest.approx(0.40, abs=0.03)
    assert sizes[40] / 3000 == pytest.approx(0.57, abs=0.03)
    assert sizes[45] / 3000 == pytest.approx(0.03, abs=0.01)
    assert sum(j.kind == "discharge" for j in a) / 3000 == pytest.approx(0.5, abs=0.03)
    assert {j.block_id for j in a} == {"block_0", "block_1"}
    with pytest.raises(ValueError, match="sum to 1"):
        generate_jobs(5, {20: 0.5, 40: 0.4}, 0.5, CRANES, BLOCKS, seed=1)


def test_jobs_csv_round_trip(tmp_path):
    jobs = generate_jobs(12, None, 0.3, CRANES, BLOCKS, seed=3)
    write_jobs_csv(jobs, tmp_path / "jobs.csv")
    assert read_jobs_csv(tmp_path / "jobs.csv", CRANES, BLOCKS) == jobs


@pytest.mark.parametrize("row, col, msg", [
    ("J2,load,40,crane_9,block_0", "crane_id", "unknown crane 'crane_9'"),
    ("J2,load,40,crane_0,block_7", "block_id", "unknown block 'block_7'"),
    ("J2,unload,40,crane_0,block_0", "kind", "'unload' is not one of"),
    ("J2,load,30,crane_0,block_0", "size_ft", "'30' is not one of"),
    ("J1,load,40,crane_0,block_0", "job_id", "duplicate job id"),
])
def test_jobs_csv_errors_name_file_row_and_column(tmp_path, row, col, msg):
    f = tmp_path / "jobs.csv"
    f.write_text("job_id,kind,size_ft,crane_id,block_id\nJ1,discharge,20,crane_0,block_1\n" + row + "\n")
    with pytest.raises(PortsimInputError) as e:
        read_jobs_csv(f, CRANES, BLOCKS)
    text = str(e.value)
    assert text.startswith(f"{f}: row 3 column '{col}': ") and msg in text and "\n" not in text


def scenario(tmp_path, body: str):
    path = tmp_path / "s.toml"
    path.write_text(body)
    with open(path, "rb") as fh:
        return path, tomllib.load(fh)


GOOD = """
[workload]
n_jobs = 10
seed = 4
discharge_share = 0.6
[workload.mix]
"20" = 0.5
"40" = 0.5
[[cranes]]
point_id = "crane_1"
gross_rate_moves_per_h = 30.0
handling_s = 12.0
[[blocks]]
point_id = "block_0"
handover_s = 8.0
"""


def test_parse_workload_generated(tmp_path):
    path, raw = scenario(tmp_path, GOOD)
    w = parse_workload(path, raw, POINTS)
    assert w.cranes == (CraneSpec("crane_1", 30.0, 12.0),) and w.blocks == (BlockSpec("block_0", 8.0),)
    assert len(w.jobs) == 10 and {j.crane_id for j in w.jobs} == {"crane_1"} and {j.size_ft for j in w.jobs} <= {20, 40}
    assert w.jobs == generate_jobs(10, {20: 0.5, 40: 0.5}, 0.6, w.cranes, w.blocks, 4)
    assert w.source == "generated:seed=4"


def test_parse_workload_csv_and_defaults(tmp_path):
    (tmp_path / "jobs.csv").write_text("job_id,kind,size_ft,crane_id,block_id\nA,load,45,crane_1,block_1\n")
    path, raw = scenario(tmp_path, '[workload]\njobs_csv = "jobs.csv"\n')
    w = parse_workload(path, raw, POINTS)
    assert [c.point_id for c in w.cranes] == ["crane_0", "crane_1"] and len(w.blocks) == 2
    assert w.jobs == (Job("A", "load", 45, "crane_1", "block_1"),)


@pytest.mark.parametrize("edit, key, msg", [
    (('"40" = 0.5', '"40" = 0.4'), "[workload] mix", "shares sum to 0.9"),
    (('"40" = 0.5', '"30" = 0.5'), "[workload.mix] 30", "unknown key"),
    (("seed = 4", "seed = 4\nspeed = 2"), "[workload] speed", "unknown key"),
    (("gross_rate_moves_per_h = 30.0", "gross_rate_moves_per_h = -30.0"), "[cranes.0] gross_rate_moves_per_h", "must be in [0.0036, 3600]"),
    (("handling_s = 12.0", "handling_s = -1.0"), "[cranes.0] handling_s", "must be >= 0"),
    (("handover_s = 8.0", "handover_s = -8.0"), "[blocks.0] handover_s", "must be in [0, 1e+06]"),
    (('point_id = "crane_1"', 'point_id = "block_1"'), "[cranes.0] point_id", "is not a crane handover point"),
    (('point_id = "block_0"', 'point_id = "block_9"'), "[blocks.0] point_id", "is not a block handover point"),
    (("handover_s = 8.0", "handover_s = 8.0\ncolour = 1"), "[blocks.0] colour", "unknown key"),
    (("n_jobs = 10", 'n_jobs = 10\njobs_csv = "x.csv"'), "[workload] discharge_share", "not allowed together with jobs_csv"),
    (("handling_s = 12.0", "handling_s = 200.0"), "[cranes.0] handling_s", "exceeds the crane cycle"),
])
def test_parse_workload_errors(tmp_path, edit, key, msg):
    assert edit[0] in GOOD
    path, raw = scenario(tmp_path, GOOD.replace(edit[0], edit[1], 1))
    with pytest.raises(PortsimInputError) as e:
        parse_workload(path, raw, POINTS)
    text = str(e.value)
    assert text.startswith(f"{path}: {key}: ") and msg in text and "\n" not in text


def test_parse_workload_csv_unknown_crane_names_the_csv(tmp_path):
    (tmp_path / "jobs.csv").write_text("job_id,kind,size_ft,crane_id,block_id\nA,load,45,crane_7,block_1\n")
    path, raw = scenario(tmp_path, '[workload]\njobs_csv = "jobs.csv"\n')
    with pytest.raises(PortsimInputError, match=r"jobs\.csv: row 2 column 'crane_id': unknown crane 'crane_7'"):
        parse_workload(path, raw, POINTS)
