"""Zones of a network from its own description: the `zone` param of every edge.

The plain-XML sources give each edge `<param key="zone" value="yard"/>` (netconvert carries
edge params into the .net.xml, where sumolib reads them); every lane of the edge is in that zone.
A junction (internal) lane is in the zone of the lane it leaves from (the connection's from-lane;
an internal lane behind another one of the same junction, that one's zone): the time an AGV
spends crossing a junction counts where it came from, and the lane occupancy the KPIs read
covers every lane the AGVs drive on (about half of terminal_a's road time is inside junctions).
A lane whose edge has no zone param is in `UNZONED`, so every lane is in exactly one zone;
`portsim net check` names such lanes and fails, so a shipped network has none
(tests/test_zones.py checks every shipped network and fixture).
"""
from __future__ import annotations

import re

from portsim.util.errors import PortsimInputError

ZONE_PARAM = "zone"  # the edge param that names the zone
UNZONED = "unzoned"  # the zone of a lane whose edge sets none
RESERVED = ("overall",)  # the KPIs' name for the whole network
_NAME = re.compile(r"^[a-z][a-z0-9_]*$")  # zone names become KPI names (mean_occupied_length_share_<zone>)


def lane_zones(net, where: str = "network") -> dict[str, str]:
    """{lane id: zone} of every lane: the normal lanes in the net's edge order, then the junction
    lanes (module docstring). A zone name that is not lower-case letters, digits and "_"
    (starting with a letter), or a reserved name -> PortsimInputError naming `where` and the edge."""
    out: dict[str, str] = {}
    for edge in net.getEdges(withInternal=False):
        zone = edge.getParam(ZONE_PARAM, UNZONED)
        if zone != UNZONED and (not _NAME.match(zone) or zone in RESERVED):
            raise PortsimInputError(f"{where}: edge {edge.getID()}: zone {zone!r} must be lower-case letters, digits "
                                    f"and '_', starting with a letter, and not {', '.join(RESERVED)}")
        for lane in edge.getLanes():
            out[lane.getID()] = zone
    return {**out, **_junction_zones(net, out)}


def _junction_zones(net, normal: dict[str, str]) -> dict[str, str]:
    """{internal lane id: zone}: the zone of the normal lane it leaves from, or of the internal
    lane before it; UNZONED when neither is known (a lane no connection uses)."""
    out: dict[str, str] = {}
    for edge in net.getEdges(withInternal=False):
        for lane in edge.getLanes():
            for conn in lane.getOutgoing():
                if conn.getViaLaneID():
                    out.setdefault(conn.getViaLaneID(), normal[lane.getID()])
    internal = [lane for e in net.getEdges(withInternal=True) if e.getFunction() == "internal" for lane in e.getLanes()]
    for _ in range(len(internal)):  # chains of internal lanes: each takes the zone of the one before
        todo = [lane for lane in internal if lane.getID() not in out]
        for lane in todo:
            before = [out[x.getID()] for x in lane.getIncoming() if x.getID() in out]
            if before:
                out[lane.getID()] = before[0]
        if len(todo) == sum(1 for lane in internal if lane.getID() not in out):
            break
    return {lane.getID(): out.get(lane.getID(), UNZONED) for lane in internal}


def zone_names(zones: dict[str, str]) -> list[str]:
    """The network's zones, sorted: the same list (and KPI rows) for every fleet."""
    return sorted(set(zones.values()))


def network_lanes(net, where: str = "network") -> tuple[dict[str, float], dict[str, str]]:
    """({lane id: length [m]}, {lane id: zone}) of every lane, junction lanes included: what the
    loop samples and the KPIs weigh by (`lane_zones`' order)."""
    zones = lane_zones(net, where)
    return {lane: net.getLane(lane).getLength() for lane in zones}, zones


def unzoned_lanes(zones: dict[str, str]) -> list[str]:
    """The lanes without a zone: the normal ones (their edge sets none; the junction lanes behind
    them follow once it does), else junction lanes no connection leads into."""
    unzoned = [lane for lane, zone in zones.items() if zone == UNZONED]
    return [lane for lane in unzoned if not lane.startswith(":")] or unzoned


__all__ = ["ZONE_PARAM", "UNZONED", "lane_zones", "network_lanes", "zone_names", "unzoned_lanes"]
