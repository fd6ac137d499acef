"""The finite element layer on DOLFINx: mesh conversion, spaces, the composed solid problem
(regions, fibre field, boundary conditions, surface loads and supports, probes), dynamics."""

from lambdamuscle._lazy import lazy_exports, names_from

_EXPORTS = {
    **names_from("lambdamuscle.fem.fe_mesh", "FEMesh", "create_fe_mesh"),
    **names_from("lambdamuscle.fem.solid", "SolidProblem", "collapse", "VARIATIONS"),
    **names_from("lambdamuscle.fem.regions", "MaterialRegion", "ModelError"),
    **names_from("lambdamuscle.fem.boundary", "Dirichlet", "fixed", "NodalForce", "Traction",
                 "Pressure", "UnilateralSupport", "BoundaryError"),
    **names_from("lambdamuscle.fem.dynamics", "Dynamics", "Scheme", "modal_analysis",
                 "SCHEMES"),
    **names_from("lambdamuscle.fem.probes", "evaluate_at", "reaction_force"),
    **names_from("lambdamuscle.fem.parameters", "Parameters", "symbolic_copy"),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
