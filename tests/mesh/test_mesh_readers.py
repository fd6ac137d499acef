"""Readers: ANSYS .node/.elem, meshio round trips, id lists, error messages."""

import warnings

import meshio
import numpy as np
import pytest

from lambdamuscle.mesh import (
    MeshReadError,
    box_mesh,
    cell_set_from_ids,
    cell_volumes,
    jacobian_determinants,
    read_ansys,
    read_id_list,
    read_mesh,
    read_meshio,
    write_mesh,
)

# Two unit cubes side by side along x, as ANSYS would write them: node ids not contiguous,
# coordinates in mm, the fields of a negative coordinate touching the previous one. The
# element node order is the mirror of VTK's (as in the Badin face mesh), so both come out
# inverted and have to be flipped.
_XYZ = [(0, 0, 0), (1, 0, 0), (2, 0, 0), (0, 1, 0), (1, 1, 0), (2, 1, 0)]
_XYZ += [(x, y, -1.0) for x, y, _ in _XYZ]
NODE_IDS = [10 * (i + 1) for i in range(12)]


def _node_line(nid, x, y, z):
    return f"{nid:8d}" + "".join(f"{v:20.13E}" for v in (x, y, z))


def _write_ansys(tmp_path, node_lines=None, elem_lines=None):
    if node_lines is None:
        node_lines = [_node_line(n, *p) for n, p in zip(NODE_IDS, _XYZ, strict=True)]
    if elem_lines is None:
        # VTK hex of the first cube: bottom (z = -1) 6 7 10 9 -> mirrored: top/bottom swapped
        def ids(idx):
            return [NODE_IDS[i] for i in idx]

        e1 = ids([0, 1, 4, 3, 6, 7, 10, 9])  # z = 0 face first: inverted for VTK
        e2 = ids([1, 2, 5, 4, 7, 8, 11, 10])
        elem_lines = [
            "".join(f"{v:6d}" for v in [*e1, 1, 1, 1, 1, 0, 101]),
            "".join(f"{v:6d}" for v in [*e2, 2, 1, 1, 1, 0, 205]),
        ]
    nf, ef = tmp_path / "m.node", tmp_path / "m.elem"
    nf.write_text("\n".join(node_lines) + "\n")
    ef.write_text("\n".join(elem_lines) + "\n")
    return nf, ef


def test_touching_fields_are_split_by_width(tmp_path):
    line = _node_line(7, 0.057468671, -0.004089145, -12.5)
    assert "E-02-4.0891450000000E-03-1.2500000000000E+01" in line  # all three touch
    nodes = [_node_line(n, *p) for n, p in zip(NODE_IDS, _XYZ, strict=True)]
    assert "E+00-1.0" in nodes[6]
    nf, ef = _write_ansys(tmp_path, node_lines=nodes[:-1] + [line.replace("       7", "     120")])
    md = read_ansys(nf, ef, orient=False)
    np.testing.assert_allclose(md.points[:6], _XYZ[:6])
    np.testing.assert_allclose(md.points[6:11], _XYZ[6:11])
    np.testing.assert_allclose(md.points[11], [0.057468671, -0.004089145, -12.5])


def test_read_ansys_pair(tmp_path):
    nf, ef = _write_ansys(tmp_path)
    md = read_ansys(nf, ef, scale=1e-3)
    assert md.cell_type == "hexahedron" and md.num_cells == 2 and md.num_nodes == 12
    np.testing.assert_array_equal(md.node_ids, NODE_IDS)
    np.testing.assert_array_equal(md.cell_ids, [101, 205])
    assert jacobian_determinants(md.points, md.cells, "hexahedron").min() > 0
    assert cell_volumes(md.points, md.cells, "hexahedron").sum() == pytest.approx(2e-9)
    np.testing.assert_array_equal(md.cell_sets["mat1"], [0])  # MAT column -> sets
    np.testing.assert_array_equal(md.cell_sets["mat2"], [1])
    np.testing.assert_array_equal(cell_set_from_ids(md, [205]), [1])
    raw = read_ansys(nf, ef, orient=False)
    assert (jacobian_determinants(raw.points, raw.cells, "hexahedron") < 0).all()
    same = read_mesh(ef, scale=1e-3)  # dispatch finds the .node beside the .elem
    np.testing.assert_array_equal(same.cells, md.cells)


