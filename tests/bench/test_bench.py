"""The benchmark harness: the JSON of a tiny case has every key and consistent figures; the
command refuses unknown case names, listing the known ones."""

from __future__ import annotations

import argparse
import importlib.util
import json

import pytest

from lambdamuscle.bench import CASE_NAMES, SCHEMA, run_bench
from lambdamuscle.bench.instrument import SPLIT_KEYS
from lambdamuscle.cli import bench_cmd
from lambdamuscle.cli.errors import UsageError
from shared_data import REPO

RUN_KEYS = {
    "case", "warmup", "ranks", "status", "elements", "dofs", "answers", "info", "steps",
    "failed_attempts", "newton_iterations", "newton_iterations_all", "residual_assemblies",
    "tangent_assemblies", "wall_s", "setup_s", "split_total_s", "per_iteration_s",
    "state_detail_s", "iteration_s", "reference", "overhead_ratio",
    "overhead_ratio_numeric_factor", "overhead_ratio_cpu", "iteration_cpu_s_all_ranks",
    "cpu_s", "cpu_s_per_wall_s_per_rank", "case_process_s",
    "run_and_answers_s", "peak_rss_mib", "peak_rss_mib_all_ranks", "load_average_start",
    "load_average_end", "petsc_version", "mpi_library", "thread_environment",
    "process_wall_s", "command", "iterations_per_step", "newton_options", "memory",
}
MACHINE_KEYS = {"cpu_model", "logical_cpus", "usable_cpus", "memory_gib", "versions",
                "load_average_start", "load_average_end", "petsc_version", "mpi_library"}


def parser():
    p = argparse.ArgumentParser(prog="lambdamuscle")
    sub = p.add_subparsers(dest="command")
    bench_cmd.add_parser(sub)
    return p


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    args = parser().parse_args(["bench", "--case", "cube-3", "--json", str(out),
                                "--repeats", "1"])
    assert args.func(args) == 0
    return json.loads(out.read_text())


def test_json_has_every_key(tiny):
    assert tiny["schema"] == SCHEMA
    assert tiny["machine"].keys() >= MACHINE_KEYS
    assert {"python", "numpy"} <= tiny["machine"]["versions"].keys()
    case = tiny["cases"]["cube-3"]
    assert case["status"] == "ok" and case["warmup_s"] > 0
    run = case["runs"]["1"]
    assert run.keys() >= RUN_KEYS, sorted(RUN_KEYS - run.keys())
    assert set(run["per_iteration_s"]) == set(SPLIT_KEYS)
    assert set(run["split_total_s"]) == set(SPLIT_KEYS)
    assert {"factor_s", "solve_s", "factor_numeric_only_s", "tangent_assembly_s"} <= set(
        run["reference"])
    assert run["elements"] == 27 and run["dofs"] == 3 * 4**3 + 2 * 27
    assert run["steps"] == 10 and run["newton_iterations"] > 0
    assert sum(run["iterations_per_step"]) == run["newton_iterations"]
    assert {"reaction_x_N", "P11_Pa"} <= run["answers"].keys()
    assert run["answers"]["P11_Pa"] == pytest.approx(run["answers"]["P11_closed_form_Pa"],
                                                     rel=1e-6)
    assert isinstance(tiny["targets"], list) and tiny["targets"]


def test_split_within_wall_and_ratio_positive(tiny):
    run = tiny["cases"]["cube-3"]["runs"]["1"]
    known = sum(v for k, v in run["split_total_s"].items() if k != "other")
    assert known <= run["wall_s"] * (1 + 1e-9)
    assert sum(run["split_total_s"].values()) <= run["wall_s"] * (1 + 1e-6)
    its = run["newton_iterations_all"]
    assert sum(run["per_iteration_s"].values()) * its <= run["wall_s"] * (1 + 1e-6)
    assert all(v >= 0 for v in run["split_total_s"].values())
    assert run["overhead_ratio"] > 0 and run["overhead_ratio_numeric_factor"] > 0
    # the CPU-time ratio: CPU of the stepping loop per iteration over that of a fresh
    # factorisation + solve (both summed over ranks), no more CPU than wall time on 1 rank
    assert run["overhead_ratio_cpu"] > 0
    assert 0 < run["iteration_cpu_s_all_ranks"] <= run["iteration_s"] * (1 + 1e-6) + 1e-3
    assert run["overhead_ratio_cpu"] == pytest.approx(
        run["iteration_cpu_s_all_ranks"]
        / run["reference"]["factor_and_solve_cpu_s_all_ranks"], rel=1e-12)
    assert run["peak_rss_mib"] > 0


def test_factor_split_into_forming_s_and_the_factorisation(tiny):
    """The factor share per iteration = forming S + the factorisation; one forming of S a
    factorisation (each Newton iteration refactorises, full Newton)."""
    run = tiny["cases"]["cube-3"]["runs"]["1"]
    detail = run["per_iteration_factor_detail_s"]
    assert detail["forming_S"] > 0 and detail["factorisation"] > 0
    assert detail["forming_S"] + detail["factorisation"] == pytest.approx(
        run["per_iteration_s"]["factor"], rel=1e-12)
    assert run["factorisations"] == run["tangent_assemblies"]


