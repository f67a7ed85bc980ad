"""Output folders written all-or-nothing: build in a sibling temp folder, then swap in."""
from __future__ import annotations

import contextlib
import shutil
import tempfile
from pathlib import Path

PNG_METADATA = {"Software": None}  # matplotlib savefig metadata: no version stamp, same run, same bytes


@contextlib.contextmanager
def atomic_output_dir(out_dir: Path):
    """Yield a temp folder; on success it replaces `out_dir`, on any error it is removed."""
    out_dir = Path(out_dir).resolve()
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.tmp-", dir=out_dir.parent))
    tmp.chmod(0o755)  # mkdtemp makes it private; an output folder is not
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if out_dir.exists():
        old = out_dir.with_name(f".{out_dir.name}.old-{tmp.name[-8:]}")
        out_dir.rename(old)
    tmp.rename(out_dir)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def write_csv(frame, path: Path) -> None:
    """CSV with fixed float formatting so the same run gives the same bytes."""
    frame.to_csv(path, index=False, float_format="%.9g", lineterminator="\n")
