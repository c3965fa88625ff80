"""Repository-root conftest: makes the checkout importable and keeps test output quiet."""

import os

os.environ.setdefault("MULTIPRED_NO_PROGRESS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

# with MULTIPRED_REQUIRE_EXTRAS=1 (tox's main environment) a skip for a missing optional package
# fails instead (tests/strict_extras.py)
pytest_plugins = ["tests.strict_extras"]
