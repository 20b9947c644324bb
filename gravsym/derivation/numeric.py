"""Fast numeric evaluation of a :class:`~gravsym.derivation.gravity.GravityModel`'s expressions.

The model's own definitions are the common subexpressions, pruned to those the requested
expressions need. :func:`compile_matrix` prints the function itself, one expression at a time
(:class:`OneExpression`, the text ``lambdify`` prints, without its passes over every
expression); SymPy's ``lambdify`` prints it where a symbol's name is not a plain identifier.
Used by the rank test, ``verify`` and the benchmarks; generated code for users comes from
:mod:`gravsym.codegen`.
"""

from __future__ import annotations

import contextlib
import keyword
from collections.abc import Callable, Sequence

import numpy as np
import sympy as sp
from sympy.core.mul import Mul
from sympy.printing.numpy import NumPyPrinter

_MUL_MINUS = Mul.could_extract_minus_sign
_FAST_MINUS = [0]


def _mul_could_extract_minus_sign(self) -> bool:
    """``Mul.could_extract_minus_sign`` without building ``-self`` (its test ``self == -self``,
    true only with ``zoo`` or an unfinite coefficient): a leading finite negative Number. The
    same answer; the printers ask it of every product (``precedence``), ``cse`` and sums
    of every term."""
    c = self.args[0]
    if not (c.is_Number and c.is_extended_negative):
        return False
    if c.is_finite and all(a is not sp.S.ComplexInfinity for a in self.args):
        return True
    return _MUL_MINUS(self)


def _add_could_extract_minus_sign(self) -> bool:
    """``Add.could_extract_minus_sign`` without building ``-self`` where its terms tie: SymPy
    then compares the sort keys of ``self`` and ``-self``, whose terms come in the same order
    (by monomial) with the same keys but for the coefficient, so the first term's coefficient
    decides. SymPy's method where that does not hold: a two-term sum with a number (the
    special case of ``as_ordered_terms``), a term that is a sum or a number times a sum."""
    args = self.args
    negative = sum(1 for a in args if a.could_extract_minus_sign())
    if 2 * negative != len(args):
        return 2 * negative > len(args)
    for a in args:
        if a.is_Add or (a.is_Mul and len(a.args) == 2 and a.args[0].is_Number and a.args[1].is_Add):
            return _ADD_MINUS(self)
    if len(args) == 2 and any(isinstance(a, (sp.Number, sp.NumberSymbol)) for a in args):
        return _ADD_MINUS(self)
    c = self.as_ordered_terms()[0].as_coeff_Mul()[0]
    return bool(c.is_extended_negative)


_ADD_MINUS = sp.Add.could_extract_minus_sign


@contextlib.contextmanager
def fast_minus_sign():
    """``Mul.could_extract_minus_sign`` and ``Add.could_extract_minus_sign`` as
    :func:`_mul_could_extract_minus_sign` and :func:`_add_could_extract_minus_sign` within
    the block (reentrant; SymPy's own methods again after it)."""
    if _FAST_MINUS[0] == 0:
        Mul.could_extract_minus_sign = _mul_could_extract_minus_sign
        sp.Add.could_extract_minus_sign = _add_could_extract_minus_sign
    _FAST_MINUS[0] += 1
    try:
        yield
    finally:
        _FAST_MINUS[0] -= 1
        if _FAST_MINUS[0] == 0:
            Mul.could_extract_minus_sign = _MUL_MINUS
            sp.Add.could_extract_minus_sign = _ADD_MINUS


class OneExpression:
    """Printer mixin (before the SymPy printer in the bases): :meth:`expression`."""

    def _print_re(self, expr):  # printed as without this method; noted for expression()
        self._saw_re = True
        parent = getattr(super(), "_print_re", None)
        return parent(expr) if parent is not None else self._print_Function(expr)

    def expression(self, expr) -> str:
        """``doprint(expr)`` of one expression, without its passes over the whole tree (the
        ``re`` rewrite, list conversion) when nothing needs them: ``doprint`` itself where the
        expression holds ``re``, a number symbol or anything not supported."""
        self._not_supported, self._number_symbols, self._saw_re = set(), set(), False
        with fast_minus_sign():
            text = self._print(expr)
            if self._not_supported or self._number_symbols or self._saw_re or "\n" in text:
                return self.doprint(expr)
            return "\n".join(self._format_code([text]))


class _NumPyPrinter(OneExpression, NumPyPrinter):
    pass


_SETTINGS = {"fully_qualified_modules": True, "inline": True, "allow_unknown_functions": True}


def needed_definitions(definitions, exprs) -> list[tuple[sp.Symbol, sp.Expr]]:
    """The definitions that ``exprs`` depend on, in evaluation order."""
    index = {s: i for i, (s, _) in enumerate(definitions)}
    need: set[int] = set()
    stack = [s for e in exprs for s in sp.sympify(e).free_symbols if s in index]
    while stack:
        i = index[stack.pop()]
        if i in need:
            continue
        need.add(i)
        stack.extend(s for s in definitions[i][1].free_symbols if s in index and index[s] not in need)
    return [definitions[i] for i in sorted(need)]


def _float_constants(e):
    """Irrational constants (``sqrt(2)``, ``sin(3927/2500)``) as 20-digit floats: NumPy cannot
    take the square root of a Python integer wider than 64 bits."""
    e = sp.sympify(e)
    consts = {a: sp.Float(a.evalf(20), 20) for a in e.atoms(sp.Pow, sp.Function) if a.is_number}
    return e.xreplace(consts) if consts else e


