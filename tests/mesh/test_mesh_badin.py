"""The Badin face mesh (GIPSA-lab, via ArtiSynth): reading, orientation, sets, OOP ring fibres.

Needs the data in ``../shared/data/badin-face`` beside the repository (or the folder named by
``LAMBDAMUSCLE_BADIN_DIR``); skipped without it.
"""

import os
from pathlib import Path

import numpy as np
import pytest

from lambdamuscle.mesh import (
    MeshQualityError,
    boundary_nodes,
    cell_set_from_ids,
    cell_volumes,
    check_and_fix_orientation,
    jacobian_determinants,
    loop_through_centroids,
    node_set_from_ids,
    read_ansys,
    read_id_list,
    read_mesh,
    ring_fibres,
)

DATA = Path(
    os.environ.get(
        "LAMBDAMUSCLE_BADIN_DIR",
        Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "badin-face",
    )
)
STEM = DATA / "badinface_oop_csa_midsagittal"

if not STEM.with_suffix(".node").exists():
    pytest.skip(
        f"Badin face data not found ({STEM}.node); put it in ../shared/data/badin-face or set "
        "LAMBDAMUSCLE_BADIN_DIR",
        allow_module_level=True,
    )


@pytest.fixture(scope="module")
def raw():
    return read_ansys(STEM.with_suffix(".node"), STEM.with_suffix(".elem"), orient=False)


@pytest.fixture(scope="module")
def face():
    md = read_mesh(STEM.with_suffix(".node"))
    cell_set_from_ids(md, read_id_list(DATA / "oop" / "7M_elements.txt"), name="7M")
    return md


def test_counts_and_ids(face):
    assert face.num_nodes == 8720
    assert face.num_cells == 6342
    np.testing.assert_array_equal(face.node_ids, np.arange(1, 8721))
    np.testing.assert_array_equal(face.cell_ids, np.arange(1, 6343))


def test_orientation_is_repaired(raw, face):
    fixed, report = check_and_fix_orientation(raw)
    assert len(report.degenerate_cells) == 318
    # every proper hexahedron is written inverted for the VTK order; the wedges are not
    assert len(report.flipped_cells) == 6342 - 318
    assert len(np.intersect1d(report.flipped_cells, report.degenerate_cells)) == 0
    det = jacobian_determinants(face.points, face.cells, "hexahedron")
    assert det.min() > 0
    np.testing.assert_array_equal(fixed.cells, face.cells)
    # the wedges collapse the hexahedron face 2-3-7-6 to a line
    wedges = face.cells[report.degenerate_cells]
    assert np.all(wedges[:, 2] == wedges[:, 3]) and np.all(wedges[:, 6] == wedges[:, 7])
    with pytest.raises(MeshQualityError, match="6024 inverted"):
        check_and_fix_orientation(raw, repair=False)


def test_volume_and_scale(face):
    vol = cell_volumes(face.points, face.cells, "hexahedron").sum()
    assert 3e-4 < vol < 1.5e-3  # a lower face: a few hundred cm^3
    mm = read_mesh(STEM.with_suffix(".elem"), scale=1e3)
    np.testing.assert_allclose(mm.points, face.points * 1e3)


def test_boundary_condition_node_lists(face):
    surface = boundary_nodes(face)
    edge = node_set_from_ids(face, read_id_list(DATA / "edge_nodes.nodenum"))
    assert len(edge) == 432 and np.isin(edge, surface).all()
    jaw = node_set_from_ids(face, read_id_list(DATA / "face_jaw_attachments.txt", base=0))
    assert len(jaw) == 329 and np.isin(jaw, surface).all()
    for name, n in (("nose_nodes_to_fix.txt", 120), ("zygomatic_ligament_attachments.txt", 6)):
        assert len(node_set_from_ids(face, read_id_list(DATA / name))) == n


def test_all_ring_files_map_to_cells(face):
    files = sorted((DATA / "oop").glob("*_elements.txt"))
    assert len(files) >= 30
    for f in files:
        ids = read_id_list(f)
        assert len(cell_set_from_ids(face, ids)) == len(np.unique(ids)), f.name


def test_7m_ring_fibres(face):
    ring = face.cell_sets["7M"]
    assert len(ring) == 58
    loop = loop_through_centroids(face, "7M")
    assert len(loop) == 58 - 6  # the ring's 6 wedges are skipped
    f = ring_fibres(face, "7M")
    assert f.shape == (58, 3)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0, rtol=1e-14)
    # roughly tangential: perpendicular to the radius from the ring centre (the mouth is an
    # elongated ring, about 5.7 x 3.7 cm, so not exactly)
    c = face.cell_centroids()[ring]
    radial = c - loop.mean(axis=0)
    cos = np.abs(np.einsum("ij,ij->i", f, radial / np.linalg.norm(radial, axis=1)[:, None]))
    assert np.median(cos) < 0.35 and cos.max() < 0.75
    # the loop is smooth and runs one way round: consecutive chords turn by less than 30 deg
    seg = np.diff(np.vstack([loop, loop[:1]]), axis=0)
    seg /= np.linalg.norm(seg, axis=1)[:, None]
    assert np.einsum("ij,ij->i", seg, np.roll(seg, -1, axis=0)).min() > np.cos(np.pi / 6)
