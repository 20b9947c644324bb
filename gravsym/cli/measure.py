"""The measurement subcommands: ``plan``, ``calibrate``, ``simulate``, ``identify``, ``check``."""

from __future__ import annotations

from ..version import __version__
from .common import (
    SEED,
    arm_user,
    arm_user_args,
    float_in,
    fraction,
    int_in,
    load,
    positive_float,
    print_json,
    robot_args,
)

MAX_EXTRA = 1000
"""Most ``plan --extra`` (ur5 10.7 s, panda 14 s at 1,000: 4,000 swaps of a (B + K) x B condition number)."""
MAX_POSES = 100
"""Most ``plan --payload --poses`` (a greedy search over 2,000 candidates per pose: ur5 and panda 20 s at 200)."""
MAX_COUNT = 100_000
"""Most ``simulate --count`` (ur5 2.0 s and 157 MB at 100,000; 14 s and 760 MB at 1,000,000)."""
MAX_PLOT_COUNT = 20_000
"""Most ``identify --plot-count`` points (ten times the default window)."""
MAX_TORQUE_LEVEL = 1e9
"""Largest ``simulate --friction`` / ``--noise`` (N m or N): far beyond any actuator (the largest
industrial arms hold about 1e4 N m); a sanity bound on the option, not a unit that fixes a result."""
MAX_PRIOR = 1e6
"""Largest ``--prior`` weight (relative to the data): at 1e6 the fit is the CAD values; beyond it
(1e308) the QP's cost overflows and Clarabel reports NumericalError."""
MAX_MASS_FACTOR = 1e6
"""Largest ``--mass-factor`` (masses within [0, F m_CAD])."""
MAX_MARGIN = 1e3
"""Largest ``--margin`` (a fraction of the robot's length; 1000 L is no bound already)."""


