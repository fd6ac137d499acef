"""Frictionless deformable-deformable contact between two surfaces of one mesh, two-pass
node-to-surface, by an augmented Lagrangian (the default) or a pure penalty (Wriggers,
"Computational Contact Mechanics", 2nd ed., 2006, ch. 4, 5 and 9; Laursen 2002, ch. 5;
Simo & Laursen 1992, Comput. Struct. 42: 97-116).

Pass A->B: every node s of surface A (the slave) finds its closest point on surface B (the
master; :mod:`.contact_search`) in the current configuration; with n the master's outward
normal there and N_i its facet's shape functions,

    g_N = (x_s - sum_i N_i x_i) . n           (< 0: penetration)
    p   = eps <-g_N>                           (Pa; <a> = max(a, 0))
    Pi  = 1/2 eps w A_s <-g_N>^2              (A_s: the node's share of A's reference area)

and pass B->A the same with the roles swapped; w = 1/2 in each pass (``two_pass``, the
default: neither surface is master, and the total force is the mean of the two passes) or
w = 1 with A as the only slave. The residual gains dPi/du:

    R_s += -eps w A_s <-g_N> n,   R_i += eps w A_s <-g_N> N_i n

and the tangent eps w A_s H(-g_N) B B^T, B = [n, -N_1 n, ..., -N_4 n] (the variation of g_N
with the projection and the normal held: exact to first order, dg_N = (du_s - N_i du_i) . n,
since x_s - S is normal to the surface at the closest point; the neglected second variation
is the pressure times the surface's curvature and rotation, p / eps relative to the kept
part, so Newton converges linearly with that small rate: see the tests).

Penalty eps (Pa/m): ``penalty``, or ``factor * modulus / h`` with h = sqrt(mean facet area)
of the pair's two surfaces (factor 100 for ``method = "penalty"``, 10 for the augmented
Lagrangian); with the pure penalty the penetration is about p h / (factor E), i.e.
h / factor times the tissue's strain under the contact pressure.

Augmented Lagrangian (``method = "augmented-lagrangian"``, the default): every slave point
of each pass carries a multiplier lambda_N >= 0 (Pa, a pressure), and

    p   = <lambda_N + eps (-g_N)>              (Pa)
    Pi  = w A_s <lambda_N - eps g_N>^2 / (2 eps)

so the residual and tangent are the penalty's with eps <-g_N> replaced by p, and a point is
active where lambda_N - eps g_N > 0. Newton solves the step with the multipliers held; then
(Uzawa, Simo & Laursen 1992, box 2; the augmentation loop of FEBio's sliding contact)

    lambda_N <- p   at every point of the pass (0 where it projects onto nothing)

and Newton solves again, until the largest penetration max(-g_N) of the pair, and the
largest open gap g_N of a point that still carries pressure (a stale multiplier), are at
most ``penetration_tol`` (m) over the points in full contact (share 1), or
``max_augmentations`` updates are spent: then the step has
failed (the stepper cuts it back) with a message that says so. At convergence p is the
Lagrange multiplier of the discrete problem up to the remaining penetration: p - lambda_N =
eps (-g_N) <= eps tol. The multipliers are history (:meth:`ContactSet.save`/``restore``:
kept from step to step as the next step's first guess, in checkpoints, restored on
cut-back); a point that leaves contact (p = 0 or off the other surface) gets lambda_N = 0
after the solve. They live on the gathered surfaces, so every rank holds the same values.
A point in an edge ramp of the share below (0 < s < 1: past the other surface's edge, or
where the normals turn) keeps lambda_N = 0 and acts as a penalty s eps <-g_N>: there the
"penetration" is the distance below the other surface's edge line, which no multiplier
can remove (closure gesture, t = 0.147 s: 0.32 mm at s = 0.23, unchanged by 10 updates
while lambda_N grew to 0.18 MPa, with the earlier projection, which stopped short of
minima on a facet's edge; with the present one the closure DFM's largest edge-ramp value
over 1 s is 0.031 mm); it is reported apart (``max_penetration_edge_m``).

Surfaces may share nodes (two surfaces of one body meeting at a fold, the lips'
commissures): a shared node is not its own master, so it takes no part as a slave in
either pass (share 0); it stays a node of the other surface's facets.

A point takes part (with a share s in [0, 1] of its pressure and stiffness) when its
projection lies on the master surface (s = 1 for a tangential offset of x_s - S below
``tangential_tolerance`` h, falling linearly to 0 at twice that: beyond the master's edge),
the surfaces face each other there (s = 1 for a cosine of the slave's nodal normal with the
master's below -0.2, falling to 0 at 0) and it lies within ``search_radius`` of it. The
shares keep the force continuous where a point slides off the other surface's edge (the
lips' commissures); their own variation is left out of the tangent.

Evaluation cost (every residual of Newton's iterations evaluates the contact): the
candidate facets of a slave point (the 8 nearest centres) come from a kd-tree search that
is kept while no point or facet centre has moved past a limit since it
(:class:`~.contact_search.FacetSearch`: ``search_move`` h, and less where the kept
candidates would not prove the nearest 8 among them: then the same candidates as a new
search, exactly); the points whose nearest centre is farther than sqrt(radius^2 +
(2 tol)^2) plus the facets' reach cannot take part and are not projected; the
projections start from the last evaluation's closest points on the same facets
(``warm_start``; the same points to round-off where the distance has one minimum on the
facet, as for the mildly warped facets of a surface in contact: a strongly warped facet
far from the point can have two, and a warm start may then end in the other one). Tests:
the kept search and warm starts against a fresh search and cold projections over a
sequence of states (tests/fem/test_contact_search.py). The per-point work (candidate
order, projections, shares, pressures, residual and tangent entries) runs in C
(:mod:`.contact_kernels`, the same operations in the same order as the NumPy reference,
which ``LAMBDAMUSCLE_CONTACT_KERNELS=0`` selects; tests/fem/test_contact_kernels.py); the
kd-tree search stays SciPy's. A non-finite surface position evaluates nothing and makes
the residual NaN at the surfaces' rows (a failed Newton iteration, not an error).

Parallel: the two surfaces are small; their facets, reference coordinates and global dofs are
gathered on every rank, every rank evaluates the whole contact, and each adds only the rows
of the residual and the tangent it owns (the same numbers on any number of ranks, up to the
order of sums). The tangent's couplings between non-neighbouring dofs go into extra entries
of the tangent's sparsity: every (node, facet) pair of the two passes whose nearest nodes lie
within ``search_radius`` in the reference configuration (``CSRMatrixAssembler(extra=...)``).
A contact outside that set (the surfaces slid further) still enters the residual, but its
tangent is left out (counted in ``contact_results()['tangent_entries_dropped']``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lambdamuscle._dolfinx import MPI, PETSc
from lambdamuscle.fem import contact_kernels
from lambdamuscle.fem.boundary import BoundaryError, Where
from lambdamuscle.fem.contact_search import (
    FacetSearch,
    candidate_pairs,
    closest_facets,
    facet_areas,
    facet_reach,
    nearest_of,
    nodal_normals,
    project,
)

if TYPE_CHECKING:
    from lambdamuscle.solvers.newton import NewtonResult

#: a point's share of the contact falls from 1 to 0 as the cosine between its own and the
#: master's normal goes from -FACING_RAMP to 0
FACING_RAMP = 0.2
#: a point with at least this share is in full contact (on the other surface, facing it)
FULL = 1.0 - 1e-12
#: the search is redone once a surface point has moved this fraction of h (FacetSearch)
SEARCH_MOVE = 0.25
#: the default search_radius in units of h: the pairs of the extra tangent pattern. 1.5 h
#: (3 h before): on the closure gesture the same iterates, with 41 % of the pattern's
#: entries and a smaller factorisation (benchmarks/face_gesture_speed.py)
SEARCH_RADIUS = 1.5
#: the contact laws of :class:`ContactPair`
METHODS = ("augmented-lagrangian", "penalty")


class ContactError(BoundaryError):
    """A contact pair refers to something that does not exist or cannot be meant."""


@dataclass
class ContactPair:
    """Frictionless contact between the boundary surfaces ``surface_a`` and ``surface_b``
    (node-set names or predicates: the boundary facets with all their nodes there;
    ``facing_a`` / ``facing_b`` = (d, c) keep only the facets whose reference outward normal
    N has N . d > c), by an augmented Lagrangian (the default) or a pure penalty. See the
    module docstring for the law, the penalty and the augmentations."""

    name: str
    surface_a: Where
    surface_b: Where
    penalty: float | None = None
    modulus: float | None = None
    #: eps = factor * modulus / h; None: 10 with the augmented Lagrangian, 100 with a penalty
    factor: float | None = None
    facing_a: tuple[tuple[float, float, float], float] | None = None
    facing_b: tuple[tuple[float, float, float], float] | None = None
    two_pass: bool = True
    #: reference distance (m) within which (node, facet) pairs get tangent entries and
    #: within which a point may touch; None: SEARCH_RADIUS h (1.5 h)
    search_radius: float | None = None
    tangential_tolerance: float = 0.25
    #: check at set-up that the two surfaces face each other at their closest points
    check_facing: bool = True
    #: "augmented-lagrangian" (multipliers, Uzawa updates) or "penalty"
    method: str = "augmented-lagrangian"
    #: augmented Lagrangian: the largest penetration (m) a converged step may keep
    penetration_tol: float = 5e-5
    #: augmented Lagrangian: the multiplier updates a step may take
    max_augmentations: int = 10

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ContactError(f"contact name = {self.name!r}: a non-empty string")
        if self.method not in METHODS:
            raise ContactError(f"contact {self.name!r}: method = {self.method!r}; allowed: "
                               + ", ".join(repr(m) for m in METHODS))
        if self.factor is None:
            self.factor = 100.0 if self.method == "penalty" else 10.0
        if not (np.isfinite(self.penetration_tol) and self.penetration_tol > 0):
            raise ContactError(f"contact {self.name!r}: penetration_tol = "
                               f"{self.penetration_tol} must be a finite length > 0 (m)")
        if isinstance(self.max_augmentations, bool) or \
                int(self.max_augmentations) != self.max_augmentations or \
                self.max_augmentations < 0:
            raise ContactError(f"contact {self.name!r}: max_augmentations = "
                               f"{self.max_augmentations} must be a whole number >= 0")
        self.max_augmentations = int(self.max_augmentations)
        if self.penalty is None:
            if self.modulus is None or not self.modulus > 0:
                raise ContactError(f"contact {self.name!r}: penalty = {self.penalty}, "
                                   f"modulus = {self.modulus}: give penalty (Pa/m) > 0 or "
                                   "modulus (Pa) > 0")
        elif not (np.isfinite(self.penalty) and self.penalty > 0):
            raise ContactError(f"contact {self.name!r}: penalty = {self.penalty} must be a "
                               "finite number > 0 (Pa/m)")
        if not (np.isfinite(self.factor) and self.factor > 0):
            raise ContactError(f"contact {self.name!r}: factor = {self.factor} must be > 0")
        if self.search_radius is not None and not self.search_radius > 0:
            raise ContactError(f"contact {self.name!r}: search_radius = {self.search_radius} "
                               "must be > 0 (m)")
        if not self.tangential_tolerance >= 0:
            raise ContactError(f"contact {self.name!r}: tangential_tolerance = "
                               f"{self.tangential_tolerance} must be >= 0")
        if isinstance(self.surface_a, str) and self.surface_a == self.surface_b \
                and self.facing_a == self.facing_b:
            raise ContactError(f"contact {self.name!r}: surface_a and surface_b are the same "
                               f"surface {self.surface_a!r}")


@dataclass
class _Side:
    """Duck type of what :func:`~.surface_terms.locate_facets` reads."""

    where: Where
    facing: tuple | None
    name: str


class _Surface:
    """One contact surface gathered on every rank: its nodes (global u dofs, reference
    coordinates, reference nodal areas) and facets (four node indices, cyclic, outward)."""

    def __init__(self, gdofs: np.ndarray, X: np.ndarray, facets: np.ndarray):
        self.gdofs = gdofs          # (n, 3) global dofs of u
        self.X = X                  # (n, 3) reference coordinates
        self.facets = facets        # (F, 4)
        areas = facet_areas(X[facets])
        self.facet_area = areas
        self.area = np.zeros(len(X))
        for f, a in zip(facets, areas, strict=True):
            nodes = np.unique(f)
            self.area[nodes] += a / len(nodes)
        self.h = float(np.sqrt(areas.mean()))


def _cyclic(geo: np.ndarray) -> np.ndarray:
    """Facet vertices (F, nv) in DOLFINx order -> (F, 4) cyclic (triangles repeat c)."""
    if geo.shape[1] == 4:  # tensor-product order of a quadrilateral
        cyc = geo[:, [0, 1, 3, 2]].copy()
        for k, row in enumerate(cyc):  # a degenerate hexahedron's facet: drop the repeat
            u = [v for i, v in enumerate(row) if v != row[i - 1]]
            if len(u) == 3:
                cyc[k] = [u[0], u[1], u[2], u[2]]
        return cyc
    return np.column_stack([geo[:, 0], geo[:, 1], geo[:, 2], geo[:, 2]])


class ContactSet:
    """The contact pairs of a problem: set-up, residual and tangent contributions, results.

    ``add_residual(b)`` (b: the local residual array, owned and ghost) and
    ``coo_pattern()`` / ``coo_values()`` (the extra tangent entries, global indices, rows
    owned here) are what the Newton solver calls; both evaluate the contact at the current
    state (collective)."""

    def __init__(self, problem, pairs: Sequence[ContactPair]):
        self.problem = problem
        self.pairs = list(pairs)
        names = [p.name for p in self.pairs]
        if len(set(names)) != len(names):
            raise ContactError(f"contact names must be unique: {names}")
        self._built = False
        self.dropped = 0
        self.nonfinite = False
        #: per pair, per pass: the multipliers lambda_N (Pa) of the slave points (augmented
        #: Lagrangian; zeros for a penalty pair)
        self._lam: list[list[np.ndarray]] | None = None
        #: per pair: the augmentations of the last solve
        self.augmentations: list[int] = [0] * len(self.pairs)
        #: contact evaluations (search + projection) done, and those saved because the
        #: state had not changed
        self.evaluations = 0
        self.reused = 0
        #: the candidate facets of the slave points are searched again once a point or a
        #: facet centre has moved more than search_move * h since the last search
        #: (:class:`~.contact_search.FacetSearch`; 0: a search at every evaluation)
        self.search_move = SEARCH_MOVE
        #: the projections start from the last evaluation's closest points on the same
        #: facets (False: from the facets' centres)
        self.warm_start = True

    # ------------------------------------------------------------------ set-up
    def build(self) -> None:
        if self._built:
            return
        from lambdamuscle.fem.surface_terms import locate_facets

        pr = self.problem
        mesh = pr.mesh
        self.comm = mesh.comm
        W = pr.W
        im = W.dofmap.index_map
        bs = W.dofmap.index_map_bs
        self._r0 = im.local_range[0] * bs
        self._r1 = im.local_range[1] * bs
        self._nglobal = im.size_global * bs
        geo_dofs = self._geometry_dofs()
        n_owned_facets = mesh.topology.index_map(mesh.topology.dim - 1).size_local
        self.surfaces: list[tuple[_Surface, _Surface]] = []
        self._shared_nodes: dict = {}
        for pair in self.pairs:
            sides = []
            for where, facing, tag in ((pair.surface_a, pair.facing_a, "surface_a"),
                                       (pair.surface_b, pair.facing_b, "surface_b")):
                try:
                    f, geo, unit, _, _ = locate_facets(
                        pr.fm, _Side(where, facing, f"contact {pair.name!r} {tag}"))
                except BoundaryError as exc:
                    raise ContactError(str(exc)) from None
                owned = f < n_owned_facets
                sides.append(self._gather(geo[owned], unit[owned], geo_dofs, im, bs))
            self.surfaces.append(tuple(sides))
        self._eps = []
        for pair, (a, b) in zip(self.pairs, self.surfaces, strict=True):
            h = float(np.sqrt(np.concatenate([a.facet_area, b.facet_area]).mean()))
            eps = float(pair.penalty) if pair.penalty is not None else \
                pair.factor * float(pair.modulus) / h
            radius = pair.search_radius if pair.search_radius is not None else \
                SEARCH_RADIUS * h
            self._eps.append((eps, h, radius))
            if pair.check_facing:  # over the points within 3 h of the closest (as before)
                self._check_facing(pair, a, b, pair.search_radius if pair.search_radius
                                   is not None else 3.0 * h)
        self._bc_mask_setup()
        self._pattern_setup()
        self._searches = [[FacetSearch(move=self.search_move * self._eps[i][1])
                           for _ in self._passes(i)] for i in range(len(self.pairs))]
        self._pass_masters = [[m for _, m, *_ in self._passes(i)]
                              for i in range(len(self.pairs))]
        self._last_proj = [[None for _ in self._passes(i)] for i in range(len(self.pairs))]
        self._built = True
        shapes = [[len(s.X) for s, *_ in self._passes(i)] for i in range(len(self.pairs))]
        if self._lam is None or [[len(v) for v in pair] for pair in self._lam] != shapes:
            self._lam = [[np.zeros(n) for n in pair] for pair in shapes]
        self.update()

    def _geometry_dofs(self) -> np.ndarray:
        """(n_geometry_nodes, 3) local dofs of w holding u at each local geometry node."""
        from scipy.spatial import cKDTree

        pr = self.problem
        V, mapping = pr.displacement_space()
        x = V.tabulate_dof_coordinates()
        blocks = np.arange(3 * len(x)).reshape(-1, 3)
        tol = 1e-9 * pr.fm.bounding_box_diagonal()
        # through the cells (bodies touching at coincident nodes keep their own dofs): the
        # first dofs of a cell are its vertices', in the geometry's order
        gmap = pr.mesh.geometry.dofmaps[0]
        vmap = V.dofmap.list
        nn = gmap.shape[1]
        idx = np.full(len(pr.mesh.geometry.x), -1, dtype=np.int64)
        if vmap.shape[1] >= nn:
            idx[gmap.ravel()] = vmap[:, :nn].ravel()
            ok = idx >= 0
            if not ok.all() or np.any(np.linalg.norm(x[idx] - pr.mesh.geometry.x, axis=1)
                                      > tol):
                idx[:] = -1
        if np.any(idx < 0):
            d, idx = cKDTree(x).query(pr.mesh.geometry.x)
            if np.any(d > tol):
                raise ContactError("contact: a geometry node carries no displacement dof")
        return mapping[blocks[idx]]

    def _gather(self, geo, unit, geo_dofs, im, bs) -> _Surface:
        """The owned facets of every rank, as one :class:`_Surface` (same on all ranks)."""
        pr = self.problem
        X = pr.mesh.geometry.x[:, :3]
        cyc = _cyclic(geo)
        if len(cyc):
            Xf = X[cyc]
            n = np.cross(Xf[:, 2] - Xf[:, 0], Xf[:, 3] - Xf[:, 1])
            flip = np.einsum("ij,ij->i", n, unit) < 0
            cyc[flip] = cyc[flip][:, [0, 3, 2, 1]]
        ldofs = geo_dofs[cyc]  # (F, 4, 3) local dofs of w
        blocks = ldofs // bs
        g = im.local_to_global(blocks.ravel().astype(np.int32)).reshape(blocks.shape)
        gd = g * bs + ldofs % bs
        parts = self.comm.allgather((gd, X[cyc]))
        gd = np.concatenate([p[0] for p in parts]).reshape(-1, 4, 3)
        Xf = np.concatenate([p[1] for p in parts]).reshape(-1, 4, 3)
        keys, first, inverse = np.unique(gd[:, :, 0].ravel(), return_index=True,
                                         return_inverse=True)
        nodes_X = Xf.reshape(-1, 3)[first]
        nodes_gd = gd.reshape(-1, 3)[first]
        # a partition-independent order: by reference coordinates
        order = np.lexsort(nodes_X.T[::-1])
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        facets = rank[inverse].reshape(-1, 4)
        facets = facets[np.lexsort(np.sort(facets, axis=1).T[::-1])]
        return _Surface(nodes_gd[order], nodes_X[order], facets)

    def _check_facing(self, pair: ContactPair, a: _Surface, b: _Surface, radius) -> None:
        check_facing(pair.name, pair.surface_a, pair.surface_b, a.X, a.facets, b.X, b.facets,
                     radius)

    def _bc_mask_setup(self) -> None:
        """Per pair and side: which of the surface's dofs are Dirichlet dofs (any rank)."""
        owned_bc = []
        for bc in self.problem.bcs:
            dofs, first_ghost = bc.dof_indices()
            owned_bc.append(np.asarray(dofs[:first_ghost], dtype=np.int64) + self._r0)
        owned_bc = np.concatenate(owned_bc) if owned_bc else np.zeros(0, dtype=np.int64)
        self._bc = []
        for a, b in self.surfaces:
            masks = []
            for s in (a, b):
                m = np.isin(s.gdofs, owned_bc).astype(np.int32)
                self.comm.Allreduce(MPI.IN_PLACE, m, op=MPI.MAX)
                masks.append(m.astype(bool))
            self._bc.append(tuple(masks))

    def _passes(self, i: int):
        """(slave, master, slave bc mask, master bc mask, weight) of pair i's passes."""
        a, b = self.surfaces[i]
        ma, mb = self._bc[i]
        if self.pairs[i].two_pass:
            return [(a, b, ma, mb, 0.5), (b, a, mb, ma, 0.5)]
        return [(a, b, ma, mb, 1.0)]

    def _pattern_setup(self) -> None:
        keys = []
        for i in range(len(self.pairs)):
            radius = self._eps[i][2]
            for s, m, _, _, _ in self._passes(i):
                si, fi = candidate_pairs(s.X, m.facets, m.X, radius)
                if len(si) == 0:
                    continue
                dofs = np.concatenate([s.gdofs[si][:, None, :], m.gdofs[m.facets[fi]]],
                                      axis=1).reshape(len(si), 15)
                rows = np.repeat(dofs, 15, axis=1)
                cols = np.tile(dofs, (1, 15))
                own = (rows >= self._r0) & (rows < self._r1)
                keys.append(rows[own].astype(np.int64) * self._nglobal + cols[own])
        self._keys = np.unique(np.concatenate(keys)) if keys else np.zeros(0, dtype=np.int64)

    # ------------------------------------------------------------------ evaluation
    def _gather_u(self, s: _Surface) -> np.ndarray:
        own = (s.gdofs >= self._r0) & (s.gdofs < self._r1)
        u = np.zeros(s.gdofs.shape)
        u[own] = self.problem.w.x.array[s.gdofs[own] - self._r0]
        self.comm.Allreduce(MPI.IN_PLACE, u, op=MPI.SUM)
        return u

    def _closest(self, i: int, k: int, xs: np.ndarray, xm: np.ndarray, radius: float,
                 tol: float):
        """Pass k of pair i: each slave point's closest point on the master surface (the
        best of the facets with the 8 nearest centres, as :func:`closest_facets`), for
        the points that can touch: a point takes part only where |x_s - S| <
        sqrt(radius^2 + (2 tol)^2) (|g_N| <= radius, tangential offset < 2 tol), and
        |x_s - S| >= |x_s - c_F| - r_F for the facet's centre c_F and reach r_F
        (:func:`facet_reach`), so the points whose nearest centre lies farther than that
        bound plus r_F are left out (facet -1, g = inf, near False). Returns (facet, N, n,
        d, g, near)."""
        m = self._pass_masters[i][k]
        Xf = xm[m.facets]
        centres = Xf.mean(axis=1)
        cand, cdist = self._searches[i][k].candidates(xs, centres)
        reach = float(np.hypot(radius, 2.0 * tol)) * (1.0 + 1e-9) + \
            facet_reach(Xf) * (1.0 + 1e-9)
        near = cdist[:, 0] <= reach
        sel = np.flatnonzero(near)
        P = len(xs)
        f = np.full(P, -1, dtype=np.int64)
        N, n, d = np.zeros((P, 4)), np.zeros((P, 3)), np.zeros((P, 3))
        g = np.full(P, np.inf)
        if len(sel):
            c = cand[sel]
            kk = c.shape[1]
            start = None
            if self.warm_start:  # from the last projection onto the same facet
                last = self._last_proj[i][k]
                start = (np.zeros(c.shape), np.zeros(c.shape))
                if last is not None and last[0].shape[1] == kk:
                    lc, lxi, leta = last
                    same = lc[sel] == c
                    start[0][same], start[1][same] = lxi[sel][same], leta[sel][same]
                start = (start[0].ravel(), start[1].ravel())
            xi, eta, Nk, nk, dk, gk = project(np.repeat(xs[sel], kk, axis=0),
                                              Xf[c.ravel()], start=start)
            if self.warm_start:
                keep = (np.full((P, kk), -1, dtype=np.int64), np.zeros((P, kk)),
                        np.zeros((P, kk)))
                keep[0][sel], keep[1][sel], keep[2][sel] = c, xi.reshape(-1, kk), \
                    eta.reshape(-1, kk)
                self._last_proj[i][k] = keep
            best = nearest_of(np.linalg.norm(dk, axis=1).reshape(len(sel), kk))
            pick = np.arange(len(sel)) * kk + best
            f[sel] = c[np.arange(len(sel)), best]
            N[sel], n[sel], d[sel], g[sel] = Nk[pick], nk[pick], dk[pick], gk[pick]
        return f, N, n, d, g, near

    def update(self) -> None:
        """Evaluate every pass at the current state (collective). The search and the
        projections are redone only when the surfaces' displacements or the multipliers
        changed since the last evaluation (Newton's residual and tangent at one state
        share one)."""
        us = [(self._gather_u(a), self._gather_u(b)) for a, b in self.surfaces]
        key = (us, [[v.copy() for v in pair] for pair in self._lam])
        last = getattr(self, "_key", None)
        if last is not None and all(
                np.array_equal(x, y) for p, q in zip(last[0], key[0], strict=True)
                for x, y in zip(p, q, strict=True)) and all(
                np.array_equal(x, y) for p, q in zip(last[1], key[1], strict=True)
                for x, y in zip(p, q, strict=True)):
            self.reused += 1
            return
        self._key = key
        self.evaluations += 1
        compiled = contact_kernels.enabled()
        self.state = []
        #: a surface position is not finite (a NaN update): no contact is evaluated and
        #: the residual is NaN at the surfaces' rows (a failed Newton iteration)
        self.nonfinite = not all(np.isfinite(u).all() for pair in us for u in pair)
        if self.nonfinite:
            for i in range(len(self.pairs)):
                self.state.append([self._pass_nonfinite(s, m, bs_, bm, w)
                                   for s, m, bs_, bm, w in self._passes(i)])
            return
        for i in range(len(self.pairs)):
            eps, h, radius = self._eps[i]
            tol = self.pairs[i].tangential_tolerance * h
            a, b = self.surfaces[i]
            ua, ub = us[i]
            x = {id(a): a.X + ua, id(b): b.X + ub}
            passes = []
            for k, (s, m, bs_, bm, w) in enumerate(self._passes(i)):
                xs, xm = x[id(s)], x[id(m)]
                evaluate = self._pass_compiled if compiled else self._pass_numpy
                p = evaluate(i, k, s, m, xs, xm, w, eps, radius, tol)
                p.update(slave=s, master=m, bc_s=bs_, bc_m=bm, weight=w)
                passes.append(p)
            self.state.append(passes)

    @staticmethod
    def _pass_nonfinite(s: _Surface, m: _Surface, bs_, bm, w: float) -> dict:
        """A pass at a non-finite state: no point valid, the gaps NaN."""
        P = len(s.X)
        none = np.zeros(P, dtype=bool)
        return dict(slave=s, master=m, bc_s=bs_, bc_m=bm, weight=w,
                    facet=np.full(P, -1, dtype=np.int64), N=np.zeros((P, 4)),
                    n=np.zeros((P, 3)), g=np.full(P, np.nan), valid=none, active=none,
                    share=np.zeros(P), pressure=np.zeros(P), raw=np.zeros(P),
                    force=np.zeros(P))

    def _pass_numpy(self, i: int, k: int, s: _Surface, m: _Surface, xs: np.ndarray,
                    xm: np.ndarray, w: float, eps: float, radius: float, tol: float) -> dict:
        """Pass k of pair i at slave positions xs, master positions xm (the NumPy
        reference of :meth:`_pass_compiled`): facet, N, n, g, valid, active, share,
        pressure, raw, force per slave point."""
        f, N, n, d, g, near = self._closest(i, k, xs, xm, radius, tol)
        ns = nodal_normals(s.facets, xs, len(xs))
        share = np.zeros(len(xs))
        # the point's share: 1 on the master surface and facing it, going to 0
        # continuously beyond its edge (tangential offset tol .. 2 tol) and as the
        # normals turn (cos -FACING_RAMP .. 0), so no force jumps on or off
        dn, gn, nn = d[near], g[near], n[near]
        tangential = np.linalg.norm(dn - gn[:, None] * nn, axis=1)
        nsn = ns[near]
        cos = nsn[:, 0] * nn[:, 0] + nsn[:, 1] * nn[:, 1] + nsn[:, 2] * nn[:, 2]
        share[near] = np.clip(2.0 - tangential / max(tol, 1e-300), 0.0, 1.0) * \
            np.clip(-cos / FACING_RAMP, 0.0, 1.0) * (np.abs(gn) <= radius)
        share[self._shared(s, m)] = 0.0  # a node is not its own master
        valid = share > 0
        # p = <lambda_N - eps g_N> (lambda_N = 0: the penalty)
        raw = np.zeros(len(xs))
        raw[valid] = np.maximum(self._lam[i][k][valid] - eps * g[valid], 0.0)
        active = raw > 0
        pressure = raw * share
        return dict(facet=f, N=N, n=n, g=g, valid=valid, active=active, share=share,
                    pressure=pressure, raw=raw, force=pressure * w * s.area)

    def _pass_compiled(self, i: int, k: int, s: _Surface, m: _Surface, xs: np.ndarray,
                       xm: np.ndarray, w: float, eps: float, radius: float,
                       tol: float) -> dict:
        """Pass k of pair i as :meth:`_pass_numpy`, the per-point work in C
        (:mod:`.contact_kernels`; the kd-tree search stays :class:`FacetSearch`'s)."""
        mod = contact_kernels.kernels()
        ffi, lib = mod.ffi, mod.lib
        ptr = contact_kernels.ptr
        P = len(xs)
        centres, fr = contact_kernels.facet_centres(m.facets, xm)
        reach = float(np.hypot(radius, 2.0 * tol)) * (1.0 + 1e-9) + fr * (1.0 + 1e-9)
        search = self._searches[i][k]
        kept = np.ascontiguousarray(search.kept_candidates(xs, centres), dtype=np.int64)
        kk = int(min(search.k, len(centres)))
        ns = contact_kernels.nodal_normals(s.facets, xs)
        warm = bool(self.warm_start)
        last = self._last_proj[i][k] if warm else None
        if last is None or last[0].shape != (P, kk):
            last = (np.full((P, kk), -1, dtype=np.int64), np.zeros((P, kk)),
                    np.zeros((P, kk)))
        if warm:
            self._last_proj[i][k] = last
        shared = self._shared(s, m).view(np.uint8)
        lam = np.ascontiguousarray(self._lam[i][k], dtype=float)
        f = np.empty(P, dtype=np.int64)
        N, n = np.empty((P, 4)), np.empty((P, 3))
        g, share, raw, pressure, force = (np.empty(P) for _ in range(5))
        flags = np.empty(P, dtype=np.uint8)
        rc = lib.lm_contact_pass(
            P, ptr(ffi, xs), ptr(ffi, ns), ptr(ffi, xm), ptr(ffi, m.facets),
            ptr(ffi, centres), reach, kept.shape[1], ptr(ffi, kept), kk, int(warm),
            ptr(ffi, last[0]), ptr(ffi, last[1]), ptr(ffi, last[2]), ptr(ffi, shared),
            ptr(ffi, lam), ptr(ffi, s.area), float(eps), float(w), float(tol),
            float(radius), FACING_RAMP, ptr(ffi, f), ptr(ffi, N), ptr(ffi, n), ptr(ffi, g),
            ptr(ffi, share), ptr(ffi, raw), ptr(ffi, pressure), ptr(ffi, force),
            ptr(ffi, flags))
        if rc != 0:
            raise ContactError(f"contact {self.pairs[i].name!r}: the compiled pass needs "
                               f"at most 64 candidate facets and 256 kept ones (k = {kk}, "
                               f"kept = {kept.shape[1]})")
        return dict(facet=f, N=N, n=n, g=g, valid=(flags & 2) != 0,
                    active=(flags & 4) != 0, share=share, pressure=pressure, raw=raw,
                    force=force, flags=flags)

    def _shared(self, s: _Surface, m: _Surface) -> np.ndarray:
        """Which slave nodes of ``s`` are nodes of the master ``m`` too (surfaces that meet
        at a fold): they take no part in that pass (kept from the first call)."""
        cache = self.__dict__.setdefault("_shared_nodes", {})
        key = (id(s), id(m))
        if key not in cache:
            cache[key] = np.ascontiguousarray(np.isin(s.gdofs[:, 0], m.gdofs[:, 0]))
        return cache[key]

    # ------------------------------------------------------------------ augmented Lagrangian
    @property
    def augmented(self) -> list[int]:
        """Indices of the augmented-Lagrangian pairs."""
        return [i for i, p in enumerate(self.pairs) if p.method == "augmented-lagrangian"]

    def penetration(self, i: int, edge: bool = False) -> float:
        """The largest penetration max(-g_N) (m, >= 0) of pair i over its points in full
        contact (share 1: on the other surface and facing it), at the last :meth:`update`;
        ``edge``: over the points of the edge ramps (0 < share < 1) instead."""
        keep = [p["valid"] & ((p["share"] < FULL) if edge else (p["share"] >= FULL))
                for p in self.state[i]]
        gaps = [p["g"][k] for p, k in zip(self.state[i], keep, strict=True)]
        gaps = np.concatenate(gaps) if gaps else np.zeros(0)
        return max(0.0, -float(gaps.min())) if len(gaps) else 0.0

    def violation(self, i: int) -> float:
        """How far pair i is from the Lagrange answer (m), over its points in full contact:
        the largest penetration, or the largest open gap of a point that still carries
        pressure (a stale multiplier)."""
        worst = self.penetration(i)
        for p in self.state[i]:
            held = p["active"] & (p["share"] >= FULL)
            if held.any():
                worst = max(worst, float(p["g"][held].max()))
        return worst

    def augment(self, i: int) -> None:
        """Uzawa update of pair i's multipliers at the last :meth:`update`: lambda_N <- p
        (the raw pressure <lambda_N - eps g_N>, before the share) at the points in full
        contact; 0 elsewhere (the edge ramps act as a penalty)."""
        for k, p in enumerate(self.state[i]):
            self._lam[i][k] = np.where(p["share"] >= FULL, p["raw"], 0.0)

    def solve(self, newton: Callable[[bool], NewtonResult]) -> NewtonResult:
        """``newton(first)`` (a Newton solve with the multipliers held; ``first`` False for
        the re-solves after an augmentation, which start from the last solution) inside the
        augmentation
        loop: after each converged solve the multipliers of every augmented-Lagrangian pair
        whose penetration exceeds its ``penetration_tol`` are updated and Newton solves
        again; a pair still above its tolerance after ``max_augmentations`` updates makes
        the solve a failed one (converged False, the reason names the pair). Returns the
        last Newton result with the iterations and residual norms of all the solves."""
        al = self.augmented
        self.augmentations = [0] * len(self.pairs)
        if not al:
            return newton(True)
        iterations, norms, updates, energies = 0, [], [], []
        while True:
            res = newton(sum(self.augmentations) == 0)
            iterations += res.iterations
            norms += list(res.residual_norms)
            updates += list(res.update_norms)
            energies += list(res.energy_norms)
            res.iterations = iterations
            res.residual_norms, res.update_norms, res.energy_norms = norms, updates, energies
            if not res.converged:
                return res
            self.update()
            self._release(al)
            over = [i for i in al if self.violation(i) > self.pairs[i].penetration_tol]
            if not over:
                return res
            spent = [i for i in over if self.augmentations[i] >= self.pairs[i].max_augmentations]
            if spent:
                i = spent[0]
                pair = self.pairs[i]
                res.converged = False
                res.reason = (f"contact {pair.name!r} (augmented Lagrangian): penetration "
                              f"(or pressed open gap) {self.violation(i):.3g} m still above "
                              f"penetration_tol = "
                              f"{pair.penetration_tol:.3g} m after max_augmentations = "
                              f"{pair.max_augmentations} multiplier updates")
                return res
            for i in over:
                self.augment(i)
                self.augmentations[i] += 1

    def _release(self, pairs: list[int]) -> None:
        """lambda_N = 0 at the points without pressure (they left contact, or project onto
        nothing): the equilibrium does not change, the multiplier is not kept."""
        for i in pairs:
            for k, p in enumerate(self.state[i]):
                self._lam[i][k][~p["active"]] = 0.0

    def save(self) -> list:
        """The multipliers (a copy; [] before set-up): a state holder of the problem."""
        if self._lam is None:
            return []
        return [[v.copy() for v in pair] for pair in self._lam]

    def restore(self, state: list) -> None:
        """Set the multipliers saved by :meth:`save` (from a checkpoint too)."""
        if not state:
            self._lam = None
            if self._built:
                self._lam = [[np.zeros(len(s.X)) for s, *_ in self._passes(i)]
                             for i in range(len(self.pairs))]
            return
        shapes = None if not self._built else \
            [[len(s.X) for s, *_ in self._passes(i)] for i in range(len(self.pairs))]
        lam = [[np.array(v, dtype=float) for v in pair] for pair in state]
        if shapes is not None and [[len(v) for v in pair] for pair in lam] != shapes:
            raise ContactError("contact multipliers: the saved state does not match the "
                               f"contact surfaces (sizes {[[len(v) for v in p] for p in lam]}"
                               f", expected {shapes})")
        self._lam = lam

    def multipliers(self) -> dict[str, list[np.ndarray]]:
        """Per pair: its passes' multipliers lambda_N (Pa), in the slave surfaces' node
        order (copies; the same on every rank)."""
        if not self._built:
            self.build()
        return {p.name: [v.copy() for v in lam] for p, lam in zip(self.pairs, self._lam,
                                                                   strict=True)}

    def add_residual(self, b: np.ndarray) -> None:
        """Add the contact forces to the local residual array b (owned rows only)."""
        self.update()
        if self.nonfinite:
            for a, c in self.surfaces:
                for srf in (a, c):
                    d = srf.gdofs[(srf.gdofs >= self._r0) & (srf.gdofs < self._r1)]
                    b[d - self._r0] = np.nan
            return
        if contact_kernels.enabled():
            self._add_residual_compiled(b)
            return
        for passes in self.state:
            for p in passes:
                act = np.flatnonzero(p["active"])
                if len(act) == 0:
                    continue
                s, m = p["slave"], p["master"]
                fn = p["force"][act, None] * p["n"][act]           # (k, 3)
                dofs = np.concatenate([s.gdofs[act][:, None, :],
                                       m.gdofs[m.facets[p["facet"][act]]]], axis=1)
                vals = np.concatenate([-fn[:, None, :],
                                       p["N"][act][:, :, None] * fn[:, None, :]], axis=1)
                dofs, vals = dofs.ravel(), vals.ravel()
                own = (dofs >= self._r0) & (dofs < self._r1)
                np.add.at(b, dofs[own] - self._r0, vals[own])

    @staticmethod
    def _flags(p: dict) -> np.ndarray:
        """The compiled pass's point flags (bit 2: active) of a pass's state."""
        flags = p.get("flags")
        return flags if flags is not None else (p["active"].astype(np.uint8) * 4)

    def _add_residual_compiled(self, b: np.ndarray) -> None:
        """:meth:`add_residual`'s scatter in C (:mod:`.contact_kernels`)."""
        mod = contact_kernels.kernels()
        ffi, ptr = mod.ffi, contact_kernels.ptr
        bp = ptr(ffi, b)
        for passes in self.state:
            for p in passes:
                s, m = p["slave"], p["master"]
                mod.lib.lm_contact_residual(
                    len(s.X), ptr(ffi, self._flags(p)), ptr(ffi, p["force"]),
                    ptr(ffi, p["n"]), ptr(ffi, p["N"]), ptr(ffi, p["facet"]),
                    ptr(ffi, s.gdofs), ptr(ffi, m.gdofs), ptr(ffi, m.facets), self._r0,
                    self._r1, bp)

    def _coo_values_compiled(self) -> tuple[np.ndarray, int]:
        """:meth:`coo_values`'s entries in C (:mod:`.contact_kernels`): (values, entries
        outside the pattern on this rank)."""
        mod = contact_kernels.kernels()
        ffi, ptr = mod.ffi, contact_kernels.ptr
        out = np.zeros(len(self._keys))
        rowptr, cols = self._pattern_rows()
        dropped = 0
        for i, passes in enumerate(self.state):
            eps = self._eps[i][0]
            for p in passes:
                s, m = p["slave"], p["master"]
                dropped += int(mod.lib.lm_contact_tangent(
                    len(s.X), ptr(ffi, self._flags(p)), ptr(ffi, p["share"]),
                    ptr(ffi, s.area), float(eps), float(p["weight"]), ptr(ffi, p["n"]),
                    ptr(ffi, p["N"]), ptr(ffi, p["facet"]), ptr(ffi, s.gdofs),
                    ptr(ffi, m.gdofs), ptr(ffi, m.facets), ptr(ffi, p["bc_s"].view(np.uint8)),
                    ptr(ffi, p["bc_m"].view(np.uint8)), self._r0, self._r1,
                    ptr(ffi, rowptr), ptr(ffi, cols), ptr(ffi, out)))
        return out, dropped

    def _pattern_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """The extra pattern by owned row: its entries of global row r are
        cols[rowptr[r - r0]:rowptr[r - r0 + 1]] (sorted, the order of ``_keys``)."""
        cached = getattr(self, "_rows_of_keys", None)
        if cached is None or cached[0] is not self._keys:
            starts = (np.arange(self._r0, self._r1 + 1, dtype=np.int64) * self._nglobal)
            rowptr = np.searchsorted(self._keys, starts).astype(np.int64)
            cols = np.ascontiguousarray(self._keys % self._nglobal, dtype=np.int64)
            cached = self._rows_of_keys = (self._keys, rowptr, cols)
        return cached[1], cached[2]

    def coo_pattern(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols): global indices of the extra tangent entries (rows owned here)."""
        rows = (self._keys // self._nglobal).astype(PETSc.IntType)
        cols = (self._keys % self._nglobal).astype(PETSc.IntType)
        return rows, cols

    def coo_values(self) -> np.ndarray:
        """The extra tangent entries at the current state, in :meth:`coo_pattern` order;
        Dirichlet rows and columns are zero."""
        self.update()
        if contact_kernels.enabled():
            out, dropped = self._coo_values_compiled()
            self.dropped = self.comm.allreduce(dropped, op=MPI.SUM)
            return out
        out = np.zeros(len(self._keys))
        dropped = 0
        for i, passes in enumerate(self.state):
            eps = self._eps[i][0]
            for p in passes:
                act = np.flatnonzero(p["active"])
                if len(act) == 0:
                    continue
                s, m = p["slave"], p["master"]
                fac = m.facets[p["facet"][act]]
                dofs = np.concatenate([s.gdofs[act][:, None, :], m.gdofs[fac]], axis=1)
                bc = np.concatenate([p["bc_s"][act][:, None, :], p["bc_m"][fac]], axis=1)
                n = p["n"][act]
                B = np.concatenate([n[:, None, :], -p["N"][act][:, :, None] * n[:, None, :]],
                                   axis=1).reshape(len(act), 15)
                B[bc.reshape(len(act), 15)] = 0.0
                coef = eps * p["weight"] * s.area[act] * p["share"][act]  # dp/d(-g)
                K = coef[:, None, None] * B[:, :, None] * B[:, None, :]
                dofs = dofs.reshape(len(act), 15)
                rows = np.repeat(dofs, 15, axis=1).ravel()
                cols = np.tile(dofs, (1, 15)).ravel()
                K = K.ravel()
                own = (rows >= self._r0) & (rows < self._r1) & (K != 0.0)
                keys = rows[own].astype(np.int64) * self._nglobal + cols[own]
                pos = np.searchsorted(self._keys, keys)
                pos = np.minimum(pos, max(len(self._keys) - 1, 0))
                found = self._keys[pos] == keys if len(self._keys) else \
                    np.zeros(len(keys), dtype=bool)
                dropped += int((~found).sum())
                np.add.at(out, pos[found], K[own][found])
        self.dropped = self.comm.allreduce(dropped, op=MPI.SUM)
        return out

    # ------------------------------------------------------------------ results
    def results(self) -> dict[str, dict]:
        """Per pair: force_N (total normal force between the surfaces), max_penetration_m
        (>= 0, over the points in full contact), max_penetration_edge_m (over the points
        of the edge ramps), active_points (node-facet contacts, both passes), min_gap_m
        (the smallest gap of a point that projects onto the other surface; < 0:
        penetration), penalty, h, tangent_entries_dropped, method, augmentations,
        max_multiplier_Pa (collective)."""
        if not self._built:
            self.build()
        self.update()
        out = {}
        for i, (pair, passes) in enumerate(zip(self.pairs, self.state, strict=True)):
            force = float(sum(p["force"].sum() for p in passes))
            gaps = np.concatenate([p["g"][p["valid"]] for p in passes])
            min_gap = float(gaps.min()) if len(gaps) else float("inf")
            out[pair.name] = {
                "force_N": force,
                "max_penetration_m": self.penetration(i),
                "max_penetration_edge_m": self.penetration(i, edge=True),
                "active_points": int(sum(int(p["active"].sum()) for p in passes)),
                "min_gap_m": min_gap,
                "penalty_Pa_per_m": self._eps[i][0],
                "h_m": self._eps[i][1],
                "tangent_entries_dropped": int(self.dropped),
                "method": pair.method,
                "augmentations": int(self.augmentations[i]),
                "max_multiplier_Pa": float(max((float(v.max()) for v in self._lam[i]
                                                if len(v)), default=0.0)),
            }
        return out

    def nodal_fields(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(reference coordinates (n, 3), gap (n,), pressure (n,)) of every contact surface
        node: the gap of its pass (0 where it projects onto nothing), the pressure eps
        <-g_N>."""
        if not self._built:
            self.build()
        self.update()
        X, gap, pres = [], [], []
        for passes in self.state:
            for p in passes:
                X.append(p["slave"].X)
                gap.append(np.where(p["valid"], p["g"], 0.0))
                pres.append(p["pressure"])
        if not X:
            return np.zeros((0, 3)), np.zeros(0), np.zeros(0)
        return np.concatenate(X), np.concatenate(gap), np.concatenate(pres)


