"""Learned models in files that are safe to load (no pickle of untrusted data).

A model file is JSON:

``format`` (``"gravsym-learned-model"``), ``version`` (:data:`FORMAT_VERSION`; a newer one is
refused), ``model`` (a name of :data:`gravsym.learn.compare.MODEL_NAMES`), ``inputs``
(``"xyz"``: the tool point, through the robot's inverse kinematics, or ``"joints"``),
``robot`` (``name``, ``source``, ``sha256`` of its description, or null), ``joint_names``,
the training ``data`` file name and ``rows``, and ``estimator``:

* the structured learner in plain JSON (``mode`` ``"energy"``: joint ``kinds``, ``terms`` as
  factor codes, ``coef``; ``mode`` ``"base"``: the base parameters' ``names`` and ``coef``, the
  regressor is re-derived from the robot, whose hash must match), its residual trees if any
  as below;
* the linear models (:data:`LINEAR`) as their coefficients and intercepts;
* any other scikit-learn estimator as ``skops`` bytes (base64). Loading lists its types first and
  refuses any type outside scikit-learn's own (``sklearn.*``) and skops' default safe set.
"""

from __future__ import annotations

import base64
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..io.files import read_json
from ..version import __version__
from ..measure.identify import DataError

__all__ = ["LearnedModel", "save_model", "model_json", "load_model", "FORMAT", "FORMAT_VERSION", "ModelFileError"]

FORMAT = "gravsym-learned-model"
FORMAT_VERSION = 1
MAX_FILE_BYTES = 512 * 1024 * 1024
LINEAR = ("linear", "ridge", "lasso")
"""Table III models stored in plain JSON (coefficients and intercepts)."""


class ModelFileError(DataError):
    """A model file that cannot be loaded (format, version, robot, types)."""


@dataclass(frozen=True)
class LearnedModel:
    """A fitted estimator with what it needs to be used again.

    ``predict(Q, points)`` returns the holding torques ``tau_g = dV/dq`` (M, N) in N m; it
    takes the configurations ``Q`` (structured learner, or ``inputs == "joints"``) or the
    Cartesian points (``inputs == "xyz"``, scikit-learn estimators).
    """

    name: str
    estimator: object
    inputs: str
    joint_names: tuple[str, ...]
    robot: dict | None = None
    data: str = ""
    rows: int = 0

    def features(self, Q, points):
        if self.name == "structured" or self.inputs == "joints":
            return Q
        if points is None:
            raise DataError(self.data or "model", "the model takes x, y, z columns, the data has joint columns")
        return points

    def predict(self, Q, points=None) -> np.ndarray:
        p = np.asarray(self.estimator.predict(self.features(Q, points)), dtype=float)
        return p.reshape(len(p), -1)


def _skops_dump(est) -> str:
    import skops.io as sio

    return base64.b64encode(sio.dumps(est)).decode("ascii")


def _skops_load(text: str, where: str):
    import skops.io as sio

    try:
        data = base64.b64decode(text.encode("ascii"), validate=True)
        untrusted = sio.get_untrusted_types(data=data)
    except Exception as exc:  # skops raises many kinds on a corrupt archive
        raise ModelFileError(where, f"estimator: not a skops archive ({type(exc).__name__})") from None
    bad = [t for t in untrusted if not t.startswith("sklearn.")]
    if bad:
        raise ModelFileError(where, f"estimator: refusing to load types outside scikit-learn: {', '.join(bad[:5])}")
    try:
        return sio.loads(data, trusted=untrusted)
    except Exception as exc:
        raise ModelFileError(where, f"estimator: cannot load ({type(exc).__name__}: {exc})") from None


def model_json(lm: LearnedModel) -> str:
    """The model file's text (see the module notes)."""
    from .structured import StructuredGravity

    est = lm.estimator
    if isinstance(est, StructuredGravity):
        e = {"kind": "structured", "mode": "base" if est.model is not None else "energy", "kinds": est.kinds_,
             "names": list(est.names_), "coef": [float(c) for c in est.coef_], "terms": [list(t) for t in est.terms_],
             "params": {k: v for k, v in est.get_params().items() if k not in ("model",)},
             "residual": None if est.residual_ is None else _skops_dump(est.residual_),
             "residual_scale": float(est.residual_scale_), "choice": est.choice_,
             "trust": {"lo": [float(v) for v in est.lo_], "hi": [float(v) for v in est.hi_], "radius": float(est.radius_),
                       "poses": np.asarray(est.poses_, float).tolist()}}
    elif lm.name in LINEAR:
        e = {"kind": "linear", "coef": np.asarray(est.coef_, float).tolist(), "intercept": np.atleast_1d(est.intercept_).astype(float).tolist()}
    else:
        e = {"kind": "sklearn", "skops": _skops_dump(est)}
    doc = {"format": FORMAT, "version": FORMAT_VERSION, "generated_by": f"gravsym {__version__}", "model": lm.name,
           "inputs": lm.inputs, "robot": lm.robot, "joint_names": list(lm.joint_names), "data": lm.data, "rows": lm.rows,
           "estimator": e}
    return json.dumps(doc, indent=1) + "\n"


