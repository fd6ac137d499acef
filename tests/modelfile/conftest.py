"""Fixtures of the model-file tests (helpers in modelfile_helpers)."""

from __future__ import annotations

import pytest
from modelfile_helpers import Runner


@pytest.fixture
def runner(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return Runner(tmp_path, capsys)
