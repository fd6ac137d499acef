"""Shared fixtures and helpers for the test-suite."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
BADIN = SHARED / "data" / "badin-face"


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def require_badin():
    if not (BADIN / "badinface_oop_csa_midsagittal.node").exists():
        pytest.skip(f"the Badin face data is not at {BADIN} (it lives in ../shared beside the "
                    "checkout); skipping the tests that need it")
    return BADIN
