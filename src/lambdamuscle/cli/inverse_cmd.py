"""``lambdamuscle inverse MODEL.toml``: the muscle commands that put the model's quasi-static
equilibrium at the wanted target values.

    lambdamuscle inverse MODEL.toml --target NAME=VALUE [--target ...] \\
        [--control MUSCLE[:lo:hi] ...] [--set KEY=VALUE ...] [--json OUT.json] [--no-check]

NAME is PROBE.x|y|z (a displacement probe's mean displacement in m, or a reaction probe's
force in N), PROBE.kx|ky|kz (stiffness, N/m) or PROBE.protrusion (-u_x); a node set's name
works in place of a probe. VALUE is a number in SI or a length such as "2 mm". A control is
a muscle's command (lambda* of a DFM muscle, the activation of a Hill muscle) or r / c of an
agonist-antagonist pair. Targets and controls given here replace those of the model's
[inverse] table. Exit codes: 0 all targets reached; 1 bad input; 4 not reached (closest
reachable values, active bounds named in the JSON and on stderr).
"""

from __future__ import annotations

import argparse
import json
import sys
import traceback

EXIT_INPUT = 1
EXIT_UNREACHED = 4


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", metavar="MODEL.toml", help="the model file")
    p.add_argument("--target", metavar="NAME=VALUE", action="append", default=[],
                   help="a target, e.g. junction.x=0.0012 or upper_lip.protrusion='2 mm' "
                        "(repeatable; default: the model file's [inverse] targets)")
    p.add_argument("--control", metavar="MUSCLE[:lo:hi]", action="append", default=[],
                   help="a free command with optional bounds, e.g. agonist:0.8:1.1, r, c "
                        "(repeatable; default: the model file's [inverse] controls)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                   help="override a model value (VALUE is TOML; repeatable, default none)")
    p.add_argument("--json", metavar="OUT.json", default=None,
                   help="write the result here (default: none, print it)")
    p.add_argument("--no-check", action="store_true",
                   help="skip the forward check (default: check)")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show tracebacks on errors")


def add_parser(sub) -> None:
    p = sub.add_parser("inverse", help="the commands that reach target positions/stiffness",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    configure(p)
    p.set_defaults(func=inverse_command)


def _print(text: str) -> None:
    from lambdamuscle._dolfinx import MPI
    if MPI.COMM_WORLD.rank == 0:
        print(text, file=sys.stderr, flush=True)


def _spec(model, args):
    from lambdamuscle.modelfile.errors import ModelFileError
    from lambdamuscle.modelfile.inverse_spec import parse_control, parse_inverse, parse_target

    try:
        spec = parse_inverse(model.raw.get("inverse"))
    except ModelFileError as exc:
        raise exc.with_context(model.file) from None
    if args.target:
        targets = []
        for text in args.target:
            if "=" not in text:
                raise ModelFileError("a target is NAME=VALUE, e.g. junction.x=0.0012",
                                     path="--target", value=text)
            name, value = text.split("=", 1)
            value = value.strip().strip("'\"")
            try:
                v = float(value)
            except ValueError:
                v = value
            targets.append(parse_target(name.strip(), v, ("--target",)))
        spec.targets = targets
    if args.control:
        spec.controls = [parse_control(c, ("--control",)) for c in args.control]
    return spec


def inverse_command(args: argparse.Namespace) -> int:
    from lambdamuscle.modelfile import ModelFileError, load_model

    debug = bool(getattr(args, "debug", False))
    try:
        model = load_model(args.model, args.overrides)
        spec = _spec(model, args)
        from lambdamuscle.inverse.modelrun import run_inverse
        out = run_inverse(model, spec, check=not args.no_check)
    except ModelFileError as exc:
        if debug:
            traceback.print_exc()
        _print(f"lambdamuscle inverse: error: {exc}")
        return EXIT_INPUT
    from lambdamuscle._dolfinx import MPI
    text = json.dumps(out, indent=2)
    if MPI.COMM_WORLD.rank == 0:
        if args.json:
            with open(args.json, "w") as f:
                f.write(text + "\n")
        else:
            print(text)
    cmds = ", ".join(f"{k} = {v:.6g}" for k, v in out["commands"].items())
    _print(f"lambdamuscle inverse: {out['message']}; commands {cmds}")
    for name, t in out["targets"].items():
        _print(f"  {name}: wanted {t['wanted']:.6g}, achieved {t['achieved']:.6g}")
    return 0 if out["reached"] else EXIT_UNREACHED


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="lambdamuscle inverse", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    configure(p)
    return inverse_command(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
