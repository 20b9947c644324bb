"""SymPy's answers, computed faster (issue 34): ``could_extract_minus_sign`` of products and
sums inside :func:`~gravsym.derivation.numeric.fast_minus_sign`, and the groupings' texts
(:func:`~gravsym.derivation.base.linear_text`, :func:`~gravsym.derivation.base.grouping_texts`)."""

import sympy as sp
from sympy.core.mul import Mul

import gravsym
from gravsym.derivation import numeric
from gravsym.derivation.base import grouping, grouping_texts, linear_text

x, y, z, w = sp.symbols("x y z w", real=True)
SAMPLES = [
    -x,
    2 * x,
    -2 * x * y,
    sp.Float(-1.5) * y,
    -sp.oo * x,
    Mul(-2, sp.zoo, x, evaluate=False),
    Mul(-1, 2, x, evaluate=False),
    x - y,
    y - x,
    -x - y,
    x + y - z - w,
    z + w - x - y,
    2 * x - 3 * y,
    3 * y - 2 * x,
    1 - x,
    x - 1,
    sp.sqrt(2) - 3,
    3 - sp.sqrt(2),
    sp.pi - x,
    x * y - sp.sin(z) * w,
    -(x**2) + y**2,
    sp.Float(0.5) * x - sp.Float(0.25) * y,
    Mul(2, x + y, evaluate=False) - z,
    sp.Add(x - y, z, evaluate=False),
]


def test_minus_sign_as_sympy():
    expected = [e.could_extract_minus_sign() for e in SAMPLES]
    negated = [(-e).could_extract_minus_sign() for e in SAMPLES]
    with numeric.fast_minus_sign():
        assert Mul.could_extract_minus_sign is not numeric._MUL_MINUS
        assert [e.could_extract_minus_sign() for e in SAMPLES] == expected
        assert [(-e).could_extract_minus_sign() for e in SAMPLES] == negated
    assert Mul.could_extract_minus_sign is numeric._MUL_MINUS
    assert sp.Add.could_extract_minus_sign is numeric._ADD_MINUS


def test_linear_text_as_sstr():
    a2, a10, big = sp.Symbol("a_2"), sp.Symbol("a_10"), sp.Symbol("X")
    for e in [
        x,
        -x,
        3 * x,
        -3 * x / 4,
        x / 4,
        x + y,
        -x - y,
        a2 + a10 - big,
        sp.Integer(0),
        x + 1,
        2 * x + sp.sqrt(2) * y,
    ]:
        for order in (None, "lex"):
            assert linear_text(e, order) == sp.sstr(e, order=order)


def test_grouping_texts_as_sstr():
    for robot in ("elbow3", "ur5"):
        model = gravsym.derive(gravsym.load(robot))
        for order in (None, "lex"):
            assert grouping_texts(model, order) == [
                sp.sstr(grouping(model, k), order=order) for k in range(model.base.count)
            ]
