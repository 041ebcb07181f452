"""Shared pytest setup. Test files carry unique basenames (test_<area>_<topic>.py)."""
from __future__ import annotations

import os

import numpy as np
import pytest

# Keep torch light in tests: 2 cores on CI.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("GOMP_SPINCOUNT", "20000")  # as forte_gym/cli.py


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)
