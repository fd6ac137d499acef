"""The unloading experiment: Feldman's invariant characteristic (IC), measured the way it was
measured (Asatryan and Feldman 1965; Feldman 1986): a muscle holds a load with its command
fixed, part of the load is suddenly removed, and the muscle settles at a new equilibrium.

Set-up (1D twin and 3D FE column). A muscle of rest length L0 and square cross-section
(width w, A0 = w^2) along x, fixed at x = 0 (u_x = 0; symmetry planes y = 0, z = 0, so that
the stress is uniaxial and the column homogeneous), holds at x = L0 a mass m and a dashpot b
(the limb and the load, moved by a torque-motor-like external force F_load(t), a dead
traction F_load / A0 on the end face). Its command is fixed: lambda* for the DFM; for Hill the
constant activation a0 that holds the same initial load at the same initial stretch lam0:

    a0 = (F0 / A0 - P(lam0)) / (sigma_max f_L(lam0)),   F0 = A0 (s_DFM(lam0) + P(lam0)).

Before t = 0 the muscle holds F0 at lam0 at rest; at t = 0 the load drops to F_i = F0 (1 -
i / (N + 1)), i = 1..N, one run per level. Motion (1D):

    m L0 lam'' + b L0 lam' = F_load(t) - A0 (s(lam, lam', t) + P(lam)),

with s the DFM with its reflex delay d (s = sigma_max (exp(k [lam(t - d) - lambda* + mu
lam'(t - d)]^+) - 1), no cap) or Hill at a0 (with Thelen's force-velocity). The 1D mass is m +
rho A0 L0 / 3 (the column's kinetic energy in uniform stretching), its damping b + 3 eta A0 /
L0. 3D: the same column with inertia (density rho, generalized-alpha), a deviatoric tissue
viscosity eta (int 2 eta dev eps(v) : eps(w) dX) and the end mass and dashpot as surface terms
on the end face, (m / A0) int a . w dA + (b / A0) int v . w dA, with the scheme's acceleration
and velocity of the unknown displacement; the load is preloaded quasi-statically (the column
starts homogeneously stretched to lam0 under F0, a few quasi-static steps, then a dynamic hold
until the delayed stretch is steady).

Why the viscosity: during one reflex delay the DFM's stress depends on the past stretch only,
so the muscle has no instantaneous stiffness; each internal mode of the column (stiffness
~ E_a A / l, E_a = sigma_max k exp(k A)) is a delayed negative feedback that grows unless
its damping exceeds about its stiffness times the delay: 3 eta > E_a d (the 1D twin's
condition b > K d, mode by mode). The default eta = 5 kPa s meets it with E_a <= 5e5 Pa,
d = 20 ms; the 1D twin has the same damping in its single mode.

Equilibria (the end of each transient, t = t_end):

- DFM: on the IC, F = A0 (sigma_max (exp(k (lam - lambda*)) - 1) + P(lam)) (P = 0 with passive
  off; the 3D column then keeps a negligible neo-Hookean matrix, mu = 1e-4 sigma_max, that
  shifts its equilibria by ~1e-3 of the load at the lowest level); the fit
  ``fit_invariant_characteristic`` of ln(1 + (F / A0 - P) / sigma_max) against lam recovers
  k and lambda*.
- Hill at constant a0: on its force-length curve F = A0 (a0 sigma_max f_L(lam) + P(lam)),
  far from the DFM's: it needs the activation a_i = (F_i / A0 - P(lam_i)) / (sigma_max
  f_L(lam_i)) to land where the DFM lands (lam_i) -- the activation a Hill model must be
  given, level by level, to reproduce what the DFM does with one fixed command.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lambdamuscle.io.csv_table import CsvTable
from lambdamuscle.muscle import laws
from lambdamuscle.muscle.lumped import (
    LumpedMuscle,
    fit_invariant_characteristic,
    passive_from_law,
    simulate_load,
)
from lambdamuscle.muscle.params import C_LITERATURE, DFMParams, HillParams

MODELS = ("dfm", "hill")

#: what each panel of unloading.png shows, and how it bears on the paper's claim
FIGURE_NOTES = {
    "left": "force against stretch: the DFM's invariant characteristic (IC, the static curve "
            "of the fixed command lambda*), Hill's force-length curve at the constant "
            "activation a0 that holds the same initial load at the same stretch, the "
            "transients after each unloading (thin lines, 1D) and the new equilibria (dots "
            "1D, crosses 3D). The DFM's equilibria lie on its IC: one fixed command gives the "
            "whole family of equilibria that Feldman measured.",
    "middle": "stretch against time after the load drop at t = 0 (1D solid, 3D dashed): the "
              "DFM's force holds for one reflex delay, then the muscle settles; Hill at "
              "constant activation shortens much further, down its force-length curve.",
    "right": "the activation a Hill muscle needs at each new equilibrium to hold the new load "
             "at the DFM's stretch, against the load: a different activation for every load, "
             "while the DFM's command stays the same -- the 'complex activation dynamics' a "
             "Hill-type model would need to reproduce the unloading experiment.",
    "claim": "The paper says the DFM gives 'a simple way to simulate such behavior which would "
             "be accounted for by a complex activation dynamics in a Hill-type model'. Here "
             "the DFM reproduces the unloading equilibria (on the IC, fitted k and lambda* "
             "equal the model's) with one constant command; Hill reproduces them only with "
             "the per-level activations listed (hill_matching_activation), which fall with "
             "the load: a load-dependent (i.e. length-feedback) activation.",
}


@dataclass
class UnloadingSettings:
    models: tuple[str, ...] = MODELS
    passive: bool = True
    levels: int = 5
    dims: tuple[str, ...] = ("1d", "3d")
    L0: float = 0.03                 # m
    width: float = 0.003             # m (slender: width / L0 = 0.1)
    cells: int = 8                   # along the column (3D)
    sigma_max: float = 1.0e5         # Pa (both laws)
    k: float | None = None           # default c L0 (c = 112 /m)
    lambda_star: float = 0.78
    initial_stretch: float = 0.9     # lam0, where the initial load is held
    delay: float = 0.02              # s, reflex delay d
    reflex_damping: float = 0.0      # s, DFM velocity sensitivity mu
    mass: float = 0.05               # kg at the free end
    damping: float = 0.0             # N s / m, a dashpot at the free end
    viscosity: float = 5.0e3         # Pa s, the column's deviatoric tissue viscosity
    density: float = 1060.0          # kg / m^3 (3D column; 1D adds rho A0 L0 / 3)
    kappa: float = 1.0e9
    tissue: dict = field(default_factory=lambda: {"c10": 2500.0, "c20": 1175.0})
    t_before: float = 0.1            # s shown before the drop (1D)
    t_after_1d: float = 3.0          # s after the drop
    t_after_3d: float = 2.0
    t_settle_3d: float = 0.5         # s of dynamic hold at the full load before the drop
    dt_1d: float = 1e-3
    dt_3d: float = 5e-3
    rho_inf: float = 0.5             # generalized-alpha spectral radius (3D)

    def __post_init__(self) -> None:
        bad = [m for m in self.models if m not in MODELS]
        if bad or not self.models:
            raise ValueError(f"unloading: models = {list(self.models)!r}; allowed "
                             f"{', '.join(MODELS)}")
        bad = [d for d in self.dims if d not in ("1d", "3d")]
        if bad or not self.dims:
            raise ValueError(f"unloading: dims = {list(self.dims)!r}; allowed '1d', '3d'")
        if isinstance(self.levels, bool) or not isinstance(self.levels, int) or self.levels < 1:
            raise ValueError(f"unloading: levels = {self.levels!r} must be an integer >= 1")
        for name in ("L0", "width", "sigma_max", "mass", "density", "kappa", "t_after_1d",
                     "t_after_3d", "dt_1d", "dt_3d", "initial_stretch"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"unloading: {name} = {v!r} must be a positive number")
        for name in ("delay", "reflex_damping", "damping", "viscosity", "t_before", "t_settle_3d"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"unloading: {name} = {v!r} must be a number >= 0")
        if not self.initial_stretch > self.lambda_star:
            raise ValueError(f"unloading: initial_stretch = {self.initial_stretch} must exceed "
                             f"lambda_star = {self.lambda_star} (the DFM holds no load below "
                             "its threshold)")
        if not 0.6 < self.initial_stretch < 1.0:
            raise ValueError(f"unloading: initial_stretch = {self.initial_stretch} must lie in "
                             "(0.6, 1): Hill's constant-activation equilibria are stable on "
                             "the ascending limb of its force-length curve only")
        if int(self.cells) < 1:
            raise ValueError(f"unloading: cells = {self.cells!r} must be >= 1")

    @property
    def k_value(self) -> float:
        return self.k if self.k is not None else C_LITERATURE * self.L0

    @property
    def area(self) -> float:
        return self.width**2

    def passive_stress(self) -> Callable | None:
        """P(lam) of the tissue in parallel (closed form), None when passive is off."""
        if not self.passive:
            return None
        return passive_from_law("mooney-rivlin", self.tissue)

    def P(self, lam) -> float:
        p = self.passive_stress()
        return 0.0 if p is None else float(p(lam))

    def dfm_params(self, lambda_star=None) -> DFMParams:
        return DFMParams(sigma_max=self.sigma_max, k=self.k_value,
                         lambda_star=self.lambda_star if lambda_star is None else lambda_star,
                         cap="none", delay=self.delay,
                         reflex_damping=self.reflex_damping, name="dfm")

    def initial_load(self) -> float:
        """F0 = A0 (s_DFM(lam0) + P(lam0)) (N)."""
        s = self.sigma_max * (math.exp(self.k_value * (self.initial_stretch - self.lambda_star))
                              - 1.0)
        return self.area * (s + self.P(self.initial_stretch))

    def hill_activation(self) -> float:
        """a0: Hill holds F0 at lam0."""
        fl = float(laws.force_length(self.initial_stretch))
        a = (self.initial_load() / self.area - self.P(self.initial_stretch)) / (
            self.sigma_max * fl)
        if not 0.0 < a <= 1.0:
            raise ValueError(f"unloading: Hill needs activation {a:.4g} to hold the initial "
                             "load; lower sigma_max's load (initial_stretch - lambda_star)")
        return a

    def hill_params(self, activation=None) -> HillParams:
        return HillParams(sigma_max=self.sigma_max,
                          activation=self.hill_activation() if activation is None
                          else activation, name="hill")

    def level_loads(self) -> list[float]:
        F0 = self.initial_load()
        n = int(self.levels)
        return [F0 * (1.0 - i / (n + 1)) for i in range(1, n + 1)]

    @property
    def mass_1d(self) -> float:
        """m + rho A0 L0 / 3 (kg)."""
        return self.mass + self.density * self.area * self.L0 / 3.0

    @property
    def damping_1d(self) -> float:
        """b + 3 eta A0 / L0 (N s/m): the viscosity's dissipation 2 eta |dev eps'|^2 = 3 eta
        (lam')^2 per volume in isochoric uniaxial stretching."""
        return self.damping + 3.0 * self.viscosity * self.area / self.L0

    def ic_force(self, lam) -> float:
        """A0 (sigma_max (exp(k (lam - lambda*)) - 1) + P(lam)) (N), lam >= lambda*."""
        lam = float(lam)
        s = self.sigma_max * (math.exp(self.k_value * max(lam - self.lambda_star, 0.0)) - 1.0)
        return self.area * (s + self.P(lam))

    def hill_force(self, lam, activation: float) -> float:
        return self.area * (activation * self.sigma_max * float(laws.force_length(lam))
                            + self.P(lam))

    def matching_activation(self, lam: float, force: float) -> float:
        """The activation with which Hill holds ``force`` at ``lam`` (quasi-static)."""
        return (force / self.area - self.P(lam)) / (self.sigma_max
                                                    * float(laws.force_length(lam)))


@dataclass
class Transient:
    model: str
    dim: str
    level: int
    load: float
    times: np.ndarray       # relative to the drop
    stretch: np.ndarray
    force: np.ndarray       # muscle force (1D) / wall reaction (3D), N

    @property
    def equilibrium(self) -> tuple[float, float]:
        return float(self.stretch[-1]), float(self.force[-1])


# --------------------------------------------------------------------------------------------
# 1D
# --------------------------------------------------------------------------------------------


def run_unloading_1d(s: UnloadingSettings, model: str) -> list[Transient]:
    params = s.dfm_params() if model == "dfm" else s.hill_params()
    muscle = LumpedMuscle(params, s.L0, s.area, s.passive_stress())
    F0 = s.initial_load()
    out = []
    for i, Fi in enumerate(s.level_loads(), start=1):
        def load(t, Fi=Fi):
            return F0 if t < -1e-12 else Fi

        res = simulate_load(muscle, s.mass_1d, load, s.t_after_1d, s.dt_1d,
                            s.initial_stretch, damping=s.damping_1d, t0=-s.t_before)
        out.append(Transient(model, "1d", i, Fi, res.times, res.stretch, res.force))
    return out


# --------------------------------------------------------------------------------------------
# 3D
# --------------------------------------------------------------------------------------------


class _EndLoad:
    """The end face's load, mass m and dashpot b (surface densities per reference area A0),
    and the column's tissue viscosity eta, with the Dynamics' scheme:

        R_u += -(F_load(t) / A0) int e_x . v dA
               + on [ (m / A0) int a_m . v dA + (b / A0) int v_{n+1} . v dA
                      + int 2 eta dev(eps(v_{n+1})) : eps(v) dX ]

    (one facet measure: DOLFINx takes one set of facet tags per form)."""

    def __init__(self, problem, dynamics, where: str, load: Callable[[float], float],
                 mass: float, damping: float, area: float, viscosity: float = 0.0):
        from lambdamuscle._dolfinx import PETSc, dolfinx, ufl
        from lambdamuscle.fem.boundary import point_marker

        mesh = problem.mesh
        fdim = mesh.topology.dim - 1
        facets = dolfinx.mesh.locate_entities_boundary(mesh, fdim,
                                                       point_marker(problem.fm, where))
        ft = dolfinx.mesh.meshtags(mesh, fdim, np.sort(facets).astype(np.int32),
                                   np.ones(len(facets), dtype=np.int32))
        self.ds = ufl.Measure("ds", domain=mesh, subdomain_data=ft,
                              metadata={"quadrature_degree": problem.quadrature_degree})(1)
        self.dyn = dynamics
        self.on = dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0))
        self.traction = dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0))
        self.load = load
        self.area = area
        self.m = mass / area
        self.b = damping / area
        self.eta = dolfinx.fem.Constant(mesh, PETSc.ScalarType(viscosity))
        problem.add_residual_term(self._residual)
        problem.add_time_hook(self._on_time)

    def _on_time(self, t: float) -> None:
        self.traction.value = float(self.load(t)) / self.area

    def _residual(self, problem, u, v):
        from lambdamuscle._dolfinx import ufl

        dyn = self.dyn
        v1, a1 = dyn.scheme.rates(u, dyn.u_n, dyn.v_n, dyn.a_n, dyn.dt)
        am = dyn.scheme.inertia_acceleration(a1, dyn.a_n)
        inertia = self.on * (self.m * ufl.inner(am, v) + self.b * ufl.inner(v1, v))
        rate = ufl.dev(ufl.sym(ufl.grad(v1)))
        viscous = self.on * 2.0 * self.eta * ufl.inner(rate, ufl.sym(ufl.grad(v))) * ufl.dx(
            domain=problem.mesh, metadata={"quadrature_degree": problem.quadrature_degree})
        return (inertia - self.traction * v[0]) * self.ds + viscous

    def activate(self, on: bool) -> None:
        self.on.value = 1.0 if on else 0.0
        self.dyn.active = on