def add_parsers(add) -> None:
    s = add("plan", help="choose the static torque measurements (posture, joint) that fix the gravity model")
    robot_args(s)
    s.add_argument(
        "--extra",
        type=int_in(0, MAX_EXTRA),
        default=0,
        help=f"measurements beyond the minimum, 0..{MAX_EXTRA} (least squares; default 0)",
    )
    s.add_argument("--limits", action="store_true", help="keep the postures inside the joint limits")
    s.add_argument("--seed", type=SEED, default=0, help="random seed of the search, 0..2^32-1 (default 0)")
    s.add_argument("--check", metavar="PLAN", help="check a given plan (CSV: q1..qN, joint) instead of proposing one")
    s.add_argument("-o", "--output", metavar="PLAN", help="write the plan as CSV (fill in a 'tau' column to calibrate)")
    s.add_argument(
        "--payload",
        metavar="LINK",
        help="instead: poses to hold a payload at LINK in, for 'identify --payload' "
        "(CSV q1..qN, tau1..tauN to fill in)",
    )
    s.add_argument(
        "--arm",
        metavar="FILE",
        help="instead: postures to hold the user's arm (arm file, docs/arm.md) in, for 'identify --arm' "
        "(CSV q1..qN, tau1..tauN to fill in)",
    )
    s.add_argument(
        "--poses",
        type=int_in(2, MAX_POSES),
        default=None,
        help=f"poses with --payload or --arm, 2..{MAX_POSES} (default: 3 for a payload, one more than the "
        "fewest that fix the arm's identifiable combinations)",
    )

    s = add("calibrate", help="the gravity model from measured static torques of a plan (no mass identified)")
    robot_args(s)
    s.add_argument("--json", action="store_true", help="print one JSON document instead of the table")
    s.add_argument(
        "measurements",
        help="CSV: q1..qN, joint, tau (a plan with its measured torques); with --plan also "
        "q1..qN, tau1..tauN at the plan's postures ('simulate --postures PLAN')",
    )
    s.add_argument("--plan", metavar="PLAN", help="the plan the measurements must follow (postures and joints)")
    s.add_argument(
        "-o", "--output", metavar="ESTIMATES", help="write the base parameters (JSON) for 'gravsym export-c --beta'"
    )
    physical_args(s)

    s = add("simulate", help="write simulated static torque measurements (CSV) of a robot with known parameters")
    robot_args(s)
    s.add_argument("-o", "--output", help="CSV file (default <name>_measurements.csv)")
    s.add_argument("--seed", type=SEED, default=0, help="random seed, 0..2^32-1 (default 0)")
    s.add_argument(
        "--friction",
        type=_level,
        default=0.05,
        help=f"static (Coulomb) friction level per joint, N m, at most {MAX_TORQUE_LEVEL:g}, or P%% of each joint's "
        "rms holding torque over the points (default 0.05)",
    )
    s.add_argument(
        "--noise",
        type=_level,
        default=0.02,
        help=f"torque sensor noise, standard deviation, N m, at most {MAX_TORQUE_LEVEL:g}, or P%% of each joint's "
        "rms holding torque over the points, at most 1000%% (default 0.02)",
    )
    s.add_argument("--outliers", type=fraction, default=0.0, help="fraction of points with a gross error (default 0)")
    s.add_argument(
        "--count",
        type=int_in(1, MAX_COUNT),
        default=None,
        help=f"random configurations for a robot without a workspace grid, 1..{MAX_COUNT} (default 2000)",
    )
    s.add_argument(
        "--postures",
        metavar="CSV",
        help=f"measure at exactly these postures, one row each (a plan, plan --payload or any "
        f"posture CSV: q1..qN or joint names, or x, y, z; at most {MAX_COUNT} rows); "
        "not with --count",
    )
    s.add_argument(
        "--spring",
        action="append",
        default=[],
        metavar="J:K:Q0",
        help="unmodelled torsion spring on joint J (from 1): k (q - q0), N m/rad, rad (repeatable)",
    )
    s.add_argument(
        "--cable",
        action="append",
        default=[],
        metavar="J:TR:QC:W",
        help="unmodelled cable on joint J: TR tanh((q - QC)/W), N m, rad (repeatable)",
    )
    s.add_argument(
        "--arm",
        metavar="FILE",
        help="with the user's arm (arm file, docs/arm.md) resting in the robot, fully carried: "
        "the measured torque holds both",
    )
    arm_user_args(s)

    s = add("identify", help="fit the base parameters to measured static torques (CSV or Parquet, streamed)")
    robot_args(s)
    s.add_argument("--json", action="store_true", help="print one JSON document instead of the table")
    s.add_argument(
        "data",
        help="CSV or Parquet (.parquet): q1..qN (or joint names, or x,y,z for a robot with a tool frame) and tau1..tauN",
    )
    s.add_argument(
        "-o", "--output", metavar="ESTIMATES", help="write the estimates (JSON) for 'gravsym export-c --beta'"
    )
    s.add_argument(
        "--loss",
        choices=["linear", "huber", "soft_l1", "cauchy"],
        default="linear",
        help="least-squares loss (default linear; the others are robust to outliers)",
    )
    s.add_argument(
        "--f-scale",
        type=positive_float,
        help="residual scale of a robust loss, N m (default 1.4826 MAD of the linear fit)",
    )
    s.add_argument("--plot", metavar="PNG", help="plot measured against model torques (needs matplotlib)")
    s.add_argument("--plot-start", type=int_in(0, 10**12), default=0, help="first plotted point (default 0)")
    s.add_argument(
        "--plot-count",
        type=int_in(1, MAX_PLOT_COUNT),
        default=2000,
        help=f"plotted consecutive points, 1..{MAX_PLOT_COUNT} (default 2000)",
    )
    physical_args(s)
    s.add_argument(
        "--payload",
        metavar="LINK",
        help="estimate a payload's mass and centre of mass at LINK (its frame) from held poses, "
        "the robot's own parameters known",
    )
    s.add_argument(
        "--arm",
        metavar="FILE",
        help="estimate the user's arm (arm file, docs/arm.md) resting in the robot from held poses, the "
        "robot's own parameters known: its identifiable combinations, segments and 'arm' vector",
    )
    arm_user_args(s)
    s.add_argument(
        "--body-mass",
        type=float_in(0, 500, above=True),
        metavar="KG",
        help="with --arm: the user's body mass for the table's prediction, in (0, 500] (default: the arm file's)",
    )
    s.add_argument(
        "--beta",
        metavar="ESTIMATES",
        help="with --payload or --arm: the robot's own gravity from these identified base parameters "
        "('gravsym identify -o'), not the description's",
    )

    s = add(
        "check",
        help="whether some physical robot has given base parameters (masses >= 0, centres of mass inside their links)",
    )
    robot_args(s)
    s.add_argument("estimates", help="estimates JSON (gravsym identify/calibrate -o)")
    s.add_argument("--json", action="store_true", help="print one JSON document instead of the text")
    bounds_args(s)