def test_febio_per_iteration_comparison():
    """Per Newton iteration against FEBio's quiet Pardiso figures: 1 rank against 1 thread,
    2 ranks against 2 threads; cube-30 has no whole-run figure but a per-iteration one."""
    from lambdamuscle.bench.cube import FEBIO_QUIET, febio_per_iteration_s
    from lambdamuscle.bench.runner import evaluate_targets, febio_comparison

    assert febio_per_iteration_s(20, 1) == pytest.approx(0.5 * (85.6 + 82.7) / 65)
    assert febio_per_iteration_s(30, 2) == pytest.approx(0.5 * (379.0 + 343.0) / 70)
    assert febio_per_iteration_s(40, 1) is None and set(FEBIO_QUIET) == {10, 20, 30}
    one = {"status": "ok", "ranks": 1, "iteration_s": 4.68, "wall_s": 140.0,
           "newton_iterations": 30}
    two = dict(one, ranks=2, iteration_s=2.58)
    fb = febio_comparison("cube-30", one, two)
    assert "wall_ratio" not in fb  # no whole-run FEBio figure for N = 30
    per = fb["per_iteration"]
    assert per["1_rank_vs_1_thread"]["ratio"] == pytest.approx(4.68 / (655.0 / 70))
    assert per["2_rank_vs_2_thread"]["ratio"] == pytest.approx(2.58 / (361.0 / 70))
    assert febio_comparison("antagonist", one) is None
    assert febio_comparison("cube-20", one)["wall_ratio"] == pytest.approx(140.0 / 183.0)
    targets = evaluate_targets({"cube-30": {"runs": {"1": dict(one, overhead_ratio=1.0)},
                                            "febio": fb}})
    per_it = [t for t in targets if t["target"].startswith("time per Newton iteration")]
    assert [t["met"] for t in per_it] == [True, True]


def test_memory_report_fields_exist_and_are_positive(tiny):
    """The breakdown of where the memory goes: the kept matrices (K, its CSR copy, S and the
    blocks that form it), MUMPS's factor (estimated and allocated, Cholesky on the
    symmetric positive definite S of the cube: half the entries of LU), the resident memory
    around the build and the run's peak (before the bench's reference factorisations)."""
    run = tiny["cases"]["cube-3"]["runs"]["1"]
    mem = run["memory"]
    assert set(mem["matrices_mib"]) >= {"K", "S", "Krc", "Kcr", "Kcc", "Dinv"}
    # S formed in the tangent's cell loop: no K_rr copy and no triple product T kept
    assert mem["S_formed_in_assembly"] and "T" not in mem["matrices_mib"]
    assert all(v > 0 for v in mem["matrices_mib"].values())
    assert mem["matrices_total_mib"] == pytest.approx(sum(mem["matrices_mib"].values()))
    # one rank: K is stored in the CSR's arrays, no second copy
    assert mem["K_in_csr_arrays"] and "K_csr" not in mem["matrices_mib"]
    # K holds more entries than S (its Dirichlet and p, J rows and columns)
    assert mem["matrices_mib"]["K"] > mem["matrices_mib"]["S"]
    m = mem["mumps"]
    # the cube's S at a converged state is SPD: MUMPS's SYM = 1 (FactorChoice "auto")
    assert m["factorisation"] == "Cholesky" and run["reference"]["factorisation"] == "Cholesky"
    for key in ("estimated_mb_max_rank", "estimated_mb_all_ranks", "factor_mb_max_rank",
                "factor_mb_all_ranks", "factor_entries"):
        assert m[key] > 0, key
    assert 0.0 <= mem["asymmetry"] < 1e-12
    assert 0 < mem["rss_mib_before_build"] <= mem["rss_mib_after_build"]
    assert 0 < mem["peak_rss_mib_run"] <= run["peak_rss_mib"]
    assert mem["peak_rss_mib_run_per_dof_kib"] == pytest.approx(
        mem["peak_rss_mib_run_all_ranks"] * 1024.0 / run["dofs"])


def test_unknown_case_is_refused_with_the_known_names(tmp_path):
    args = parser().parse_args(["bench", "--case", "cube-3", "no-such-case",
                                "--json", str(tmp_path / "x.json")])
    with pytest.raises(UsageError) as err:
        args.func(args)
    msg = str(err.value)
    assert "no-such-case" in msg
    for name in CASE_NAMES:
        assert name in msg
    assert not (tmp_path / "x.json").exists()
    with pytest.raises(ValueError, match="known cases: .*cube-10"):
        run_bench(["cube-7"], json_out=None)


def test_face_case_skipped_without_data(tmp_path, monkeypatch):
    monkeypatch.setenv("LAMBDAMUSCLE_BADIN_DIR", str(tmp_path / "nowhere"))
    res = run_bench(["face-hill"], json_out=tmp_path / "f.json", log=lambda s: None)
    case = res["cases"]["face-hill"]
    assert case["status"] == "skipped" and "LAMBDAMUSCLE_BADIN_DIR" in case["message"]


def test_same_cube_as_benchmarks_script():
    """benchmarks/cube.py and the package define the same problem and FEBio figures."""
    from lambdamuscle.bench import cube

    spec = importlib.util.spec_from_file_location("bench_cube_script", REPO / "benchmarks"
                                                  / "cube.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.PARAMS == cube.PARAMS and script.L == cube.L
    for n, (wall, its) in script.FEBIO.items():
        assert cube.FEBIO[n]["wall_s"] == wall and cube.FEBIO[n]["newton_iterations"] == its


def test_module_entry_point_refuses_unknown_case(tmp_path):
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "lambdamuscle.bench", "--case", "cube-99",
                           "--json", str(tmp_path / "x.json")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 1
    assert "cube-99" in proc.stderr and "known cases: cube-3, cube-10" in proc.stderr
