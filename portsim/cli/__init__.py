"""Layer 6, `cli`: the command line, `python -m portsim {paper,run,net} ...`.

May import: every layer. Owns argument parsing, exit codes and what is printed.

Each subcommand lives in its own module exposing `add_parser(subparsers)`; the parser's
`func(args) -> int` does the work. Bad input raises PortsimInputError: one line on stderr, exit 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from portsim.util.errors import PortsimInputError

SUBCOMMAND_MODULES = ("portsim.cli.paper", "portsim.cli.run", "portsim.cli.net", "portsim.cli.sweep")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="portsim", description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest="command", required=True)
    for name in SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:  # a subcommand not built yet
            if exc.name != name:
                raise
            continue
        module.add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except PortsimInputError as exc:
        print(f"portsim: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("portsim: interrupted", file=sys.stderr)
        return 130
