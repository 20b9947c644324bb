"""The minimal identifiable (base) parameter set and its exact grouping relations.

1. *Numeric rank test*: ``Y`` is evaluated at random configurations (random values for any
   geometric symbols) and stacked; a QR factorisation without pivoting tells, column by
   column in parameter order, whether a column adds a new direction
   (:math:`|R_{ii}| > \\epsilon \\lVert Y_i \\rVert`). Scanning in parameter order keeps the
   proximal parameters and groups distal ones into them, as in Khalil's grouping rules.
2. *Exact relations*: ``Y`` is evaluated exactly at rational points on the unit circle
   (:math:`\\sin q = 2t/(1+t^2)`, :math:`\\cos q = (1-t^2)/(1+t^2)`, ``t`` rational), geometric
   symbols kept, and :math:`Y_b C = Y_d` is solved in exact arithmetic (SymPy ``DomainMatrix``).

Then :math:`\\beta = K \\pi` with :math:`K = [E \\;|\\; C]` (columns permuted back), and
:math:`Y_b(q)\\,\\beta = Y(q)\\,\\pi = \\tau_g(q)`. The identity is proved by
:func:`gravsym.verify.prove_base`.
"""

from __future__ import annotations

import logging
from math import ceil

import numpy as np
import scipy.linalg
import sympy as sp
from sympy.polys.matrices import DomainMatrix

from .gravity import BaseParameters, GravityModel
from .numeric import compile_matrix, needed_definitions

log = logging.getLogger(__name__)

RANK_TOL = 1e-8
"""A column is dependent when less than this fraction of its norm lies outside the span of
the columns before it."""


def random_configurations(model: GravityModel, count: int, rng: np.random.Generator, *, within_limits: bool = False) -> np.ndarray:
    """``count x N`` configurations: revolute in [-pi, pi], prismatic in [-1, 1] m (or the limits)."""
    out = np.empty((count, model.dof))
    for i, j in enumerate(model.description.independent_joints):
        lo, hi = (-np.pi, np.pi) if j.kind.is_revolute else (-1.0, 1.0)
        if within_limits:
            if j.lower is not None:
                lo = max(lo, float(j.lower))
            if j.upper is not None:
                hi = min(hi, float(j.upper))
        out[:, i] = rng.uniform(lo, hi, count)
    return out


def numeric_rank_split(model: GravityModel, *, seed: int = 0):
    """``(base, dependent, zero)`` column indices of ``Y`` from a numeric rank test."""
    rng = np.random.default_rng(seed)
    geo = sorted(model.description.geometry_symbols(), key=lambda s: s.name)
    geo_vals = rng.uniform(0.3, 1.2, len(geo))
    P, N = model.Y.shape[1], model.dof
    count = max(12, 3 * ceil(P / max(N, 1)))
    f = compile_matrix(model.definitions, model.Y, model.q, geo)
    W = f(random_configurations(model, count, rng), geo_vals).reshape(count * N, P)
    norms = np.linalg.norm(W, axis=0)
    scale = norms.max() if norms.size and norms.max() > 0 else 1.0
    zero = [i for i in range(P) if norms[i] <= 1e-12 * scale]
    nz = [i for i in range(P) if i not in set(zero)]
    r = scipy.linalg.qr(W[:, nz], mode="r")[0]
    base, dep = [], []
    for k, i in enumerate(nz):
        (base if abs(r[k, k]) > RANK_TOL * norms[i] else dep).append(i)
    return base, dep, zero


def rational_point(rng: np.random.Generator, model: GravityModel) -> dict:
    """Exact values of the trigonometric symbols and prismatic coordinates at a random point.

    Each revolute coordinate gets :math:`\\sin q = 2t/(1+t^2)`, :math:`\\cos q = (1-t^2)/(1+t^2)`
    for a random rational ``t``. Returns ``{}`` when a joint's sine is of an expression other
    than ``+-q_i`` (a mimic with a multiplier or offset), which has no rational point.
    """
    values: dict[sp.Symbol, sp.Expr] = {}
    t = {}
    for qi, j in zip(model.q, model.description.independent_joints):
        r = sp.Rational(int(rng.integers(-97, 98)), int(rng.integers(1, 60)))
        if j.kind.is_revolute:
            t[qi] = r
        else:
            values[qi] = r
    for s, e in model.trig:
        arg = e.args[0]
        if arg not in t:
            return {}
        tt = t[arg]
        values[s] = 2 * tt / (1 + tt * tt) if e.func is sp.sin else (1 - tt * tt) / (1 + tt * tt)
    return values


