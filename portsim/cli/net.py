"""`portsim net build NAME` / `portsim net map NAME [--out PNG]`.

NAME is a folder under networks/ or a path to a network folder.
"""
from __future__ import annotations

import argparse
from pathlib import Path


def _build(args: argparse.Namespace) -> int:
    from portsim.network import net as network

    src_dir = network.resolve_network_dir(args.name)
    out_file = network.build_network(src_dir)
    points = network.load_handover_points(src_dir) if (src_dir / network.HANDOVER_FILE_NAME).is_file() else []
    net = network.load_net(out_file)
    print(f"{out_file}: {len(net.getEdges(withInternal=False))} edges, {len(points)} handover points")
    return 0


def _map(args: argparse.Namespace) -> int:
    from portsim.network import net as network, netmap

    src_dir = network.resolve_network_dir(args.name)
    net_file = network.net_file_of(src_dir)
    has_points = (src_dir / network.HANDOVER_FILE_NAME).is_file()
    points = network.load_handover_points(src_dir) if has_points else []
    buffers = network.load_buffers(src_dir) if has_points else []
    out_png = Path(args.out) if args.out else src_dir / f"{src_dir.name}.png"
    netmap.plot_network(net_file, points, out_png.resolve(), title=src_dir.name, buffers=buffers)
    print(out_png)
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("net", help="build or draw a terminal road network")
    net_sub = parser.add_subparsers(dest="net_command", required=True)

    build = net_sub.add_parser("build", help="run netconvert on a network folder's plain-XML sources")
    build.add_argument("name", metavar="NAME", help="folder under networks/, or a path")
    build.set_defaults(func=_build)

    draw = net_sub.add_parser("map", help="draw a built network and its handover points to a PNG")
    draw.add_argument("name", metavar="NAME", help="folder under networks/, or a path")
    draw.add_argument("--out", metavar="PNG", help="output file (default: <folder>/<name>.png)")
    draw.set_defaults(func=_map)

    from portsim.cli import net_check

    net_check.add_parser(net_sub)
    return parser
