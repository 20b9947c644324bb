"""The structured learner: a gravity model that extrapolates because it has gravity's form.

For any chain of revolute and prismatic joints the potential ``V(q)`` is a finite sum of
products of ``sin q_j``, ``cos q_j`` (revolute) and ``q_j`` (prismatic), and the holding
torque is its gradient, ``tau_g = dV/dq``. :class:`StructuredGravity` fits that structure:

* with a description (``model=`` a :class:`~gravsym.derivation.GravityModel`), the base
  parameters ``beta`` of ``tau_g = Y_b(q) beta`` by least squares
  (:func:`gravsym.measure.identify.identify`, which refuses rank-deficient data by name);
* without one, an **energy model**: one coefficient vector ``c`` shared by all joints,

  .. math:: V(q) = \\sum_k c_k \\phi_k(q), \\qquad \\tau_j = \\sum_k c_k \\frac{\\partial \\phi_k}{\\partial q_j},

  over the bounded library of products ``phi_k = prod_j f_j(q_j)``, ``f_j`` in
  ``{1, sin q_j, cos q_j}`` (revolute) or ``{1, q_j}`` (prismatic), at most ``max_order``
  non-constant factors, selected sparsely by sequential thresholded least squares (STLSQ:
  fit, drop every term whose torque contribution has an RMS below ``threshold`` N m, refit,
  until the set is stable), run on the terms up to each order ``1 .. max_order``: the lowest
  order whose residual RMS is within ``threshold / 4`` of the best is kept. (Higher-order
  terms that the data cannot tell apart cancel inside the data and blow up outside it.)

An optional residual model (``residual="trees"``: Extra Trees on ``q``) learns what the
structure cannot hold (springs, cables); trees are bounded by the torques they were trained
on, so the residual cannot blow up outside the data as a polynomial would.

The structured part is a SymPy expression (:meth:`StructuredGravity.expression`) and a
:class:`~gravsym.derivation.GravityModel` (:meth:`StructuredGravity.gravity_model`) that
:func:`gravsym.codegen.c.c_header` and :func:`gravsym.codegen.numpy.numpy_module` print like
a derived one. The estimator follows scikit-learn's API: ``X`` is ``q`` ``(M, N)`` in rad
(m for prismatic), ``y`` is ``tau`` ``(M, N)`` in N m (N), ``tau_g = dV/dq``.
"""

from __future__ import annotations

import itertools

import numpy as np
import sympy as sp
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.utils.validation import check_is_fitted

from ..measure.identify import DataError

__all__ = ["StructuredGravity", "library", "MAX_TERMS"]

MAX_TERMS = 4096
"""Largest energy library accepted (it bounds the work any data file can cause)."""

MAX_DESIGN = 40_000_000
"""Largest energy design matrix (rows x joints x terms values, 320 MB) a fit builds."""

MIN_DISTINCT = 3


def library_size(kinds: str, max_order: int) -> int:
    """Number of terms of :func:`library` in closed form, without enumerating them: the sum
    over orders ``k = 1 .. max_order`` of the elementary symmetric polynomial ``e_k`` of the
    per-joint factor counts (2 for a revolute joint, 1 for a prismatic one)."""
    e = [1] + [0] * max(int(max_order), 0)
    for k in kinds:
        m = 2 if k == "R" else 1
        for o in range(len(e) - 1, 0, -1):
            e[o] += m * e[o - 1]
    return sum(e[1:])


