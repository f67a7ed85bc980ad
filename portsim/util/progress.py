"""Progress bars: shown on a terminal, silent when piped or with --quiet."""
from __future__ import annotations

import sys

from tqdm import tqdm


def progress(total: float, desc: str, quiet: bool = False, unit: str = "it"):
    disable = quiet or not sys.stderr.isatty()
    return tqdm(total=total, desc=desc, unit=unit, disable=disable, leave=False, file=sys.stderr, dynamic_ncols=True)
