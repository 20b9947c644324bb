"""The learned-model subcommands (``gravsym.learn``): ``learn``, ``predict``, ``evaluate``,
``compare``, ``validate``, and ``generate --data``'s fallback."""

from __future__ import annotations

import argparse
import math
import sys

from .common import SEED, arm_user_args, float_in, int_in, nonnegative_float, print_json, robot_options

MAX_ORDER = 16
"""Largest ``learn --max-order``: beyond 12 every library exceeds the structured learner's 4,096
terms unless the robot has fewer joints than the order (the order is then the joint count)."""
MAX_ESTIMATORS = 100
"""Largest ``--n-estimators``: the largest default (random forest's, gradient boosting's); Extra
Trees of 100 fully grown trees on the HomeRehab grid (4,920 rows) took 5.9 s and 490 MB, of
1,000 trees 2.2 GB (and a model file beyond its 2M-node bound)."""


def add_parsers(add) -> None:
    from ..learn.names import MODEL_NAMES

    robot_help = "the robot (description): x, y, z columns through its inverse kinematics; the structured learner on its base regressor"
    s = add("learn", help="learn a gravity model from measured static torques (CSV) and save it (JSON, safe to load)")
    s.add_argument("data", help="CSV: q1..qN (or joint names, or x,y,z with --robot) and tau1..tauN")
    s.add_argument("--robot", help=robot_help)
    s.add_argument(
        "--model", choices=MODEL_NAMES, default="structured", help="the learner (default structured: gravsym's)"
    )
    s.add_argument(
        "--inputs",
        choices=["xyz", "joints"],
        help="features of a scikit-learn model (default xyz when the data has them)",
    )
    s.add_argument(
        "--energy",
        action="store_true",
        help="structured learner: the energy model even with a robot (no base regressor)",
    )
    s.add_argument(
        "--residual",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="structured learner: the bounded residual (Extra Trees) on or off (default: on where cross-validation says it helps)",
    )
    s.add_argument(
        "--threshold",
        type=nonnegative_float,
        metavar="TAU",
        help="structured learner: STLSQ threshold, N m of RMS contribution (default: chosen by cross-validation, scaled to the noise)",
    )
    s.add_argument(
        "--max-order",
        type=int_in(1, MAX_ORDER),
        metavar="K",
        help=f"structured learner: library of terms up to K factors, 1..{MAX_ORDER} (default: order 1-3 chosen by cross-validation)",
    )
    s.add_argument(
        "--n-estimators",
        type=int_in(1, MAX_ESTIMATORS),
        help=f"size of the ensembles, 1..{MAX_ESTIMATORS} (default: the paper's / scikit-learn's)",
    )
    s.add_argument("-o", "--output", required=True, metavar="MODEL", help="model file to write (JSON)")

    for name, what in (
        ("predict", "write tau1..tauN predicted by a learned model for the rows of a CSV"),
        ("evaluate", "RMSE and R2 of a learned model per joint and overall against a CSV's torques"),
    ):
        s = add(name, help=what)
        s.add_argument("model", help="model file written by 'gravsym learn'")
        s.add_argument(
            "data",
            help="CSV with the model's configuration columns" + (" and tau1..tauN" if name == "evaluate" else ""),
        )
        s.add_argument("--robot", help="the robot (default: the one recorded in the model file)")
        if name == "predict":
            s.add_argument("-o", "--output", metavar="OUT", help="CSV to write (default: standard output)")
        else:
            s.add_argument("--json", action="store_true", help="print one JSON document instead of the table")

    s = add("compare", help="the HomeRehab paper's Tables II and III (and region hold-outs) on a measurement CSV")
    s.add_argument("data", help="CSV: x, y, z (or joints) and tau1..tauN")
    s.add_argument("--robot", help="adds gravsym's structured learner (on q) and the region hold-out table")
    s.add_argument("-o", "--output", help="CSV of the tables (default <data>_compare.csv)")
    s.add_argument(
        "--n-estimators",
        type=int_in(1, MAX_ESTIMATORS),
        help=f"size of the ensembles, 1..{MAX_ESTIMATORS} (default: the paper's)",
    )
    s.add_argument("--no-memory", action="store_true", help="skip the peak-memory runs (a second fit per model)")

    s = add(
        "validate",
        help="hold-still: the HomeRehab experiment (120 points, Figs. 6-7) on the virtual device, "
        "or any robot's compensator in closed loop on MuJoCo (--engine mujoco)",
    )
    s.add_argument(
        "robot",
        help="homerehab (its numeric variant robots/homerehab_numeric.toml) or a path to it; "
        "with --engine mujoco any robot gravsym loads",
    )
    s.add_argument(
        "--unmodelled", action="store_true", help="switch on the spring and cable (gravsym.experiments.virtual)"
    )
    s.add_argument("-o", "--output", help="folder for the figures and the counts CSV (default: none written)")
    s.add_argument(
        "--n-estimators",
        type=int_in(1, MAX_ESTIMATORS),
        help=f"size of the ensembles, 1..{MAX_ESTIMATORS} (default: the paper's)",
    )
    robot_options(s, symbolic=False)  # --gravity, --mount, --base, --tip as on every command (--engine mujoco)
    add_engine_arguments(s)


def _learn_robot(path):
    """``(GravityModel, description)`` of a robot for learning, its numeric variant if symbolic."""
    from ..derivation import derive
    from ..io import load
    from ..measure.identify import numeric_variant

    d = numeric_variant(load(path))
    return derive(d), d


def _robot_record(d) -> dict:
    return {"name": d.name, "source": d.source.replace("\\", "/"), "sha256": d.source_hash}


