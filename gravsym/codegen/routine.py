"""One language-free routine per generated function: CSE done once, printers only render.

A :class:`Routine` holds, for one function, the assignments to emit in order (the sine and
cosine of each joint first, each computed once; then the common subexpressions found by
SymPy's ``cse``) and the output expressions. Small integer powers are rewritten as
products (SymPy's ``create_expand_pow_optimization``), so printers never emit ``pow``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import sympy as sp
from sympy.codegen.rewriting import create_expand_pow_optimization

from ..derivation.gravity import GravityModel
from ..derivation.numeric import needed_definitions

_expand_pow = create_expand_pow_optimization(4)


@dataclass(frozen=True)
class Routine:
    """What one generated function computes.

    Attributes
    ----------
    name : str
        ``gravity``, ``gravity_beta`` or ``base_regressor``.
    inputs : tuple of (str, tuple of sympy.Symbol)
        Array arguments in order, e.g. ``(("q", (q1, ..., qN)), ("beta", (beta1, ...)))``.
    output : str
        Name of the output array.
    trig : tuple of (sympy.Symbol, sympy.Expr)
        ``s_i = sin(q_i)``, ``c_i = cos(q_i)`` needed by this routine.
    assignments : tuple of (sympy.Symbol, sympy.Expr)
        Temporaries in evaluation order.
    outputs : tuple of sympy.Expr
        The output array, flattened row-major.
    shape : tuple of int
        Shape of the output array.
    """

    name: str
    inputs: tuple[tuple[str, tuple[sp.Symbol, ...]], ...]
    output: str
    trig: tuple[tuple[sp.Symbol, sp.Expr], ...]
    assignments: tuple[tuple[sp.Symbol, sp.Expr], ...]
    outputs: tuple[sp.Expr, ...]
    shape: tuple[int, ...]

    def counts(self) -> dict[str, int]:
        """Multiplications, additions (and subtractions) and trigonometric calls."""
        exprs = [e for _, e in self.assignments] + list(self.outputs)
        mul = add = 0
        for e in exprs:
            ops = sp.count_ops(e, visual=True)
            if ops == 0:
                continue
            for op, n in ops.as_coefficients_dict().items():
                name = str(op)
                if name in ("MUL", "DIV", "POW", "NEG"):
                    mul += int(n)
                elif name in ("ADD", "SUB"):
                    add += int(n)
        return {"mul": mul, "add": add, "trig": len(self.trig)}


def beta_symbols(model: GravityModel) -> tuple[sp.Symbol, ...]:
    return tuple(sp.Symbol(f"beta{k}", real=True) for k in range(model.base.count))


def _substitute_nested(model: GravityModel, exprs):
    """Substitute non-trigonometric definitions without expanding (nested trees)."""
    trig = {s for s, _ in model.trig}
    subs = {}
    for s, e in needed_definitions(model.definitions, exprs):
        if s not in trig:
            subs[s] = e.xreplace(subs)
    return [sp.sympify(e).xreplace(subs) for e in exprs]


def _routine(model: GravityModel, name: str, inputs, output: str, exprs, shape) -> Routine:
    full = _substitute_nested(model, exprs)
    trig_syms = {s for s, _ in model.trig}
    taken = {s.name for e in full for s in e.free_symbols}
    prefix = "t"
    while any(re.fullmatch(rf"{prefix}\d+", n) for n in taken):
        prefix = "t" + prefix
    # plain cse: its "basic" optimizations factor constants out and cost ~15% more operations here
    repl, reduced = sp.cse(full, symbols=sp.numbered_symbols(prefix, real=True), order="canonical")
    repl = [(s, _expand_pow(e)) for s, e in repl]
    reduced = [_expand_pow(e) for e in reduced]
    used = set()
    for e in [e for _, e in repl] + reduced:
        used |= e.free_symbols
    trig = tuple((s, e) for s, e in model.trig if s in used and s in trig_syms)
    return Routine(name, tuple(inputs), output, trig, tuple(repl), tuple(reduced), tuple(shape))


def check_numeric_geometry(model: GravityModel) -> None:
    """Generated code computes with numbers: lengths, angles and gravity must have values
    (inertial parameters may stay symbolic: then only ``gravity_beta`` and the regressor are
    written). Raises :class:`~gravsym.errors.UnsupportedError` naming the symbols."""
    from ..errors import UnsupportedError

    geo = sorted(s.name for s in model.description.geometry_symbols())
    if geo:
        raise UnsupportedError(model.description.source, f"generated code needs numbers for the geometry and gravity symbols ({', '.join(geo)}): "
                                                         "give them values in [constants] (or use the numeric variant)")


def routines(model: GravityModel) -> dict[str, Routine]:
    """The three routines of the generated code.

    ``gravity`` (parameters built in; only for a numeric robot), ``gravity_beta`` (base
    parameters at run time) and ``base_regressor`` (``Y_b``, row-major ``N x B``). All
    compute ``tau_g = dV/dq``, the torque that holds the robot static.
    """
    if model.base is None:
        raise ValueError("code generation needs the base parameters (derive(..., base=True))")
    check_numeric_geometry(model)
    q = tuple(model.q)
    beta = beta_symbols(model)
    N, B = model.dof, model.base.count
    Yb = sp.Matrix(model.Yb)
    out = {}
    numeric = all(sp.sympify(v).is_number for v in model.base.beta)
    if numeric:
        out["gravity"] = _routine(model, "gravity", [("q", q)], "tau", list(model.tau), (N,))
    tau_beta = [sum((Yb[i, k] * beta[k] for k in range(B)), sp.Integer(0)) for i in range(N)]
    out["gravity_beta"] = _routine(model, "gravity_beta", [("q", q), ("beta", beta)], "tau", tau_beta, (N,))
    out["base_regressor"] = _routine(model, "base_regressor", [("q", q)], "Y", list(Yb), (N, B))
    return out


def measured_routine(model: GravityModel, plan) -> Routine:
    """``gravity_measured``: ``tau_g(q) = Y_b(q) A^+ c`` with the plan's measured torques ``c``
    as run-time inputs (:mod:`gravsym.measure.plan`); ``A^+`` is built in, from the plan's postures."""
    import numpy as np

    from ..measure.plan import check_plan, numeric_stack

    check_numeric_geometry(model)
    A = numeric_stack(model, plan)
    check_plan(model, plan, A)
    Ap = np.linalg.pinv(A)
    c = tuple(sp.Symbol(f"_measured{k}", real=True) for k in range(len(plan)))  # not c<k>: those are cosines
    beta = [sum((sp.Float(float(Ap[k, i]), 17) * c[i] for i in range(len(plan)) if Ap[k, i] != 0), sp.Integer(0))
            for k in range(model.base.count)]
    Yb = sp.Matrix(model.Yb)
    N, B = model.dof, model.base.count
    tau = [sum((Yb[i, k] * beta[k] for k in range(B)), sp.Integer(0)) for i in range(N)]
    return _routine(model, "gravity_measured", [("q", tuple(model.q)), ("c", c)], "tau", tau, (N,))
