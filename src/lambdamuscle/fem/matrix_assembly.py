"""Assemble a bilinear form into a PETSc matrix through DOLFINx's own CSR matrix.

``dolfinx.fem.petsc.assemble_matrix`` adds each cell's element matrix with
``MatSetValuesLocal``. On more than one rank every entry then goes through the MPIAIJ
insertion (the split into diagonal and off-diagonal blocks, a column lookup for the latter,
a stash for rows owned by another rank), a measurable share of the assembly on several
ranks (benchmarks/README.md).

Here the cells are assembled into a ``dolfinx.la.MatrixCSR`` of the form's sparsity,
expanded to scalar entries, ghost rows included and not scattered. Its value array goes to
PETSc in one call through the COO interface: ``MatSetPreallocationCOOLocal`` once, with the
CSR's (row, column) pairs in local numbering; ``MatSetValuesCOO`` at each assembly, which
sums the ghost-row contributions into the rows of their owners and leaves the matrix
assembled. On one rank (no ghosts) and without ``extra`` entries the PETSc matrix is made on
the CSR's own index and value arrays instead (``MatCreateSeqAIJWithArrays``): the kernels
assemble into K itself, and the entries are stored once. The result is the matrix of
``dolfinx.fem.petsc.assemble_matrix``, up to the order in which the contributions to an
entry shared by two ranks are summed. Dirichlet rows and columns are zero, with ``diag`` on
the diagonal of the owned constrained dofs, as there.

``extra``: entries that are not the form's (the couplings of contact between dofs of no
common cell): an object with ``coo_pattern()`` -> (rows, cols), global indices, called once,
and ``coo_values()`` -> their values at each assembly (summed into the matrix; it zeroes its
own Dirichlet rows and columns). The whole pattern is then given in global indices.

**The cell loop** (:class:`CellLoop`, used where it applies): the cells go through a small
compiled C loop (``fem.jit.cell_loop``) instead of ``dolfinx.fem.assemble_matrix``. For each
cell it calls the form's generated kernel (the same function DOLFINx calls) and adds the
element matrix to the CSR values at ``indptr[row] + offset``, with the offset of each of the
cell's (row, column) pairs in its row found once (a byte a pair; 255 for a pair with a
Dirichlet row or column, which is not added, as DOLFINx zeroes those rows and columns); the
diagonal of the Dirichlet dofs is then set by DOLFINx's own ``insert_diagonal``. DOLFINx
instead looks up each entry's column in its row (a binary search per entry) at every
assembly. It applies to forms with cell integrals only, of one cell type, on spaces without
dof transformations and rows of at most 254 entries; other forms take DOLFINx's assembly.
Its first assembly is compared with DOLFINx's: on any difference beyond round-off
(1e-12 of the largest entry) the loop is dropped for DOLFINx's, on every rank.
``LAMBDAMUSCLE_CELL_LOOP=0`` turns it off (to compare).

**The split tangent** (:class:`SplitKernels`, :func:`attach_split`; the rule there): where
the problem's tangent form carries one, the loop forms each cell's displacement block from
the material tangent's ingredients in its own C contraction and the rest of the element
matrix from the rest's FFCx kernel, in the same pass. Checked as the loop is (against
DOLFINx's assembly of the whole tangent); on a difference the loop goes on with the whole
tangent's kernel. It is **opt-in** (``LAMBDAMUSCLE_SPLIT_TANGENT=1``): it saves at most
15 % of cube-10's tangent assembly and nothing measurable on cube-20's, while its build (the
ingredients' expression and the rest form compiled, with a warm JIT cache) costs more than
the bench's cube runs of 31 assemblies gain (benchmarks/README.md, "The split tangent and
the powers").
"""

from __future__ import annotations

import os
import weakref
from collections.abc import Sequence

import numpy as np

from lambdamuscle._dolfinx import MPI, PETSc, dolfinx

#: the attribute of K (a weak reference to its CSRMatrixAssembler, one rank)
ASSEMBLER_ATTRIBUTE = "lambdamuscle_assembler"
#: the offset byte of a pair that is not added (a Dirichlet row or column)
SKIP = 255
#: cells a chunk when the offsets are computed (bounds the temporary arrays)
_CHUNK = 2048


