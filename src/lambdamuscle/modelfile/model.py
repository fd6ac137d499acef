"""A model file read and checked as far as possible without the mesh: structure (pydantic),
law parameters, commands, prescribed values and fibre specifications, and the checks that
relate sections (muscles on material cell sets, densities per set, delays and time steps)."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lambdamuscle.materials.base import UncoupledMaterial
from lambdamuscle.modelfile.errors import ModelFileError, ModelWarnings, suggest
from lambdamuscle.modelfile.loader import apply_override, parse_override, read_toml, validate_spec
from lambdamuscle.modelfile.params import check_material, muscle_parameters
from lambdamuscle.modelfile.paths import is_dir, resolve
from lambdamuscle.modelfile.plausible import check_plausible
from lambdamuscle.modelfile.schema import ModelSpec
from lambdamuscle.modelfile.signals import (
    FibreSpec,
    is_rc,
    parse_components,
    parse_fibres,
    parse_rc,
    parse_signal,
)
from lambdamuscle.solvers.petsc_options import ALLOWED_KEYS, PetscOptionError, merge_petsc_options

__all__ = ["BoundaryItem", "MaterialItem", "Model", "MuscleItem", "load_model",
           "model_from_dict"]


#: analysis keys a resumed run may change
SOLVER_CONTROLS = ("t_end", "dt", "dt_min", "dt_max", "grow", "cut", "easy_iterations",
                   "newton")


@dataclass
class MaterialItem:
    index: int
    cell_set: str
    law: str
    material: UncoupledMaterial
    fibres: FibreSpec | None


@dataclass
class MuscleItem:
    index: int
    name: str
    cell_set: str
    law: str
    params: dict
    signal: Any
    command_is: str  # lambda_star, excitation or activation
    fibres: FibreSpec


@dataclass
class BoundaryItem:
    index: int
    type: str
    node_set: str
    components: list[int] = field(default_factory=list)
    value: Any = None   # signal of a prescribed displacement
    vector: tuple[float, float, float] | None = None
    pressure: float | None = None
    scale: Any = None   # signal scaling a load
    support: dict | None = None  # UnilateralSupport keyword arguments
    rigid: dict | None = None    # RigidMotion keyword arguments (angle in rad)
    moves_with: str | None = None  # a support: the rigid-motion node set carrying it


@dataclass
class Model:
    file: Path
    raw: dict
    spec: ModelSpec
    data_folder: Path
    materials: list[MaterialItem]
    muscles: list[MuscleItem]
    boundary: list[BoundaryItem]
    warnings: ModelWarnings
    notes: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.file.stem

    def identity(self) -> str:
        """Hash of what defines the model (not the outputs, the end time or the step and
        Newton controls): a checkpoint resumes only the model that wrote it."""
        raw = json.loads(json.dumps(self.raw, default=str))
        for key in ("output", "title", "data_folder"):
            raw.pop(key, None)
        analysis = raw.get("analysis", {})
        if isinstance(analysis, dict):
            for key in SOLVER_CONTROLS:
                analysis.pop(key, None)
        return hashlib.sha256(json.dumps(raw, sort_keys=True).encode()).hexdigest()[:16]

    def error(self, problem: str, path=(), value=ModelFileError._UNSET) -> ModelFileError:
        return ModelFileError(problem, file=self.file, path=path, value=value)


def load_model(path: str | Path, overrides: list[str] = ()) -> Model:
    """Read, override (``KEY=VALUE`` strings) and check a model file."""
    path = Path(path)
    raw = read_toml(path)
    for text in overrides:
        try:
            key, value = parse_override(text)
            apply_override(raw, key, value)
        except ModelFileError as exc:
            raise exc.with_context(path) from None
    return model_from_dict(raw, path)


def model_from_dict(raw: dict, file: str | Path = "model.toml") -> Model:
    file = Path(file)
    spec = validate_spec(raw, file)
    try:
        return _resolve(raw, spec, file)
    except ModelFileError as exc:
        raise exc.with_context(file) from None


def _resolve(raw: dict, spec: ModelSpec, file: Path) -> Model:
    warn = ModelWarnings(file)
    folder = resolve(file.parent, spec.data_folder, "data_folder", "a folder name")
    if not is_dir(folder):
        raise ModelFileError("no such folder (relative to the model file's folder)",
                             path="data_folder", value=spec.data_folder)
    materials = []
    seen: dict[str, int] = {}
    for i, m in enumerate(spec.materials):
        path = ("materials", i)
        if m.cell_set in seen:
            raise ModelFileError(f"materials[{seen[m.cell_set]}] is on the same cell set; each "
                                 "cell takes exactly one material", path=(*path, "cell_set"),
                                 value=m.cell_set)
        seen[m.cell_set] = i
        mat = check_material(m.law, m.parameters, path, warn)
        fib = parse_fibres(m.fibres, (*path, "fibres"), folder)
        materials.append(MaterialItem(i, m.cell_set, m.law, mat, fib))
    a = spec.analysis
    dynamic = a.type == "dynamic"
    muscles = []
    for i, mu in enumerate(spec.muscles):
        path = ("muscles", i)
        # any cell set or union "A+B" of the mesh (checked with the mesh, meshbuild)
        params = muscle_parameters(mu.law, mu.parameters, path)
        cpath = (*path, "command")
        if is_rc(mu.command):
            if mu.law != "dfm":
                raise ModelFileError("R/C commands set the thresholds lambda* of dfm muscles; "
                                     "a hill muscle takes an excitation or activation signal",
                                     path=cpath)
            signal, _ = parse_rc(mu.command, cpath, folder)
        else:
            signal = parse_signal(mu.command, cpath, folder, name=f"{mu.name} command")
        kind = "lambda_star" if mu.law == "dfm" else (mu.command_is or "excitation")
        fib = parse_fibres(mu.fibres, (*path, "fibres"), folder)
        if fib is None:
            raise ModelFileError("a muscle needs fibres", path=(*path, "fibres"))
        muscles.append(MuscleItem(i, mu.name, mu.cell_set, mu.law, params, signal, kind, fib))
        delay = params.get("delay", 0.0)
        if mu.law == "dfm" and dynamic and delay > 0 and a.dt > delay:
            warn.add(f"the time step dt = {a.dt:g} s is larger than the reflex delay "
                     f"{delay:g} s; the delayed stretch is then interpolated over less than "
                     "one step (use dt <= delay)", path=(*path, "parameters", "delay"),
                     value=mu.parameters["delay"])
        if mu.law == "dfm" and not dynamic and any(params.get(k, 0.0) > 0 for k in
                                                   ("delay", "reflex_damping", "tau")):
            warn.add("quasi-static runs use the current stretch: delay, mu and tau are "
                     "ignored", path=(*path, "parameters"))
    if isinstance(a.density, dict):
        unknown = [k for k in a.density if k not in seen]
        if unknown:
            raise ModelFileError(f"not a material cell set{suggest(unknown[0], seen)}; "
                                 f"material cell sets: {', '.join(seen)}",
                                 path=("analysis", "density", unknown[0]),
                                 value=a.density[unknown[0]])
        missing = [k for k in seen if k not in a.density]
        if missing:
            raise ModelFileError(f"no density for cell set {missing[0]!r}; give one for each "
                                 f"material cell set ({', '.join(seen)})",
                                 path=("analysis", "density"))
    if not dynamic:
        for key in ("scheme", "rho_inf", "density", "rayleigh_alpha", "rayleigh_beta",
                    "initial_acceleration", "predictor", "point_masses"):
            if key in a.model_fields_set:
                warn.add("applies to dynamic analyses only; ignored (analysis.type = "
                         "\"quasi-static\")", path=("analysis", key))
    boundary = [_boundary(i, b, folder) for i, b in enumerate(spec.boundary)]
    _check_moves_with(boundary)
    _petsc_options(spec)
    model = Model(file, raw, spec, folder, materials, muscles, boundary, warn)
    check_plausible(model)
    return model


def _petsc_options(spec: ModelSpec) -> None:
    """analysis.newton.petsc_options through the allow-list, added to the default direct
    solve (solvers/petsc_options.py: ``merge_petsc_options``; ``KEY = ""`` removes a key)."""
    opts = spec.analysis.newton.petsc_options
    try:
        spec.analysis.newton.petsc_options = merge_petsc_options(opts)
    except PetscOptionError as exc:
        hint = suggest(exc.key, ALLOWED_KEYS) if exc.key not in ALLOWED_KEYS else ""
        raise ModelFileError(f"not allowed{hint}: {exc.problem}",
                             path=("analysis", "newton", "petsc_options", exc.key),
                             value=exc.value) from None


def _check_moves_with(boundary: list[BoundaryItem]) -> None:
    """A support's ``moves_with`` names the node set of a rigid-motion entry (exactly one)."""
    motions = [b.node_set for b in boundary if b.type == "rigid-motion"]
    for b in boundary:
        if b.type != "support" or b.moves_with is None:
            continue
        n = motions.count(b.moves_with)
        if n != 1:
            what = (f"no rigid-motion boundary has node_set {b.moves_with!r}"
                    f"{suggest(b.moves_with, motions)}" if n == 0 else
                    f"{n} rigid-motion boundaries have node_set {b.moves_with!r}")
            allowed = ", ".join(repr(m) for m in motions) or "none in this file"
            raise ModelFileError(f"{what}; moves_with names the node set of one "
                                 f"[[boundary]] of type \"rigid-motion\" ({allowed})",
                                 path=("boundary", b.index, "moves_with"), value=b.moves_with)