def cmd_learn(args) -> int:
    from pathlib import Path

    from ..learn.data import check_finite, fit_learner, read_data
    from ..learn.persist import LearnedModel
    from ..learn.structured import joint_kinds

    model = d = None
    if args.robot:
        model, d = _learn_robot(args.robot)
    meas = read_data(args.data, model=model)
    inputs = args.inputs or ("xyz" if meas.points is not None else "joints")
    base = model if (args.model == "structured" and not args.energy) else None
    kinds = None if d is None else joint_kinds(d)
    est = fit_learner(
        args.model,
        meas,
        inputs=inputs,
        model=base,
        kinds=None if base is not None else kinds,
        residual=args.residual,
        n_estimators=args.n_estimators,
        threshold=args.threshold,
        max_order=args.max_order,
    )
    joints = tuple(d.joint_names) if d is not None else tuple(f"q{i + 1}" for i in range(meas.tau.shape[1]))
    lm = LearnedModel(
        args.model, est, inputs, joints, None if d is None else _robot_record(d), Path(args.data).name, len(meas.Q)
    )
    _metrics(
        args.data, meas, lm, "the learned model's prediction of its training data"
    )  # refused if not finite; not printed
    if args.model == "structured":
        check_finite(args.data, "the learned coefficient", est.coef_, names=est.names_)
    print(f"learned '{args.model}' from {len(meas.Q)} rows ({'q' if args.model == 'structured' else inputs} inputs)")
    if args.model == "structured":
        ch = est.choice_
        chosen = [
            f"order {ch['order']}" if ch.get("order") else "base regressor",
            f"threshold {ch['threshold']:.3g}" if ch.get("threshold") is not None else None,
            f"residual {'on' if ch['residual'] else 'off'}",
            f"noise {ch['noise']:.3g}" if ch.get("noise") is not None else None,
        ]
        how = (
            "given"
            if (args.threshold is not None and args.max_order is not None and args.residual is not None)
            else f"{ch['folds']}-fold pose-grouped cross-validation"
            if ch["folds"]
            else "no cross-validation (too few poses)"
        )
        print(f"chose ({how}; torques in the data's units): " + ", ".join(c for c in chosen if c))
        if ch.get("no_gravity"):
            print("joints without gravity (zero structured model but a constant): " + ", ".join(ch["no_gravity"]))
        if ch.get("constant_joints"):
            print("joints that barely move (a linear factor in place of sin, cos): " + ", ".join(ch["constant_joints"]))
        print("structured part: " + ", ".join(f"{n} {c:.6g}" for n, c in zip(est.names_, est.coef_)))
    cv = _shipped_cv(args.data, est, meas, lm.features(meas.Q, meas.points))
    if cv is not None and args.model == "structured":
        est.choice_ = {**est.choice_, "cv_rmse": [float(v) for v in cv.rmse]}  # the file records the accuracy printed
    from ..io.files import write_file
    from ..learn.accuracy import artefact_summary
    from ..learn.persist import model_json

    text = model_json(lm)
    path = write_file(args.output, text)
    print(f"wrote {path} ({artefact_summary(text)})")
    if cv is None:
        print(f"accuracy of {path}: not measured (fewer than two distinct poses: no pose-grouped cross-validation)")
    else:
        print(
            f"accuracy of {path}, this model as written: {cv.folds}-fold pose-grouped cross-validation ({cv.poses} poses of "
            f"{cv.rows} rows, no pose split across training and test; each fold refitted with the choices above), RMSE per joint "
            "in the data's torque units: "
            + ", ".join(f"{n} {v:.4g}" for n, v in zip(joints, cv.rmse))
            + f"; overall {cv.overall:.4g}"
        )
    if args.model == "structured" and getattr(est, "model", None) is None:  # the exported code's trust function
        from ..learn.export import trust_summary

        line = trust_summary(est)
        if line is not None:
            print(line)
    return 0


def _shipped_cv(where, est, meas, X):
    """:func:`gravsym.learn.accuracy.shipped_cv` of the model a command writes; a fold the
    learner cannot fit, or an RMSE that is not finite, is refused by name."""
    from ..learn.accuracy import shipped_cv
    from ..learn.data import check_finite
    from ..errors import DataError

    try:
        cv = shipped_cv(est, meas.Q, meas.tau, X)
    except DataError as exc:
        raise DataError(where, f"pose-grouped cross-validation of the model: {exc.what}") from None
    except ValueError as exc:
        raise DataError(
            where, f"pose-grouped cross-validation of the model: {' '.join(str(exc).split())[:200]}"
        ) from None
    if cv is not None:
        check_finite(where, "the cross-validated RMSE", cv.rmse, names=[f"tau{i + 1}" for i in range(len(cv.rmse))])
    return cv


def _learned(args):
    from pathlib import Path

    from ..learn.data import read_data
    from ..learn.persist import ModelFileError, load_model, read_model_document

    doc = read_model_document(args.model)
    robot = doc.get("robot") if isinstance(doc, dict) else None  # a base-mode model needs its robot derived first
    model = None
    path = args.robot or (robot.get("source") if isinstance(robot, dict) else None)
    if path:
        if not args.robot and not Path(path).exists():
            raise ModelFileError(args.model, f"the recorded robot {path} is not found: give it with --robot")
        model, _ = _learn_robot(path)
    lm = load_model(args.model, model=model, document=doc)
    if model is not None:  # a model learned from q1..qN columns takes the robot's joints by position
        from dataclasses import replace

        from ..learn.data import robot_joint_names

        lm = replace(lm, joint_names=robot_joint_names(lm.joint_names, model.joint_names, args.model))
    if args.command == "predict":
        from ..learn.data import read_configurations

        meas = read_configurations(args.data, joint_names=lm.joint_names, model=model)
    else:
        meas = read_data(args.data, model=model)
    if meas.Q.shape[1] != len(lm.joint_names):
        raise ModelFileError(args.data, f"{meas.Q.shape[1]} joints in the data, the model has {len(lm.joint_names)}")
    return lm, meas


