"""Every command-line value is checked before work starts (ranges, finite numbers, upper
limits on counts, folders against files), each message naming the flag and what is allowed,
never a traceback; every option has a help text that shows its default."""

from __future__ import annotations

import argparse

import pytest

from lambdamuscle.cli import main as cli_main
from lambdamuscle.cli import run_cmd

NH = ["material-test", "--passive", "neo-hookean", "--set", "mu=1000", "--set", "kappa=1e6"]


def _bad_lines(tmp):
    f = tmp / "a_file.txt"
    f.write_text("x")
    d = tmp / "a_folder"
    d.mkdir(exist_ok=True)
    return [  # (argv, the flag the message names, a fragment of what is allowed)
        (["demo", "--write-every", "-3"], "--write-every", "integer from 1"),
        (["demo", "--write-every", "0"], "--write-every", "integer from 1"),
        (["demo", "--resolution", "100"], "--resolution", "from 1 to 4"),
        (["demo", "--t-end", "inf"], "--t-end", "finite number"),
        (["demo", "--t-end", "-1"], "--t-end", "finite number in (0, 100]"),
        (["demo", "--dt", "nan"], "--dt", "finite number"),
        (["demo", "--dt", "0.5", "--t-end", "0.1"], "--dt", "<= --t-end"),
        (["demo", "--dt", "1e-7", "--t-end", "100"], "--t-end / --dt", "at most 1e6"),
        (["demo", "--out", str(f)], "--out", "is a file"),
        (["demo", "--dfm-lambda-final", "0"], "--dfm-lambda-final", "[0.25, 2.5]"),
        (["face", "--mesh-dir", str(f), "--model", "dfm", "--out", str(d)], "--mesh-dir",
         "is a file"),
        (["face", "--mesh-dir", str(tmp / "none"), "--model", "dfm", "--out", str(d)],
         "--mesh-dir", "no such folder"),
        (["face", "--mesh-dir", str(d), "--model", "dfm", "--out", str(f)], "--out",
         "is a file"),
        (["fig3", "--mesh-dir", str(d), "--out", str(f)], "--out", "is a file"),
        (["fig3", "--mesh-dir", str(d), "--out", str(d), "--teeth-penalty-factor", "0"],
         "--teeth-penalty-factor", "(0, 1e+06]"),
        (["fig1", "--out", str(f)], "--out", "is a file"),
        (["fig1", "--out", str(d), "--l0", "0"], "--l0", "[0.0001, 1]"),
        (["fig2", "--out", str(d), "--points", "1e8"], "--points", "not an integer"),
        (["fig2", "--out", str(d), "--points", "100000000"], "--points", "2 to 10001"),
        (["fig2", "--out", str(d), "--sigma-max", "-5"], "--sigma-max", "[1000, 1e+08]"),
        (["antagonist", "--r", "nan", "--c", "0"], "--r", "finite number"),
        (["antagonist", "--r", "0", "--c", "3"], "--c", "[-0.5, 0.5]"),
        (["antagonist", "--r", "0", "--c", "0", "--k", "-1"], "--k", "(0, 1000]"),
        (["antagonist", "--r", "0", "--c", "0", "--strength-ratio", "0"], "--strength-ratio",
         "(0, 100]"),
        (["bench", "--json", str(d), "--case", "cube-10"], "--json", "is a folder"),
        (["bench", "--json", str(tmp / "b.json"), "--repeats", "0"], "--repeats", "from 1"),
        (["bench", "--json", str(tmp / "b.json"), "--t-end", "-1"], "--t-end", "(0, 100]"),
        (["bench", "--json", str(tmp / "b.json"), "--ranks", "0"], "--ranks", "from 1 to 64"),
        (["bench", "--json", str(tmp / "b.json"), "--timeout", "inf"], "--timeout", "finite"),
        ([*NH, "--stretch", "1e308", "--out", str(tmp / "m.csv")], "--stretch", "[0.01, 100]"),
        ([*NH, "--stretch", "1:1.1:100000000", "--out", str(tmp / "m.csv")], "--stretch",
         "1 to 10000"),
        ([*NH, "--stretch", "1:nan:3", "--out", str(tmp / "m.csv")], "--stretch", "finite"),
        ([*NH, "--stretch", "1:1.2:3", "--out", str(d)], "--out", "is a folder"),
        ([*NH, "--stretch", "1:1.2:3", "--out", str(f / "x.csv")], "--out", "is a file"),
        (["material-test", "--passive", "neo-hookean", "--set", "kappa=1e6", "--stretch",
          "1.1", "--out", str(tmp / "m.csv")], "--passive", "mu"),
    ]


def _run(argv, capsys):
    try:
        rc = cli_main.main(argv)
    except SystemExit as exc:  # argparse: exit 2 with 'argument --flag: ...'
        rc = exc.code
    return rc, capsys.readouterr().err


def test_bad_command_lines_name_the_flag(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cases = _bad_lines(tmp_path)
    for argv, flag, allowed in cases:
        rc, err = _run(argv, capsys)
        assert rc in (1, 2), (argv, rc, err)
        assert "Traceback" not in err, (argv, err)
        assert flag in err and allowed in err, (argv, err)
    # nothing was written by any of them (all refused before work started)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file.txt", "a_folder"]
    assert not any((tmp_path / "a_folder").iterdir())
    print(f"{len(cases)} bad command lines: {len(cases)} clear errors naming the flag, "
          "0 tracebacks")


def _subparsers(parser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            yield from action.choices.items()


def test_every_option_has_help_showing_its_default():
    parsers = [("lambdamuscle", cli_main.build_parser())]
    parsers += list(_subparsers(parsers[0][1]))
    standalone = argparse.ArgumentParser()
    run_cmd.configure(standalone)
    from lambdamuscle.cli.checks import document_defaults
    document_defaults(standalone)
    parsers.append(("run (standalone)", standalone))
    checked = 0
    for name, p in parsers:
        for a in p._actions:
            if not a.option_strings or isinstance(a, argparse._HelpAction |
                                                  argparse._VersionAction |
                                                  argparse._SubParsersAction):
                continue
            if a.help == argparse.SUPPRESS:
                continue
            text = a.help or ""
            body = text.split("(default")[0].split("(required")[0].strip()
            assert body, f"{name} {a.option_strings[0]}: no help text"
            assert "default" in text or "required" in text, \
                f"{name} {a.option_strings[0]}: help does not show the default: {text!r}"
            checked += 1
    assert checked > 50


def test_help_shows_defaults_in_the_output(capsys):
    with pytest.raises(SystemExit):
        cli_main.main(["demo", "--help"])
    out = capsys.readouterr().out
    # the demo's defaults are its bundled model file's, and the help quotes them
    assert "file's, 10)" in out and "default out/demo" in out


def test_sigterm_stops_any_command_like_sigint(tmp_path):
    """fig1 (a ~20 s command) gets SIGTERM while it works: exit 143, one line, no PETSc crash
    dump or MPI_Abort, no traceback."""
    import os
    import signal
    import subprocess
    import sys
    import time

    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "lambdamuscle.cli.main", "fig1", "--out",
                             str(tmp_path / "f")], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=env)
    t0 = time.monotonic()
    while not (tmp_path / "f").exists() and time.monotonic() - t0 < 120:
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.05)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    rc = proc.wait(timeout=120)
    err = proc.stderr.read()
    proc.stderr.close()
    assert rc == 143, err
    assert "terminated (SIGTERM)" in err
    assert "Traceback" not in err and "PETSC ERROR" not in err and "MPI_Abort" not in err