def _boundary(i: int, b, folder: Path) -> BoundaryItem:
    path = ("boundary", i)
    if b.type == "fixed":
        return BoundaryItem(i, "fixed", b.node_set,
                            parse_components(b.components, (*path, "components")))
    if b.type == "displacement":
        comp = parse_components(b.component, (*path, "component"))
        if len(comp) != 1:
            raise ModelFileError("one component per prescribed displacement (x, y or z)",
                                 path=(*path, "component"), value=b.component)
        value = parse_signal(b.value, (*path, "value"), folder, "length",
                             name=f"boundary[{i}].value")
        return BoundaryItem(i, "displacement", b.node_set, comp, value=value)
    if b.type == "rigid-motion":
        return BoundaryItem(i, "rigid-motion", b.node_set, [0, 1, 2],
                            rigid=_rigid_motion(i, b, folder))
    if b.type == "support":
        kw = {"normal": b.normal if b.normal == "facet" else tuple(b.normal),
              "penalty": b.penalty, "modulus": b.modulus, "factor": b.factor,
              "origin": None if b.origin is None else tuple(b.origin),
              "facing": None if b.facing is None else (tuple(b.facing.direction),
                                                       b.facing.min_cos),
              "smoothing": float(b.smoothing), "name": f"boundary[{i}] support"}
        return BoundaryItem(i, "support", b.node_set, support=kw, moves_with=b.moves_with)
    scale = parse_signal(b.scale, (*path, "scale"), folder, name=f"boundary[{i}].scale")
    if b.type == "nodal-force":
        return BoundaryItem(i, b.type, b.node_set, vector=tuple(b.force), scale=scale)
    if b.type == "traction":
        return BoundaryItem(i, b.type, b.node_set, vector=tuple(b.traction), scale=scale)
    return BoundaryItem(i, b.type, b.node_set, pressure=b.pressure, scale=scale)


