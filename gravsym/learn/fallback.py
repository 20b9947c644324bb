"""The automatic fallback of ``gravsym generate ROBOT --data DATA.csv``: when the description
cannot be derived (the check that failed is given as ``why``), learn the structured energy
model from the measured static torques and write the same outputs as a derived model (the
summary, the C header, the NumPy module), each marked as learned, with its accuracy; the code
holds the residual trees too (:mod:`gravsym.learn.export`).

Accuracy is that of the model written (fitted on all rows): its pose-grouped cross-validated
RMSE per joint (:func:`gravsym.learn.accuracy.shipped_cv`: every choice fixed, refitted on each
fold's training poses, no pose split across training and test), in the data's torque units,
with ``R2 = 1 - (RMSE / rms deviation)^2`` per joint from it. With ``max_trees``/``max_depth``
the code holds capped trees: the accuracy named is then the uncapped model's, and the cap's
cost is the one :mod:`gravsym.learn.export` prints.
The data are read as by ``gravsym learn`` (one bounded pass, :mod:`gravsym.learn.data`), the
energy library's size is checked before any fit, and a prediction, RMSE or coefficient that
is not finite is refused; an R2 that is undefined (a torque that does not vary) is ``null``
in the JSON summary and ``-`` in the Markdown one.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..version import __version__
from .data import check_finite, check_learnable, check_rows, read_data
from .structured import StructuredGravity, joint_kinds

__all__ = ["learn_fallback"]


def learn_fallback(description, data, *, why: str, real: str = "double", prefix: str | None = None,
                   max_trees: int | None = None, max_depth: int | None = None) -> tuple[dict[str, str], str]:
    """``({filename: text}, one-line accuracy)`` of the learned model of ``description``: the
    C header and the NumPy module hold the structured part and the residual trees
    (:mod:`gravsym.learn.export`), capped by ``max_trees``/``max_depth``."""
    from ..measure.identify import finite_json

    d = description
    where = str(data)
    meas = read_data(data, description=d)
    check_rows(meas, "structured")
    kinds = joint_kinds(d)
    check_learnable(where, kinds, len(meas.Q))
    taus = [f"tau{i + 1}" for i in range(d.dof)]
    make = lambda: StructuredGravity(kinds=kinds, joint_names=tuple(d.joint_names))  # noqa: E731
    est = _fit(make(), meas, slice(None))
    check_finite(where, "the learned coefficient", est.coef_, names=est.names_)
    rmse, r2, all_rmse, all_r2, folds = _cv(where, est, meas)
    check_finite(where, "the cross-validated RMSE", rmse, names=taus)
    gm = est.gravity_model(d)
    src = Path(str(data)).name
    what = "structured part + residual trees" if est.residual_ is not None else "structured part"
    capped = " uncapped" if (est.residual_ is not None and (max_trees is not None or max_depth is not None)) else ""
    acc = (f"pose-grouped cross-validated RMSE of this{capped} model ({what}; {folds}-fold, "
           f"{len(meas.Q)} rows, the data's torque units) {all_rmse:.4g}, R2 {_num(all_r2, '.4f')}")
    note = f"LEARNED from {src} ({acc}), not derived: {why}"
    from .export import learned_code

    files, residual = learned_code(est, d, real=real, prefix=prefix, note=note, max_trees=max_trees, max_depth=max_depth)
    acc = f"{acc}; {residual}"
    doc = {
        "generated_by": f"gravsym {__version__}", "robot": d.name, "source_sha256": d.source_hash, "learned": True,
        "why_not_derived": why, "data": src, "rows": len(meas.Q), "model": "structured energy model",
        "joint_names": list(d.joint_names), "sign_convention": "tau_g = dV/dq",
        "terms": [{"name": n, "coefficient": float(c)} for n, c in zip(est.names_, est.coef_)],
        "choice": est.choice_, "training_region": {"lo": [float(v) for v in est.lo_], "hi": [float(v) for v in est.hi_]},
        "cross_validation": {"kind": f"pose-grouped, this{capped} model ({what}), each fold refitted with its choices",
                             "rmse_per_joint": [float(v) for v in rmse], "r2_per_joint": [float(v) for v in r2],
                             "rmse": all_rmse, "r2": all_r2},
    }
    from ..codegen.c import default_prefix

    stem = default_prefix(gm)  # the name as in every generated file name: sanitised, within the 255-byte limit
    files[f"{stem}_model.json"] = json.dumps(finite_json(doc), indent=1, allow_nan=False) + "\n"
    md = [f"# {d.name}: LEARNED gravity model", "",
          f"Not derived: {why}", "",
          f"Learned by gravsym {__version__} from `{src}` ({len(meas.Q)} rows): the structured energy model "
          "V(q) = sum_k c_k phi_k(q), tau_g = dV/dq, over products of sin q_j, cos q_j (q_j for prismatic joints).", "",
          f"Accuracy, {acc}.", "", "| joint | cross-validated RMSE | R2 |", "| --- | --- | --- |"]
    md += [f"| {n} | {a:.4g} | {_num(b, '.4f')} |" for n, a, b in zip(d.joint_names, rmse, r2)]
    md += ["", "| term phi_k | c_k |", "| --- | --- |"] + [f"| {n} | {c:.8g} |" for n, c in zip(est.names_, est.coef_)]
    files[f"{stem}_model.md"] = "\n".join(md) + "\n"
    return files, acc


def _cv(where, est, meas):
    """``(rmse, r2, overall rmse, mean r2, folds)`` of ``est``'s pose-grouped cross-validation."""
    import numpy as np

    from ..measure.identify import DataError
    from .accuracy import shipped_cv

    try:
        cv = shipped_cv(est, meas.Q, meas.tau)
    except DataError as exc:
        raise DataError(where, f"pose-grouped cross-validation of the model: {exc.what}") from None
    if cv is None:
        raise DataError(where, "fewer than two distinct poses: the model's accuracy cannot be cross-validated")
    dev = np.sqrt(np.mean((meas.tau - meas.tau.mean(axis=0)) ** 2, axis=0))
    r2 = np.where(dev > 0, 1.0 - (cv.rmse / np.where(dev > 0, dev, 1.0)) ** 2, math.nan)
    return cv.rmse, r2, cv.overall, float(np.nanmean(r2)) if np.isfinite(r2).any() else math.nan, cv.folds


def _fit(est, meas, rows):
    """``est`` fitted to ``rows`` of ``meas``; the learner's refusals name the data file."""
    from ..measure.identify import DataError

    try:
        return est.fit(meas.Q[rows], meas.tau[rows])
    except DataError as exc:
        raise DataError(meas.source, exc.what) from None


def _num(v: float, spec: str) -> str:
    """``v`` formatted, ``-`` where it is undefined."""
    return format(v, spec) if math.isfinite(v) else "-"
