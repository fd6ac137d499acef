"""Where the shared data lives (../shared beside the checkout) and how tests skip without it."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
BADIN = Path(os.environ.get("LAMBDAMUSCLE_BADIN_DIR", SHARED / "data" / "badin-face"))


def require_badin() -> Path:
    if not (BADIN / "badinface_oop_csa_midsagittal.node").exists():
        pytest.skip(f"the Badin face data is not at {BADIN} (it lives in ../shared beside the "
                    "checkout, or set LAMBDAMUSCLE_BADIN_DIR); skipping the tests that need it")
    return BADIN