class CellLoop:
    """The cells of a bilinear form's cell integrals added into a DOLFINx CSR matrix by the
    compiled loop (module docstring). ``CellLoop.applies(form, csr)`` says whether it can;
    ``add(bcs)`` adds every cell's element matrix into ``csr.data`` (not zeroed here)."""

    def __init__(self, form: dolfinx.fem.Form, csr, split: SplitKernels | None = None):
        from lambdamuscle.fem.jit import cell_loop

        self.form = form
        self.csr = csr
        self.module = cell_loop()
        V = form.function_spaces[0]  # DOLFINx's C++ space
        self.space = V
        self.bs = int(V.dofmap.bs)
        self.dofmap = np.ascontiguousarray(V.dofmap.map(), dtype=np.int32)
        geometry = form.mesh.geometry
        self.x = geometry.x  # (n, 3), read at each assembly (a moved mesh is seen)
        xdofs = geometry.dofmaps[0] if hasattr(geometry, "dofmaps") else geometry.dofmap
        self.xdofs = np.ascontiguousarray(xdofs, dtype=np.int32)
        self.indptr = np.ascontiguousarray(csr.indptr, dtype=np.int64)
        #: per integral: (its index in the kernels' form, kernel address, cells, the split
        #: part's expression or None); kernel 0: no kernel (the split part alone)
        self.split = split
        self.integrals = _integrals(form) if split is None else split.integrals(form)
        self._offsets: list[np.ndarray] | None = None
        self._bc_key: tuple | None = None
        #: a CondensedS filled by each assembly, or None
        self.condensed: CondensedS | None = None

    @staticmethod
    def applies(form: dolfinx.fem.Form, csr) -> bool:
        """Whether the loop can assemble ``form`` into ``csr`` (module docstring)."""
        if os.environ.get("LAMBDAMUSCLE_CELL_LOOP", "1").strip() in ("0", "off", "no"):
            return False
        try:
            cp = form._cpp_object
            V = form.function_spaces[0]
            if set(cp.integral_types) != {_cell()} or form.dtype != np.float64:
                return False
            if V.element.needs_dof_transformations:
                return False
            if len(form.mesh.topology.entity_types[-1]) != 1:
                return False
            nd = V.dofmap.map().shape[1] * V.dofmap.bs
            geometry = form.mesh.geometry
            xdofs = geometry.dofmaps[0] if hasattr(geometry, "dofmaps") else geometry.dofmap
            if nd > 64 or xdofs.shape[1] > 64:
                return False
            lengths = np.diff(np.asarray(csr.indptr))
            if len(lengths) and lengths.max() >= SKIP:
                return False
            ufcx = form.ufcx_form
            n = cp.num_integrals(_cell(), 0)
            if ufcx.form_integral_offsets[1] - ufcx.form_integral_offsets[0] != n:
                return False
        except (AttributeError, TypeError, IndexError):
            return False
        return True

    def _unrolled(self, cells: np.ndarray) -> np.ndarray:
        d = self.dofmap[cells].astype(np.int64)
        if self.bs == 1:
            return d
        return (self.bs * d[:, :, None] + np.arange(self.bs)).reshape(len(cells), -1)

    def _compute_offsets(self, marked: np.ndarray) -> list[np.ndarray]:
        """Per integral, (cells, nd * nd) bytes: the column offset of each pair in its row,
        SKIP where the row or the column is a Dirichlet dof; KeyError when a pair is not in
        the sparsity pattern (then the loop is not used)."""
        rowmap = np.where(marked, -1, np.arange(len(marked))).astype(np.int32)
        indices = np.ascontiguousarray(self.csr.indices, dtype=np.int32)
        return [self.offsets_of(cells, rowmap, marked.astype(np.uint8), self.indptr, indices)
                for _, _, cells, _ in self.integrals]

    def offsets_of(self, cells: np.ndarray, rowmap: np.ndarray, colskip: np.ndarray,
                   indptr: np.ndarray, indices: np.ndarray) -> np.ndarray:
        """(cells, nd * nd) byte offsets of the cells' (row, column) pairs in a CSR pattern
        (indptr, indices: columns in this rank's dof numbering, sorted in each row) whose
        row of dof a is rowmap[a] (-1: not there), SKIP where colskip; KeyError where a pair
        is missing (the compiled ``lm_offsets``)."""
        nd = self.dofmap.shape[1] * self.bs
        out = np.empty((len(cells), nd * nd), dtype=np.uint8)
        lib, ffi = self.module.lib, self.module.ffi

        def ptr(a, kind):
            return ffi.cast(kind, a.ctypes.data)

        rowmap = np.ascontiguousarray(rowmap, dtype=np.int32)
        colskip = np.ascontiguousarray(colskip, dtype=np.uint8)
        indptr = np.ascontiguousarray(indptr, dtype=np.int64)
        indices = np.ascontiguousarray(indices, dtype=np.int32)
        rc = lib.lm_offsets(len(cells), ptr(cells, "int32_t*"), ptr(self.dofmap, "int32_t*"),
                            self.dofmap.shape[1], self.bs, ptr(rowmap, "int32_t*"),
                            ptr(colskip, "uint8_t*"), ptr(indptr, "int64_t*"),
                            ptr(indices, "int32_t*"), ptr(out, "uint8_t*"))
        if rc != 0:
            raise KeyError(f"the element's pairs do not fit the pattern (code {rc})")
        return out

    def _bc_dofs(self, bcs, mark: bool = True) -> tuple[tuple, np.ndarray | None]:
        """(the conditions' identities, the marked Dirichlet dofs or None)."""
        key = []
        marked = np.zeros(len(self.indptr) - 1, dtype=bool) if mark else None
        for bc in bcs:
            V = getattr(bc, "_cpp_object", bc).function_space
            if not (V is self.space or self.space.contains(V)):
                continue
            key.append(id(bc))
            if mark:
                marked[bc.dof_indices()[0]] = True
        return tuple(key), marked

    def needs_offsets(self, bcs: Sequence[dolfinx.fem.DirichletBC] = ()) -> bool:
        """Whether ``add(bcs)`` finds the offsets anew (first call, other conditions)."""
        return self._offsets is None or self._bc_key != self._bc_dofs(bcs, False)[0]

    def add(self, bcs: Sequence[dolfinx.fem.DirichletBC] = ()) -> None:
        key, marked = self._bc_dofs(bcs)
        if self._offsets is None or key != self._bc_key:
            self._offsets = None
            self._offsets = self._compute_offsets(marked)
            self._bc_key = key
        kform = self.form if self.split is None else self.split.rest
        coeffs, consts = {}, np.zeros(0)
        if kform is not None:
            cp = kform._cpp_object
            coeffs = dolfinx.cpp.fem.pack_coefficients(cp)
            consts = np.ascontiguousarray(dolfinx.cpp.fem.pack_constants(cp), dtype=np.float64)
        x = np.ascontiguousarray(self.x, dtype=np.float64)
        data = self.csr.data
        lib, ffi = self.module.lib, self.module.ffi

        def ptr(a, kind):
            return ffi.cast(kind, a.ctypes.data)

        for (i, kernel, cells, expr), offsets in zip(self.integrals, self._offsets,
                                                    strict=True):
            if not len(cells):
                continue
            c = np.zeros(1)
            if kernel:
                c = np.ascontiguousarray(coeffs[(_cell(), i)], dtype=np.float64)
            stride = c.shape[1] if c.ndim == 2 else 0
            if c.size == 0:
                c = np.zeros(1)
            sp, keep = (ffi.NULL, None) if expr is None else \
                self.split.struct(expr, cells, ffi)
            args = (kernel, len(cells), ptr(cells, "int32_t*"), ptr(c, "double*"), stride,
                    ptr(consts, "double*") if consts.size else ffi.NULL,
                    ptr(x, "double*"), ptr(self.xdofs, "int32_t*"), self.xdofs.shape[1],
                    ptr(self.dofmap, "int32_t*"), self.dofmap.shape[1], self.bs,
                    ptr(self.indptr, "int64_t*"), ptr(offsets, "uint8_t*"),
                    ptr(data, "double*"))
            target = self.condensed
            if target is None:
                rc = lib.lm_add_cells(*args, sp)
            else:  # one integral (CondensedS): S formed in the same pass
                target.values[:] = 0.0
                status = np.zeros(1, dtype=np.int32)
                rc = lib.lm_add_cells_condensed(
                    *args, target.ep, target.eq, ptr(target.srows, "int32_t*"),
                    ptr(target.indptr, "int64_t*"), ptr(target.offsets, "uint8_t*"),
                    ptr(target.values, "double*"), ptr(status, "int32_t*"), sp)
                target.usable = rc == 0 and status[0] == 0
            del keep
            if rc != 0:
                raise RuntimeError("the cell loop refused the element size")