def library(kinds: str, max_order: int) -> list[tuple[int, ...]]:
    """The energy library: one code per joint and term (0: 1; revolute 1: sin, 2: cos;
    prismatic 1: q), at least one and at most ``max_order`` non-constant factors, in a fixed
    order (by order, then lexicographic). Its size is counted first (:func:`library_size`)
    and refused above :data:`MAX_TERMS` before any term is built."""
    n = library_size(kinds, max_order)
    if n > MAX_TERMS:
        raise DataError("structured learner", f"energy library of {n} terms ({len(kinds)} joints, max_order {max_order}) exceeds "
                                              f"{MAX_TERMS}: lower max_order or use fewer joints")
    N = len(kinds)
    choices = [(1, 2) if k == "R" else (1,) for k in kinds]
    terms = []
    for o in range(1, min(int(max_order), N) + 1):
        for joints in itertools.combinations(range(N), o):
            for codes in itertools.product(*(choices[j] for j in joints)):
                t = [0] * N
                for j, c in zip(joints, codes):
                    t[j] = c
                terms.append(tuple(t))
    terms.sort(key=lambda t: (sum(c != 0 for c in t), t))
    return terms


def term_name(term, kinds) -> str:
    parts = []
    for j, (c, k) in enumerate(zip(term, kinds), start=1):
        if c:
            parts.append(f"q{j}" if k == "P" else ("s" if c == 1 else "c") + str(j))
    return "*".join(parts)


def _factors(Q, kinds):
    """Values and derivatives of each joint's factor codes: ``F[j][c]``, ``D[j][c]`` (M,)."""
    F, D = [], []
    one, zero = np.ones(len(Q)), np.zeros(len(Q))
    for j, k in enumerate(kinds):
        q = Q[:, j]
        if k == "R":
            s, c = np.sin(q), np.cos(q)
            F.append((one, s, c))
            D.append((zero, c, -s))
        else:
            F.append((one, q))
            D.append((zero, one))
    return F, D


def energy_design(Q, terms, kinds) -> np.ndarray:
    """``d phi_k / d q_j`` at every configuration, ``(M, N, L)``."""
    Q = np.atleast_2d(Q)
    F, D = _factors(Q, kinds)
    M, N = Q.shape
    W = np.zeros((M, N, len(terms)))
    for k, t in enumerate(terms):
        for j in range(N):
            if t[j] == 0:
                continue
            col = D[j][t[j]].copy()
            for i in range(N):
                if i != j and t[i]:
                    col *= F[i][t[i]]
            W[:, j, k] = col
    return W


def compile_regressor(model):
    """``Q (M, N) -> Y_b (M, N, B)``, compiled once."""
    from ..derivation.numeric import compile_matrix

    return compile_matrix(model.definitions, model.Yb, model.q)


def _stlsq(W, y, threshold):
    """Sequential thresholded least squares: fit, drop every term whose torque contribution
    has an RMS below ``threshold`` (N m), refit, until the set is stable; ``(indices, coef)``.
    If every term is below the threshold, only the largest is kept; the set shrinks at
    every pass, so it ends after at most one pass per term."""
    keep = np.arange(W.shape[1])
    norms = np.linalg.norm(W, axis=0) / np.sqrt(len(y))
    while True:
        c, *_ = np.linalg.lstsq(W[:, keep], y, rcond=None)
        contrib = np.abs(c) * norms[keep]
        small = contrib < threshold
        if not small.any():
            return keep, c
        if small.all():
            if not contrib.max() > 0:
                return keep[:0], c[:0]  # all-zero torques: no term
            if len(keep) == 1:
                return keep, c
            small = np.ones(len(keep), bool)
            small[int(np.argmax(contrib))] = False
        keep = keep[~small]


def _select(W, y, orders, threshold):
    """Sparse selection with the order chosen too: STLSQ on the terms up to each order
    (``orders[k]`` is term k's number of factors); the lowest order whose residual RMS is
    within ``threshold / 4`` of the best is kept. ``(indices, coef)``."""
    fits = []
    for o in range(1, int(orders.max()) + 1):
        cols = np.flatnonzero(orders <= o)
        keep, c = _stlsq(W[:, cols], y, threshold)
        rms = float(np.sqrt(np.mean((y - W[:, cols[keep]] @ c) ** 2)))
        fits.append((rms, cols[keep], c))
    best = min(f[0] for f in fits)
    for rms, keep, c in fits:
        if rms <= best + threshold / 4:
            return keep, c
    raise AssertionError("unreachable")  # pragma: no cover


