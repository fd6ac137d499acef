"""Command signals: tables, CSV and probe files, callables, Feldman's R and C."""

from __future__ import annotations

import numpy as np
import pytest

from lambdamuscle.muscle.signals import (
    Constant,
    PiecewiseLinear,
    SignalError,
    as_signal,
    feldman_rc,
    read_table,
)
from shared_data import BADIN


def test_constant_and_table():
    assert as_signal(0.9)(12.0) == 0.9
    s = as_signal([(0.0, 0.0), (0.4, 1.0), (1.0, 1.0)])
    assert s(-1.0) == 0.0 and s(0.2) == pytest.approx(0.5) and s(5.0) == 1.0


def test_unsorted_table_names_the_row():
    with pytest.raises(SignalError, match="row 3"):
        PiecewiseLinear((0.0, 0.5, 0.4), (0.0, 1.0, 1.0))


def test_nan_in_table_is_refused():
    with pytest.raises(SignalError, match="NaN"):
        PiecewiseLinear((0.0, 1.0), (0.0, float("nan")))
    with pytest.raises(SignalError):
        Constant(float("inf"))


def test_csv_with_header(tmp_path):
    p = tmp_path / "cmd.csv"
    p.write_text("time,lambda_star\n0,1.0\n0.5,0.8\n1.0,0.8\n")
    s = read_table(p, "time", "lambda_star")
    assert s(0.25) == pytest.approx(0.9)
    with pytest.raises(SignalError, match="no column"):
        read_table(p, "time", "activation")


def test_artisynth_probe_file():
    path = BADIN / "oop_excitation.txt"
    if not path.exists():
        pytest.skip("no Badin data")
    s = read_table(path)
    assert s(0.0) == 0.0 and s(0.2) == pytest.approx(0.5) and s(0.7) == 1.0


def test_callable_must_be_finite():
    s = as_signal(lambda t: np.inf if t > 1 else 0.5)
    assert s(0.5) == 0.5
    with pytest.raises(SignalError, match="not finite"):
        s(2.0)


def test_feldman_rc():
    ag, an = feldman_rc(0.1, 0.05)
    assert ag(0) == pytest.approx(1.05) and an(0) == pytest.approx(0.85)
    ag, an = feldman_rc([(0, 0.0), (1, 0.2)], 0.0)
    assert ag(0.5) == pytest.approx(1.1) and an(0.5) == pytest.approx(0.9)
