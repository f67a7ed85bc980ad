"""argparse value types shared by the subcommands: each refuses a bad value with one line
(`portsim net check: error: argument --wheelbase: must be a finite number in (0, 50] (got nan)`),
exit 2, before anything runs."""
from __future__ import annotations

import argparse
import math


def plain(text: str, kind=float):
    """`kind(text)` of a number written as a user writes it: ValueError for anything else, also
    for "1_0" and Arabic-Indic digits, which Python's int() and float() take."""
    if not text.isascii() or "_" in text:
        raise ValueError(text)
    return kind(text)


def number_arg(lo: float, hi: float, lo_open: bool = True, hi_open: bool = False, unit: str = ""):
    """A finite float in the interval lo..hi (open or closed at either end)."""
    interval = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}" + (f" {unit}" if unit else "")

    def parse(text: str) -> float:
        try:
            v = plain(text, float)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
        if not ok:
            raise argparse.ArgumentTypeError(f"must be a finite number in {interval} (got {text.strip()})")
        return v

    parse.__name__ = "number"  # argparse names the type in its own messages
    return parse


def int_arg(lo: int, hi: int):
    """An integer in lo..hi."""

    def parse(text: str) -> int:
        try:
            v = plain(text, int)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be in {lo}..{hi} (got {text.strip()})")
        return v

    parse.__name__ = "integer"
    return parse
