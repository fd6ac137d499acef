"""The ``[mesh]`` section made real: read or generate the mesh, check its cells, make the
named node and cell sets, assemble the fibre field, and check every set the model names.
Everything here is input checking (no finite element is built yet)."""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

import numpy as np

from lambdamuscle.mesh.fibres import (
    FibreError,
    fibres_from_polyline,
    normalise_directions,
    ring_fibres,
)
from lambdamuscle.mesh.generators import box_mesh, fusiform_muscle_mesh
from lambdamuscle.mesh.lips import LipsGeometry, lips_mesh
from lambdamuscle.mesh.meshdata import MeshData
from lambdamuscle.mesh.quality import MeshQualityError, check_and_fix_orientation
from lambdamuscle.mesh.readers import MeshReadError, read_ansys, read_id_list, read_meshio
from lambdamuscle.mesh.sets import boundary_face_nodes, boundary_faces
from lambdamuscle.modelfile.constraints import check_conflicts, check_rigid_modes
from lambdamuscle.modelfile.contact_build import check_contact_sets
from lambdamuscle.modelfile.errors import ModelFileError, suggest
from lambdamuscle.modelfile.expressions import ExpressionError, parse_predicate
from lambdamuscle.modelfile.model import Model
from lambdamuscle.modelfile.paths import check_input_file, is_file, resolve
from lambdamuscle.modelfile.plausible import check_mesh_size
from lambdamuscle.modelfile.schema import CELL_TYPES, SetSpec
from lambdamuscle.modelfile.units import UnitError, parse_quantity

__all__ = ["GENERATOR_PARAMETERS", "build_mesh", "muscle_own_fibres"]

MAX_CELLS = 2_000_000
_REQUIRED = object()
_LIPS_LENGTHS = {f.name: f.default for f in fields(LipsGeometry)}

#: generator -> parameter -> (kind, default); kind: length, count, cell_type, vector, name
GENERATOR_PARAMETERS: dict[str, dict[str, tuple[str, object]]] = {
    "box": {"lx": ("length", _REQUIRED), "ly": ("length", _REQUIRED),
            "lz": ("length", _REQUIRED), "nx": ("count", 1), "ny": ("count", 1),
            "nz": ("count", 1), "cell_type": ("cell_type", "hexahedron"),
            "origin": ("vector", (0.0, 0.0, 0.0))},
    "fusiform": {"length": ("length", _REQUIRED), "radius_mid": ("length", _REQUIRED),
                 "radius_end": ("length", _REQUIRED), "n_axial": ("count", 8),
                 "n_radial": ("count", 2), "n_circ": ("count", 8),
                 "cell_type": ("cell_type", "hexahedron"), "core": ("fraction", 0.5)},
    "lips": {"resolution": ("count", 2), "cell_type": ("cell_type", "hexahedron"),
             **{k: ("length", v) for k, v in _LIPS_LENGTHS.items()}},
    "badin-face": {"ring": ("name", "7M"), "muscle_radius": ("length", 4e-3),
                   "refine": ("count", 1)},
}


def _generator_args(gen: str, params: dict) -> dict:
    table = GENERATOR_PARAMETERS[gen]
    path = ("mesh", "parameters")
    out = {}
    for key, value in params.items():
        if key not in table:
            raise ModelFileError(f"unknown parameter of the {gen} generator"
                                 f"{suggest(key, table)}; allowed: {', '.join(table)}",
                                 path=(*path, key), value=value)
    for key, (kind, default) in table.items():
        if key not in params:
            if default is _REQUIRED:
                raise ModelFileError(f"is required by the {gen} generator (parameters: "
                                     f"{', '.join(table)})", path=(*path, key))
            out[key] = default
            continue
        v = params[key]
        p = (*path, key)
        if kind == "count":
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 10_000:
                raise ModelFileError("must be a whole number from 1 to 10000", path=p, value=v)
        elif kind == "cell_type":
            if not isinstance(v, str) or v not in CELL_TYPES:
                hint = suggest(v, CELL_TYPES) if isinstance(v, str) else ""
                raise ModelFileError(f"not a cell type{hint}; allowed: {', '.join(CELL_TYPES)}",
                                     path=p, value=v)
        elif kind == "name":
            if not isinstance(v, str) or not v.strip():
                raise ModelFileError("must be a name (a non-empty string)", path=p, value=v)
        elif kind == "vector":
            if not isinstance(v, list) or len(v) != 3:
                raise ModelFileError("must be a point [x, y, z]", path=p, value=v)
            v = tuple(_length(c, (*p, i)) for i, c in enumerate(v))
        else:
            v = _length(v, p) if kind == "length" else _length(v, p, "dimensionless")
            if not v > 0:
                raise ModelFileError("must be > 0", path=p, value=params[key])
        out[key] = v
    return out