def bounds_args(s) -> None:
    s.add_argument(
        "--bounds",
        metavar="FILE",
        help="per-body mass and centre-of-mass bounds (TOML or JSON; docs/identification.md)",
    )
    s.add_argument(
        "--mass-factor",
        type=float_in(0, MAX_MASS_FACTOR, above=True),
        default=2.0,
        help=f"masses within [0, F x the description's], F in (0, {MAX_MASS_FACTOR:g}] (default 2)",
    )
    s.add_argument(
        "--margin",
        type=float_in(0, MAX_MARGIN),
        default=0.25,
        help=f"box around a body without geometry: its CoM and joints grown by this fraction of the robot's length, "
        f"at most {MAX_MARGIN:g} (default 0.25)",
    )
    s.add_argument(
        "--mesh-dir",
        metavar="DIR",
        help="also look meshes up under DIR: package://NAME/PATH as DIR/NAME/PATH or DIR/PATH, "
        "a relative name as DIR/name (inside DIR, regular files, bounded)",
    )


def physical_args(s) -> None:
    s.add_argument(
        "--physical",
        action="store_true",
        help="fit over physical robots only (a convex QP: masses in bounds, centres of mass inside their links)",
    )
    s.add_argument(
        "--prior",
        type=float_in(0, MAX_PRIOR),
        default=0.0,
        metavar="WEIGHT",
        help=f"with --physical: pull toward the description's (CAD) values, weight relative to the data, "
        f"at most {MAX_PRIOR:g} (default 0)",
    )
    bounds_args(s)


def _bounds(args, d):
    from ..measure.physical import physical_bounds

    return physical_bounds(
        d, mass_factor=args.mass_factor, margin=args.margin, bounds_file=args.bounds, mesh_dir=args.mesh_dir
    )


def _physical_ident(fit, model, base):
    """The physical fit as an :class:`Identification` for ``write_estimates`` (no standard errors)."""
    import numpy as np
    from dataclasses import replace

    return replace(base, beta=fit.beta, se=np.full(len(fit.beta), np.nan), loss=f"physical QP (prior {fit.prior:g})")