def _pow2(x) -> float:
    """A power of two within a factor 2 below ``x`` (1 for 0): an exact scale factor."""
    import math

    x = float(x)
    return math.ldexp(1.0, math.frexp(x)[1] - 1) if x > 0 and math.isfinite(x) else 1.0


def joint_kinds(description) -> str:
    """``"R"``/``"P"`` per independent joint of ``description`` (the energy library's kinds)."""
    return "".join("R" if j.kind.is_revolute else "P" for j in description.independent_joints)


class StructuredGravity(RegressorMixin, BaseEstimator):
    """Gravity torques ``tau_g(q) = dV/dq`` learned in gravity's own form (see the module notes).

    Parameters
    ----------
    model : GravityModel or None
        With a model, fit its base parameters; without, the energy model.
    kinds : str or None
        ``"R"``/``"P"`` per joint (energy model; default all revolute).
    joint_names : tuple of str or None
        Names used in messages (default ``q1 .. qN``).
    max_order : int
        Largest number of non-constant factors in an energy term.
    threshold : float
        STLSQ: smallest RMS torque contribution (N m) of a kept term (and the order tolerance).
    residual : {None, "trees"}
        Also fit a bounded residual model (Extra Trees on ``q``).
    residual_estimators, residual_min_leaf, random_state : int
        Settings of the residual Extra Trees.

    Attributes
    ----------
    n_joints_, n_features_in_ : int
    terms_ : list of tuple of int
        Energy model: the selected library terms (codes as in :func:`library`).
    coef_ : ndarray
        Energy coefficients ``c`` (N m, N for a prismatic factor) or base parameters ``beta``.
    names_ : tuple of str
        A name per coefficient (``s1*c2``, or the base parameters' names).
    residual_ : estimator or None
    regressor_ : callable
        Base mode: the compiled ``Y_b``, ``Q (M, N) -> (M, N, B)``.
    """

    def __init__(self, *, model=None, kinds=None, joint_names=None, max_order=3, threshold=0.02, residual=None,
                 residual_estimators=50, residual_min_leaf=5, random_state=0):
        self.model = model
        self.kinds = kinds
        self.joint_names = joint_names
        self.max_order = max_order
        self.threshold = threshold
        self.residual = residual
        self.residual_estimators = residual_estimators
        self.residual_min_leaf = residual_min_leaf
        self.random_state = random_state

    # -- checks -------------------------------------------------------------------------
    def _kinds(self, N):
        if self.model is not None:
            return joint_kinds(self.model.description)
        kinds = self.kinds if self.kinds is not None else "R" * N
        if len(kinds) != N or set(kinds) - {"R", "P"}:
            raise ValueError(f"kinds must be {N} letters R or P, got {kinds!r}")
        return kinds

    def _names(self, N):
        if self.model is not None:
            return tuple(self.model.joint_names)
        return tuple(self.joint_names) if self.joint_names is not None else tuple(f"q{i + 1}" for i in range(N))

    def _check(self, X, y=None):
        from sklearn.utils.validation import check_array

        if y is None and type(X) is np.ndarray and X.dtype == np.float64 and X.ndim == 2 and X.shape[0] and np.isfinite(X).all():
            return X, None  # the common case of predict, without check_array's cost (~50 us a call)
        X = check_array(X, dtype=float, ensure_min_samples=1)
        if y is not None:
            y = check_array(y, dtype=float, ensure_2d=False)
            if y.shape != X.shape:
                raise ValueError(f"y must have the shape of X {X.shape} (one torque per joint), got {y.shape}")
        return X, y

    # -- fit / predict --------------------------------------------------------------------
    def fit(self, X, y):
        """Fit to configurations ``X`` (M, N) and holding torques ``y`` (M, N); returns ``self``.

        Raises
        ------
        DataError
            A joint with fewer than three distinct values, or rank-deficient data (the
            message names the joints, base parameters or terms it cannot determine).
        """
        if y is None:
            raise ValueError(f"{type(self).__name__} requires y to be passed, but the target y is None")
        Q, tau = self._check(X, y)
        M, N = Q.shape
        names = self._names(N)
        kinds = self._kinds(N)
        if self.model is not None and self.model.dof != N:
            raise ValueError(f"the model has {self.model.dof} joints, X has {N} columns")
        few = [f"{names[j]} ({len(np.unique(Q[:, j]))})" for j in range(N) if len(np.unique(Q[:, j])) < MIN_DISTINCT]
        if few:
            raise DataError("structured learner", f"the data cannot determine the structure: fewer than {MIN_DISTINCT} distinct "
                                                  f"values of {', '.join(few)}")
        if self.model is not None:
            from ..measure.identify import identify

            ident = identify(self.model, Q, tau, where="structured learner")
            self.terms_ = []
            self.regressor_ = compile_regressor(self.model)
            self.coef_ = np.asarray(ident.beta, float)
            self.names_ = tuple(self.model.base.names)
        else:
            terms = library(kinds, self.max_order)
            if M * N * len(terms) > MAX_DESIGN:
                raise DataError("structured learner", f"{M} rows x {N} joints x {len(terms)} energy terms exceed {MAX_DESIGN} values: "
                                                      "use fewer rows or a lower max_order")
            W = energy_design(Q, terms, kinds).reshape(M * N, -1)
            self._rank_check(W, terms, kinds)
            orders = np.array([sum(c != 0 for c in t) for t in terms])
            scale = _pow2(np.abs(tau).max())  # fit in units of the largest torque: no overflow near 1e308
            keep, c = _select(W, tau.reshape(-1) / scale, orders, self.threshold / scale)
            coef = np.zeros(len(terms))
            coef[keep] = c * scale
            self.terms_ = [terms[k] for k in keep]
            self.coef_ = coef[keep]
            self.names_ = tuple(term_name(t, kinds) for t in self.terms_)
        self.n_joints_ = N
        self.n_features_in_ = N
        self.kinds_ = kinds
        self.residual_ = None
        if self.residual is not None:
            if self.residual != "trees":
                raise ValueError(f"residual must be None or 'trees', got {self.residual!r}")
            from sklearn.ensemble import ExtraTreesRegressor

            r = tau - self._structured(Q)
            self.residual_ = ExtraTreesRegressor(n_estimators=self.residual_estimators, min_samples_leaf=self.residual_min_leaf,
                                                 random_state=self.random_state).fit(Q, r)
        return self

    def _rank_check(self, W, terms, kinds):
        norms = np.linalg.norm(W, axis=0)
        _, s, Vt = np.linalg.svd(W / np.where(norms > 0, norms, 1.0), full_matrices=False)
        rank = int(np.sum(s > 1e-10 * s[0]))
        if rank < len(terms):
            null = Vt[rank:]
            bad = [term_name(terms[k], kinds) for k in range(len(terms)) if np.abs(null[:, k]).max() > 1e-3]
            raise DataError("structured learner", f"rank-deficient data: rank {rank} of {len(terms)} energy terms; the data cannot "
                                                  f"separate {', '.join(bad[:12])}{' ...' if len(bad) > 12 else ''}")
        return None

    def _structured(self, Q):
        s = _pow2(np.abs(self.coef_).max()) if len(self.coef_) else 1.0  # sums of coefficients near 1e308 stay finite
        if self.model is not None:
            return (self.regressor_(Q).reshape(len(Q), self.n_joints_, -1) @ (self.coef_ / s)) * s
        return (energy_design(Q, self.terms_, self.kinds_) @ (self.coef_ / s)) * s

    def predict(self, X):
        """Holding torques ``tau_g = dV/dq`` (M, N) at configurations ``X`` (M, N), N m (N)."""
        check_is_fitted(self, "coef_")
        Q, _ = self._check(X)
        if Q.shape[1] != self.n_joints_:
            raise ValueError(f"X has {Q.shape[1]} columns, the model {self.n_joints_}")
        out = self._structured(Q)
        if self.residual_ is not None:
            out = out + self.residual_.predict(Q).reshape(out.shape)
        return out

    # -- symbolic -------------------------------------------------------------------------
    def expression(self, q=None) -> sp.Matrix:
        """The structured part, ``tau_g(q)`` as a SymPy column in ``q`` (default ``q1 .. qN``);
        the residual model (if any) is not in it."""
        check_is_fitted(self, "coef_")
        if q is None:
            q = tuple(sp.Symbol(f"q{i + 1}", real=True) for i in range(self.n_joints_))
        Y = self._symbolic_design(q, trig=False)
        return Y * sp.Matrix([sp.Float(float(c), 17) for c in self.coef_])

    def _symbolic_design(self, q, *, trig: bool):
        """``N x L``: d phi_k / d q_j in ``q`` (with ``s_i``, ``c_i`` symbols when ``trig``)."""
        if self.model is not None:
            sub = dict(zip(self.model.q, q))
            return sp.Matrix(self.model.expand_definitions(self.model.Yb)).xreplace(sub)
        f, df = [], []
        for j, (qj, k) in enumerate(zip(q, self.kinds_), start=1):
            if k == "R":
                s, c = (sp.Symbol(f"s{j}", real=True), sp.Symbol(f"c{j}", real=True)) if trig else (sp.sin(qj), sp.cos(qj))
                f.append((sp.Integer(1), s, c))
                df.append((sp.Integer(0), c, -s))
            else:
                f.append((sp.Integer(1), qj))
                df.append((sp.Integer(0), sp.Integer(1)))
        N = self.n_joints_
        Y = sp.zeros(N, len(self.terms_))
        for k, t in enumerate(self.terms_):
            for j in range(N):
                if t[j]:
                    Y[j, k] = df[j][t[j]] * sp.Mul(*[f[i][t[i]] for i in range(N) if i != j])
        return Y

    def gravity_model(self, description):
        """The structured part as a :class:`~gravsym.derivation.GravityModel` of
        ``description`` for code generation: base mode, the model with ``beta`` built in;
        energy mode, ``Y`` = the selected terms' gradients, ``beta`` = their coefficients
        (grouping: the identity)."""
        from dataclasses import replace

        from ..derivation.base import BaseParameters
        from ..derivation.gravity import GravityModel
        from ..measure.identify import with_base_values

        check_is_fitted(self, "coef_")
        if self.model is not None:
            return with_base_values(self.model, self.coef_)
        d = description
        if d.dof != self.n_joints_:
            raise ValueError(f"{d.source}: {d.dof} joints, the learned model {self.n_joints_}")
        q = d.coordinates()
        trig = []
        for j, (qj, k) in enumerate(zip(q, self.kinds_), start=1):
            if k == "R":
                trig += [(sp.Symbol(f"s{j}", real=True), sp.sin(qj)), (sp.Symbol(f"c{j}", real=True), sp.cos(qj))]
        Y = sp.ImmutableMatrix(self._symbolic_design(q, trig=True))
        L = len(self.terms_)
        beta = tuple(sp.Float(float(c), 17) for c in self.coef_)
        tau = sp.ImmutableMatrix(sp.Matrix(Y) * sp.Matrix(beta))
        base = BaseParameters(indices=tuple(range(L)), names=self.names_, K=sp.ImmutableMatrix(sp.eye(L)), beta=beta, exact=False)
        m = GravityModel(description=d, q=tuple(q), pi=tuple(sp.Symbol(n) for n in self.names_), parameter_names=self.names_,
                         definitions=tuple(trig), tau=tau, Y=Y, trig=tuple(trig), base=None)
        return replace(m, base=base)