def test_ansys_malformed_node_line(tmp_path):
    lines = [_node_line(n, *p) for n, p in zip(NODE_IDS, _XYZ, strict=True)]
    lines[2] = "      30    0.1000000000000E+01   abc"
    nf, ef = _write_ansys(tmp_path, node_lines=lines)
    with pytest.raises(MeshReadError, match=r"m\.node, line 3: malformed node line"):
        read_ansys(nf, ef)


def test_ansys_malformed_elem_line(tmp_path):
    nf, ef = _write_ansys(tmp_path)
    text = ef.read_text().splitlines()
    ef.write_text(text[0] + "\n\n" + "    10    20    30    40     1     1\n")
    with pytest.raises(MeshReadError, match=r"m\.elem, line 3: malformed element line .*14"):
        read_ansys(nf, ef)


def test_ansys_unknown_node_id(tmp_path):
    nf, ef = _write_ansys(tmp_path)
    text = ef.read_text().splitlines()
    text[1] = text[1].replace("    20", "    25", 1)
    ef.write_text("\n".join(text) + "\n")
    with pytest.raises(MeshReadError, match=r"line 2: element 205 uses node id 25"):
        read_ansys(nf, ef)


def test_ansys_empty_and_missing_files(tmp_path):
    nf, ef = _write_ansys(tmp_path)
    ef.write_text("\n\n")
    with pytest.raises(MeshReadError, match=r"m\.elem: no elements \(empty file\)"):
        read_ansys(nf, ef)
    nf.write_text("")
    with pytest.raises(MeshReadError, match=r"m\.node: no nodes"):
        read_ansys(nf, ef)
    (tmp_path / "m.node").unlink()
    with pytest.raises(MeshReadError, match=r"m\.node is missing"):
        read_mesh(tmp_path / "m.elem")


def test_read_id_list(tmp_path):
    p = tmp_path / "ids.txt"
    p.write_text("3 4\t5\n\n6,7\n")
    np.testing.assert_array_equal(read_id_list(p), [3, 4, 5, 6, 7])
    np.testing.assert_array_equal(read_id_list(p, base=0), [4, 5, 6, 7, 8])
    p.write_text("3 4\n5 x6\n")
    with pytest.raises(MeshReadError, match=r"ids\.txt, line 2: 'x6' is not an integer"):
        read_id_list(p)
    p.write_text("0 1 2\n")
    with pytest.raises(MeshReadError, match="below the list's base 1"):
        read_id_list(p)


def _same_sets(a, b):
    assert sorted(a.cell_sets) == sorted(b.cell_sets)
    assert sorted(a.node_sets) == sorted(b.node_sets)
    for k in a.cell_sets:
        np.testing.assert_array_equal(a.cell_sets[k], b.cell_sets[k])
    for k in a.node_sets:
        np.testing.assert_array_equal(a.node_sets[k], b.node_sets[k])


@pytest.mark.parametrize("cell_type", ["hexahedron", "tetra", "tetra10"])
@pytest.mark.parametrize("suffix", [".vtu", ".msh"])
def test_meshio_round_trip(tmp_path, cell_type, suffix):
    md = box_mesh(0.2, 0.1, 0.3, 2, 2, 3, cell_type)
    md.cell_sets["front"] = np.flatnonzero(md.cell_centroids()[:, 0] < 0.1)  # overlaps "all"
    path = tmp_path / f"box{suffix}"
    write_mesh(md, path)
    if suffix == ".msh":
        assert path.read_bytes().startswith(b"$MeshFormat\n2.2")
    back = read_mesh(path)
    assert back.cell_type == cell_type
    np.testing.assert_allclose(back.points, md.points)
    np.testing.assert_array_equal(back.cells, md.cells)
    vol = cell_volumes(back.points, back.cells, cell_type).sum()
    assert vol == pytest.approx(0.2 * 0.1 * 0.3, rel=1e-12)
    _same_sets(md, back)


