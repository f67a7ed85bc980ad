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

from portsim.util.errors import PortsimInputError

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


def resolve_toml(kind: str, name_or_path: str, what: str) -> Path:
    """A `<kind>/NAME.toml` by name (search order above), or a path to a .toml file as it is;
    `what` names the file in the one-line error ("scenario", "sweep")."""
    p = Path(name_or_path)
    if p.suffix == ".toml":
        if not p.is_file():
            raise PortsimInputError(f"{p}: {what} file not found")
        return p
    candidate = find(kind, str(name_or_path), ".toml")
    if candidate is None or not candidate.is_file():
        dirs = search_dirs(kind)
        known = sorted({q.stem for d in dirs if d.is_dir() for q in d.glob("*.toml")})
        raise PortsimInputError(f"unknown {what} {name_or_path!r} (no {name_or_path}.toml in "
                                f"{', '.join(str(d) for d in dirs)}; known: {', '.join(known)})")
    return candidate