def _rigid_motion(i: int, b, folder: Path) -> dict:
    """RigidMotion keywords of a rigid-motion entry: the point (a named estimate resolved),
    the axis (nonzero), the angle signal in rad (the file gives degrees), the translation."""
    import math

    from lambdamuscle.fem.rigid_motion import NAMED_POINTS

    path = ("boundary", i)
    if isinstance(b.point, str):
        if b.point not in NAMED_POINTS:
            raise ModelFileError(f"unknown named point{suggest(b.point, NAMED_POINTS)}; "
                                 f"allowed: {', '.join(NAMED_POINTS)} or [x, y, z] in m",
                                 path=(*path, "point"), value=b.point)
        point = NAMED_POINTS[b.point]
    else:
        point = tuple(b.point)
    if not all(math.isfinite(c) for c in b.axis) or not any(c != 0.0 for c in b.axis):
        raise ModelFileError("the rotation axis must be a nonzero, finite 3-vector (zero "
                             "length given), e.g. [0, -1, 0]", path=(*path, "axis"),
                             value=b.axis)
    deg = parse_signal(b.angle, (*path, "angle"), folder, name=f"boundary[{i}].angle")

    def angle(t: float, deg=deg) -> float:
        return math.radians(deg(t))

    translation = None
    if b.translation is not None:
        rows = b.translation
        for k, r in enumerate(rows):
            if not all(math.isfinite(v) for v in r):
                raise ModelFileError("must be finite numbers [t, dx, dy, dz] (s, m)",
                                     path=(*path, "translation", k), value=r)
            if k and r[0] <= rows[k - 1][0]:
                raise ModelFileError(f"times must increase strictly (t = {r[0]:g} follows "
                                     f"t = {rows[k - 1][0]:g})",
                                     path=(*path, "translation", k), value=r)
        if not rows:
            raise ModelFileError("give at least one row [t, dx, dy, dz] (s, m)",
                                 path=(*path, "translation"), value=rows)
        translation = [list(r) for r in rows]
    return {"point": point, "axis": tuple(b.axis), "angle": angle,
            "translation": translation, "name": f"boundary[{i}] rigid-motion"}
