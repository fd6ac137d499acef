"""``lambdamuscle material-test``: homogeneous tests of a law on one cube, to CSV."""

from __future__ import annotations

import argparse
import math

import numpy as np

from lambdamuscle.cli.checks import out_file
from lambdamuscle.cli.errors import UsageError
from lambdamuscle.experiments.material_test import MODES, run_material_test
from lambdamuscle.io.csv_table import CsvTable
from lambdamuscle.materials.registry import MATERIALS, make_material

ACTIVE_LAWS = ("dfm", "hill")


#: the largest COUNT of --stretch, and the stretch (or shear) magnitudes allowed
MAX_LEVELS = 10_000
STRETCH_RANGE = (0.01, 100.0)
SHEAR_LIMIT = 100.0


def parse_range(text: str, mode: str = "uniaxial") -> np.ndarray:
    """START:STOP:COUNT -> COUNT evenly spaced values (a single number is one level);
    stretches in [0.01, 100], shear amounts in [-100, 100], COUNT from 1 to 10 000."""
    parts = text.split(":")
    try:
        if len(parts) == 1:
            start = stop = float(parts[0])
            count = 1
        elif len(parts) == 3:
            start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
        else:
            raise ValueError
    except ValueError:
        raise UsageError(f"--stretch {text!r}: expected START:STOP:COUNT, e.g. 0.8:1.5:15, "
                         "or one number") from None
    if not 1 <= count <= MAX_LEVELS:
        raise UsageError(f"--stretch {text!r}: COUNT = {count}; allowed: 1 to {MAX_LEVELS}")
    lo, hi = (-SHEAR_LIMIT, SHEAR_LIMIT) if mode == "simple-shear" else STRETCH_RANGE
    what = "shear amounts" if mode == "simple-shear" else "stretches"
    for v in (start, stop):
        if not (math.isfinite(v) and lo <= v <= hi):
            raise UsageError(f"--stretch {text!r}: {v:g} is outside the {what} allowed; "
                             f"allowed: finite values in [{lo:g}, {hi:g}]"
                             + ("" if mode == "simple-shear" else " (a stretch is > 0)"))
    return np.linspace(start, stop, count)


STRING_PARAMS = ("volumetric", "cap", "force_length")
BOOL_PARAMS = ("force_velocity",)


def parse_sets(items: list[str]) -> dict[str, float | str | bool]:
    out: dict[str, float | str | bool] = {}
    for item in items:
        if "=" not in item:
            raise UsageError(f"--set {item!r}: expected PARAM=VALUE, e.g. --set mu=1000")
        key, _, raw = item.partition("=")
        key = key.strip()
        raw = raw.strip()
        if key in STRING_PARAMS:
            out[key] = raw
            continue
        if key in BOOL_PARAMS:
            if raw.lower() not in ("true", "false", "1", "0", "on", "off"):
                raise UsageError(f"--set {item!r}: {key} must be true or false")
            out[key] = raw.lower() in ("true", "1", "on")
            continue
        try:
            value = float(raw)
        except ValueError:
            raise UsageError(f"--set {item!r}: {key} must be a number, got {raw!r}") from None
        if not math.isfinite(value):
            raise UsageError(f"--set {item!r}: {key} must be finite")
        out[key] = value
    return out


def add_parser(sub) -> None:
    p = sub.add_parser(
        "material-test",
        help="homogeneous uniaxial / equibiaxial / simple-shear test of a law on one cube",
        description="Runs a homogeneous test on a single cube (1 mm) with the FE solver, fibres "
                    "along x, and writes stretch,P11_Pa,sigma11_Pa,J one row a load level. For "
                    "simple shear the stretch argument is the shear amount gamma.",
    )
    p.add_argument("--passive", required=True, help=f"passive law: {', '.join(MATERIALS)}")
    p.add_argument("--active", default=None,
                   help=f"active muscle law: {', '.join(ACTIVE_LAWS)} (quasi-static: the "
                        "current stretch; delay, mu, tau and f_V do not act)")
    p.add_argument("--set", action="append", default=[], metavar="PARAM=VALUE",
                   help="a law parameter (repeatable), e.g. --set mu=1000 --set kappa=1e6")
    p.add_argument("--mode", choices=MODES, default="uniaxial",
                   help="homogeneous deformation of the cube")
    p.add_argument("--stretch", required=True,
                   help="START:STOP:COUNT or one number: stretches in [0.01, 100] (shear "
                        "amounts in [-100, 100]), COUNT from 1 to 10000")
    p.add_argument("--out", required=True, type=out_file, help="CSV file to write")
    p.add_argument("--formulation", choices=("mixed", "displacement"), default="mixed",
                   help="mixed u/p/J or displacement-only elements")
    p.add_argument("--cell-type", choices=("hexahedron", "tetra", "tetra10"), default="hexahedron",
                   help="element of the cube")
    p.add_argument("--all-components", action="store_true",
                   help="also write the full P and sigma tensors (P12, sigma12, ...)")
    p.set_defaults(func=run)


