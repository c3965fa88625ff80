"""Repository-root conftest: makes the checkout importable and keeps test output quiet."""

import os

os.environ.setdefault("MULTIPRED_NO_PROGRESS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