def run_unloading_3d(s: UnloadingSettings, model: str,
                     progress: Callable[[str], None] | None = None) -> list[Transient]:
    from lambdamuscle.fem.boundary import Dirichlet
    from lambdamuscle.fem.dynamics import Dynamics
    from lambdamuscle.fem.fe_mesh import create_fe_mesh
    from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
    from lambdamuscle.materials.isotropic import MooneyRivlin, NeoHookean
    from lambdamuscle.mesh.generators import box_mesh
    from lambdamuscle.muscle.fe_muscle import Muscle
    from lambdamuscle.solvers.newton import NewtonOptions
    from lambdamuscle.solvers.stepping import StepControl, run_steps

    L0, w, A0 = s.L0, s.width, s.area
    F0 = s.initial_load()
    # the column starts homogeneously at lam0 under F0 with its command; a few quasi-static
    # steps, then a dynamic settling hold at the full load before the drop (the FE muscle's
    # stretch history starts at 1: the hold fills it with the held stretch before the
    # delayed reflex is probed).
    t_hold, n_hold = 3.0, 3
    t_drop = t_hold + s.t_settle_3d
    level = {"fraction": 1.0}

    def scale(t):
        return 1.0 if t <= t_drop + 1e-12 else level["fraction"]

    fm = create_fe_mesh(box_mesh(L0, w, w, int(s.cells), 1, 1))
    law = (MooneyRivlin(kappa=s.kappa, **s.tissue) if s.passive
           else NeoHookean(mu=1e-4 * s.sigma_max, kappa=s.kappa))
    params = s.dfm_params() if model == "dfm" else s.hill_params()
    pr = SolidProblem(fm, [MaterialRegion("all", law)], fibres=(1.0, 0.0, 0.0),
                      dirichlet=[Dirichlet("xmin", 0), Dirichlet("ymin", 1),
                                 Dirichlet("zmin", 2)],
                      muscles=[Muscle(model, "all", params)],
                      dynamics=Dynamics(s.density, "generalized-alpha", rho_inf=s.rho_inf,
                                        initial_acceleration="zero"),
                      newton=NewtonOptions(atol=1e-10))
    dyn = pr.dynamics
    lam0 = s.initial_stretch
    pr.interpolate_displacement(lambda x: np.vstack([(lam0 - 1.0) * x[0],
                                                     (lam0**-0.5 - 1.0) * x[1],
                                                     (lam0**-0.5 - 1.0) * x[2]]))
    end = _EndLoad(pr, dyn, "xmax", lambda t: F0 * scale(t), s.mass, s.damping, A0,
                   s.viscosity)
    end.activate(False)
    run_steps(pr, StepControl(t_end=t_hold, dt=t_hold / n_hold))
    if s.t_settle_3d > 0.0:
        end.activate(True)
        run_steps(pr, StepControl(t_start=t_hold, t_end=t_drop, dt=s.dt_3d, dt_max=s.dt_3d))
        end.activate(False)
    from lambdamuscle._dolfinx import MPI

    end_dofs, _, _, _ = pr.locate_component_dofs("xmax", 0)
    end_dofs = end_dofs[end_dofs < pr.W.dofmap.index_map.size_local * pr.W.dofmap.index_map_bs]
    comm = pr.mesh.comm
    n_end = comm.allreduce(len(end_dofs), op=MPI.SUM)

    def state() -> tuple[float, float]:
        u_end = comm.allreduce(float(pr.w.x.array[end_dofs].sum()), op=MPI.SUM) / n_end
        return 1.0 + u_end / L0, float(-pr.reaction_force("xmin")[0])

    saved = pr.save_state()
    lam0, f0 = state()
    out = []
    for i, Fi in enumerate(s.level_loads(), start=1):
        if progress is not None:
            progress(f"unloading 3D {model}: level {i} of {s.levels}")
        pr.restore_state(saved)
        level["fraction"] = Fi / F0
        end.activate(True)
        pr.set_time(t_drop)
        times, lams, forces = [0.0], [lam0], [f0]

        def record(rec, times=times, lams=lams, forces=forces):
            lam, f = state()
            times.append(rec.time - t_drop)
            lams.append(lam)
            forces.append(f)

        run_steps(pr, StepControl(t_start=t_drop, t_end=t_drop + s.t_after_3d, dt=s.dt_3d,
                                  dt_max=s.dt_3d), on_step=record)
        end.activate(False)
        out.append(Transient(model, "3d", i, Fi, np.array(times), np.array(lams),
                             np.array(forces)))
    return out


