"""The commit a run's report names is the one the process started with."""

import types

from multipred.experiments import report


def _fake_git(heads):
    """A stand-in for ``subprocess.run`` whose ``rev-parse HEAD`` moves on at every call."""
    heads = iter(heads)

    def run(args, **kwargs):
        if "rev-parse" in args:
            return types.SimpleNamespace(returncode=0, stdout=next(heads) + "\n")
        return types.SimpleNamespace(returncode=0, stdout="")  # status: clean
    return run


def test_the_commit_is_read_once_per_process(monkeypatch):
    report.git_commit.cache_clear()
    monkeypatch.setattr(report.subprocess, "run", _fake_git(["aaa111", "bbb222"]))
    try:
        assert report.git_commit() == "aaa111"
        # the checkout moved on (a later commit) while the run computed: still the first
        assert report.git_commit() == "aaa111"
    finally:
        report.git_commit.cache_clear()


def test_reproduce_reads_the_commit_when_it_starts(monkeypatch, tmp_path):
    from multipred.experiments import runner

    calls = []
    fake = _fake_git(["ccc333", "ddd444"])

    def run(args, **kwargs):
        calls.append(list(args))
        return fake(args, **kwargs)

    class Stop(Exception):
        pass

    def no_stages(*args, **kwargs):  # stop before any stage computes
        raise Stop

    report.git_commit.cache_clear()
    monkeypatch.setattr(report.subprocess, "run", run)
    monkeypatch.setattr(runner, "run_serial", no_stages)
    try:
        try:
            runner.reproduce("sim", "quick", tmp_path / "run", quiet=True)
        except Stop:
            pass
        assert any("rev-parse" in c for c in calls), "reproduce did not read the commit"
        assert report.git_commit() == "ccc333"
    finally:
        report.git_commit.cache_clear()
