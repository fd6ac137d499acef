"""Mesh readers: ANSYS ``.node/.elem`` pairs, anything meshio reads, and id-list files.

All readers return a ``MeshData`` in metres (coordinates multiplied by ``scale``) whose cells
have been checked, and inverted ones reversed, by ``check_and_fix_orientation``.
"""

from __future__ import annotations

import contextlib
import io
import re
import warnings
from pathlib import Path

import numpy as np

from .meshdata import CELL_NODES, MeshData
from .quality import check_and_fix_orientation

__all__ = ["MeshReadError", "read_ansys", "read_id_list", "read_mesh", "read_meshio"]


class MeshReadError(ValueError):
    """A mesh or id-list file could not be read; the message names the file (and line)."""


# --- ANSYS ----------------------------------------------------------------------------------

_NODE_ID_WIDTH = 8  # NWRITE format: id I8, then coordinates in 20-character fields
_NODE_COORD_WIDTH = 20
_ELEM_FIELDS = 14  # EWRITE: 8 node ids, MAT, TYPE, REAL, SECNUM, ESYS, element id


def _data_lines(path: Path):
    """(line number, text) of the non-blank, non-comment lines of a file."""
    try:
        text = path.read_text()
    except OSError as e:
        raise MeshReadError(f"cannot read {path}: {e}") from e
    for n, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if s and not s.startswith(("!", "#")):
            yield n, line.rstrip()


def _parse_node_line(line: str) -> tuple[int, float, float, float]:
    """Fixed width first (fields can touch: ``0.57E-01-0.40E-02``), whitespace second."""
    try:
        nid = int(line[:_NODE_ID_WIDTH])
        w = _NODE_COORD_WIDTH
        o = _NODE_ID_WIDTH
        xyz = [float(line[o + i * w : o + (i + 1) * w]) for i in range(3)]
        return nid, xyz[0], xyz[1], xyz[2]
    except ValueError:
        pass
    tok = line.split()
    if len(tok) == 4:
        return int(tok[0]), float(tok[1]), float(tok[2]), float(tok[3])
    raise ValueError("expected a node id (8 characters) and x, y, z (20 characters each)")


def _parse_elem_line(line: str) -> list[int]:
    tok = line.split()
    if len(tok) == _ELEM_FIELDS:
        return [int(t) for t in tok]
    n = len(line)
    if n % _ELEM_FIELDS == 0 and n >= _ELEM_FIELDS:  # touching fixed-width fields
        w = n // _ELEM_FIELDS
        return [int(line[i * w : (i + 1) * w]) for i in range(_ELEM_FIELDS)]
    raise ValueError(
        f"expected {_ELEM_FIELDS} integer fields (8 node ids, 5 attributes, element id), "
        f"found {len(tok)}"
    )


def _read_ansys_nodes(path: Path) -> tuple[np.ndarray, np.ndarray]:
    ids, xyz = [], []
    for n, line in _data_lines(path):
        try:
            nid, x, y, z = _parse_node_line(line)
        except ValueError as e:
            raise MeshReadError(f"{path}, line {n}: malformed node line {line!r}: {e}") from None
        ids.append(nid)
        xyz.append((x, y, z))
    if not ids:
        raise MeshReadError(f"{path}: no nodes (empty file)")
    ids_a = np.array(ids, dtype=np.int64)
    uniq, counts = np.unique(ids_a, return_counts=True)
    if (counts > 1).any():
        raise MeshReadError(f"{path}: duplicate node ids {uniq[counts > 1][:10].tolist()}")
    return ids_a, np.array(xyz, dtype=float)