def _integrals(form: dolfinx.fem.Form) -> list[tuple]:
    """(index, kernel address, cells, None) of a form's cell integrals."""
    cp = form._cpp_object
    ufcx = form.ufcx_form
    first = ufcx.form_integral_offsets[0]  # cell integrals come first (ufcx order)
    ffi = form.module.ffi
    out = []
    for i in range(cp.num_integrals(_cell(), 0)):
        kernel = ufcx.form_integrals[first + i].tabulate_tensor_float64
        out.append((i, int(ffi.cast("uintptr_t", kernel)),
                    np.ascontiguousarray(cp.domains(_cell(), i), dtype=np.int32), None))
    return out


def _integral_ids(form: dolfinx.fem.Form) -> list[int]:
    """The subdomain ids of a form's cell integrals, in the order of ``_integrals``."""
    ufcx = form.ufcx_form
    first = ufcx.form_integral_offsets[0]
    return [int(ufcx.form_integral_ids[first + i])
            for i in range(form._cpp_object.num_integrals(_cell(), 0))]


class SplitKernels:
    """The tangent split as ``fem.forms.TangentSplit`` (K = rest + the regions' material
    parts), compiled for the cell loop: ``rest`` the remainder's DOLFINx form (or None), each
    region's ingredients (F, a0, a_k, b_kl, J^-1, |det J|: ``fem.variations.
    tangent_ingredients``) as a DOLFINx expression at the points of the forms' quadrature
    rule, the reference derivatives D of the displacement basis there. In each cell the loop
    adds the rest's element matrix and (``fem.jit``: ``lm_material_tangent``,
    ``lm_split_add``)

        A_(3i+a)(3j+b) += sum_q w_q |det J| sum_JL P_iJ C_aJbL P_jL,   P_i = J^-T D phi_i

    with C formed in C from the ingredients (the closed-form derivatives of the five
    invariants), the sum over L first (27 nu products a point), then one product a matrix
    entry and J: about 2.4x fewer floating-point operations than the generated kernel of the
    whole tangent (81 coefficients times each of the 64 (i, j) pairs a point on Q1), in loops
    the compiler vectorises, and the law's scalar code without the 81 coefficients. The
    displacement dofs come first in the element, node by node (Q1/P0/P0 and the displacement
    formulation); a layout that is not is caught by the loop's first-use check, as any other
    difference: the loop then takes the whole tangent's kernel."""

    def __init__(self, rest, parts: list[tuple[tuple, object]], tab: np.ndarray,
                 weights: np.ndarray):
        self.rest = rest
        self.parts = parts
        self.tab = np.ascontiguousarray(tab, dtype=np.float64)  # (nq, nu, 3)
        self.weights = np.ascontiguousarray(weights, dtype=np.float64)
        self.nq, self.nu = self.tab.shape[:2]
        self.work = np.empty(52 * self.nq + 81 + 30 * self.nu)
        from lambdamuscle.fem.jit import cell_loop

        ffi = cell_loop().ffi  # casts the expressions' kernel pointers to addresses
        self._kernels = {}
        for _, expr in parts:
            self._kernels[id(expr)] = int(ffi.cast(
                "uintptr_t", expr._ufcx_expression.tabulate_tensor_float64))

    def integrals(self, form: dolfinx.fem.Form) -> list[tuple]:
        """The loop's integrals for ``form`` (the whole tangent): one per cell integral of
        it (its subdomain's cells), with the rest's kernel of the same subdomain (0: none)
        and the region's expression (None: none); KeyError where they do not match."""
        cp = form._cpp_object
        ids = _integral_ids(form)
        rest = {}
        if self.rest is not None:
            rcp = self.rest._cpp_object
            if set(rcp.integral_types) != {_cell()}:
                raise KeyError("the rest of the tangent has other than cell integrals")
            rest = dict(zip(_integral_ids(self.rest), _integrals(self.rest), strict=True))
            if set(rest) - set(ids):
                raise KeyError("the rest of the tangent has subdomains the tangent has not")
        out = []
        for i, sid in enumerate(ids):
            cells = np.ascontiguousarray(cp.domains(_cell(), i), dtype=np.int32)
            exprs = [e for pids, e in self.parts if sid in pids]
            if len(exprs) > 1:
                raise KeyError(f"two regions on subdomain {sid}")
            ri, kernel = -1, 0
            if sid in rest:
                ri, kernel, rcells, _ = rest[sid]
                if not np.array_equal(rcells, cells):
                    raise KeyError(f"the rest's cells of subdomain {sid} are other cells")
            if not exprs and not kernel:
                raise KeyError(f"nothing for subdomain {sid}")
            out.append((ri, kernel, cells, exprs[0] if exprs else None))
        return out

    def struct(self, expr, cells: np.ndarray, ffi):
        """The C struct of ``expr`` on ``cells`` for ``lm_add_cells`` (coefficients packed
        now), and the arrays it points into (to keep while it is used)."""
        cp = expr._cpp_object
        mesh = expr._lambdamuscle_mesh
        c = np.ascontiguousarray(dolfinx.cpp.fem.pack_coefficients(cp, mesh._cpp_object, cells),
                                 dtype=np.float64)
        k = np.ascontiguousarray(dolfinx.cpp.fem.pack_constants(cp), dtype=np.float64)
        stride = c.shape[1] if c.ndim == 2 else 0
        if c.size == 0:
            c = np.zeros(1)
        if k.size == 0:
            k = np.zeros(1)
        sp = ffi.new("lm_split_t*")
        sp.kernel = self._kernels[id(expr)]
        sp.coeffs = ffi.cast("double*", c.ctypes.data)
        sp.cstride = stride
        sp.consts = ffi.cast("double*", k.ctypes.data)
        sp.nq, sp.nu = self.nq, self.nu
        sp.tab = ffi.cast("double*", self.tab.ctypes.data)
        sp.weights = ffi.cast("double*", self.weights.ctypes.data)
        sp.work = ffi.cast("double*", self.work.ctypes.data)
        return sp, (c, k)


