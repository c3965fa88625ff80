"""The commit a run's report names: the one the process started with, also when installed."""

import json
import subprocess
import sys
import types
import zipfile
from pathlib import Path

import pytest

from multipred import _version

ROOT = Path(__file__).resolve().parents[1]


def _fake_git(heads):
    """A stand-in for ``subprocess.run`` whose ``rev-parse HEAD`` moves on at every call."""
    heads = iter(heads)

    def run(args, **kwargs):
        if "rev-parse" in args:
            return types.SimpleNamespace(returncode=0, stdout=next(heads) + "\n")
        return types.SimpleNamespace(returncode=0, stdout="")  # status: clean
    return run


@pytest.fixture
def fresh_commit():
    _version.code_commit.cache_clear()
    yield
    _version.code_commit.cache_clear()


def test_the_commit_is_read_once_per_process(monkeypatch, fresh_commit):
    monkeypatch.setattr(_version.subprocess, "run", _fake_git(["aaa111", "bbb222"]))
    monkeypatch.setattr(_version, "BUILD_INFO", "no-such-file.json")
    assert _version.code_commit() == "aaa111"
    # the checkout moved on (a later commit) while the run computed: still the first
    assert _version.code_commit() == "aaa111"


def test_reproduce_reads_the_commit_when_it_starts(monkeypatch, tmp_path, fresh_commit):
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

    monkeypatch.setattr(_version.subprocess, "run", run)
    monkeypatch.setattr(_version, "BUILD_INFO", "no-such-file.json")
    monkeypatch.setattr(runner, "run_serial", no_stages)
    with pytest.raises(Stop):
        runner.reproduce("sim", "quick", tmp_path / "run", quiet=True)
    assert any("rev-parse" in c for c in calls), "reproduce did not read the commit"
    assert _version.code_commit() == "ccc333"


def test_an_installed_copy_names_the_commit_it_was_built_from(monkeypatch, tmp_path,
                                                              fresh_commit):
    """The build record wins over git, and git is only asked inside multipred's own checkout."""
    pkg = tmp_path / "site" / "multipred"
    pkg.mkdir(parents=True)
    fake_module = pkg / "_version.py"
    fake_module.write_text("")
    monkeypatch.setattr(_version, "__file__", str(fake_module))
    asked = []
    monkeypatch.setattr(_version.subprocess, "run",
                        lambda args, **kw: asked.append(args) or _fake_git(["eee555"])(args))
    # no record, and the folder above is not multipred's checkout: unknown, git never asked
    assert _version.code_commit() is None and asked == []
    _version.code_commit.cache_clear()
    (pkg / _version.BUILD_INFO).write_text(json.dumps({"version": "0.1.0", "commit": "fff666"}))
    assert _version.code_commit() == "fff666" and asked == []


def test_version_option_names_version_and_commit(capsys):
    from multipred.cli import main

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    out = capsys.readouterr().out.strip()
    assert out == _version.version_string()
    assert out.startswith(f"multipred {_version.__version__} (commit ")


def _git(*args, cwd):
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True,
                          text=True).stdout.strip()


def test_a_wheel_built_from_a_clone_records_its_commit(tmp_path):
    """``pip install .`` from a clone (no editable install) still knows its commit."""
    if subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"],
                      check=False, capture_output=True).returncode != 0:
        pytest.fail("the test suite must run from a git checkout of multipred")
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "--quiet", "--no-hardlinks", str(ROOT), str(clone)],
                   check=True, capture_output=True)
    head = _git("rev-parse", "HEAD", cwd=clone)
    # without setuptools in this environment pip builds in isolation (fetching setuptools)
    flags = ["--no-build-isolation"] if _has_setuptools() else []
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps",
                        *flags, "-w", str(tmp_path / "wheels"), str(clone)],
                       check=False, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    wheel = next((tmp_path / "wheels").glob("multipred-*.whl"))
    with zipfile.ZipFile(wheel) as z:
        info = json.loads(z.read("multipred/_build_info.json"))
    assert info == {"version": _version.__version__, "commit": head}


def _has_setuptools() -> bool:
    import importlib.util

    return importlib.util.find_spec("setuptools") is not None