def cmd_predict(args) -> int:
    from ..io.files import write_file

    import numpy as np

    from ..learn.data import predict_finite

    lm, meas = _learned(args)
    tau = predict_finite(lm, meas)
    est = lm.estimator
    header = ",".join(f"tau{i + 1}" for i in range(tau.shape[1]))
    if hasattr(est, "inside") and hasattr(est, "poses_"):  # the structured learner's trust region: a column and a count
        inside = est.inside(meas.Q)
        header += ",inside"
        rows = [",".join(f"{v:.10g}" for v in row) + f",{int(k)}" for row, k in zip(tau, inside)]
        out = int(np.sum(~inside))
        if out:
            print(
                f"gravsym: {out} of {len(inside)} rows outside the training region (inside = 0): the prediction there is "
                "an extrapolation",
                file=sys.stderr,
            )
    else:
        rows = [",".join(f"{v:.10g}" for v in row) for row in tau]
    text = header + "\n" + "".join(r + "\n" for r in rows)
    if args.output:
        print(f"wrote {write_file(args.output, text)}: {len(tau)} rows")
    else:
        sys.stdout.write(text)
    return 0


def cmd_evaluate(args) -> int:
    lm, meas = _learned(args)
    rmse, r2, all_rmse, all_r2 = _metrics(args.data, meas, lm, "the predicted torque")
    if args.json:
        print_json(
            {
                "model": lm.name,
                "data": str(args.data),
                "rows": len(meas.Q),
                "joints": [{"name": n, "rmse": float(a), "r2": float(b)} for n, a, b in zip(lm.joint_names, rmse, r2)],
                "overall": {"rmse": float(all_rmse), "r2": float(all_r2)},
            }
        )
        return 0
    print(
        f"model '{lm.name}' of {args.model} on {len(meas.Q)} rows of {args.data}: its prediction against these rows' torques"
        f" (the data's units){_training_note(args.data, meas, lm)}"
    )
    print(f"{'joint':<12} {'RMSE':>11} {'R2':>9}")
    for n, a, b in zip(lm.joint_names, rmse, r2):
        print(f"{n:<12} {a:>11.4g} {_r2(b, '>9.4f')}")
    print(f"{'overall':<12} {all_rmse:>11.4g} {_r2(all_r2, '>9.4f')}")
    return 0


def _training_note(data, meas, lm) -> str:
    """What an evaluation on the model's own training file measures: a training error, with
    the model file's pose-grouped cross-validated RMSE per joint beside it where it has one."""
    from pathlib import Path

    if not (lm.data and Path(str(data)).name == lm.data and len(meas.Q) == lm.rows):
        return ""
    ch = getattr(lm.estimator, "choice_", None) or {}
    cv = ch.get("cv_rmse") if ch.get("folds") else None
    note = "; these look like the rows it was learned from (same file name and row count): a training error, not its accuracy"
    if cv:
        note += (
            " (its pose-grouped cross-validated RMSE per joint, from the model file: "
            + ", ".join(f"{n} {v:.4g}" for n, v in zip(lm.joint_names, cv))
            + ")"
        )
    return note


def _metrics(where, meas, lm, what):
    """:func:`gravsym.learn.persist.metrics` of ``lm`` on ``meas``; a prediction or an RMSE that
    is not finite is refused (one line naming it), never printed or written."""
    from ..learn.data import check_finite, predict_finite
    from ..learn.persist import metrics

    p = predict_finite(lm, meas, what=what)
    rmse, r2, all_rmse, all_r2 = metrics(meas.tau, p)
    check_finite(where, "the RMSE", rmse, names=[f"tau{i + 1}" for i in range(len(rmse))])
    return rmse, r2, all_rmse, all_r2


def _r2(v: float, spec: str) -> str:
    """R2 formatted, or ``-`` where it is undefined (a torque that does not vary)."""
    import math

    if math.isfinite(v):
        return format(v, spec)
    width = "".join(ch for ch in spec.split(".")[0] if ch.isdigit())
    return format("-", f">{width}" if width else "")


def cmd_compare(args) -> int:
    from pathlib import Path

    import numpy as np

    from ..io.files import write_file
    from ..experiments.compare import csv_text, markdown, region_holdout, table2, table3, table3_estimator
    from ..learn.data import check_finite, check_learnable, check_rows, read_data
    from ..learn.structured import StructuredGravity, joint_kinds
    from ..errors import DataError

    model = d = None
    if args.robot:
        model, d = _learn_robot(args.robot)
    meas = read_data(args.data, model=model)
    check_rows(meas, "compare", minimum=40)
    X = meas.points if meas.points is not None else meas.Q
    structured = regions = None
    if model is not None:
        kinds = joint_kinds(d)
        makers = {
            "structured": lambda: StructuredGravity(model=model),
            "structured_energy": lambda: StructuredGravity(kinds=kinds),
        }
        try:
            check_learnable(args.data, kinds, len(meas.Q))
        except DataError as exc:  # the robot's own learner still runs
            del makers["structured_energy"]
            print(f"structured energy model left out: {exc.what}")
        structured = (meas.Q, makers)
    try:
        with np.errstate(all="ignore"):  # an overflow is refused below, by name, not warned about
            t2 = table2(X, meas.tau, n_estimators=args.n_estimators)
            t3 = table3(X, meas.tau, n_estimators=args.n_estimators, memory=not args.no_memory, structured=structured)
            if model is not None and meas.points is not None:
                regions = region_holdout(
                    meas.points,
                    meas.Q,
                    meas.tau,
                    makers={
                        **{n: (f, True) for n, f in makers.items()},
                        "extra_trees": (lambda: table3_estimator("extra_trees", n_estimators=args.n_estimators), False),
                    },
                )
    except ValueError as exc:  # scikit-learn's input checks (sums that overflow, values beyond float32 for trees)
        raise DataError(
            args.data, f"cannot compare the models on these data: {' '.join(str(exc).split())[:200]}"
        ) from None
    check_finite(args.data, "the Table II R2", [r for _, r in t2], names=[f"{s * 100:.0f}% training" for s, _ in t2])
    check_finite(args.data, "the Table III MSE", [r.mse for r in t3], names=[r.name for r in t3])
    check_finite(args.data, "the Table III R2", [r.r2 for r in t3], names=[r.name for r in t3])
    used = [r for r in regions or () if not r.note]
    check_finite(
        args.data,
        "the region hold-out RMSE",
        [v for r in used for v in (r.rmse_in, r.rmse_out)],
        names=[f"{r.model} [{r.split}]" for r in used for _ in (0, 1)],
    )
    print(markdown(t2, t3, regions), end="")
    out = args.output or str(Path(args.data).with_suffix("")) + "_compare.csv"
    print(f"wrote {write_file(out, csv_text(t2, t3, regions))}")
    return 0


