"""Every script in examples/python/ is documentation that must run: each is run here as a
user runs it (a fresh Python process; the parallel one under mpiexec on 2 ranks)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((REPO / "examples" / "python").glob("[0-9][0-9]_*.py"))
#: extra command-line arguments (short runs of the long demos)
ARGS = {"04_lips_protrusion.py": ["0.05"]}
#: scripts that write files take an output folder (a temporary one here)
OUT_ARG = {"07_inverse_trajectory.py", "08_face_muscles.py"}
#: files a script writes into its output folder, read back here (unless it was skipped)
WRITES = {"08_face_muscles.py": ["face_muscles.png"]}
#: what each script must print (a number where a number is computed)
EXPECT = {
    "01_box_muscle_dfm.py": r"tip displacement at t = 0\.30 s: -\d\.\d+ mm",
    "02_user_active_law.py": r"relative difference \d\.\de-1[0-9]",
    "03_antagonist_pair.py": r"junction x / L0: 3D 0\.04\d+, 1D twin 0\.050000",
    "04_lips_protrusion.py": r"hill: finished",
    "05_parallel.py": r"2 rank\(s\): \d+ Newton iterations, end force \d\.\d+ N",
    "06_inverse.py": r"6 mm: reached False, r = 0\.0500",
    "07_inverse_trajectory.py": r"hill: quasi-static inverse within",
    "08_face_muscles.py": r"RIS_left: \d+ cells|skipped: the Badin face data is not at",
}
MPI = {"05_parallel.py": 2}


def _run(script: Path, tmp: Path) -> subprocess.CompletedProcess:
    cmd = [sys.executable, str(script), *ARGS.get(script.name, [])]
    if script.name in OUT_ARG:
        cmd.append(str(tmp))
    ranks = MPI.get(script.name)
    if ranks:
        cmd = [str(Path(sys.executable).with_name("mpiexec")), "-n", str(ranks), *cmd]
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    return subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=REPO, env=env)


def test_every_example_is_listed():
    assert [p.name for p in EXAMPLES] == sorted(EXPECT), "add new examples to EXPECT"


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs(script, tmp_path):
    proc = _run(script, tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert re.search(EXPECT[script.name], proc.stdout), proc.stdout
    if "skipped:" not in proc.stdout:
        import imageio.v3 as iio

        for name in WRITES.get(script.name, []):
            image = iio.imread(tmp_path / name)
            assert image.ndim == 3 and min(image.shape[:2]) > 300, image.shape


def test_box_example_is_short():
    """The box-muscle example is at most 15 lines of code with one lambdamuscle import."""
    text = (REPO / "examples" / "python" / "01_box_muscle_dfm.py").read_text()
    code = text.split('"""', 2)[2]
    lines = [ln for ln in code.splitlines() if ln.strip() and not ln.strip().startswith("#")]
    assert len(lines) <= 15, lines
    assert [ln for ln in lines if "import" in ln] == ["import lambdamuscle as lm"]
