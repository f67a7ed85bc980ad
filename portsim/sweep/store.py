"""Per-run storage under `<out>/runs/<key>/`, each run written all-or-nothing.

A sweep is resumable, so its output folder cannot be swapped in as a whole at the end
(`util.output.atomic_output_dir`). Instead each run's folder is built as `runs/.tmp-<key>-*`
and renamed to `runs/<key>` when complete: a folder named by a key is always a whole run, and
a crash leaves at most a `.tmp-` folder, removed on the next start. A run is "done" when its
`run.json` says status "ok"; failed runs are stored too (runs.csv reports them) and tried
again when the sweep is started again.

    runs/<key>/run.json    the run (point, overrides, seed, fleet), status, error, KPIs, wall time
    runs/<key>/kpis.json   the full KPI dict (per crane, per zone, per point, docking)
    runs/<key>/*.csv, fcd.xml   only when the sweep file asks for logs / FCD
"""
from __future__ import annotations

import json
import math
import shutil
import tempfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from portsim.util.output import mark_output_dir

RUN_FILE = "run.json"
KPIS_FILE = "kpis.json"


def _clean(obj: Any) -> Any:
    """JSON-ready and stable: NaN / inf -> null, floats to 9 significant digits."""
    if isinstance(obj, Mapping):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return float(f"{v:.9g}") if math.isfinite(v) else None
    return obj


def to_json(obj: Any) -> str:
    return json.dumps(_clean(obj), indent=2, sort_keys=True) + "\n"


class RunStore:
    def __init__(self, out_dir: Path):
        self.runs_dir = Path(out_dir) / "runs"

    def path(self, key: str) -> Path:
        return self.runs_dir / key

    def clean_partial(self) -> None:
        """Remove half-written runs of an interrupted sweep."""
        if self.runs_dir.is_dir():
            for p in self.runs_dir.glob(".tmp-*"):
                shutil.rmtree(p, ignore_errors=True)

    def read(self, key: str) -> dict | None:
        f = self.path(key) / RUN_FILE
        if not f.is_file():
            return None
        try:
            return json.loads(f.read_text())
        except (OSError, json.JSONDecodeError):
            return None

    def done(self, key: str) -> bool:
        rec = self.read(key)
        return rec is not None and rec.get("status") == "ok"

    def write(self, key: str, record: Mapping[str, Any], kpis: Mapping | None = None,
              files: Mapping[str, bytes] | None = None) -> Path:
        """Store one run atomically (replacing an earlier, failed attempt)."""
        mark_output_dir(self.runs_dir.parent)  # the sweep's folder is portsim's from its first stored run
        self.runs_dir.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{key}-", dir=self.runs_dir))
        try:
            tmp.chmod(0o755)
            (tmp / RUN_FILE).write_text(to_json(record))
            if kpis is not None:
                (tmp / KPIS_FILE).write_text(to_json(kpis))
            for name, data in (files or {}).items():
                (tmp / name).write_bytes(data)
            final = self.path(key)
            if final.exists():
                old = self.runs_dir / f".tmp-old-{tmp.name[-8:]}"
                final.rename(old)
                shutil.rmtree(old, ignore_errors=True)
            tmp.rename(final)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return final