def cmd_plan(args) -> int:
    from ..io.files import write_file
    from ..derivation import derive
    from ..measure.plan import check_plan, optimise_plan, plan_csv, plan_table, read_plan

    d = load(args)
    m = derive(d)
    if args.arm:
        return plan_arm(args, d, m)
    if args.poses is not None and not args.payload:
        from ..errors import OptionError

        raise OptionError("--poses", "is for --payload or --arm (the poses to hold them in)")
    if args.payload:
        return plan_payload(args, m)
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

    from ..derivation import derive
    from ..errors import DataError
    from ..measure.estimates import write_estimates
    from ..measure.identify import Identification, numeric_variant
    from ..measure.plan import calibrate, condition, read_measured_plan, read_plan

    d = numeric_variant(load(args))
    m = derive(d)
    want = read_plan(args.plan, m)[0] if args.plan else None
    plan, taus = read_measured_plan(
        args.measurements, m, want
    )  # with --plan also a measurement file of its postures (simulate --postures)
    if taus is None:
        raise DataError(args.measurements, "header: no 'tau' column (the measured torques)")
    if args.plan:
        if len(want) != len(plan):
            raise DataError(args.measurements, f"{len(plan)} measurements, the plan {args.plan} has {len(want)}")
        for k, (a, b) in enumerate(zip(plan, want), start=1):
            if a.joint != b.joint or any(abs(float(x) - float(y)) > 1e-6 for x, y in zip(a.posture, b.posture)):
                raise DataError(
                    args.measurements,
                    f"measurement {k} (joint {m.joint_names[a.joint]} at {[round(float(x), 6) for x in a.posture]}) "
                    f"is not the plan's (joint {m.joint_names[b.joint]} at {[round(float(x), 6) for x in b.posture]})",
                )
    beta, Ap, res = calibrate(m, plan, taus)
    fit = None
    if args.physical:
        from ..measure.physical import physical_from_stack
        from ..measure.plan import numeric_stack

        fit = physical_from_stack(m, numeric_stack(m, plan), taus, bounds=_bounds(args, d), prior=args.prior)
        beta = fit.beta
    over = len(plan) > m.base.count
    rms = float(np.sqrt(np.mean(res**2))) if over else None
    wrote = []
    if args.output:
        ident = Identification(
            tuple(m.base.names),
            beta,
            np.full(len(beta), np.nan),
            np.zeros(m.dof),
            np.full(m.dof, np.nan),
            condition(Ap),
            len(plan),
            "plan (measurement form)",
            np.zeros((0, m.dof)),
            None,
        )  # cond(A^+) = cond(A)
        if fit is not None:
            ident = _physical_ident(fit, m, ident)
        wrote.append(str(write_estimates(ident, m, args.output, data=args.measurements)))
    if args.json:
        doc = {
            "robot": d.name,
            "measurements": len(plan),
            "base_parameters": [{"name": n, "value": float(b)} for n, b in zip(m.base.names, beta)],
            "condition_number": condition(Ap),
            "residual_rms": rms,
            "wrote": wrote,
        }
        if fit is not None:
            doc["physical"] = fit.document()
        print_json(doc)
        return 0
    if fit is not None:
        print(fit.table())
        for w in wrote:
            print(f"wrote {w}")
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
    from pathlib import Path

    import numpy as np

    from ..io.files import write_file
    from ..derivation import derive
    from ..measure.identify import numeric_variant
    from ..measure.simulate import simulate, to_csv

    d0 = load(args)
    d = numeric_variant(d0)
    if d is not d0:
        print(f"using the numeric variant {d.source}")
    m = derive(d)
    plant, arm_note = m, ""
    if args.arm:
        from ..derivation.arm import with_arm
        from ..io.arm import read_arm

        arm = read_arm(args.arm, d)
        values = arm_user(args, arm)
        plant = derive(with_arm(d, arm, values, 1.0))
        arm_note = (
            f"; with the user's arm resting (support 1): {Path(args.arm).name} (sha256 {arm.source_hash[:16]}...), "
            f"arm = [{', '.join(f'{v:.10g}' for v in values)}] ({', '.join(arm.names)}: mass kg, CoM distance m, length m)"
        )
    else:
        arm_user(args, None)
    unmodelled = None
    if args.spring or args.cable:
        from ..experiments.virtual import Unmodelled, parse_cable, parse_spring

        unmodelled = Unmodelled(
            tuple(parse_spring(t, m.dof) for t in args.spring), tuple(parse_cable(t, m.dof) for t in args.cable)
        )
    Q = points = None
    if args.postures is not None:
        from ..errors import OptionError
        from ..learn.data import read_configurations

        if args.count is not None:
            raise OptionError("--count", "--count draws random configurations; --postures gives them: use one")
        meas = read_configurations(args.postures, joint_names=m.joint_names, model=m, max_rows=MAX_COUNT)
        Q, points = meas.Q, meas.points
    sim = simulate(
        plant,
        np.random.default_rng(args.seed),
        friction=args.friction,
        noise=args.noise,
        outlier_fraction=args.outliers,
        count=2000 if args.count is None else args.count,
        unmodelled=unmodelled,
        postures=Q,
        points=points,
    )
    note = (
        f"gravsym {__version__} simulate {d.name} (source sha256 {d.source_hash[:16]}...): tau = tau_g(q) + f + n, "
        f"f ~ U(-F, F), F {_shown(args.friction, sim.friction)} (static friction), n ~ N(0, s^2), s {_shown(args.noise, sim.noise)} (noise), "
        f"{sim.outliers} outliers, seed {args.seed}"
        + (f"; at the {len(sim.Q)} postures of {Path(args.postures).name}" if args.postures else "")
        + arm_note
    )
    if unmodelled is not None:
        note += f"; unmodelled (gravsym.experiments.virtual.Unmodelled): --spring {' '.join(args.spring) or '-'} --cable {' '.join(args.cable) or '-'}"
    p = write_file(args.output or f"{d0.name}_measurements.csv", to_csv(sim, m, header_note=note))
    print(f"wrote {p}: {len(sim.Q)} points, {'x, y, z' if sim.points is not None else 'q1..qN'} and tau1..tau{m.dof}")
    print(
        "tau_g over the points (model, without friction and noise), mean tau_g (signed) / max |tau_g| (N m or N): "
        + "; ".join(
            f"{n} {a:.4g} / {b:.4g}"
            for n, a, b in zip(m.joint_names, sim.tau_true.mean(axis=0), np.abs(sim.tau_true).max(axis=0))
        )
    )
    return 0


