"""The fibre polylines of the Badin face's muscles, read from the ANSYS data of the face model
(``face_muscles_CH_with_LLS.node`` and ``face_muscles_topology_flynn.mac``).

Files:

- node file: one muscle node a line, ``id x y z`` separated by spaces (metres); ``!`` or
  ``#`` start a comment;
- macro: ANSYS APDL. ``ACTIV(n) = NAME`` names muscle n (the macro's own table: 1 DAO,
  2 BUC, 3 DLI, 4 MENT, 5 MAS, 6 OOM, 7 OOP, 8 LLSAN, 9 LAO, 10 RIS, 11 ZYG, 12 LLS) and
  ``FIBER(n, f, k) = id`` makes node ``id`` the k-th vertex of fibre f of muscle n. A line
  whose first non-blank character is ``!`` is a comment: the fibres the macro leaves out
  stay out (DLI's fibre 3,2 through 114181...114186 is commented out; the macro's own
  replacement runs 114182...114186); text after ``!`` on a line is a comment too.

A fibre is the polyline through its vertices in the order of k. Every node id a fibre names
must be in the node file, except that a muscle none of whose nodes is in the node file is
*absent* from the data: the Badin data's masseter (MAS, nodes 114061...114096), which
ArtiSynth's BadinFaceDemo does not use either. Absent muscles are recorded
(:attr:`FaceMuscles.absent`; asking for one by name is an error that says why), not an error
when reading; any other unknown id is.

Sides. The macro's fibres lie at y <= 0 (the midline points 134227 / 134228 that close the
orbicularis oris peripheralis at y = 0). In the face's frame (x posterior, z superior, see the
data README) with a right-handed basis, the subject's right is anterior x superior =
(-x) x z = +y, so **y < 0 is the subject's left and y > 0 the right**; ArtiSynth's
BadinFaceDemo names the macro's fibres ``_L`` too. The right side is the mirror image
y -> -y of the left fibres, as in ArtiSynth (``addRightSideMuscles``); the node file's own
points at y > 0 (ids + 20000, 134xxx) are not used (they lie 1.0 mm from the mirror images
in the median, 9.3 mm at most). A fibre whose vertices all have y >= 0
would be a right fibre, mirrored to the left. Names: ``<MUSCLE>_left``, ``<MUSCLE>_right``;
``<MUSCLE>`` alone means both sides; ``"A+B"`` (or a list) is the union.

Reading is bounded (files above :data:`MAX_BYTES` or with more than :data:`MAX_ENTRIES`
entries are refused) and every error names the file, the line and the value.
"""

from __future__ import annotations

import difflib
import os
import re
import stat
import sys
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "FACE_MUSCLE_NAMES",
    "FACE_MUSCLE_RADIUS",
    "FaceMuscleWarning",
    "add_face_muscle_sets",
    "side_muscles_named",
    "muscle_fibres",
    "union_cell_set",
    "FaceMuscleError",
    "FaceMuscles",
    "MACRO_FILE",
    "NODE_FILE",
    "SIDES",
    "read_face_muscles",
    "read_fibre_macro",
    "read_muscle_nodes",
    "split_muscle_names",
]

NODE_FILE = "face_muscles_CH_with_LLS.node"
MACRO_FILE = "face_muscles_topology_flynn.mac"
#: the twelve muscles of the Badin data, in the macro's order (its ACTIV table)
FACE_MUSCLE_NAMES = ("DAO", "BUC", "DLI", "MENT", "MAS", "OOM", "OOP", "LLSAN", "LAO", "RIS",
                     "ZYG", "LLS")
#: long names, for labels
LONG_NAMES = {
    "DAO": "depressor anguli oris", "BUC": "buccinator", "DLI": "depressor labii inferioris",
    "MENT": "mentalis", "MAS": "masseter", "OOM": "orbicularis oris marginalis",
    "OOP": "orbicularis oris peripheralis",
    "LLSAN": "levator labii superioris alaeque nasi", "LAO": "levator anguli oris",
    "RIS": "risorius", "ZYG": "zygomaticus", "LLS": "levator labii superioris",
}
SIDES = ("left", "right")
#: |y| below this (m): a vertex on the midsagittal plane (shared by both sides)
MIDLINE_TOL = 1e-4
#: cell sets of the orbicularis oris rings are named RING_PREFIX + ring ("oop_7M"); the
#: ring's own name ("7M") means the same set
RING_PREFIX = "oop_"
#: default radius (m) of a muscle's cells about its fibres (see :func:`add_face_muscle_sets`)
FACE_MUSCLE_RADIUS = 4e-3
MAX_BYTES = 16 * 2**20
MAX_ENTRIES = 100_000

