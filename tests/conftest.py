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


@pytest.fixture
def one_torch_thread():
    """One torch thread for the test (torch's intra-op pool spins badly on a shared 2-core
    machine, and the grids are tiny); the previous count is restored."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