def _shown(level, per_joint) -> str:
    """A friction or noise level for the CSV's header line."""
    from ..measure.simulate import Relative

    if isinstance(level, Relative):
        return f"{level} ({', '.join(f'{v:.4g}' for v in per_joint)} N m)"
    return f"{level} N m"


def _level(text: str):
    """``--friction`` / ``--noise``: N m (``0.05``), or ``P%`` of each joint's rms holding torque
    (:class:`gravsym.measure.simulate.Relative`)."""
    import argparse

    if text.strip().endswith("%"):
        from ..measure.simulate import Relative

        p = float_in(0, 1000, unit="%")(text.strip()[:-1])
        return Relative(p / 100)
    try:
        return float_in(0, MAX_TORQUE_LEVEL, unit="N m")(text)
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"{exc} (or P% of each joint's rms holding torque)") from None


def cmd_identify(args) -> int:
    from ..derivation import derive
    from ..measure.estimates import estimates_document, write_estimates
    from ..measure.identify import identify_file, numeric_variant, predicted_window
    from ..measure.plots import plot_fit

    d0 = load(args)
    d = numeric_variant(d0)
    m = derive(d)
    if args.arm:
        return identify_arm_cmd(args, d, m)
    arm_user(args, None)
    if args.body_mass is not None:
        from ..errors import OptionError

        raise OptionError("--body-mass", "is for --arm (the table's prediction for the user)")
    if args.payload:
        return identify_payload_cmd(args, m)
    if args.beta:
        from ..errors import OptionError

        raise OptionError("--beta", "is for --payload or --arm (the robot's own gravity under their fit)")
    if args.physical:
        return _identify_physical(args, d, m)
    res = identify_file(m, args.data, loss=args.loss, f_scale=args.f_scale)
    known = all(sp_is_number(b) for b in m.base.beta) and not d0.is_symbolic
    model_beta = m.base.beta if known else None
    wrote = []
    if args.plot:  # the window first: a --plot-start beyond the data is refused before anything is written
        tau, pred = predicted_window(m, args.data, res.beta, start=args.plot_start, count=args.plot_count)
    if args.output:
        wrote.append(str(write_estimates(res, m, args.output, data=args.data)))
    if args.plot:
        if d.workspace is None:  # random configurations: their order means nothing, plot model against measured
            from ..measure.plots import plot_scatter

            wrote.append(
                str(
                    plot_scatter(
                        tau,
                        pred,
                        args.plot,
                        names=m.joint_names,
                        flags=res.flags,
                        title=f"{d.name}: model against measured torque, points {args.plot_start}.."
                        f"{args.plot_start + len(tau) - 1}",
                    )
                )
            )
        else:
            wrote.append(
                str(
                    plot_fit(
                        tau,
                        pred,
                        args.plot,
                        start=args.plot_start,
                        count=args.plot_count,
                        first=args.plot_start,
                        title=f"{d.name}: measured and model torques, points {args.plot_start}..{args.plot_start + len(tau) - 1}",
                    )
                )
            )
    if args.json:
        doc = estimates_document(res, m, data=args.data, model_beta=model_beta)
        doc["wrote"] = wrote
        print_json(doc)
        return 0
    print(res.table(model_beta))
    for w in wrote:
        print(f"wrote {w}")
    return 0


