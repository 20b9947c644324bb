"""Fast numeric evaluation of a :class:`~gravsym.derivation.gravity.GravityModel`'s expressions.

SymPy's ``lambdify`` prints the code; the model's own definitions are handed to it as the
common subexpressions (its ``cse`` hook), pruned to those the requested expressions need.
Used by the rank test, ``verify`` and the benchmarks; generated code for users comes from
:mod:`gravsym.codegen`.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
import sympy as sp
from sympy.printing.numpy import NumPyPrinter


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
    printer = NumPyPrinter({"fully_qualified_modules": True, "inline": True, "allow_unknown_functions": True})
    return sp.lambdify(args, expr, modules=[{"numpy": np}], printer=printer, cse=cse)


def compile_matrix(definitions, matrix, q: Sequence[sp.Symbol], symbols: Sequence[sp.Symbol] = ()) -> Callable:
    """``f(q, values=()) -> array (..., rows, cols)`` evaluating ``matrix`` at a batch of ``q``.

    ``q`` has shape ``(..., N)``; ``values`` gives numbers for ``symbols`` (e.g. parameters).
    """
    m = sp.Matrix(matrix)
    rows, cols = m.shape
    flat = list(m)
    defs = [(s, _float_constants(e)) for s, e in needed_definitions(list(definitions), flat)]
    flat = [_float_constants(e) for e in flat]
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