def numpy_lambdify(args, expr, *, cse=False) -> Callable:
    """``sympy.lambdify(args, expr, modules="numpy")``, with NumPy itself as the namespace:
    ``modules="numpy"`` runs ``from numpy import *``, which imports numpy.f2py, numpy.testing,
    ... (a third of a second of every command)."""
    return sp.lambdify(args, expr, modules=[{"numpy": np}], printer=NumPyPrinter(dict(_SETTINGS)), cse=cse)


def _plain_names(symbols) -> bool:
    names = [s.name for s in symbols]
    return len(set(names)) == len(names) and all(
        n.isidentifier() and n.isascii() and not keyword.iskeyword(n) and n not in ("numpy", "_args", "_values")
        for n in names
    )


_FUNCTIONS = {"sin": "numpy.sin", "cos": "numpy.cos"}


class _Unsupported(Exception):
    pass


def _plain(e) -> str:
    """The NumPy text of ``e``, for the node types a recursion's definitions hold (sums,
    products, integer and square-root powers of symbols, numbers, ``sin``, ``cos``), printed
    as they come (no ordering of terms, no assumption queries): a tenth of the SymPy
    printer's time. Anything else raises :class:`_Unsupported` (the SymPy printer takes it)."""
    if e.is_Symbol:
        return e.name
    if e.is_Integer:
        return str(int(e)) if e >= 0 else f"({int(e)})"
    if e.is_Rational:
        return f"({int(e.p)}/{int(e.q)})"
    if e.is_Float:
        v = float(e)
        if v != v or v in (float("inf"), float("-inf")):
            raise _Unsupported
        return repr(v) if v >= 0 else f"({v!r})"
    if e.is_Add:
        return "(" + " + ".join(_plain(a) for a in e.args) + ")"
    if e.is_Mul:
        return "(" + "*".join(_plain(a) for a in e.args) + ")"
    if e.is_Pow:
        b, x = e.args
        if x.is_Integer:
            if x == -1:
                return f"(1/{_plain(b)})"
            return f"({_plain(b)}**{int(x)})" if x > 0 else f"(1/{_plain(b)}**{-int(x)})"
        if x == sp.S.Half:
            return f"numpy.sqrt({_plain(b)})"
        raise _Unsupported
    name = _FUNCTIONS.get(type(e).__name__)
    if name is not None and len(e.args) == 1 and type(e) in (sp.sin, sp.cos):
        return f"{name}({_plain(e.args[0])})"
    raise _Unsupported


def _text(printer, e) -> str:
    try:
        return _plain(e)
    except (_Unsupported, RecursionError):
        return printer.expression(e)


def _compiled(q, symbols, defs, flat):
    """``f(q_columns, values) -> list`` of ``flat``, printed here one expression at a time (the
    text ``lambdify`` prints for each), or ``None`` where a name needs ``lambdify``'s dummies."""
    syms = list(q) + list(symbols) + [s for s, _ in defs]
    if not _plain_names(syms):
        return None
    known = set(syms)
    if any(x not in known for e in [e for _, e in defs] + flat for x in sp.sympify(e).free_symbols):
        return None
    printer = _NumPyPrinter(dict(_SETTINGS))
    lines = [
        "def _compiled(_args, _values):",
        f"    [{', '.join(s.name for s in q)}] = _args",
        f"    [{', '.join(s.name for s in symbols)}] = _values",
    ]
    lines += [f"    {s.name} = {_text(printer, e)}" for s, e in defs]
    lines.append(f"    return [{', '.join(_text(printer, sp.sympify(e)) for e in flat)}]")
    namespace = {"numpy": np}
    exec(compile("\n".join(lines) + "\n", "<gravsym.derivation.numeric>", "exec"), namespace)  # noqa: S102 - our own printed code
    return namespace["_compiled"]


def compile_matrix(definitions, matrix, q: Sequence[sp.Symbol], symbols: Sequence[sp.Symbol] = ()) -> Callable:
    """``f(q, values=()) -> array (..., rows, cols)`` evaluating ``matrix`` at a batch of ``q``.

    ``q`` has shape ``(..., N)``; ``values`` gives numbers for ``symbols`` (e.g. parameters).
    """
    m = sp.Matrix(matrix)
    rows, cols = m.shape
    flat = list(m)
    defs = [(s, _float_constants(e)) for s, e in needed_definitions(list(definitions), flat)]
    flat = [_float_constants(e) for e in flat]
    fn = _compiled(q, symbols, defs, flat)
    if fn is None:
        fn = numpy_lambdify([list(q), list(symbols)], flat, cse=lambda exprs: (defs, list(exprs)))
    n = len(q)

    def evaluate(qv, values=()):
        qa = np.asarray(qv, dtype=float)
        batch = qa.shape[:-1]
        if qa.shape[-1] != n:
            raise ValueError(f"q has {qa.shape[-1]} coordinates, expected {n}")
        cols_q = [qa[..., i] for i in range(n)]
        out = fn(cols_q, list(values))
        res = np.empty(batch + (rows * cols,))
        for i, v in enumerate(out):
            res[..., i] = v
        return res.reshape(batch + (rows, cols))

    return evaluate
