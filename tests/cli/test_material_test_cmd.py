"""``lambdamuscle material-test``: the CSV it writes against the closed forms, and its error
messages (one line on stderr, exit code 1 or 2, a traceback only with --debug)."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lambdamuscle import analytic
from lambdamuscle.cli.main import main

NH = dict(mu=1e3, kappa=1e6)
NH_SETS = ["--set", "mu=1000", "--set", "kappa=1e6"]
SCRIPT = Path(sys.executable).parent / "lambdamuscle"


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    """Relative --out paths land in the test's folder."""
    monkeypatch.chdir(tmp_path)


def _read(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array([[float(v) for v in r] for r in rows[1:]])


def _run(capsys, *argv) -> tuple[int, str, str]:
    rc = main(list(argv))
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _fails(capsys, *argv, code=1) -> str:
    """Run, expect exit ``code`` with exactly one stderr line and no traceback."""
    try:
        rc = main(list(argv))
    except SystemExit as exc:  # argparse errors
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == code, (rc, err)
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if code == 1:
        assert len(lines) == 1, err
        assert lines[0].startswith("lambdamuscle material-test: error: "), err
    return err


def test_uniaxial_csv_matches_closed_form(tmp_path, capsys):
    out = tmp_path / "nh.csv"
    rc, stdout, err = _run(capsys, "material-test", "--passive", "neo-hookean", *NH_SETS,
                           "--mode", "uniaxial", "--stretch", "0.8:1.4:4", "--out", str(out))
    assert rc == 0, err
    assert "4 rows" in stdout
    header, data = _read(out)
    assert header == ["stretch", "P11_Pa", "sigma11_Pa", "J"]
    assert out.read_text().splitlines()[0] == "stretch,P11_Pa,sigma11_Pa,J"
    assert data.shape == (4, 4)
    lam = np.linspace(0.8, 1.4, 4)
    np.testing.assert_allclose(data[:, 0], lam, rtol=1e-12)
    ref = analytic.uniaxial("neo-hookean", NH, lam)
    scale = np.abs(ref.P11).max()
    np.testing.assert_allclose(data[:, 1], ref.P11, rtol=1e-6, atol=1e-9 * scale)
    np.testing.assert_allclose(data[:, 2], ref.sigma11, rtol=1e-6, atol=1e-9 * scale)
    np.testing.assert_allclose(data[:, 3], ref.J, rtol=1e-9)
    assert [p.name for p in tmp_path.iterdir()] == ["nh.csv"]  # no temporary left


def test_single_level_and_all_components(tmp_path, capsys):
    out = tmp_path / "one.csv"
    rc, _, err = _run(capsys, "material-test", "--passive", "mooney-rivlin", "--set",
                      "c10=2500", "--set", "c20=1175", "--set", "kappa=5e6", "--stretch", "1.2",
                      "--all-components", "--out", str(out))
    assert rc == 0, err
    header, data = _read(out)
    assert header[:4] == ["stretch", "P11_Pa", "sigma11_Pa", "J"]
    assert header[4] == "P11_Pa" and header[12] == "P33_Pa" and header[-1] == "sigma33_Pa"
    assert len(header) == 4 + 18 and data.shape == (1, 22)
    ref = analytic.uniaxial("mooney-rivlin", dict(c10=2500.0, c20=1175.0, kappa=5e6), 1.2)
    np.testing.assert_allclose(data[0, 1], ref.P11, rtol=1e-6)
    np.testing.assert_allclose(data[0, 4:13].reshape(3, 3), ref.P, atol=1e-6 * abs(ref.P11))
    np.testing.assert_allclose(data[0, 13:].reshape(3, 3), ref.sigma,
                               atol=1e-6 * abs(ref.sigma11))


def test_simple_shear_rows(tmp_path, capsys):
    out = tmp_path / "shear.csv"
    rc, _, err = _run(capsys, "material-test", "--passive", "neo-hookean", *NH_SETS,
                      "--mode", "simple-shear", "--stretch", "0.2:0.6:3", "--out", str(out))
    assert rc == 0, err
    header, data = _read(out)
    assert header == ["stretch", "P11_Pa", "sigma11_Pa", "J"]
    gamma = np.linspace(0.2, 0.6, 3)
    np.testing.assert_allclose(data[:, 0], gamma, rtol=1e-12)
    ref = analytic.simple_shear("neo-hookean", NH, gamma)
    scale = np.abs(ref.sigma).max()
    np.testing.assert_allclose(data[:, 1], ref.P[:, 0, 0], rtol=1e-6, atol=1e-6 * scale)
    np.testing.assert_allclose(data[:, 2], ref.sigma[:, 0, 0], rtol=1e-6, atol=1e-6 * scale)
    np.testing.assert_allclose(data[:, 3], 1.0, atol=1e-12)
    # neo-Hookean: sigma11 = 2/3 mu gamma^2 (J = 1)
    np.testing.assert_allclose(data[:, 2], 2.0 / 3.0 * NH["mu"] * gamma**2, rtol=1e-6)


def test_active_hill_quasi_static(tmp_path, capsys):
    """--active hill: the fibre stress sigma_max a f_L(lam~) adds to the passive response
    (quasi-static; on 0.6 < lam~ < 1.4 Blemker's f_L = 1 - 4 (1 - lam~)^2)."""
    out = tmp_path / "hill.csv"
    sigma_max, a = 1e4, 0.6
    rc, _, err = _run(capsys, "material-test", "--passive", "neo-hookean", *NH_SETS,
                      "--active", "hill", "--set", f"sigma_max={sigma_max}",
                      "--set", f"activation={a}",
                      "--stretch", "0.9:1.2:3", "--out", str(out))
    assert rc == 0, err
    _, data = _read(out)
    lam = np.linspace(0.9, 1.2, 3)

    def s(lam_bar):
        return sigma_max * a * (1.0 - 4.0 * (1.0 - lam_bar) ** 2)

    ref = analytic.uniaxial("neo-hookean", NH, lam, extra_fibre_stress=s)
    np.testing.assert_allclose(data[:, 1], ref.P11, rtol=1e-6)
    passive = analytic.uniaxial("neo-hookean", NH, lam)
    assert np.all(data[:, 1] - passive.P11 > 0.5 * sigma_max * a)  # the active part is there


def test_active_law_requires_muscle_parameters(capsys):
    """The active laws exist; without their parameters (DFM: sigma_max, k or c and l0,
    lambda_star) the command fails cleanly, naming what to give."""
    err = _fails(capsys, "material-test", "--passive", "neo-hookean", "--set",
                 "passive.mu=1000", "--set", "kappa=1e6", "--active", "dfm", "--stretch",
                 "1:1.2:3", "--out", "never.csv")
    assert "--active dfm" in err and "sigma_max" in err, err
    assert not Path("never.csv").exists()


def test_no_parameter_name_means_two_things():
    """Every tissue law and every active law share only names of the same meaning (lofl,
    activation), so a --set needs no prefix: the neo-Hookean mu is the shear modulus, the
    DFM's reflex damping is reflex_damping, and both active laws call their maximum stress
    sigma_max."""
    from lambdamuscle.cli.material_test_cmd import split_parameters
    from lambdamuscle.materials.registry import MATERIALS, material_class
    from lambdamuscle.muscle.params import DFMParams, HillParams, parameter_names

    for passive in MATERIALS:
        for active_cls in (DFMParams, HillParams):
            shared = (set(material_class(passive).parameter_names())
                      & set(parameter_names(active_cls))) - {"name"}
            assert shared <= {"lofl", "activation"}, (passive, active_cls.__name__, shared)
    p, a = split_parameters("neo-hookean", "dfm", {"mu": 1e3, "reflex_damping": 0.01,
                                                   "sigma_max": 1e5, "lofl": 1.2})
    assert p == {"mu": 1e3} and a == {"reflex_damping": 0.01, "sigma_max": 1e5, "lofl": 1.2}
    assert split_parameters("blemker", "hill", {"lofl": 1.1, "sigma_max": 1e5, "smax": 3e5})\
        == ({"lofl": 1.1, "smax": 3e5}, {"lofl": 1.1, "sigma_max": 1e5})


def test_unknown_active_law(capsys):
    err = _fails(capsys, "material-test", "--passive", "neo-hookean", *NH_SETS, "--active",
                 "feldman", "--stretch", "1:1.2:3", "--out", "never.csv")
    assert "--active 'feldman'" in err and "dfm" in err and "hill" in err, err


def test_misspelt_law_suggests_name(capsys):
    err = _fails(capsys, "material-test", "--passive", "neo-hokean", *NH_SETS, "--stretch",
                 "1:1.2:3", "--out", "never.csv")
    assert "'neo-hokean'" in err and "did you mean 'neo-hookean'" in err, err


@pytest.mark.parametrize(
    ("sets", "stretch", "words"),
    [
        (["--set", "mu=abc", "--set", "kappa=1e6"], "1:1.2:3", ["--set 'mu=abc'", "number"]),
        (["--set", "mu", "--set", "kappa=1e6"], "1:1.2:3", ["--set 'mu'", "PARAM=VALUE"]),
        (["--set", "mu=-1000", "--set", "kappa=1e6"], "1:1.2:3", ["mu", "> 0"]),
        (["--set", "mu=inf", "--set", "kappa=1e6"], "1:1.2:3", ["mu", "finite"]),
        (["--set", "mu=1000"], "1:1.2:3", ["kappa"]),
        (["--set", "mu=1000", "--set", "kapa=1e6"], "1:1.2:3", ["'kapa'", "'kappa'"]),
        (NH_SETS, "1:2", ["--stretch '1:2'", "START:STOP:COUNT"]),
        (NH_SETS, "1:2:x", ["--stretch '1:2:x'"]),
        (NH_SETS, "1:2:0", ["--stretch", "COUNT"]),
        (NH_SETS, "0:1:2", ["stretch", "> 0"]),
    ],
    ids=["not-a-number", "no-equals", "negative-modulus", "infinite", "missing-kappa",
         "misspelt-parameter", "two-fields", "bad-count", "zero-count", "zero-stretch"],
)
def test_bad_arguments_give_one_line(capsys, sets, stretch, words):
    err = _fails(capsys, "material-test", "--passive", "neo-hookean", *sets, "--stretch",
                 stretch, "--out", "never.csv")
    for w in words:
        assert w in err, (w, err)
    assert not Path("never.csv").exists()


def test_unknown_mode_is_an_argparse_error(capsys):
    err = _fails(capsys, "material-test", "--passive", "neo-hookean", *NH_SETS, "--mode",
                 "biaxial", "--stretch", "1:1.2:3", "--out", "never.csv", code=2)
    assert "--mode" in err and "equibiaxial" in err, err


def test_no_command_prints_help(capsys):
    rc = main([])
    assert rc == 2
    assert "material-test" in capsys.readouterr().out


def test_debug_shows_traceback(capsys):
    rc = main(["--debug", "material-test", "--passive", "neo-hokean", *NH_SETS, "--stretch",
               "1:1.2:3", "--out", "never.csv"])
    err = capsys.readouterr().err
    assert rc == 1
    assert "Traceback (most recent call last)" in err, err
    assert "did you mean 'neo-hookean'" in err


def test_console_script_exit_codes(tmp_path):
    assert SCRIPT.exists(), f"no console script at {SCRIPT}"
    bad = subprocess.run(
        [str(SCRIPT), "material-test", "--passive", "neo-hookean", "--set", "mu",
         "--stretch", "1:1.2:3", "--out", str(tmp_path / "x.csv")],
        capture_output=True, text=True, timeout=120)
    assert bad.returncode == 1, bad.stderr
    assert "Traceback" not in bad.stderr
    assert bad.stderr.strip().splitlines() == [
        "lambdamuscle material-test: error: --set 'mu': expected PARAM=VALUE, e.g. "
        "--set mu=1000"]
    ok = subprocess.run(
        [str(SCRIPT), "material-test", "--passive", "neo-hookean", *NH_SETS, "--stretch",
         "1:1.1:2", "--out", str(tmp_path / "ok.csv")],
        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    header, data = _read(tmp_path / "ok.csv")
    assert header == ["stretch", "P11_Pa", "sigma11_Pa", "J"] and data.shape == (2, 4)
    usage = subprocess.run([str(SCRIPT), "material-test", "--passive", "neo-hookean"],
                           capture_output=True, text=True, timeout=120)
    assert usage.returncode == 2
    assert "required" in usage.stderr and "--stretch" in usage.stderr
