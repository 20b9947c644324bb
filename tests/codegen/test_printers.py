"""The printers' one-expression path prints what SymPy's doprint prints (or fails as it does)."""

import pytest
import sympy as sp
from sympy.codegen.ast import float32, float64

from gravsym.codegen.c import _Printer as CPrinter
from gravsym.codegen.numpy import _Printer as NumPyPrinter
from gravsym.codegen.scalar import _Printer as ScalarPrinter
from gravsym.derivation.numeric import _SETTINGS, _NumPyPrinter as NumericPrinter


def _out(f, e):
    try:
        return f(e)
    except Exception as exc:  # noqa: BLE001 - the same failure counts as the same output
        return type(exc)


@pytest.mark.parametrize(
    "printer",
    [CPrinter(float64), CPrinter(float32), NumPyPrinter(), ScalarPrinter(), NumericPrinter(dict(_SETTINGS))],
    ids=["c", "cf", "numpy", "scalar", "numeric"],
)
def test_expression_equals_doprint(printer):
    x, y = sp.symbols("x y", real=True)
    z = sp.Symbol("z")
    exprs = [
        x + 1,
        2 * sp.sin(x) - sp.Rational(1, 3) * sp.cos(y),
        sp.pi * x,
        sp.sqrt(2) * x * y,
        sp.UnevaluatedExpr(x * x) + y,
        x / (y + 3),
        x**-2 + sp.Float("1e300") * y,
        sp.re(z) + 1,
        sp.sin(sp.Rational(3927, 2500)) * x,
        sp.atan2(y, x),
        -x,
    ]
    for e in exprs:
        assert _out(printer.expression, e) == _out(printer.doprint, e), e


def test_c_sums_and_products_in_latency_order():
    """Issue 34: the operand ready last meets one operation; the printed C has the expression's
    value (evaluated here as Python: the same syntax), whatever the signs and depths."""
    import random

    t = sp.symbols("t0:6", real=True)
    p = CPrinter(float64)
    p._depth = {"t5": 9}
    assert p.expression(t[5] + t[0] + t[1]) == "(t0 + t1) + t5"
    assert p.expression(-t[5] - t[0] - 2 * t[1]) == "(-2.0*t1 - t0) - t5"  # the sign in the constant
    assert p.expression(-t[5] - t[0]) == "-(t0 + t5)"
    assert p.expression(3 * t[0] * t[5] * t[1]) == "(t1*(3.0*t0))*t5"
    rng = random.Random(1)
    for _ in range(300):
        p._depth = {s.name: rng.randrange(12) for s in t}

        def term(k):
            c = rng.choice([1, -1, 2, -3.5, sp.Rational(1, 4)])
            return c * sp.Mul(*rng.sample(t, k))

        e = sp.Add(*[term(rng.randrange(1, 4)) for _ in range(rng.randrange(1, 6))]) * rng.choice([1, -1, t[0] - 2])
        e = e + rng.choice([0, 1.5, -2])
        vals = {s.name: rng.uniform(-2, 2) for s in t}
        got = eval(p.expression(e), {}, vals)  # noqa: S307 - our own printer's output
        want = float(e.subs({s: vals[s.name] for s in t}))
        assert abs(got - want) <= 1e-12 * (1 + abs(want)), (e, p.expression(e))
