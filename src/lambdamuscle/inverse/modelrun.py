"""The inverse of a model file: the model's quasi-static run gives the starting equilibrium
(at t_end, with the model's own commands), the inverse moves the chosen commands from there,
and a forward check runs the model afresh with the commands found (each controlled command
ramped over the model's pseudo-time from its value at t = 0 to the one found) and reads the
target values from that run."""

from __future__ import annotations

import time

from lambdamuscle._dolfinx import MPI
from lambdamuscle.fem.sensitivity import EquilibriumSensitivity
from lambdamuscle.inverse.controls import (
    ControlError,
    command_kind,
    feldman_controls,
    muscle_control,
)
from lambdamuscle.inverse.solve import InverseOptions, InverseProblem
from lambdamuscle.inverse.targets import Target, TargetError
from lambdamuscle.modelfile.build import step_control
from lambdamuscle.modelfile.errors import ModelFileError, suggest
from lambdamuscle.modelfile.inverse_spec import InverseSpec
from lambdamuscle.modelfile.model import Model
from lambdamuscle.modelfile.runner import prepare
from lambdamuscle.muscle.signals import PiecewiseLinear
from lambdamuscle.solvers.stepping import StepFailedError, run_steps

__all__ = ["forward_check", "prepare_inverse", "run_inverse"]


def _pair_roles(model: Model) -> dict[str, str]:
    """role -> muscle name for muscles with R/C commands."""
    out = {}
    for mu in model.spec.muscles:
        if isinstance(mu.command, dict) and "role" in mu.command:
            out[mu.command["role"]] = mu.name
    return out


def _controls(model: Model, spec: InverseSpec, fe: dict):
    roles = _pair_roles(model)
    out, pair = [], []
    for i, c in enumerate(spec.controls):
        path = ("inverse", "controls", i)
        if c.name in ("r", "c") and c.name not in fe:
            if not {"agonist", "antagonist"} <= set(roles):
                raise ModelFileError("r and c are the commands of an agonist-antagonist pair; "
                                     "the model needs two muscles with R/C commands (role = "
                                     "agonist and antagonist)", file=model.file, path=path,
                                     value=c.name)
            bounds = {c.name: (c.lower, c.upper)} if c.lower is not None else None
            pair += feldman_controls(roles["agonist"], roles["antagonist"], (c.name,), bounds)
            continue
        if c.name not in fe:
            raise ModelFileError(f"no muscle of that name{suggest(c.name, list(fe))}; muscles: "
                                 f"{', '.join(fe) or 'none'}" + (" (or r, c of the pair)" if
                                                                 roles else ""),
                             file=model.file, path=path, value=c.name)
        try:
            out.append(muscle_control(c.name, fe[c.name], c.lower, c.upper))
        except ControlError as exc:
            raise ModelFileError(str(exc), file=model.file, path=path) from None
    return out + pair


def _targets(model: Model, spec: InverseSpec, pr) -> list[Target]:
    probes = {p.name: p for p in model.spec.output.probes}
    sets = set(pr.fm.node_sets)
    out = []
    for t in spec.targets:
        path = ("inverse", "targets", t.name)

        def resolve(where, path=path):
            probe = probes.get(where)
            if probe is None and where not in sets:
                raise ModelFileError(f"no probe or node set of that name"
                                     f"{suggest(where, [*probes, *sets])}; probes: "
                                     f"{', '.join(probes) or 'none'}", file=model.file,
                                     path=path, value=where)
            return probe, probe.node_set if probe is not None else where

        probe, node_set = resolve(t.where)
        minus = None
        if t.minus is not None:
            other, minus = resolve(t.minus)
            if any(p is not None and p.type == "reaction" for p in (probe, other)):
                raise ModelFileError("a difference A-B is of displacements; a reaction probe "
                                     "is not one", file=model.file, path=path)
        comp = t.component
        if comp.startswith("k"):
            kind, i, factor = "stiffness", "xyz".index(comp[1]), 1.0
        elif comp == "protrusion":
            if probe is not None and probe.type == "reaction":
                raise ModelFileError("protrusion is a displacement; the probe is a reaction",
                                     file=model.file, path=path)
            kind, i, factor = "displacement", 0, -1.0
        else:
            kind = "reaction" if probe is not None and probe.type == "reaction" else \
                "displacement"
            i, factor = "xyz".index(comp), 1.0
        out.append(Target(t.name, kind, node_set, i, t.value, t.weight, t.scale, factor,
                          minus))
    return out


