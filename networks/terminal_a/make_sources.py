"""Write terminal_a's plain-XML sources (terminal_a.nod.xml, terminal_a.edg.xml).

The committed XML is the source of truth; this script documents how it was drawn and
regenerates it: `python networks/terminal_a/make_sources.py && python -m portsim net build terminal_a`.
Pure bends (two-edge corners) are drawn as arcs in the edge shapes because netconvert only
rounds corners (node `radius`) at real junctions.
Coordinates [m]: x along the quay (east), y inland (north); quay wall at y = 0.
"""
from __future__ import annotations

import math
from pathlib import Path

HERE = Path(__file__).resolve().parent

LANE_WIDTH_M = 4.0  # [m]
SPEED_MPS = 6.0  # [m/s] AGV top speed (terminal.md)
JUNCTION_RADIUS_M = 15.0  # [m] corner radius at diverges / merges (formation controller >= 15 m)
BEND_RADIUS_M = 20.0  # [m] the loop's four corners
LOOP_RADIUS_M = 20.0  # [m] U-turn at the top of each block's transfer loop
ARC_STEP_DEG = 5.0  # shape point every 5 degrees of arc

Y_QUAY_LANE_M = 15.0  # crane interchange lane, between the crane legs (rails at y = 5 and 35)
Y_BYPASS_M = 55.0  # apron bypass lane in the cranes' back reach
Y_YARD_ROAD_M = 130.0  # yard-side apron road
Y_TRANSFER_ZONE_M = 165.0  # block waterside end: 130 m from the landside crane rail (y = 35)
Y_LOOP_TOP_M = 185.0  # straight block lane ends here, then the U-turn (top at 205 m)
X_WEST_M = 0.0
X_EAST_M = 560.0
CRANE_X_M = (130.0, 230.0, 330.0, 430.0)  # 100 m apart
BLOCK_X_M = tuple(70.0 + 80.0 * i for i in range(6))  # block centre lines, 80 m pitch
BLOCK_LANE_OFFSET_M = LOOP_RADIUS_M  # in-lane at centre + 20 m, out-lane at centre - 20 m
CONNECTOR_X_M = {0: 90.0, 2: 290.0}  # bypass -> quay lane, 40 m before cranes 0 and 2
CROSS_BLOCKS = (1, 3, 5)  # blocks also reachable straight from the bypass lane


def arc(cx: float, cy: float, r: float, start_deg: float, end_deg: float) -> list[tuple[float, float]]:
    """Points on a circle, angles in degrees (maths convention), both ends included."""
    n = max(1, round(abs(end_deg - start_deg) / ARC_STEP_DEG))
    return [
        (cx + r * math.cos(math.radians(start_deg + (end_deg - start_deg) * k / n)),
         cy + r * math.sin(math.radians(start_deg + (end_deg - start_deg) * k / n)))
        for k in range(n + 1)
    ]


def fmt(points: list[tuple[float, float]]) -> str:
    return " ".join(f"{x:.2f},{y:.2f}" for x, y in points)


