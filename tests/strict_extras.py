"""A pytest plugin: with ``MULTIPRED_REQUIRE_EXTRAS=1`` a test that would skip because an optional
package does not import fails instead.

The suite's environment with every extra installed (``tox``, which ``.ci/run`` runs) sets the
variable, so a broken torch, pybullet or distributed install shows as failures rather than as
hundreds of quiet skips; the NumPy-only ``runtime`` environment leaves it unset and keeps its
intended skips. Loaded by the repository's ``conftest.py``.
"""

import os

import pytest

ENV = "MULTIPRED_REQUIRE_EXTRAS"


def required() -> bool:
    """True when optional packages must import (the variable is set to a true value)."""
    return os.environ.get(ENV, "").strip().lower() in ("1", "true", "yes")


def pytest_configure(config):
    if not required() or getattr(pytest.importorskip, "_multipred_strict", False):
        return
    original = pytest.importorskip

    def importorskip(modname, minversion=None, reason=None, **kwargs):
        try:
            return original(modname, minversion=minversion, reason=reason, **kwargs)
        except pytest.skip.Exception as exc:
            pytest.fail(f"{ENV}=1: the optional package {modname!r} must import here, but it "
                        f"would be skipped ({exc.msg}); install every extra "
                        f"(pip install 'multipred[all]') or unset {ENV}", pytrace=False)

    importorskip._multipred_strict = True
    importorskip._multipred_original = original
    pytest.importorskip = importorskip
    config.add_cleanup(lambda: setattr(pytest, "importorskip", original))