def save_model(lm: LearnedModel, path) -> Path:
    """Write the model file atomically."""
    from ..io.files import write_file

    return write_file(path, model_json(lm))


def read_model_document(path) -> dict:
    """The JSON document of a model file, read strictly and within :data:`MAX_FILE_BYTES`
    (not yet checked as a model: :func:`load_model` does that).

    Raises
    ------
    ModelFileError
        No such file, not UTF-8, not JSON or over a bound.
    """
    try:
        return read_json(path, max_bytes=MAX_FILE_BYTES)
    except FileNotFoundError:
        raise ModelFileError(str(path), "no such file") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ModelFileError(str(path), f"not a gravsym model file ({type(exc).__name__}: {str(exc)[:200]})") from None


def load_model(path, *, model=None, document: dict | None = None) -> LearnedModel:
    """Read a model file. ``model`` (a :class:`~gravsym.derivation.GravityModel`) is needed
    for a base-mode structured model; its description must be the recorded robot.
    ``document``: the file's JSON if the caller has read it already
    (:func:`read_model_document`), so that the file is read once.

    Raises
    ------
    ModelFileError
        Not a model file, a newer format, malformed fields, a robot that is not the recorded
        one, or estimator types outside scikit-learn.
    """
    from .compare import MODEL_NAMES
    from .structured import StructuredGravity

    where = str(path)
    doc = read_model_document(path) if document is None else document
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ModelFileError(where, f"not a gravsym model file (no \"format\": \"{FORMAT}\")")
    v = doc.get("version")
    if not isinstance(v, int) or v < 1:
        raise ModelFileError(where, f"bad format version {v!r}")
    if v > FORMAT_VERSION:
        raise ModelFileError(where, f"format version {v} is newer than this gravsym reads ({FORMAT_VERSION}): upgrade gravsym")
    try:
        name = doc["model"]
        inputs = doc["inputs"]
        joints = tuple(str(n) for n in doc["joint_names"])
        robot = doc["robot"]
        e = doc["estimator"]
        if name not in MODEL_NAMES or inputs not in ("xyz", "joints") or not joints or (robot is not None and not isinstance(robot, dict)):
            raise ValueError("model, inputs, joint_names or robot")
        if model is not None and robot is not None:
            d = model.description
            if robot.get("sha256") != d.source_hash:
                raise ModelFileError(where, f"the model was learned for robot '{robot.get('name')}' (sha256 {str(robot.get('sha256'))[:12]}...), "
                                            f"not {d.name} ({d.source}, sha256 {d.source_hash[:12]}...)")
        if e["kind"] == "sklearn":
            est = _skops_load(e["skops"], where)
            if name == "structured":
                raise ValueError("structured model stored as sklearn")
        elif e["kind"] == "linear":
            from .compare import table3_estimator

            if name not in LINEAR:
                raise ValueError(f"model {name!r} stored as linear")
            coef = np.array(e["coef"], dtype=float)
            intercept = np.array(e["intercept"], dtype=float)
            if coef.ndim != 2 or intercept.shape != (coef.shape[0],) or not (np.all(np.isfinite(coef)) and np.all(np.isfinite(intercept))):
                raise ValueError("linear coefficients")
            est = table3_estimator(name)
            est.coef_, est.intercept_, est.n_features_in_ = coef, intercept, coef.shape[1]
        elif e["kind"] == "structured":
            params = {k: e["params"][k] for k in ("max_order", "threshold", "residual", "residual_estimators", "residual_min_leaf", "random_state")}
            params["cv"] = int(e["params"].get("cv", 5))
            pk, pj = e["params"].get("kinds"), e["params"].get("joint_names")
            if not (pk is None or isinstance(pk, str)) or not (pj is None or (isinstance(pj, list) and all(isinstance(n, str) for n in pj))):
                raise ValueError("params kinds or joint_names")
            params["joint_names"] = None if pj is None else tuple(pj)
            coef = np.array([float(c) for c in e["coef"]])
            if not np.all(np.isfinite(coef)):
                raise ValueError("non-finite coefficient")
            names = tuple(str(n) for n in e["names"])
            kinds = str(e["kinds"])
            if e["mode"] == "base":
                if model is None:
                    raise ModelFileError(where, "a structured model on a robot's base regressor: give the robot (--robot)")
                if robot is None:
                    raise ValueError("base mode without robot")
                if names != tuple(model.base.names):
                    raise ModelFileError(where, f"base parameters {list(names)} do not match the robot's {list(model.base.names)}")
                from .structured import compile_regressor

                est = StructuredGravity(model=model, **params)
                est.terms_ = []
                est.regressor_ = compile_regressor(model)
            elif e["mode"] == "energy":
                terms = [tuple(int(c) for c in t) for t in e["terms"]]
                if len(kinds) != len(joints) or set(kinds) - {"R", "P"}:
                    raise ValueError("kinds")
                for t in terms:
                    if len(t) != len(kinds) or any(not (0 <= c <= (3 if k == "R" else 1)) for c, k in zip(t, kinds)):
                        raise ValueError(f"term {t}")
                if len(terms) != len(coef):
                    raise ValueError("terms and coef lengths")
                est = StructuredGravity(kinds=pk, **params)
                est.terms_ = terms
            else:
                raise ValueError(f"mode {e['mode']!r}")
            if len(names) != len(coef):
                raise ValueError("names and coef lengths")
            est.coef_ = coef
            est.names_ = names
            est.kinds_ = kinds
            est.n_joints_ = est.n_features_in_ = len(joints)
            est.residual_ = None if e["residual"] is None else _skops_load(e["residual"], where)
            est.residual_scale_ = float(e.get("residual_scale", 1.0))
            if not (math.isfinite(est.residual_scale_) and est.residual_scale_ > 0):
                raise ValueError("residual_scale")
            choice = e.get("choice") or {}
            if not isinstance(choice, dict):
                raise ValueError("choice")
            est.choice_ = choice
            est.constant_joints_ = tuple(str(n) for n in choice.get("constant_joints") or ())
            est.no_gravity_ = tuple(str(n) for n in choice.get("no_gravity") or ())
            noise = choice.get("noise")
            est.noise_ = None if noise is None else float(noise)
            trust = e.get("trust")
            if trust is not None:
                lo, hi = np.array(trust["lo"], float), np.array(trust["hi"], float)
                poses = np.array(trust["poses"], float).reshape(-1, len(joints))
                radius = float(trust["radius"])
                if lo.shape != (len(joints),) or hi.shape != lo.shape or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))
                                                                             and np.all(np.isfinite(poses)) and math.isfinite(radius)):
                    raise ValueError("trust region")
                est.lo_, est.hi_, est.poses_, est.radius_ = lo, hi, poses, radius
        else:
            raise ValueError(f"estimator kind {e['kind']!r}")
    except ModelFileError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as exc:
        raise ModelFileError(where, f"malformed model file ({type(exc).__name__}: {exc})") from None
    return LearnedModel(name, est, inputs, joints, robot, str(doc.get("data", "")), int(doc.get("rows", 0)))