# --------------------------------------------------------------------------------------------
# the experiment
# --------------------------------------------------------------------------------------------


def _fit(s: UnloadingSettings, points: list[tuple[float, float]]) -> tuple[float, float]:
    lam = np.array([p[0] for p in points])
    active = np.array([p[1] / s.area - s.P(p[0]) for p in points])
    return fit_invariant_characteristic(lam, active, s.sigma_max)


def run_unloading(s: UnloadingSettings, progress: Callable[[str], None] | None = None
                  ) -> tuple[dict, list[Transient]]:
    """All runs; returns (the unloading.json record, the transients)."""
    transients: list[Transient] = []
    for model in s.models:
        if "1d" in s.dims:
            if progress is not None:
                progress(f"unloading 1D {model}")
            transients += run_unloading_1d(s, model)
        if "3d" in s.dims:
            transients += run_unloading_3d(s, model, progress)
    F0 = s.initial_load()
    lam0 = s.initial_stretch
    rec: dict = {
        "k": s.k_value, "lambda_star": s.lambda_star, "sigma_max_Pa": s.sigma_max,
        "passive": s.passive, "initial_stretch": lam0, "initial_load_N": F0,
        "area_m2": s.area, "L0_m": s.L0, "delay_s": s.delay,
        "reflex_damping_s": s.reflex_damping,
        "mass_kg": s.mass, "damping_N_s_per_m": s.damping, "viscosity_Pa_s": s.viscosity,
        "mass_1d_kg": s.mass_1d, "damping_1d_N_s_per_m": s.damping_1d,
        "density_kg_per_m3": s.density,
        "models": list(s.models), "dims": list(s.dims),
        "hill_initial_activation": s.hill_activation() if "hill" in s.models else None,
    }
    by = {(t.model, t.dim, t.level): t for t in transients}
    for dim in ("1d", "3d"):
        key_k, key_l = f"dfm_{dim}_fit_k", f"dfm_{dim}_fit_lambda_star"
        rec[key_k] = rec[key_l] = None
        pts = [by[("dfm", dim, i)].equilibrium for i in range(1, s.levels + 1)
               if ("dfm", dim, i) in by]
        if pts:
            kf, lf = _fit(s, pts + [(lam0, F0)])
            rec[key_k], rec[key_l] = kf, lf
    levels = []
    for i, Fi in enumerate(s.level_loads(), start=1):
        row: dict = {"level": i, "load_N": Fi, "load_fraction": Fi / F0}
        for model in s.models:
            for dim in s.dims:
                t = by[(model, dim, i)]
                lam, f = t.equilibrium
                e = {"stretch": lam, "force_N": f,
                     "settled_rel": abs(f - Fi) / Fi}
                if model == "dfm":
                    e["ic_force_N"] = s.ic_force(lam)
                    e["ic_error_rel"] = abs(f - s.ic_force(lam)) / Fi
                else:
                    e["hill_curve_force_N"] = s.hill_force(lam, s.hill_activation())
                row[f"{model}_{dim}"] = e
        if "dfm" in s.models:
            for dim in s.dims:
                lam, _ = by[("dfm", dim, i)].equilibrium
                row[f"hill_matching_activation_{dim}"] = s.matching_activation(lam, Fi)
        levels.append(row)
    rec["levels"] = levels
    rec["figure"] = FIGURE_NOTES
    return rec, transients


