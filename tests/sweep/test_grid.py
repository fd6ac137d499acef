"""Grid options: parsing, the errors (naming the option, key and value), the product and
the folder names (stable, one path component, no traversal)."""

from __future__ import annotations

import pytest

from lambdamuscle.sweep import SweepError, expand_grid, parse_grid
from lambdamuscle.sweep.grid import split_values


def test_values_are_toml_split_outside_brackets_and_quotes():
    (ax,) = parse_grid(["muscles[0].command.r=[[0,0],[1,0.05]], [[0,0],[1,0.1]],'a,b',7"])
    assert ax.key == "muscles[0].command.r"
    assert ax.path == ("muscles", 0, "command", "r")
    assert ax.values == ([[0, 0], [1, 0.05]], [[0, 0], [1, 0.1]], "a,b", 7)
    assert split_values("o", "k", "1, 2 ,3") == ["1", "2", "3"]


@pytest.mark.parametrize("option, words", [
    ("analysis.dt", ["'analysis.dt'", "KEY=V1,V2"]),
    ("=1,2", ["no KEY"]),
    ("analysis.dt=0.1,,0.2", ["analysis.dt", "value 2 of 3 is empty"]),
    ("analysis..dt=0.1", ["'analysis..dt'", "key path"]),
    ("a.b=[1,2", ["a.b", "'[1,2'", "unclosed '['"]),
    ("a.b=1]", ["a.b", "'1]'", "unbalanced"]),
    ("a.b='x", ["a.b", "unclosed"]),
    ("a.b=1,2,1", ["a.b", "'1' is given twice"]),
])
def test_bad_options_name_key_and_value(option, words):
    with pytest.raises(SweepError) as err:
        parse_grid([option])
    for w in words:
        assert w in str(err.value)


def test_one_grid_per_key():
    with pytest.raises(SweepError, match="'analysis.dt' is already swept"):
        parse_grid(["analysis.dt=0.1,0.2", "analysis.dt=0.3"])


def test_product_order_overrides_and_names():
    axes = parse_grid(["muscles[0].parameters.c=100,112", "analysis.dt=0.1,0.05,0.025"])
    pts = expand_grid(axes)
    assert len(pts) == 6
    assert [p.index for p in pts] == list(range(6))
    assert pts[0].name == "run-0000_c=100_dt=0.1"
    assert pts[5].name == "run-0005_c=112_dt=0.025"
    assert pts[4].overrides == ("muscles[0].parameters.c=112", "analysis.dt=0.05")
    assert pts[4].params == {"muscles[0].parameters.c": 112, "analysis.dt": 0.05}
    assert [p.name for p in expand_grid(axes)] == [p.name for p in pts]  # stable


def test_labels_tell_axes_with_the_same_last_key_apart():
    axes = parse_grid(["muscles[0].parameters.c=1", "muscles[1].parameters.c=2"])
    assert expand_grid(axes)[0].name == "run-0000_0.parameters.c=1_1.parameters.c=2"


def test_untrusted_values_stay_one_safe_path_component():
    axes = parse_grid(["title=../../etc/passwd,'a/b\\\\c',\"$(rm -rf x)\",'" + "x" * 300 + "'"])
    names = [p.name for p in expand_grid(axes)]
    assert len(set(names)) == 4
    for n in names:
        assert "/" not in n and "\\" not in n and "$" not in n and " " not in n
        assert n.startswith("run-") and len(n) <= 160
    assert names[0] == "run-0000_title=.._.._etc_passwd"


def test_no_axes_is_an_error():
    with pytest.raises(SweepError, match="at least one --grid"):
        expand_grid([])
