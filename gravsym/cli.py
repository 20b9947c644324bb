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
    s.add_argument("--beta", metavar="ESTIMATES", help="build in identified base parameters (the JSON of 'gravsym identify -o')")
    s.add_argument("--plan", metavar="PLAN", help="also write <prefix>_gravity_measured(q, c, tau): the model in measurement form, "
                                                   "the plan's measured torques c given at run time")

    s = sub.add_parser("plan", help="choose the static torque measurements (posture, joint) that fix the gravity model")
    _robot_args(s)
    s.add_argument("--extra", type=_nonnegative_int, default=0, help="measurements beyond the minimum (least squares; default 0)")
    s.add_argument("--limits", action="store_true", help="keep the postures inside the joint limits")
    s.add_argument("--seed", type=int, default=0, help="random seed of the search (default 0)")
    s.add_argument("--check", metavar="PLAN", help="check a given plan (CSV: q1..qN, joint) instead of proposing one")
    s.add_argument("-o", "--output", metavar="PLAN", help="write the plan as CSV (fill in a 'tau' column to calibrate)")

    s = sub.add_parser("calibrate", help="the gravity model from measured static torques of a plan (no mass identified)")
    _robot_args(s)
    s.add_argument("measurements", help="CSV: q1..qN, joint, tau (a plan with its measured torques)")
    s.add_argument("--plan", metavar="PLAN", help="the plan the measurements must follow (postures and joints)")
    s.add_argument("-o", "--output", metavar="ESTIMATES", help="write the base parameters (JSON) for 'gravsym export-c --beta'")

    s = sub.add_parser("simulate", help="write simulated static torque measurements (CSV) of a robot with known parameters")
    _robot_args(s)
    s.add_argument("-o", "--output", help="CSV file (default <name>_measurements.csv)")
    s.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    s.add_argument("--friction", type=_nonnegative_float, default=0.05, help="static (Coulomb) friction level per joint, N m (default 0.05)")
    s.add_argument("--noise", type=_nonnegative_float, default=0.02, help="torque sensor noise, standard deviation, N m (default 0.02)")
    s.add_argument("--outliers", type=_fraction, default=0.0, help="fraction of points with a gross error (default 0)")
    s.add_argument("--count", type=_positive_int, default=2000, help="random configurations for a robot without a workspace grid (default 2000)")

    s = sub.add_parser("identify", help="fit the base parameters to measured static torques (CSV)")
    _robot_args(s)
    s.add_argument("data", help="CSV: q1..qN (or joint names, or x,y,z for a robot with a tool frame) and tau1..tauN")
    s.add_argument("-o", "--output", metavar="ESTIMATES", help="write the estimates (JSON) for 'gravsym export-c --beta'")
    s.add_argument("--loss", choices=["linear", "huber", "soft_l1", "cauchy"], default="linear", help="least-squares loss (default linear; the others are robust to outliers)")
    s.add_argument("--f-scale", type=_positive_float, help="residual scale of a robust loss, N m (default 1.4826 MAD of the linear fit)")
    s.add_argument("--plot", metavar="PNG", help="plot measured against model torques (needs matplotlib)")
    s.add_argument("--plot-start", type=_nonnegative_int, default=0, help="first plotted point (default 0)")
    s.add_argument("--plot-count", type=_positive_int, default=2000, help="plotted consecutive points (default 2000)")

    s = sub.add_parser("export-numpy", help="write the NumPy module <prefix>_gravity.py")
    _robot_args(s)
    s.add_argument("-o", "--output", required=True, help="output folder")
    s.add_argument("--prefix", help="module name prefix (default: the robot's name)")
    s.add_argument("--plan", metavar="PLAN", help="also write gravity_measured(q, c): the model in measurement form")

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

    d = _load(args)
    m = derive(d)
    print(f"robot: {d.name}  ({d.source})")
    print(f"gravity: ({', '.join(str(g) for g in d.gravity)}) m/s^2 in the base frame")
    print(f"bodies: {len(d.bodies)} (root '{d.root}' + {len(d.moving_bodies)} moving, fixed links merged)")
    print(f"joints: {len(d.joints)} moving, {d.dof} independent coordinates")
    for q, j in zip(m.q, d.independent_joints):
        lim = "" if j.lower is None and j.upper is None else f"  [{_num(j.lower)}, {_num(j.upper)}]"
        print(f"  {str(q):>4}  {j.name:<28} {j.kind.value}{lim}")
    from .model import is_closed_form

    for j in m.description.joints:
        if j.mimic is not None:
            print(f"     -  {j.name:<28} mimic: {j.mimic.multiplier}*{j.mimic.joint} + {j.mimic.offset}")
        elif j.passive:
            c = j.coordinate
            print(f"     -  {j.name:<28} passive: {'closed form (atan2, sqrt)' if is_closed_form(c) else c}")
    for c in m.description.closures:
        print(f"loop '{c.name}': cut between {c.body_a} and {c.body_b}")
    print(f"parameters: {len(m.pi)} ({len(d.moving_bodies)} bodies x 10){'  symbolic' if args.symbolic else ''}")
    print(f"base parameters: {m.base.count}{'' if m.base.exact else ' (grouping numeric, not exact)'}")
    return 0