def metrics(tau, predicted) -> tuple[np.ndarray, np.ndarray, float, float]:
    """RMSE (N m) and R2 per joint, and overall (RMSE over all values; R2 the mean over joints).
    Computed in units of each column's largest error, so torques near 1e308 do not overflow."""
    tau = np.asarray(tau, float)
    predicted = np.asarray(predicted, float)
    with np.errstate(over="ignore", invalid="ignore"):
        res = tau - predicted
    if not (np.all(np.isfinite(res)) and np.all(np.isfinite(tau))):
        raise DataError("metrics", "non-finite torque or prediction (overflow)")

    def rms(a, axis=None):
        m = np.max(np.abs(a), axis=axis, keepdims=True)
        m = np.where(m > 0, m, 1.0)
        out = m * np.sqrt(np.mean((a / m) ** 2, axis=axis, keepdims=True))
        return out.reshape(()) if axis is None else out.reshape(-1)

    rmse = rms(res, axis=0)
    top = np.max(np.abs(tau), axis=0)
    top = np.where(top > 0, top, 1.0)
    dev = rms(tau - top * np.mean(tau / top, axis=0), axis=0)
    r2 = np.array([1.0 - (float(rmse[i]) / float(dev[i])) ** 2 if dev[i] > 0 else math.nan for i in range(tau.shape[1])])
    return rmse, r2, float(rms(res)), float(np.nanmean(r2)) if np.isfinite(r2).any() else math.nan