#: the attribute of a tangent form holding its SplitKernels (``attach_split``)
SPLIT_ATTRIBUTE = "lambdamuscle_split"


def split_enabled() -> bool:
    """True where ``LAMBDAMUSCLE_SPLIT_TANGENT`` is 1, on or yes (module docstring: opt-in);
    otherwise the split is not even formed."""
    return os.environ.get("LAMBDAMUSCLE_SPLIT_TANGENT", "0").strip().lower() in ("1", "on",
                                                                               "yes")


def attach_split(form: dolfinx.fem.Form, problem, split) -> SplitKernels | None:
    """Compile the tangent split of a SolidProblem (``split``: the ``fem.forms.TangentSplit``
    of the same call of ``residual_forms`` as the tangent, or None) and attach it to its
    compiled tangent ``form``, for the cell loop. The rule: it is formed where the
    tangent has cell integrals only (the loop's condition), the material laws are varied in
    closed form (``variations = "invariant"``) and the displacement element is a vector
    element (the first sub-element of the mixed one) of at most 21 nodes; and
    only with ``LAMBDAMUSCLE_SPLIT_TANGENT=1`` (:func:`split_enabled`). Returns it, or None."""
    import basix

    from lambdamuscle.fem.jit import compile_expression, compile_form

    if not split_enabled():
        return None
    cp = form._cpp_object
    if set(cp.integral_types) != {_cell()} or problem.variations == "automatic":
        return None
    element = problem.W.ufl_element()
    if problem.mixed:
        element = element.sub_elements[0]
    if getattr(element, "block_size", 1) != 3 or not element.sub_elements:
        return None
    scalar = element.sub_elements[0]
    if scalar.dim > 21:
        return None
    if split is None or not split.parts:
        return None
    points, weights = basix.make_quadrature(scalar.cell_type, int(problem.quadrature_degree),
                                            polyset_type=scalar.polyset_type)
    # the rest may have no integrals (a displacement-only space of a law without
    # direction terms): then the parts are the whole tangent
    empty = split.rest is None or split.rest.empty()
    rest = None if empty else compile_form(split.rest)
    parts = []
    for ids, C in split.parts:
        expr = compile_expression(C, points)
        expr._lambdamuscle_mesh = problem.mesh
        parts.append((ids, expr))
    tab = np.transpose(scalar.tabulate(1, points)[1:4], (1, 2, 0))
    kernels = SplitKernels(rest, parts, tab, weights)
    setattr(form, SPLIT_ATTRIBUTE, kernels)
    return kernels