EQUATIONS_MAX_DOF = 4
"""``generate`` prints the equations for models up to this size (papers' devices); all models
have them in ``<name>_model.md``."""


def cmd_generate(args) -> int:
    from .codegen import write
    from .derivation import derive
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
    from .codegen.routine import check_numeric_geometry
    from .errors import UnsupportedError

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
    print(f"calibrated from {len(plan)} measurements; base parameters (beta = A^+ c):")
    for n, b in zip(m.base.names, beta):
        print(f"  {n:<20} {b: .8g}")
    if len(plan) > m.base.count:
        print(f"least squares: residual rms {float(np.sqrt(np.mean(res ** 2))):.4g} N m over {len(plan)} measurements")
    if args.output:
        ident = Identification(tuple(m.base.names), beta, np.full(len(beta), np.nan), np.zeros(m.dof), np.full(m.dof, np.nan),
                               condition(Ap), len(plan), "plan (measurement form)", np.zeros((0, m.dof)), None)  # cond(A^+) = cond(A)
        print(f"wrote {write_estimates(ident, m, args.output, data=args.measurements)}")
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
    sim = simulate(m, np.random.default_rng(args.seed), friction=args.friction, noise=args.noise, outlier_fraction=args.outliers, count=args.count)
    note = (f"gravsym {__version__} simulate {d.name} (source sha256 {d.source_hash[:16]}...): tau = tau_g(q) + f + n, "
            f"f ~ U(-{args.friction}, {args.friction}) N m (static friction), n ~ N(0, {args.noise}^2) N m (noise), "
            f"{sim.outliers} outliers, seed {args.seed}")
    p = write_file(args.output or f"{d0.name}_measurements.csv", to_csv(sim, m, header_note=note))
    t1 = sim.tau_true[:, 0]
    print(f"wrote {p}: {len(sim.Q)} points, {'x, y, z' if sim.points is not None else 'q1..qN'} and tau1..tau{m.dof}")
    print(f"tau1 over the points (model, without friction and noise): mean {t1.mean():.3f} N m, max |tau1| {np.abs(t1).max():.3f} N m")
    return 0


def cmd_identify(args) -> int:
    from .derivation import derive
    from .measure.identify import identify, numeric_variant, plot_fit, read_measurements, write_estimates

    d0 = _load(args)
    d = numeric_variant(d0)
    m = derive(d)
    meas = read_measurements(args.data, m)
    res = identify(m, meas.Q, meas.tau, loss=args.loss, f_scale=args.f_scale, where=args.data)
    known = all(sp_is_number(b) for b in m.base.beta) and not d0.is_symbolic
    print(res.table(m.base.beta if known else None))
    if args.output:
        print(f"wrote {write_estimates(res, m, args.output, data=args.data)}")
    if args.plot:
        path = plot_fit(meas.tau, res.predicted, args.plot, start=args.plot_start, count=args.plot_count,
                        title=f"{d.name}: measured and model torques, points {args.plot_start}..{args.plot_start + args.plot_count - 1}")
        print(f"wrote {path}")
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
    report = verify(m, samples=args.samples, seed=args.seed, tol=args.tol, identities=args.identities)
    if args.generated:
        from dataclasses import replace

        from .prove.generated import check_generated

        report = replace(report, checks=report.checks + tuple(check_generated(m, args.generated, samples=args.samples, seed=args.seed)))
    print(report.table())
    return 0 if report.passed else 1


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="gravsym: %(message)s")
    try:
        commands = {"info": cmd_info, "generate": cmd_generate, "verify": cmd_verify, "export-c": cmd_export_c,
                    "export-numpy": cmd_export_numpy, "simulate": cmd_simulate, "identify": cmd_identify,
                    "plan": cmd_plan, "calibrate": cmd_calibrate}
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
