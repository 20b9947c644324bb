"""The ``gravsym`` command. It only wires library steps together.

Every error is one line on stderr, ``gravsym: error: <file>: <what and where>``, exit code 2,
and nothing is written partially. ``verify`` exits 0 only if every check passes (1 otherwise).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time

from . import __version__
from .errors import GravsymError

log = logging.getLogger("gravsym")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, like every other error
        self.exit(2, f"gravsym: error: {message} (see 'gravsym {self.prog.split()[-1]} --help')\n" if " " in self.prog else f"gravsym: error: {message}\n")


def _robot_args(p):
    p.add_argument("robot", help="a .urdf file, a .toml DH/MDH table, a bundled robot name (elbow3) or an example-robot-data name (panda, ur5)")
    p.add_argument("--fix-base", action="store_true", help="weld a floating root joint to the world (humanoids, legged robots)")
    p.add_argument("--allow-massless", action="store_true", help="take a moved leaf link without <inertial> as massless (URDF)")
    p.add_argument("--symbolic", action="store_true", help="replace every inertial parameter by a Khalil-style symbol (M3, MX3, ...)")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="gravsym", description="Exact symbolic gravity compensation: tau_g(q), regressor, base parameters, proof against Pinocchio.")
    p.add_argument("--version", action="version", version=f"gravsym {__version__}")
    p.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("info", help="joints, bodies, parameters and the base-parameter count")
    _robot_args(s)

    s = sub.add_parser("generate", help="write the model summary (JSON and Markdown with LaTeX)")
    _robot_args(s)
    s.add_argument("-o", "--output", help="output folder (default generated/<name>)")
    s.add_argument("--real", choices=["double", "float"], default="double", help="real type of the C header (default double)")
    s.add_argument("--prefix", help="C identifier prefixing the generated code (default: the robot's name)")

    s = sub.add_parser("export-c", help="write the embedded C header <prefix>_gravity.h")
    _robot_args(s)
    s.add_argument("-o", "--output", required=True, help="output folder")
    s.add_argument("--real", choices=["double", "float"], default="double", help="real type (default double)")
    s.add_argument("--prefix", help="C identifier prefixing functions and macros (default: the robot's name)")

    s = sub.add_parser("export-numpy", help="write the NumPy module <prefix>_gravity.py")
    _robot_args(s)
    s.add_argument("-o", "--output", required=True, help="output folder")
    s.add_argument("--prefix", help="module name prefix (default: the robot's name)")

    s = sub.add_parser("verify", help="prove the model against Pinocchio and exact identities")
    _robot_args(s)
    s.add_argument("--samples", type=_positive_int, default=1000, help="random configurations inside the joint limits (default 1000)")
    s.add_argument("--seed", type=int, default=0, help="seed of the configurations (default 0)")
    s.add_argument("--tol", type=_positive_float, default=1e-9, help="relative tolerance (default 1e-9)")
    s.add_argument("--identities", choices=["auto", "proof", "points", "none"], default="auto", help="how the exact identities are checked (default auto)")
    s.add_argument("--generated", metavar="DIR", help="also compile and run the generated code in DIR against Pinocchio")
    return p


def _positive_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {s!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {s!r}")
    return v


def _positive_float(s: str) -> float:
    import math

    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {s!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {s!r}")
    return v


def _load(args):
    from .io import load

    return load(args.robot, fix_base=args.fix_base, allow_massless=args.allow_massless, symbolic=args.symbolic)


def cmd_info(args) -> int:
    from .gravity import derive

    d = _load(args)
    m = derive(d)
    print(f"robot: {d.name}  ({d.source})")
    print(f"gravity: ({', '.join(str(g) for g in d.gravity)}) m/s^2 in the base frame")
    print(f"bodies: {len(d.bodies)} (root '{d.root}' + {len(d.moving_bodies)} moving, fixed links merged)")
    print(f"joints: {len(d.joints)} moving, {d.dof} independent coordinates")
    for q, j in zip(m.q, d.independent_joints):
        lim = "" if j.lower is None and j.upper is None else f"  [{_num(j.lower)}, {_num(j.upper)}]"
        print(f"  {str(q):>4}  {j.name:<28} {j.kind.value}{lim}")
    for j in d.joints:
        if j.mimic is not None:
            print(f"     -  {j.name:<28} mimic: {j.mimic.multiplier}*{j.mimic.joint} + {j.mimic.offset}")
    print(f"parameters: {len(m.pi)} ({len(d.moving_bodies)} bodies x 10){'  symbolic' if args.symbolic else ''}")
    print(f"base parameters: {m.base.count}{'' if m.base.exact else ' (grouping numeric, not exact)'}")
    return 0


EQUATIONS_MAX_DOF = 4
"""``generate`` prints the equations for models up to this size (papers' devices); all models
have them in ``<name>_model.md``."""


def cmd_generate(args) -> int:
    from .codegen import write
    from .gravity import derive
    from .report import equations_text, model_json, model_markdown

    from .codegen.c import c_header, check_prefix
    from .codegen.numpy import numpy_module

    if args.prefix is not None:
        check_prefix(args.prefix)  # before any derivation work
    d = _load(args)
    t = time.perf_counter()
    m = derive(d)
    log.info("derived %s in %.3f s", d.name, time.perf_counter() - t)
    prefix = args.prefix  # None: each builder takes the robot's name
    out = args.output or f"generated/{d.name}"
    files = {f"{d.name}_model.json": model_json(m), f"{d.name}_model.md": model_markdown(m)}
    files.update(c_header(m, real=args.real, prefix=prefix))
    files.update(numpy_module(m, prefix=prefix))
    for path in write(out, files):
        print(f"wrote {path}")
    eq = equations_text(m)
    if eq is not None and m.dof <= EQUATIONS_MAX_DOF:
        print(eq)
    return 0


def cmd_export_c(args) -> int:
    from .codegen import write
    from .codegen.c import c_header, check_prefix
    from .gravity import derive

    if args.prefix is not None:
        check_prefix(args.prefix)  # before any derivation work
    m = derive(_load(args))
    for path in write(args.output, c_header(m, real=args.real, prefix=args.prefix)):
        print(f"wrote {path}")
    return 0


def cmd_export_numpy(args) -> int:
    from .codegen import write
    from .codegen.c import check_prefix
    from .codegen.numpy import numpy_module
    from .gravity import derive

    if args.prefix is not None:
        check_prefix(args.prefix)
    m = derive(_load(args))
    for path in write(args.output, numpy_module(m, prefix=args.prefix)):
        print(f"wrote {path}")
    return 0


def cmd_verify(args) -> int:
    from .gravity import derive
    from .verify import verify

    d = _load(args)
    m = derive(d)
    report = verify(m, samples=args.samples, seed=args.seed, tol=args.tol, identities=args.identities)
    if args.generated:
        from dataclasses import replace

        from .codegen.check import check_generated

        report = replace(report, checks=report.checks + tuple(check_generated(m, args.generated, samples=args.samples, seed=args.seed)))
    print(report.table())
    return 0 if report.passed else 1


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="gravsym: %(message)s")
    try:
        commands = {"info": cmd_info, "generate": cmd_generate, "verify": cmd_verify, "export-c": cmd_export_c, "export-numpy": cmd_export_numpy}
        return commands[args.command](args)
    except GravsymError as exc:
        print(f"gravsym: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # pragma: no cover
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


def _num(v) -> str:
    if v is None:
        return "-"
    return f"{float(v):.6g}" if v.is_number else str(v)