def gravity_vector_any(s: str) -> tuple[float, float, float]:
    """``X,Y,Z``: three finite decimal numbers (m), each at most 1e6 in magnitude."""
    import re

    parts = [p.strip() for p in s.split(",")]
    num = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
    if len(parts) != 3 or not all(num.fullmatch(p) and math.isfinite(float(p)) and abs(float(p)) <= 1e6 for p in parts):
        raise argparse.ArgumentTypeError(f"expected X,Y,Z, three decimal numbers in m (at most 1e6), got {s[:60]!r}")
    return tuple(float(p) for p in parts)


MAX_SUPPORT_LEVELS = 11
"""Most ``--support`` levels of one run (each holds every posture again: 0, 0.1, ..., 1)."""


def support_levels(text: str) -> tuple[float, ...]:
    """``--support``: comma-separated support levels in [0, 1], distinct, at most
    :data:`MAX_SUPPORT_LEVELS`; returned in ascending order."""
    import re

    parts = [p.strip() for p in text.split(",")]
    num = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
    if not all(num.fullmatch(p) and len(p) <= 40 for p in parts):
        raise argparse.ArgumentTypeError(f"expected support levels S,... in [0, 1], got {text[:60]!r}")
    levels = [float(p) for p in parts]
    bad = [p for p, v in zip(parts, levels) if not 0.0 <= v <= 1.0]
    if bad:
        raise argparse.ArgumentTypeError(f"support level {bad[0][:40]} is outside [0, 1] (0: none, 1: the whole arm)")
    if len({f"{v:g}" for v in levels}) != len(levels):
        raise argparse.ArgumentTypeError(f"a support level given twice in {text[:60]!r}")
    if len(levels) > MAX_SUPPORT_LEVELS:
        raise argparse.ArgumentTypeError(f"{len(levels)} support levels; at most {MAX_SUPPORT_LEVELS}")
    return tuple(sorted(levels))


def _validate_description(path, args, *, gravity=None):
    """A description of ``validate`` with the robot options: ``--fix-base``, ``--allow-massless``,
    ``--gravity``/``--mount`` (or ``gravity``, the root-frame vector of the compensator's robot,
    for the plant), its numeric variant if symbolic, then the ``--base``/``--tip`` sub-chain.
    Returns ``(description, the description before the sub-chain)``."""
    from dataclasses import replace

    from ..io import load
    from ..measure.identify import numeric_variant

    kw = {"fix_base": args.fix_base, "allow_massless": args.allow_massless}
    if gravity is None:
        kw.update(gravity=args.gravity, mount=args.mount)
    d = load(path, **kw)
    alt = numeric_variant(d)
    if alt is not d:
        d = load(alt.source, **kw)
    if gravity is not None:
        d = replace(d, gravity=tuple(gravity))
    full = d
    if args.base is not None or args.tip is not None:
        from ..derivation.subchain import subchain

        d = subchain(d, base=args.base, tip=args.tip)
    return d, full


ROBOT_OPTIONS = (
    "plant",
    "payload",
    "payload_mass",
    "gravity",
    "mount",
    "base",
    "tip",
    "arm",
    "support",
    "arm_values",
    "arm_scale",
    "arm_estimate",
)


def cmd_validate(args) -> int:
    from ..io.files import write
    from ..experiments.validate import counts_table, figure6, figure7, run_validation
    from ..experiments.virtual import HOMEREHAB_UNMODELLED

    if args.engine == "mujoco":
        return validate_engine(args)
    given = [o for o in ROBOT_OPTIONS if getattr(args, o) is not None] + (["fix_base"] if args.fix_base else [])
    if given:
        from ..errors import UnsupportedError

        raise UnsupportedError(
            "--" + given[0].replace("_", "-"),
            "an option of --engine mujoco only; the virtual device is the HomeRehab experiment as published",
        )
    model, d = _learn_robot(args.robot)
    if d.workspace is None or d.dof != 3:
        from ..errors import UnsupportedError

        raise UnsupportedError(
            d.source, "the hold-still validation is the HomeRehab experiment: a 3-joint robot with a [robot] workspace"
        )
    v = run_validation(
        model, unmodelled=HOMEREHAB_UNMODELLED if args.unmodelled else None, n_estimators=args.n_estimators
    )
    print(counts_table(v), end="")
    if args.output:
        tag = "_unmodelled" if args.unmodelled else ""
        rows = ["model,held_inside,held_outside"] + [
            f"{n},{int(v.held(n)[~v.outside].sum())},{int(v.held(n)[v.outside].sum())}" for n in v.predicted
        ]
        files = {
            f"validation{tag}.csv": "\n".join(rows) + "\n",
            f"fig6{tag}.png": figure6(v),
            f"fig7{tag}.png": figure7(v),
        }
        for p in write(args.output, files):
            print(f"wrote {p}")
    return 0


# -- validate --engine mujoco (gravsym.experiments.engine) ------------------------------------------