def main() -> None:
    nodes: dict[str, tuple[float, float, float | None]] = {}  # id -> x, y, radius
    edges: list[tuple[str, str, str, list[tuple[float, float]] | None]] = []

    def node(nid: str, x: float, y: float, radius: float | None = JUNCTION_RADIUS_M) -> str:
        nodes[nid] = (x, y, radius)
        return nid

    def edge(eid: str, a: str, b: str, shape: list[tuple[float, float]] | None = None) -> None:
        edges.append((eid, a, b, shape))

    r, xw, xe = BEND_RADIUS_M, X_WEST_M, X_EAST_M
    sw = node("sw", xw, Y_BYPASS_M)  # west lane splits: on to the quay lane, or left onto the bypass
    ne = node("ne", xe, Y_BYPASS_M)  # bypass merges into the east lane
    q_nodes = {k: node(f"q{k}", x, Y_QUAY_LANE_M) for k, x in CONNECTOR_X_M.items()}
    a_nodes = {k: node(f"a{k}", x, Y_BYPASS_M) for k, x in CONNECTOR_X_M.items()}
    yin = {i: node(f"yin{i}", bx + BLOCK_LANE_OFFSET_M, Y_YARD_ROAD_M) for i, bx in enumerate(BLOCK_X_M)}
    yout = {i: node(f"yout{i}", bx - BLOCK_LANE_OFFSET_M, Y_YARD_ROAD_M) for i, bx in enumerate(BLOCK_X_M)}
    x_nodes = {i: node(f"ax{i}", BLOCK_X_M[i] + BLOCK_LANE_OFFSET_M, Y_BYPASS_M) for i in CROSS_BLOCKS}

    # Quay (crane interchange) lane, eastbound; the SW and NE bends are arcs in the edge shapes.
    q1, q3 = q_nodes[0], q_nodes[2]
    edge("quay_0", sw, q1, [(xw, Y_BYPASS_M)] + arc(xw + r, Y_QUAY_LANE_M + r, r, 180, 270) + [(CONNECTOR_X_M[0], Y_QUAY_LANE_M)])
    edge("quay_1", q1, q3)
    edge("quay_2", q3, ne, [(CONNECTOR_X_M[2], Y_QUAY_LANE_M)] + arc(xe - r, Y_QUAY_LANE_M + r, r, 270, 360) + [(xe, Y_BYPASS_M)])

    # Bypass lane, eastbound, with exits to the quay lane (connectors) and to the blocks (cross lanes).
    bypass_stops = sorted([(xw, sw)] + [(x, a_nodes[k]) for k, x in CONNECTOR_X_M.items()]
                          + [(nodes[x_nodes[i]][0], x_nodes[i]) for i in CROSS_BLOCKS] + [(xe, ne)])
    for k, ((_, a), (_, b)) in enumerate(zip(bypass_stops[:-1], bypass_stops[1:])):
        edge(f"bypass_{k}", a, b)
    for k in CONNECTOR_X_M:
        edge(f"conn_{k}", a_nodes[k], q_nodes[k])
    for i in CROSS_BLOCKS:
        edge(f"cross_{i}", x_nodes[i], yin[i])

    # East lane north, bending west into the yard road at the NE corner.
    last = len(BLOCK_X_M) - 1
    x_in_last = BLOCK_X_M[last] + BLOCK_LANE_OFFSET_M
    edge("east", ne, yin[last], [(xe, Y_BYPASS_M)] + arc(xe - r, Y_YARD_ROAD_M - r, r, 0, 90) + [(x_in_last, Y_YARD_ROAD_M)])

    # Yard road, westbound: in-node then out-node of each block, east to west.
    stops = []
    for i in reversed(range(len(BLOCK_X_M))):
        stops += [yin[i], yout[i]]
    for k, (a, b) in enumerate(zip(stops[:-1], stops[1:])):
        edge(f"yard_{k}", a, b)

    # West lane south from the yard road to the bypass split, NW bend as an arc.
    x_out0 = BLOCK_X_M[0] - BLOCK_LANE_OFFSET_M
    edge("west", yout[0], sw, [(x_out0, Y_YARD_ROAD_M)] + arc(xw + r, Y_YARD_ROAD_M - r, r, 90, 180) + [(xw, Y_BYPASS_M)])

    # Block transfer loops: north on the in-lane, U-turn, south on the out-lane.
    for i, bx in enumerate(BLOCK_X_M):
        off = BLOCK_LANE_OFFSET_M
        shape = [(bx + off, Y_YARD_ROAD_M)] + arc(bx, Y_LOOP_TOP_M, off, 0, 180) + [(bx - off, Y_YARD_ROAD_M)]
        edge(f"block_{i}", yin[i], yout[i], shape)

    nod = ["<?xml version=\"1.0\" encoding=\"UTF-8\"?>", "<!-- generated by make_sources.py -->", "<nodes>"]
    for nid, (x, y, radius) in nodes.items():
        extra = f' radius="{radius:g}"' if radius is not None else ""
        nod.append(f'    <node id="{nid}" x="{x:.2f}" y="{y:.2f}" type="priority"{extra}/>')
    nod.append("</nodes>")
    edg = ["<?xml version=\"1.0\" encoding=\"UTF-8\"?>", "<!-- generated by make_sources.py -->", "<edges>"]
    for eid, a, b, shape in edges:
        extra = f' shape="{fmt(shape)}"' if shape else ""
        edg.append(f'    <edge id="{eid}" from="{a}" to="{b}" numLanes="1" width="{LANE_WIDTH_M:g}" '
                   f'speed="{SPEED_MPS:g}" spreadType="center"{extra}/>')
    edg.append("</edges>")
    (HERE / "terminal_a.nod.xml").write_text("\n".join(nod) + "\n", encoding="utf-8")
    (HERE / "terminal_a.edg.xml").write_text("\n".join(edg) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