class CondensedS:
    """The condensed matrix S = K_rr - K_rc D^-1 K_cr (``solvers.linear.ReducedSolve``)
    formed by the cell loop in the pass that assembles K: each cell's element matrix A_e,
    less A_uc D_e^-1 A_cu (c: the cell's two cell-wise dofs, D_e = A_cc: K_cc is block
    diagonal and K_rc's column of a cell-wise dof is that cell's alone), added into S's values
    at its rows and columns r (neither cell-wise nor Dirichlet), ghost rows included. On one
    rank S is a PETSc matrix on this object's arrays (K_rr's pattern); on several, the values
    go to S through the COO interface (ghost rows summed into their owners' rows), S's rows
    being the owned r dofs of each rank in order, as ``MatCreateSubMatrix`` numbers them.
    ``usable``: the last assembly formed it (no singular D_e on any rank); ``state``: K's
    state it belongs to. Collective."""

    def __init__(self, loop: CellLoop, r: np.ndarray, pairs: np.ndarray):
        csr = loop.csr
        imap = csr.index_map(0)
        comm = imap.comm
        n = len(loop.indptr) - 1  # local rows, ghosts included
        n_owned = imap.size_local
        # S's global index of every local dof (-1: not in S), ghosts from their owners
        m = len(r)
        first = comm.exscan(m) if comm.size > 1 else 0
        first = 0 if first is None else int(first)
        sidx = np.full(n, -1, dtype=np.int64)
        sidx[np.asarray(r, dtype=np.int64)] = first + np.arange(m)
        if comm.size > 1:
            v = dolfinx.la.vector(imap, 1, dtype=np.float64)
            v.array[:n_owned] = sidx[:n_owned]
            v.scatter_forward()
            sidx[n_owned:] = np.rint(v.array[n_owned:n]).astype(np.int64)
        try:
            self._patterns(loop, sidx, pairs)
            error = ""
        except (KeyError, IndexError) as exc:  # decided on all ranks before S is made
            # (collective); IndexError: a ghost column that is no ghost row of this rank
            # (the CSR's column map reaches past its rows), which sidx does not cover yet
            error = str(exc) or type(exc).__name__
        if comm.allreduce(bool(error), op=MPI.LOR):
            raise KeyError(error or "S cannot be formed in the assembly on another rank")
        self.comm = comm
        self.coo = comm.size > 1
        local, scol = self._local, self._scol
        if not self.coo:
            self.indices = sidx[scol].astype(PETSc.IntType)  # S's columns (sorted: r is)
            self.S = PETSc.Mat().createAIJWithArrays(
                (m, m), (self.indptr.astype(PETSc.IntType), self.indices, self.values),
                comm=PETSc.COMM_SELF)
        else:
            grow = np.repeat(sidx[local], np.diff(self.indptr))
            self.S = PETSc.Mat().create(comm)
            self.S.setSizes(((m, PETSc.DECIDE), (m, PETSc.DECIDE)))
            self.S.setType(PETSc.Mat.Type.AIJ)
            self.S.setPreallocationCOO(grow.astype(PETSc.IntType),
                                       sidx[scol].astype(PETSc.IntType))
        del self._local, self._scol
        self.usable = False
        self.state: int | None = None

    def _patterns(self, loop: CellLoop, sidx: np.ndarray, pairs: np.ndarray) -> None:
        """S's local CSR pattern, each cell's S rows and byte offsets; KeyError where the
        element does not fit (module docstring)."""
        csr = loop.csr
        n = len(sidx)
        local = np.flatnonzero(sidx >= 0)  # S's local rows (owned first, then ghosts)
        rmap = np.full(n, -1, dtype=np.int64)
        rmap[local] = np.arange(len(local))
        indptr = loop.indptr
        cols = np.asarray(csr.indices, dtype=np.int64)
        rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
        keep = (rmap[rows] >= 0) & (sidx[cols] >= 0)
        srow, scol = rmap[rows[keep]], cols[keep]  # S's local row, K's local column
        del rows, keep
        ml = len(local)
        self.indptr = np.zeros(ml + 1, dtype=np.int64)
        np.cumsum(np.bincount(srow, minlength=ml), out=self.indptr[1:])
        self.values = np.zeros(len(scol))
        lengths = np.diff(self.indptr)
        if len(lengths) and lengths.max() >= SKIP:
            raise KeyError("rows of S too long for byte offsets")
        # the element positions of each cell's two cell-wise dofs: the same in every cell
        cells = loop.integrals[0][2]
        d = loop._unrolled(cells)
        owner = np.full(n, -1, dtype=np.int64)
        owner[pairs[:, 0]], owner[pairs[:, 1]] = 0, 1
        ep = np.flatnonzero(owner[d[0]] == 0) if len(d) else np.array([24])
        eq = np.flatnonzero(owner[d[0]] == 1) if len(d) else np.array([25])
        if len(ep) != 1 or len(eq) != 1:
            raise KeyError("no cell-wise pair in the element")
        self.ep, self.eq = int(ep[0]), int(eq[0])
        if len(d) and not (np.all(owner[d[:, self.ep]] == 0)
                           and np.all(owner[d[:, self.eq]] == 1)):
            raise KeyError("the cell-wise dofs sit at other element positions")
        self.srows = np.ascontiguousarray(rmap[d].astype(np.int32))
        self.offsets = loop.offsets_of(cells, rmap.astype(np.int32),
                                       (sidx < 0).astype(np.uint8), self.indptr,
                                       scol.astype(np.int32))
        self._local, self._scol = local, scol

    def push(self) -> None:
        """After the loop filled the values: give them to S (several ranks: the COO sum;
        one rank: S is on them already) and decide ``usable`` on all ranks alike."""
        if self.coo:
            self.usable = bool(self.comm.allreduce(self.usable, op=MPI.LAND))
            self.S.setValuesCOO(self.values, addv=PETSc.InsertMode.INSERT_VALUES)
        else:
            self.S.stateIncrease()

    def current(self, A: PETSc.Mat) -> bool:
        """Whether S belongs to K's present values (formed by K's last assembly)."""
        return self.usable and self.state == A.stateGet()

    def destroy(self) -> None:
        self.S.destroy()