def _quasi_static(model: Model) -> None:
    if model.spec.analysis.type != "quasi-static":
        raise ModelFileError("the inverse finds commands of a quasi-static equilibrium; use a "
                             "quasi-static analysis (--set analysis.type=\"quasi-static\")",
                             file=model.file, path=("analysis", "type"),
                             value=model.spec.analysis.type)


def _initial_run(model: Model, comm):
    sim = prepare(model, comm)
    try:
        summary = run_steps(sim.problem, step_control(model))
    except StepFailedError as exc:
        raise ModelFileError(f"the model's own run (the inverse's start) fails: {exc}",
                             file=model.file) from None
    return sim, summary


def forward_check(model: Model, commands: dict[str, float], targets: list[Target],
                  comm=MPI.COMM_WORLD) -> dict:
    """A fresh run of the model with the controlled commands ramped from their values at
    t = 0 to ``commands`` at t_end; the targets' values at its end."""
    t0 = time.perf_counter()
    sim = prepare(model, comm)
    fe = {m.muscle.name: m for m in sim.muscles}
    t_end = model.spec.analysis.t_end
    for name, v in commands.items():
        law = fe[name].law
        if command_kind(fe[name]) == "lambda_star":
            v0 = law.lambda_star_at(0.0)
            law.signal = PiecewiseLinear((0.0, t_end), (v0, v), name=f"{name} lambda*")
        else:
            v0 = float(fe[name].command.value)
            law.activation_signal = PiecewiseLinear((0.0, t_end), (v0, v),
                                                    name=f"{name} activation")
    sim.problem.set_time(0.0)
    t_run = time.perf_counter()
    try:
        summary = run_steps(sim.problem, step_control(model))
    except StepFailedError as exc:
        return {"converged": False, "message": str(exc), "targets": {}}
    sens = EquilibriumSensitivity(sim.problem, [])
    out = {}
    for t in targets:
        tt = Target(t.name, t.kind, t.node_set, t.component, t.wanted, t.weight, t.scale,
                    t.factor, t.minus)
        tt.bind(sens)
        out[t.name] = {"wanted": t.wanted, "achieved": tt.value()}
    sens.destroy()
    return {"converged": True, "targets": out, "steps": len(summary.steps),
            "newton_iterations": summary.newton_iterations,
            "run_wall_s": time.perf_counter() - t_run, "wall_s": time.perf_counter() - t0}


def prepare_inverse(model: Model, spec: InverseSpec, comm=MPI.COMM_WORLD):
    """(inverse problem, targets, start info): the model's own run to t_end is the start."""
    _quasi_static(model)
    if not spec.targets:
        raise ModelFileError("give at least one target (--target NAME=VALUE or "
                             "[inverse].targets)", file=model.file, path=("inverse", "targets"))
    if not spec.controls:
        raise ModelFileError("give at least one control (--control MUSCLE[:lo:hi] or "
                             "[inverse].controls)", file=model.file,
                             path=("inverse", "controls"))
    wall0 = time.perf_counter()
    sim, summary = _initial_run(model, comm)
    start = {"steps": len(summary.steps), "newton_iterations": summary.newton_iterations,
             "wall_s": time.perf_counter() - wall0}
    fe = {m.muscle.name: m for m in sim.muscles}
    controls = _controls(model, spec, fe)
    targets = _targets(model, spec, sim.problem)
    opts = InverseOptions(regularisation=spec.regularisation,
                          regularisation_weight=spec.regularisation_weight,
                          preferred_coactivation=spec.preferred_coactivation,
                          tolerance=spec.tolerance, max_evaluations=spec.max_evaluations)
    try:
        inv = InverseProblem(sim.problem, fe, controls, targets, opts)
    except (ControlError, TargetError, ValueError) as exc:
        raise ModelFileError(str(exc), file=model.file, path=("inverse",)) from None
    return inv, targets, start


def run_inverse(model: Model, spec: InverseSpec, comm=MPI.COMM_WORLD, check: bool = True
                ) -> dict:
    """The inverse of ``model`` for ``spec``'s targets and controls, as the JSON of
    ``lambdamuscle inverse`` (commands, targets, iterations, converged, forward_check)."""
    inv, targets, start = prepare_inverse(model, spec, comm)
    res = inv.solve()
    out = res.as_dict()
    out["model"] = str(model.file)
    out["start"] = start
    if check:
        out["forward_check"] = forward_check(model, res.commands, targets, comm)
    return out
