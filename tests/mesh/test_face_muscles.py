"""The face-muscle reader (node file + ANSYS fibre macro), the muscles' cell sets and fibre
directions, names, sides and unions, and the errors and warnings on bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from tests.shared_data import require_badin

from lambdamuscle.mesh.face_muscles import (
    FACE_MUSCLE_NAMES,
    MACRO_FILE,
    NODE_FILE,
    FaceMuscleError,
    FaceMuscleWarning,
    add_face_muscle_sets,
    read_face_muscles,
    read_fibre_macro,
    side_muscles_named,
    union_cell_set,
)
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.mesh.polyline_cells import (
    PolylineFibres,
    cells_near_polylines,
    distance_to_boundary,
    locate_points,
)

# the per-side fibres and vertices of the Badin data (the macro's table; DLI's commented
# fibre through 114181 left out, MAS absent)
FIBRES = {"DAO": (7, 5), "BUC": (6, 6), "DLI": (6, 5), "MENT": (5, 6), "OOM": (8, 7),
          "OOP": (9, 7), "LLSAN": (9, 7), "LAO": (6,), "RIS": (6,), "ZYG": (8,), "LLS": (8,)}


def test_badin_muscles_counts_sides_and_mirror():
    fm = read_face_muscles(require_badin())
    assert fm.muscles == [m for m in FACE_MUSCLE_NAMES if m != "MAS"]
    assert len(fm.names) == 22
    assert set(fm.absent) == {"MAS"} and "114061" in fm.absent["MAS"]
    for m, counts in FIBRES.items():
        for side in ("left", "right"):
            assert tuple(len(p) for p in fm.fibres[f"{m}_{side}"]) == counts
    assert sum(len(p) for n in fm.names if n.endswith("left") for p in fm.fibres[n]) == 121
    # the commented-out fibre (3,2 from 114181) stays out; its replacement starts at 114182
    assert all(114181 not in ids for n in fm.names for ids in fm.node_ids[n])
    assert fm.node_ids["DLI_left"][1][0] == 114182
    # y < 0 is the subject's left; the right side is the mirror image
    for m in fm.muscles:
        left = np.vstack(fm.fibres[f"{m}_left"])
        right = np.vstack(fm.fibres[f"{m}_right"])
        assert np.all(left[:, 1] <= 1e-4) and np.all(right[:, 1] >= -1e-4)
        want = left * [1.0, -1.0, 1.0]
        mid = np.abs(left[:, 1]) < 1e-4     # midline vertices are shared, not mirrored
        want[mid] = left[mid]
        np.testing.assert_array_equal(right, want)
    # OOP closes at the midline points 134227 / 134228 (y = 0), shared by both sides
    assert fm.node_ids["OOP_left"][0][0] == 134227 and fm.fibres["OOP_right"][0][0, 1] == 0.0
    assert 0.03 < fm.length("RIS_left") < 0.08


def test_names_sides_and_unions():
    fm = read_face_muscles(require_badin())
    assert fm.resolve("RIS") == ["RIS_left", "RIS_right"]
    assert fm.resolve("RIS_left") == ["RIS_left"]
    assert fm.resolve("OOP+MENT") == ["OOP_left", "OOP_right", "MENT_left", "MENT_right"]
    assert fm.resolve(["OOP_left", "MENT"]) == ["OOP_left", "MENT_left", "MENT_right"]
    assert len(fm.polylines("OOP+MENT")) == 8
    with pytest.raises(FaceMuscleError, match=r"unknown muscle 'RISS' \(did you mean 'RIS'"):
        fm.resolve("RISS")
    with pytest.raises(FaceMuscleError, match="allowed: DAO, BUC"):
        fm.resolve("nose")
    with pytest.raises(FaceMuscleError, match="'MAS' is not in this data"):
        fm.resolve("MAS")
    with pytest.raises(FaceMuscleError, match="empty name"):
        fm.resolve("OOP+")


# ------------------------------------------------------------------ malformed input
NODES = """114011 0.07 -0.02 0.06
114012 0.08 -0.03 0.07
114013 0.09 -0.03 0.08
"""
MACRO = """nb_muscles = 12
ACTIV(10) = RIS   ! Risorius
FIBER(10,1,1)= 114011   ! first
FIBER(10,1,2)= 114012
!FIBER(10,1,3)= 999999
FIBER(10,1,3)= 114013
"""


def _write(tmp_path, nodes=NODES, macro=MACRO):
    (tmp_path / NODE_FILE).write_text(nodes)
    (tmp_path / MACRO_FILE).write_text(macro)
    return tmp_path


def test_small_files_read(tmp_path):
    fm = read_face_muscles(_write(tmp_path))
    assert fm.names == ["RIS_left", "RIS_right"]
    assert fm.node_ids["RIS_left"] == [(114011, 114012, 114013)]  # the commented line is out
    np.testing.assert_allclose(fm.fibres["RIS_right"][0][:, 1], [0.02, 0.03, 0.03])


@pytest.mark.parametrize("nodes, macro, match", [
    (NODES + "114014 0.1 nan 0.1\n", MACRO, r"line 4: node 114014 has non-finite"),
    (NODES + "114014 0.1 0.1\n", MACRO, r"line 4: .*expected 'id x y z' \(4 values\), got 3"),
    (NODES + "11401x 0.1 0.1 0.1\n", MACRO, r"line 4: node id '11401x' is not an integer"),
    (NODES + "114011 0.1 0.1 0.1\n", MACRO, r"line 4: node id 114011 appears twice"),
    (NODES, MACRO + "FIBER(10,1,4)= 114099\n", r"line 7: FIBER\(10,1,4\) = 114099: unknown "
                                              r"node id"),
    (NODES, MACRO + "FIBER(10,2,1)= 114011\n", r"line 7: fibre FIBER\(10,2,k\) of RIS has 1 "
                                              r"node; a fibre needs at least 2"),
    (NODES, MACRO + "FIBER(10,1,1)= 114013\n", r"line 7: FIBER\(10,1,1\) is given twice"),
    (NODES, MACRO + "FIBER(10,1,5)= 114013\n", r"lacks vertex k = 4"),
    (NODES, MACRO + "FIBER(10,1 4)= 114013\n", r"line 7: .*expected 'FIBER\(muscle, fibre, k\)"),
    (NODES, MACRO + "FIBER(10,1,4)= abc\n", r"line 7: node id 'abc' is not an integer"),
    (NODES, MACRO + "FIBER(3,1,1)= 114011\nFIBER(3,1,2)= 114012\n",
     r"line 7: muscle number 3 has no name"),
    (NODES, MACRO.replace("= RIS", "= RISS"), r"line 2: ACTIV\(10\) = 'RISS': unknown muscle "
                                              r"\(did you mean 'RIS'"),
    (NODES, "ACTIV(10) = RIS\n", r"no FIBER\(muscle, fibre, k\) = node lines"),
    ("", MACRO, r"no muscle nodes"),
])
def test_malformed_input_names_file_line_value(tmp_path, nodes, macro, match):
    _write(tmp_path, nodes, macro)
    with pytest.raises(FaceMuscleError, match=match) as info:
        read_face_muscles(tmp_path)
    assert str(tmp_path) in str(info.value)


def test_missing_and_oversized_files(tmp_path):
    with pytest.raises(FaceMuscleError, match="cannot be read"):
        read_face_muscles(tmp_path)
    big = tmp_path / "big.mac"
    with open(big, "wb") as f:
        f.truncate(17 * 2**20)
    with pytest.raises(FaceMuscleError, match="more than the 16777216 allowed"):
        read_fibre_macro(big)


def test_a_muscle_without_nodes_is_absent(tmp_path):
    macro = MACRO.replace("nb_muscles = 12", "ACTIV(5) = MAS\nFIBER(5,1,1)= 114061\n"
                          "FIBER(5,1,2)= 114062")
    fm = read_face_muscles(_write(tmp_path, macro=macro))
    assert fm.muscles == ["RIS"] and "114061...114062" in fm.absent["MAS"]


# ------------------------------------------------------------------ cells and fibres
def _box():
    return box_mesh(4e-3, 4e-3, 4e-3, 4, 4, 4)  # 1 mm cells


def test_cells_a_straight_fibre_passes_through():
    md = _box()
    line = np.array([[0.5e-3, 0.5e-3, 0.5e-3], [3.5e-3, 0.5e-3, 0.5e-3]])
    cells, through = cells_near_polylines(md, [line], radius=0.0)
    c = md.cell_centroids()[cells]
    assert len(cells) == 4 and np.allclose(c[:, 1:], 0.5e-3)
    np.testing.assert_array_equal(cells, through)
    # radius 1.0 mm: the centroids at distance 0 and 1 mm of the line (the row and its 2
    # face neighbours in y and z); at 1.5 mm the diagonal row (sqrt 2 mm) too
    assert len(cells_near_polylines(md, [line], radius=1.0e-3)[0]) == 4 * 3
    assert len(cells_near_polylines(md, [line], radius=1.5e-3)[0]) == 4 * 4


def test_polyline_fibres_nearest_segment_and_layouts():
    f = PolylineFibres([np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 2.0, 0]])])
    x = np.array([[0.3, -0.1, 0.0], [1.2, 1.5, 0.0]])
    np.testing.assert_allclose(f(x), [[1, 0, 0], [0, 1, 0]])
    np.testing.assert_allclose(f(x.T.copy()), [[1, 0, 0], [0, 1, 0]])  # (3, n)
    np.testing.assert_allclose(f.distance(x), [0.1, 0.2])


def test_locate_and_distance_to_boundary():
    md = _box()
    x = np.array([[1.5e-3, 2.5e-3, 0.5e-3], [5.0e-3, 2e-3, 2e-3], [2e-3, 2e-3, -0.3e-3]])
    loc = locate_points(md, x)
    assert loc[0] >= 0 and np.allclose(md.cell_centroids()[loc[0]], x[0])
    assert list(loc[1:]) == [-1, -1]
    np.testing.assert_allclose(distance_to_boundary(md, x[1:]), [1.0e-3, 0.3e-3], rtol=1e-12)


def test_vertices_outside_warn_with_muscle_node_and_distance(tmp_path, caplog):
    nodes = ("114011 0.5e-3 -1.5e-3 2e-3\n114012 2e-3 -1.5e-3 2e-3\n"
             "114013 4.5e-3 -1.5e-3 2e-3\n")
    fm = read_face_muscles(_write(tmp_path, nodes=nodes))
    md = box_mesh(4e-3, 4e-3, 4e-3, 4, 4, 4, origin=(0.0, -3e-3, 0.0))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report = add_face_muscle_sets(md, fm, radius=0.0)
    # one short warning, no log line besides it
    texts = [str(w.message) for w in caught if issubclass(w.category, FaceMuscleWarning)]
    assert texts == ["face muscles: fibre vertices outside the mesh: RIS_left 1 of 3 (up to "
                     "0.50 mm, node 114013); RIS_right 3 of 3 (up to 0.71 mm, node 114013)"]
    # (0.71 mm = the corner distance hypot(0.5, 0.5) mm of the vertex at x = 4.5, y = 1.5 mm)
    assert caplog.text == ""
    assert report["RIS_left"]["outside"] == [(114013, pytest.approx(0.5e-3))]
    assert report["RIS_left"]["cells"] == 4  # x from 0.5 to 4 mm: the 4 cells of its row
    # the mirrored right fibre (y = +1.5 mm) lies outside the box (y < 1 mm) altogether
    assert report["RIS_right"]["cells"] == 0
    np.testing.assert_array_equal(md.cell_sets["RIS"], md.cell_sets["RIS_left"])
    assert len(md.set_polylines["RIS"]) == 2


def test_badin_sets_counts_and_unions():
    from lambdamuscle.models.badin_face import load_badin_face

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        face = load_badin_face(require_badin())
    md, rep = face.mesh, face.muscle_report
    outside = [str(w.message) for w in caught if issubclass(w.category, FaceMuscleWarning)]
    assert len(outside) == 1 and "BUC_left 7 of 12 (up to 4.05 mm, node 114021)" in outside[0]
    assert len(rep) == 22
    for m in face.muscles.muscles:
        left, right = md.cell_sets[f"{m}_left"], md.cell_sets[f"{m}_right"]
        assert len(left) > 0 and len(right) > 0
        assert abs(len(left) - len(right)) <= 3   # the mesh is nearly symmetric
        np.testing.assert_array_equal(md.cell_sets[m], np.union1d(left, right))
        assert rep[f"{m}_left"]["through"] <= rep[f"{m}_left"]["cells"]
        y = md.cell_centroids()[left, 1]
        assert np.mean(y) < 0 and np.mean(y < 0) > 0.5
    # the counts at the default radius (4 mm), recorded in the report
    assert (rep["RIS_left"]["cells"], rep["OOP_left"]["cells"]) == (40, 66)
    cells, lines = union_cell_set(md, "OOP+MENT")
    np.testing.assert_array_equal(cells, np.union1d(md.cell_sets["OOP"], md.cell_sets["MENT"]))
    assert len(lines) == 8 and "OOP+MENT" in md.cell_sets
    # the rings by their own names, with their centroid loop as fibre
    cells, lines = union_cell_set(md, "7M")
    np.testing.assert_array_equal(cells, md.cell_sets["oop_7M"])
    assert len(lines) == 1 and np.allclose(lines[0][0], lines[0][-1])  # closed
    with pytest.raises(FaceMuscleError, match=r"unknown muscle or cell set 'RISS' \(did you "
                                              r"mean 'RIS'"):
        union_cell_set(md, "RISS")
    # the Python way to a muscle's fibre field: lm.muscle_fibres (adds "6S+DLI" to the sets)
    import lambdamuscle as lm

    f = lm.muscle_fibres(md, "6S+DLI")
    assert "6S+DLI" in md.cell_sets and len(f.polylines) == 1 + 4
    with pytest.raises(FaceMuscleError, match="'tissue' has no fibre polylines"):
        lm.muscle_fibres(md, "tissue")


def test_only_the_named_muscles_are_built_and_warned_about(tmp_path):
    nodes = ("114011 0.5e-3 -1.5e-3 2e-3\n114012 2e-3 -1.5e-3 2e-3\n"
             "114013 4.5e-3 -1.5e-3 2e-3\n")
    fm = read_face_muscles(_write(tmp_path, nodes=nodes))
    md = box_mesh(4e-3, 4e-3, 4e-3, 4, 4, 4, origin=(0.0, -3e-3, 0.0))
    md.cell_sets["oop_7M"] = np.arange(3)
    assert side_muscles_named(fm, ["RIS"]) == ["RIS_left", "RIS_right"]
    assert side_muscles_named(fm, ["tissue+RIS_left", "7M"], md) is None  # tissue unknown
    md.cell_sets["tissue"] = np.arange(3, 6)
    assert side_muscles_named(fm, ["tissue+RIS_left", "7M"], md) == ["RIS_left"]
    assert side_muscles_named(fm, ["RISS"], md) is None  # misspelt: all, for its error
    assert side_muscles_named(fm, ["RIS+"], md) is None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report = add_face_muscle_sets(md, fm, radius=0.0, only=["tissue", "7M"])
    assert report == {} and "RIS_left" not in md.cell_sets and "RIS" not in md.cell_sets
    assert not [w for w in caught if issubclass(w.category, FaceMuscleWarning)]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report = add_face_muscle_sets(md, fm, radius=0.0, only=["RIS_left"])
    assert list(report) == ["RIS_left"] and "RIS_right" not in md.cell_sets
    np.testing.assert_array_equal(md.cell_sets["RIS"], md.cell_sets["RIS_left"])
    texts = [str(w.message) for w in caught if issubclass(w.category, FaceMuscleWarning)]
    assert len(texts) == 1 and "RIS_left 1 of 3" in texts[0] and "RIS_right" not in texts[0]


def test_the_warning_is_given_on_rank_0_only(tmp_path, monkeypatch):
    from lambdamuscle.mesh import face_muscles

    nodes = "114011 0.5e-3 -1.5e-3 2e-3\n114012 2e-3 -1.5e-3 2e-3\n114013 4.5e-3 -1.5e-3 2e-3\n"
    fm = read_face_muscles(_write(tmp_path, nodes=nodes))
    md = box_mesh(4e-3, 4e-3, 4e-3, 4, 4, 4, origin=(0.0, -3e-3, 0.0))
    monkeypatch.setattr(face_muscles, "_on_first_rank", lambda: False)  # as on rank 1
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report = add_face_muscle_sets(md, fm, radius=0.0)
    assert report["RIS_left"]["outside"]  # still in the report
    assert not [w for w in caught if issubclass(w.category, FaceMuscleWarning)]
