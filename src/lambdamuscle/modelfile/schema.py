"""The structure of a model file (pydantic models; unknown keys are errors).

Values whose shape depends on other values (law parameters, commands, fibres, prescribed
values) are kept as raw data here and checked by :mod:`.params` and :mod:`.signals`.
Numbers of a physical kind accept units: ``2500`` or ``"2.5 kPa"`` (see :mod:`.units`).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

from lambdamuscle.fem.dynamics import DEFAULT_SCHEME, PREDICTORS, SCHEMES
from lambdamuscle.fem.solid import VARIATIONS
from lambdamuscle.materials.registry import MATERIALS
from lambdamuscle.modelfile.errors import suggest
from lambdamuscle.modelfile.units import UnitError, parse_quantity
from lambdamuscle.solvers.krylov import LINEAR_SOLVERS
from lambdamuscle.solvers.linear import LINEAR_SYSTEMS
from lambdamuscle.solvers.newton import TANGENT_POLICIES
from lambdamuscle.solvers.petsc_options import DIRECT_DEFAULTS
from lambdamuscle.solvers.stepping import StepControl

__all__ = [
    "GENERATORS", "MUSCLE_LAWS", "AnalysisSpec", "BoundarySpec", "ContactSpec", "MaterialSpec",
    "MeshSpec",
    "ModelSpec", "MuscleSpec", "NewtonSpec", "OutputSpec", "PointMassSpec", "ProbeSpec",
    "SetSpec",
]

GENERATORS = ("box", "fusiform", "lips", "badin-face")
MUSCLE_LAWS = ("dfm", "hill")
CELL_TYPES = ("hexahedron", "tetra", "tetra10")


def custom(message: str) -> PydanticCustomError:
    return PydanticCustomError("model_file", "{m}", {"m": message})


def _quantity(dimension: str):
    def convert(value):
        try:
            return parse_quantity(value, dimension)
        except UnitError as exc:
            raise custom(str(exc)) from None
    return BeforeValidator(convert)


def Q(dimension: str, **limits):  # noqa: N802  (a type factory)
    """A float of a physical kind with optional limits (gt, ge, lt, le)."""
    return Annotated[float, _quantity(dimension), Field(**limits)]


def _choice(allowed, what: str):
    def check(value):
        if not isinstance(value, str):
            raise custom(f"must be a string naming {what}; allowed: {', '.join(allowed)}")
        if value not in allowed:
            raise custom(f"unknown {what}{suggest(value, allowed)}; allowed: "
                         f"{', '.join(allowed)}")
        return value
    return BeforeValidator(check)


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


# ------------------------------------------------------------------------------ mesh
SET_SOURCES = ("file", "ids", "where", "box", "nearest", "mesh", "union", "all", "boundary")


class SetSpec(Strict):
    """A named node or cell set: exactly one source, minus the ``exclude`` sets."""

    file: str | None = None
    base: Literal[0, 1] = 1
    ids: list[int] | None = None
    where: str | None = None
    box: Annotated[list[Annotated[list[Q("length")], Field(min_length=3, max_length=3)]],
                   Field(min_length=2, max_length=2)] | None = None
    nearest: Annotated[list[Q("length")], Field(min_length=3, max_length=3)] | None = None
    mesh: str | None = None
    union: Annotated[list[str], Field(min_length=1)] | None = None
    all: Literal[True] | None = None
    boundary: Literal[True] | None = None
    exclude: list[str] = []

    @model_validator(mode="after")
    def _one_source(self):
        given = [k for k in SET_SOURCES if getattr(self, k) is not None]
        if len(given) != 1:
            what = "none" if not given else ", ".join(given)
            raise custom(f"a set needs exactly one of {', '.join(SET_SOURCES)} (got {what})")
        if "base" in self.model_fields_set and self.file is None:
            raise custom("base applies to id-list files (file = ...) only")
        return self

    @property
    def source(self) -> str:
        return next(k for k in SET_SOURCES if getattr(self, k) is not None)


class MeshSpec(Strict):
    file: str | None = None
    generator: Annotated[str, _choice(GENERATORS, "mesh generator")] | None = None
    parameters: dict[str, Any] = {}
    scale: Q("dimensionless", gt=0) = 1.0
    cell_type: Annotated[str, _choice(CELL_TYPES, "cell type")] | None = None
    orientation: Literal["repair", "check"] = "repair"
    cell_sets: dict[str, SetSpec] = {}
    node_sets: dict[str, SetSpec] = {}

    @model_validator(mode="after")
    def _file_or_generator(self):
        if (self.file is None) == (self.generator is None):
            raise custom("give exactly one of mesh.file (a mesh file) or mesh.generator "
                         f"({', '.join(GENERATORS)})")
        if self.file is not None and self.parameters:
            raise custom("mesh.parameters belong to a generator; a mesh file takes none")
        if self.generator is not None and self.cell_type is not None:
            raise custom("mesh.cell_type selects the cells of a mesh file; give a generator's "
                         "cell type in mesh.parameters.cell_type")
        return self


# ------------------------------------------------------------------------------ laws
class MaterialSpec(Strict):
    cell_set: str
    law: Annotated[str, _choice(tuple(MATERIALS), "material law")]
    parameters: dict[str, Any] = {}
    fibres: Any = None


class MuscleSpec(Strict):
    name: Annotated[str, Field(min_length=1)]
    cell_set: str
    law: Annotated[str, _choice(MUSCLE_LAWS, "muscle law")]
    parameters: dict[str, Any] = {}
    command: Any
    command_is: Literal["excitation", "activation"] | None = None
    fibres: Any = "mesh"

    @model_validator(mode="after")
    def _command_kind(self):
        if self.law == "dfm" and self.command_is is not None:
            raise custom("command_is applies to hill muscles; a dfm command is the threshold "
                         "lambda*")
        return self


# ------------------------------------------------------------------------------ boundary

class _BC(Strict):
    node_set: str


class FixedBC(_BC):
    type: Literal["fixed"]
    components: Any = "xyz"


class DisplacementBC(_BC):
    type: Literal["displacement"]
    component: Any
    value: Any = 0.0


class NodalForceBC(_BC):
    type: Literal["nodal-force"]
    force: Annotated[list[Q("force")], Field(min_length=3, max_length=3)]
    scale: Any = 1.0


class TractionBC(_BC):
    type: Literal["traction"]
    traction: Annotated[list[Q("pressure")], Field(min_length=3, max_length=3)]
    scale: Any = 1.0


class PressureBC(_BC):
    type: Literal["pressure"]
    pressure: Q("pressure")
    scale: Any = 1.0


class FacingSpec(Strict):
    direction: Annotated[list[float], Field(min_length=3, max_length=3)]
    min_cos: Annotated[float, Field(ge=-1.0, lt=1.0)] = 0.5


class SupportBC(_BC):
    """A rigid frictionless one-sided penalty support of the set's boundary faces."""
    type: Literal["support"]
    normal: Literal["facet"] | Annotated[list[float], Field(min_length=3, max_length=3)] = \
        "facet"
    penalty: Q("stiffness_per_area", gt=0) | None = None
    modulus: Q("pressure", gt=0) | None = None
    factor: Q("dimensionless", gt=0) = 100.0
    origin: Annotated[list[Q("length")], Field(min_length=3, max_length=3)] | None = None
    facing: FacingSpec | None = None
    #: the node set of a rigid-motion boundary of this file that carries the obstacle
    #: (e.g. the lower teeth on the jaw); None: the obstacle is fixed
    moves_with: Annotated[str, Field(min_length=1)] | None = None
    #: the width of the C1 ramp of the penalty at contact (m; 0: the plain kink)
    smoothing: Q("length", ge=0) = 0.0

    @model_validator(mode="after")
    def _stiffness(self):
        if (self.penalty is None) == (self.modulus is None):
            raise custom("give one of penalty (Pa/m) or modulus (Pa, with factor: "
                         "k = factor * modulus / h)")
        if self.origin is not None and self.normal == "facet":
            raise custom("a plane obstacle (origin) needs a fixed normal = [nx, ny, nz]")
        return self


