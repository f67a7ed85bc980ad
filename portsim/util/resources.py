"""Where portsim finds its data folders (`networks/`, `scenarios/`, `sweeps/`).

Search order for a name (documented in the README):
1. an explicit path (a file or folder that exists) is taken as it is;
2. `<working directory>/<kind>/<name>` (a planner's own terminal, next to where they run);
3. the folders that ship with portsim: the checkout's top-level `<kind>/` for a source install,
   or the copy inside the installed wheel (`portsim/_data/<kind>/`, importlib.resources).
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path

DATA_KINDS = ("networks", "scenarios", "sweeps")
_CHECKOUT = Path(__file__).resolve().parents[2]  # <checkout>/portsim/util/resources.py


def shipped_dir(kind: str) -> Path:
    """The shipped `<kind>/` folder: the source checkout's, else the installed package's."""
    if kind not in DATA_KINDS:
        raise ValueError(f"unknown data kind {kind!r}")
    checkout = _CHECKOUT / kind
    if (_CHECKOUT / "pyproject.toml").is_file() and checkout.is_dir():
        return checkout
    return Path(str(resources.files("portsim") / "_data" / kind))


def search_dirs(kind: str) -> list[Path]:
    """Folders searched for a name of this kind, in order (working directory first)."""
    dirs = [Path.cwd() / kind, shipped_dir(kind)]
    out: list[Path] = []
    for d in dirs:
        if d.resolve() not in [o.resolve() for o in out]:
            out.append(d)
    return out


def find(kind: str, name: str, suffix: str = "") -> Path | None:
    """`<dir>/<name><suffix>` in the first search folder that has it, else None."""
    for d in search_dirs(kind):
        candidate = d / f"{name}{suffix}"
        if candidate.exists():
            return candidate
    return None
