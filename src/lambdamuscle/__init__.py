"""lambdamuscle: 3D finite element muscle mechanics on DOLFINx.

The Distributed Feldman (lambda) Model and a Hill-type active stress in parallel with nearly
incompressible, transversely isotropic hyperelastic tissue, solved with a large-deformation
implicit finite element method (DOLFINx / PETSc). SI units throughout.

    import lambdamuscle as lm

    mesh = lm.create_fe_mesh(lm.box_mesh(0.03, 0.01, 0.01, 6, 2, 2))
    problem = lm.SolidProblem(
        mesh, [lm.MaterialRegion("all", lm.NeoHookean(mu=5e3, kappa=5e6))],
        fibres=(1, 0, 0), dirichlet=lm.fixed("xmin"),
        muscles=[lm.Muscle("m", "all", lm.DFM(sigma_max=1e5, k=3.36, lambda_star=0.9))],
        dynamics=lm.Dynamics(1040.0, "backward-euler"))
    lm.run_steps(problem, lm.StepControl(t_end=0.2, dt=0.01))

Every public type is reachable from here (loaded on first use). Importing this package
first also makes a plain ``import dolfinx`` work in the wheel's environment (it orders
mpi4py's MPI ahead of the compiled bindings).
"""

import importlib as _importlib
import os as _os

# The dense linear algebra here is tiny (norms, 3x3 blocks, per-point laws); MUMPS's BLAS
# comes with the PETSc wheel. A multi-threaded OpenBLAS in NumPy only adds thread hand-offs
# (benchmarks/README.md). One thread unless the user says otherwise (effective when
# lambdamuscle is imported before NumPy, as the CLI does).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

import dolfinx_solver as _dolfinx_solver  # noqa: E402,F401  (orders mpi4py.MPI first)

__version__ = "0.1.0"

#: public name -> (module, attribute)
_EXPORTS: dict[str, tuple[str, str]] = {}


def _export(module: str, *names: str, **aliases: str) -> None:
    for n in names:
        _EXPORTS[n] = (module, n)
    for alias, n in aliases.items():
        _EXPORTS[alias] = (module, n)


# meshes (NumPy descriptions, generators, readers, sets, fibres) and their FE form
_export("lambdamuscle.mesh", "MeshData", "box_mesh", "fusiform_muscle_mesh",
        "fusiform_fibre_field", "read_mesh", "read_meshio", "read_ansys", "read_id_list",
        "write_mesh", "to_meshio", "cell_set_where", "node_set_where", "cell_set_from_ids",
        "node_set_from_ids", "boundary_nodes", "constant_fibres", "fibres_from_function",
        "fibres_from_polyline", "ring_fibres", "check_and_fix_orientation")
_export("lambdamuscle.mesh.lips", "lips_mesh", "LipsGeometry")
# the face muscles' fibres (Badin data), their cell sets, fibre directions from polylines
_export("lambdamuscle.mesh.face_muscles", "read_face_muscles", "FaceMuscles",
        "FaceMuscleError", "FaceMuscleWarning", "add_face_muscle_sets", "union_cell_set",
        "muscle_fibres",
        "FACE_MUSCLE_NAMES", "FACE_MUSCLE_RADIUS")
_export("lambdamuscle.mesh.polyline_cells", "PolylineFibres", "cells_near_polylines")
_export("lambdamuscle.models.badin_face", "load_badin_face")
_export("lambdamuscle.fem.fe_mesh", "FEMesh", "create_fe_mesh")
# tissue
_export("lambdamuscle.materials", "NeoHookean", "MooneyRivlin", "TransIsoMooneyRivlin",
        "Blemker", "UncoupledMaterial", "make_material", "MaterialError")
# muscles: the laws, their protocol, commands
_export("lambdamuscle.muscle.params", "DFMParams", "HillParams", "C_LITERATURE",
        DFM="DFMParams", Hill="HillParams")
_export("lambdamuscle.muscle.protocol", "ActiveLaw", "ActiveStress")
_export("lambdamuscle.muscle.active", "MusclePoints")
_export("lambdamuscle.muscle.fe_muscle", "Muscle", "FEMuscle", "MuscleError")
_export("lambdamuscle.muscle.signals", "PiecewiseLinear", "FunctionSignal", "read_table",
        "as_signal", "feldman_rc", Command="as_signal")
_export("lambdamuscle.muscle.lumped", "LumpedMuscle", "pair_equilibrium", "pair_stiffness",
        "simulate_pair", "rc_pair")
# the problem: regions, conditions, loads, supports, dynamics, results
_export("lambdamuscle.fem.solid", "SolidProblem", "MaterialRegion", "ModelError")
_export("lambdamuscle.fem.boundary", "Dirichlet", "fixed", "NodalForce", "Traction",
        "Pressure", "UnilateralSupport", "BoundaryError")
_export("lambdamuscle.fem.rigid_motion", "RigidMotion")
_export("lambdamuscle.fem.contact", "ContactPair", "ContactError")
_export("lambdamuscle.fem.dynamics", "Dynamics", "modal_analysis")
_export("lambdamuscle.fem.probes", "evaluate_at")
# solvers
_export("lambdamuscle.solvers.newton", "NewtonOptions", "NewtonResult")
_export("lambdamuscle.solvers.stepping", "StepControl", "StepFailedError", "run_steps")
# outputs
_export("lambdamuscle.io.xdmf", "XdmfSeries")
_export("lambdamuscle.io.csv_table", "CsvTable")
# model files
_export("lambdamuscle.modelfile", "load_model", "run_model", "Model", "ModelFileError")
# sweeps (Dask distributed) and mesh refinement
_export("lambdamuscle.sweep", "run_sweep", "parse_grid", "SweepError")
_export("lambdamuscle.mesh.refine", "refine_hexahedra")
# interpenetration of a deformed mesh with itself (lip overlap in the volume)
_export("lambdamuscle.mesh.overlap", "SelfOverlap", "overlap_depths")

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name: str):
    try:
        module, attr = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'lambdamuscle' has no attribute {name!r}") from None
    value = getattr(_importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
