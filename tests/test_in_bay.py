"""Which carriers stand in a buffer bay (`OpsDirector._in_bay`): the longest-standstill KPI leaves
them out, so a leader waiting in its bay for its follower is not a carrier stuck on the road
(issue 18: with "waiting" dropped, terminal_a's longest standstill went 91 -> 218 s)."""
import pytest

from portsim.terminal.dual_fleet import OpsDirector, _Carrier

BAY = ("buffer_0", 12.0)
IN_A_BAY = ("parked", "held", "waiting", "unparking")  # the states a carrier holding a bay stands in it
STATES = ("parked", "home", "free", "held", "held_road", "waiting", "unparking", "driving", "coupled", "faulted")


@pytest.mark.parametrize("state", STATES)
def test_a_carrier_is_in_its_bay_only_while_it_stands_there(state):
    assert OpsDirector._in_bay(_Carrier(agv=0, state=state, bay=BAY)) is (state in IN_A_BAY)
    # without a bay no state is in one: a carrier waiting on the road for its follower is on the road
    assert OpsDirector._in_bay(_Carrier(agv=0, state=state, bay=None)) is False
