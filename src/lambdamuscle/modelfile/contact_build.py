"""The ``[[contact]]`` entries of a model file as :class:`~lambdamuscle.ContactPair`:

    [[contact]]
    name = "lips"                      # unique; the key of contact_results()
    surface_a = "upper_lip_contact"    # node sets: the boundary faces with all nodes there
    surface_b = "lower_lip_contact"
    facing_a = { direction = [0, 0, -1], min_cos = 0.3 }   # optional face filters
    method = "augmented-lagrangian"    # or "penalty" (two-pass node-to-surface, both)
    modulus = "15 kPa"                 # eps = factor * modulus / h, or penalty = eps (Pa/m)
    factor = 10.0                      # default 10 (augmented Lagrangian), 100 (penalty)
    penetration_tol = "0.05 mm"        # augmented Lagrangian: the largest penetration left
    max_augmentations = 10             # augmented Lagrangian: multiplier updates a step
    two_pass = true
    search_radius = "3 mm"             # optional; default 1.5 h

Checked against the mesh before anything runs: the sets must exist and hold whole boundary
faces (that face the given way), and the two surfaces must face each other at their closest
points (checked again on the FE mesh when the problem is built).
"""

from __future__ import annotations

import numpy as np

from lambdamuscle.fem.contact import ContactError, ContactPair, check_facing, outward_cyclic
from lambdamuscle.fem.contact_search import facet_areas
from lambdamuscle.mesh.meshdata import MeshData
from lambdamuscle.mesh.sets import boundary_face_normals
from lambdamuscle.modelfile.errors import ModelFileError, suggest

__all__ = ["check_contact_sets", "contact_pairs"]


def _facing(f):
    return None if f is None else (tuple(float(c) for c in f.direction), float(f.min_cos))


def check_contact_sets(model, md: MeshData) -> None:
    """Each surface names a node set holding whole boundary faces (facing the given way), and
    the two surfaces face each other (:func:`~lambdamuscle.fem.contact.check_facing`)."""
    faces = None
    for i, c in enumerate(getattr(model.spec, "contact", [])):
        sides = []
        for side in ("a", "b"):
            name = getattr(c, f"surface_{side}")
            path = ("contact", i, f"surface_{side}")
            if name not in md.node_sets:
                known = ", ".join(sorted(md.node_sets)) or "none"
                raise ModelFileError(f"unknown surface set: no node set of that name"
                                     f"{suggest(name, md.node_sets)}; known node sets: {known}",
                                     file=model.file, path=path, value=name)
            if faces is None:
                faces, normals = boundary_face_normals(md)
            inside = np.isin(faces, md.node_sets[name]).all(axis=1)
            facing = _facing(getattr(c, f"facing_{side}"))
            if facing is not None:
                d = np.asarray(facing[0]) / max(np.linalg.norm(facing[0]), 1e-300)
                inside &= normals @ d > facing[1]
            if not inside.any():
                raise ModelFileError("a contact surface is the boundary faces whose nodes are "
                                     "all in the node set" + (" and that face that way"
                                                              if facing else "")
                                     + "; this set holds no such face", file=model.file,
                                     path=path, value=name)
            sides.append(outward_cyclic(faces[inside], md.points, normals[inside]))
        fa, fb = sides
        h = float(np.sqrt(np.concatenate([facet_areas(md.points[fa]),
                                          facet_areas(md.points[fb])]).mean()))
        radius = c.search_radius if c.search_radius is not None else 3.0 * h
        try:
            check_facing(c.name, c.surface_a, c.surface_b, md.points, fa, md.points, fb,
                         radius)
        except ContactError as exc:
            raise ModelFileError(str(exc), file=model.file, path=("contact", i),
                                 value=c.name) from None


def contact_pairs(model, md: MeshData) -> list[ContactPair]:
    """The model's contact pairs (after :func:`check_contact_sets`)."""
    check_contact_sets(model, md)
    return [ContactPair(c.name, c.surface_a, c.surface_b, penalty=c.penalty,
                        modulus=c.modulus, factor=c.factor, facing_a=_facing(c.facing_a),
                        facing_b=_facing(c.facing_b), two_pass=c.two_pass,
                        search_radius=c.search_radius, method=c.method,
                        penetration_tol=c.penetration_tol,
                        max_augmentations=c.max_augmentations)
            for c in getattr(model.spec, "contact", [])]
