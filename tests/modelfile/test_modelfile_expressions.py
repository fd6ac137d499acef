"""The ``where`` predicate grammar: values against NumPy, precedence, errors with columns, and
fuzzing (only ExpressionError, never a hang, whatever the text)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lambdamuscle.modelfile.expressions import MAX_DEPTH, ExpressionError, parse_predicate

X = np.array([[0.0, 0.0, 0.0], [1e-3, -2e-3, 0.5], [0.5, 0.5, -0.5], [2.0, 1.0, 3.0]])
x, y, z = X.T


@pytest.mark.parametrize("text, expected", [
    ("x < 1e-3", x < 1e-3),
    ("x <= 1e-3", x <= 1e-3),
    ("0 <= x < 0.6", (x >= 0) & (x < 0.6)),
    ("x < 1 and y > 0 or z < 0", ((x < 1) & (y > 0)) | (z < 0)),
    ("x < 1 and (y > 0 or z < 0)", (x < 1) & ((y > 0) | (z < 0))),
    ("not x > 0.1", ~(x > 0.1)),
    ("abs(y) <= 2e-3", np.abs(y) <= 2e-3),
    ("sqrt(x*x + y*y) < 0.8", np.sqrt(x * x + y * y) < 0.8),
    ("x^2 + y**2 < 0.6", x**2 + y**2 < 0.6),
    ("-x^2 > -0.3", -(x**2) > -0.3),
    ("2 * x - 1 / 2 >= y", 2 * x - 0.5 >= y),
    ("min(x, y) < 0 or max(x, z) > 2.5", (np.minimum(x, y) < 0) | (np.maximum(x, z) > 2.5)),
    ("x == 0 and y != 1", (x == 0) & (y != 1)),
    ("z > pi / 4", z > np.pi / 4),
    ("1 < 2", np.ones(4, bool)),
    ("x / 0 > 1", np.array([False, True, True, True])),  # 0/0 is NaN: False
])
def test_values(text, expected):
    np.testing.assert_array_equal(parse_predicate(text)(X), expected)


@pytest.mark.parametrize("text, message", [
    ("x", "a number, not a condition"),
    ("x <", "column 4: expected a number"),
    ("x < 1 and 2", "column 11: expected a comparison"),
    ("(x < 1) < 2", "expected a number, found a comparison"),
    ("w < 1", "unknown name 'w'"),
    ("x < 1)", "column 6"),
    ("((x < 1)", "expected ')'"),
    ("x ! 1", "unexpected character '!'"),
    ("min(x) < 1", "expected ','"),
    ("abs(x, y) < 1", "abs() takes 1 argument"),
    ("", "empty"),
    ("x < 1e999", "not finite"),
    ("and", "expected a number"),
    ("x < __import__", "unknown name '__import__'"),
])
def test_errors(text, message):
    with pytest.raises(ExpressionError, match=None) as info:
        parse_predicate(text)
    assert message in str(info.value), str(info.value)


def test_depth_and_length_limits():
    with pytest.raises(ExpressionError, match="nested more than"):
        parse_predicate("(" * (MAX_DEPTH + 5) + "x < 1" + ")" * (MAX_DEPTH + 5))
    with pytest.raises(ExpressionError, match="longer than"):
        parse_predicate("x < 1 or " * 500 + "x < 1")
    long_chain = " + ".join(["x"] * 400) + " < 1"  # long but flat: fine
    assert parse_predicate(long_chain)(X).shape == (4,)


# ------------------------------------------------------------------------------ oracle
# random predicates as (our syntax, the same in Python on NumPy arrays) pairs
def _num(depth):
    leaf = st.sampled_from(["x", "y", "z", "0.5", "2", "1e-3", "3.25"]).map(lambda s: (s, s))
    if depth <= 0:
        return leaf
    sub = _num(depth - 1)
    return st.one_of(
        leaf,
        st.tuples(sub, st.sampled_from(["+", "-", "*"]), sub).map(
            lambda t: (f"({t[0][0]} {t[1]} {t[2][0]})", f"({t[0][1]} {t[1]} {t[2][1]})")),
        sub.map(lambda s: (f"abs({s[0]})", f"np.abs({s[1]})")),
        sub.map(lambda s: (f"(-{s[0]})", f"(-{s[1]})")),
        sub.map(lambda s: (f"{s[0]}^2", f"np.power({s[1]}, 2)")),
        st.tuples(sub, sub).map(lambda t: (f"max({t[0][0]}, {t[1][0]})",
                                           f"np.maximum({t[0][1]}, {t[1][1]})")),
    )


def _cond(depth):
    cmp = st.tuples(_num(2), st.sampled_from(["<", "<=", ">", ">=", "==", "!="]),
                    _num(2)).map(lambda t: (f"{t[0][0]} {t[1]} {t[2][0]}",
                                            f"(({t[0][1]}) {t[1]} ({t[2][1]}))"))
    if depth <= 0:
        return cmp
    sub = _cond(depth - 1)
    return st.one_of(
        cmp,
        st.tuples(sub, st.sampled_from(["and", "or"]), sub).map(
            lambda t: (f"({t[0][0]} {t[1]} {t[2][0]})",
                       f"np.logical_{t[1]}({t[0][1]}, {t[2][1]})")),
        sub.map(lambda s: (f"not ({s[0]})", f"np.logical_not({s[1]})")))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_cond(2), st.lists(st.tuples(*[st.floats(-3, 3, allow_nan=False)] * 3), min_size=1,
                          max_size=20))
def test_matches_numpy(pair, rows):
    text, py = pair
    pts = np.array(rows, dtype=float)
    env = {"np": np, "x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2]}
    with np.errstate(all="ignore"):
        expected = np.broadcast_to(eval(py, env), (len(pts),))  # noqa: S307 (test oracle)
    np.testing.assert_array_equal(parse_predicate(text)(pts), expected)


# ------------------------------------------------------------------------------ fuzzing
TOKENS = ["x", "y", "z", "1", "0.5", "1e-3", "<", "<=", ">", "==", "!=", "and", "or", "not",
          "(", ")", "+", "-", "*", "/", "^", "**", "abs", "min", "max", ",", "pi", "sqrt", " "]


def _check_fuzz(text: str) -> None:
    t0 = time.perf_counter()
    try:
        out = parse_predicate(text)(X)
        assert out.shape == (4,) and out.dtype == bool
    except ExpressionError:
        pass
    assert time.perf_counter() - t0 < 1.0


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(TOKENS), max_size=40).map(" ".join))
def test_fuzz_tokens(text):
    _check_fuzz(text)


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=80))
def test_fuzz_text(text):
    _check_fuzz(text)


@pytest.mark.slow
@settings(max_examples=5000, deadline=None)
@given(st.lists(st.sampled_from(TOKENS), max_size=200).map("".join))
def test_fuzz_tokens_heavy(text):
    _check_fuzz(text)