class RigidMotionBC(_BC):
    """The set's nodes follow a rigid motion: rotation by ``angle`` (degrees, a number, rows
    [[t, deg], ...] or a file; piecewise linear) about ``axis`` through ``point`` (m, or a
    named estimate: "badin-condyles"), plus ``translation`` rows [[t, dx, dy, dz], ...] (m).
    The default axis [0, -1, 0] makes a positive angle open the jaw on a face with x
    backwards and z up (lambdamuscle.fem.rigid_motion)."""
    type: Literal["rigid-motion"]
    point: str | Annotated[list[Q("length")], Field(min_length=3, max_length=3)]
    axis: Annotated[list[float], Field(min_length=3, max_length=3)] = [0.0, -1.0, 0.0]
    angle: Any = 0.0
    translation: list[Annotated[list[float], Field(min_length=4, max_length=4)]] | None = None


class ContactSpec(Strict):
    """[[contact]]: frictionless contact (augmented Lagrangian or penalty) between two
    boundary surfaces (node sets:
    the boundary faces with all their nodes in the set; ``facing_*`` keeps the faces whose
    outward normal points that way); lambdamuscle.fem.contact."""
    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")]
    surface_a: Annotated[str, Field(min_length=1)]
    surface_b: Annotated[str, Field(min_length=1)]
    facing_a: FacingSpec | None = None
    facing_b: FacingSpec | None = None
    method: Literal["augmented-lagrangian", "penalty"] = "augmented-lagrangian"
    penalty: Q("stiffness_per_area", gt=0) | None = None
    modulus: Q("pressure", gt=0) | None = None
    factor: Q("dimensionless", gt=0) | None = None   # None: 10 (augmented Lagrangian), 100
    two_pass: bool = True
    search_radius: Q("length", gt=0) | None = None
    penetration_tol: Q("length", gt=0) = 5e-5      # augmented Lagrangian
    max_augmentations: Annotated[int, Field(ge=0, le=1000)] = 10

    @model_validator(mode="after")
    def _stiffness(self):
        if (self.penalty is None) == (self.modulus is None):
            raise custom("give one of penalty (Pa/m) or modulus (Pa, with factor: "
                         "eps = factor * modulus / h)")
        if self.surface_a == self.surface_b and self.facing_a == self.facing_b:
            raise custom(f"surface_a and surface_b are the same surface {self.surface_a!r}")
        return self


