"""The ``gravsym`` command. It only wires library steps together.

Every error is one line on stderr, ``gravsym: error: <file>: <what and where>``, exit code 2,
and nothing is written partially. ``verify`` exits 0 only if every check passes (1 otherwise).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time

from .version import __version__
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
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors (the exit code still tells)")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    common = argparse.ArgumentParser(add_help=False)  # -q after the subcommand too
    common.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS, help="print nothing but errors")

    def add(name, **kw):
        return sub.add_parser(name, parents=[common], **kw)

    s = add("info", help="joints, bodies, parameters and the base-parameter count")
    _robot_args(s)
    s.add_argument("--json", action="store_true", help="print one JSON document instead of the table")

    s = add("generate", help="write the model summary (JSON and Markdown with LaTeX)")
    _robot_args(s)
    s.add_argument("-o", "--output", help="output folder (default generated/<name>)")
    s.add_argument("--real", choices=["double", "float"], default="double", help="real type of the C header (default double)")
    s.add_argument("--prefix", help="C identifier prefixing the generated code (default: the robot's name)")
    s.add_argument("--data", help="measured static torques (CSV): if the description cannot be derived, learn the model from them")

    s = add("export-c", help="write the embedded C header <prefix>_gravity.h")
    _robot_args(s)
    s.add_argument("-o", "--output", required=True, help="output folder")
    s.add_argument("--real", choices=["double", "float"], default="double", help="real type (default double)")
    s.add_argument("--prefix", help="C identifier prefixing functions and macros (default: the robot's name)")
    s.add_argument("--beta", metavar="ESTIMATES", help="build in identified base parameters (the JSON of 'gravsym identify -o')")
    s.add_argument("--plan", metavar="PLAN", help="also write <prefix>_gravity_measured(q, c, tau): the model in measurement form, "
                                                   "the plan's measured torques c given at run time")

    s = add("plan", help="choose the static torque measurements (posture, joint) that fix the gravity model")
    _robot_args(s)
    s.add_argument("--extra", type=_nonnegative_int, default=0, help="measurements beyond the minimum (least squares; default 0)")
    s.add_argument("--limits", action="store_true", help="keep the postures inside the joint limits")
    s.add_argument("--seed", type=int, default=0, help="random seed of the search (default 0)")
    s.add_argument("--check", metavar="PLAN", help="check a given plan (CSV: q1..qN, joint) instead of proposing one")
    s.add_argument("-o", "--output", metavar="PLAN", help="write the plan as CSV (fill in a 'tau' column to calibrate)")

    s = add("calibrate", help="the gravity model from measured static torques of a plan (no mass identified)")
    _robot_args(s)
    s.add_argument("--json", action="store_true", help="print one JSON document instead of the table")
    s.add_argument("measurements", help="CSV: q1..qN, joint, tau (a plan with its measured torques)")
    s.add_argument("--plan", metavar="PLAN", help="the plan the measurements must follow (postures and joints)")
    s.add_argument("-o", "--output", metavar="ESTIMATES", help="write the base parameters (JSON) for 'gravsym export-c --beta'")

    s = add("simulate", help="write simulated static torque measurements (CSV) of a robot with known parameters")
    _robot_args(s)
    s.add_argument("-o", "--output", help="CSV file (default <name>_measurements.csv)")
    s.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    s.add_argument("--friction", type=_nonnegative_float, default=0.05, help="static (Coulomb) friction level per joint, N m (default 0.05)")
    s.add_argument("--noise", type=_nonnegative_float, default=0.02, help="torque sensor noise, standard deviation, N m (default 0.02)")
    s.add_argument("--outliers", type=_fraction, default=0.0, help="fraction of points with a gross error (default 0)")
    s.add_argument("--count", type=_positive_int, default=2000, help="random configurations for a robot without a workspace grid (default 2000)")
    s.add_argument("--spring", action="append", default=[], metavar="J:K:Q0", help="unmodelled torsion spring on joint J (from 1): k (q - q0), N m/rad, rad (repeatable)")
    s.add_argument("--cable", action="append", default=[], metavar="J:TR:QC:W", help="unmodelled cable on joint J: TR tanh((q - QC)/W), N m, rad (repeatable)")

    s = add("identify", help="fit the base parameters to measured static torques (CSV or Parquet, streamed)")
    _robot_args(s)
    s.add_argument("--json", action="store_true", help="print one JSON document instead of the table")
    s.add_argument("data", help="CSV or Parquet (.parquet): q1..qN (or joint names, or x,y,z for a robot with a tool frame) and tau1..tauN")
    s.add_argument("-o", "--output", metavar="ESTIMATES", help="write the estimates (JSON) for 'gravsym export-c --beta'")
    s.add_argument("--loss", choices=["linear", "huber", "soft_l1", "cauchy"], default="linear", help="least-squares loss (default linear; the others are robust to outliers)")
    s.add_argument("--f-scale", type=_positive_float, help="residual scale of a robust loss, N m (default 1.4826 MAD of the linear fit)")
    s.add_argument("--plot", metavar="PNG", help="plot measured against model torques (needs matplotlib)")
    s.add_argument("--plot-start", type=_nonnegative_int, default=0, help="first plotted point (default 0)")
    s.add_argument("--plot-count", type=_positive_int, default=2000, help="plotted consecutive points (default 2000)")

    s = add("export-numpy", help="write the NumPy module <prefix>_gravity.py")
    _robot_args(s)
    s.add_argument("-o", "--output", required=True, help="output folder")
    s.add_argument("--prefix", help="module name prefix (default: the robot's name)")
    s.add_argument("--plan", metavar="PLAN", help="also write gravity_measured(q, c): the model in measurement form")

    s = add("verify", help="prove the model against Pinocchio and exact identities")
    _robot_args(s)
    s.add_argument("--json", action="store_true", help="print one JSON document instead of the table")
    s.add_argument("--samples", type=_positive_int, default=1000, help="random configurations inside the joint limits (default 1000)")
    s.add_argument("--seed", type=int, default=0, help="seed of the configurations (default 0)")
    s.add_argument("--tol", type=_positive_float, default=1e-9, help="relative tolerance (default 1e-9)")
    s.add_argument("--identities", choices=["auto", "proof", "points", "none"], default="auto", help="how the exact identities are checked (default auto)")
    s.add_argument("--generated", metavar="DIR", help="also compile and run the generated code in DIR against Pinocchio")
    _learn_parsers(add)
    return p


def _positive_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {s!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {s!r}")
    return v


def _nonnegative_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {s!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {s!r}")
    return v


def _nonnegative_float(s: str) -> float:
    import math

    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {s!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {s!r}")
    return v


def _fraction(s: str) -> float:
    v = _nonnegative_float(s)
    if v >= 1:
        raise argparse.ArgumentTypeError(f"expected a fraction in [0, 1), got {s!r}")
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
    from .derivation import derive
    from .model import is_closed_form

    d = _load(args)
    m = derive(d)
    joints = [{"coordinate": str(q), "name": j.name, "kind": j.kind.value, "lower": _value(j.lower), "upper": _value(j.upper)}
              for q, j in zip(m.q, d.independent_joints)]
    dependent = []
    for j in m.description.joints:
        if j.mimic is not None:
            dependent.append({"name": j.name, "mimic": {"joint": j.mimic.joint, "multiplier": str(j.mimic.multiplier), "offset": str(j.mimic.offset)}})
        elif j.passive:
            c = j.coordinate
            dependent.append({"name": j.name, "passive": "closed form (atan2, sqrt)" if is_closed_form(c) else str(c)})
    if args.json:
        _print_json({"robot": d.name, "source": str(d.source), "gravity": [_value(g) for g in d.gravity], "bodies": len(d.bodies),
                     "root": d.root, "moving_bodies": len(d.moving_bodies), "joints": len(d.joints), "coordinates": d.dof,
                     "independent_joints": joints, "dependent_joints": dependent,
                     "loops": [{"name": c.name, "body_a": c.body_a, "body_b": c.body_b} for c in m.description.closures],
                     "parameters": len(m.pi), "symbolic": bool(args.symbolic), "base_parameters": m.base.count,
                     "base_grouping_exact": bool(m.base.exact)})
        return 0
    print(f"robot: {d.name}  ({d.source})")
    print(f"gravity: ({', '.join(str(g) for g in d.gravity)}) m/s^2 in the base frame")
    print(f"bodies: {len(d.bodies)} (root '{d.root}' + {len(d.moving_bodies)} moving, fixed links merged)")
    print(f"joints: {len(d.joints)} moving, {d.dof} independent coordinates")
    for q, j in zip(m.q, d.independent_joints):
        lim = "" if j.lower is None and j.upper is None else f"  [{_num(j.lower)}, {_num(j.upper)}]"
        print(f"  {str(q):>4}  {j.name:<28} {j.kind.value}{lim}")
    for e in dependent:
        if "mimic" in e:
            mi = e["mimic"]
            print(f"     -  {e['name']:<28} mimic: {mi['multiplier']}*{mi['joint']} + {mi['offset']}")
        else:
            print(f"     -  {e['name']:<28} passive: {e['passive']}")
    for c in m.description.closures:
        print(f"loop '{c.name}': cut between {c.body_a} and {c.body_b}")
    geo = sorted(s.name for s in d.geometry_symbols())
    other = sorted(s.name for s in d.symbols() - d.geometry_symbols())
    print("free symbols: " + ("none" if not geo + other else "; ".join(
        f"{', '.join(names)} ({kind})" for names, kind in ((geo, "geometry"), (other, "inertial")) if names)))
    print(f"parameters: {len(m.pi)} ({len(d.moving_bodies)} bodies x 10){'  symbolic' if args.symbolic else ''}")
    print(f"base parameters: {m.base.count}{'' if m.base.exact else ' (grouping numeric, not exact)'}")
    return 0


def _value(v):
    """A number of a description for JSON: a float when numeric, its text when symbolic, ``None`` if absent."""
    if v is None:
        return None
    if isinstance(v, (int, float)):
        return float(v)
    return float(v) if v.is_number else str(v)


def _print_json(doc) -> None:
    """One strict JSON document on stdout (non-finite numbers as ``null``)."""
    import json

    from .measure.identify import finite_json

    print(json.dumps(finite_json(doc), indent=1, allow_nan=False))


EQUATIONS_MAX_DOF = 4
"""``generate`` prints the equations for models up to this size (papers' devices); all models
have them in ``<name>_model.md``."""


def cmd_generate(args) -> int:
    from .codegen import write
    from .derivation import derive
    from .report import equations_text, model_json, model_markdown

    from .codegen.c import c_header, check_prefix, default_prefix
    from .codegen.numpy import numpy_module

    if args.prefix is not None:
        check_prefix(args.prefix)  # before any derivation work
    d = _load(args)
    t = time.perf_counter()
    from .errors import UnsupportedError

    try:
        m = derive(d)
    except UnsupportedError as exc:
        if not args.data:
            raise
        return _generate_learned(args, d, exc)
    if args.data:
        print(f"derived {d.name}: --data {args.data} not used (the fallback learns only when derivation is infeasible)")
    log.info("derived %s in %.3f s", d.name, time.perf_counter() - t)
    prefix = args.prefix  # None: each builder takes the robot's name
    stem = default_prefix(m)  # the robot's name as an identifier: a name may hold '/', newlines, ...
    out = args.output or f"generated/{stem}"
    files = {f"{stem}_model.json": model_json(m), f"{stem}_model.md": model_markdown(m)}
    from .codegen.routine import check_numeric_geometry

    try:
        check_numeric_geometry(m)
        skipped = None
    except UnsupportedError as exc:
        skipped = str(exc)
    if skipped is None:
        files.update(c_header(m, real=args.real, prefix=prefix))
        files.update(numpy_module(m, prefix=prefix))
    for path in write(out, files):
        print(f"wrote {path}")
    if skipped is not None:
        print(f"no C or NumPy code: {skipped}")
    eq = equations_text(m) if m.dof <= EQUATIONS_MAX_DOF else None
    if eq is not None:
        print(eq)
    return 0


def cmd_export_c(args) -> int:
    from .codegen import write
    from .codegen.c import c_header, check_prefix
    from .derivation import derive

    if args.prefix is not None:
        check_prefix(args.prefix)  # before any derivation work
    m = derive(_load(args))
    note = None
    if args.beta:
        from .measure.identify import read_estimates, with_base_values

        m = with_base_values(m, read_estimates(args.beta, m))
        note = f"base parameters identified ({args.beta.replace(chr(92), '/').split('/')[-1]})"
    plan = None
    if args.plan:
        from .measure.plan import read_plan

        plan, _ = read_plan(args.plan, m)
    for path in write(args.output, c_header(m, real=args.real, prefix=args.prefix, parameters_note=note, plan=plan)):
        print(f"wrote {path}")
    return 0


def cmd_plan(args) -> int:
    from .io.files import write_file
    from .derivation import derive
    from .measure.plan import check_plan, optimise_plan, plan_csv, plan_table, read_plan

    m = derive(_load(args))
    if args.check:
        plan, _ = read_plan(args.check, m)
        rank, cond = check_plan(m, plan)
        print(f"the plan fixes all {rank} base parameters")
    else:
        plan = optimise_plan(m, extra=args.extra, limits=args.limits, seed=args.seed)
    print(plan_table(m, plan))
    if args.output:
        print(f"wrote {write_file(args.output, plan_csv(m, plan))}")
    return 0


def cmd_calibrate(args) -> int:
    import numpy as np

    from .derivation import derive
    from .measure.identify import DataError, Identification, numeric_variant, write_estimates
    from .measure.plan import calibrate, condition, read_plan

    d = numeric_variant(_load(args))
    m = derive(d)
    plan, taus = read_plan(args.measurements, m)
    if taus is None:
        raise DataError(args.measurements, "header: no 'tau' column (the measured torques)")
    if args.plan:
        want, _ = read_plan(args.plan, m)
        if len(want) != len(plan):
            raise DataError(args.measurements, f"{len(plan)} measurements, the plan {args.plan} has {len(want)}")
        for k, (a, b) in enumerate(zip(plan, want), start=1):
            if a.joint != b.joint or any(abs(float(x) - float(y)) > 1e-6 for x, y in zip(a.posture, b.posture)):
                raise DataError(args.measurements, f"measurement {k} (joint {m.joint_names[a.joint]} at {[round(float(x), 6) for x in a.posture]}) "
                                                   f"is not the plan's (joint {m.joint_names[b.joint]} at {[round(float(x), 6) for x in b.posture]})")
    beta, Ap, res = calibrate(m, plan, taus)
    over = len(plan) > m.base.count
    rms = float(np.sqrt(np.mean(res ** 2))) if over else None
    wrote = []
    if args.output:
        ident = Identification(tuple(m.base.names), beta, np.full(len(beta), np.nan), np.zeros(m.dof), np.full(m.dof, np.nan),
                               condition(Ap), len(plan), "plan (measurement form)", np.zeros((0, m.dof)), None)  # cond(A^+) = cond(A)
        wrote.append(str(write_estimates(ident, m, args.output, data=args.measurements)))
    if args.json:
        _print_json({"robot": d.name, "measurements": len(plan), "base_parameters": [{"name": n, "value": float(b)} for n, b in zip(m.base.names, beta)],
                     "condition_number": condition(Ap), "residual_rms": rms, "wrote": wrote})
        return 0
    print(f"calibrated from {len(plan)} measurements; base parameters (beta = A^+ c):")
    for n, b in zip(m.base.names, beta):
        print(f"  {n:<20} {b: .8g}")
    if over:
        print(f"least squares: residual rms {rms:.4g} N m over {len(plan)} measurements")
    for w in wrote:
        print(f"wrote {w}")
    return 0


def cmd_simulate(args) -> int:
    import numpy as np

    from .io.files import write_file
    from .derivation import derive
    from .measure.identify import numeric_variant
    from .measure.simulate import simulate, to_csv

    d0 = _load(args)
    d = numeric_variant(d0)
    if d is not d0:
        print(f"using the numeric variant {d.source}")
    m = derive(d)
    unmodelled = None
    if args.spring or args.cable:
        from .learn.virtual import Unmodelled, parse_cable, parse_spring

        unmodelled = Unmodelled(tuple(parse_spring(t, m.dof) for t in args.spring), tuple(parse_cable(t, m.dof) for t in args.cable))
    sim = simulate(m, np.random.default_rng(args.seed), friction=args.friction, noise=args.noise, outlier_fraction=args.outliers, count=args.count,
                   unmodelled=unmodelled)
    note = (f"gravsym {__version__} simulate {d.name} (source sha256 {d.source_hash[:16]}...): tau = tau_g(q) + f + n, "
            f"f ~ U(-{args.friction}, {args.friction}) N m (static friction), n ~ N(0, {args.noise}^2) N m (noise), "
            f"{sim.outliers} outliers, seed {args.seed}")
    if unmodelled is not None:
        note += f"; unmodelled (gravsym.learn.virtual.Unmodelled): --spring {' '.join(args.spring) or '-'} --cable {' '.join(args.cable) or '-'}"
    p = write_file(args.output or f"{d0.name}_measurements.csv", to_csv(sim, m, header_note=note))
    t1 = sim.tau_true[:, 0]
    print(f"wrote {p}: {len(sim.Q)} points, {'x, y, z' if sim.points is not None else 'q1..qN'} and tau1..tau{m.dof}")
    print(f"tau1 over the points (model, without friction and noise): mean {t1.mean():.3f} N m, max |tau1| {np.abs(t1).max():.3f} N m")
    return 0


def cmd_identify(args) -> int:
    from .derivation import derive
    from .measure.identify import estimates_document, identify_file, numeric_variant, plot_fit, predicted_window, write_estimates

    d0 = _load(args)
    d = numeric_variant(d0)
    m = derive(d)
    res = identify_file(m, args.data, loss=args.loss, f_scale=args.f_scale)
    known = all(sp_is_number(b) for b in m.base.beta) and not d0.is_symbolic
    model_beta = m.base.beta if known else None
    wrote = []
    if args.output:
        wrote.append(str(write_estimates(res, m, args.output, data=args.data)))
    if args.plot:
        tau, pred = predicted_window(m, args.data, res.beta, start=args.plot_start, count=args.plot_count)
        wrote.append(str(plot_fit(tau, pred, args.plot, start=args.plot_start, count=args.plot_count, first=args.plot_start,
                                  title=f"{d.name}: measured and model torques, points {args.plot_start}..{args.plot_start + args.plot_count - 1}")))
    if args.json:
        doc = estimates_document(res, m, data=args.data, model_beta=model_beta)
        doc["wrote"] = wrote
        _print_json(doc)
        return 0
    print(res.table(model_beta))
    for w in wrote:
        print(f"wrote {w}")
    return 0


def sp_is_number(v) -> bool:
    import sympy as sp

    return sp.sympify(v).is_number


def cmd_export_numpy(args) -> int:
    from .codegen import write
    from .codegen.c import check_prefix
    from .codegen.numpy import numpy_module
    from .derivation import derive

    if args.prefix is not None:
        check_prefix(args.prefix)
    m = derive(_load(args))
    plan = None
    if args.plan:
        from .measure.plan import read_plan

        plan, _ = read_plan(args.plan, m)
    for path in write(args.output, numpy_module(m, prefix=args.prefix, plan=plan)):
        print(f"wrote {path}")
    return 0


def cmd_verify(args) -> int:
    from .derivation import derive
    from .prove import verify

    d = _load(args)
    m = derive(d)
    import numpy as np

    # Values near the double range (a length of 1e308) overflow in both implementations: the
    # checks then FAIL on their non-finite errors, which the table says; no RuntimeWarnings.
    with np.errstate(over="ignore", invalid="ignore"):
        report = verify(m, samples=args.samples, seed=args.seed, tol=args.tol, identities=args.identities)
    if args.generated:
        from dataclasses import replace

        from .prove.generated import check_generated

        report = replace(report, checks=report.checks + tuple(check_generated(m, args.generated, samples=args.samples, seed=args.seed)))
    if args.json:
        _print_json({"robot": report.robot, "checks": [{"name": c.name, "passed": bool(c.passed), "max_abs_err": c.max_abs, "max_rel_err": c.max_rel,
                                                        "tolerance": c.tol, "detail": c.detail} for c in report.checks],
                     "passed": report.passed, "passed_checks": sum(c.passed for c in report.checks), "total_checks": len(report.checks)})
    else:
        print(report.table())
    return 0 if report.passed else 1


class _LevelFormatter(logging.Formatter):
    """``gravsym: warning: <message>`` for warnings, ``gravsym: <message>`` for information."""

    def format(self, record):
        tag = "" if record.levelno < logging.WARNING else f"{record.levelname.lower()}: "
        return f"gravsym: {tag}{record.getMessage()}"


def main(argv=None) -> int:
    import contextlib
    import os

    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.ERROR if args.quiet else logging.INFO if args.verbose else logging.WARNING
    handler = logging.StreamHandler()
    handler.setFormatter(_LevelFormatter())
    logging.basicConfig(level=level, handlers=[handler])
    from .progress import set_enabled

    set_enabled(not args.quiet)
    commands = {"info": cmd_info, "generate": cmd_generate, "verify": cmd_verify, "export-c": cmd_export_c,
                "export-numpy": cmd_export_numpy, "simulate": cmd_simulate, "identify": cmd_identify,
                "plan": cmd_plan, "calibrate": cmd_calibrate, **LEARN_COMMANDS}
    try:
        with open(os.devnull, "w") if args.quiet else contextlib.nullcontext() as null, \
                contextlib.redirect_stdout(null) if args.quiet else contextlib.nullcontext():
            code = commands[args.command](args)
        sys.stdout.flush()
        return code
    except GravsymError as exc:
        print(f"gravsym: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader closed the pipe (gravsym info ur5 | head -3): its choice, not an error.
        # Python would flush stdout again at exit and fail; point it at /dev/null instead.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        return 0
    except KeyboardInterrupt:  # pragma: no cover
        return 130
    finally:
        set_enabled(True)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


def _num(v) -> str:
    if v is None:
        return "-"
    return f"{float(v):.6g}" if v.is_number else str(v)


# -- learned models (gravsym.learn) --------------------------------------------------------

def _learn_parsers(add) -> None:
    from .learn.compare import MODEL_NAMES

    robot_help = "the robot (description): x, y, z columns through its inverse kinematics; the structured learner on its base regressor"
    s = add("learn", help="learn a gravity model from measured static torques (CSV) and save it (JSON, safe to load)")
    s.add_argument("data", help="CSV: q1..qN (or joint names, or x,y,z with --robot) and tau1..tauN")
    s.add_argument("--robot", help=robot_help)
    s.add_argument("--model", choices=MODEL_NAMES, default="structured", help="the learner (default structured: gravsym's)")
    s.add_argument("--inputs", choices=["xyz", "joints"], help="features of a scikit-learn model (default xyz when the data has them)")
    s.add_argument("--energy", action="store_true", help="structured learner: the energy model even with a robot (no base regressor)")
    s.add_argument("--residual", action="store_true", help="structured learner: add the bounded residual (Extra Trees)")
    s.add_argument("--n-estimators", type=_positive_int, help="size of the ensembles (default: the paper's / scikit-learn's)")
    s.add_argument("-o", "--output", required=True, metavar="MODEL", help="model file to write (JSON)")

    for name, what in (("predict", "write tau1..tauN predicted by a learned model for the rows of a CSV"),
                       ("evaluate", "RMSE and R2 of a learned model per joint and overall against a CSV's torques")):
        s = add(name, help=what)
        s.add_argument("model", help="model file written by 'gravsym learn'")
        s.add_argument("data", help="CSV with the model's configuration columns" + (" and tau1..tauN" if name == "evaluate" else ""))
        s.add_argument("--robot", help="the robot (default: the one recorded in the model file)")
        if name == "predict":
            s.add_argument("-o", "--output", metavar="OUT", help="CSV to write (default: standard output)")
        else:
            s.add_argument("--json", action="store_true", help="print one JSON document instead of the table")

    s = add("compare", help="the HomeRehab paper's Tables II and III (and region hold-outs) on a measurement CSV")
    s.add_argument("data", help="CSV: x, y, z (or joints) and tau1..tauN")
    s.add_argument("--robot", help="adds gravsym's structured learner (on q) and the region hold-out table")
    s.add_argument("-o", "--output", help="CSV of the tables (default <data>_compare.csv)")
    s.add_argument("--n-estimators", type=_positive_int, help="size of the ensembles (default: the paper's)")
    s.add_argument("--no-memory", action="store_true", help="skip the peak-memory runs (a second fit per model)")

    s = add("validate", help="the HomeRehab hold-still experiment (120 points, Figs. 6-7) on the virtual device")
    s.add_argument("robot", help="homerehab (its numeric variant robots/homerehab_numeric.toml) or a path to it")
    s.add_argument("--unmodelled", action="store_true", help="switch on the spring and cable (gravsym.learn.virtual)")
    s.add_argument("-o", "--output", help="folder for the figures and the counts CSV (default: none written)")
    s.add_argument("--n-estimators", type=_positive_int, help="size of the ensembles (default: the paper's)")


def _learn_robot(path):
    """``(GravityModel, description)`` of a robot for learning, its numeric variant if symbolic."""
    from .derivation import derive
    from .io import load
    from .measure.identify import numeric_variant

    d = numeric_variant(load(path))
    return derive(d), d


def _robot_record(d) -> dict:
    return {"name": d.name, "source": d.source.replace("\\", "/"), "sha256": d.source_hash}


def cmd_learn(args) -> int:
    from pathlib import Path

    from .learn.data import fit_learner, read_data
    from .learn.persist import LearnedModel, metrics, save_model
    from .learn.structured import joint_kinds

    model = d = None
    if args.robot:
        model, d = _learn_robot(args.robot)
    meas = read_data(args.data, model=model)
    inputs = args.inputs or ("xyz" if meas.points is not None else "joints")
    base = model if (args.model == "structured" and not args.energy) else None
    kinds = None if d is None else joint_kinds(d)
    est = fit_learner(args.model, meas, inputs=inputs, model=base, kinds=None if base is not None else kinds,
                      residual=args.residual, n_estimators=args.n_estimators)
    joints = tuple(d.joint_names) if d is not None else tuple(f"q{i + 1}" for i in range(meas.tau.shape[1]))
    lm = LearnedModel(args.model, est, inputs, joints, None if d is None else _robot_record(d), Path(args.data).name, len(meas.Q))
    rmse, r2, all_rmse, all_r2 = metrics(meas.tau, lm.predict(meas.Q, meas.points))
    print(f"learned '{args.model}' from {len(meas.Q)} rows ({'q' if args.model == 'structured' else inputs} inputs); "
          f"training RMSE {all_rmse:.4g} N m, R2 {all_r2:.4f}")
    if args.model == "structured":
        print("structured part: " + ", ".join(f"{n} {c:.6g}" for n, c in zip(est.names_, est.coef_)))
    print(f"wrote {save_model(lm, args.output)}")
    return 0


def _learned(args):
    from pathlib import Path

    from .learn.data import read_data
    from .learn.persist import ModelFileError, load_model, read_model_document

    doc = read_model_document(args.model)
    robot = doc.get("robot") if isinstance(doc, dict) else None  # a base-mode model needs its robot derived first
    model = None
    path = args.robot or (robot.get("source") if isinstance(robot, dict) else None)
    if path:
        if not args.robot and not Path(path).exists():
            raise ModelFileError(args.model, f"the recorded robot {path} is not found: give it with --robot")
        model, _ = _learn_robot(path)
    lm = load_model(args.model, model=model, document=doc)
    if args.command == "predict":
        from .learn.data import read_configurations

        meas = read_configurations(args.data, joint_names=lm.joint_names, model=model)
    else:
        meas = read_data(args.data, model=model)
    if meas.Q.shape[1] != len(lm.joint_names):
        raise ModelFileError(args.data, f"{meas.Q.shape[1]} joints in the data, the model has {len(lm.joint_names)}")
    return lm, meas


def cmd_predict(args) -> int:
    from .io.files import write_file

    lm, meas = _learned(args)
    tau = lm.predict(meas.Q, meas.points)
    text = ",".join(f"tau{i + 1}" for i in range(tau.shape[1])) + "\n" + "".join(",".join(f"{v:.10g}" for v in row) + "\n" for row in tau)
    if args.output:
        print(f"wrote {write_file(args.output, text)}: {len(tau)} rows")
    else:
        sys.stdout.write(text)
    return 0


def cmd_evaluate(args) -> int:
    from .learn.persist import metrics

    lm, meas = _learned(args)
    rmse, r2, all_rmse, all_r2 = metrics(meas.tau, lm.predict(meas.Q, meas.points))
    if args.json:
        _print_json({"model": lm.name, "data": str(args.data), "rows": len(meas.Q),
                     "joints": [{"name": n, "rmse": float(a), "r2": float(b)} for n, a, b in zip(lm.joint_names, rmse, r2)],
                     "overall": {"rmse": float(all_rmse), "r2": float(all_r2)}})
        return 0
    print(f"model '{lm.name}' on {len(meas.Q)} rows of {args.data}")
    print(f"{'joint':<12} {'RMSE (N m)':>11} {'R2':>9}")
    for n, a, b in zip(lm.joint_names, rmse, r2):
        print(f"{n:<12} {a:>11.4g} {b:>9.4f}")
    print(f"{'overall':<12} {all_rmse:>11.4g} {all_r2:>9.4f}")
    return 0


def cmd_compare(args) -> int:
    from pathlib import Path

    from .io.files import write_file
    from .learn.compare import csv_text, markdown, region_holdout, table2, table3, table3_estimator
    from .learn.data import check_rows, read_data
    from .learn.structured import StructuredGravity, joint_kinds

    model = d = None
    if args.robot:
        model, d = _learn_robot(args.robot)
    meas = read_data(args.data, model=model)
    check_rows(meas, "compare", minimum=40)
    X = meas.points if meas.points is not None else meas.Q
    structured = regions = None
    if model is not None:
        kinds = joint_kinds(d)
        makers = {"structured": lambda: StructuredGravity(model=model), "structured_energy": lambda: StructuredGravity(kinds=kinds)}
        structured = (meas.Q, makers)
    t2 = table2(X, meas.tau, n_estimators=args.n_estimators)
    t3 = table3(X, meas.tau, n_estimators=args.n_estimators, memory=not args.no_memory, structured=structured)
    if model is not None and meas.points is not None:
        regions = region_holdout(meas.points, meas.Q, meas.tau, makers={
            **{n: (f, True) for n, f in makers.items()},
            "extra_trees": (lambda: table3_estimator("extra_trees", n_estimators=args.n_estimators), False)})
    print(markdown(t2, t3, regions), end="")
    out = args.output or str(Path(args.data).with_suffix("")) + "_compare.csv"
    print(f"wrote {write_file(out, csv_text(t2, t3, regions))}")
    return 0


def cmd_validate(args) -> int:
    from .io.files import write
    from .learn.validate import counts_table, figure6, figure7, run_validation
    from .learn.virtual import HOMEREHAB_UNMODELLED

    model, d = _learn_robot(args.robot)
    if d.workspace is None or d.dof != 3:
        from .errors import UnsupportedError

        raise UnsupportedError(d.source, "the hold-still validation is the HomeRehab experiment: a 3-joint robot with a [robot] workspace")
    v = run_validation(model, unmodelled=HOMEREHAB_UNMODELLED if args.unmodelled else None, n_estimators=args.n_estimators)
    print(counts_table(v), end="")
    if args.output:
        tag = "_unmodelled" if args.unmodelled else ""
        rows = ["model,held_inside,held_outside"] + [f"{n},{int(v.held(n)[~v.outside].sum())},{int(v.held(n)[v.outside].sum())}" for n in v.predicted]
        files = {f"validation{tag}.csv": "\n".join(rows) + "\n", f"fig6{tag}.png": figure6(v), f"fig7{tag}.png": figure7(v)}
        for p in write(args.output, files):
            print(f"wrote {p}")
    return 0


def _generate_learned(args, d, exc) -> int:
    from .io.files import write
    from .learn.fallback import learn_fallback

    print(f"derivation infeasible: {exc.what}")
    files, acc = learn_fallback(d, args.data, why=exc.what, real=args.real, prefix=args.prefix)
    for path in write(args.output or f"generated/{d.name}", files):
        print(f"wrote {path}")
    print(f"LEARNED model from {args.data}: {acc}")
    return 0


LEARN_COMMANDS = {"learn": cmd_learn, "predict": cmd_predict, "evaluate": cmd_evaluate, "compare": cmd_compare, "validate": cmd_validate}