_FIBER = re.compile(r"^FIBER\s*\(\s*([^,()]+?)\s*,\s*([^,()]+?)\s*,\s*([^,()]+?)\s*\)\s*="
                    r"\s*(\S+)\s*$", re.IGNORECASE)
_ACTIV = re.compile(r"^ACTIV\s*\(\s*([^()]+?)\s*\)\s*=\s*(\S+)\s*$", re.IGNORECASE)




class FaceMuscleWarning(UserWarning):
    """A fibre vertex lies outside the mesh."""


class FaceMuscleError(ValueError):
    """A face-muscle file is malformed, or a muscle name is unknown; the message names the
    file, the line and the value (or the allowed names)."""


def _lines(path: Path, what: str):
    """(line number, text) of a bounded text file."""
    path = Path(path)
    try:
        st = os.stat(path)
    except OSError as exc:
        raise FaceMuscleError(f"{what} {path}: cannot be read ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        raise FaceMuscleError(f"{what} {path}: not a regular file")
    if st.st_size > MAX_BYTES:
        raise FaceMuscleError(f"{what} {path}: {st.st_size} bytes, more than the "
                              f"{MAX_BYTES} allowed")
    try:
        text = path.read_text(errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise FaceMuscleError(f"{what} {path}: cannot be read as text ({exc})") from None
    return list(enumerate(text.splitlines(), start=1))


def read_muscle_nodes(path: str | Path) -> dict[int, tuple[np.ndarray, int]]:
    """id -> (xyz in metres, line number) of a muscle node file (``id x y z`` a line)."""
    path = Path(path)
    out: dict[int, tuple[np.ndarray, int]] = {}
    for n, raw in _lines(path, "muscle node file"):
        line = re.split(r"[!#]", raw, maxsplit=1)[0].strip()
        if not line:
            continue
        tok = line.split()
        if len(tok) != 4:
            raise FaceMuscleError(f"{path}, line {n}: {line!r}: expected 'id x y z' "
                                  f"(4 values), got {len(tok)}")
        try:
            nid = int(tok[0])
        except ValueError:
            raise FaceMuscleError(f"{path}, line {n}: node id {tok[0]!r} is not an "
                                  "integer") from None
        try:
            xyz = np.array([float(t) for t in tok[1:]])
        except ValueError:
            raise FaceMuscleError(f"{path}, line {n}: coordinates {tok[1:]} of node {nid} "
                                  "are not numbers") from None
        if not np.all(np.isfinite(xyz)):
            raise FaceMuscleError(f"{path}, line {n}: node {nid} has non-finite coordinates "
                                  f"{xyz.tolist()}; coordinates must be finite numbers")
        if nid in out:
            raise FaceMuscleError(f"{path}, line {n}: node id {nid} appears twice (first on "
                                  f"line {out[nid][1]})")
        out[nid] = (xyz, n)
        if len(out) > MAX_ENTRIES:
            raise FaceMuscleError(f"{path}: more than {MAX_ENTRIES} nodes")
    if not out:
        raise FaceMuscleError(f"{path}: no muscle nodes")
    return out


def _int(text: str, path: Path, n: int, what: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise FaceMuscleError(f"{path}, line {n}: {what} {text!r} is not an integer") from None
    if v < 1:
        raise FaceMuscleError(f"{path}, line {n}: {what} {v} must be >= 1")
    return v


def read_fibre_macro(path: str | Path) -> tuple[dict[int, str],
                                                dict[tuple[int, int], list[tuple[int, int, int]]]]:
    """(muscle number -> name, (muscle, fibre) -> [(k, node id, line)]) of an ANSYS fibre
    macro; ``!``-commented lines are skipped."""
    path = Path(path)
    names: dict[int, str] = {}
    fibres: dict[tuple[int, int], list[tuple[int, int, int]]] = {}
    count = 0
    for n, raw in _lines(path, "fibre macro"):
        line = raw.split("!", 1)[0].strip()
        if not line:
            continue
        if line[:5].upper() == "FIBER" and not line[5:6].isalnum() and line[5:6] != "_":
            m = _FIBER.match(line)
            if m is None:
                raise FaceMuscleError(f"{path}, line {n}: {line!r}: expected "
                                      "'FIBER(muscle, fibre, k) = node id'")
            mi = _int(m.group(1), path, n, "muscle number")
            fi = _int(m.group(2), path, n, "fibre number")
            k = _int(m.group(3), path, n, "vertex number")
            nid = _int(m.group(4), path, n, "node id")
            entries = fibres.setdefault((mi, fi), [])
            if any(e[0] == k for e in entries):
                first = next(e[2] for e in entries if e[0] == k)
                raise FaceMuscleError(f"{path}, line {n}: FIBER({mi},{fi},{k}) is given twice "
                                      f"(first on line {first})")
            entries.append((k, nid, n))
            count += 1
            if count > MAX_ENTRIES:
                raise FaceMuscleError(f"{path}: more than {MAX_ENTRIES} FIBER entries")
        elif line[:5].upper() == "ACTIV" and "(" in line[5:7]:
            m = _ACTIV.match(line)
            if m is None:
                raise FaceMuscleError(f"{path}, line {n}: {line!r}: expected "
                                      "'ACTIV(muscle) = NAME'")
            mi = _int(m.group(1), path, n, "muscle number")
            name = m.group(2).upper()
            if name not in FACE_MUSCLE_NAMES:
                raise FaceMuscleError(
                    f"{path}, line {n}: ACTIV({mi}) = {m.group(2)!r}: unknown muscle"
                    f"{_suggest(name, FACE_MUSCLE_NAMES)}; known: "
                    f"{', '.join(FACE_MUSCLE_NAMES)}")
            names[mi] = name
    if not fibres:
        raise FaceMuscleError(f"{path}: no FIBER(muscle, fibre, k) = node lines")
    for (mi, _fi), entries in fibres.items():
        if mi not in names:
            raise FaceMuscleError(f"{path}, line {entries[0][2]}: muscle number {mi} has no "
                                  f"name (no ACTIV({mi}) = NAME line)")
    return names, fibres


def _suggest(name: str, known: Iterable[str], n: int = 3) -> str:
    close = difflib.get_close_matches(name, list(known), n=n, cutoff=0.5 if n > 1 else 0.6)
    return f" (did you mean {' or '.join(map(repr, close))}?)" if close else ""


def split_muscle_names(name: str | Iterable[str]) -> list[str]:
    """The parts of a union: ``"OOP+MENT"`` or ``["OOP", "MENT"]`` -> ``["OOP", "MENT"]``."""
    parts = name.split("+") if isinstance(name, str) else [p for n in name
                                                           for p in str(n).split("+")]
    parts = [p.strip() for p in parts]
    if not parts or any(not p for p in parts):
        raise FaceMuscleError(f"muscle name {name!r}: an empty name in the union "
                              "(write 'A+B' or a list of names)")
    return parts


@dataclass
class FaceMuscles:
    """The face muscles' fibres: per side-muscle (``"RIS_left"``) its polylines ((k, 3)
    arrays, metres) and the node ids of their vertices (a mirrored vertex keeps the id of
    the point it mirrors)."""

    fibres: dict[str, list[np.ndarray]] = field(default_factory=dict)
    node_ids: dict[str, list[tuple[int, ...]]] = field(default_factory=dict)
    #: muscle -> why it is not in the data (e.g. "MAS": its node ids are not in the node file)
    absent: dict[str, str] = field(default_factory=dict)
    #: where the fibres came from
    sources: tuple[str, ...] = ()

    @property
    def names(self) -> list[str]:
        """The side-muscles, in the macro's order, left before right."""
        return list(self.fibres)

    @property
    def muscles(self) -> list[str]:
        """The muscles with fibres (no side), in the macro's order."""
        out: list[str] = []
        for n in self.fibres:
            base = n.rsplit("_", 1)[0]
            if base not in out:
                out.append(base)
        return out

    def allowed_names(self) -> list[str]:
        return self.muscles + self.names

    def resolve(self, name: str | Iterable[str]) -> list[str]:
        """The side-muscles a name means: ``"RIS_left"`` itself, ``"RIS"`` both sides,
        ``"OOP+MENT"`` / a list the union. Unknown or absent: :class:`FaceMuscleError`
        suggesting the closest names and listing the allowed ones."""
        out: list[str] = []
        for part in split_muscle_names(name):
            if part in self.fibres:
                found = [part]
            else:
                found = [f"{part}_{s}" for s in SIDES if f"{part}_{s}" in self.fibres]
            if not found:
                base = part.rsplit("_", 1)[0] if part.endswith(tuple(SIDES)) else part
                if base in self.absent:
                    raise FaceMuscleError(f"muscle {part!r} is not in this data: "
                                          f"{self.absent[base]}")
                raise FaceMuscleError(
                    f"unknown muscle {part!r}{_suggest(part, self.allowed_names())}; allowed: "
                    f"{', '.join(self.allowed_names())} (a union: 'A+B')")
            out += [f for f in found if f not in out]
        return out

    def polylines(self, name: str | Iterable[str]) -> list[np.ndarray]:
        """All fibre polylines of a name (see :meth:`resolve`)."""
        return [p for n in self.resolve(name) for p in self.fibres[n]]

    def length(self, name: str | Iterable[str]) -> float:
        """Total fibre length (m) of a name."""
        return float(sum(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()
                         for p in self.polylines(name)))


def read_face_muscles(folder: str | Path | None = None, *, node_file: str | Path | None = None,
                      macro_file: str | Path | None = None) -> FaceMuscles:
    """The face muscles of a Badin-face data folder (or of the two files given).

    Left fibres from the macro, right fibres their mirror images (see the module notes)."""
    if folder is not None:
        folder = Path(folder)
        node_file = folder / NODE_FILE if node_file is None else node_file
        macro_file = folder / MACRO_FILE if macro_file is None else macro_file
    if node_file is None or macro_file is None:
        raise TypeError("read_face_muscles: give the data folder or both node_file and "
                        "macro_file")
    node_file, macro_file = Path(node_file), Path(macro_file)
    nodes = read_muscle_nodes(node_file)
    names, fibres = read_fibre_macro(macro_file)
    per_muscle: dict[int, list[tuple[int, list[tuple[int, int, int]]]]] = {}
    for (mi, fi), entries in sorted(fibres.items()):
        per_muscle.setdefault(mi, []).append((fi, sorted(entries)))
    out = FaceMuscles(sources=(str(node_file), str(macro_file)))
    sides: dict[str, dict[str, list]] = {}
    for mi in sorted(per_muscle):
        name = names[mi]
        items = per_muscle[mi]
        known = [[nid in nodes for _, nid, _ in e] for _, e in items]
        if not any(any(k) for k in known):
            ids = [nid for _, e in items for _, nid, _ in e]
            out.absent[name] = (f"none of its {len(ids)} node ids ({min(ids)}...{max(ids)}) "
                                f"is in {node_file.name}")
            continue
        for (fi, entries), kn in zip(items, known, strict=True):
            ks = [k for k, _, _ in entries]
            if ks != list(range(1, len(ks) + 1)):
                missing = sorted(set(range(1, max(ks) + 1)) - set(ks))
                raise FaceMuscleError(f"{macro_file}, line {entries[0][2]}: fibre "
                                      f"FIBER({mi},{fi},k) of {name} lacks vertex k = "
                                      f"{missing[0]} (vertices must run 1, 2, ...)")
            if not all(kn):
                k, nid, line = entries[kn.index(False)]
                raise FaceMuscleError(f"{macro_file}, line {line}: FIBER({mi},{fi},{k}) = "
                                      f"{nid}: unknown node id (not in {node_file})")
            if len(entries) < 2:
                raise FaceMuscleError(f"{macro_file}, line {entries[0][2]}: fibre "
                                      f"FIBER({mi},{fi},k) of {name} has {len(entries)} "
                                      "node; a fibre needs at least 2")
            ids = tuple(nid for _, nid, _ in entries)
            pts = np.array([nodes[i][0] for i in ids])
            seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            if np.any(seg <= 0.0):
                j = int(np.flatnonzero(seg <= 0.0)[0])
                raise FaceMuscleError(f"{macro_file}, line {entries[j + 1][2]}: fibre "
                                      f"FIBER({mi},{fi},k) of {name}: vertices {ids[j]} and "
                                      f"{ids[j + 1]} coincide (a segment of zero length)")
            y = pts[:, 1]
            if np.all(y <= MIDLINE_TOL):
                side = "left"
            elif np.all(y >= -MIDLINE_TOL):
                side = "right"
            else:
                side = "left" if y.mean() < 0 else "right"
            mirror = pts * np.array([1.0, -1.0, 1.0])
            mirror[np.abs(y) < MIDLINE_TOL, 1] = y[np.abs(y) < MIDLINE_TOL]
            other = "right" if side == "left" else "left"
            d = sides.setdefault(name, {"left": [], "right": []})
            d[side].append((pts, ids))
            d[other].append((mirror, ids))
    for name in FACE_MUSCLE_NAMES:
        if name not in sides:
            continue
        for side in SIDES:
            key = f"{name}_{side}"
            out.fibres[key] = [p for p, _ in sides[name][side]]
            out.node_ids[key] = [i for _, i in sides[name][side]]
    if not out.fibres:
        raise FaceMuscleError(f"{macro_file}: no muscle has a node in {node_file}")
    return out


def union_cell_set(md, name: str | Iterable[str], add: bool = True):
    """(cells, polylines or None) of a cell-set name or union (``"OOP+MENT"``, a list): the
    union of the parts' cells; the parts' fibre polylines (``md.set_polylines``) when every
    part has them. A ring is also known by its own name (``"7M"`` for ``"oop_7M"``), with
    its centroid loop as fibre. ``add``: store the result under the name (``"A+B"``). Unknown part:
    :class:`FaceMuscleError` suggesting the closest names and listing the allowed ones."""
    given = split_muscle_names(name)
    key = "+".join(given)
    if key in md.cell_sets and (key in md.set_polylines or len(given) == 1
                                and not key.startswith(RING_PREFIX)):
        return np.asarray(md.cell_sets[key], dtype=np.int64), md.set_polylines.get(key)
    cells, polys = [], []
    for part in given:
        if part not in md.cell_sets and RING_PREFIX + part in md.cell_sets:
            part = RING_PREFIX + part  # a ring by its own name: "7M" is "oop_7M"
        if part.startswith(RING_PREFIX) and part in md.cell_sets \
                and part not in md.set_polylines:
            _ring_polyline(md, part)
        if part not in md.cell_sets:
            muscles = sorted(k for k in md.set_polylines if "+" not in k)
            allowed = muscles if muscles else sorted(md.cell_sets)
            raise FaceMuscleError(
                f"unknown muscle or cell set {part!r}{_suggest(part, md.cell_sets, 1)}; allowed: "
                f"{', '.join(allowed)}" + (" (or any cell set of the mesh; a union: 'A+B')"
                                          if muscles else ""))
        cells.append(np.asarray(md.cell_sets[part]))
        polys.append(md.set_polylines.get(part))
    union = np.unique(np.concatenate(cells)).astype(np.int64)
    lines = None if any(p is None for p in polys) else [q for p in polys for q in p]
    if add:
        md.cell_sets.setdefault(key, union)
        if lines is not None:
            md.set_polylines.setdefault(key, lines)
    return union, lines


def muscle_fibres(md, name: str | Iterable[str]):
    """The fibres of a muscle name, union or ring of ``md`` as a fibre field for
    ``lm.Muscle(name, cell_set, law, fibres=...)``: the nearest segment of its polylines
    (:class:`~lambdamuscle.mesh.polyline_cells.PolylineFibres`). Call it before
    ``create_fe_mesh``: it adds a union (``"OOP+MENT"``) or a ring's own name (``"7M"``) to
    the mesh's cell sets, so that the muscle can be put on it by that name."""
    from lambdamuscle.mesh.polyline_cells import PolylineFibres

    _, lines = union_cell_set(md, name)
    if not lines:
        raise FaceMuscleError(f"cell set {name!r} has no fibre polylines (a face muscle, a "
                              "ring or a union of them has)")
    return PolylineFibres(lines)


def _ring_polyline(md, name: str) -> None:
    """The centroid loop of an orbicularis oris ring as its fibre (closed for a whole ring,
    open for one lip's: a name ending in u or l), in ``md.set_polylines``."""
    from lambdamuscle.mesh.fibres import FibreError, loop_through_centroids

    try:
        loop = loop_through_centroids(md, name)
    except FibreError:
        return
    if not name.endswith(("u", "l")):
        loop = np.vstack([loop, loop[:1]])
    md.set_polylines[name] = [loop]


def _on_first_rank() -> bool:
    """Rank 0 of MPI's world, or True where mpi4py is not in use (no import for it)."""
    mpi = sys.modules.get("mpi4py.MPI")
    return mpi is None or not mpi.Is_initialized() or mpi.COMM_WORLD.rank == 0


def side_muscles_named(muscles: FaceMuscles, names: Iterable[str], md=None) -> list[str] | None:
    """The side-muscles (``"RIS_left"``) that ``names`` ask for: a side by its name, a muscle
    (``"RIS"``) as both of its sides, the parts of a union (``"OOP+MENT"``, a list). None
    (all of them) when a part is none of these and not a cell set of ``md`` (a ring, by its
    name or its own: ``"oop_7M"``, ``"7M"``), or a union is malformed: a misspelt name,
    whose error (raised where the name is used) then lists every muscle."""
    sides = set(muscles.names)
    wanted: set[str] = set()
    for name in names:
        try:
            parts = split_muscle_names(name)
        except FaceMuscleError:  # reported where the name is used, with its field
            return None
        for part in parts:
            if part in sides:
                wanted.add(part)
            elif part in muscles.muscles:
                wanted.update(f"{part}_{s}" for s in SIDES if f"{part}_{s}" in sides)
            elif md is None or not (part in md.cell_sets or RING_PREFIX + part in md.cell_sets):
                return None
    return [n for n in muscles.names if n in wanted]


def add_face_muscle_sets(md, muscles: FaceMuscles, radius: float = FACE_MUSCLE_RADIUS,
                         only: Iterable[str] | None = None) -> dict[str, dict]:
    """Make each side-muscle a cell set of ``md`` with its fibres (``md.set_polylines``):
    ``"RIS_left"``, ``"RIS_right"`` and ``"RIS"`` (both). A muscle's cells are those its
    fibres pass through and those whose centroid lies within ``radius`` of a fibre
    (:func:`lambdamuscle.mesh.polyline_cells.cells_near_polylines`).

    The default radius, 4 mm, is chosen on the Badin mesh (median cell edge 3.5 mm): the
    orbicularis oris peripheralis (OOP, both sides) then has 114 cells, 3.7 cm^3, against
    the 4.2 cm^3 (58 cells) of the data's ``7M`` ring, the element set ArtiSynth's FEM-muscle
    face gives its OOP; 3 mm gives 1.8 cm^3, 6 mm (the distance ArtiSynth's
    ``addElementsNearFibres`` uses in BadinFemMuscleFaceDemo) 9.1 cm^3, twice the ring.

    ``only``: the names a model uses (cell sets, muscles, unions); only the side-muscles they
    name are built (:func:`side_muscles_named`; all of them when a name is unknown, or with
    ``only = None``). A side-muscle costs a search of the cells near its fibres, so a model
    on the ``7M`` ring alone builds none.

    Warns once, on MPI rank 0 only (one :class:`FaceMuscleWarning` per load), when fibre
    vertices of the muscles built lie outside the mesh: per muscle how many and the
    farthest distance to the mesh surface; the vertices and distances are in the returned
    report. Returns per side-muscle built: cells, cells passed through, vertices outside
    (node id, distance in m)."""
    from lambdamuscle.mesh.polyline_cells import (
        cells_near_polylines,
        distance_to_boundary,
        locate_points,
    )

    report: dict[str, dict] = {}
    notes: list[str] = []
    build = None if only is None else side_muscles_named(muscles, only, md)
    for name in muscles.names if build is None else build:
        polys = muscles.fibres[name]
        cells, through = cells_near_polylines(md, polys, radius)
        ids, first = np.unique([i for t in muscles.node_ids[name] for i in t],
                               return_index=True)  # a vertex two fibres share counts once
        first = np.sort(first)
        ids = [i for t in muscles.node_ids[name] for i in t]
        ids = [ids[k] for k in first]
        verts = np.vstack(polys)[first]
        out = np.flatnonzero(locate_points(md, verts) < 0)
        outside = []
        if len(out):
            dist = distance_to_boundary(md, verts[out])
            outside = [(int(ids[k]), float(d)) for k, d in zip(out, dist, strict=True)]
            far = max(outside, key=lambda o: o[1])
            notes.append(f"{name} {len(out)} of {len(verts)} (up to {far[1] * 1e3:.2f} mm, "
                         f"node {far[0]})")
        md.cell_sets[name] = cells
        md.set_polylines[name] = [p.copy() for p in polys]
        report[name] = {"cells": len(cells), "through": len(through), "outside": outside}
    if notes and _on_first_rank():
        warnings.warn("face muscles: fibre vertices outside the mesh: " + "; ".join(notes),
                      FaceMuscleWarning, stacklevel=2)
    for base in muscles.muscles:
        sides = [f"{base}_{s}" for s in SIDES if f"{base}_{s}" in report]
        if not sides:
            continue
        md.cell_sets[base] = np.unique(np.concatenate([md.cell_sets[s] for s in sides]))
        md.set_polylines[base] = [p.copy() for s in sides for p in md.set_polylines[s]]
    return report
