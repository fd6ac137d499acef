"""Boundary conditions that cannot be meant, found on the mesh before anything is solved.

- **Conflicts.** A dof (node, component) takes one kinematic condition: a ``displacement``
  (or ``rigid-motion``, which prescribes all three components) and a ``fixed`` condition,
  or two prescribed motions, on the same dof are refused
  (which one should win?). Two ``fixed`` conditions on a dof agree and pass. A nodal force on
  a dof that a kinematic condition holds does nothing (it goes into the reaction): a warning.
- **Free rigid-body modes** (quasi-static analyses). The tangent is singular when the
  kinematic conditions leave a rigid motion u(x) = t + omega x (x - c) free. Each held
  (node x_i, direction n) removes the modes with n . u(x_i) = 0, i.e. one row
  [n^T, ((x_i - c) x n)^T / L] of a 6-column matrix G (L: the mesh size, for scaling); the
  free modes are G's null space (singular values below 1e-8 of the largest). A support
  (one-sided penalty) counts as holding every direction of its nodes: the check then never
  refuses a model a support holds, at the price of missing a mode only a support would
  restrain. Dynamic analyses have a mass matrix, so free modes are not singular there: a
  warning says the body may drift.
"""

from __future__ import annotations

import numpy as np

from lambdamuscle.modelfile.errors import ModelFileError

__all__ = ["check_conflicts", "check_rigid_modes", "free_rigid_modes"]

_AXES = "xyz"
#: boundary types that prescribe displacement components (a rigid motion: all three)
KINEMATIC = ("fixed", "displacement", "rigid-motion")


def _ids(md, nodes: np.ndarray, limit: int = 5) -> str:
    ids = md.original_node_ids[nodes[:limit]].tolist()
    return f"{ids}{' ...' if len(nodes) > limit else ''}"


def check_conflicts(model, md) -> None:
    """Refuse two kinematic conditions on one dof (module docstring); warn on a force on a
    held dof."""
    n = md.num_nodes
    owner = np.full((n, 3), -1, dtype=np.int64)   # the boundary item holding the dof
    moving = np.zeros((n, 3), dtype=bool)         # ... and whether it is a displacement
    for b in model.boundary:
        if b.type not in KINEMATIC:
            continue
        nodes = md.node_sets[b.node_set]
        for c in b.components:
            prev = owner[nodes, c]
            clash = prev >= 0
            if b.type == "fixed":
                clash &= moving[nodes, c]
            if clash.any():
                other = model.boundary[int(prev[clash][0])]
                hit = nodes[clash]
                raise ModelFileError(
                    f"component {_AXES[c]} of {len(hit)} node(s) of {b.node_set!r} (ids "
                    f"{_ids(md, hit)}) is also held by boundary[{other.index}] ({other.type} "
                    f"on {other.node_set!r}); a dof takes one kinematic condition: drop one, "
                    "or exclude the shared nodes from one set",
                    path=("boundary", b.index, "node_set"), value=b.node_set)
            owner[nodes, c] = b.index
            moving[nodes, c] = b.type != "fixed"
    for b in model.boundary:
        if b.type != "nodal-force":
            continue
        nodes = md.node_sets[b.node_set]
        held = [c for c in range(3) if b.vector[c] != 0.0 and np.any(owner[nodes, c] >= 0)]
        if held:
            model.warnings.add(f"the force's {', '.join(_AXES[c] for c in held)} component "
                               "acts on nodes a kinematic condition holds; there it goes into "
                               "the reaction and moves nothing", path=("boundary", b.index))


def free_rigid_modes(points: np.ndarray, held: list[tuple[np.ndarray, np.ndarray]]) \
        -> list[str]:
    """Names of the rigid modes that ``held`` (pairs of node coordinates (m, 3) and unit
    directions (m, 3)) leaves free: 'translation along x', 'rotation about z', or a mix."""
    c = points.mean(axis=0)
    size = max(float(np.ptp(points, axis=0).max()), 1e-300)
    rows = []
    for x, d in held:
        if len(x):
            rows.append(np.hstack([d, np.cross(x - c, d) / size]))
    if not rows:
        return ["translation along x", "translation along y", "translation along z",
                "rotation about x", "rotation about y", "rotation about z"]
    G = np.vstack(rows)
    # G^T G is 6 x 6: its eigenvalues are the squared singular values
    w, v = np.linalg.eigh(G.T @ G)
    sv = np.sqrt(np.clip(w, 0.0, None))
    free = v[:, sv <= 1e-8 * max(sv.max(), 1e-300)]
    names = []
    for k in range(free.shape[1]):
        vec = free[:, k]
        j = int(np.argmax(np.abs(vec)))
        what = ("translation along " if j < 3 else "rotation about ") + _AXES[j % 3]
        if np.abs(vec[j]) < 0.99:
            what += " (combined with others)"
        names.append(what)
    return names


def check_rigid_modes(model, md) -> None:
    """Refuse (quasi-static) or warn (dynamic) when the conditions leave rigid modes free."""
    held = []
    eye = np.eye(3)
    for b in model.boundary:
        if b.type in KINEMATIC:
            x = md.points[md.node_sets[b.node_set]]
            for c in b.components:
                held.append((x, np.tile(eye[c], (len(x), 1))))
        elif b.type == "support":
            x = md.points[md.node_sets[b.node_set]]
            for c in range(3):
                held.append((x, np.tile(eye[c], (len(x), 1))))
    free = free_rigid_modes(md.points, held)
    if not free:
        return
    what = ", ".join(free)
    if model.spec.analysis.type == "quasi-static":
        raise ModelFileError(f"the boundary conditions leave {len(free)} rigid-body mode(s) "
                             f"free ({what}): the quasi-static problem has no unique solution. "
                             "Fix or prescribe enough components (a node set held in x, y and "
                             "z, or symmetry planes), or use analysis.type = \"dynamic\"",
                             path="boundary")
    model.warnings.add(f"the boundary conditions leave {len(free)} rigid-body mode(s) free "
                       f"({what}); a dynamic run stays solvable (mass), but a net force makes "
                       "the body drift", path="boundary")
