"""compile_matrix prints its function itself (issue 22): the same numbers, bit for bit, as the
``lambdify`` function it replaced, and ``lambdify`` where a name is not a plain identifier."""

import numpy as np
import pytest
import sympy as sp

from gravsym.derivation import numeric
from gravsym.derivation.gravity import derive_tree
from gravsym.io import load


def _both(monkeypatch, definitions, matrix, q, symbols=()):
    fast = numeric.compile_matrix(definitions, matrix, q, symbols)
    with monkeypatch.context() as m:
        m.setattr(numeric, "_compiled", lambda *a: None)
        slow = numeric.compile_matrix(definitions, matrix, q, symbols)
    return fast, slow


@pytest.mark.parametrize("robot", ["ur5", "homerehab", "moubarak_exo"])
def test_compiled_regressor_equals_lambdify_bit_for_bit(robot, monkeypatch):
    m = derive_tree(load(robot))
    geo = sorted(m.description.geometry_symbols(), key=lambda s: s.name)
    fast, slow = _both(monkeypatch, m.definitions, m.Y, m.q, geo)
    rng = np.random.default_rng(3)
    Q = rng.uniform(-np.pi, np.pi, (64, m.dof))
    G = rng.uniform(0.3, 1.2, len(geo))
    a, b = fast(Q, G), slow(Q, G)
    assert a.shape == (64, m.dof, m.Y.shape[1])
    assert np.array_equal(a, b)
    assert np.array_equal(fast(Q[0], G), b[0])  # one configuration


def test_names_that_are_not_identifiers_fall_back_to_lambdify(monkeypatch):
    q = (sp.Symbol("q-1", real=True), sp.Symbol("lambda", real=True), sp.Symbol("q\u00e9", real=True))
    d = sp.Symbol("if", real=True)
    defs = [(d, sp.sin(q[0]) * q[1])]
    for names in [q, (q[0],), (q[1],), (q[2],), (sp.Symbol("numpy"),), (sp.Symbol("_args"),), sp.symbols("a a")]:
        assert numeric._compiled(names, (), [], [sp.Integer(1)]) is None, names
    assert numeric._compiled(sp.symbols("a b"), (), [], [sp.Integer(1)]) is not None
    fast, slow = _both(monkeypatch, defs, sp.Matrix([[d + q[2], sp.cos(q[1])]]), q)
    Q = np.array([[0.3, -1.2, 2.0], [1.0, 2.0, 3.0]])
    assert np.array_equal(fast(Q), slow(Q))
    np.testing.assert_allclose(fast(Q)[:, 0, 0], np.sin(Q[:, 0]) * Q[:, 1] + Q[:, 2], rtol=1e-15)


def test_plain_names_compile_here_and_match_the_formula():
    q = sp.symbols("q0 q1", real=True)
    a = sp.Symbol("a", real=True)
    t = sp.Symbol("t", real=True)
    defs = [(t, a * sp.cos(q[0]) + sp.Rational(1, 3) * sp.sin(q[1]))]
    assert numeric._compiled(q, (a,), defs, [t**2]) is not None
    f = numeric.compile_matrix(defs, sp.Matrix([[t**2, 0]]), q, (a,))
    Q = np.array([[0.1, 0.2], [-2.0, 3.0]])
    v = f(Q, [0.7])
    np.testing.assert_allclose(v[:, 0, 0], (0.7 * np.cos(Q[:, 0]) + np.sin(Q[:, 1]) / 3) ** 2, rtol=1e-15)
    assert np.all(v[:, 0, 1] == 0)
