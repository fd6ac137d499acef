"""Fuzzing the model-file parser and the mesh readers: whatever the input, the only error is a
ModelFileError (one clear line naming the file), and nothing hangs."""

from __future__ import annotations

import copy
import time
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from modelfile_helpers import BASE

from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.mesh.writers import write_mesh
from lambdamuscle.modelfile import ModelFileError, build_mesh, model_from_dict
from lambdamuscle.modelfile.loader import parse_toml_text

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")  # overflow in wild meshes

FAST = settings(max_examples=300, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
HEAVY = settings(max_examples=3000, deadline=None,
                 suppress_health_check=[HealthCheck.too_slow,
                                        HealthCheck.function_scoped_fixture])
BASE_DICT = tomllib.loads(BASE)

#: strings the parser knows, so that mutations reach deep into the checks
WORDS = ["box", "fusiform", "tetra", "hexahedron", "neo-hookean", "mooney-rivlin", "blemker",
         "trans-iso-mooney-rivlin", "dfm", "hill", "fixed", "displacement", "nodal-force",
         "traction", "pressure", "dynamic", "quasi-static", "newmark", "backward-euler",
         "mesh", "ring", "xyz", "x", "wall", "tip", "left_half", "right_half", "all",
         "x < 0.002", "x > 1 and", "10 ms", "2.5 kPa", "30 mm", "-1 Pa", "agonist",
         "excitation", "activation", "log", "quadratic", "hill", "none", "abc", "", "nan"]
KEYS = ["mu", "kappa", "k", "c", "l0", "delay", "sigma_max", "smax", "where", "ids", "file",
        "all", "exclude", "constant", "ring", "r", "role", "type", "node_set", "cell_set",
        "value", "component", "components", "law", "parameters", "command", "fibres", "dt",
        "t_end", "nx", "lx", "generator", "density", "scale", "junk"]

scalars = st.one_of(
    st.integers(-3, 40), st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([0.0, -1.0, 1e-9, 1e30, 0.004]), st.booleans(), st.sampled_from(WORDS),
    st.text(max_size=12))
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.sampled_from(KEYS), inner, max_size=3)),
    max_leaves=8)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


ALL_PATHS = [p for p in _paths(BASE_DICT) if p]


def _mutate(raw: dict, ops) -> dict:
    raw = copy.deepcopy(raw)
    for kind, pick, value, key in ops:
        paths = [p for p in _paths(raw) if p]
        if not paths:
            break
        path = paths[pick % len(paths)]
        node = raw
        for k in path[:-1]:
            node = node[k]
        last = path[-1]
        if kind == "set":
            node[last] = value
        elif kind == "delete":
            del node[last]
        elif kind == "add" and isinstance(node[last], dict):
            node[last][key] = value
        elif kind == "add" and isinstance(node[last], list):
            node[last].append(value)
    return raw


ops = st.lists(st.tuples(st.sampled_from(["set", "set", "delete", "add"]),
                         st.integers(0, 10_000), values, st.sampled_from(KEYS)),
               min_size=1, max_size=3)


def _check(raw: dict, file="fuzz.toml", mesh: bool = True) -> None:
    t0 = time.perf_counter()
    try:
        model = model_from_dict(raw, file)
        if mesh:
            build_mesh(model)
    except ModelFileError as exc:
        text = str(exc)
        assert "\n" not in text and text.startswith(str(file)), text
    assert time.perf_counter() - t0 < 10.0


@FAST
@given(ops)
def test_fuzz_model_mutations(tmp_path, o):
    _check(_mutate(BASE_DICT, o), tmp_path / "fuzz.toml")


@FAST
@given(st.dictionaries(st.sampled_from(["mesh", "materials", "muscles", "boundary",
                                        "analysis", "output", "title", "junk"]),
                       values, max_size=6))
def test_fuzz_model_structure(tmp_path, raw):
    _check(raw, tmp_path / "fuzz.toml")


@FAST
@given(st.text(max_size=300))
def test_fuzz_toml_text(text):
    try:
        raw = parse_toml_text(text, "fuzz.toml")
    except ModelFileError as exc:
        assert "fuzz.toml: invalid TOML" in str(exc)
        return
    _check(raw, mesh=False)


@FAST
@given(st.lists(st.sampled_from(BASE.splitlines(keepends=True)), max_size=60).map("".join))
def test_fuzz_toml_lines(tmp_path, text):
    """Shuffled lines of a valid model: broken tables, keys in the wrong sections..."""
    try:
        raw = parse_toml_text(text, "fuzz.toml")
    except ModelFileError:
        return
    _check(raw, tmp_path / "fuzz.toml")