def add_engine_arguments(s) -> None:
    from ..experiments.engine import MAX_POSTURES

    g = s.add_argument_group(
        "physics engine (--engine mujoco; defaults scaled from the robot, see gravsym.experiments.engine)"
    )
    g.add_argument(
        "--engine",
        choices=["virtual", "mujoco"],
        default="virtual",
        help="who judges the hold (default virtual: the static band)",
    )
    g.add_argument(
        "--torque",
        choices=["header", "numpy", "none"],
        help="the compensator: the generated C header (default), the NumPy module, or none",
    )
    g.add_argument(
        "--real", choices=["double", "float"], default="double", help="real type of the header (default double)"
    )
    g.add_argument(
        "--beta", metavar="ESTIMATES", help="the header built with identified base parameters ('gravsym identify -o')"
    )
    g.add_argument("--learned", metavar="MODEL", help="a learned model ('gravsym learn -o') instead of the header")
    g.add_argument("--baseline", action="store_true", help="also run without compensation (friction alone)")
    g.add_argument(
        "--plant",
        metavar="DESCRIPTION",
        help="the robot MuJoCo plays (URDF, MJCF or table; its own masses, joints matched by name, "
        "ROBOT's gravity and sub-chain): default ROBOT itself",
    )
    g.add_argument(
        "--payload",
        metavar="LINK",
        help="a payload carried at LINK: lumped into the plant, its torque Y_p(q) [m, m c] added to the compensator",
    )
    g.add_argument(
        "--payload-mass",
        type=float_in(0, 1e6, above=True, unit="kg"),
        metavar="KG",
        help="the payload's mass, kg (with --payload)",
    )
    g.add_argument(
        "--payload-com",
        type=gravity_vector_any,
        metavar="CX,CY,CZ",
        default=(0.0, 0.0, 0.0),
        help="the payload's centre of mass in LINK's frame, m (default 0,0,0)",
    )
    g.add_argument(
        "--arm",
        metavar="FILE",
        help="a user's arm (TOML, docs/arm.md) resting in the plant, and the compensator plus S times the table's "
        "arm torque for the file's nominal user, one run per --support level",
    )
    g.add_argument(
        "--support",
        type=support_levels,
        metavar="S,...",
        help="with --arm: the arm weight support levels, comma-separated in [0, 1] (default 0,0.5,1); "
        "exit 0 when the highest level holds every posture",
    )
    arm_user_args(g)  # the plant's user: --arm-values / --arm-scale (default the file's nominal user)
    g.add_argument(
        "--arm-estimate",
        metavar="ARM_JSON",
        help="with --arm: the compensator adds S times this identified arm ('gravsym identify --arm FILE -o'), "
        "not the table's",
    )
    g.add_argument(
        "--postures",
        metavar="N|CSV",
        help=f"N seeded postures inside the limits, 1..{MAX_POSTURES} (default 20), or a CSV "
        "of at most as many (q1..qN, joint names, or x,y,z)",
    )
    g.add_argument(
        "--seed", type=SEED, default=0, help="seed of the postures and of the sensor noise, 0..2^32-1 (default 0)"
    )
    g.add_argument(
        "--duration",
        type=float_in(0, 60, above=True, unit="s"),
        default=3.0,
        help="seconds on the model's torque alone, in (0, 60] (default 3)",
    )
    g.add_argument(
        "--hold",
        type=float_in(0, 60, unit="s"),
        default=0.5,
        help="seconds of PD hold before the switch, in [0, 60] (default 0.5)",
    )
    g.add_argument(
        "--rate", type=float_in(1, 1e5, unit="Hz"), default=1000.0, help="control rate, Hz, in [1, 1e5] (default 1000)"
    )
    g.add_argument(
        "--substeps",
        type=int_in(1, 100),
        default=1,
        help="engine steps per control period, 1..100 (default 1); "
        "postures x control periods x substeps (x 2 with --baseline) at most 1.5e6 engine steps, about a minute",
    )
    g.add_argument(
        "--friction",
        type=float_in(0, 100),
        default=0.05,
        help="static friction, fraction of each joint's holding-torque scale, at most 100 (default 0.05)",
    )
    g.add_argument(
        "--friction-torque",
        type=float_in(0, 1e9, unit="N m"),
        metavar="NM",
        help="static friction of every motor, N m (N) outright, at most 1e9",
    )
    g.add_argument(
        "--damping",
        type=float_in(0, 1e3),
        default=0.0,
        help="viscous damping, fraction of M_ii*omega, at most 1e3 (default 0)",
    )
    g.add_argument(
        "--armature",
        type=float_in(0, 1e3),
        default=0.1,
        help="rotor inertia, fraction of the joint's, at most 1e3 (default 0.1)",
    )
    g.add_argument(
        "--noise",
        type=float_in(0, 1e3),
        help="position sensor noise sigma, rad or m, at most 1e3 (default joint tolerance / 50)",
    )
    g.add_argument(
        "--ee-tol",
        type=float_in(0, 1e9, above=True, unit="mm"),
        metavar="MM",
        help="end-effector drift tolerance, mm, in (0, 1e9] (default 1%% of the reach)",
    )
    g.add_argument(
        "--joint-tol",
        type=float_in(0, 1e6, above=True),
        help="joint drift tolerance, rad or m, in (0, 1e6] (default ee tolerance / reach)",
    )
    f = s.add_argument_group(
        "encoder faults (--engine mujoco --fault KIND: the header's plain and checked calls side by side)"
    )
    f.add_argument(
        "--fault",
        choices=["nan", "spike", "stuck", "drift"],
        help="corrupt one joint's measured position after the switch: nan (a dropout), spike (an offset for a moment), "
        "stuck (the reading frozen), drift (a slow ramp)",
    )
    f.add_argument(
        "--fault-joint",
        metavar="J|NAME",
        help="the faulty encoder's joint, a number from 1 or a name "
        "(default: the joint carrying the largest gravity torque)",
    )
    f.add_argument(
        "--fault-at",
        type=float_in(0, 60, unit="s"),
        default=0.5,
        metavar="S",
        help="seconds after the switch to the model's torque when the fault starts, less than --duration (default 0.5)",
    )
    f.add_argument(
        "--fault-length",
        type=float_in(0, 60, above=True, unit="s"),
        default=0.02,
        metavar="S",
        help="seconds a nan dropout or a spike lasts, in (0, 60] (default 0.02); stuck and drift last to the end",
    )
    f.add_argument(
        "--fault-size",
        type=float_in(-1e6, 1e6),
        metavar="X",
        help="a spike's offset, rad or m (default 1000), or a drift's rate, rad/s or m/s (default 0.5 rad/s, 0.05 m/s)",
    )
    f.add_argument(
        "--drive",
        choices=["hold", "zero", "saturate"],
        default="hold",
        help="what the plant's drive does with a command that is not finite: keep its last command (default), "
        "apply zero, or saturate at minus its effort limit (a NaN converted to an integer set-point on x86 is "
        "the most negative integer)",
    )
    f.add_argument(
        "--fault-policy",
        choices=["zero", "hold", "clamp"],
        default="hold",
        help="what the checked call writes on a fault: zero, hold (the last good torque, kept by the loop) or "
        "clamp (the torque at q clamped into the limits); default hold",
    )


