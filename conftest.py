"""Repository-root conftest: makes the checkout importable and keeps test output quiet."""

import os
import threading

os.environ.setdefault("MULTIPRED_NO_PROGRESS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

# with MULTIPRED_REQUIRE_EXTRAS=1 (tox's main environment) a skip for a missing optional package
# fails instead (tests/strict_extras.py)
pytest_plugins = ["tests.strict_extras"]


def _process_local_tqdm_lock():
    """Give tqdm a lock of this process's own.

    tqdm guards every bar, a disabled one too, with a multiprocessing lock that forked children
    share with their parent. A child killed while holding it (mutmut kills a mutant's child that
    times out) leaves it held, and every later child then blocks in its first bar.
    """
    try:
        from tqdm import tqdm
    except ImportError:  # the NumPy-only runtime environment
        return
    tqdm.set_lock(threading.RLock())


_process_local_tqdm_lock()
os.register_at_fork(after_in_child=_process_local_tqdm_lock)