def check_facing(name: str, where_a, where_b, Xa: np.ndarray, facets_a: np.ndarray,
                 Xb: np.ndarray, facets_b: np.ndarray, radius: float) -> None:
    """The surfaces (nodes X, facets (F, 4) cyclic, outward) must face each other where they
    are closest: at the nodes of A within ``radius`` of the closest distance, the median
    cosine of A's nodal normal with B's normal at the closest point must be < 0."""
    na = nodal_normals(facets_a, Xa, len(Xa))
    used = np.unique(facets_a)
    _, _, _, _, n, d, _ = closest_facets(Xa[used], facets_b, Xb)
    dist = np.linalg.norm(d, axis=1)
    near = dist <= dist.min() + radius
    cos = np.einsum("ij,ij->i", na[used][near], n[near])
    if not np.median(cos) < 0:
        raise ContactError(
            f"contact {name!r}: surfaces {where_a!r} and {where_b!r} do not face each other: "
            f"at their {int(near.sum())} closest points the outward normals point the same "
            f"way (median cos = {np.median(cos):.2f}, must be < 0)")


def outward_cyclic(facets: np.ndarray, X: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Facets (F, 4) in cyclic order turned so that their diagonal cross product points along
    ``normals`` (F, 3); a triangle (F, 3) repeats its last node."""
    f = np.asarray(facets)
    if f.shape[1] == 3:
        f = np.column_stack([f, f[:, 2]])
    f = f.copy()
    Xf = X[f]
    n = np.cross(Xf[:, 2] - Xf[:, 0], Xf[:, 3] - Xf[:, 1])
    flip = np.einsum("ij,ij->i", n, normals) < 0
    f[flip] = f[flip][:, [0, 3, 2, 1]]
    return f


def contact_output_fields(problem, points: np.ndarray) -> dict[str, np.ndarray]:
    """``contact_gap_m`` and ``contact_pressure_Pa`` at the output mesh's nodes ``points``
    (n, 3) (0 off the contact surfaces; nodes matched by reference coordinates); empty when
    the problem has no contact, and on the ranks whose ``points`` is None. Collective."""
    cs = getattr(problem, "contact", None)
    if cs is None:
        return {}
    from scipy.spatial import cKDTree

    X, gap, pres = cs.nodal_fields()
    if points is None:
        return {}
    g = np.zeros(len(points))
    p = np.zeros(len(points))
    if len(X):
        d, idx = cKDTree(points).query(X)
        ok = d <= 1e-9 * max(float(np.ptp(points, axis=0).max()), 1e-300)
        g[idx[ok]] = gap[ok]
        p[idx[ok]] = pres[ok]
    return {"contact_gap_m": g, "contact_pressure_Pa": p}


__all__ = ["ContactError", "ContactPair", "ContactSet", "check_facing", "contact_output_fields",
           "outward_cyclic"]