def _read_ansys_elems(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rows, lines = [], []
    for n, line in _data_lines(path):
        try:
            rows.append(_parse_elem_line(line))
        except ValueError as e:
            raise MeshReadError(f"{path}, line {n}: malformed element line {line!r}: {e}") from None
        lines.append(n)
    if not rows:
        raise MeshReadError(f"{path}: no elements (empty file)")
    a = np.array(rows, dtype=np.int64)
    eids = a[:, 13]
    uniq, counts = np.unique(eids, return_counts=True)
    if (counts > 1).any():
        raise MeshReadError(f"{path}: duplicate element ids {uniq[counts > 1][:10].tolist()}")
    return a[:, :8], a[:, 8:13], eids, np.array(lines)


def read_ansys(
    node_file: str | Path, elem_file: str | Path, scale: float = 1.0, orient: bool = True
) -> MeshData:
    """Read an ANSYS NWRITE/EWRITE pair of 8-node (hexahedral, possibly degenerate) elements.

    Node lines: id, x, y, z (I8, 3 x 20-character fields); element lines: 8 node ids,
    MAT, TYPE, REAL, SECNUM, ESYS and the element id. Node ids are mapped through the node
    file's id column; the original ids are kept in ``node_ids`` / ``cell_ids``; each distinct
    MAT value ``m`` becomes a cell set ``mat<m>`` when there are several. Cells are
    checked and re-oriented by ``check_and_fix_orientation`` unless ``orient=False``.
    """
    node_file, elem_file = Path(node_file), Path(elem_file)
    node_ids, xyz = _read_ansys_nodes(node_file)
    conn, attrs, eids, lines = _read_ansys_elems(elem_file)
    order = np.argsort(node_ids)
    pos = np.searchsorted(node_ids, conn, sorter=order)
    pos = np.clip(pos, 0, len(node_ids) - 1)
    idx = order[pos]
    unknown = node_ids[idx] != conn
    if unknown.any():
        r, c = np.argwhere(unknown)[0]
        missing = np.unique(conn[unknown])
        raise MeshReadError(
            f"{elem_file}, line {lines[r]}: element {eids[r]} uses node id {conn[r, c]}, "
            f"which is not in {node_file}; {len(missing)} unknown node id(s) in all: "
            f"{missing[:10].tolist()}"
        )
    cell_sets: dict[str, np.ndarray] = {}
    mats = np.unique(attrs[:, 0])
    if len(mats) > 1:
        for m in mats:
            cell_sets[f"mat{m}"] = np.flatnonzero(attrs[:, 0] == m)
    md = MeshData(
        points=xyz * scale,
        cells=idx,
        cell_type="hexahedron",
        cell_sets=cell_sets,
        cell_ids=eids,
        node_ids=node_ids,
    )
    return check_and_fix_orientation(md)[0] if orient else md


# --- meshio ---------------------------------------------------------------------------------

#: meshio cell types of dimension 3 (the supported ones are the keys of CELL_NODES).
_MESHIO_3D = {
    "tetra", "tetra10", "hexahedron", "hexahedron20", "hexahedron24", "hexahedron27",
    "wedge", "wedge12", "wedge15", "pyramid", "pyramid13", "pyramid14", "polyhedron",
}  # fmt: skip
_KIND = {"hexahedron": "hexahedral", "tetra": "tetrahedral", "tetra10": "tetrahedral"}


def _select_blocks(mesh, path: Path, cell_type: str | None) -> tuple[str, list[int]]:
    types = [b.type for b in mesh.cells]
    three_d = sorted({t for t in types if t in _MESHIO_3D or t.startswith("polyhedron")})
    if cell_type is not None:
        if cell_type not in CELL_NODES:
            raise ValueError(f"cell_type must be one of {sorted(CELL_NODES)}, got {cell_type!r}")
        chosen = [i for i, t in enumerate(types) if t == cell_type]
        if not chosen:
            raise MeshReadError(
                f"{path}: no {cell_type} cells; the file holds cell types {sorted(set(types))}"
            )
        return cell_type, chosen
    if not three_d:
        raise MeshReadError(
            f"{path}: no 3D cells (found cell types {sorted(set(types))}); a volume mesh of "
            f"{sorted(CELL_NODES)} is needed"
        )
    unsupported = [t for t in three_d if t not in CELL_NODES]
    if unsupported:
        raise MeshReadError(
            f"{path}: unsupported 3D cell types {unsupported}; supported: {sorted(CELL_NODES)}"
        )
    if len(three_d) > 1:
        raise MeshReadError(
            f"{path}: mixed 3D cell types {three_d}; a mesh must have one cell type (the FE "
            "layer uses one element per mesh). Convert the mesh to a single type (e.g. split "
            "hexahedra into tetrahedra), or pass cell_type=... to read one type only."
        )
    ct = three_d[0]
    return ct, [i for i, t in enumerate(types) if t == ct]


def read_meshio(
    path: str | Path, scale: float = 1.0, cell_type: str | None = None, orient: bool = True
) -> MeshData:
    """Read any format meshio reads, keeping the 3D cells of one type.

    Sets: meshio ``cell_sets`` (their 3D part gives cell sets, their lower-dimensional part
    node sets), gmsh physical groups (``gmsh:physical`` with ``field_data`` names, unnamed
    tags become ``physical<tag>``; 3D groups -> cell sets, lower-dimensional -> node sets),
    meshio ``point_sets``, and 0/1 arrays named ``cell_set:<name>`` / ``node_set:<name>``
    in cell/point data (as written by ``writers.write_mesh``). Copies of a cell (same nodes,
    as gmsh writes for elements in several physical groups) are merged; nodes not used by
    the kept cells are dropped; ``node_ids`` is 1 + the node's index in the file. Cells are
    checked and re-oriented by ``check_and_fix_orientation`` unless ``orient=False``.
    """
    import meshio

    path = Path(path)
    if not path.exists():
        raise MeshReadError(f"{path}: no such file")
    chatter = io.StringIO()  # meshio prints the reasons of failed attempts
    try:
        with (
            warnings.catch_warnings(),
            contextlib.redirect_stdout(chatter),
            contextlib.redirect_stderr(chatter),
        ):
            warnings.simplefilter("ignore")
            mesh = meshio.read(path)
    except (Exception, SystemExit) as e:  # meshio raises many types, and may sys.exit
        detail = " ".join(chatter.getvalue().split()) or str(e)
        raise MeshReadError(f"{path}: meshio could not read the file: {detail}") from None
    ct, blocks = _select_blocks(mesh, path, cell_type)
    sizes = [len(mesh.cells[i].data) for i in blocks]
    offsets = dict(zip(blocks, np.cumsum([0, *sizes[:-1]]), strict=True))
    cells_file = np.concatenate([np.asarray(mesh.cells[i].data, dtype=np.int64) for i in blocks])
    # merge copies of a cell (gmsh MSH 2 writes an element once per physical group)
    _, first, inverse = np.unique(
        np.sort(cells_file, axis=1), axis=0, return_index=True, return_inverse=True
    )
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first)] = np.arange(len(first))
    cell_map = rank[inverse.ravel()]  # cell of the concatenated blocks -> kept cell
    cells_file = cells_file[np.sort(first)]
    used, inverse = np.unique(cells_file, return_inverse=True)
    cells = inverse.reshape(cells_file.shape)
    new_index = np.full(len(mesh.points), -1, dtype=np.int64)
    new_index[used] = np.arange(len(used))

    def to_nodes(file_nodes: np.ndarray) -> np.ndarray:
        m = new_index[np.unique(np.asarray(file_nodes, dtype=np.int64))]
        return np.sort(m[m >= 0])

    cell_sets: dict[str, list[np.ndarray]] = {}
    node_sets: dict[str, list[np.ndarray]] = {}

    def add(d: dict, name: str, arr: np.ndarray) -> None:
        d.setdefault(name, []).append(np.asarray(arr, dtype=np.int64))

    for name, per_block in mesh.cell_sets.items():
        if name.startswith("gmsh:"):
            continue
        for b, sel in enumerate(per_block):
            if sel is None or len(sel) == 0:
                continue
            sel = np.asarray(sel, dtype=np.int64)
            if b in offsets:
                add(cell_sets, name, cell_map[offsets[b] + sel])
            elif mesh.cells[b].type not in _MESHIO_3D:
                add(node_sets, name, to_nodes(mesh.cells[b].data[sel]))
    if "gmsh:physical" in mesh.cell_data:
        names = {}
        for name, val in mesh.field_data.items():
            val = np.asarray(val).ravel()
            if len(val) >= 2:
                names[(int(val[1]), int(val[0]))] = name
        for b, tags in enumerate(mesh.cell_data["gmsh:physical"]):
            tags = np.asarray(tags, dtype=np.int64)
            dim = mesh.cells[b].dim
            for tag in np.unique(tags):
                if tag == 0:  # "no physical group"
                    continue
                name = names.get((dim, int(tag)), f"physical{int(tag)}")
                sel = np.flatnonzero(tags == tag)
                if b in offsets:
                    add(cell_sets, name, cell_map[offsets[b] + sel])
                elif dim < 3:
                    add(node_sets, name, to_nodes(mesh.cells[b].data[sel]))
    for key, per_block in mesh.cell_data.items():
        if key.startswith("cell_set:"):
            for b, vals in enumerate(per_block):
                if b in offsets:
                    add(
                        cell_sets,
                        key[9:],
                        cell_map[offsets[b] + np.flatnonzero(np.asarray(vals) != 0)],
                    )
    for name, sel in mesh.point_sets.items():
        sel = np.asarray(sel)
        if sel.dtype == bool:
            sel = np.flatnonzero(sel)
        add(node_sets, name, to_nodes(sel))
    for key, vals in mesh.point_data.items():
        if key.startswith("node_set:"):
            add(node_sets, key[9:], to_nodes(np.flatnonzero(np.asarray(vals).ravel() != 0)))

    xyz = np.zeros((len(used), 3))
    file_points = np.asarray(mesh.points, dtype=float)[used]
    xyz[:, : min(3, file_points.shape[1])] = file_points[:, :3]
    md = MeshData(
        points=xyz * scale,
        cells=cells,
        cell_type=ct,
        cell_sets={k: np.unique(np.concatenate(v)) for k, v in cell_sets.items()},
        node_sets={k: np.unique(np.concatenate(v)) for k, v in node_sets.items()},
        node_ids=used + 1,
    )
    return check_and_fix_orientation(md)[0] if orient else md


