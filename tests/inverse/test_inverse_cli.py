"""``lambdamuscle inverse`` on the pair's model file: the JSON (read back with json) holds
the commands, targets, iterations, converged and a forward check that agrees; bad input ends
with one line naming the field."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from lambdamuscle.cli.main import main
from lambdamuscle.modelfile.errors import ModelFileError
from lambdamuscle.modelfile.inverse_spec import parse_control, parse_inverse, parse_target

EXAMPLE = Path(__file__).parents[2] / "examples" / "inverse_antagonist.toml"


def test_inverse_command_json(tmp_path):
    out = tmp_path / "inv.json"
    rc = main(["inverse", str(EXAMPLE), "--json", str(out)])
    d = json.loads(out.read_text())
    assert rc == 0 and d["converged"] and d["reached"]
    assert set(d["commands"]) == {"agonist", "antagonist"}
    assert abs(d["controls"]["r"] - 0.5 * (d["commands"]["agonist"]
                                           - d["commands"]["antagonist"])) < 1e-12
    for name, wanted in (("junction.x", 1.2e-3), ("junction.kx", 300.0)):
        t = d["targets"][name]
        assert t["wanted"] == pytest.approx(wanted)
        assert abs(t["achieved"] - wanted) <= 1e-6 * wanted
        fc = d["forward_check"]["targets"][name]["achieved"]
        assert abs(fc - wanted) <= 1e-6 * wanted
    assert d["iterations"] >= 1 and d["cost"]["factorisations"] >= 1


def test_difference_target(tmp_path):
    """junction-middle.x: the junction's displacement relative to the agonist's midpoint
    (as a lip aperture is the upper lip's relative to the lower)."""
    out = tmp_path / "d.json"
    rc = main(["inverse", str(EXAMPLE), "--target", "junction-middle.x=0.5 mm", "--control",
               "r", "--json", str(out)])
    d = json.loads(out.read_text())
    assert rc == 0 and d["reached"]
    assert abs(d["forward_check"]["targets"]["junction-middle.x"]["achieved"] - 5e-4) < 1e-9
    assert parse_target("a-b.z", 1.0).minus == "b"
    with pytest.raises(ModelFileError, match="x, y, z"):
        parse_target("a-b.kx", 1.0)


def test_bad_control_and_target_are_named(tmp_path, capsys):
    rc = main(["inverse", str(EXAMPLE), "--control", "agonst", "--no-check"])
    err = capsys.readouterr().err
    assert rc == 1 and "inverse.controls" in err and "agonist" in err
    rc = main(["inverse", str(EXAMPLE), "--target", "junction.q=1"])
    err = capsys.readouterr().err
    assert rc == 1 and "junction.q" in err and "protrusion" in err
    rc = main(["inverse", str(EXAMPLE), "--set", 'inverse.regularisaton="x"'])
    err = capsys.readouterr().err
    assert rc == 1 and EXAMPLE.name in err and "did you mean 'regularisation'" in err


def test_inverse_table_parsing():
    spec = parse_inverse({"targets": {"lip.protrusion": "2 mm",
                                      "j.kx": {"value": 300.0, "weight": 2.0}},
                          "controls": ["oo:0.4:1.0", {"name": "r", "lower": -0.1,
                                                      "upper": 0.1}],
                          "regularisation": "activation"})
    assert spec.targets[0].value == pytest.approx(2e-3)
    assert spec.targets[1].weight == 2.0 and spec.targets[1].component == "kx"
    assert (spec.controls[0].lower, spec.controls[0].upper) == (0.4, 1.0)
    assert spec.controls[1].name == "r" and spec.regularisation == "activation"
    with pytest.raises(ModelFileError, match="lo < hi"):
        parse_control("oo:1.0:0.4")
    with pytest.raises(ModelFileError, match="length"):
        parse_target("lip.x", "2 kPa")
    with pytest.raises(ModelFileError, match="unknown key"):
        parse_inverse({"target": {}})


def test_defaults_inverse_table_parses():
    import tomllib

    from lambdamuscle.modelfile.defaults import DEFAULTS_TOML

    spec = parse_inverse(tomllib.loads(DEFAULTS_TOML)["inverse"])
    assert spec.targets[0].name == "tip.x" and spec.targets[0].value == pytest.approx(1e-3)
    assert spec.max_evaluations == 60 and spec.regularisation == "none"


@pytest.mark.slow
def test_two_ranks_give_the_same_commands(tmp_path):
    sys.path.insert(0, str(Path(__file__).parents[1]))
    from mpi_script import run_on_ranks

    one = tmp_path / "one.json"
    assert main(["inverse", str(EXAMPLE), "--json", str(one), "--no-check"]) == 0
    a = json.loads(one.read_text())
    b = run_on_ranks(__file__, 2, tmp_path / "two.json")
    assert b["reached"]
    for k in ("r", "c"):
        assert abs(a["controls"][k] - b["controls"][k]) < 1e-9


if __name__ == "__main__":
    sys.exit(main(["inverse", str(EXAMPLE), "--json", sys.argv[1], "--no-check"]))
