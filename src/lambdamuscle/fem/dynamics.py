"""Implicit time integration with inertia and Rayleigh damping for a :class:`SolidProblem`.

A :class:`Dynamics` object attaches itself to a problem through its hooks (a residual term,
a time hook, a commit hook and a state holder); the unknown at t_{n+1} stays the solution of
the problem (the displacement u_{n+1} inside ``problem.w``; p, Jt of the mixed formulation
carry no inertia). The committed state u_n, v_n, a_n lives on the collapsed displacement
space V and t_n is the last committed time; dt = t_{n+1} - t_n is a ``fem.Constant`` set in
the time hook, so the stepper may cut or grow steps freely. Total Lagrangian, reference
density rho (kg/m^3) per region. The displacement residual becomes

    R_u(u_{n+1}) + int rho a_m . v dX + int rho alpha_R v_{n+1} . v dX
                 + beta_R int sigma0(v_{n+1}) : eps(v) dX = 0,

    sigma0(w) = 2 mu dev eps(w) + kappa tr eps(w) I,  eps(w) = sym grad w,

i.e. M a_m + C v_{n+1} + f_int(u_{n+1}) = f_ext(t_{n+1}) with the consistent mass M and
Rayleigh damping C = alpha_R M + beta_R K0 (M includes the point masses of
:mod:`lambdamuscle.fem.point_mass`, if any). K0 is the small-strain (linearised isotropic)
stiffness at the reference state with each region's ``material.shear_modulus()`` and
``material.kappa`` taken when the Dynamics is created: fibre stiffness and later parameter
changes (activation) do not enter the damping.

Schemes (a_{n+1}, v_{n+1} are UFL expressions of the unknown u_{n+1} and the old state):

The default is ``backward-euler``: on the step commands and models of
benchmarks/time_schemes.py it finished every run another scheme finished and went furthest
in those none finished (benchmarks/README.md). Its numerical damping (below) costs accuracy
in free vibration: name ``newmark`` or ``generalized-alpha`` for that.

``newmark`` (beta = 1/4, gamma = 1/2 by default: average acceleration / trapezoidal rule)
    a_{n+1} = (u_{n+1} - u_n - dt v_n) / (beta dt^2) - (1/(2 beta) - 1) a_n
    v_{n+1} = v_n + dt ((1 - gamma) a_n + gamma a_{n+1}),   a_m = a_{n+1}
    Second order, unconditionally stable, no numerical dissipation (linear: energy exactly
    conserved, period elongation dT/T = (w dt)^2 / 12 + O(dt^4)).

``generalized-alpha`` -- the Chung-Hulbert (1993) family with alpha_f = 0, i.e. the
    WBZ/Bossak-alpha method (Wood, Bossak, Zienkiewicz 1980) with Chung-Hulbert's optimal
    parameters for a given spectral radius at infinity rho_inf in [0, 1]:
        alpha_m = (rho_inf - 1) / (rho_inf + 1),   gamma = 1/2 - alpha_m,
        beta = (1 - alpha_m)^2 / 4,
        a_m = (1 - alpha_m) a_{n+1} + alpha_m a_n,
    Newmark's update for a_{n+1}, v_{n+1}; inertia at n+1-alpha_m, internal force, damping
    and loads at n+1 (a_m enters only the inertia term; the committed a_{n+1} is Newmark's).
    The full alpha_f weighting of f_int is not reachable through the SolidProblem hooks
    (the internal force and loads are evaluated at u_{n+1}, t_{n+1} only).
    Properties (linear): second order, unconditionally stable, spectral radius
    rho_inf as w dt -> inf (high modes damped), low-mode damping ratio O((w dt)^3);
    rho_inf = 1 is the average-acceleration Newmark method.

``backward-euler`` (first order, strongly dissipative; spectral radius -> 0)
    v_{n+1} = (u_{n+1} - u_n) / dt,   a_{n+1} = (v_{n+1} - v_n) / dt,   a_m = a_{n+1}
    Amplitude error first order (decay rate ~ w^2 dt / 2 per unit time), period error
    second order ((w dt)^2 / 3).

On commit the same formulas give v_{n+1}, a_{n+1} from the converged u_{n+1} (array
operations) and the state moves on. The state holder saves (u_n, v_n, a_n, t_n, dt) so that
step cut-back and checkpoint/resume are exact.

Initial conditions: u_0 is the displacement in ``problem.w`` when the Dynamics is created,
v_0 given (callable of x, array or Function; default 0), and a_0 either ``"consistent"``
(default): M a_0 = -R(w_0) - C v_0 at t_0 on the free dofs (R the quasi-static residual,
loads included), a_0 = 0 on Dirichlet dofs (prescribed motions start with zero
acceleration); or ``"zero"`` (the body starts in equilibrium). The consistent a_0 is solved
when the problem is first built (at its first solve; the time hook then visits t_0 for the
loads), or at once by ``initialize`` on a built problem.

Energies (after a commit, at the committed state): kinetic 1/2 int rho v.v dX; strain
energy int W_dev + U dX over the regions, with U(J(u)) for the displacement formulation and,
for the mixed one, the Hu-Washizu value U(Jt) + p (J(u) - Jt) (the potential of which the
discrete internal force is the derivative; ``volumetric="J"`` gives U(J(u)) instead).
Fibre terms given through their stress (``fibre_stress``, ``add_fibre_stress``) have no
energy here: the strain energy is complete for the isotropic laws only.

Predictor (``predictor="velocity"``, the default): each step's Newton iteration starts from
u_{n+1}^0 = u_n + dt v_n instead of u_n. Newton's tolerance stays relative to |R| at u_n, so
the converged state meets the same test as without a predictor and the better guess saves
iterations (benchmarks/README.md). A guess whose residual is not
finite (it would invert elements) is dropped for that step. ``predictor="acceleration"``
adds the committed acceleration, u_{n+1}^0 = u_n + dt v_n + c dt^2 a_n: the Taylor term
(c = 1/2) for ``newmark`` and ``generalized-alpha``, whose v_n, a_n are the state at t_n;
c = 1 for ``backward-euler``, whose u_{n+1} = u_n + dt v_{n+1} with v_{n+1} = v_n + dt a_{n+1}
(exact for a constant backward-Euler acceleration, a_{n+1} = a_n). ``predictor="none"``
starts from u_n.

Quasi-static runs are unchanged when no Dynamics is attached; ``active = False`` switches
the inertia and damping off (quasi-static steps that commit the body at rest, e.g. to
pre-load it before a release).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from lambdamuscle._dolfinx import MPI, PETSc, dolfinx, ufl
from lambdamuscle.fem.jit import compile_form
from lambdamuscle.fem.point_mass import PointMass, PointMassTerms
from lambdamuscle.fem.solid import SolidProblem
from lambdamuscle.materials.base import volumetric_energy

SCHEMES = ("newmark", "generalized-alpha", "backward-euler")
#: the scheme of a Dynamics (and of a model file) that names none (see the module notes)
DEFAULT_SCHEME = "backward-euler"
PREDICTORS = ("velocity", "acceleration", "none")


@dataclass(frozen=True)
class Scheme:
    """Parameters and update formulas of a one-step scheme; the formulas work on UFL
    expressions and on NumPy arrays alike."""

    kind: str
    beta: float = 0.25
    gamma: float = 0.5
    alpha_m: float = 0.0

    @classmethod
    def make(cls, scheme: str = DEFAULT_SCHEME, *, rho_inf: float = 0.8,
             beta: float | None = None, gamma: float | None = None) -> Scheme:
        if scheme == "newmark":
            b = 0.25 if beta is None else float(beta)
            g = 0.5 if gamma is None else float(gamma)
            if not (b > 0.0 and g >= 0.5):
                raise ValueError(f"newmark beta = {b}, gamma = {g}: the implicit scheme needs "
                                 "beta > 0 and gamma >= 1/2 (unconditionally stable for "
                                 "2 beta >= gamma)")
            return cls("newmark", b, g, 0.0)
        if scheme == "generalized-alpha":
            if beta is not None or gamma is not None:
                raise ValueError("generalized-alpha: give rho_inf, not beta/gamma")
            if not 0.0 <= rho_inf <= 1.0:
                raise ValueError(f"rho_inf = {rho_inf} must lie in [0, 1]")
            am = (rho_inf - 1.0) / (rho_inf + 1.0)
            return cls("generalized-alpha", 0.25 * (1.0 - am) ** 2, 0.5 - am, am)
        if scheme == "backward-euler":
            return cls("backward-euler", 0.0, 1.0, 0.0)
        raise ValueError(f"scheme = {scheme!r}: allowed {', '.join(SCHEMES)}")

    def rates(self, u1, un, vn, an, dt):
        """(v_{n+1}, a_{n+1}) from u_{n+1} and the old state."""
        if self.kind == "backward-euler":
            v1 = (u1 - un) / dt
            return v1, (v1 - vn) / dt
        a1 = (u1 - un - dt * vn) / (self.beta * dt**2) - (0.5 / self.beta - 1.0) * an
        v1 = vn + dt * ((1.0 - self.gamma) * an + self.gamma * a1)
        return v1, a1

    def inertia_acceleration(self, a1, an):
        """The acceleration at which the inertia is evaluated (a_{n+1-alpha_m})."""
        if self.alpha_m == 0.0:
            return a1
        return (1.0 - self.alpha_m) * a1 + self.alpha_m * an

    def amplification(self, omega_dt: float, zeta: float = 0.0) -> np.ndarray:
        """Amplification matrix of (u, dt v, dt^2 a) for u'' + 2 zeta w u' + w^2 u = 0 with
        w dt = omega_dt (dt = 1), through the same formulas as the FE residual."""
        w = float(omega_dt)
        cols = []
        for e in np.eye(3):
            un, vn, an = e

            def res(u1, un=un, vn=vn, an=an):
                v1, a1 = self.rates(u1, un, vn, an, 1.0)
                return self.inertia_acceleration(a1, an) + 2 * zeta * w * v1 + w * w * u1

            r0 = res(0.0)
            u1 = -r0 / (res(1.0) - r0)
            v1, a1 = self.rates(u1, un, vn, an, 1.0)
            cols.append([u1, v1, a1])
        return np.array(cols).T

    def spectral_radius(self, omega_dt: float, zeta: float = 0.0) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.amplification(omega_dt, zeta)))))

    def principal_root(self, omega_dt: float, zeta: float = 0.0) -> complex:
        """The oscillatory eigenvalue exp((-s + iW) dt) of the amplification matrix (the
        one of largest imaginary part): W/w - 1 is the frequency error, |root|^n the
        amplitude ratio after n steps."""
        lam = np.linalg.eigvals(self.amplification(omega_dt, zeta))
        return complex(lam[np.argmax(lam.imag)])


def _per_region(value, problem: SolidProblem, what: str) -> list[float]:
    n = len(problem.regions)
    if isinstance(value, dict):
        names = [r.cell_set for r in problem.regions]
        unknown = set(value) - set(names)
        if unknown:
            raise ValueError(f"{what}: unknown cell set(s) {sorted(unknown)}; known {names}")
        missing = [s for s in names if s not in value]
        if missing:
            raise ValueError(f"{what}: no value for cell set(s) {missing}")
        vals = [float(value[s]) for s in names]
    elif isinstance(value, Sequence):
        if len(value) != n:
            raise ValueError(f"{what}: {len(value)} values for {n} regions")
        vals = [float(x) for x in value]
    else:
        vals = [float(value)] * n
    for x in vals:
        if not (math.isfinite(x) and x > 0.0):
            raise ValueError(f"{what} = {x}: must be > 0 and finite")
    return vals


class Dynamics:
    """Inertia, Rayleigh damping and a time-stepping scheme, given to a problem:
    ``SolidProblem(..., dynamics=Dynamics(density, scheme, ...))``.

    ``density`` (kg/m^3): one value, one per region, or a dict cell set -> value. The
    problem binds it (:meth:`bind`) when it is built from its parts; then drive the problem as
    usual (``run_steps`` or set_time/solve/commit_step) and read ``problem.dynamics``.
    """

    def __init__(self, density, scheme: str = DEFAULT_SCHEME, *,
                 rayleigh_alpha: float = 0.0, rayleigh_beta: float = 0.0,
                 rho_inf: float = 0.8, beta: float | None = None, gamma: float | None = None,
                 v0: Callable[[np.ndarray], np.ndarray] | np.ndarray | dolfinx.fem.Function
                 | None = None,
                 initial_acceleration: str = "consistent", predictor: str = "velocity",
                 point_masses: Sequence[PointMass] = ()):
        if isinstance(density, SolidProblem):
            raise TypeError("Dynamics(problem, ...) is gone: pass the dynamics to the problem, "
                            "SolidProblem(..., dynamics=Dynamics(density, ...))")
        if predictor not in PREDICTORS:
            raise ValueError(f"Dynamics predictor = {predictor!r}: allowed "
                             f"{', '.join(PREDICTORS)}")
        if rayleigh_alpha < 0.0 or rayleigh_beta < 0.0:
            raise ValueError("Rayleigh coefficients must be >= 0")
        if initial_acceleration not in ("consistent", "zero"):
            raise ValueError(f"initial acceleration = {initial_acceleration!r}: allowed "
                             "'consistent', 'zero'")
        self.scheme = Scheme.make(scheme, rho_inf=rho_inf, beta=beta, gamma=gamma)
        self.density = density
        self.predictor = predictor
        self._settings = (float(rayleigh_alpha), float(rayleigh_beta), v0, initial_acceleration)
        self._point_masses = list(point_masses)
        self.problem: SolidProblem | None = None

    def bind(self, problem: SolidProblem) -> None:
        """Attach to ``problem`` (done by the problem; once, before its first solve)."""
        if self.problem is not None:
            raise RuntimeError("this Dynamics already belongs to a problem")
        if problem.solver is not None:
            raise RuntimeError("Dynamics must be bound before the problem's first solve")
        rayleigh_alpha, rayleigh_beta, v0, initial_acceleration = self._settings
        self.problem = problem
        mesh = problem.mesh
        self.V, self.dofs = problem.displacement_space()
        self.u_n = dolfinx.fem.Function(self.V, name="u_n")
        self.v_n = dolfinx.fem.Function(self.V, name="velocity")
        self.a_n = dolfinx.fem.Function(self.V, name="acceleration")
        self.t_n = float(problem.time)

        def const(x):
            return dolfinx.fem.Constant(mesh, PETSc.ScalarType(x))

        self.dt = const(1.0)
        self._on = const(1.0)
        self.rho = [const(r) for r in _per_region(self.density, problem, "density")]
        self.rayleigh_alpha = const(rayleigh_alpha)
        self.rayleigh_beta = const(rayleigh_beta)
        self._mu0 = [const(r.material.shear_modulus()) for r in problem.regions]
        self._kappa0 = [const(r.material.kappa) for r in problem.regions]
        #: point masses (fem/point_mass.py): part of M, so of the inertia, the alpha_R M
        #: damping and the kinetic energy
        self.point_masses = PointMassTerms(problem, self._point_masses)
        self._forms: dict[str, object] = {}
        self._a0_pending = False
        self._in_hook = False
        problem.add_residual_term(self._residual)
        problem.add_time_hook(self._on_time)
        problem.add_commit_hook(self._on_commit)
        problem.add_state_holder(self)
        if self.predictor != "none":
            problem.set_predictor(self._predict)
        self.initialize(v0, initial_acceleration)

    # ------------------------------------------------------------------ forms
    def _sigma0(self, tag: int, w):
        eps = ufl.sym(ufl.grad(w))
        return (2.0 * self._mu0[tag] * ufl.dev(eps)
                + self._kappa0[tag] * ufl.tr(eps) * ufl.Identity(3))

    def _damping(self, vel, v):
        pr = self.problem
        form = 0
        for tag in range(len(pr.regions)):
            dx = pr._dx(tag)
            form = form + self.rayleigh_alpha * self.rho[tag] * ufl.inner(vel, v) * dx
            form = form + self.rayleigh_beta * ufl.inner(self._sigma0(tag, vel),
                                                         ufl.sym(ufl.grad(v))) * dx
        if self.point_masses:
            form = form + self.rayleigh_alpha * self.point_masses.inner(vel, v)
        return form

    def _residual(self, problem, u, v):
        v1, a1 = self.scheme.rates(u, self.u_n, self.v_n, self.a_n, self.dt)
        am = self.scheme.inertia_acceleration(a1, self.a_n)
        form = 0
        for tag in range(len(problem.regions)):
            form = form + self.rho[tag] * ufl.inner(am, v) * problem._dx(tag)
        if self.point_masses:
            form = form + self.point_masses.inner(am, v)
        return self._on * (form + self._damping(v1, v))

    def mass_form(self):
        """Consistent mass bilinear form on V: int rho du . dv dX."""
        du, dv = ufl.TrialFunction(self.V), ufl.TestFunction(self.V)
        form = sum(self.rho[t] * ufl.inner(du, dv) * self.problem._dx(t)
                   for t in range(len(self.problem.regions)))
        if self.point_masses:
            form = form + self.point_masses.inner(du, dv)
        return form

    def stiffness0_form(self):
        """Small-strain reference stiffness K0 on V: int sigma0(du) : eps(dv) dX."""
        du, dv = ufl.TrialFunction(self.V), ufl.TestFunction(self.V)
        return sum(ufl.inner(self._sigma0(t, du), ufl.sym(ufl.grad(dv))) * self.problem._dx(t)
                   for t in range(len(self.problem.regions)))

    def _form(self, key: str, build):
        if key not in self._forms:
            self._forms[key] = compile_form(build())
        return self._forms[key]

    def dirichlet_bcs(self) -> list:
        """Homogeneous Dirichlet conditions on V at the problem's constrained displacement
        dofs (builds the problem)."""
        if "bcs" in self._forms:
            return self._forms["bcs"]
        pr = self.problem
        pr.build()
        inv = np.full(pr.w.x.array.size, -1, dtype=np.int64)
        inv[self.dofs] = np.arange(self.dofs.size)
        fixed = [inv[bc.dof_indices()[0]] for bc in pr.bcs]
        fixed = np.unique(np.concatenate(fixed)) if fixed else np.empty(0, dtype=np.int64)
        fixed = fixed[fixed >= 0]
        bs = self.V.dofmap.index_map_bs
        bcs = []
        for i in range(bs):
            comp = fixed[fixed % bs == i].astype(np.int32)
            zero = dolfinx.fem.Constant(pr.mesh, PETSc.ScalarType(0.0))
            bcs.append(dolfinx.fem.dirichletbc(zero, comp, self.V.sub(i)))
        self._forms["bcs"] = bcs
        self._fixed = fixed
        return bcs

    def assemble_matrix(self, which: str = "mass", bcs: bool = True) -> PETSc.Mat:
        """The assembled M (``"mass"``) or K0 (``"stiffness"``) on V, with unit diagonal on
        the constrained dofs when ``bcs``."""
        build = {"mass": self.mass_form, "stiffness": self.stiffness0_form}[which]
        A = dolfinx.fem.petsc.assemble_matrix(self._form(which, build),
                                              bcs=self.dirichlet_bcs() if bcs else None)
        A.assemble()
        return A

    # ------------------------------------------------------------------ state
    @property
    def active(self) -> bool:
        return float(self._on.value) != 0.0

    @active.setter
    def active(self, on: bool) -> None:
        self._on.value = 1.0 if on else 0.0
        if self.problem.solver is not None:
            self.problem.solver.invalidate_tangent()

    def displacement_array(self) -> np.ndarray:
        """The displacement dofs of ``problem.w`` (a copy, on V's local numbering)."""
        return self.problem.w.x.array[self.dofs]

    def initialize(self, v0=None, acceleration: str = "consistent") -> None:
        """(Re)start from the current solution: u_n = u(problem.w), t_n = problem.time,
        v_n = v0, a_n consistent (M a = -R - C v) or zero."""
        if acceleration not in ("consistent", "zero"):
            raise ValueError(f"initial acceleration = {acceleration!r}: allowed "
                             "'consistent', 'zero'")
        self.u_n.x.array[:] = self.displacement_array()
        self.t_n = float(self.problem.time)
        if v0 is None:
            self.v_n.x.array[:] = 0.0
        elif isinstance(v0, dolfinx.fem.Function):
            self.v_n.x.array[:] = v0.x.array
        elif callable(v0):
            self.v_n.interpolate(v0)
        else:
            self.v_n.x.array[:] = np.asarray(v0, dtype=np.float64).reshape(-1)
        self.a_n.x.array[:] = 0.0
        self._a0_pending = acceleration == "consistent"
        if self._a0_pending and self.problem._solver is not None:
            self._consistent_acceleration()

    def _consistent_acceleration(self) -> None:
        """M a_0 = -R(w_0) - C v_0 at the current time (problem.time == t_n)."""
        self._a0_pending = False
        pr = self.problem
        on = float(self._on.value)
        self._on.value = 0.0
        try:
            R = pr.internal_force_vector()
        finally:
            self._on.value = on
        bcs = self.dirichlet_bcs()
        n_own = self.V.dofmap.index_map.size_local * self.V.dofmap.index_map_bs
        b = dolfinx.fem.petsc.create_vector(self.V)
        b.array_w[:] = -R.array_r[self.dofs[:n_own]]
        R.destroy()
        if float(self.rayleigh_alpha.value) or float(self.rayleigh_beta.value):
            v = ufl.TestFunction(self.V)
            Cv = dolfinx.fem.petsc.assemble_vector(
                self._form("Cv0", lambda: self._damping(self.v_n, v)))
            Cv.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            b.axpy(-1.0, Cv)
            Cv.destroy()
        dolfinx.fem.petsc.set_bc(b, bcs)
        M = self.assemble_matrix("mass")
        ksp = PETSc.KSP().create(pr.mesh.comm)
        ksp.setOperators(M)
        ksp.setType("cg")
        ksp.getPC().setType("jacobi")
        ksp.setTolerances(rtol=1e-14, atol=1e-300, max_it=10000)
        x = dolfinx.fem.petsc.create_vector(self.V)
        ksp.solve(b, x)
        if ksp.getConvergedReason() < 0:
            raise RuntimeError(f"initial acceleration: mass solve failed "
                               f"(PETSc reason {ksp.getConvergedReason()})")
        self.a_n.x.array[:n_own] = x.array_r
        self.a_n.x.scatter_forward()
        for obj in (ksp, M, x, b):
            obj.destroy()

    def _on_time(self, t: float) -> None:
        if self._in_hook:
            return
        dt = self._step_from_committed(t)
        if dt > 0.0:
            old = float(self.dt.value)
            self.dt.value = dt
            # the inertia and damping terms scale with 1/dt: a kept tangent no longer fits
            if self.problem.solver is not None and abs(dt - old) > 1e-9 * old:
                self.problem.solver.invalidate_tangent()
        if self._a0_pending and self.problem._solver is not None:
            # a_0 needs the loads and boundary values at t_0: visit t_0, solve, come back
            self._in_hook = True
            try:
                if t != self.t_n:
                    self.problem.set_time(self.t_n)
                self._consistent_acceleration()
                if t != self.t_n:
                    self.problem.set_time(t)
            finally:
                self._in_hook = False

    def _step_from_committed(self, t: float) -> float:
        """t - t_n, or 0 when t is t_n up to round-off."""
        dt = t - self.t_n
        return dt if dt > 1e-14 * max(1.0, abs(self.t_n)) else 0.0

    def _predict(self) -> tuple[np.ndarray, np.ndarray] | None:
        """u_{n+1}^0 = u_n + dt v_n (+ c dt^2 a_n with ``predictor="acceleration"``) on the
        displacement dofs of w (None at dt = 0 or while inactive)."""
        dt = self._step_from_committed(self.problem.time)
        if not self.active or dt == 0.0:
            return None
        guess = self.u_n.x.array + dt * self.v_n.x.array
        if self.predictor == "acceleration":
            c = 1.0 if self.scheme.kind == "backward-euler" else 0.5
            guess += (c * dt * dt) * self.a_n.x.array
        return self.dofs, guess

    def _on_commit(self, t: float) -> None:
        u1 = self.displacement_array()
        if self.active:
            dt = t - self.t_n
            v1, a1 = self.scheme.rates(u1, self.u_n.x.array, self.v_n.x.array,
                                       self.a_n.x.array, dt)
            self.v_n.x.array[:] = v1
            self.a_n.x.array[:] = a1
        else:
            self.v_n.x.array[:] = 0.0
            self.a_n.x.array[:] = 0.0
        self.u_n.x.array[:] = u1
        self.t_n = float(t)

    def save(self):
        return (self.u_n.x.array.copy(), self.v_n.x.array.copy(), self.a_n.x.array.copy(),
                self.t_n, float(self.dt.value), self._a0_pending)

    def restore(self, state) -> None:
        u, v, a, t_n, dt, pending = state
        self.u_n.x.array[:] = u
        self.v_n.x.array[:] = v
        self.a_n.x.array[:] = a
        self.t_n = float(t_n)
        self.dt.value = dt
        self._a0_pending = pending

    # ------------------------------------------------------------------ energies
    def _assemble(self, key: str, build) -> float:
        val = dolfinx.fem.assemble_scalar(self._form(key, build))
        return float(self.problem.mesh.comm.allreduce(val, op=MPI.SUM))

    def kinetic_energy(self) -> float:
        """1/2 v_n . M v_n (J), at the committed velocity (point masses included)."""
        v = self.v_n

        def build():
            form = sum(0.5 * self.rho[t] * ufl.inner(v, v) * self.problem._dx(t)
                       for t in range(len(self.problem.regions)))
            if self.point_masses:
                form = form + 0.5 * self.point_masses.inner(v, v)
            return form

        return self._assemble("kinetic", build)

    def strain_energy(self, volumetric: str = "hu-washizu") -> float:
        """int W_dev + U dX (J) at the current solution (see the module docstring)."""
        if volumetric not in ("hu-washizu", "J"):
            raise ValueError(f"volumetric = {volumetric!r}: allowed 'hu-washizu', 'J'")
        pr = self.problem

        def build():
            u, p, Jt = pr.fields()
            kin = pr.kinematics(u)
            form = 0
            for tag, region in enumerate(pr.regions):
                mat, c = region.material, pr._constants[tag]
                W = mat.deviatoric_energy(kin, c)
                if pr.mixed and volumetric == "hu-washizu":
                    W = W + volumetric_energy(Jt, c["kappa"], mat.volumetric) + p * (kin.J - Jt)
                else:
                    W = W + volumetric_energy(kin.J, c["kappa"], mat.volumetric)
                form = form + W * pr._dx(tag)
            return form

        return self._assemble("strain_" + volumetric, build)

    def total_energy(self) -> float:
        return self.kinetic_energy() + self.strain_energy()


# ---------------------------------------------------------------------- verification tools
@dataclass
class Modes:
    """Eigenpairs K phi = w^2 M phi on V (M-orthonormal phi, zero on fixed dofs) and the
    dense consistent mass M."""

    omega: np.ndarray
    vectors: np.ndarray
    mass: np.ndarray

    def coordinates(self, x: np.ndarray) -> np.ndarray:
        """Modal coordinates phi_k^T M x of a displacement/velocity array on V."""
        return self.vectors.T @ (self.mass @ np.asarray(x))


def _dense(A: PETSc.Mat) -> np.ndarray:
    out = A.convert("dense").getDenseArray().copy()
    A.destroy()
    return out


def modal_analysis(dyn: Dynamics, num: int | None = None,
                   stiffness: str = "reference") -> Modes:
    """The lowest ``num`` (all: None) modes K phi = w^2 M phi on the free dofs of V (serial,
    dense matrices: small meshes only).

    ``stiffness="reference"``: K = K0, the small-strain stiffness of the damping term;
    ``"tangent"``: the problem's own tangent at its current state (inertia off), with the
    pressure and dilatation dofs of the mixed formulation condensed out -- the linearised
    system that the time integration actually sees (equal to K0 at the reference state for
    the displacement formulation of the isotropic laws).
    """
    from scipy.linalg import eigh

    if stiffness not in ("reference", "tangent"):
        raise ValueError(f"stiffness = {stiffness!r}: allowed 'reference', 'tangent'")
    pr = dyn.problem
    if pr.mesh.comm.size > 1:
        raise RuntimeError("modal_analysis is serial (dense eigensolver)")
    dyn.dirichlet_bcs()
    M = _dense(dyn.assemble_matrix("mass", bcs=False))
    if stiffness == "reference":
        K = _dense(dyn.assemble_matrix("stiffness", bcs=False))
    else:
        on = float(dyn._on.value)
        dyn._on.value = 0.0
        try:
            A = dolfinx.fem.petsc.assemble_matrix(pr.jacobian_form)
            A.assemble()
            KW = _dense(A)
        finally:
            dyn._on.value = on
        u = dyn.dofs
        other = np.setdiff1d(np.arange(KW.shape[0]), u)
        K = KW[np.ix_(u, u)]
        if other.size:
            K = K - KW[np.ix_(u, other)] @ np.linalg.solve(KW[np.ix_(other, other)],
                                                           KW[np.ix_(other, u)])
        K = 0.5 * (K + K.T)
    free = np.setdiff1d(np.arange(K.shape[0]), dyn._fixed)
    sub = None if num is None else (0, min(num, free.size) - 1)
    lam, phi = eigh(K[np.ix_(free, free)], M[np.ix_(free, free)], subset_by_index=sub)
    vectors = np.zeros((K.shape[0], lam.size))
    vectors[free] = phi
    return Modes(np.sqrt(np.maximum(lam, 0.0)), vectors, M)


def fit_oscillation(q: Sequence[float], dt: float, skip: int = 0) -> tuple[float, float]:
    """(angular frequency W, decay rate s) of a uniformly sampled single-mode response
    q_n = A exp(-s n dt) sin(W n dt + phi): least squares on the two-term recurrence
    q_{n+1} = c1 q_n + c2 q_{n-1}, whose roots are exp((-s +- iW) dt). Exact for the linear
    discrete solutions of the schemes (no interpolation of zero crossings or peaks)."""
    q = np.asarray(q, dtype=np.float64)[skip:]
    A = np.column_stack([q[1:-1], q[:-2]])
    c1, c2 = np.linalg.lstsq(A, q[2:], rcond=None)[0]
    r = math.sqrt(max(-c2, 0.0))
    theta = math.acos(float(np.clip(c1 / (2.0 * r), -1.0, 1.0)))
    return theta / dt, -math.log(r) / dt