@pytest.mark.slow
@HEAVY
@given(ops)
def test_fuzz_model_mutations_heavy(tmp_path, o):
    _check(_mutate(BASE_DICT, o), tmp_path / "fuzz.toml")


# ------------------------------------------------------------------------------ mesh readers
def _mesh_model(tmp_path, name: str) -> dict:
    raw = copy.deepcopy(BASE_DICT)
    raw["mesh"] = {"file": name}
    raw["mesh"]["node_sets"] = {"wall": {"where": "x < 1e-9"}, "tip": {"all": True}}
    raw["mesh"]["cell_sets"] = {"left_half": {"where": "x < 0.002"},
                                "right_half": {"all": True, "exclude": ["left_half"]}}
    return raw


@pytest.fixture(scope="module")
def samples(tmp_path_factory):
    """Valid files of each format, for byte-level mutations."""
    d = tmp_path_factory.mktemp("meshes")
    md = box_mesh(0.004, 0.001, 0.001, 2, 1, 1)
    out = {}
    for ext in ("vtu", "vtk", "msh", "inp"):
        try:
            write_mesh(md, d / f"box.{ext}")
        except Exception:  # noqa: BLE001  (a format this meshio cannot write)
            continue
        out[ext] = (d / f"box.{ext}").read_bytes()
    node = "".join(f"{i + 1:8d}{p[0]:20.12E}{p[1]:20.12E}{p[2]:20.12E}\n"
                   for i, p in enumerate(md.points))
    elem = "".join(" ".join(str(v + 1) for v in c) + "      1      1      1      1      0"
                   f"  {k + 1:6d}\n" for k, c in enumerate(md.cells))
    out["node"] = (node.encode(), elem.encode())
    return out


def _flip(data: bytes, edits) -> bytes:
    b = bytearray(data)
    for pos, val, cut in edits:
        if not b:
            break
        i = pos % len(b)
        if cut:
            del b[i: i + val % 16 + 1]
        else:
            b[i] = val % 256
    return bytes(b)


edits = st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255), st.booleans()),
                 min_size=1, max_size=6)


@FAST
@given(st.sampled_from(["vtu", "vtk", "msh", "inp"]), edits)
def test_fuzz_meshio_files(tmp_path, samples, ext, e):
    if ext not in samples:
        return
    name = f"m.{ext}"
    data = _flip(samples[ext], e)
    (tmp_path / name).write_bytes(data)
    _check(_mesh_model(tmp_path, name), tmp_path / "fuzz.toml")


@FAST
@given(edits, edits)
def test_fuzz_ansys_files(tmp_path, samples, e1, e2):
    node, elem = samples["node"]
    (tmp_path / "m.node").write_bytes(_flip(node, e1))
    (tmp_path / "m.elem").write_bytes(_flip(elem, e2))
    _check(_mesh_model(tmp_path, "m.node"), tmp_path / "fuzz.toml")


@FAST
@given(st.binary(max_size=400), st.sampled_from(["vtu", "vtk", "msh", "node", "obj", "stl"]))
def test_fuzz_random_bytes(tmp_path, data, ext):
    (tmp_path / f"m.{ext}").write_bytes(data)
    if ext == "node":
        (tmp_path / "m.elem").write_bytes(data[::-1])
    _check(_mesh_model(tmp_path, f"m.{ext}"), tmp_path / "fuzz.toml")


def test_sample_files_are_valid(tmp_path, samples):
    """The unmutated samples build (so the fuzzing starts from valid meshes)."""
    for ext, data in samples.items():
        if ext == "node":
            (tmp_path / "m.node").write_bytes(data[0])
            (tmp_path / "m.elem").write_bytes(data[1])
            name = "m.node"
        else:
            name = f"m.{ext}"
            (tmp_path / name).write_bytes(data)
        md = build_mesh(model_from_dict(_mesh_model(tmp_path, name), tmp_path / "fuzz.toml"))
        assert md.num_cells == 2, ext
        assert np.isclose(md.points[:, 0].max(), 0.004)


@pytest.mark.slow
@HEAVY
@given(edits, edits)
def test_fuzz_ansys_files_heavy(tmp_path, samples, e1, e2):
    node, elem = samples["node"]
    (tmp_path / "m.node").write_bytes(_flip(node, e1))
    (tmp_path / "m.elem").write_bytes(_flip(elem, e2))
    _check(_mesh_model(tmp_path, "m.node"), tmp_path / "fuzz.toml")