def test_meshio_scale_unused_nodes_and_point_sets(tmp_path):
    # a tet mesh with an unused node and a triangle facet group, written by meshio directly
    pts = np.array([[0, 0, 0], [9, 9, 9], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    mesh = meshio.Mesh(
        pts,
        [("triangle", [[0, 2, 3]]), ("tetra", [[0, 2, 3, 4]])],
        cell_data={"gmsh:physical": [np.array([7]), np.array([3])],
                   "gmsh:geometrical": [np.array([1]), np.array([1])]},
        field_data={"bottom": np.array([7, 2]), "muscle": np.array([3, 3])},
    )  # fmt: skip
    path = tmp_path / "t.msh"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        meshio.write(path, mesh, file_format="gmsh22")
    md = read_meshio(path, scale=1e-3)
    assert md.num_nodes == 4  # the unused node is dropped
    np.testing.assert_array_equal(md.node_ids, [1, 3, 4, 5])
    np.testing.assert_array_equal(md.cell_sets["muscle"], [0])
    np.testing.assert_array_equal(md.node_sets["bottom"], [0, 1, 2])
    assert cell_volumes(md.points, md.cells, "tetra").sum() == pytest.approx(1e-9 / 6)


def test_meshio_errors(tmp_path):
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0], [1, 1, 1]])
    mixed = meshio.Mesh(pts, [("tetra", [[0, 1, 2, 3]]), ("pyramid", [[0, 1, 2, 3, 4]])])
    hex_tet = box_mesh(1, 1, 1, 1, 1, 1)
    both = meshio.Mesh(hex_tet.points, [("hexahedron", hex_tet.cells), ("tetra", [[0, 1, 3, 4]])])
    flat = meshio.Mesh(pts, [("triangle", [[0, 1, 2]])])
    for name, m in (("mixed", mixed), ("both", both), ("flat", flat)):
        meshio.write(tmp_path / f"{name}.vtu", m)
    with pytest.raises(MeshReadError, match=r"mixed 3D cell types \['hexahedron', 'tetra'\]"):
        read_mesh(tmp_path / "both.vtu")
    md = read_meshio(tmp_path / "both.vtu", cell_type="tetra")  # pick one type explicitly
    assert md.num_cells == 1 and md.num_nodes == 4
    with pytest.raises(MeshReadError, match=r"unsupported 3D cell types \['pyramid'\]"):
        read_mesh(tmp_path / "mixed.vtu")
    with pytest.raises(MeshReadError, match=r"flat\.vtu: no 3D cells"):
        read_mesh(tmp_path / "flat.vtu")
    (tmp_path / "junk.msh").write_text("this is not a mesh\n")
    with pytest.raises(MeshReadError, match=r"junk\.msh: meshio could not read"):
        read_mesh(tmp_path / "junk.msh")
    with pytest.raises(MeshReadError, match="no such file"):
        read_mesh(tmp_path / "absent.vtu")


def test_gmsh_generated_mesh(tmp_path):
    gmsh = pytest.importorskip("gmsh")
    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("box")
        vol = gmsh.model.occ.addBox(0, 0, 0, 1, 2, 3)
        gmsh.model.occ.synchronize()
        faces = [t for _, t in gmsh.model.getBoundary([(3, vol)], oriented=False)]
        left = [t for t in faces if abs(gmsh.model.occ.getCenterOfMass(2, t)[0]) < 1e-9]
        gmsh.model.addPhysicalGroup(3, [vol], name="muscle")
        gmsh.model.addPhysicalGroup(2, left, name="left")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.6)
        gmsh.model.mesh.generate(3)
        gmsh.model.mesh.setOrder(2)
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.write(str(tmp_path / "box.msh"))
    finally:
        gmsh.finalize()
    md = read_mesh(tmp_path / "box.msh", scale=0.01)
    assert md.cell_type == "tetra10"
    assert cell_volumes(md.points, md.cells, "tetra10").sum() == pytest.approx(6e-6)
    # VTK edge-node order: nodes 4..9 sit at the midpoints of edges 01 12 20 03 13 23
    x = md.points[md.cells]
    for k, (a, b) in enumerate([(0, 1), (1, 2), (2, 0), (0, 3), (1, 3), (2, 3)]):
        np.testing.assert_allclose(x[:, 4 + k], (x[:, a] + x[:, b]) / 2, atol=1e-12)
    np.testing.assert_array_equal(md.cell_sets["muscle"], np.arange(md.num_cells))
    np.testing.assert_allclose(md.points[md.node_sets["left"], 0], 0.0, atol=1e-15)