def split_parameters(passive: str, active: str | None, params: dict):
    """Route --set values: to the passive law, the active law, or both where both have the
    parameter with the same meaning (lofl, activation). No two laws use one name for two
    meanings (the DFM's reflex damping is ``reflex_damping``, both active laws' maximum
    stress ``sigma_max``); a prefix still picks one law: passive.lofl=..., active.lofl=...
    (or the law's name: dfm.lofl=...)."""
    from lambdamuscle.materials.registry import material_class
    from lambdamuscle.muscle.params import DFMParams, HillParams, parameter_names

    passive_names = set(material_class(passive).parameter_names())
    if active is None:
        return params, {}
    active_cls = DFMParams if active == "dfm" else HillParams
    active_names = set(parameter_names(active_cls)) - {"name"}
    p_out, a_out = {}, {}
    same_meaning = {"lofl", "activation"}
    for key, value in params.items():
        prefix, dot, bare = key.partition(".")
        if dot:
            if prefix in ("passive", passive):
                if bare not in passive_names:
                    raise UsageError(f"--set {key}: {passive} has no parameter {bare!r}; "
                                     f"allowed: {', '.join(sorted(passive_names))}")
                p_out[bare] = value
            elif prefix in ("active", active):
                if bare not in active_names:
                    raise UsageError(f"--set {key}: {active} has no parameter {bare!r}; "
                                     f"allowed: {', '.join(sorted(active_names))}")
                a_out[bare] = value
            else:
                raise UsageError(f"--set {key}: prefix {prefix!r} must be 'passive', 'active', "
                                 f"{passive!r} or {active!r}")
            continue
        in_p, in_a = key in passive_names, key in active_names
        if in_p and in_a and key not in same_meaning:
            raise UsageError(f"--set {key}: both {passive} and {active} have a parameter "
                             f"{key!r} with different meanings; write passive.{key}=... or "
                             f"active.{key}=...")
        if not (in_p or in_a):
            import difflib
            close = difflib.get_close_matches(key, sorted(passive_names | active_names), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise UsageError(f"--set {key}: not a parameter of {passive} or {active}{hint}; "
                             f"{passive}: {', '.join(sorted(passive_names))}; {active}: "
                             f"{', '.join(sorted(active_names))}")
        if in_a:
            a_out[key] = value
        if in_p and not (in_a and key == "activation"):
            p_out[key] = value
    return p_out, a_out


def _law(flag: str, make):
    """Build a law; a missing or bad parameter is a UsageError naming the flag and --set."""
    try:
        return make()
    except TypeError as exc:
        text = str(exc)
        if "missing" in text and "argument" in text:
            names = text.split("argument", 1)[1].strip(": s")
            raise UsageError(f"{flag}: give --set for the required parameter(s) {names}") \
                from None
        raise UsageError(f"{flag}: {text}") from None
    except ValueError as exc:
        raise UsageError(f"{flag} (--set): {exc}") from None


def make_active_law(active: str, params: dict):
    from lambdamuscle.muscle.params import DFMParams, HillParams

    if active == "dfm":
        if "sigma_max" not in params:
            raise UsageError("--active dfm: give --set sigma_max=... (Pa) and k=... (or c and "
                             "l0), and lambda_star=...")
        return DFMParams(**params)
    if "sigma_max" not in params:
        raise UsageError("--active hill: give --set sigma_max=... (Pa) and activation=...")
    params = dict(params)
    params.setdefault("activation", 1.0)
    return HillParams(**params)


def run(args: argparse.Namespace) -> int:
    if args.active is not None and args.active not in ACTIVE_LAWS:
        raise UsageError(f"--active {args.active!r}: allowed {', '.join(ACTIVE_LAWS)}")
    levels = parse_range(args.stretch, args.mode)  # checked before any work
    params = parse_sets(args.set)
    p_params, a_params = split_parameters(args.passive, args.active, params)
    material = _law("--passive", lambda: make_material(args.passive, **p_params))
    active = _law("--active", lambda: make_active_law(args.active, a_params)) \
        if args.active else None
    columns = ["stretch", "P11_Pa", "sigma11_Pa", "J"]
    comps = [f"{i + 1}{j + 1}" for i in range(3) for j in range(3)]
    if args.all_components:
        columns += [f"P{c}_Pa" for c in comps] + [f"sigma{c}_Pa" for c in comps]
    table = CsvTable(args.out, columns)

    def write(r) -> None:  # each level as it is reached: a long test keeps what it computed
        row = [r.load, float(r.P[0, 0]), float(r.sigma[0, 0]), r.J]
        if args.all_components:
            row += [float(v) for v in r.P.ravel()] + [float(v) for v in r.sigma.ravel()]
        table.append(row)

    rows = run_material_test(material, args.mode, levels, cell_type=args.cell_type,
                             cells_per_edge=1 if args.cell_type == "hexahedron" else 2,
                             formulation=args.formulation, active=active, on_row=write)
    print(f"material-test: {len(rows)} rows -> {args.out}")
    return 0
