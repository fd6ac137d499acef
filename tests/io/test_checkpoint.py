"""Checkpoints: exact round trips of state trees, atomic writes (a crash mid-write leaves the
previous checkpoint intact and no partial file), pruning, per-rank files, and the full state
of a dynamic problem with a delayed muscle restored so that the next steps repeat exactly."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lambdamuscle.fem.boundary import Dirichlet, fixed
from lambdamuscle.fem.dynamics import Dynamics
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.io import checkpoint as ck
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.muscle.fe_muscle import Muscle
from lambdamuscle.muscle.params import DFMParams
from lambdamuscle.solvers.stepping import StepControl, run_steps


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape and \
            np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    if isinstance(a, float):
        return isinstance(b, float) and (a == b or (a != a and b != b)) and \
            np.signbit(a) == np.signbit(b)
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k])
                                                                     for k in a)
    if isinstance(a, list | tuple):
        return type(a) is type(b) and len(a) == len(b) and all(map(_same, a, b))
    return type(a) is type(b) and a == b


arrays = st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=8).map(np.array),
    st.lists(st.integers(-2**40, 2**40), max_size=8).map(lambda v: np.array(v, dtype=np.int64)),
    st.lists(st.booleans(), min_size=1, max_size=4).map(np.array),
)
leaves = st.one_of(arrays, st.floats(allow_nan=True, allow_infinity=True), st.integers(-9, 9),
                   st.booleans(), st.none(), st.text(max_size=8))
trees = st.recursive(leaves, lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.lists(inner, max_size=3).map(tuple),
    st.dictionaries(st.text(max_size=5), inner, max_size=3)), max_leaves=12)


@settings(max_examples=300, deadline=None)
@given(trees)
def test_state_trees_round_trip_exactly(tree):
    """flatten -> npz (as in the files, no pickles) -> unflatten gives the same tree."""
    meta, arrays = ck.flatten_state(tree)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as data:
        back = {k: data[k] for k in data.files}
    assert _same(tree, ck.unflatten_state(json.loads(json.dumps(meta)), back))


def test_file_round_trip(tmp_path):
    tree = {"w": np.linspace(0, 1, 5), "held": [(np.ones(2), 0.5, True, None), {"t": "x"}]}
    ck.write_checkpoint(tmp_path, 3, 0.1, tree, {"dt_next": 0.25})
    got = ck.read_checkpoint(tmp_path)
    assert _same(tree, got.state)
    assert got.step == 3 and got.time == 0.1 and got.meta == {"dt_next": 0.25}


def test_times_are_exact(tmp_path):
    t = 0.1 + 0.2  # not representable in short decimal
    ck.write_checkpoint(tmp_path, 1, t, (np.zeros(2), [-0.0, 1e-300]))
    got = ck.read_checkpoint(tmp_path)
    assert got.time == t and np.signbit(got.state[1][0])


def test_unsupported_state_is_refused(tmp_path):
    with pytest.raises(ck.CheckpointError, match="cannot checkpoint a set"):
        ck.write_checkpoint(tmp_path, 1, 0.0, {"a": {1, 2}})
    with pytest.raises(ck.CheckpointError, match="string keys"):
        ck.write_checkpoint(tmp_path, 1, 0.0, {1: 2})


def test_crash_while_writing_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    ck.write_checkpoint(tmp_path, 1, 0.5, [np.arange(3.0)])

    def crash(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", crash)
    with pytest.raises(OSError, match="disk full"):
        ck.write_checkpoint(tmp_path, 2, 1.0, [np.arange(3.0) + 1])
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ckpt_000001.npz", "latest.json"]
    got = ck.read_checkpoint(tmp_path)
    assert got.step == 1 and np.array_equal(got.state[0], np.arange(3.0))


def test_latest_is_written_after_the_data(tmp_path, monkeypatch):
    """A crash between the data file and latest.json leaves latest.json at the previous one."""
    ck.write_checkpoint(tmp_path, 1, 0.5, [1.0])
    real = ck.atomic_write_text

    def crash(path, text):
        raise KeyboardInterrupt

    monkeypatch.setattr(ck, "atomic_write_text", crash)
    with pytest.raises(KeyboardInterrupt):
        ck.write_checkpoint(tmp_path, 2, 1.0, [2.0])
    monkeypatch.setattr(ck, "atomic_write_text", real)
    assert ck.read_checkpoint(tmp_path).state == [1.0]
    assert ck.read_checkpoint(tmp_path, step=2).state == [2.0]  # complete, just not latest


def test_pruning_keeps_the_newest(tmp_path):
    for s in range(1, 6):
        ck.write_checkpoint(tmp_path, s, 0.1 * s, [float(s)], keep=2)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["ckpt_000004.npz", "ckpt_000005.npz", "latest.json"]
    info = json.loads((tmp_path / "latest.json").read_text())
    assert info["step"] == 5 and info["files"] == ["ckpt_000005.npz"]


class FakeComm:
    """Rank r of n, with no-op collectives (each 'rank' writes its own file in turn)."""

    def __init__(self, rank: int, size: int):
        self.rank, self.size = rank, size

    def Barrier(self):  # noqa: N802
        pass

    def allreduce(self, value, op=None):
        return value


def test_one_file_per_rank(tmp_path):
    for r in (1, 0):  # rank 0 last: it writes latest.json
        ck.write_checkpoint(tmp_path, 7, 0.7, {"rank": r, "w": np.full(3, r)},
                            comm=FakeComm(r, 2))
    info = ck.latest_checkpoint(tmp_path)
    assert info["ranks"] == 2
    assert info["files"] == ["ckpt_000007.rank0of2.npz", "ckpt_000007.rank1of2.npz"]
    for r in (0, 1):
        got = ck.read_checkpoint(tmp_path, comm=FakeComm(r, 2))
        assert got.state["rank"] == r and np.array_equal(got.state["w"], np.full(3, r))
    with pytest.raises(ck.CheckpointError, match="written by 2 MPI rank"):
        ck.read_checkpoint(tmp_path)


def test_damaged_files_are_reported(tmp_path):
    ck.write_checkpoint(tmp_path, 1, 0.0, [1.0])
    (tmp_path / "ckpt_000001.npz").write_bytes(b"PK\x03\x04garbage")
    with pytest.raises(ck.CheckpointError, match="unreadable"):
        ck.read_checkpoint(tmp_path)
    (tmp_path / "latest.json").write_text("{")
    with pytest.raises(ck.CheckpointError, match="unreadable"):
        ck.latest_checkpoint(tmp_path)
    assert ck.latest_checkpoint(tmp_path / "none") is None


# ------------------------------------------------------------------------------ real state
def _problem():
    md = box_mesh(0.004, 0.001, 0.001, 4, 1, 1)
    md.cell_sets["muscle"] = md.cell_sets.pop("all")
    fm = create_fe_mesh(md)
    law = make_material("neo-hookean", mu=1e3, kappa=1e6)
    dfm = DFMParams(sigma_max=1e4, k=3.0, delay=0.004, reflex_damping=0.002, tau=0.003,
                    lambda_star=[(0.0, 1.0), (0.02, 0.9)])
    return SolidProblem(fm, [MaterialRegion("muscle", law)], fibres=(1.0, 0.0, 0.0),
                        dirichlet=[*fixed("xmin"), Dirichlet("xmax", 0, lambda t: 2e-4 * t)],
                        muscles=[Muscle("m", "muscle", dfm)],
                        dynamics=Dynamics(1000.0, scheme="generalized-alpha",
                                          rayleigh_alpha=5.0))


def test_problem_state_resumes_exactly(tmp_path):
    """Run 6 steps, checkpoint, 6 more; restore a fresh problem from the file, 6 more: the
    same solution, velocities and muscle histories bit for bit."""
    a = _problem()
    run_steps(a, StepControl(t_end=0.012, dt=0.002, dt_max=0.002))
    ck.write_checkpoint(tmp_path, 6, a.time, a.save_state())
    run_steps(a, StepControl(t_start=0.012, t_end=0.024, dt=0.002, dt_max=0.002))

    b = _problem()
    b.build()
    got = ck.read_checkpoint(tmp_path)
    b.restore_state(got.state)
    b.set_time(got.time)
    run_steps(b, StepControl(t_start=got.time, t_end=0.024, dt=0.002, dt_max=0.002))
    assert np.abs(a.w.x.array).max() > 1e-6
    np.testing.assert_array_equal(a.w.x.array, b.w.x.array)
    assert _same(a.save_state(), b.save_state())


# ------------------------------------------------------------------------------ damage
def test_a_damaged_latest_falls_back_to_the_newest_intact_one(tmp_path):
    for step in (2, 4, 6):
        ck.write_checkpoint(tmp_path, step, 0.1 * step, [float(step)], keep=3)
    (tmp_path / "ckpt_000006.npz").write_bytes(b"PK\x03\x04garbage")
    got = ck.read_checkpoint(tmp_path)
    assert got.step == 4 and got.state == [4.0]
    assert "ckpt_000006.npz: unreadable" in got.note and "resuming from step 4" in got.note
    (tmp_path / "latest.json").write_text("{")  # latest.json itself damaged too
    got = ck.read_checkpoint(tmp_path)
    assert got.step == 4 and "latest.json: unreadable" in got.note
    for step in (2, 4):
        (tmp_path / f"ckpt_{step:06d}.npz").write_bytes(b"")
    with pytest.raises(ck.CheckpointError, match="no intact checkpoint") as info:
        ck.read_checkpoint(tmp_path)
    for step in (2, 4, 6):
        assert f"ckpt_{step:06d}.npz" in str(info.value)


def test_an_intact_latest_has_no_note(tmp_path):
    ck.write_checkpoint(tmp_path, 3, 0.3, [1.0])
    assert ck.read_checkpoint(tmp_path).note == ""


def _rewrite_header(path, header):
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["__header__"] = np.array(json.dumps(header))
    np.savez(path, **arrays)


@pytest.mark.parametrize("header, fragment", [
    ([1, 2, 3], "the header is not a table"),
    ({"format": 1, "step": "x", "rank": 0, "ranks": 1, "time": "0x0p+0", "tree": {}},
     "header step = 'x'"),
    ({"format": 1, "step": 1, "rank": 0, "ranks": 1, "time": "soon", "tree": {}},
     "header time = 'soon'"),
    ({"format": 1, "step": 1, "rank": 0, "ranks": 1, "time": "0x0p+0", "tree": {},
      "meta": [1]}, "meta is not a table"),
    ({"format": 1, "step": 1, "rank": 0, "ranks": 1, "time": "0x0p+0"}, "no state tree"),
    ({"format": 2}, "format 2"),
])
def test_headers_are_validated_naming_the_file(tmp_path, header, fragment):
    path = ck.write_checkpoint(tmp_path, 1, 0.0, [1.0])
    _rewrite_header(path, header)
    with pytest.raises(ck.CheckpointError) as info:
        ck.read_checkpoint(tmp_path, step=1)
    assert str(path) in str(info.value) and fragment in str(info.value)


def test_checkpoint_files_must_be_regular(tmp_path):
    ck.write_checkpoint(tmp_path, 1, 0.0, [1.0])
    (tmp_path / "ckpt_000001.npz").unlink()
    (tmp_path / "ckpt_000001.npz").symlink_to("/dev/zero")
    with pytest.raises(ck.CheckpointError, match="not a regular file"):
        ck.read_checkpoint(tmp_path)
    (tmp_path / "latest.json").unlink()
    (tmp_path / "latest.json").mkdir()
    with pytest.raises(ck.CheckpointError, match="latest.json: not a regular file"):
        ck.latest_checkpoint(tmp_path)


def test_stale_temporaries_are_cleaned(tmp_path):
    ck.write_checkpoint(tmp_path, 1, 0.0, [1.0])
    stale = [tmp_path / ".latest.json.abc123.tmp", tmp_path / ".ckpt_000002.npz.xyz.tmp"]
    for f in stale:
        f.write_text("half")
    ck.write_checkpoint(tmp_path, 2, 0.1, [2.0])  # a write prunes them
    assert not any(f.exists() for f in stale)
    stale[0].write_text("half")
    assert ck.clean_temporaries(tmp_path) == [stale[0]]