def _engine_options(args):
    from ..experiments.engine import EngineOptions

    return EngineOptions(
        friction=args.friction,
        friction_torque=args.friction_torque,
        damping=args.damping,
        armature=args.armature,
        rate=args.rate,
        substeps=args.substeps,
        hold=args.hold,
        duration=args.duration,
        noise=args.noise,
        ee_tol=None if args.ee_tol is None else args.ee_tol / 1000,
        joint_tol=args.joint_tol,
    )


def validate_engine(args) -> int:
    import numpy as np

    from ..derivation import derive
    from ..errors import UnsupportedError
    from ..io.files import write
    from ..experiments import engine

    if args.unmodelled:
        raise UnsupportedError(
            "--unmodelled", "the spring and cable are effects of the virtual device, not of the MuJoCo model"
        )
    if (args.payload is None) != (args.payload_mass is None):
        raise engine.EngineError(
            "--payload" if args.payload is None else "--payload-mass",
            "a payload is --payload LINK with --payload-mass KG (and --payload-com CX,CY,CZ, default 0,0,0)",
        )
    options = _engine_options(args)
    options.check()
    _check_arm_options(args)
    if args.fault:
        _refuse_with_fault(args)
    d, full = _validate_description(args.robot, args)
    model = derive(d)
    experiment = (
        d.workspace is not None
        and d.dof == 3
        and d.is_closed
        and not any(
            (
                args.torque,
                args.beta,
                args.learned,
                args.postures,
                args.baseline,
                args.plant,
                args.payload,
                args.fault,
                args.arm,
            )
        )
    )
    if experiment:  # the HomeRehab paper's 120 points, three models
        engine.check_budget(options, 120, 3)
        v = engine.homerehab_engine(model, options=options, seed=args.seed, n_estimators=args.n_estimators)
        print(engine.engine_counts_table(v), end="")
        results = list(v.results.values())
        points = v.points
        fault_ok = None
    else:
        results, points, fault_ok = _engine_runs(args, model, d, full, options, engine, np)
    for r in results:
        print(engine.summary(r))
    if args.output:
        files = {
            "engine_drift.csv": engine.drift_csv(results),
            "engine_drift.png": engine.drift_figure(results),
            "engine_map.png": engine.map_figure(results, points=points),
        }
        for p in write(args.output, files):
            print(f"wrote {p}")
    if fault_ok is not None:  # a fault run: the checked call's promise; an arm run: the highest support level held
        return 0 if fault_ok else 1
    return 0 if experiment or bool(results[0].held.all()) else 1