BoundarySpec = Annotated[FixedBC | DisplacementBC | NodalForceBC | TractionBC | PressureBC
                         | SupportBC | RigidMotionBC, Field(discriminator="type")]
BOUNDARY_TYPES = ("fixed", "displacement", "nodal-force", "traction", "pressure", "support",
                  "rigid-motion")


# ------------------------------------------------------------------------------ analysis
PetscValue = str | int | float | bool


class NewtonSpec(Strict):
    rtol: Q("dimensionless", gt=0) = 1e-9
    atol: Q("dimensionless", ge=0) = 1e-12
    stol: Q("dimensionless", ge=0) = 1e-14
    max_iterations: Annotated[int, Field(ge=1, le=10_000)] = 20
    line_search: bool = True
    min_alpha: Q("dimensionless", gt=0, le=1) = 1.0 / 64.0
    divergence_factor: Q("dimensionless", gt=1) = 1e6
    tangent: Annotated[str, _choice(TANGENT_POLICIES, "Newton tangent policy")] = "full"
    lag_ratio: Q("dimensionless", gt=0, lt=1) = 0.5
    max_secant_updates: Annotated[int, Field(ge=1, le=1000)] = 20
    linear_system: Annotated[str, _choice(LINEAR_SYSTEMS, "Newton linear system")] = "condensed"
    symmetric: Literal["auto", "off"] = "auto"
    factorisation: Literal["auto", "cholesky", "ldlt", "lu"] = "auto"
    convergence: Literal["residual", "increment"] = "residual"
    dtol: Q("dimensionless", gt=0) = 1e-3
    etol: Q("dimensionless", gt=0) = 1e-2
    #: absolute floors of the increment and energy tests (NewtonOptions)
    dtol_abs: Q("length", ge=0) = 0.0
    etol_abs: Q("dimensionless", ge=0) = 0.0  # J
    linearised_step: bool = False
    linearised_rtol: Q("dimensionless", gt=0) = 1e-2
    linearised_accept: Literal["first", "any"] = "first"
    linearised_refresh: bool = False
    linear_solver: Annotated[str, _choice(LINEAR_SOLVERS, "Newton linear solver")] = "direct"
    #: a failed Newton step at or below dt / 8 is redone by pseudo-transient continuation
    continuation: Literal["none", "pseudo-transient"] = "none"
    #: added to DIRECT_DEFAULTS when the model is read (``merge_petsc_options``)
    petsc_options: dict[str, PetscValue] = dict(DIRECT_DEFAULTS)  # pydantic copies it


def _density(value):
    """A density (kg/m^3) or a table of densities per material cell set."""
    def one(v, where=""):
        try:
            d = parse_quantity(v, "density")
        except UnitError as exc:
            raise custom(f"{where}{exc}") from None
        if not d > 0:
            raise custom(f"{where}must be > 0 (kg/m^3)")
        return d
    if isinstance(value, dict):
        return {k: one(v, f"density of cell set {k!r} ") for k, v in value.items()}
    return one(value)


