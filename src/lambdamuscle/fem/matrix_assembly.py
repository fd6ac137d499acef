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
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lambdamuscle._dolfinx import PETSc, dolfinx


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
            return
        self.A = dolfinx.fem.petsc.create_matrix(form)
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

    def assemble(self, bcs: Sequence[dolfinx.fem.DirichletBC] = (), diag: float = 1.0
                 ) -> PETSc.Mat:
        values = self.csr.data
        values[:] = 0.0
        dolfinx.fem.assemble_matrix(self.csr, self.form, bcs=list(bcs), diag=diag)
        if self.shared:  # the values are K's already: mark K changed (a KSP refactorises)
            self.A.stateIncrease()
            return self.A
        if self.extra is not None:
            values = np.concatenate([values, self.extra.coo_values()])
        self.A.setValuesCOO(values, addv=PETSc.InsertMode.INSERT_VALUES)
        return self.A

    def destroy(self) -> None:
        self.A.destroy()
