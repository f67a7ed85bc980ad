"""`portsim net build NAME` / `portsim net map NAME [--out PNG]`.

NAME is a folder under networks/ or a path to a network folder.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from portsim.util.errors import PortsimInputError

MAP_SUFFIXES = (".png", ".svg", ".pdf")  # what `net map --out` writes (matplotlib picks the format by it)


def build_source_dir(name: str) -> Path:
    """The folder `net build NAME` writes into: a path as given, else `networks/NAME` of the working
    directory. A NAME found only among the shipped networks is refused: building it would write
    into portsim's own installed (or checked-out) data."""
    from portsim.network import net as network

    if Path(name).is_dir():
        return Path(name).resolve()
    src_dir = network.resolve_network_dir(name)
    local = (Path.cwd() / "networks").resolve()
    if not src_dir.is_relative_to(local):
        raise PortsimInputError(f"network {name!r}: only the shipped copy {src_dir} exists, and `net build` writes into "
                                f"the network's folder; copy it first (cp -r {src_dir} networks/{name}) or give a path")
    return src_dir


def _build(args: argparse.Namespace) -> int:
    from portsim.network import net as network

    src_dir = build_source_dir(args.name)
    out_file = network.build_network(src_dir)
    points = network.load_handover_points(src_dir) if (src_dir / network.HANDOVER_FILE_NAME).is_file() else []
    net = network.load_net(out_file)
    print(f"{out_file}: {len(net.getEdges(withInternal=False))} edges, {len(points)} handover points")
    return 0


def map_out_file(out: str | None, src_dir: Path) -> Path:
    """`--out` of `net map`: a file name ending in .png, .svg or .pdf (default <folder>/<name>.png)."""
    if out is None:
        return src_dir / f"{src_dir.name}.png"
    p = Path(out)
    if p.is_dir():
        raise PortsimInputError(f"--out {out}: is a folder, expected a file name ending in {', '.join(MAP_SUFFIXES)}")
    if p.suffix.lower() not in MAP_SUFFIXES:
        raise PortsimInputError(f"--out {out}: expected a file name ending in {', '.join(MAP_SUFFIXES)}")
    return p


def _map(args: argparse.Namespace) -> int:
    from portsim.network import net as network, netmap
    from portsim.util.output import atomic_output_file, check_output_file

    src_dir = network.resolve_network_dir(args.name)
    out = map_out_file(args.out, src_dir)
    check_output_file(out)  # a file above it, a folder at it: refused before the drawing
    net_file = network.require_net_file(src_dir)
    has_points = (src_dir / network.HANDOVER_FILE_NAME).is_file()
    net = network.load_net(net_file)
    points = network.load_handover_points(src_dir, net) if has_points else []
    buffers = network.load_buffers(src_dir, net) if has_points else []
    with atomic_output_file(out) as tmp:
        netmap.plot_network(net_file, points, tmp, title=src_dir.name, buffers=buffers)
    print(out.resolve())
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("net", help="build or draw a terminal road network")
    net_sub = parser.add_subparsers(dest="net_command", required=True)

    build = net_sub.add_parser("build", help="run netconvert on a network folder's plain-XML sources")
    build.add_argument("name", metavar="NAME", help="folder under ./networks/, or a path (a shipped network: copy it first)")
    build.set_defaults(func=_build)

    draw = net_sub.add_parser("map", help="draw a built network and its handover points to a PNG")
    draw.add_argument("name", metavar="NAME", help="folder under networks/, or a path")
    draw.add_argument("--out", metavar="PNG", help="output file, .png, .svg or .pdf (default: <folder>/<name>.png)")
    draw.set_defaults(func=_map)

    from portsim.cli import net_check

    net_check.add_parser(net_sub)
    return parser