def _length(v, path, dim: str = "length") -> float:
    try:
        return parse_quantity(v, dim)
    except UnitError as exc:
        raise ModelFileError(str(exc), path=path, value=v) from None


def _badin_face(folder: Path, ring: str, muscle_radius: float = 4e-3,
                refine: int = 1, names=None) -> MeshData:
    """The Badin face data in ``folder`` (:mod:`lambdamuscle.models.badin_face`): its sets,
    ring fibres on the orbicularis oris ring ``ring``, whose cells are also the set
    ``muscle``, and the face muscles (``RIS_left``, ``RIS_right``, ``RIS``, ...: cells within
    ``muscle_radius`` of their fibres, fibre polylines in ``md.set_polylines``): only those
    ``names`` (the model's cell-set names) name, all with None."""
    from lambdamuscle.mesh.face_muscles import FaceMuscleError
    from lambdamuscle.models.badin_face import FaceDataError, load_badin_face

    try:
        wanted = None if names is None else [n for n in names if n != "muscle"]  # the ring
        face = load_badin_face(folder, ring, muscle_radius, refine, muscles=wanted)
    except (FaceDataError, MeshReadError, MeshQualityError, FibreError,
            FaceMuscleError) as exc:
        msg = str(exc)
        field = ("mesh", "parameters", "ring") if msg.startswith("ring ") else "data_folder"
        raise ModelFileError(f"the badin-face generator: {msg}", path=field,
                             value=ring if field != "data_folder" else str(folder)) from None
    md = face.mesh
    md.cell_sets["muscle"] = md.cell_sets[face.muscle_set]
    return md


