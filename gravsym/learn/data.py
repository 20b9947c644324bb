"""Measurement files for learning: :func:`gravsym.measure.identify.read_measurements` with or
without a derived model, and the checks a learner needs before it fits."""

from __future__ import annotations

import re
from types import SimpleNamespace

from ..measure.identify import DataError, Measurements, cell_value, read_csv, read_measurements

__all__ = ["read_data", "read_configurations", "check_rows", "MIN_ROWS", "fit_learner"]

MIN_ROWS = 10
"""Fewest measurement rows any learner accepts."""


def read_data(path, *, model=None, description=None) -> Measurements:
    """Read a measurement CSV: for ``model`` (a GravityModel: joint names, ``x, y, z``
    through its inverse kinematics), for a ``description`` that could not be derived
    (joint columns only), or, with neither, ``q1..qN`` and ``tau1..tauN``."""
    if model is not None:
        return read_measurements(path, model)
    if description is not None:
        shim = SimpleNamespace(description=description, dof=description.dof)
        header, col, _ = read_csv(path)
        if all(c in col for c in ("x", "y", "z")):
            raise DataError(str(path), f"x, y, z columns need the robot's inverse kinematics, which needs its derivation; "
                                       f"give joint columns ({', '.join(description.joint_names)} or q1..q{description.dof})")
        return read_measurements(path, shim)
    header, col, _ = read_csv(path)
    N = len([h for h in header if re.fullmatch(r"tau\d+", h)])
    if N == 0:
        raise DataError(str(path), f"header: no torque columns tau1..tauN; found {', '.join(header)}")
    if all(c in col for c in ("x", "y", "z")):
        raise DataError(str(path), "x, y, z columns need a robot (--robot) for its inverse kinematics")
    nq = len([h for h in header if re.fullmatch(r"q\d+", h)])
    if nq != N:
        raise DataError(str(path), f"header: {nq} joint columns q1..qN and {N} torque columns tau1..tauN; they must match")
    names = tuple(f"q{i + 1}" for i in range(N))
    shim = SimpleNamespace(description=SimpleNamespace(joint_names=names, source=str(path)), dof=N)
    return read_measurements(path, shim)


def read_configurations(path, *, joint_names, model=None) -> Measurements:
    """The configurations of a CSV that may have no torque columns (``gravsym predict``):
    ``x, y, z`` (through ``model``'s inverse kinematics), ``q1..qN`` or ``joint_names``.
    With torque columns this is :func:`read_data`; ``tau`` is then empty (M, 0) otherwise."""
    import numpy as np

    where = str(path)
    header, col, rows = read_csv(path)
    if any(re.fullmatch(r"tau\d+|tau_.+", h) for h in header):
        return read_data(path, model=model)
    N = len(joint_names)
    cart = all(c in col for c in ("x", "y", "z"))
    options = [["x", "y", "z"]] if cart else [[f"q{i + 1}" for i in range(N)], list(joint_names)]
    cols = next(([col[c] for c in o] for o in options if all(c in col for c in o)), None)
    if cols is None:
        raise DataError(where, f"header: missing configuration columns, expected {' or '.join('(' + ', '.join(o) + ')' for o in options)}; "
                               f"found {', '.join(header)}")
    if cart and model is None:
        raise DataError(where, "x, y, z columns need a robot (--robot) for its inverse kinematics")
    data = [[cell_value(where, r, header, row, c) for c in cols] for r, row in enumerate(rows, start=2)]
    if not data:
        raise DataError(where, "no data rows after the header")
    A = np.array(data)
    if cart:
        from ..measure.ik import inverse

        return Measurements(Q=inverse(model.description, A, where=where), tau=np.zeros((len(A), 0)), points=A, source=where)
    return Measurements(Q=A, tau=np.zeros((len(A), 0)), points=None, source=where)


def check_rows(meas: Measurements, name: str, *, minimum: int = MIN_ROWS) -> None:
    """Refuse data with fewer than ``minimum`` rows for the model ``name``."""
    if len(meas.Q) < minimum:
        raise DataError(meas.source, f"{len(meas.Q)} data rows: too few for model '{name}' (needs at least {minimum})")


def fit_learner(name: str, meas: Measurements, *, inputs: str, model=None, kinds=None, joint_names=None,
                residual: bool | None = None, n_estimators: int | None = None, threshold: float | None = None,
                max_order: int | None = None):
    """Fit the learner ``name`` (Table III or ``structured``) to ``meas``; returns the estimator.
    Structured learner: ``residual`` None (cross-validated), True or False; ``threshold`` (N m)
    and ``max_order`` None (cross-validated) or given."""
    from .compare import table3_estimator
    from .structured import StructuredGravity

    check_rows(meas, name)
    if name == "structured":
        est = StructuredGravity(model=model, kinds=kinds, joint_names=joint_names, threshold=threshold, max_order=max_order,
                                residual="auto" if residual is None else ("trees" if residual else None),
                                **({} if n_estimators is None else {"residual_estimators": n_estimators}))
        try:
            return est.fit(meas.Q, meas.tau)
        except DataError as exc:  # name the file
            raise DataError(meas.source, exc.what) from None
    X = meas.points if inputs == "xyz" else meas.Q
    if X is None:
        raise DataError(meas.source, "--inputs xyz needs x, y, z columns; the data has joint columns")
    return table3_estimator(name, n_estimators=n_estimators).fit(X, meas.tau)
