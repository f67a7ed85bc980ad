"""`portsim net check NAME`: validate a network folder for portsim's fleets and print a report.

Exit 0 when every check passes; exit 2 with one line on stderr naming the first unreachable
handover point, too-narrow lane, too-tight corner (edge or junction) or short buffer.
"""
from __future__ import annotations

import argparse

from portsim.cli.options import int_arg, number_arg
from portsim.util.errors import PortsimInputError

DEFAULT_SMALL_PER_CRANE = 10  # issue 12 defaults: 10 small AGVs per quay crane ...
DEFAULT_SINGLE_PER_CRANE = 5  # ... against 5 single 15 m AGVs
BUFFER_GAP_M = 2.0  # [m] between vehicles in a row of bays
FLEET_MAX = 10_000  # AGVs per fleet at most
LENGTH_MAX_M = 100.0  # [m] a vehicle length or wheelbase beyond this is a typo


def _check(args: argparse.Namespace) -> int:
    from portsim.network import net as network
    from portsim.network.check import FleetRoom, check_network, small_agv_min_radius_m

    if args.wheelbase >= args.small_length:
        raise PortsimInputError(f"--wheelbase {args.wheelbase:g}: must be shorter than --small-length ({args.small_length:g} m)")
    net_dir = network.resolve_network_dir(args.name)
    points = network.load_handover_points(net_dir)  # (loads the net too: its errors first)
    n_cranes = len({p.station_id for p in points if p.kind == "crane"})
    n_small = args.small_agvs if args.small_agvs is not None else DEFAULT_SMALL_PER_CRANE * n_cranes
    n_single = args.single_agvs if args.single_agvs is not None else DEFAULT_SINGLE_PER_CRANE * n_cranes
    fleets = [FleetRoom("small", n_small, args.small_length, args.small_length + BUFFER_GAP_M),
              FleetRoom("single", n_single, args.single_length, args.single_length + BUFFER_GAP_M)]
    net = network.load_net(network.require_net_file(net_dir))
    report = check_network(net_dir, fleets, small_min_radius_m=small_agv_min_radius_m(args.wheelbase, args.steer_max_deg),
                           net=net, points=points)
    if not report.n_buffer_stretches:  # where a run parks the fleets instead
        from portsim.terminal.spots import DepotFull, depot_slots

        by_id = {p.point_id: p for p in points}
        report.room_where, report.room = "depot", []
        for f in fleets:
            try:  # asked for more than any network holds: DepotFull says how many there are
                depot_slots(net, by_id, 2**62, f.vehicle_length_m)
            except DepotFull as exc:
                report.room.append((f, exc.slots))
    print("\n".join(report.lines()))
    err = report.first_error()
    if err is not None:
        raise PortsimInputError(err)
    return 0


def add_parser(net_sub) -> argparse.ArgumentParser:
    p = net_sub.add_parser("check", help="validate a network folder for the fleets (reachability, widths, corners, buffer)",
                           description=__doc__.splitlines()[0])
    p.add_argument("name", metavar="NAME", help="folder under networks/, or a path")
    p.add_argument("--small-agvs", type=int_arg(2, FLEET_MAX),
                   help=f"small-AGV fleet size, 2..{FLEET_MAX} (40 ft jobs need a pair) [default: 10 per crane]")
    p.add_argument("--single-agvs", type=int_arg(1, FLEET_MAX),
                   help=f"single 15 m AGV fleet size, 1..{FLEET_MAX} [default: 5 per crane]")
    p.add_argument("--small-length", type=number_arg(0, LENGTH_MAX_M, unit="m"), default=6.2,
                   help="small AGV length [m] [default: 6.2]")
    p.add_argument("--single-length", type=number_arg(0, LENGTH_MAX_M, unit="m"), default=15.0,
                   help="single AGV length [m] [default: 15]")
    p.add_argument("--wheelbase", type=number_arg(0, LENGTH_MAX_M, unit="m"), default=5.0,
                   help="small AGV wheelbase [m], shorter than its length [default: 5]")
    p.add_argument("--steer-max-deg", type=number_arg(0, 90, hi_open=True, unit="deg"), default=35.0,
                   help="small AGV steering limit [deg], in (0, 90) [default: 35]")
    p.set_defaults(func=_check)
    return p
