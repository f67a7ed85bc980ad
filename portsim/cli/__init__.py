"""Layer 7, `cli`: the command line, `python -m portsim {paper,run,replay,sweep,net,docking-study} ...`.

May import: every layer. Owns argument parsing, exit codes and what is printed.

Each subcommand lives in its own module exposing `add_parser(subparsers)`; the parser's
`func(args) -> int` does the work. Exit codes: 0 done; 2 bad input (a scenario, a job list, an
option), reported as one line naming the file or option and the key; 130 interrupted (Ctrl-C);
143 terminated (SIGTERM). On 2, 130 and 143 nothing is written: output folders are built in a
temp folder that is removed, and SUMO is closed (an interrupted sweep keeps its finished runs and
says so).
"""
from __future__ import annotations

import argparse
import importlib
import signal
import sys

import portsim
from portsim.util import signals
from portsim.util.errors import PortsimInputError

SUBCOMMAND_MODULES = ("portsim.cli.paper", "portsim.cli.run", "portsim.cli.replay", "portsim.cli.net", "portsim.cli.sweep",
                      "portsim.cli.docking_study")
EXIT_INPUT = 2
EXIT_INTERRUPTED = 128 + signal.SIGINT  # 130, as a shell reports Ctrl-C
EXIT_TERMINATED = 128 + signal.SIGTERM  # 143

DESCRIPTION = """\
portsim co-simulates automated container terminals in Eclipse SUMO: small AGVs paired
leader / follower by a formation controller, against single 15 m AGVs on the same jobs."""
EPILOG = """\
exit codes: 0 done, 2 bad input (one line naming the file or option), 130 interrupted,
143 terminated; on 2, 130 and 143 no output is written.
Run `portsim COMMAND --help` for the options of a command."""


class _Parser(argparse.ArgumentParser):
    """argparse with errors as one line (`portsim run: error: argument --seed: ...`), exit 2."""

    def error(self, message: str):
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def _get_values(self, action, arg_strings):
        # `--duration=--`: Python 3.11's argparse drops the "--" as if it ended the options and
        # hands the command an empty list, past the option's type check (a TypeError later).
        # An option's one value of "--" is a value like any other, checked by its type.
        if action.option_strings and action.nargs is None and arg_strings == ["--"]:
            value = self._get_value(action, "--")
            self._check_value(action, value)
            return value
        return super()._get_values(action, arg_strings)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="portsim", description=DESCRIPTION, epilog=EPILOG,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"portsim {portsim.__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", title="commands")
    for name in SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:  # a subcommand not built yet
            if exc.name != name:
                raise
            continue
        module.add_parser(subparsers)
    return parser


# control characters as escapes: the error stays one printable line
_ESCAPED = {c: f"\\x{c:02x}" for c in range(32)} | {ord("\n"): "\\n", ord("\r"): "\\r", ord("\t"): "\\t", 127: "\\x7f"}


def main(argv: list[str] | None = None) -> int:
    with signals.installed():
        try:
            try:
                args = build_parser().parse_args(argv)
            except SystemExit as exc:  # --help, --version, a bad option: argparse has printed why
                return exc.code if isinstance(exc.code, int) else EXIT_INPUT
            with signals.unwrapped():
                return int(args.func(args) or 0)
        except PortsimInputError as exc:
            one_line = str(exc).translate(_ESCAPED)  # a key or a name may hold a newline, a NUL, ...
            print(f"portsim: error: {one_line}", file=sys.stderr)
            return exc.exit_code
        except KeyboardInterrupt as exc:  # a command that keeps something says what in `exc.kept`
            print(f"portsim: interrupted; {getattr(exc, 'kept', 'nothing written')}", file=sys.stderr)
            return EXIT_INTERRUPTED
        except signals.Terminated as exc:
            print(f"portsim: terminated (SIGTERM); {getattr(exc, 'kept', 'nothing written')}", file=sys.stderr)
            return EXIT_TERMINATED