def _engine_runs(args, model, d, full, options, engine, np):
    from pathlib import Path

    from ..derivation import derive
    from ..learn.data import read_configurations

    levels = (args.support or ARM_SUPPORT) if args.arm else ()
    runs = max(len(levels), 1) + (1 if args.baseline else 0)
    if args.postures is None or (
        args.postures.isascii() and args.postures.isdigit()
    ):  # ASCII: int() reads other scripts' digits
        count = int(args.postures or 20)
        if not 1 <= count <= engine.MAX_POSTURES:
            raise engine.EngineError(
                "--postures", f"between 1 and {engine.MAX_POSTURES} postures, got {args.postures[:40]}"
            )
        engine.check_budget(options, count, runs)  # before any posture is drawn
        P = engine.sample_postures(model, count, np.random.default_rng(args.seed))
    else:
        P = read_configurations(args.postures, joint_names=d.joint_names, model=model).Q
        if not 1 <= len(P) <= engine.MAX_POSTURES:
            raise engine.EngineError(args.postures, f"between 1 and {engine.MAX_POSTURES} postures, got {len(P)}")
        engine.check_budget(options, len(P), runs)
    # the plant: DESCRIPTION (its own masses) or ROBOT itself, with ROBOT's gravity and sub-chain
    if args.plant:
        pd, _ = _validate_description(args.plant, args, gravity=full.gravity)
        perm = engine.joint_order(d, pd, args.plant)
    else:
        pd, perm = d, None
    from_source = True
    arm = None
    if args.arm:  # the true user's arm rests in the plant, passively (support 1: its whole weight)
        from ..derivation.arm import with_arm
        from ..io.arm import read_arm
        from .common import arm_user

        arm = read_arm(args.arm, d)
        user, table = arm_user(args, arm), arm.parameters()
        if args.arm_estimate:
            from ..measure.arm import read_arm_estimate

            table = read_arm_estimate(args.arm_estimate, arm)
        pd = with_arm(pd, read_arm(args.arm, pd) if args.plant else arm, user, 1.0)
        from_source = False
    if args.payload:
        pd = engine.with_payload(pd, args.payload, args.payload_mass, args.payload_com)
        from_source = False  # the payload is in the description, not in its file
    plant = derive(pd) if (args.plant or args.payload or args.arm) else model
    # the compensator, named by what it is (a verdict belongs to what was run)
    form = args.torque or "header"
    m = model
    if args.learned:
        from ..learn.persist import load_model

        from dataclasses import replace

        from ..learn.data import robot_joint_names

        lm = load_model(args.learned, model=model)
        lm = replace(
            lm, joint_names=robot_joint_names(lm.joint_names, d.joint_names, args.learned)
        )  # q1..qN: by position
        source, label = engine.learned_torque(lm, d), f"learned {lm.name} from {Path(args.learned).name}"
    elif form == "none":
        source, label = engine.zero_torque(model), "none"
    else:
        m = model
        what = f"nominal ({args.robot})"
        if args.beta:
            from ..measure.estimates import read_estimates
            from ..measure.identify import with_base_values

            beta = read_estimates(args.beta, model)
            nominal = (
                np.array([float(b) for b in model.base.beta])
                if all(getattr(b, "is_number", True) for b in model.base.beta)
                else None
            )
            m = with_base_values(model, beta)
            what = f"identified from {Path(args.beta).name}"
            if nominal is not None and np.allclose(
                beta, nominal, rtol=1e-9, atol=1e-12 * max(float(np.abs(nominal).max()), 1e-300)
            ):
                what += f" (= the nominal values of {args.robot})"
        if arm is not None and form == "header":  # the header's own gravity_arm(q, arm, s, tau)
            source = engine.header_arm_torque(m, arm, table, levels[0], real=args.real)
        else:
            source = engine.header_torque(m, real=args.real) if form == "header" else engine.numpy_torque(m)
        label = f"{what} {form}" + (" float" if form == "header" and args.real == "float" else "")
    sources = [source]  # one per support level with --arm
    if arm is not None:
        if not hasattr(source, "at"):  # numpy or a learned model: the arm torque compiled for NumPy
            source = engine.arm_torque_numpy(source, model, arm, table, levels[0])
        sources = [source.at(s) for s in levels]
    if args.payload and form != "none":
        sources = [
            engine.payload_torque(src, model, args.payload, args.payload_mass, args.payload_com) for src in sources
        ]
        label += f" + payload {args.payload_mass:g} kg at {args.payload}"
    label = label.replace(",", ";")  # the drift CSV's model column
    labels = [f"{label}; support {s:g}" for s in levels] if arm is not None else [label]
    robot = engine.engine_robot(plant, P if perm is None else P[:, perm], options=options, from_source=from_source)
    Pp = P if perm is None else P[:, perm]
    fault = None
    if args.fault:
        fault, checked = _fault(args, d, pd, perm, m, robot, options, engine, np)
        runs = [
            (f"{label}; plain call", engine.reordered(source, perm)),
            (f"{label}; checked call ({args.fault_policy})", engine.reordered(checked, perm)),
        ]
    else:
        runs = [(lab, engine.reordered(src, perm)) for lab, src in zip(labels, sources)] + (
            [("none", engine.zero_torque(plant))] if args.baseline else []
        )
    results = [
        engine.hold_still(
            robot,
            src,
            Pp,
            options=options,
            rng=np.random.default_rng(args.seed + 1),
            label=lab,
            fault=fault,
            drive=args.drive,
        )
        for lab, src in runs
    ]
    r = results[0]
    sub = f", sub-chain {d.chain.base} -> {d.chain.tip}" if d.chain is not None else ""
    pay = f", carrying {args.payload_mass:g} kg at {args.payload}" if args.payload else ""
    if arm is not None:
        pay += ", with the user's arm resting in it"
    g = ", ".join(f"{float(v):.4g}" for v in full.gravity)
    if args.plant:
        print(
            f"plant: {args.plant} ({pd.name}; its own masses, not the compensator's model{sub}{pay}; gravity {g} m/s^2 of {args.robot})"
        )
    else:
        print(
            f"plant: {args.robot} itself (no --plant: the compensator's own description{sub}{pay}; gravity {g} m/s^2)"
        )
    print(
        f"compensator: {label}"
        + (
            (" + s x the identified arm's torque" if args.arm_estimate else " + s x the table's arm torque")
            if arm is not None
            else ""
        )
    )
    if arm is not None:
        _print_arm(args, arm, user, table, form)
    print(
        f"{pd.name} on MuJoCo: {len(P)} postures, {options.hold:g} s PD then {options.duration:g} s on the model's torque at "
        f"{options.rate:g} Hz; static friction {', '.join(f'{v:.3g}' for v in robot.friction)}"
    )
    if arm is not None:  # one run per support level, the same postures and seed
        return results, None, _print_support(levels, results[: len(levels)])
    print(f"{'posture':>7} {'held':>5} {'tip drift (mm)':>15} {'joint drift (max)':>18}")
    for k in range(len(P)):
        print(
            f"{k + 1:>7} {'yes' if r.held[k] else 'NO':>5} {1000 * r.ee_drift[k]:>15.4g} {r.joint_drift[k].max():>18.4g}"
        )
    ok = None  # with a fault: whether the checked call kept its promise
    if fault is not None:
        jn = pd.independent_joints[fault.joint]
        print(
            f"fault: {fault.describe(jn.name, jn.kind.is_revolute)}; after it, per posture "
            f"(the drive saturates at the description's effort and, given a command that is not finite, "
            f"{ {'hold': 'keeps its last command', 'zero': 'applies zero', 'saturate': 'saturates at minus its effort'}[args.drive] }):"
        )
        print(
            engine.fault_table(
                results[0], results[1], bits=checked.bits, names=("plain", f"checked ({args.fault_policy})")
            ),
            end="",
        )
        c = results[1]
        bound = checked.tau_max if perm is None else checked.tau_max[perm]  # the plant's joint order, as the runs'
        ok = not c.nonfinite.any() and bool(np.all(c.peak_torques <= bound * (1 + 1e-12)))
        print(
            f"checked call: every torque finite and within TAU_MAX: {'yes' if ok else 'NO'}; plain call: "
            f"{int(results[0].nonfinite.sum())} of {len(P)} postures commanded a torque that was not finite, "
            f"largest finite |tau| {results[0].peak_torque[~results[0].nonfinite].max(initial=0.0):.4g} against the checked "
            f"{c.peak_torque.max():.4g} N m; largest tip speed {results[0].peak_speed.max():.4g} against {c.peak_speed.max():.4g} m/s"
        )
    return results, None, ok


