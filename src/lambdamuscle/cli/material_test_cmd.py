"""``lambdamuscle material-test``: homogeneous tests of a law on one cube, to CSV."""

from __future__ import annotations

import argparse
import math

import numpy as np

from lambdamuscle.cli.errors import UsageError
from lambdamuscle.experiments.material_test import MODES, run_material_test
from lambdamuscle.io.csv_table import CsvTable
from lambdamuscle.materials.registry import MATERIALS, make_material

ACTIVE_LAWS = ("dfm", "hill")


def parse_range(text: str) -> np.ndarray:
    """START:STOP:COUNT -> COUNT evenly spaced values (a single number is one level)."""
    parts = text.split(":")
    try:
        if len(parts) == 1:
            return np.array([float(parts[0])])
        if len(parts) != 3:
            raise ValueError
        start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise UsageError(f"--stretch {text!r}: expected START:STOP:COUNT, e.g. 0.8:1.5:15, "
                         "or one number") from None
    if count < 1:
        raise UsageError(f"--stretch {text!r}: COUNT = {count} must be >= 1")
    values = np.linspace(start, stop, count)
    if not np.all(np.isfinite(values)):
        raise UsageError(f"--stretch {text!r}: values must be finite")
    return values


def parse_sets(items: list[str]) -> dict[str, float | str]:
    out: dict[str, float | str] = {}
    for item in items:
        if "=" not in item:
            raise UsageError(f"--set {item!r}: expected PARAM=VALUE, e.g. --set mu=1000")
        key, _, raw = item.partition("=")
        key = key.strip()
        raw = raw.strip()
        if key == "volumetric":
            out[key] = raw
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
                    "along x, and writes stretch,P11,sigma11,J (Pa) one row a load level. For "
                    "simple shear the stretch argument is the shear amount gamma.",
    )
    p.add_argument("--passive", required=True, help=f"passive law: {', '.join(MATERIALS)}")
    p.add_argument("--active", default=None, help=f"active muscle law: {', '.join(ACTIVE_LAWS)}")
    p.add_argument("--set", action="append", default=[], metavar="PARAM=VALUE",
                   help="a law parameter (repeatable), e.g. --set mu=1000 --set kappa=1e6")
    p.add_argument("--mode", choices=MODES, default="uniaxial")
    p.add_argument("--stretch", required=True, help="START:STOP:COUNT")
    p.add_argument("--out", required=True, help="CSV file to write")
    p.add_argument("--formulation", choices=("mixed", "displacement"), default="mixed")
    p.add_argument("--cell-type", choices=("hexahedron", "tetra", "tetra10"), default="hexahedron")
    p.add_argument("--all-components", action="store_true",
                   help="also write the full P and sigma tensors (P12, sigma12, ...)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.active is not None:
        if args.active not in ACTIVE_LAWS:
            raise UsageError(f"--active {args.active!r}: allowed {', '.join(ACTIVE_LAWS)}")
        raise UsageError(
            f"--active {args.active}: the active muscle laws (DFM and Hill-type) are not "
            "available in this version yet; run the passive law alone"
        )
    params = parse_sets(args.set)
    material = make_material(args.passive, **params)
    levels = parse_range(args.stretch)
    rows = run_material_test(material, args.mode, levels, cell_type=args.cell_type,
                             cells_per_edge=1 if args.cell_type == "hexahedron" else 2,
                             formulation=args.formulation)
    columns = ["stretch", "P11", "sigma11", "J"]
    comps = [f"{i + 1}{j + 1}" for i in range(3) for j in range(3)]
    if args.all_components:
        columns += [f"P{c}" for c in comps] + [f"sigma{c}" for c in comps]
    table = CsvTable(args.out, columns)
    for r in rows:
        row = [r.load, float(r.P[0, 0]), float(r.sigma[0, 0]), r.J]
        if args.all_components:
            row += [float(v) for v in r.P.ravel()] + [float(v) for v in r.sigma.ravel()]
        table.append(row, flush=False)
    table.flush()
    print(f"material-test: {len(rows)} rows -> {args.out}")
    return 0
