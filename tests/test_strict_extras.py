"""The strict-extras plugin: a skip for a missing optional package fails when the suite requires
every extra, and stays a skip otherwise."""

import pytest

from tests import strict_extras


class _Config:
    def __init__(self):
        self.cleanups = []

    def add_cleanup(self, f):
        self.cleanups.append(f)


@pytest.fixture
def plain(monkeypatch):
    """``pytest.importorskip`` as pytest ships it (this suite may run with the plugin on)."""
    original = getattr(pytest.importorskip, "_multipred_original", pytest.importorskip)
    monkeypatch.setattr(pytest, "importorskip", original)
    return original


@pytest.mark.parametrize("value, strict", [("1", True), ("true", True), ("", False),
                                           ("0", False)])
def test_missing_package_fails_only_when_extras_are_required(monkeypatch, plain, value, strict):
    monkeypatch.setenv(strict_extras.ENV, value)
    cfg = _Config()
    strict_extras.pytest_configure(cfg)
    assert pytest.importorskip("numpy").__name__ == "numpy"  # present packages import as ever
    if strict:
        with pytest.raises(pytest.fail.Exception,
                           match="'multipred_no_such_package' must import here"):
            pytest.importorskip("multipred_no_such_package")
        with pytest.raises(pytest.fail.Exception, match="must import here"):  # a too-old one
            pytest.importorskip("numpy", minversion="999")
    else:
        assert pytest.importorskip is plain and not cfg.cleanups
        with pytest.raises(pytest.skip.Exception):
            pytest.importorskip("multipred_no_such_package")
    for f in cfg.cleanups:
        f()
    assert pytest.importorskip is plain


def test_the_suite_loads_the_plugin(pytestconfig):
    assert pytestconfig.pluginmanager.has_plugin("tests.strict_extras")
