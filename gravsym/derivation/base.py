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
:func:`gravsym.prove.identities.identity_checks`.
"""

from __future__ import annotations

import logging
from math import ceil

import numpy as np
import sympy as sp
from sympy.polys.matrices import DomainMatrix

from .gravity import BaseParameters, GravityModel  # one room for the model's types (BaseParameters re-exported)
from .numeric import compile_matrix, needed_definitions

log = logging.getLogger(__name__)

MAX_SYMBOLIC_ANGLES = 1
MAX_TRIAL_ANGLES = 8
"""Grouping coefficients that depend on more constant angles than this are left numeric."""


def grouping(model: GravityModel, k: int) -> sp.Expr:
    """Base parameter ``k`` as its exact combination of the named parameters (row ``k`` of K)."""
    names = model.parameter_names
    # one Add of the terms (a running sum re-sorts every partial sum: quadratic in the row)
    return sp.Add(*[c * sp.Symbol(names[i]) for i, c in enumerate(model.base.K.row(k)) if c != 0])


def linear_text(e, order=None) -> str:
    """``sympy.sstr(e, order=order)`` (``order`` ``None`` or ``"lex"``), without its sort keys
    where ``e`` is a linear combination of distinct symbols with rational coefficients (a
    grouping): SymPy orders those terms by symbol name and prints ``p*x/q``. A long chain's
    groupings have tens of terms each (chain64: 1.2 s of SymPy's printing)."""
    if order not in (None, "lex") or type(e) not in (sp.Add, sp.Mul, sp.Symbol):
        return sp.sstr(e, order=order)
    terms = []
    for t in e.args if e.is_Add else (e,):
        if t.is_Symbol:
            c, x = sp.S.One, t
        elif t.is_Mul and len(t.args) == 2 and t.args[0].is_Rational and t.args[1].is_Symbol:
            c, x = t.args
        else:
            return sp.sstr(e, order=order)
        terms.append((x.name, int(c.p), int(c.q)))
    if len({n for n, _, _ in terms}) != len(terms):
        return sp.sstr(e, order=order)
    return _terms_text(terms)


def _terms_text(terms) -> str:
    """``sstr`` of the sum of ``p/q * name`` over ``terms`` ``(name, p, q)``, names distinct."""
    if not terms:
        return "0"
    out = []
    for name, p, q in sorted(terms):
        text = name if abs(p) == 1 else f"{abs(p)}*{name}"
        out += ["-" if p < 0 else "+", text if q == 1 else f"{text}/{q}"]
    return ("-" if out[0] == "-" else "") + " ".join(out[1:])


def grouping_texts(model: GravityModel, order=None) -> list[str]:
    """``linear_text(grouping(model, k), order)`` for every base parameter ``k``, straight from
    the rows of K where their coefficients are rational (the same text, without building the
    sums: chain64's 128 groupings 0.9 s)."""
    names = model.parameter_names
    plain = len(set(names)) == len(names) and order in (None, "lex")
    out = []
    for k, row in enumerate(model.base.K.tolist()):
        terms = [(names[i], c) for i, c in enumerate(row) if c != 0]
        if plain and all(isinstance(c, sp.Rational) for _, c in terms):
            out.append(_terms_text([(n, int(c.p), int(c.q)) for n, c in terms]))
        else:
            out.append(linear_text(grouping(model, k), order))
    return out


RANK_TOL = 1e-8
"""A column is dependent when less than this fraction of its norm lies outside the span of
the columns before it."""


def random_configurations(
    model: GravityModel, count: int, rng: np.random.Generator, *, within_limits: bool = False
) -> np.ndarray:
    """``count x N`` configurations: revolute in [-pi, pi], prismatic in [-1, 1] m, or with
    ``within_limits`` that window clipped to the joint limits. Limits that miss the window (a
    revolute joint limited to [4, 20] rad) get a window of the same width inside them next to
    their nearer end, so every sample is within the limits however wide they are (a revolute
    window is one period: every angle is sampled)."""
    out = np.empty((count, model.dof))
    for i, j in enumerate(model.description.independent_joints):
        wlo, whi = (-np.pi, np.pi) if j.kind.is_revolute else (-1.0, 1.0)
        lo, hi = wlo, whi
        if within_limits:
            L = -np.inf if j.lower is None else float(j.lower)
            U = np.inf if j.upper is None else float(j.upper)
            lo, hi = max(wlo, L), min(whi, U)
            if not lo < hi:  # the window misses the limits (or touches them at a point)
                width = whi - wlo
                lo, hi = (max(L, U - width), U) if U <= wlo else (L, min(U, L + width))
        out[:, i] = rng.uniform(lo, hi, count)
    return out


def closed_form_closure(model: GravityModel) -> bool:
    """Whether a passive coordinate is a nonlinear closed form (``sqrt``, ``atan2``): such a
    model is only defined inside its joint limits (where the loop assembles) and has no
    rational points."""
    from ..model import is_closed_form

    return any(
        j.passive and j.coordinate is not None and is_closed_form(j.coordinate) for j in model.description.joints
    )


_Y_FUNCTION: list = [None, None, None]


def _y_function(model: GravityModel, geo):
    """``compile_matrix`` of the whole ``Y`` (with ``geo`` as run-time symbols), compiled once
    for the rank test and the numeric coefficients of one model (lambdify is most of their
    time)."""
    geo = tuple(geo)
    if _Y_FUNCTION[0] is not model or _Y_FUNCTION[1] != geo:
        _Y_FUNCTION[:] = [model, geo, compile_matrix(model.definitions, model.Y, model.q, geo)]
    return _Y_FUNCTION[2]


def numeric_rank_split(model: GravityModel, *, seed: int = 0, columns=None):
    """``(base, dependent, zero)`` indices among ``columns`` of ``Y`` (all by default), from a
    numeric rank test scanning the columns in order."""
    rng = np.random.default_rng(seed)
    geo = sorted(model.description.geometry_symbols(), key=lambda s: s.name)
    geo_vals = rng.uniform(0.3, 1.2, len(geo))
    N = model.dof
    cols = list(range(model.Y.shape[1])) if columns is None else list(columns)
    P = len(cols)
    count = max(12, 3 * ceil(P / max(N, 1)))
    f = _y_function(model, geo)
    W = f(random_configurations(model, count, rng, within_limits=closed_form_closure(model)), geo_vals)[
        ..., cols
    ].reshape(count * N, P)
    norms = np.linalg.norm(W, axis=0)
    scale = norms.max() if norms.size and norms.max() > 0 else 1.0
    zero = [cols[i] for i in range(P) if norms[i] <= 1e-12 * scale]
    nz = [i for i in range(P) if norms[i] > 1e-12 * scale]
    base, dep = [], []
    if nz:
        r = np.linalg.qr(W[:, nz], mode="r")  # LAPACK geqrf, as SciPy's; NumPy's saves importing SciPy
        for k, i in enumerate(nz):
            (base if abs(r[k, k]) > RANK_TOL * norms[i] else dep).append(cols[i])
    return base, dep, zero


def rational_point(rng: np.random.Generator, model: GravityModel) -> dict:
    """Exact values of the trigonometric symbols and prismatic coordinates at a random point.

    Each revolute coordinate gets :math:`\\sin q = 2t/(1+t^2)`, :math:`\\cos q = (1-t^2)/(1+t^2)`
    for a random rational ``t`` (of ``q_i / D_i`` when the trigonometric symbols of ``q_i`` are
    those of ``q_i / D_i``, see :func:`gravsym.derivation.gravity.derive_tree`). Returns ``{}``
    when a trigonometric symbol is of another expression, which has no rational point.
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
        qs = arg.free_symbols
        # the argument is q_i or q_i / D_i (a coordinate with rational mimics), or a dependent
        # angle with a pair of its own: in every case any point on its circle
        if len(qs) == 1 and next(iter(qs)) in t and (arg / next(iter(qs))).is_Rational:
            key = next(iter(qs))
        elif qs and qs <= set(t):
            key = arg
        else:
            return {}
        if key not in t:
            t[key] = sp.Rational(int(rng.integers(-97, 98)), int(rng.integers(1, 60)))
        tt = t[key]
        values[s] = 2 * tt / (1 + tt * tt) if e.func is sp.sin else (1 - tt * tt) / (1 + tt * tt)
    return values


def constant_angles(exprs) -> dict:
    """Weierstrass forms of the constant angles in ``exprs``.

    Angles that are not multiples of pi/12 stay exact inside ``sin``/``cos`` (``sin(27931/100000)``).
    Exact linear algebra on them needs the circle relation; writing
    :math:`\\sin c = 2\\tau/(1+\\tau^2)`, :math:`\\cos c = (1-\\tau^2)/(1+\\tau^2)`,
    :math:`\\tan(c/2) = \\tau` with a new symbol :math:`\\tau` per angle builds it in.
    Returns ``{atom: replacement}`` (empty when there are none).
    """
    angles = set()
    for e in exprs:
        for f in sp.sympify(e).atoms(sp.sin, sp.cos, sp.tan):
            if not f.free_symbols:
                angles.add(f.args[0] * (2 if f.func is sp.tan else 1))
    subs = {}
    for i, c in enumerate(sorted(angles, key=sp.default_sort_key)):
        t = sp.Symbol(f"tau_{i}", real=True)
        subs[sp.sin(c)] = 2 * t / (1 + t * t)
        subs[sp.cos(c)] = (1 - t * t) / (1 + t * t)
        subs[sp.tan(c / 2)] = t
    return subs


def evaluate_exact(model: GravityModel, exprs, point: dict, *, expand: bool = False, replacements: dict | None = None):
    """Evaluate ``exprs`` (in the model's definitions) exactly at ``point`` (trig symbols given).

    ``replacements`` (e.g. :func:`constant_angles`) are applied to every definition first;
    with ``expand`` the values are expanded (``cancel`` when replacements make them rational
    functions).
    """
    defs = needed_definitions(model.definitions, exprs)
    vals = dict(point)
    trig_syms = {s for s, _ in model.trig}
    rep = replacements or {}
    symbolic_rep = any(v.free_symbols for v in rep.values())
    norm = (sp.cancel if symbolic_rep else sp.expand) if expand else (lambda v: v)

    def value(e):  # a number is its own expansion; an empty xreplace still walks the tree
        v = (e.xreplace(rep) if rep else e).xreplace(vals)
        return v if v.is_Rational else norm(v)

    for s, e in defs:
        if s in trig_syms:
            continue
        vals[s] = value(e)
    return [value(sp.sympify(e)) for e in exprs]


def structural_grouping(model: GravityModel) -> dict[int, dict[int, sp.Expr]]:
    """Exact grouping rules that hold for every geometry, applied from the leaves to the root.

    For a revolute joint ``k`` with parent body ``p``, origin ``(R0, p0)`` and axis ``a``:

    .. math:: Y_{m_k} = Y_{m_p} + p_0^T Y_{mc_p}, \\qquad
              a^T Y_{mc_k} = (R_0 a)^T Y_{mc_p}

    (the mass and the axial first moment of a body fold into its parent). For a prismatic
    joint, :math:`Y_{mc_k} = R_0^T Y_{mc_p}` (all of the first moment folds). The inertia
    columns are zero for gravity. A body on the root folds into nothing (its folded columns
    are zero).

    Returns
    -------
    dict
        For every column kept, ``{parameter index: coefficient}``: the kept column's
        parameter becomes that combination of the original parameters.
    """
    desc = model.description
    parents = desc.parent_index()
    n = len(desc.joints)
    comb: dict[int, dict[int, sp.Expr]] = {}
    for k in range(n):
        for i in range(4):
            comb[10 * k + i] = {10 * k + i: sp.Integer(1)}

    def fold(f: int, into: dict[int, sp.Expr]):
        src = comb.pop(f)
        for c, alpha in into.items():
            if alpha == 0:
                continue
            tgt = comb[c]
            for i, v in src.items():
                tgt[i] = sp.expand(tgt.get(i, 0) + alpha * v)

    for k in reversed(range(n)):
        j, par = desc.joints[k], parents[k]
        o = sp.Matrix(j.origin)
        r0, p0 = o[:3, :3], o[:3, 3]
        mcp = [] if par < 0 else [10 * par + 1 + l for l in range(3)]
        if j.kind.is_revolute:
            fold(10 * k, {} if par < 0 else {10 * par: sp.Integer(1), **dict(zip(mcp, p0))})
            a = [sp.sympify(v) for v in j.axis]
            istar = max(range(3), key=lambda i: (abs(float(a[i])) if a[i].is_number else 1.0, -i))
            u = r0 * sp.Matrix(a)
            into = {10 * k + 1 + i: -a[i] / a[istar] for i in range(3) if i != istar}
            into.update({} if par < 0 else {mcp[l]: u[l] / a[istar] for l in range(3)})
            fold(10 * k + 1 + istar, into)
        else:
            for i in range(3):
                fold(10 * k + 1 + i, {} if par < 0 else {mcp[l]: r0[l, i] for l in range(3)})
    return comb


def base_parameters(model: GravityModel, *, seed: int = 0) -> BaseParameters:
    """Base parameters of ``model``: the columns kept, ``K`` and ``beta = K pi``.

    Structural grouping first (:func:`structural_grouping`, exact for any geometry), then a
    numeric rank test on the columns left finds the remaining zero and dependent columns
    (vertical first axes, parallel axes, mimic joints, ...), whose coefficients are solved in
    exact arithmetic (:func:`_exact_coefficients`).

    Notes
    -----
    .. math:: \\tau_g = Y(q)\\,\\pi = Y_b(q)\\,\\beta, \\qquad \\beta = K\\,\\pi
    """
    P = model.Y.shape[1]
    comb = structural_grouping(model)
    if model.description.known_zeros:
        # the description states these parameters are zero (e.g. centres of gravity on the
        # link axes): a kept column whose grouped parameter is identically zero adds nothing
        for i in [
            i for i, c in comb.items() if sp.expand(sum((v * model.pi[k] for k, v in c.items()), sp.Integer(0))) == 0
        ]:
            del comb[i]
    kept = sorted(comb)
    base, dep, zero = numeric_rank_split(model, seed=seed, columns=kept)
    exact = True
    if dep and closed_form_closure(model):
        # a nonlinear closure (sqrt, atan2) has no rational points: the grouping stays numeric
        C, exact = _numeric_coefficients(model, base, dep, seed=seed), False
        log.info("%s: closed-form loop closure; grouping coefficients numeric", model.description.source)
    elif dep:
        C, exact = _exact_coefficients(model, base, dep, seed=seed)
        if C is None:
            C, exact = _numeric_coefficients(model, base, dep, seed=seed), False
            log.warning(
                "%s: grouping coefficients could not be made exact; using numeric values", model.description.source
            )
    if dep:
        for dcol, d in enumerate(dep):
            for b, i in enumerate(base):
                if C[b, dcol] != 0:
                    tgt = comb[i]
                    for k, v in comb[d].items():
                        tgt[k] = sp.expand(tgt.get(k, 0) + C[b, dcol] * v)
    K = sp.zeros(len(base), P)
    for b, i in enumerate(base):
        for k, v in comb[i].items():
            K[b, k] = v
    pi = sp.Matrix(model.pi)
    beta = tuple(sp.expand(v) for v in K * pi) if P else ()
    names = []
    for b, i in enumerate(base):
        grouped = any(K[b, k] != 0 for k in range(P) if k != i)
        names.append(model.parameter_names[i] + ("R" if grouped else ""))
    reason = (
        ""
        if exact
        else (
            "a closed-form loop closure (sqrt, atan2) has no rational points"
            if closed_form_closure(model)
            else numeric_reason(model, base + list(dep))
        )
    )
    return BaseParameters(
        indices=tuple(base), names=tuple(names), K=sp.ImmutableMatrix(K), beta=beta, exact=exact, reason=reason
    )


def numeric_reason(model: GravityModel, columns) -> str:
    """Why exact grouping failed: the constant angles in the columns' expressions that were
    not recognised as multiples of pi/12 (within 1e-9), with their distance to the nearest."""
    import math

    N = model.dof
    angles = set()
    for _, e in needed_definitions(model.definitions, [model.Y[r, c] for r in range(N) for c in columns]):
        for f in sp.sympify(e).atoms(sp.sin, sp.cos):
            if not f.free_symbols:
                angles.add(f.args[0])
    if not angles:
        return "the exact solve of the grouping failed"
    parts = []
    for a in sorted(angles, key=lambda a: abs(float(a)))[:3]:
        v = float(a)
        k = round(v / (math.pi / 12))
        parts.append(f"{v:.10g} rad ({abs(v - k * math.pi / 12):.2g} from {k}*pi/12)")
    more = f" and {len(angles) - 3} more" if len(angles) > 3 else ""
    return (
        f"{len(angles)} constant angle{'s' if len(angles) > 1 else ''} not a multiple of pi/12 within 1e-9 "
        f"enter{'s' if len(angles) == 1 else ''} the grouping: {', '.join(parts)}{more}"
    )


def _exact_coefficients(model: GravityModel, base, dep, *, seed: int):
    """``C`` (B x D) with ``Y_b C = Y_d`` exactly, or ``(None, False)`` where that fails.

    Only the base columns that the numeric solution uses enter the exact system, which keeps
    it small. Geometric symbols stay symbolic, so the coefficients are exact functions of
    them. Constant angles (:func:`constant_angles`) are first given two different random
    rational points of their circles: when both give the same exact solution, it does not
    depend on those angles (the identity check later proves it for every angle); otherwise
    the angles are kept symbolic.
    """
    B, N = len(base), model.dof
    if not dep:
        return sp.zeros(B, 0), True
    Cn = np.asarray(_numeric_coefficients(model, base, dep, seed=seed, trial=True), dtype=float)
    support = [b for b in range(B) if np.abs(Cn[b]).max() > 1e-9]
    sub = [base[b] for b in support]
    cols = sub + list(dep)
    rep = constant_angles(
        [e for _, e in needed_definitions(model.definitions, [model.Y[r, c] for r in range(N) for c in cols])]
    )
    geometric = bool(model.description.geometry_symbols())
    Xs = None
    if len(rep) > 3 * MAX_TRIAL_ANGLES:
        # the rational arithmetic grows with every angle; beyond this, stay numeric (and say so)
        log.info("%s: %d constant angles in the grouping", model.description.source, len(rep) // 3)
        return None, False
    if rep:
        rng = np.random.default_rng(seed + 3)
        trials = []
        for _ in range(2):
            taus = {
                t: sp.Rational(int(rng.integers(-97, 98)), int(rng.integers(1, 60)))
                for v in rep.values()
                for t in v.free_symbols
            }
            trials.append(_solve_exact(model, sub, dep, {a: v.xreplace(taus) for a, v in rep.items()}, geometric, seed))
        if trials[0] is not None and trials[0] == trials[1]:
            Xs = trials[0]
        elif trials[0] is None or trials[1] is None or len(rep) > 3 * MAX_SYMBOLIC_ANGLES:
            # not generic in the angles, or too many of them to carry symbolically
            log.info("%s: exact grouping depends on %d constant angles", model.description.source, len(rep) // 3)
            return None, False
    if Xs is None:
        Xs = _solve_exact(model, sub, dep, rep, geometric or bool(rep), seed)
        if Xs is None:
            return None, False
        back = {v: k for k, v in rep.items() if k.func is sp.tan}
        if geometric or rep:
            Xs = Xs.applyfunc(lambda v: sp.factor(v).xreplace(back))
    C = sp.zeros(B, len(dep))
    for i, b in enumerate(support):
        C[b, :] = Xs[i, :]
    return C, True


def _solve_exact(model: GravityModel, sub, dep, rep: dict, symbolic: bool, seed: int):
    """Solve ``Y_sub X = Y_dep`` in exact arithmetic at rational points; ``None`` if it fails."""
    N = model.dof
    rng = np.random.default_rng(seed + 1)
    cols = list(sub) + list(dep)
    S = len(sub)
    rows = []
    npts = max(2, ceil(S / max(N, 1)) + 2)
    for _attempt in range(3):
        while len(rows) < npts * N:
            point = rational_point(rng, model)
            if not point:
                return None
            vals = evaluate_exact(
                model, [model.Y[r, c] for r in range(N) for c in cols], point, expand=True, replacements=rep
            )
            rows += [vals[r * len(cols) : (r + 1) * len(cols)] for r in range(N)]
        AD = DomainMatrix.from_list_sympy(len(rows), len(cols), rows, extension=True).to_field()
        A, D = AD[:, :S], AD[:, S:]
        if A.rank() == S:
            break
        npts += 2
    else:
        return None
    At = A.transpose()
    try:
        X = (At * A).lu_solve(At * D)
    except Exception:  # noqa: BLE001 - singular over this domain
        return None
    if A * X != D:
        return None
    return sp.Matrix(X.to_Matrix())


NUMERIC_DIGITS = 12
"""Significant digits kept of a numeric grouping coefficient. Least squares in floating point
differs in the last bits between BLAS kernels (CPUs) and libm or NumPy SIMD builds; rounded to
12 digits (and noise below 1e-12 of a column's largest coefficient dropped) the coefficients,
and so the generated files, are the same on every machine, while ``Y_b beta`` stays within
about 1e-12 (relative) of ``tau_g`` (verify's tolerance is 1e-9)."""


def _stable(X) -> sp.Matrix:
    """Numeric grouping coefficients, rounded to :data:`NUMERIC_DIGITS` digits (see there)."""
    X = np.array(X, dtype=float)
    scale = np.max(np.abs(X), axis=0, initial=0.0)
    X[np.abs(X) <= 10.0**-NUMERIC_DIGITS * np.maximum(scale, 1e-300)] = 0.0
    return sp.Matrix(X.shape[0], X.shape[1], [sp.Float(float(f"{v:.{NUMERIC_DIGITS}g}"), 17) for v in X.ravel()])


def _numeric_coefficients(model: GravityModel, base, dep, *, seed: int, trial: bool = False):
    """Least-squares ``C`` at random configurations. With ``trial``, geometric symbols get random
    values (only to find which base columns take part); otherwise they are refused."""
    rng = np.random.default_rng(seed + 2)
    geo = sorted(model.description.geometry_symbols(), key=lambda s: s.name)
    if geo and trial:
        f = _y_function(model, geo)
        count = max(12, 3 * ceil(model.Y.shape[1] / max(model.dof, 1)))
        gv = rng.uniform(0.3, 1.2, len(geo))
        W = f(random_configurations(model, count, rng, within_limits=closed_form_closure(model)), gv).reshape(
            count * model.dof, -1
        )
        X = np.linalg.lstsq(W[:, base], W[:, dep], rcond=None)[0]
        return _stable(X)
    if geo:
        from ..errors import UnsupportedError

        raise UnsupportedError(
            model.description.source,
            "the grouping of the base parameters could not be solved exactly with symbolic geometry "
            f"({', '.join(s.name for s in geo)}); give those symbols values in [constants]",
        )
    f = _y_function(model, geo)
    count = max(12, 3 * ceil(model.Y.shape[1] / max(model.dof, 1)))
    W = f(random_configurations(model, count, rng, within_limits=closed_form_closure(model))).reshape(
        count * model.dof, -1
    )
    X = np.linalg.lstsq(W[:, base], W[:, dep], rcond=None)[0]
    return _stable(X)


__all__ = [
    "BaseParameters",
    "base_parameters",
    "numeric_rank_split",
    "random_configurations",
    "evaluate_exact",
    "rational_point",
]