def _identify_physical(args, d, m) -> int:
    from pathlib import Path

    from ..errors import DataError
    from ..measure.estimates import write_estimates
    from ..measure.identify import iter_measurements
    from ..measure.physical import identify_physical_chunks

    if args.loss != "linear":
        raise DataError(
            args.data, "--physical fits the linear loss only (a robust loss with constraints is not implemented)"
        )
    if args.plot:
        raise DataError(args.data, "--plot is not available with --physical")
    bounds = _bounds(args, d)
    fit = identify_physical_chunks(
        m,
        lambda: ((x.Q, x.tau) for x in iter_measurements(args.data, m)),
        bounds=bounds,
        prior=args.prior,
        where=args.data,
        desc=Path(args.data).name,
    )
    wrote = []
    if args.output:
        wrote.append(str(write_estimates(_physical_ident(fit, m, fit.unconstrained), m, args.output, data=args.data)))
    if args.json:
        doc = fit.document()
        doc.update(robot=d.name, data=Path(args.data).name, wrote=wrote)
        print_json(doc)
        return 0
    print(bounds.describe())
    print(fit.table())
    for w in wrote:
        print(f"wrote {w}")
    return 0


def _poses_out(args, m, P) -> None:
    """The poses of ``plan --payload`` / ``plan --arm``: a table, and with ``-o`` a CSV of
    ``q1..qN`` with empty ``tau1..tauN`` columns to fill in."""
    from ..io.files import write_file

    names = [f"q{i + 1}" for i in range(m.dof)]
    print("  pose  " + " ".join(f"{n:>9}" for n in names))
    for k, q in enumerate(P, start=1):
        print(f"  {k:>4}  " + " ".join(f"{v:>9.4f}" for v in q))
    if args.output:
        rows = [",".join(names + [f"tau{i + 1}" for i in range(m.dof)])]
        rows += [",".join([repr(float(v)) for v in q] + [""] * m.dof) for q in P]
        print(
            f"wrote {write_file(args.output, chr(10).join(rows) + chr(10))} (fill in tau1..tau{m.dof}, the held torques)"
        )


def _estimate_out(args, doc: dict, table: str) -> int:
    """The estimate of ``identify --payload`` / ``identify --arm``: with ``-o`` its JSON document
    written, then the document (``--json``, with what was written) or the table."""
    import json

    from ..io.files import write_file

    wrote = []
    if args.output:
        wrote.append(str(write_file(args.output, json.dumps(doc, indent=1, allow_nan=False) + "\n")))
    if args.json:
        doc["wrote"] = wrote
        print_json(doc)
        return 0
    print(table)
    for w in wrote:
        print(f"wrote {w}")
    return 0


def plan_payload(args, m) -> int:
    """``plan --payload LINK``: the poses to hold a payload in (:func:`gravsym.measure.payload.payload_poses`)."""
    import numpy as np

    from ..measure.payload import payload_poses

    P = payload_poses(m, args.payload, count=args.poses or 3, rng=np.random.default_rng(args.seed))
    print(
        f"{len(P)} poses to hold the payload at {args.payload!r} in (inside the joint limits; "
        "two fix mass and centre of mass, more give standard errors):"
    )
    _poses_out(args, m, P)
    return 0


def identify_payload_cmd(args, m) -> int:
    """``identify --payload LINK``: :func:`gravsym.measure.payload.identify_payload` on the data."""

    from ..errors import OptionError
    from ..measure.estimates import read_estimates
    from ..measure.identify import read_measurements
    from ..measure.payload import identify_payload

    if args.plot or args.loss != "linear":
        raise OptionError(
            "--payload", "--plot and --loss are for the base parameters; a payload fit is linear least squares"
        )
    beta = read_estimates(args.beta, m) if args.beta else None
    robot = f"identified base parameters ({args.beta.replace(chr(92), '/').split('/')[-1]})" if args.beta else ""
    meas = read_measurements(args.data, m)
    est = identify_payload(m, args.payload, meas.Q, meas.tau, beta=beta, robot=robot, where=args.data)
    names = list(m.joint_names)
    doc = est.document(names)
    return _estimate_out(args, doc, est.table(names))


