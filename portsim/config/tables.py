"""Reading scenario TOML tables strictly: every key checked once, one line naming file and key.

`Table` reads one TOML table; `done()` rejects any key not read. Angles may be written in
radians or as "pi/4", "-pi/20", "0.5*pi".
"""
from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path


from portsim.util.errors import PortsimInputError

POSE_MAX_M = 1.0e6  # [m] |x|, |y| of a pose at most (1000 km: beyond it a typo, and float steps get coarse)
_ANGLE_RE = re.compile(r"^\s*(?P<sign>-)?\s*(?:(?P<coef>\d+(?:\.\d*)?)\s*\*\s*)?pi\s*(?:/\s*(?P<den>\d+(?:\.\d*)?))?\s*$")


def read_toml(path: Path, what: str = "scenario file") -> dict:
    """The parsed TOML document at `path`; a missing, unreadable, non-UTF-8 or invalid file ->
    PortsimInputError naming it (one line)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise PortsimInputError(f"{path}: {what} not found") from None
    except IsADirectoryError:
        raise PortsimInputError(f"{path}: is a folder, expected a {what}") from None
    except OSError as exc:
        raise PortsimInputError(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise PortsimInputError(f"{path}: not UTF-8 text (byte {data[exc.start]:#04x} on line {line})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise PortsimInputError(f"{path}: not valid TOML: {exc}") from None


class Table:
    """Reads one TOML table, checking each key once; `done()` rejects the rest."""

    def __init__(self, path: Path, data: dict, name: str):
        if not isinstance(data, dict):
            raise PortsimInputError(f"{path}: {name}: expected a table")
        self.path, self.data, self.name, self.seen = path, data, name, set()

    def key(self, k: str) -> str:
        return f"[{self.name}] {k}" if self.name else k

    def err(self, k: str, msg: str) -> PortsimInputError:
        return PortsimInputError(f"{self.path}: {self.key(k)}: {msg}")

    def get(self, k, kind, default=..., check=None, what=""):
        self.seen.add(k)
        if k not in self.data:
            if default is ...:
                raise self.err(k, "missing")
            return default
        v = self.data[k]
        if kind is float:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise self.err(k, f"expected a number, got {type(v).__name__} {v!r}")
            v = float(v)
            if not math.isfinite(v):
                raise self.err(k, f"must be finite (got {v})")
        elif kind == "angle":
            v = self._angle(k, v)
        elif not isinstance(v, kind) or (kind is int and isinstance(v, bool)):
            raise self.err(k, f"expected {getattr(kind, '__name__', kind)}, got {type(v).__name__} {v!r}")
        if check is not None and not check(v):
            raise self.err(k, f"must be {what} (got {v!r})")
        return v

    def _angle(self, k, v):
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            if not math.isfinite(v):
                raise self.err(k, f"angle must be finite (got {v})")
            return float(v)
        if isinstance(v, str):
            m = _ANGLE_RE.match(v)
            if m and float(m["den"] or 1.0) > 0:
                a = float(m["coef"] or 1.0) * math.pi / float(m["den"] or 1.0)
                if math.isfinite(a):
                    return -a if m["sign"] else a
        raise self.err(k, f"expected an angle in rad or like 'pi/4', got {v!r}")

    def pose(self, k):
        self.seen.add(k)
        v = self.data.get(k)
        if not isinstance(v, list) or len(v) != 3:
            raise self.err(k, "expected [x_m, y_m, theta] (theta in rad or like 'pi/4')")
        out = []
        for i, c in enumerate(v):
            if i < 2 and (isinstance(c, bool) or not isinstance(c, (int, float)) or not abs(c) <= POSE_MAX_M):
                raise self.err(k, f"element {i} must be a finite number of metres within +-{POSE_MAX_M:g}, got {c!r}")
            out.append(float(c) if i < 2 else self._angle(k, c))
        return tuple(out)

    def sub(self, k, default=None):
        self.seen.add(k)
        if k not in self.data:
            if default is None:
                raise self.err(k, "missing table")
            return Table(self.path, default, f"{self.name}.{k}" if self.name else k)
        return Table(self.path, self.data[k], f"{self.name}.{k}" if self.name else k)

    def done(self):
        extra = sorted(set(self.data) - self.seen)
        if extra:
            raise self.err(extra[0], "unknown key")


POSITIVE = (lambda v: v > 0, "> 0")
NON_NEG = (lambda v: v >= 0, ">= 0")


def positive_upto(hi: float):
    """A check for (0, hi]."""
    return (lambda v: 0 < v <= hi, f"in (0, {hi:g}]")


def non_neg_upto(hi: float):
    """A check for [0, hi]."""
    return (lambda v: 0 <= v <= hi, f"in [0, {hi:g}]")
