"""Progress bars (tqdm) that can be switched off, shared by every long-running loop."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable


def progress(iterable: Iterable | None = None, *, enable: bool = True, desc: str | None = None,
             total: int | None = None, unit: str = "it", leave: bool = False):
    """Wrap ``iterable`` in a tqdm bar when ``enable`` is true, else return a silent stand-in.

    The bar writes to stderr and is disabled automatically when the environment variable
    ``MULTIPRED_NO_PROGRESS`` is set (tests and CI logs stay readable).
    """
    from tqdm.auto import tqdm

    disable = (not enable) or bool(os.environ.get("MULTIPRED_NO_PROGRESS"))
    return tqdm(iterable, desc=desc, total=total, unit=unit, leave=leave, disable=disable,
                file=sys.stderr, dynamic_ncols=True)
