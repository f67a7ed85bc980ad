"""Output folders written all-or-nothing: build in a sibling temp folder, then swap in.

An output folder carries a marker file (`MARKER_NAME`); an existing folder is replaced only when
it has one (portsim wrote it) or is empty. A file, a symbolic link or a folder of someone
else's is refused before any work starts, with one line naming the option.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path

from portsim.util.errors import PortsimInputError

PNG_METADATA = {"Software": None}  # matplotlib savefig metadata: no version stamp, same run, same bytes
MARKER_NAME = ".portsim-output"
MARKER_TEXT = ("This folder was written by portsim. A later run with the same --out replaces it as a whole;\n"
               "without this file portsim refuses to touch the folder.\n")


def refuse_file(out: Path | str, option: str = "--out") -> Path:
    """For folders that are added to rather than replaced (a sweep's store): refuse a file at
    `out` or above it. Returns the absolute path."""
    raw = Path(out)
    p = Path(os.path.abspath(raw))
    for parent in reversed(p.parents):
        if parent.exists() and not parent.is_dir():
            raise PortsimInputError(f"{option} {raw}: {parent} is a file, not a folder")
    if p.exists() and not p.is_dir():
        raise PortsimInputError(f"{option} {raw}: is an existing file, not an output folder (refusing to replace it)")
    return p


def check_store_dir(out: Path | str, option: str = "--out", legacy_file: str | None = None) -> Path:
    """For folders that are added to rather than replaced (a sweep's store): refuse a file at `out`
    or above it, and an existing non-empty folder without the marker (someone else's). A folder
    holding `legacy_file` (written by portsim before folders were marked) counts as portsim's.
    Returns the absolute path. Writes nothing; `mark_output_dir` marks it once work is stored."""
    raw = Path(out)
    p = refuse_file(raw, option)
    if p.is_dir():
        try:
            entries = [e.name for e in os.scandir(p)]
        except OSError as exc:
            raise PortsimInputError(f"{option} {raw}: cannot read the existing folder ({exc.strerror})") from None
        if entries and MARKER_NAME not in entries and (legacy_file is None or legacy_file not in entries):
            raise PortsimInputError(f"{option} {raw}: folder exists and was not written by portsim (no {MARKER_NAME}); "
                                    "remove it or choose another")
    return p


def mark_output_dir(out_dir: Path) -> None:
    """Create `out_dir` (and parents) if needed and put the marker in it."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    marker = out_dir / MARKER_NAME
    if not marker.is_file():
        marker.write_text(MARKER_TEXT)


def check_output_dir(out_dir: Path | str, option: str = "--out") -> Path:
    """Raise PortsimInputError (one line naming `option`) unless `out_dir` can be written as a
    new folder or replaces one portsim wrote. Returns the absolute path. Writes nothing."""
    if isinstance(out_dir, str) and not out_dir.strip():
        raise PortsimInputError(f"{option} {out_dir!r}: empty; give a folder name")
    try:
        return _check_output_dir(Path(out_dir), option)
    except OSError as exc:  # a name longer than the file system takes, ...
        raise PortsimInputError(f"{option} {out_dir}: {exc.strerror or exc}") from None


def refuse_inputs_inside(out_dir: Path | str, inputs: dict[str, Path | str], option: str = "--out") -> None:
    """The output folder is replaced as a whole: refuse one that holds (or is) an input of the
    run, which would be deleted with it. `inputs`: what -> path (the scenario file, ...)."""
    out = Path(os.path.realpath(out_dir))
    for what, path in inputs.items():
        real = Path(os.path.realpath(path))  # (inputs are read by now: their names are valid)
        if real == out or out in real.parents:
            raise PortsimInputError(f"{option} {out_dir}: holds the {what} {path}, which replacing the folder would "
                                    "delete; choose another output folder")


def _check_output_dir(raw: Path, option: str) -> Path:
    p = Path(os.path.abspath(raw))
    for parent in reversed(p.parents):
        if parent.exists() and not parent.is_dir():
            raise PortsimInputError(f"{option} {raw}: {parent} is a file, not a folder")
    if p.is_symlink():
        raise PortsimInputError(f"{option} {raw}: is a symbolic link (give the folder itself)")
    if os.path.ismount(p):  # the folder is swapped in by a rename, which a mount point refuses
        raise PortsimInputError(f"{option} {raw}: is a mount point; give a folder inside it (e.g. {raw / 'run'})")
    if p.exists():
        if not p.is_dir():
            raise PortsimInputError(f"{option} {raw}: is an existing file, not an output folder (refusing to replace it)")
        try:
            entries = [e.name for e in os.scandir(p)]
        except OSError as exc:
            raise PortsimInputError(f"{option} {raw}: cannot read the existing folder ({exc.strerror})") from None
        if entries and MARKER_NAME not in entries:
            raise PortsimInputError(f"{option} {raw}: folder exists and was not written by portsim (no {MARKER_NAME}); "
                                    "remove it or choose another")
    return p


@contextlib.contextmanager
def atomic_output_dir(out_dir: Path, option: str = "--out"):
    """Yield a temp folder; on success it replaces `out_dir`, on any error (also KeyboardInterrupt
    and the CLI's SIGTERM) it is removed. `out_dir` is checked first (`check_output_dir`)."""
    out_dir = check_output_dir(out_dir, option)
    created = [d for d in reversed(out_dir.parents) if not d.exists()]  # made for it: removed again on failure
    try:
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.tmp-", dir=out_dir.parent))
    except OSError as exc:
        _remove_empty(created)
        raise PortsimInputError(f"{option} {out_dir}: cannot create the output folder ({exc.strerror or exc})") from None
    try:
        tmp.chmod(0o755)  # mkdtemp makes it private; an output folder is not
        (tmp / MARKER_NAME).write_text(MARKER_TEXT)
        yield tmp
        check_output_dir(out_dir, option)  # nothing of someone else's appeared there meanwhile
        old = None
        try:
            if out_dir.exists():
                old = out_dir.with_name(f".{out_dir.name}.old-{tmp.name[-8:]}")
                out_dir.rename(old)
            tmp.rename(out_dir)
        except OSError as exc:
            if old is not None and not out_dir.exists():
                old.rename(out_dir)  # the earlier folder back in place
            raise PortsimInputError(f"{option} {out_dir}: cannot put the output folder in place "
                                    f"({exc.strerror or exc}); nothing written") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_empty(created)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _remove_empty(folders: list[Path]) -> None:
    """Remove these folders (parents first in the list), deepest first, while they are empty."""
    for d in reversed(folders):
        try:
            d.rmdir()
        except OSError:  # something else was put there meanwhile: keep it
            return


def check_output_file(path: Path | str, option: str = "--out") -> Path:
    """Raise PortsimInputError (one line naming `option`) when `path` cannot be written as a file:
    a file above it, a folder at it. Returns the absolute path. Writes nothing."""
    raw = Path(path)
    p = Path(os.path.abspath(raw))
    for parent in reversed(p.parents):
        if parent.exists() and not parent.is_dir():
            raise PortsimInputError(f"{option} {raw}: {parent} is a file, not a folder")
    if p.is_dir():
        raise PortsimInputError(f"{option} {raw}: is a folder, expected a file name")
    return p


@contextlib.contextmanager
def atomic_output_file(path: Path | str, option: str = "--out"):
    """Yield a temp file name next to `path`; on success it replaces `path`, on any error it is
    removed. A folder at `path` is refused (`check_output_file`)."""
    raw = Path(path)
    p = check_output_file(raw, option)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{p.stem}.tmp-", suffix=p.suffix, dir=p.parent)
        os.close(fd)
    except OSError as exc:
        raise PortsimInputError(f"{option} {raw}: cannot create the file ({exc.strerror or exc})") from None
    tmp = Path(name)
    try:
        yield tmp
        tmp.chmod(0o644)
        try:
            os.replace(tmp, p)
        except OSError as exc:
            raise PortsimInputError(f"{option} {raw}: cannot put the file in place ({exc.strerror or exc}); "
                                    "nothing written") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_csv(frame, path: Path) -> None:
    """CSV with fixed float formatting so the same run gives the same bytes."""
    frame.to_csv(path, index=False, float_format="%.9g", lineterminator="\n")