def write_unloading(s: UnloadingSettings, out: Path,
                    progress: Callable[[str], None] | None = None) -> dict:
    """Runs the experiment and writes unloading.csv, unloading.json, unloading.png."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rec, transients = run_unloading(s, progress)
    table = CsvTable(out / "unloading.csv", ["model", "dim", "level", "time", "stretch",
                                              "force"])
    for t in transients:
        for tt, lam, f in zip(t.times, t.stretch, t.force, strict=True):
            table.append([t.model, t.dim, t.level, float(tt), float(lam), float(f)],
                         flush=False)
    table.flush()
    (out / "unloading.json").write_text(json.dumps(rec, indent=2))
    plot_unloading(s, rec, transients, out / "unloading.png")
    return rec


def plot_unloading(s: UnloadingSettings, rec: dict, transients: list[Transient],
                   path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    ax, ax_t, ax_a = axes
    lam = np.linspace(0.5, 1.0, 301)
    F0 = rec["initial_load_N"]
    colours = {"dfm": "tab:blue", "hill": "tab:red"}
    if "dfm" in s.models:
        ic = [s.ic_force(x) if x >= s.lambda_star else s.area * s.P(x) for x in lam]
        ax.plot(lam, ic, color=colours["dfm"], lw=2,
                label=f"DFM invariant characteristic (lambda* = {s.lambda_star:g})")
    if "hill" in s.models:
        a0 = rec["hill_initial_activation"]
        ax.plot(lam, [s.hill_force(x, a0) for x in lam], color=colours["hill"], lw=2,
                label=f"Hill force-length at a0 = {a0:.3f}")
    for t in transients:
        c = colours[t.model]
        if t.dim == "1d":
            ax.plot(t.stretch, t.force, color=c, lw=0.5, alpha=0.5)
            ax_t.plot(t.times, t.stretch, color=c, lw=1.0)
        else:
            ax_t.plot(t.times, t.stretch, color=c, lw=1.0, ls="--")
        lam_e, f_e = t.equilibrium
        ax.plot(lam_e, f_e, "o" if t.dim == "1d" else "x", color=c, ms=7 if t.dim == "1d"
                else 9, mfc="none" if t.dim == "1d" else None)
    ax.plot([s.initial_stretch], [F0], "ks", label="initial load")
    ax.plot([], [], "ko", mfc="none", label="equilibria 1D")
    ax.plot([], [], "kx", label="equilibria 3D")
    ax.set_xlabel("stretch")
    ax.set_ylabel("force (N)")
    ax.set_ylim(-0.1 * F0, 1.25 * F0)
    ax.set_xlim(0.5, 1.0)
    ax.set_title("equilibria after unloading")
    ax.legend(fontsize=7, loc="upper left")
    ax_t.axvline(0.0, color="0.6", lw=0.8)
    ax_t.axvline(s.delay, color="0.6", lw=0.8, ls=":")
    ax_t.set_xlabel("time after the load drop (s)")
    ax_t.set_ylabel("stretch")
    ax_t.set_title(f"transients (DFM blue, Hill red; 1D solid, 3D dashed; delay {s.delay:g} s)",
                   fontsize=9)
    if "dfm" in s.models:
        loads = [r["load_N"] for r in rec["levels"]]
        for dim, mk in (("1d", "o-"), ("3d", "x--")):
            key = f"hill_matching_activation_{dim}"
            if dim in s.dims:
                ax_a.plot(loads + [F0], [r[key] for r in rec["levels"]]
                          + [s.matching_activation(s.initial_stretch, F0)], mk,
                          color=colours["hill"], label=f"Hill activation matching DFM ({dim})")
        ax_a.axhline(s.matching_activation(s.initial_stretch, F0), color="0.5", ls=":",
                     label="a0 (constant)")
        ax_a.set_xlabel("load (N)")
        ax_a.set_ylabel("Hill activation")
        ax_a.set_title("activation Hill needs to land where the DFM lands", fontsize=9)
        ax_a.legend(fontsize=7)
    else:
        ax_a.set_axis_off()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