def evaluate_exact(model: GravityModel, exprs, point: dict, *, expand: bool = False):
    """Evaluate ``exprs`` (in the model's definitions) exactly at ``point`` (trig symbols given)."""
    defs = needed_definitions(model.definitions, exprs)
    vals = dict(point)
    trig_syms = {s for s, _ in model.trig}
    for s, e in defs:
        if s in trig_syms:
            continue
        v = e.xreplace(vals)
        vals[s] = sp.expand(v) if expand else v
    return [sp.expand(sp.sympify(e).xreplace(vals)) if expand else sp.sympify(e).xreplace(vals) for e in exprs]


def base_parameters(model: GravityModel, *, seed: int = 0) -> BaseParameters:
    """Base parameters of ``model``: the columns kept, ``K`` and ``beta = K pi``.

    Notes
    -----
    .. math:: \\tau_g = Y(q)\\,\\pi = Y_b(q)\\,\\beta, \\qquad \\beta = K\\,\\pi
    """
    base, dep, zero = numeric_rank_split(model, seed=seed)
    P, N, B = model.Y.shape[1], model.dof, len(base)
    C, exact = _exact_coefficients(model, base, dep, seed=seed)
    if C is None:
        C, exact = _numeric_coefficients(model, base, dep, seed=seed), False
        log.warning("%s: grouping coefficients could not be made exact; using numeric values", model.description.source)
    K = sp.zeros(B, P)
    for b, i in enumerate(base):
        K[b, i] = 1
        for dcol, d in enumerate(dep):
            K[b, d] = C[b, dcol]
    pi = sp.Matrix(model.pi)
    beta = tuple(sp.expand(v) for v in K * pi) if P else ()
    names = []
    for b, i in enumerate(base):
        grouped = any(C[b, k] != 0 for k in range(len(dep)))
        names.append(model.parameter_names[i] + ("R" if grouped else ""))
    return BaseParameters(indices=tuple(base), names=tuple(names), K=sp.ImmutableMatrix(K), beta=beta, exact=exact)


def _exact_coefficients(model: GravityModel, base, dep, *, seed: int):
    """``C`` (B x D) with ``Y_b C = Y_d`` exactly, or ``None`` where exact arithmetic fails."""
    B, N = len(base), model.dof
    if not dep:
        return sp.zeros(B, 0), True
    rng = np.random.default_rng(seed + 1)
    geometric = bool(model.description.geometry_symbols())
    cols = list(base) + list(dep)
    rows_b, rows_d = [], []
    npts = max(2, ceil(B / max(N, 1)) + 2)
    for attempt in range(3):
        while len(rows_b) < npts * N:
            point = rational_point(rng, model)
            if not point:
                return None, False
            vals = evaluate_exact(model, [model.Y[r, c] for r in range(N) for c in cols], point, expand=geometric)
            for r in range(N):
                row = vals[r * len(cols):(r + 1) * len(cols)]
                rows_b.append(row[:B])
                rows_d.append(row[B:])
        AD = DomainMatrix.from_list_sympy(len(rows_b), B + len(dep), [rb + rd for rb, rd in zip(rows_b, rows_d)], extension=True)
        AD = AD.to_field()
        A, D = AD[:, :B], AD[:, B:]
        if A.rank() == B:
            break
        npts += 2
    else:
        return None, False
    At = A.transpose()
    try:
        X = (At * A).lu_solve(At * D)
    except Exception:  # noqa: BLE001 - singular over this domain
        return None, False
    if A * X != D:
        return None, False
    return sp.Matrix(X.to_Matrix()).applyfunc(sp.factor if geometric else (lambda v: v)), True


def _numeric_coefficients(model: GravityModel, base, dep, *, seed: int):
    rng = np.random.default_rng(seed + 2)
    geo = sorted(model.description.geometry_symbols(), key=lambda s: s.name)
    if geo:
        raise NotImplementedError("numeric grouping with symbolic geometry")
    f = compile_matrix(model.definitions, model.Y, model.q)
    count = max(12, 3 * ceil(model.Y.shape[1] / max(model.dof, 1)))
    W = f(random_configurations(model, count, rng)).reshape(count * model.dof, -1)
    X = np.linalg.lstsq(W[:, base], W[:, dep], rcond=None)[0]
    return sp.Matrix(X.shape[0], X.shape[1], [sp.Float(v, 17) for v in X.ravel()])


__all__ = ["base_parameters", "numeric_rank_split", "random_configurations", "evaluate_exact", "rational_point"]
