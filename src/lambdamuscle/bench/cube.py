"""The muscle cube of the benchmarks issue (the problem of ``benchmarks/cube.py`` and of
FEBio's figures in ``../shared/reference/febio-cube.md``).

Unit cube (1 mm) of N^3 hexahedra (mixed Q1/P0/P0), Blemker muscle material (g1 = g2 = 500 Pa,
p1 = 0.05, p2 = 6.6, lofl = 1, lam_max = 1.4, smax = 3e5 Pa, activation 0, kappa = 1e7 Pa),
fibres along x; x = 0 held in x, node (0,0,0) held in y and z, node (0,1,0) held in z, x = 1
pulled to u_x = 0.5 L t, t in [0, 1] (stretch 1.5), in 10 equal quasi-static steps.
"""

from __future__ import annotations

import numpy as np

L = 1e-3
PARAMS = dict(g1=500.0, g2=500.0, p1=0.05, p2=6.6, lofl=1.0, lam_max=1.4, smax=3e5,
              activation=0.0, kappa=1e7)
STRETCH = 1.5
STEPS = 10

#: FEBio 4.11 with Pardiso (MKL), one thread (febio-cube.md): N -> figures
FEBIO = {
    10: {"equations": 3869, "wall_s": 5.7, "cpu_s": 5.7, "newton_iterations": 67},
    20: {"equations": 27339, "wall_s": 183.0, "cpu_s": 90.0, "newton_iterations": 65},
}

#: FEBio 4.11 (MKL 2024.2 Pardiso, full Newton, its auto stepper) measured again on a quiet
#: machine (febio-cube.md, second table): N -> threads -> (wall s, the mean of two runs;
#: Newton iterations). Its time per Newton iteration is wall / iterations.
FEBIO_QUIET = {
    10: {1: (0.5 * (5.45 + 5.59), 67), 2: (0.5 * (3.35 + 3.54), 67)},
    20: {1: (0.5 * (85.6 + 82.7), 65), 2: (0.5 * (53.8 + 52.2), 65)},
    30: {1: (0.5 * (640.0 + 670.0), 70), 2: (0.5 * (379.0 + 343.0), 70)},
}


def febio_per_iteration_s(n: int, threads: int) -> float | None:
    """FEBio's quiet wall time per Newton iteration on cube-n with 1 or 2 threads (s), or
    None where it was not measured."""
    ref = FEBIO_QUIET.get(int(n), {}).get(int(threads))
    return None if ref is None else ref[0] / ref[1]


def cube_problem(n: int, comm=None, linear_solver: str = "direct",
                 petsc_options: dict | None = None, params: dict | None = None,
                 direct_solver: str = "mumps"):
    """The cube of n^3 hexahedra (a SolidProblem, not yet built); ``linear_solver``: Newton's
    ("direct", "iterative" or "auto", :class:`~lambdamuscle.solvers.newton.NewtonOptions`),
    ``direct_solver``: its factorisation ("mumps" or "pardiso"),
    ``petsc_options``: added to Newton's (e.g. {"pc_type": "gamg"}: GAMG on the condensed
    displacement system); ``params``: the Blemker parameters (:data:`PARAMS` by default)."""
    from lambdamuscle._dolfinx import MPI
    from lambdamuscle.fem.boundary import Dirichlet
    from lambdamuscle.fem.fe_mesh import create_fe_mesh
    from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
    from lambdamuscle.materials.blemker import Blemker
    from lambdamuscle.mesh.generators import box_mesh
    from lambdamuscle.solvers.newton import NewtonOptions

    comm = MPI.COMM_WORLD if comm is None else comm
    md = box_mesh(L, L, L, n, n, n)
    fm = create_fe_mesh(md, comm)
    tol = 1e-9 * L

    def at(y):
        return lambda x: (np.abs(x[0]) < tol) & (np.abs(x[1] - y) < tol) & (np.abs(x[2]) < tol)

    newton = NewtonOptions(linear_solver=linear_solver, direct_solver=direct_solver)
    newton.petsc_options.update(petsc_options or {})
    bcs = [Dirichlet("xmin", 0), Dirichlet(at(0.0), 1), Dirichlet(at(0.0), 2),
           Dirichlet(at(L), 2), Dirichlet("xmax", 0, lambda t: (STRETCH - 1.0) * L * t)]
    law = Blemker(**(PARAMS if params is None else params))
    return SolidProblem(fm, [MaterialRegion("all", law)],
                        fibres=(1.0, 0.0, 0.0), dirichlet=bcs,
                        newton=newton)


def cube_control(t_end: float = 1.0):
    """Equal steps of 1/10 to ``t_end`` (10 to t = 1; no growth beyond the step size)."""
    from lambdamuscle.solvers.stepping import StepControl

    return StepControl(t_end=float(t_end), dt=1.0 / STEPS, dt_max=1.0 / STEPS)


def cube_answers(pr) -> dict:
    """Reaction on x = 1 (N), the volume-average P11 (Pa) with its closed form, and the
    Euclidean norm of the nodal displacements (m; to compare linear solvers)."""
    from lambdamuscle import analytic
    from lambdamuscle._dolfinx import MPI
    from lambdamuscle.solvers.krylov import displacement_dofs

    u_dofs, _ = displacement_dofs(pr.W)
    u2 = pr.mesh.comm.allreduce(float(np.square(pr.w.x.array[u_dofs]).sum()), op=MPI.SUM)
    return {"reaction_x_N": float(pr.reaction_force("xmax")[0]),
            "P11_Pa": float(pr.average_first_piola()[0, 0]),
            "u_nodal_norm_m": float(np.sqrt(u2)),
            "P11_closed_form_Pa": float(analytic.uniaxial("blemker", PARAMS, STRETCH).P11)}


def cube_uniaxial_state(pr, t: float) -> None:
    """Set the cube's fields to its exact equilibrium at pseudo-time t: the homogeneous
    uniaxial stretch F = diag(l, s, s), l = 1 + 0.5 t, s from sigma22 = 0 (the closed form of
    :func:`lambdamuscle.analytic.uniaxial`), J~ = l s^2 and p = U'(J~) = kappa ln(J~) / J~
    (the Q1/P0/P0 fields interpolate an affine u exactly, so R = 0 to round-off); for a
    tangent at a known state without a Newton solve (``benchmarks/krylov_study.py``)."""
    import math

    from lambdamuscle import analytic

    params = {name: float(pr.regions[0].material.__dict__[name]) for name in PARAMS}
    lam = 1.0 + (STRETCH - 1.0) * float(t)
    res = analytic.uniaxial("blemker", params, lam)
    s, J = float(res.lateral), float(res.J)
    p = params["kappa"] * math.log(J) / J
    pr.w.sub(0).interpolate(lambda x: np.vstack([(lam - 1.0) * x[0], (s - 1.0) * x[1],
                                                 (s - 1.0) * x[2]]))
    for i, value in ((1, p), (2, J)):
        pr.w.sub(i).interpolate(lambda x, v=value: np.full(x.shape[1], v))
    pr.w.x.scatter_forward()
