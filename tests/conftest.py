"""Shared fixtures for the test-suite."""

from __future__ import annotations

import numpy as np
import pytest

from shared_data import BADIN, REPO, SHARED, require_badin  # noqa: F401


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
