"""One language-free routine per generated function: CSE done once, printers only render.

A :class:`Routine` holds, for one function, the assignments to emit in order (the sine and
cosine of each joint first, each computed once; then the common subexpressions: the
recursion's own definitions, kept as the DAG they are, plus what SymPy's ``cse`` finds
among them, see :func:`_dag_cse`) and the output expressions. Small integer powers are rewritten as
products (as SymPy's ``create_expand_pow_optimization`` does, :func:`_expand_pow`), so printers never emit ``pow``.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass

import sympy as sp

from ..derivation.gravity import GravityModel, model_fingerprint  # noqa: F401 (re-exported for the printers)
from ..derivation.numeric import fast_minus_sign, needed_definitions
from ..progress import progress


def _expand_pow(e, limit: int = 4):
    """``x**k`` for a symbol ``x`` and ``|k| <= 4`` as the unevaluated product ``x*x*...``:
    SymPy's ``create_expand_pow_optimization(4)(e)``, whose module (sympy.codegen.rewriting)
    imports SymPy's C-function, NumPy and SciPy node classes the generator never uses. ``e``
    itself where it has no such power (most assignments: ``replace`` walks and queries every
    node)."""
    stack = [e]
    while stack:
        x = stack.pop()
        if x.is_Pow and x.base.is_symbol and x.exp.is_Integer and abs(x.exp) <= limit:
            break
        stack.extend(x.args)
    else:
        return e
    return e.replace(
        lambda x: x.is_Pow and x.base.is_symbol and x.exp.is_Integer and abs(x.exp) <= limit,
        lambda p: (
            sp.UnevaluatedExpr(sp.Mul(*([p.base] * +p.exp), evaluate=False))
            if p.exp > 0
            else 1 / sp.UnevaluatedExpr(sp.Mul(*([p.base] * -p.exp), evaluate=False))
        ),
    )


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
    scalars: tuple[str, ...] = ()
    """Inputs passed as one number rather than an array (the payload mass ``m``)."""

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


PENDING: dict = {}
"""``(memo, args) -> child``: routines being computed in a forked child (:mod:`gravsym.codegen.parallel`)."""


class _Memo:
    """``functools.lru_cache`` of a routine builder that can also be given a result computed
    elsewhere (:mod:`gravsym.codegen.parallel`): :meth:`put`, :meth:`has`; a call waits for a
    child computing its result."""

    def __init__(self, fn, maxsize: int):
        from collections import OrderedDict

        functools.update_wrapper(self, fn)
        self.fn, self.maxsize, self._d = fn, maxsize, OrderedDict()

    def __call__(self, *args):
        if args not in self._d and (self, args) in PENDING:
            PENDING[self, args].collect()  # computed in a forked child (gravsym.codegen.parallel)
        if args in self._d:
            self._d.move_to_end(args)
            return self._d[args]
        value = self.fn(*args)
        self.put(args, value)
        return value

    def has(self, *args) -> bool:
        return args in self._d or (self, args) in PENDING

    def put(self, args: tuple, value) -> None:
        self._d[args] = value
        self._d.move_to_end(args)
        while len(self._d) > self.maxsize:
            self._d.popitem(last=False)

    def cache_clear(self) -> None:
        self._d.clear()


def memo(maxsize: int):
    return lambda fn: _Memo(fn, maxsize)


def beta_symbols(model: GravityModel) -> tuple[sp.Symbol, ...]:
    return tuple(sp.Symbol(f"beta{k}", real=True) for k in range(model.base.count))


@functools.lru_cache(maxsize=1 << 16)
def _unsigned(e):
    """``(e, 1)``, or ``(-e, -1)`` when SymPy would extract a minus sign from ``e`` (memoised:
    the routines of one model share most definitions, and the test is costly on sums)."""
    return (-e, -1) if e.could_extract_minus_sign() else (e, 1)


@functools.lru_cache(maxsize=1 << 16)
def _fold_constants(e):
    """Each irrational constant subexpression (``-73*sqrt(2)/20000 + 7735484874/10**12``,
    ``sin(3927/2500)``) as one 30-digit Float: one literal in the generated code, correctly
    rounded from the exact value, instead of operations on rounded pieces."""
    if e.is_Atom:
        return e
    if e.is_number:
        return e if e.is_Rational else sp.Float(e.evalf(30), 30)
    args = [_fold_constants(a) for a in e.args]
    return e.func(*args) if any(a is not b for a, b in zip(args, e.args)) else e


def _dag_cse(model: GravityModel, exprs, symbols):
    """Common subexpressions over the recursion's own DAG of definitions.

    The definitions already share what the recursion shares, so they are kept as the DAG they
    are, not expanded into trees for ``cse`` to rediscover (that costs ``ordered`` and
    ``_node_count`` over trees that grow exponentially with the chain length):

    1. identical definitions (after the previous ones are merged, and up to sign: a negated
       definition keeps its sign in its users, where negations cancel or become subtractions)
       become one, and a definition that is a symbol or a number is substituted;
    2. a definition used by one expression only is substituted into it (each at most once, so
       the expressions stay as large as the definitions together);
    3. SymPy's ``cse`` runs once over these small expressions and the outputs, finding what
       they share beyond the recursion's structure (products of sines and cosines, ...);
    4. the assignments are ordered by first use (definition order, each ``cse`` temporary just
       before its first user) and named ``symbols`` in that order: deterministic output.

    Returns ``(assignments, outputs)``.
    """
    trig = {s for s, _ in model.trig}
    alias: dict = {}
    seen: dict = {}
    kept = []
    for s, e in needed_definitions(model.definitions, exprs):
        if s in trig:
            continue
        e = _fold_constants(e)
        e = e.xreplace(alias) if alias else e
        e, sign = _unsigned(e)  # keep -x as a sign in its users: negations cancel there
        if e.is_Atom or not e.free_symbols:
            alias[s] = sign * e
        elif e in seen:
            alias[s] = sign * seen[e]
        else:
            seen[e] = s
            kept.append((s, e))
            if sign < 0:
                alias[s] = -s
    outs = [_fold_constants(sp.sympify(e)).xreplace(alias) for e in exprs]
    uses: dict = {}
    for e in [e for _, e in kept] + outs:
        for x in e.free_symbols:
            uses[x] = uses.get(x, 0) + 1
    inline: dict = {}
    shared = []
    for s, e in kept:
        e = e.xreplace(inline) if inline else e
        if uses.get(s, 0) == 1:
            inline[s] = e
        elif uses.get(s, 0) > 1:
            shared.append((s, e))
    outs = [e.xreplace(inline) for e in outs]
    taken = {x.name for _, e in shared for x in e.free_symbols} | {x.name for e in outs for x in e.free_symbols}
    tmp = "_cse"
    while any(n.startswith(tmp) for n in taken):
        tmp = "_" + tmp
    # plain cse: its "basic" optimizations factor constants out and cost ~15% more operations here
    repl, reduced = sp.cse(
        [e for _, e in shared] + outs, symbols=sp.numbered_symbols(tmp, real=True), order="canonical"
    )
    temps = dict(repl)
    red_shared, outs = reduced[: len(shared)], reduced[len(shared) :]
    value = {}  # a shared definition that cse reduced to one symbol is that symbol
    for (s, _), e in zip(shared, red_shared):
        value[s] = e
    order = []
    done: set = set()

    def emit(sym):
        stack = [(sym, False)]
        while stack:
            x, ready = stack.pop()
            if x in done:
                continue
            e = temps[x] if x in temps else value[x]
            if ready:
                done.add(x)
                order.append((x, e))
                continue
            stack.append((x, True))
            stack.extend(
                (y, False)
                for y in sorted(e.free_symbols, key=lambda y: y.name, reverse=True)
                if (y in temps or y in value) and y not in done
            )

    # only what the outputs reach: substitutions can cancel a definition's every use (a mimic
    # joint's projection subtracting a torque that its parent's torque adds)
    reach: set = set()
    stack = [y for e in outs for y in e.free_symbols if y in temps or y in value]
    while stack:
        x = stack.pop()
        if x not in reach:
            reach.add(x)
            e = temps[x] if x in temps else value[x]
            stack.extend(y for y in e.free_symbols if (y in temps or y in value) and y not in reach)
    for s, _ in shared:
        if s in reach:
            emit(s)
    for e in outs:
        for y in sorted(e.free_symbols, key=lambda y: y.name):
            if y in temps or y in value:
                emit(y)
    # rename in emission order; an assignment that is a bare symbol or a number is substituted
    names = iter(symbols)
    rename: dict = {}
    assignments = []
    for x, e in order:
        e = e.xreplace(rename)
        if e.is_Atom or not e.free_symbols:
            rename[x] = e
            continue
        rename[x] = next(names)
        assignments.append((rename[x], e))
    return assignments, [e.xreplace(rename) for e in outs]


def _routine(model: GravityModel, name: str, inputs, output: str, exprs, shape) -> Routine:
    exprs = [sp.sympify(e) for e in exprs]
    trig_syms = {s for s, _ in model.trig}
    taken = {s.name for s, _ in model.definitions} | {s.name for e in exprs for s in e.free_symbols}
    prefix = "t"
    while any(re.fullmatch(rf"{prefix}\d+", n) for n in taken):
        prefix = "t" + prefix
    with fast_minus_sign():  # SymPy's answers, without building -e for each product
        repl, reduced = _dag_cse(model, exprs, sp.numbered_symbols(prefix, real=True))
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
        raise UnsupportedError(
            model.description.source,
            f"generated code needs numbers for the geometry and gravity symbols ({', '.join(geo)}): "
            "give them values in [constants] (or use the numeric variant)",
        )


def routines(model: GravityModel) -> dict[str, Routine]:
    """The three routines of the generated code.

    ``gravity`` (parameters built in; only for a numeric robot), ``gravity_beta`` (base
    parameters at run time) and ``base_regressor`` (``Y_b``, row-major ``N x B``). All
    compute ``tau_g = dV/dq``, the torque that holds the robot static.

    A pure function of the (immutable) model: the C header, the NumPy module and the
    operation counts of one model share one computation (a small memo of recent models,
    :func:`base_routine`).
    """
    require_base(model)
    check_numeric_geometry(model)
    names = base_routine_names(model)
    forked = [n for n in names if (base_routine, (model, n)) in PENDING]  # collected last: computed meanwhile
    here = [n for n in names if n not in forked and not base_routine.has(model, n)]
    done = (
        {
            n: base_routine(model, n)
            for n in progress(here, desc=f"code generation for {model.description.name} (CSE per routine)")
        }
        if here
        else {}
    )
    return {n: done[n] if n in done else base_routine(model, n) for n in names}


def require_base(model: GravityModel) -> None:
    """Code generation needs the base parameters: ``ValueError`` without them."""
    if model.base is None:
        raise ValueError("code generation needs the base parameters (derive(..., base=True))")


def has_numeric_parameters(model: GravityModel) -> bool:
    """Whether every base parameter is a number: then the routines include ``gravity``."""
    return all(sp.sympify(v).is_number for v in model.base.beta)


def base_routine_names(model: GravityModel) -> tuple[str, ...]:
    """The routines of :func:`routines`, in order."""
    return (("gravity",) if has_numeric_parameters(model) else ()) + ("gravity_beta", "base_regressor")


@memo(maxsize=12)
def base_routine(model: GravityModel, name: str) -> Routine:
    """One of :func:`routines`: ``gravity``, ``gravity_beta`` or ``base_regressor``."""
    require_base(model)
    check_numeric_geometry(model)
    q = tuple(model.q)
    N, B = model.dof, model.base.count
    if name == "gravity" and has_numeric_parameters(model):
        return _routine(model, name, [("q", q)], "tau", list(model.tau), (N,))
    if name == "gravity_beta" and is_derived(model):
        recursion = _beta_recursion(model)
        if recursion is not None:
            return _routine(
                recursion, name, [("q", q), ("beta", beta_symbols(model))], "tau", list(recursion.tau), (N,)
            )
    Yb = sp.Matrix(model.Yb)
    if name == "gravity_beta":
        beta = beta_symbols(model)
        return _routine(
            model,
            name,
            [("q", q), ("beta", beta)],
            "tau",
            [sp.Add(*(Yb[i, k] * beta[k] for k in range(B))) for i in range(N)],
            (N,),
        )
    if name == "base_regressor":
        return _routine(model, name, [("q", q)], "Y", list(Yb), (N, B))
    raise ValueError(f"no base routine {name!r} for {model.description.name}")


def _beta_recursion(model: GravityModel) -> GravityModel | None:
    """The recursion (:func:`gravsym.derivation.gravity.derive_tree`, no regressor) of
    ``model``'s description with each base parameter's leading parameter the symbol
    ``beta<k>`` and every other parameter zero: its ``tau`` is ``Y pi = Y_b beta``, computed
    with the cost of ``gravity`` (the first moments summed up the tree once) instead of the
    ``N x B`` products of ``Y_b beta``. ``None`` when a leading parameter is not a mass or a
    first moment (inertias do not enter gravity)."""
    from dataclasses import replace

    from ..derivation.gravity import derive_tree
    from ..model import Inertial

    d = model.description
    value = dict(zip(model.base.indices, beta_symbols(model)))
    if any(i % 10 >= 4 for i in value):
        return None
    zero = sp.Integer(0)
    bodies = [d.bodies[0]]
    for k, b in enumerate(d.moving_bodies):
        p = [value.get(10 * k + i, zero) for i in range(4)]
        bodies.append(replace(b, inertial=Inertial(p[0], tuple(p[1:]), (zero,) * 6)))
    return derive_tree(replace(d, bodies=tuple(bodies)), regressor=False)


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
    beta = [
        sum((sp.Float(float(Ap[k, i]), 17) * c[i] for i in range(len(plan)) if Ap[k, i] != 0), sp.Integer(0))
        for k in range(model.base.count)
    ]
    Yb = sp.Matrix(model.Yb)
    N, B = model.dof, model.base.count
    tau = [sp.Add(*(Yb[i, k] * beta[k] for k in range(B))) for i in range(N)]
    return _routine(model, "gravity_measured", [("q", tuple(model.q)), ("c", c)], "tau", tau, (N,))


# -- run-time gravity direction and payload (issue 19) ------------------------------------------


def gravity_vector_symbols() -> tuple[sp.Symbol, sp.Symbol, sp.Symbol]:
    """The three components of a run-time gravity vector (``g[0..2]`` in generated code)."""
    return tuple(sp.Symbol(f"_gravity{k}", real=True) for k in range(3))


def payload_symbols() -> tuple[sp.Symbol, tuple[sp.Symbol, sp.Symbol, sp.Symbol]]:
    """The payload mass and centre of mass (``m``, ``c[0..2]`` in generated code)."""
    return sp.Symbol("_payload_m", real=True), tuple(sp.Symbol(f"_payload_c{k}", real=True) for k in range(3))


def without_base(model: GravityModel) -> GravityModel:
    """``model`` without its base parameters: the key of the routines that do not use them
    (``gravity_g``, ``gravity_payload``), the same for the recursion's model (``derive``'s
    ``after_recursion``) and for the model with base parameters that ``derive`` returns."""
    if model.base is None:
        return model
    from dataclasses import replace

    return replace(model, base=None)


def is_derived(model: GravityModel) -> bool:
    """Whether ``model``'s regressor is its description's (a learned model's is not): the
    payload and run-time gravity forms exist only then."""
    return tuple(model.parameter_names) == tuple(model.description.parameter_names())


@memo(maxsize=4)
def gravity_g_routine(model: GravityModel) -> Routine:
    """``gravity_g``: ``tau_g(q, g)`` with the gravity vector ``g`` (m/s^2, base frame) given at
    run time and the description's parameters built in.

    ``tau_g`` is linear in ``g``: the same recursion (:func:`gravsym.derivation.gravity.derive_tree`)
    is run once with a symbolic ``g``, and the result goes through the same CSE as the other
    routines. The base parameters are not used: which parameter combinations are identifiable
    depends on the gravity direction (a vertical first axis carries no gravity), so the built-in
    ``gravity`` of identified base parameters has no run-time-gravity form.

    Notes
    -----
    .. math:: \\tau_g(q, g) = \\sum_{k=1}^3 g_k\\, \\tau_g(q, e_k)
    """
    from dataclasses import replace

    from ..derivation.gravity import derive_tree

    check_numeric_geometry(model)
    g = gravity_vector_symbols()
    mg = derive_tree(replace(model.description, gravity=g), regressor=False)
    return _routine(mg, "gravity_g", [("q", tuple(mg.q)), ("g", g)], "tau", list(mg.tau), (model.dof,))


@memo(maxsize=8)
def payload_routine(model: GravityModel, link: str) -> Routine:
    """``gravity_payload``: ``tau_g(q)`` of the robot (its built-in parameters, as ``gravity``)
    carrying a payload of mass ``m`` (kg) with its centre of mass at ``c`` (m, in ``link``'s
    frame), both given at run time.

    The payload is lumped into the body carrying ``link`` (mass ``m_k + m``, first moment
    ``mc_k + m c_0 + R (m c)`` with ``c_0 + R c`` the point ``c`` in that body's frame) and the
    recursion (:func:`gravsym.derivation.gravity.derive_tree`) is run once on it, without the
    regressor, as for ``gravity_g``: its cost grows with the chain, where the payload
    regressor's columns (``s`` and ``w`` carried from every joint down to the link) grow with
    its square.

    Notes
    -----
    .. math:: \\tau_g(q; m, c) = \\tau_g(q) + Y_p(q)\\,[m,\\; m c]^T
    """
    from dataclasses import replace

    from ..derivation.gravity import derive_tree
    from ..derivation.payload import payload_frame
    from ..model import Inertial

    check_numeric_geometry(model)
    m, c = payload_symbols()
    d = model.description
    if not _own_tau(model):  # identified parameters (with_base_values): their tau plus the payload's
        from ..derivation.payload import payload_regressor

        Yp = payload_regressor(model, link)
        theta = [m] + [m * ci for ci in c]
        exprs = [model.tau[i] + sp.Add(*(Yp[i, j] * theta[j] for j in range(4))) for i in range(model.dof)]
        r = _routine(
            model, "gravity_payload", [("q", tuple(model.q)), ("m", (m,)), ("c", c)], "tau", exprs, (model.dof,)
        )
        return replace(r, scalars=("m",))
    k, c0, R = payload_frame(d, link)
    mc = R * sp.Matrix([m * ci for ci in c]) + m * c0
    body = d.bodies[k + 1]  # the root body first
    inert = body.inertial
    loaded = Inertial(inert.mass + m, tuple(h + x for h, x in zip(inert.first_moment, mc)), inert.inertia)
    bodies = d.bodies[: k + 1] + (replace(body, inertial=loaded),) + d.bodies[k + 2 :]
    mp = derive_tree(replace(d, bodies=bodies), regressor=False)
    r = _routine(mp, "gravity_payload", [("q", tuple(mp.q)), ("m", (m,)), ("c", c)], "tau", list(mp.tau), (model.dof,))
    return replace(r, scalars=("m",))


def _own_tau(model: GravityModel) -> bool:
    """Whether ``model.tau`` is its description's recursion (the same definitions, in order),
    not identified parameters built in (:func:`gravsym.measure.identify.with_base_values`)."""
    from ..derivation.gravity import derive_tree

    own = derive_tree(model.description, regressor=False)
    return own.tau == model.tau and own.definitions == model.definitions[: len(own.definitions)]


# -- run-time human arm (issue 33) ------------------------------------------------------------


def arm_support_symbol() -> sp.Symbol:
    """The support level ``s`` of ``gravity_arm`` (``s`` in generated code)."""
    return sp.Symbol("_arm_support", real=True)


@memo(maxsize=4)
def arm_routine(model: GravityModel, arm) -> Routine:
    """``gravity_arm``: ``tau_g(q)`` of the robot (its built-in parameters, as ``gravity``) plus
    the fraction ``s`` (the support level, 0..1) of the torque holding the user's arm
    (:class:`~gravsym.io.arm.ArmModel`: its segments' masses, centre-of-mass distances and
    lengths in ``arm``, three numbers per segment), both given at run time.

    Notes
    -----
    .. math:: \\tau(q; arm, s) = \\tau_g(q) + s \\sum_i Y_{p,i}(q)\\,[m_i,\\; m_i c_i]^T
    """
    from dataclasses import replace

    from ..derivation.arm import arm_symbols, arm_torque

    check_numeric_geometry(model)
    x = arm_symbols(arm)
    s = arm_support_symbol()
    ta = arm_torque(model, arm, x)
    exprs = [model.tau[i] + s * ta[i] for i in range(model.dof)]
    r = _routine(model, "gravity_arm", [("q", tuple(model.q)), ("arm", x), ("s", (s,))], "tau", exprs, (model.dof,))
    return replace(r, scalars=("s",))