def _cell():
    return dolfinx.fem.IntegralType.cell


class CSRMatrixAssembler:
    """A square bilinear form's PETSc matrix, filled from a DOLFINx CSR matrix.

    ``assemble(bcs)`` returns ``self.A`` with the form's current values; ``self.A`` stays the
    same object (a KSP set up on it sees the new values, with the same nonzero pattern).
    """

    def __init__(self, form: dolfinx.fem.Form, extra=None):
        spaces = form.function_spaces
        if len(spaces) != 2 or spaces[0] is not spaces[1]:
            raise ValueError("CSRMatrixAssembler: the form must be bilinear on one space "
                             "(test and trial space the same)")
        self.form = form
        self.csr = dolfinx.fem.create_matrix(form, dolfinx.la.BlockMode.expanded)
        imap = self.csr.index_map(0)
        self.extra = extra
        #: the compiled cell loop, or None for DOLFINx's assembly (module docstring); the
        #: same on every rank
        loop = CellLoop(form, self.csr) if CellLoop.applies(form, self.csr) else None
        if imap.comm.allreduce(loop is None, op=MPI.LOR):
            loop = None
        split = getattr(form, SPLIT_ATTRIBUTE, None)
        if loop is not None and split is not None:
            try:
                with_split, failed = CellLoop(form, self.csr, split), False
            except KeyError:
                with_split, failed = None, True
            if not imap.comm.allreduce(failed, op=MPI.LOR):
                loop = with_split
        self.cell_loop = loop
        #: on one rank K is a PETSc matrix on the CSR's own column and value arrays: one copy
        #: of the entries, no COO maps (a second copy and 16 bytes an entry otherwise)
        self.shared = imap.comm.size == 1 and imap.num_ghosts == 0 and extra is None
        if self.shared:
            n = imap.size_local
            indptr = np.asarray(self.csr.indptr).astype(PETSc.IntType)
            indices = np.asarray(self.csr.indices)
            values = self.csr.data
            if indices.dtype != np.dtype(PETSc.IntType) or values.dtype != np.float64:
                self.shared = False
        if self.shared:
            bs = spaces[0].dofmap.index_map_bs
            self.A = PETSc.Mat().createAIJWithArrays((n, n), (indptr, indices, values),
                                                     comm=PETSc.COMM_SELF)
            self.A.setBlockSize(bs)
            self.A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
            # a ReducedSolve on K may ask for S formed in the assembly (condense())
            self.A.setAttr(ASSEMBLER_ATTRIBUTE, weakref.ref(self))
            return
        self.A = dolfinx.fem.petsc.create_matrix(form)
        self.A.setAttr(ASSEMBLER_ATTRIBUTE, weakref.ref(self))
        indptr = np.asarray(self.csr.indptr)
        rows = np.repeat(np.arange(len(indptr) - 1), np.diff(indptr)).astype(PETSc.IntType)
        cols = np.asarray(self.csr.indices).astype(PETSc.IntType)
        if extra is None:
            self.A.setPreallocationCOOLocal(rows, cols)
        else:
            # global indices from the CSR's own index maps: its column map holds more
            # ghosts than the matrix's local-to-global map (columns of ghost rows)
            gr = self.csr.index_map(0).local_to_global(rows.astype(np.int32))
            gc = self.csr.index_map(1).local_to_global(cols.astype(np.int32))
            xr, xc = extra.coo_pattern()
            self.A.setPreallocationCOO(np.concatenate([gr, xr]).astype(PETSc.IntType),
                                       np.concatenate([gc, xc]).astype(PETSc.IntType))

    def _assemble_csr(self, bcs, diag: float) -> None:
        """The form's values into the CSR (zeroed first): the cell loop where it applies,
        else DOLFINx's assembly (module docstring)."""
        values = self.csr.data
        values[:] = 0.0
        loop = self.cell_loop
        if loop is None:
            dolfinx.fem.assemble_matrix(self.csr, self.form, bcs=list(bcs), diag=diag)
            return
        new_offsets = loop.needs_offsets(bcs)  # the same on every rank (the same bcs)
        ok = True
        try:
            loop.add(bcs)
            dolfinx.cpp.fem.insert_diagonal(self.csr._cpp_object, self.form.function_spaces[0],
                                            [bc._cpp_object for bc in bcs], diag)
        except (KeyError, RuntimeError):
            ok = False
        if not new_offsets:
            return
        # offsets found anew (the first assembly, or other Dirichlet conditions): this
        # assembly is compared with DOLFINx's, and the loop dropped on any difference
        mine = values.copy() if ok else None
        values[:] = 0.0
        dolfinx.fem.assemble_matrix(self.csr, self.form, bcs=list(bcs), diag=diag)
        scale = float(np.abs(values).max()) if values.size else 0.0
        bad = mine is None or bool(np.any(np.abs(mine - values) > 1e-12 * scale))
        if self.csr.index_map(0).comm.allreduce(bad, op=MPI.LOR):
            if loop.split is None:
                self.cell_loop = None
                return
            # the split part differs: the loop on the whole tangent's kernel instead (its
            # first assembly compared in turn)
            plain = CellLoop(self.form, self.csr)
            plain.condensed = loop.condensed
            self.cell_loop = plain
            self._assemble_csr(bcs, diag)

    def assemble(self, bcs: Sequence[dolfinx.fem.DirichletBC] = (), diag: float = 1.0
                 ) -> PETSc.Mat:
        values = self.csr.data
        self._assemble_csr(bcs, diag)
        self._last = (list(bcs), diag)
        target = self.cell_loop.condensed if self.cell_loop is not None else None
        if self.shared:  # the values are K's already: mark K changed (a KSP refactorises)
            self.A.stateIncrease()
        else:
            if self.extra is not None:
                values = np.concatenate([values, self.extra.coo_values()])
            self.A.setValuesCOO(values, addv=PETSc.InsertMode.INSERT_VALUES)
        if target is not None:  # S formed in the same pass: to S, with K's state
            target.push()
            target.state = self.A.stateGet()
        return self.A

    def condense(self, r: np.ndarray, pairs: np.ndarray) -> CondensedS | None:
        """From the next assembly on, also form S = K_rr - K_rc D^-1 K_cr (CondensedS; r:
        the local dofs of S in its order, pairs: the cell-wise (p, J) dofs, one row a cell);
        None where the cell loop cannot (several ranks or integrals, other elements)."""
        loop = self.cell_loop
        comm = self.csr.index_map(0).comm
        if loop is None or len(loop.integrals) != 1 or self.extra is not None \
                or self.form.function_spaces[0].dofmap.index_map_bs != 1:
            return None  # (the same on every rank)
        try:
            target = CondensedS(loop, r, np.asarray(pairs, dtype=np.int64).reshape(-1, 2))
            failed = False
        except KeyError:
            target, failed = None, True
        if comm.allreduce(failed, op=MPI.LOR):
            if target is not None:
                target.destroy()
            return None
        loop.condensed = target
        return target

    def refill_condensed(self) -> bool:
        """Form S (condense()) at K's present values, now: the last assembly again (the
        same K to the bit: the same kernel on the same state), with S; whether S is usable
        (on every rank). Collective."""
        loop = self.cell_loop
        bcs, diag = self._last
        self.csr.data[:] = 0.0
        loop.add(bcs)
        dolfinx.cpp.fem.insert_diagonal(self.csr._cpp_object, self.form.function_spaces[0],
                                        [bc._cpp_object for bc in bcs], diag)
        loop.condensed.push()
        loop.condensed.state = self.A.stateGet()
        return loop.condensed.usable

    def drop_condensed(self) -> None:
        """Stop forming S in the assembly (it did not pass its check)."""
        if self.cell_loop is not None and self.cell_loop.condensed is not None:
            self.cell_loop.condensed.destroy()
            self.cell_loop.condensed = None

    def destroy(self) -> None:
        self.drop_condensed()
        self.A.destroy()