# --- dispatch and id lists ------------------------------------------------------------------


def read_mesh(path: str | Path, scale: float = 1.0) -> MeshData:
    """Read a mesh, choosing the reader by extension: ``.node`` / ``.elem`` -> the ANSYS pair
    with the same stem beside it; anything else -> ``read_meshio``."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".node", ".elem"):
        node_file = path.with_suffix(".node")
        elem_file = path.with_suffix(".elem")
        for f in (node_file, elem_file):
            if not f.exists():
                raise MeshReadError(
                    f"{path}: an ANSYS mesh needs both {node_file.name} and {elem_file.name} "
                    f"in {path.parent}; {f.name} is missing"
                )
        return read_ansys(node_file, elem_file, scale=scale)
    return read_meshio(path, scale=scale)


_SEPARATORS = re.compile(r"[\s,;]+")


def read_id_list(path: str | Path, base: int = 1) -> np.ndarray:
    """Read integers separated by whitespace, commas or semicolons; return 1-based ids.

    ``base`` is the numbering of the file: 1 for ids (``edge_nodes.nodenum``,
    ``oop/*_elements.txt``), 0 for 0-based indices (``face_jaw_attachments.txt``); the result
    is ``value - base + 1`` in both cases, i.e. ids as in the mesh files, for
    ``sets.node_set_from_ids`` / ``sets.cell_set_from_ids``. Lines starting with ``#`` or
    ``!`` are comments.
    """
    path = Path(path)
    if base not in (0, 1):
        raise ValueError(f"base must be 0 or 1, got {base!r}")
    values: list[int] = []
    for n, line in _data_lines(path):
        for tok in _SEPARATORS.split(line.strip()):
            if not tok:
                continue
            try:
                values.append(int(tok))
            except ValueError:
                raise MeshReadError(f"{path}, line {n}: {tok!r} is not an integer id") from None
            if values[-1] < base:
                raise MeshReadError(
                    f"{path}, line {n}: id {values[-1]} is below the list's base {base}"
                )
    if not values:
        raise MeshReadError(f"{path}: no ids (empty list)")
    return np.array(values, dtype=np.int64) - base + 1
