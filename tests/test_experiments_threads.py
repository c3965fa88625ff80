"""Flush-to-zero reaches every thread of a run that trains a JMVAE after other work.

The mode is per thread: set when the first JMVAE stage runs, after a MultiPredNet stage has
started Numba's OpenMP pool (which torch shares), it reached the main thread only. Each case
runs in a fresh process, since the mode is process-wide state."""

import os
import subprocess
import sys
import textwrap

import pytest

pytest.importorskip("torch")

SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    from numba import njit, prange

    @njit(parallel=True)
    def halve(a, out):
        for i in prange(a.shape[0]):
            out[i] = a[i] * np.float32(0.5)

    a = np.full(20000, np.finfo(np.float32).tiny, np.float32)  # the smallest normal float32
    out = np.empty_like(a)
    if sys.argv[1] == "prepared":
        from multipred.experiments.runner import prepare_threads
        prepare_threads(["multipred", "jmvae-zero"])
    halve(a, out)  # starts the thread pool
    if sys.argv[1] == "late":
        from multipred.baselines.jmvae import flush_subnormals
        flush_subnormals()
    halve(a, out)
    print(int(np.count_nonzero(out)))  # halves that stayed subnormal instead of flushing to 0
""")


def _subnormal_count(case):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_DISABLE_JIT"}
    env["NUMBA_NUM_THREADS"] = "2"
    out = subprocess.run([sys.executable, "-c", SCRIPT, case], env=env, capture_output=True,
                         text=True, timeout=300, check=True)
    return int(out.stdout.split()[-1])


def test_prepare_threads_flushes_on_every_pool_thread():
    assert _subnormal_count("none") == 20000  # without FTZ the halves are subnormal
    assert _subnormal_count("prepared") == 0  # set before the pool: every thread flushes


def test_prepare_threads_only_for_jmvae_runs(monkeypatch):
    from multipred.baselines import jmvae
    from multipred.experiments import runner

    calls = []
    monkeypatch.setattr(jmvae, "flush_subnormals", lambda: calls.append(1))
    runner.prepare_threads(["multipred", "random", "templates"])
    assert calls == []
    runner.prepare_threads(["multipred", "jmvae-kl"])
    assert calls == [1]



DASK_SCRIPT = textwrap.dedent("""
    import threading
    import numpy as np
    from multipred.experiments import dask_engine
    from multipred.experiments.graph import Stage

    dask_engine.execute_stage = lambda stage, *a: stage.name  # the stage itself is not run
    tiny = np.full(8, np.finfo(np.float32).tiny, np.float32)

    def worker(name, model):
        before = int(np.count_nonzero(tiny * np.float32(0.5)))
        dask_engine._task(Stage(name, name, "root", params={"model": model}), "k", [], {})
        print(name, before, int(np.count_nonzero(tiny * np.float32(0.5))))

    for name, model in (("train-multipred", "multipred"), ("train-jmvae-zero", "jmvae-zero")):
        t = threading.Thread(target=worker, args=(name, model))  # a fresh thread, no FTZ
        t.start()
        t.join()
""")


def test_dask_tasks_flush_in_their_own_thread_before_jmvae_stages():
    """A Dask worker runs a task in its executor thread, which may be newer than the first
    JMVAE stage the worker ran: the task switches the mode on in that thread."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_DISABLE_JIT"}
    out = subprocess.run([sys.executable, "-c", DASK_SCRIPT], env=env, capture_output=True,
                         text=True, timeout=300, check=True)
    seen = {line.split()[0]: tuple(map(int, line.split()[1:]))
            for line in out.stdout.splitlines()}
    assert seen["train-multipred"] == (8, 8)  # no JMVAE: the mode is left alone
    assert seen["train-jmvae-zero"] == (8, 0)  # switched on in the task's own thread