def plan_arm(args, d, m) -> int:
    """``plan --arm FILE``: the postures to hold the user's arm in (:func:`gravsym.measure.arm.arm_poses`)."""
    import numpy as np

    from ..errors import OptionError
    from ..io.arm import read_arm
    from ..measure.arm import arm_poses

    if args.payload:
        raise OptionError("--arm", "plans for the user's arm or for a payload (--payload), not both")
    if args.check or args.extra or args.limits:
        raise OptionError("--arm", "--check, --extra and --limits are for the base-parameter plan")
    arm = read_arm(args.arm, d)
    P, fewest, st = arm_poses(m, arm, count=args.poses, rng=np.random.default_rng(args.seed))
    print(
        f"the arm ({', '.join(arm.names)}) enters {d.name}'s torques through {st.rank} combination"
        f"{'s' if st.rank != 1 else ''} of its {2 * len(arm.segments)} (m_i, m_i d_i):"
    )
    for e in st.expressions():
        print(f"  {e}")
    print(
        f"{len(P)} poses to hold the user's arm in (inside the joint limits; {fewest} fix"
        f"{'es' if fewest == 1 else ''} the combinations, more give standard errors):"
    )
    _poses_out(args, m, P)
    return 0


def identify_arm_cmd(args, d, m) -> int:
    """``identify --arm FILE``: :func:`gravsym.measure.arm.identify_arm` on the data."""

    from ..errors import OptionError
    from ..io.arm import read_arm
    from ..measure.arm import identify_arm
    from ..measure.estimates import read_estimates
    from ..measure.identify import read_measurements

    if args.payload:
        raise OptionError("--arm", "identifies the user's arm or a payload (--payload), not both")
    if args.plot or args.loss != "linear" or args.physical:
        raise OptionError(
            "--arm", "--plot, --loss and --physical are for the base parameters; the arm fit is linear least squares"
        )
    if args.arm_scale is not None:
        raise OptionError(
            "--arm-scale", "the masses are what identify estimates: give the user's segment lengths with --arm-values"
        )
    arm = read_arm(args.arm, d)
    lengths, origin = None, "the arm file's"
    if args.arm_values is not None:
        v = arm_user(args, arm)
        lengths, origin = [v[3 * i + 2] for i in range(len(arm.segments))], "from --arm-values"
    beta = read_estimates(args.beta, m) if args.beta else None
    robot = f"identified base parameters ({args.beta.replace(chr(92), '/').split('/')[-1]})" if args.beta else ""
    meas = read_measurements(args.data, m)
    est = identify_arm(
        m,
        arm,
        meas.Q,
        meas.tau,
        lengths=lengths,
        lengths_from=origin,
        body_mass=args.body_mass,
        beta=beta,
        robot=robot,
        where=args.data,
    )
    names = list(m.joint_names)
    doc = est.document(names)
    doc["robot"] = d.name
    return _estimate_out(args, doc, est.table(names))


def cmd_check(args) -> int:
    from ..derivation import derive
    from ..measure.estimates import read_estimates
    from ..measure.identify import numeric_variant
    from ..measure.physical import check_estimate

    d = numeric_variant(load(args))
    m = derive(d)
    beta = read_estimates(args.estimates, m)
    f = check_estimate(m, beta, bounds=_bounds(args, d))
    if args.json:
        doc = f.document()
        doc["robot"] = d.name
        print_json(doc)
    else:
        print(f.table())
    return 0 if f.feasible else 1


def sp_is_number(v) -> bool:
    import sympy as sp

    return sp.sympify(v).is_number


COMMANDS = {
    "plan": cmd_plan,
    "calibrate": cmd_calibrate,
    "simulate": cmd_simulate,
    "identify": cmd_identify,
    "check": cmd_check,
}