class PointMassSpec(Strict):
    """A mass on a node set, shared equally by its nodes (dynamic analyses)."""
    node_set: str
    mass: Q("mass", gt=0)


class AnalysisSpec(Strict):
    type: Literal["quasi-static", "dynamic"] = "quasi-static"
    t_end: Q("time", gt=0) = 1.0
    dt: Q("time", gt=0) = 0.1
    dt_min: Q("time", gt=0) | None = None
    dt_max: Q("time", gt=0) | None = None
    grow: Q("dimensionless", ge=1) = 1.5
    cut: Q("dimensionless", gt=0, lt=1) = 0.5
    easy_iterations: Annotated[int, Field(ge=0)] = 4
    formulation: Literal["mixed", "displacement"] = "mixed"
    variations: Annotated[str, _choice(VARIATIONS, "tangent differentiation")] = "invariant"
    quadrature_degree: Annotated[int, Field(ge=1, le=12)] | None = None
    scheme: Annotated[str, _choice(SCHEMES, "time integration scheme")] = DEFAULT_SCHEME
    rho_inf: Q("dimensionless", ge=0, le=1) = 0.8
    density: Annotated[float | dict[str, float], BeforeValidator(_density)] = 1000.0
    rayleigh_alpha: Q("rate", ge=0) = 0.0
    rayleigh_beta: Q("time", ge=0) = 0.0
    initial_acceleration: Literal["consistent", "zero"] = "consistent"
    predictor: Annotated[str, _choice(PREDICTORS, "Newton starting guess")] = "velocity"
    point_masses: list[PointMassSpec] = []
    newton: NewtonSpec = NewtonSpec()

    @model_validator(mode="after")
    def _steps(self):
        if self.dt > self.t_end:
            raise custom(f"dt = {self.dt:g} s exceeds t_end = {self.t_end:g} s; allowed: "
                         "0 < dt <= t_end")
        if self.dt_min is not None and self.dt_min > self.dt:
            raise custom(f"dt_min = {self.dt_min:g} s exceeds dt = {self.dt:g} s; allowed: "
                         "dt_min <= dt")
        if self.dt_max is not None and self.dt_max < self.dt:
            raise custom(f"dt_max = {self.dt_max:g} s is below dt = {self.dt:g} s; allowed: "
                         "dt_max >= dt")
        if self.t_end / self.dt_min_value > 1e9:
            raise custom(f"t_end / dt_min = {self.t_end / self.dt_min_value:.3g}; allowed: "
                         "at most 1e9 steps")
        return self

    def _steps_rule(self) -> StepControl:
        """The step sizes as the stepper fills them in (its rule for dt_min, dt_max)."""
        return StepControl(t_end=self.t_end, dt=self.dt, dt_min=self.dt_min,
                           dt_max=self.dt_max)

    @property
    def dt_min_value(self) -> float:
        return self._steps_rule().dt_min

    @property
    def dt_max_value(self) -> float:
        return self._steps_rule().dt_max


# ------------------------------------------------------------------------------ output
class ProbeSpec(Strict):
    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")]
    type: Literal["displacement", "reaction"]
    node_set: str


class OutputSpec(Strict):
    folder: str | None = None
    csv_every: Annotated[int, Field(ge=1)] = 1
    xdmf_every: Annotated[int, Field(ge=0)] = 10
    checkpoint_every: Annotated[int, Field(ge=0)] = 0
    keep_checkpoints: Annotated[int, Field(ge=1)] = 2
    progress: bool = True
    probes: list[ProbeSpec] = []


class ModelSpec(Strict):
    title: str = ""
    data_folder: str = "."
    mesh: MeshSpec
    materials: Annotated[list[MaterialSpec], Field(min_length=1)]
    muscles: list[MuscleSpec] = []
    boundary: list[BoundarySpec] = []
    contact: list[ContactSpec] = []
    analysis: AnalysisSpec = AnalysisSpec()
    output: OutputSpec = OutputSpec()
    #: ``lambdamuscle inverse``'s table, checked by modelfile.inverse_spec
    inverse: dict[str, Any] | None = None

    @model_validator(mode="after")
    def _unique_names(self):
        for what, items in (("muscle", self.muscles), ("probe", self.output.probes),
                            ("contact", self.contact)):
            seen = set()
            for it in items:
                if it.name in seen:
                    raise custom(f"two {what}s are named {it.name!r}; names must be unique")
                seen.add(it.name)
        return self