def _generate(gen: str, params: dict, folder: Path = Path("."), names=None) -> MeshData:
    a = _generator_args(gen, params)
    p = ("mesh", "parameters")
    if gen == "badin-face":
        if a["refine"] not in (1, 2, 4):  # mesh.refine: each cell edge into refine parts
            raise ModelFileError("allowed: 1 (the face as read), 2 or 4 (each cell edge split "
                                 "into 2 or 4: 8 or 64 times the cells)",
                                 path=(*p, "refine"), value=a["refine"])
        return _badin_face(folder, a["ring"], a["muscle_radius"], a["refine"], names)
    if gen == "box":
        n = a["nx"] * a["ny"] * a["nz"] * (1 if a["cell_type"] == "hexahedron" else 6)
        if n > MAX_CELLS:
            raise ModelFileError(f"nx * ny * nz gives {n} cells; at most {MAX_CELLS}", path=p)
        return box_mesh(a["lx"], a["ly"], a["lz"], a["nx"], a["ny"], a["nz"], a["cell_type"],
                        a["origin"])
    if gen == "fusiform":
        if a["n_circ"] % 4:
            raise ModelFileError("must be a multiple of 4 (O-grid)", path=(*p, "n_circ"),
                                 value=a["n_circ"])
        n = a["n_axial"] * a["n_circ"] * (a["n_radial"] + a["n_circ"] // 16 + 1)
        if n > MAX_CELLS:
            raise ModelFileError(f"about {n} cells; at most {MAX_CELLS}", path=p)
        if not a["core"] < 1:
            raise ModelFileError("must lie in (0, 1)", path=(*p, "core"), value=a["core"])
        return fusiform_muscle_mesh(a["length"], a["radius_mid"], a["radius_end"],
                                    a["n_axial"], a["n_radial"], a["n_circ"], a["cell_type"],
                                    a["core"])
    if a["resolution"] > 8:
        raise ModelFileError("at most 8 (the cell count grows like resolution^3)",
                             path=(*p, "resolution"), value=a["resolution"])
    try:
        geom = LipsGeometry(**{k: a[k] for k in _LIPS_LENGTHS})
    except ValueError as exc:
        raise ModelFileError(str(exc).split("; got")[0], path=p) from None
    return lips_mesh(a["resolution"], a["cell_type"], geom)


def _read(model: Model) -> MeshData:
    m = model.spec.mesh
    path = ("mesh", "file")
    full = resolve(model.data_folder, m.file, path, "a mesh file name")
    try:
        if full.suffix.lower() in (".node", ".elem"):
            node, elem = full.with_suffix(".node"), full.with_suffix(".elem")
            for f in (node, elem):
                if not is_file(f):
                    raise ModelFileError(f"an ANSYS mesh needs {node.name} and {elem.name} in "
                                         f"{full.parent}; {f.name} is missing", path=path,
                                         value=m.file)
                check_input_file(f, "mesh file", path, m.file)
            if m.cell_type not in (None, "hexahedron"):
                raise ModelFileError("ANSYS .node/.elem meshes hold hexahedra",
                                     path=("mesh", "cell_type"), value=m.cell_type)
            return read_ansys(node, elem, scale=m.scale, orient=False)
        if not is_file(full):
            raise ModelFileError(f"no such mesh file {str(full)!r}", path=path, value=m.file)
        check_input_file(full, "mesh file", path, m.file)
        return read_meshio(full, scale=m.scale, cell_type=m.cell_type, orient=False)
    except ModelFileError:
        raise
    except (MeshReadError, MeshQualityError) as exc:
        raise ModelFileError(f"the mesh does not read: {exc}", path=path, value=m.file) from None
    except (ValueError, IndexError, KeyError, TypeError, OverflowError, MemoryError,
            AttributeError, OSError, EOFError) as exc:
        raise ModelFileError(f"the mesh does not read: {type(exc).__name__}: {exc}",
                             path=path, value=m.file) from None


def _check_cells(model: Model, md: MeshData) -> MeshData:
    m = model.spec.mesh
    path = ("mesh", "file") if m.file is not None else ("mesh", "generator")
    value = m.file if m.file is not None else m.generator
    if md.num_cells == 0:
        raise ModelFileError("the mesh holds no cells", path=path, value=value)
    if md.num_cells > MAX_CELLS:
        raise ModelFileError(f"{md.num_cells} cells; at most {MAX_CELLS}", path=path,
                             value=value)
    try:
        fixed, report = check_and_fix_orientation(md, repair=m.orientation == "repair")
    except MeshQualityError as exc:
        hint = "" if m.orientation == "repair" else \
            " (mesh.orientation = \"repair\" reverses cells inverted at all Gauss points)"
        raise ModelFileError(f"bad cells: {exc}{hint}", path=path, value=value) from None
    if len(report.flipped_cells):
        model.notes.append(f"{model.file}: {'.'.join(path)}: {len(report.flipped_cells)} of "
                           f"{md.num_cells} cells were inverted and have been reversed "
                           "(mesh.orientation = \"repair\")")
    return fixed


# ------------------------------------------------------------------------------ sets
def _ids(md: MeshData, ids, kind: str, path, value) -> np.ndarray:
    from lambdamuscle.mesh.sets import cell_set_from_ids, node_set_from_ids
    try:
        f = node_set_from_ids if kind == "node" else cell_set_from_ids
        return f(md, ids)
    except ValueError as exc:
        raise ModelFileError(f"{exc}; a {kind} set must name {kind}s of the mesh", path=path,
                             value=value) from None


def _make_set(md: MeshData, kind: str, name: str, s: SetSpec, folder: Path) -> np.ndarray:
    sets = md.node_sets if kind == "node" else md.cell_sets
    path = ("mesh", f"{kind}_sets", name)
    xyz = md.points if kind == "node" else md.cell_centroids()
    n = len(xyz)
    src = s.source
    sp = (*path, src)

    def named(ref: str, where) -> np.ndarray:
        if ref not in sets:
            raise ModelFileError(f"no {kind} set of that name{suggest(ref, sets)}; known "
                                 f"{kind} sets: {', '.join(sets) or 'none'} (sets are "
                                 "defined in order)", path=where, value=ref)
        return sets[ref]

    if src == "file":
        full = resolve(folder, s.file, sp, "an id-list file name")
        check_input_file(full, "set file", sp, s.file)
        try:
            ids = read_id_list(full, base=s.base)
        except MeshReadError as exc:
            raise ModelFileError(str(exc), path=sp, value=s.file) from None
        idx = _ids(md, ids, kind, sp, s.file)
    elif src == "ids":
        idx = _ids(md, np.asarray(s.ids, dtype=np.int64), kind, sp, s.ids)
    elif src == "where":
        try:
            pred = parse_predicate(s.where)
        except ExpressionError as exc:
            raise ModelFileError(f"not a condition on x, y, z: {exc}", path=sp,
                                 value=s.where) from None
        idx = np.flatnonzero(pred(xyz))
    elif src == "box":
        lo, hi = np.array(s.box[0]), np.array(s.box[1])
        if np.any(lo > hi):
            raise ModelFileError("the first corner must be the lower one (min x, y, z), the "
                                 "second the upper one", path=sp, value=s.box)
        tol = 1e-9 * max(float(np.ptp(md.points, axis=0).max()), 1e-300)
        idx = np.flatnonzero(np.all((xyz >= lo - tol) & (xyz <= hi + tol), axis=1))
    elif src == "nearest":
        d = np.linalg.norm(xyz - np.asarray(s.nearest), axis=1)
        idx = np.array([int(np.argmin(d))])
    elif src == "mesh":
        idx = named(s.mesh, sp)
    elif src == "union":
        idx = np.unique(np.concatenate([named(r, (*sp, i)) for i, r in enumerate(s.union)]))
    elif src == "all":
        idx = np.arange(n)
    else:  # boundary
        if kind == "node":
            idx = np.unique(boundary_face_nodes(md).ravel())
        else:
            idx = np.unique(boundary_faces(md)[0])
    for i, ref in enumerate(s.exclude):
        idx = np.setdiff1d(idx, named(ref, (*path, "exclude", i)))
    idx = np.unique(np.asarray(idx, dtype=np.int64))
    if idx.size == 0:
        raise ModelFileError(f"selects no {kind}s of the mesh ({n} {kind}s"
                             + (f"; coordinates span {_extent(md)}" if src in
                                ("where", "box") else "") + ")", path=path)
    return idx


def _extent(md: MeshData) -> str:
    lo, hi = md.points.min(axis=0), md.points.max(axis=0)
    return ", ".join(f"{c} in [{a:.4g}, {b:.4g}]" for c, a, b in zip("xyz", lo, hi,
                                                                       strict=True))


def _need_set(sets: dict, kind: str, name: str, path) -> np.ndarray:
    if name not in sets:
        raise ModelFileError(f"no {kind} set of that name{suggest(name, sets)}; known {kind} "
                             f"sets: {', '.join(sets) or 'none'}", path=path, value=name)
    if len(sets[name]) == 0:
        raise ModelFileError(f"the {kind} set is empty", path=path, value=name)
    return sets[name]


def _muscle_set(md: MeshData, mu) -> np.ndarray:
    """A muscle's cells: a cell set, a ring by its own name ("7M") or a union "A+B" (added
    to the mesh's sets under that name)."""
    from lambdamuscle.mesh.face_muscles import FaceMuscleError, union_cell_set

    path = ("muscles", mu.index, "cell_set")
    try:
        cells, _ = union_cell_set(md, mu.cell_set)
    except FaceMuscleError as exc:
        raise ModelFileError(str(exc), path=path, value=mu.cell_set) from None
    md.cell_sets.setdefault(mu.cell_set, cells)
    if len(cells) == 0:
        raise ModelFileError("the cell set is empty", path=path, value=mu.cell_set)
    return cells


def muscle_own_fibres(model: Model, md: MeshData, mu):
    """The fibres a muscle takes for itself (a fibre field of its own at the quadrature
    points), or None when it uses the problem's per-cell field:

    - ``fibres = "mesh"`` on a set with fibre polylines (the face muscles, a ring by its
      name, their unions): the nearest polyline segment's direction;
    - on a cell set that carries no material of its own: ``{ constant = [...] }`` that
      vector, ``{ polyline = "file" }`` the nearest segment of that polyline (so that
      muscles sharing cells keep their own directions)."""
    from lambdamuscle.mesh.polyline_cells import PolylineFibres

    spec = mu.fibres
    kind = "mesh" if spec is None else spec.kind
    if kind == "mesh" and mu.cell_set in md.set_polylines:
        return PolylineFibres(md.set_polylines[mu.cell_set])
    if mu.cell_set in {m.cell_set for m in model.materials}:
        return None
    if kind == "constant":
        return tuple(np.asarray(spec.vector) / np.linalg.norm(spec.vector))
    if kind == "polyline":
        pts = np.asarray(spec.points) * model.spec.mesh.scale
        if spec.closed:
            pts = np.vstack([pts, pts[:1]])
        return PolylineFibres([pts])
    return None


# ------------------------------------------------------------------------------ fibres
def _fibres(model: Model, md: MeshData) -> None:
    own = md.cell_fibres
    field = None if own is None else own.copy()
    assigned = np.zeros(md.num_cells, dtype=bool)
    items = [(("materials", m.index, "fibres"), m.cell_set, m.fibres, m.material.has_fibres,
              f"material law {m.law!r}") for m in model.materials]
    items += [(("muscles", m.index, "fibres"), m.cell_set, m.fibres, True,
               f"muscle {m.name!r}") for m in model.muscles
              if muscle_own_fibres(model, md, m) is None]
    for path, cset, spec, needs, what in items:
        cells = md.cell_sets[cset]
        if spec is None:
            if not needs:
                continue
            if own is None:
                raise ModelFileError(f"{what} needs fibre directions and the mesh has none; "
                                     "give fibres = { constant = [x, y, z] }, \"ring\" or "
                                     "{ polyline = \"file\" }", path=path)
            spec_kind = "mesh"
        else:
            spec_kind = spec.kind
        if field is None:
            field = np.tile([1.0, 0.0, 0.0], (md.num_cells, 1))
        try:
            if spec_kind == "mesh":
                if own is None:
                    raise ModelFileError("the mesh has no fibre directions of its own; give "
                                         "fibres = { constant = [x, y, z] }, \"ring\" or "
                                         "{ polyline = \"file\" }", path=path, value="mesh")
                ids = md.original_cell_ids[cells]
                vals = normalise_directions(own[cells], what="cell with id", ids=ids)
            elif spec_kind == "constant":
                vals = np.tile(np.asarray(spec.vector) / np.linalg.norm(spec.vector),
                               (len(cells), 1))
            elif spec_kind == "ring":
                vals = ring_fibres(md, cset, order=spec.order, smooth=spec.smooth,
                                   closed=spec.closed)
            else:
                vals = fibres_from_polyline(spec.points * model.spec.mesh.scale,
                                            md.cell_centroids()[cells], closed=spec.closed,
                                            smooth=spec.smooth)
        except (FibreError, ValueError, np.linalg.LinAlgError) as exc:
            if isinstance(exc, ModelFileError):
                raise
            raise ModelFileError(f"no fibre field on cell set {cset!r}: {exc}",
                                 path=path) from None
        field[cells] = vals
        assigned[cells] = True
    if field is not None:
        md.cell_fibres = field


def _set_names(model: Model) -> list[str]:
    """Every cell-set name the model's materials, muscles and mesh.cell_sets name (the
    generator builds only the face muscles among them)."""
    names = [m.cell_set for m in model.materials] + [mu.cell_set for mu in model.muscles]
    for spec in model.spec.mesh.cell_sets.values():  # the sources that name other sets
        names += [*(spec.union or []), *spec.exclude] + ([spec.mesh] if spec.mesh else [])
    return names


def build_mesh(model: Model) -> MeshData:
    """The model's mesh with its sets and fibres (errors name the model file and field)."""
    try:
        return _build_mesh(model)
    except ModelFileError as exc:
        raise exc.with_context(model.file) from None


def _build_mesh(model: Model) -> MeshData:
    m = model.spec.mesh
    if m.file is not None:
        md = _read(model)
    else:
        md = _generate(m.generator, m.parameters, model.data_folder, _set_names(model))
        if m.scale != 1.0:
            md = md.copy(points=md.points * m.scale,
                         set_polylines={k: [p * m.scale for p in v]
                                        for k, v in md.set_polylines.items()})
    if not np.all(np.isfinite(md.points)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(md.points), axis=1))[0])
        raise ModelFileError(f"node {int(md.original_node_ids[bad])} has non-finite "
                             f"coordinates {md.points[bad].tolist()}", path=("mesh", "file"),
                             value=m.file)
    md = _check_cells(model, md)
    for kind, table in (("cell", m.cell_sets), ("node", m.node_sets)):
        for name, s in table.items():
            idx = _make_set(md, kind, name, s, model.data_folder)
            (md.node_sets if kind == "node" else md.cell_sets)[name] = idx
    owner = np.full(md.num_cells, -1)
    for mat in model.materials:
        path = ("materials", mat.index, "cell_set")
        cells = _need_set(md.cell_sets, "cell", mat.cell_set, path)
        clash = cells[owner[cells] >= 0]
        if len(clash):
            other = model.materials[owner[clash[0]]].cell_set
            raise ModelFileError(f"{len(clash)} of its cells are also in cell set {other!r}, "
                                 "which carries another material; each cell takes exactly one "
                                 "material", path=path, value=mat.cell_set)
        owner[cells] = mat.index
    missing = np.flatnonzero(owner < 0)
    if len(missing):
        ids = md.original_cell_ids[missing[:10]].tolist()
        raise ModelFileError(f"{len(missing)} of {md.num_cells} cells have no material (cell "
                             f"ids {ids}{' ...' if len(missing) > 10 else ''}); every cell "
                             "needs one: add a [[materials]] entry on the remaining cells "
                             "(e.g. a cell set { all = true, exclude = [...] })",
                             path="materials")
    for mu in model.muscles:
        _muscle_set(md, mu)
    faces = None
    for b in model.boundary:
        path = ("boundary", b.index, "node_set")
        nodes = _need_set(md.node_sets, "node", b.node_set, path)
        if b.type in ("traction", "pressure", "support"):
            faces = boundary_face_nodes(md) if faces is None else faces
            inside = np.isin(faces, nodes).all(axis=1)
            if not inside.any():
                raise ModelFileError(f"a {b.type} acts on boundary faces whose nodes are all in "
                                     "the node set; this set holds no whole boundary face",
                                     path=path, value=b.node_set)
    for i, pm in enumerate(model.spec.analysis.point_masses):
        _need_set(md.node_sets, "node", pm.node_set, ("analysis", "point_masses", i, "node_set"))
    check_contact_sets(model, md)
    check_conflicts(model, md)
    check_rigid_modes(model, md)
    check_mesh_size(model, md.points)
    for i, pr in enumerate(model.spec.output.probes):
        _need_set(md.node_sets, "node", pr.node_set, ("output", "probes", i, "node_set"))
    _fibres(model, md)
    if not math.isfinite(float(np.abs(md.points).max())):
        raise ModelFileError("non-finite coordinates", path=("mesh", "scale"), value=m.scale)
    return md
