"""The version of multipred and the commit of the code that is running.

``__version__`` is the release; :func:`code_commit` names the exact code. An installed copy
(``pip install .``, a wheel, an sdist) carries the commit it was built from in
``multipred/_build_info.json``, written at build time by the build hook in ``setup.py``; a git
checkout used in place (an editable install, or ``PYTHONPATH``) is asked directly.
"""

from __future__ import annotations

import functools
import json
import subprocess
from pathlib import Path

__version__ = "0.1.0"

#: file next to this module that the build hook writes: {"version": ..., "commit": ...}
BUILD_INFO = "_build_info.json"


def _git_commit(root: Path) -> str | None:
    """HEAD of the git work tree at ``root`` (``-dirty`` if tracked files changed), or None."""
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], check=False,
                             capture_output=True, text=True, timeout=10)
        if out.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], check=False, capture_output=True,
                               text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() + ("-dirty" if dirty else "")


def _is_checkout(root: Path) -> bool:
    """Whether ``root`` is multipred's own source tree (not some repository the package sits in)."""
    cfg = root / "setup.cfg"
    try:
        return cfg.is_file() and "name = multipred" in cfg.read_text()
    except OSError:
        return False


@functools.cache
def code_commit() -> str | None:
    """The commit of the multipred code in use, or None when it cannot be known.

    Read once per process and remembered: the code a process runs is what it imported when it
    started, so a checkout that moves on while a long run computes must not change what the
    run's report names (``reproduce`` reads it when it starts). Order: the commit recorded at
    build time (an installed copy), else the git checkout the package is imported from.
    """
    here = Path(__file__).resolve().parent
    info = here / BUILD_INFO
    if info.is_file():
        try:
            commit = json.loads(info.read_text()).get("commit")
        except (OSError, ValueError):
            commit = None
        if commit:
            return str(commit)
    root = here.parent
    return _git_commit(root) if _is_checkout(root) else None


def version_string() -> str:
    """``"multipred 0.1.0 (commit abc123...)"``, as ``multipred --version`` prints it."""
    commit = code_commit()
    return f"multipred {__version__} (commit {commit or 'unknown'})"
