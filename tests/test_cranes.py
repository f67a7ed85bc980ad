"""The cranes' own rules (`portsim.terminal.cranes`), without the ops around them: closed forms."""
from __future__ import annotations

import pytest

from portsim.terminal.cranes import QuayCrane, YardCrane
from portsim.terminal.workload import BlockSpec, CraneSpec

CATEGORY = {"J0": ("discharge", 20), "J1": ("discharge", 40), "J2": ("discharge", 20)}.__getitem__


def _crane(queue):
    return QuayCrane(CraneSpec("crane_0", 36.0, 15.0), 0, list(queue), list(queue))  # cycle 100 s


def test_a_crane_with_every_carrier_docked_works_at_its_gross_rate():
    c = _crane(["J0", "J1", "J2"])
    c.docked = {"J0": 0.0, "J1": 0.0, "J2": 0.0}
    events = c.advance(1000.0, CATEGORY, 60.0)
    starts = [e[4] for e in events if e[0] == "start"]
    ends = [e[2] for e in events if e[0] == "done"]
    assert starts == [0.0, 100.0, 200.0] and ends == [15.0, 115.0, 215.0]  # one cycle apart, 15 s each
    assert [e[:2] for e in events] == [("start", "J0"), ("done", "J0"), ("start", "J1"), ("done", "J1"),
                                       ("start", "J2"), ("done", "J2")]
    assert c.ready_s == pytest.approx(300.0) and not c.queue and c.current is None


def test_a_docked_carrier_of_the_heads_category_goes_first_another_after_the_wait():
    c = _crane(["J0", "J1", "J2"])
    c.docked = {"J2": 10.0}  # J2 is a 20 ft discharge like the head J0: served in its place at once
    (start,) = c.advance(10.0, CATEGORY, 60.0)
    assert start == ("start", "J2", 0, 0.0, 10.0) and c.resequenced == 1
    c = _crane(["J0", "J1"])
    c.docked = {"J1": 10.0}  # another category: after 60 s of waiting with it docked
    assert c.advance(69.9, CATEGORY, 60.0) == []
    assert c.advance(70.0, CATEGORY, 60.0) == [("start", "J1", 0, 0.0, 70.0)] and c.out_of_sequence == 1


def test_a_yard_crane_serves_one_box_at_a_time_in_docking_order():
    y = YardCrane(BlockSpec("block_0", 10.0), {"A": 80.0, "B": 5.0, "C": 80.0}, free_s=0.0)
    assert y.serve(["A", "B"], 20.0) == ((20.0, 30.0), (100.0, 110.0))  # B once the crane is back from A
    assert y.free_s == pytest.approx(110.0)  # B's service is shorter than its handover: the handover
    y.queue = ["T1", "T2"]
    assert y.due(109.9) is None and y.due(110.0) == "T1" and y.queue == ["T2"]
    no_crane = YardCrane(BlockSpec("block_0", 10.0), None)
    assert no_crane.serve(["A", "C"], 5.0) == ((5.0, 15.0), (15.0, 25.0))