ARM_SUPPORT = (0.0, 0.5, 1.0)
"""``--support``'s default with ``--arm``: none, half, the whole arm."""


def _check_arm_options(args) -> None:
    """``--arm``'s companions: ``--support``, ``--arm-values`` / ``--arm-scale`` only with it;
    a compensator to add the arm's torque to (not ``--torque none``)."""
    from ..errors import OptionError
    from .common import arm_user

    if args.arm is None:
        if args.support is not None:
            raise OptionError("--support", "the arm weight support level: give the user's arm with --arm FILE")
        arm_user(args, None)  # --arm-values / --arm-scale without --arm: refused by name
        if args.arm_estimate is not None:
            raise OptionError("--arm-estimate", "an identified arm: give the user's arm file with --arm FILE")
        return
    if args.torque == "none":
        raise OptionError(
            "--torque",
            "none with --arm: no compensator for the arm's torque to be added to "
            "(--baseline adds the run without compensation)",
        )


def _print_arm(args, arm, user, table, form) -> None:
    """Which user the plant carries and which arm the compensator adds."""
    from pathlib import Path

    def mass(v):
        return sum(v[0::3])

    who = (
        f"the --arm-values user ({', '.join(f'{n} {m:.4g} kg' for n, m in zip(arm.names, user[0::3]))})"
        if args.arm_values is not None
        else f"the table's user x {args.arm_scale:g} in every segment mass (--arm-scale)"
        if args.arm_scale is not None
        else "the table's user (the file's nominal user)"
    )
    how = "the header's gs_gravity_arm(q, arm, s, tau)" if form == "header" else "arm_torque compiled for NumPy"
    print(f"plant's arm: {who}, arm {mass(user):.4g} kg, resting in the device ({Path(args.arm).name})")
    if args.arm_estimate:
        print(
            f"compensator's arm: s x the identified arm of {Path(args.arm_estimate).name} "
            f"(arm {mass(table):.4g} kg), through {how}"
        )
        return
    print(
        f"compensator's arm: s x the table's arm for the file's nominal user ({arm.body_mass:g} kg body mass, "
        f"arm {mass(table):.4g} kg; {arm.citation}), through {how}"
    )


def _print_support(levels, results) -> bool:
    """The per-posture table (held and tip drift per support level) and one line per level;
    whether the highest level held every posture (the exit code's verdict)."""
    width = 18
    print(f"{'posture':>7}" + "".join(f"{f'support {s:g}':>{width}}" for s in levels) + "   (held, tip drift mm)")
    for k in range(len(results[0].held)):
        cells = [f"{'yes' if r.held[k] else 'NO':>3} {1000 * r.ee_drift[k]:>10.4g}" for r in results]
        print(f"{k + 1:>7}" + "".join(f"{c:>{width}}" for c in cells))
    for s, r in zip(levels, results):
        print(
            f"support {s:g}: held {int(r.held.sum())} of {len(r.held)}, largest tip drift {1000 * r.ee_drift.max():.4g} mm"
        )
    return bool(results[-1].held.all())  # levels ascending: the last is the highest


def _refuse_with_fault(args) -> None:
    """``--fault`` compares the header's plain and checked calls: the options it cannot take."""
    from ..errors import UnsupportedError

    for opt, given in (
        ("--learned", args.learned),
        ("--torque", args.torque not in (None, "header")),
        ("--baseline", args.baseline),
        ("--payload", args.payload),
        ("--arm", args.arm),
    ):
        if given:
            raise UnsupportedError(
                opt,
                "not with --fault: the fault run compares the header's plain and checked calls "
                "(gravity or --beta) side by side",
            )


def _fault(args, d, pd, perm, m, robot, options, engine, np):
    """``validate --fault``: the :class:`~gravsym.experiments.engine.Fault` (its joint in the plant's
    order) and the header's checked call of the compensator ``m``."""
    names = list(pd.joint_names)
    if args.fault_joint is None:
        j = int(np.argmax(robot.gravity_scale))
    elif args.fault_joint.isascii() and args.fault_joint.isdigit():
        j = int(args.fault_joint) - 1
        if not 0 <= j < len(names):
            raise engine.EngineError(
                "--fault-joint", f"joint {args.fault_joint[:20]} of {len(names)} (a number from 1, or a name)"
            )
        if perm is not None:  # numbered in ROBOT's order, like --postures' columns
            j = int(perm[j])
    elif args.fault_joint in names:
        j = names.index(args.fault_joint)
    else:
        raise engine.EngineError("--fault-joint", f"no joint {args.fault_joint[:60]!r} (joints: {', '.join(names)})")
    fault = engine.Fault(args.fault, j, at=args.fault_at, length=args.fault_length, size=args.fault_size)
    fault.check(len(names), options)
    checked = engine.checked_header_torque(m, policy=args.fault_policy, real=args.real)
    return fault, checked


COMMANDS = {
    "learn": cmd_learn,
    "predict": cmd_predict,
    "evaluate": cmd_evaluate,
    "compare": cmd_compare,
    "validate": cmd_validate,
}
