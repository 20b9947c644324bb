"""Gravity torque ``tau_g(q)``, its regressor ``Y(q)`` and the potential energy.

Sign convention: ``tau_g(q)`` is the torque the actuators apply to hold the robot static, i.e.
``dV/dq``, the same quantity as ``pinocchio.computeGeneralizedGravity(model, data, q)``.

Two independent routes
----------------------
*Recursive* (:func:`derive`): gravity is carried from the base to every body frame
(:math:`g_k = R_k^T g_{p(k)}`); subtree masses :math:`M_k` and first moments :math:`H_k`
(about the origin of frame ``k``, in frame ``k``) are accumulated from the leaves,

.. math:: M_k = m_k + \\sum_{c} M_c, \\qquad H_k = mc_k + \\sum_{c} (M_c\\, p_c + R_c H_c),

and projected on the joint axis :math:`a_k`: :math:`\\tau_k = -a_k \\cdot (H_k \\times g_k)`
(revolute), :math:`\\tau_k = -M_k\\, g_k \\cdot a_k` (prismatic). The regressor uses
:math:`w_j = g_j \\times a_j` carried down the subtree of joint ``j``,
:math:`w^{(k)}_j = R_k^T w^{(p(k))}_j`, :math:`s^{(k)}_j = s^{(p(k))}_j + p_k \\cdot w^{(p(k))}_j`,
giving :math:`Y_{j,m_k} = -s^{(k)}_j` and :math:`Y_{j,mc_k} = -w^{(k)}_j`. Every non-trivial
intermediate becomes a named definition (common subexpressions are kept, never expanded), so
the cost grows with the number of (joint, descendant) pairs, not with the expanded size.

*Potential energy* (:func:`tau_from_potential`): :math:`V = -g^T \\sum_k (m_k p_{0k} + R_{0k}\\, mc_k)`
from the world transforms, differentiated. Used by the identity tests and as the naive
reference in ``bench/derive.py``.

Dependent (mimic) coordinates are projected by virtual work, :math:`\\tau_a = J^T \\tau_{tree}`
with :math:`J = \\partial\\theta/\\partial q`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import sympy as sp

from .kinematics import coordinate_jacobian, local_transform, world_transforms
from ..model import JointKind, RobotDescription, is_closed_form


@dataclass(frozen=True)
class BaseParameters:
    """The minimal identifiable parameter set ``beta = K pi``.

    Attributes
    ----------
    indices : tuple of int
        Columns of ``Y`` kept as the base regressor ``Y_b`` (each base parameter's leading
        parameter).
    names : tuple of str
        ``<leading parameter name>`` with a trailing ``R`` when other parameters are regrouped
        into it (Khalil's notation).
    K : sympy.ImmutableMatrix
        ``B x P`` grouping matrix, exact (rational or symbolic) when ``exact`` is true.
    beta : tuple of sympy.Expr
        ``K pi``: values (numeric robot) or expressions in the parameter symbols.
    exact : bool
        Whether ``K`` was obtained in exact arithmetic (otherwise it is numeric, and says so).
    reason : str
        Why the grouping is numeric (empty when exact): a closed-form loop closure, or the
        constant angles that are not multiples of pi/12, each with its distance to the
        nearest one.
    """

    indices: tuple[int, ...]
    names: tuple[str, ...]
    K: sp.ImmutableMatrix
    beta: tuple[sp.Expr, ...]
    exact: bool
    reason: str = ""

    @property
    def count(self) -> int:
        return len(self.indices)


@dataclass(frozen=True)
class GravityModel:
    """``tau_g(q)``, ``Y(q)`` and the base parameters of one description.

    ``tau`` and ``Y`` are written in terms of ``definitions``: ``(symbol, expression)`` pairs in
    evaluation order (the trigonometric functions of each joint first, then the recursion's
    intermediates). :meth:`tau_expanded` and :meth:`Y_expanded` substitute them.

    ``tau_g`` is the torque that holds the robot static, ``dV/dq``, in N m (revolute) or N
    (prismatic), for the independent coordinates ``q`` in :attr:`joint_names` order.
    """

    description: RobotDescription
    q: tuple[sp.Symbol, ...]
    pi: tuple[sp.Expr, ...]
    parameter_names: tuple[str, ...]
    definitions: tuple[tuple[sp.Symbol, sp.Expr], ...]
    tau: sp.ImmutableMatrix
    Y: sp.ImmutableMatrix
    trig: tuple[tuple[sp.Symbol, sp.Expr], ...]
    base: BaseParameters | None = None
    """Computed by :func:`gravsym.derivation.base.base_parameters`."""

    @property
    def dof(self) -> int:
        return len(self.q)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.description.joint_names

    @property
    def Yb(self) -> sp.ImmutableMatrix:
        """Base regressor ``Y_b(q)``, columns :attr:`BaseParameters.indices` of ``Y``."""
        if self.base is None:
            raise ValueError("model derived without base parameters")
        return sp.ImmutableMatrix(self.Y.extract(list(range(self.Y.rows)), list(self.base.indices)))

    def expand_definitions(self, expr):
        """Substitute every definition into ``expr`` (full expressions in ``sin(q_i)``, ...)."""
        subs = {}
        for sym, e in self.definitions:
            subs[sym] = e.xreplace(subs)
        return sp.sympify(expr).xreplace(subs)

    def tau_expanded(self) -> sp.Matrix:
        """``tau_g(q)`` as full expressions (dV/dq, the holding torque)."""
        return sp.Matrix(self.expand_definitions(self.tau))

    def Y_expanded(self) -> sp.Matrix:
        """``Y(q)`` as full expressions, ``tau_g = Y pi``."""
        return sp.Matrix(self.expand_definitions(self.Y))

    def __repr__(self) -> str:  # pragma: no cover - display only
        b = "-" if self.base is None else self.base.count
        return f"<GravityModel {self.description.name}: {self.dof} dof, {len(self.pi)} parameters, {b} base>"


def _mul(A, B) -> sp.Matrix:
    """``A * B`` of small symbolic matrices, the same expressions as SymPy's product (a sum of
    the products, zeros left out) without its conversion of both to a domain matrix and back,
    which is most of the derivation's time."""
    n, m, k = A.shape[0], A.shape[1], B.shape[1]
    a, b = A.tolist(), B.tolist()
    bnz = [[x != 0 for x in row] for row in b]
    out = []
    for i in range(n):
        ai = a[i]
        nz = [j for j in range(m) if ai[j] != 0]  # a projection J^T is mostly zeros: O(nonzeros), not O(n^3)
        for c in range(k):
            out.append(sp.Add(*[ai[j] * b[j][c] for j in nz if bnz[j][c]]))
    return sp.Matrix(n, k, out)


def _dot(u, v) -> sp.Expr:
    """``u.dot(v)`` of two 3-vectors, the same expression (a sum of the products) without
    SymPy's conversion of both to a domain matrix and back."""
    return sp.Add(*[x * y for x, y in zip(u, v) if x != 0 and y != 0])


class _Definitions:
    """Collects intermediate definitions; keeps atoms and zeros as they are."""

    def __init__(self, taken: set[str], prefix: str = "x"):
        while any(n.startswith(prefix) for n in taken):
            prefix = "_" + prefix
        self.prefix = prefix
        self.items: list[tuple[sp.Symbol, sp.Expr]] = []

    def __call__(self, expr) -> sp.Expr:
        expr = sp.sympify(expr)
        if (
            expr.is_Atom
            or not expr.free_symbols
            or (expr.is_Mul and len(expr.args) == 2 and expr.args[0].is_Number and expr.args[1].is_Atom)
        ):
            return expr
        sym = sp.Symbol(f"{self.prefix}{len(self.items)}", real=True)
        self.items.append((sym, expr))
        return sym

    def vector(self, v) -> sp.Matrix:
        return sp.Matrix([self(e) for e in v])


MAX_ANGLE_DENOMINATOR = 4
"""Largest common denominator of a coordinate's mimic multipliers whose angles are written
exactly through ``sin(q/D)``, ``cos(q/D)``; a larger one gives the dependent angle a
trigonometric pair of its own (exact identities still hold; the grouping may be numeric)."""


def _trig_symbols(description: RobotDescription, taken: set[str]):
    """``(sin, cos)`` symbol pairs per revolute tree joint, shared by mimics.

    Every revolute coordinate ``q_i`` gets ``s_i = sin(q_i)``, ``c_i = cos(q_i)``. A dependent
    joint whose angle is a rational linear combination of revolute coordinates plus a constant
    (a URDF mimic ``theta = a q + b`` with any rational ``a``, a parallelogram) gets its sine and
    cosine as polynomials in those symbols: with :math:`D_i` the least common denominator of
    the coefficients of :math:`q_i`, the trigonometric symbols of :math:`q_i` are those of
    :math:`q_i / D_i` (``s_i_D = sin(q_i/D_i)``), and ``s_i``, ``c_i`` and every mimic's sine and
    cosine are exact polynomials in them (:func:`sympy.expand_trig`), so that the one circle
    relation per coordinate stays the only relation (exact proofs, rational points), for
    :math:`D_i \\le` :data:`MAX_ANGLE_DENOMINATOR`; other dependent angles get a pair of their
    own. A joint whose angle is a constant (multiplier 0) gets the numbers ``sin(b)``, ``cos(b)``.
    """
    q = dict(zip(description.joint_names, description.coordinates()))
    thetas = description.joint_coordinates()
    sp_, cp = "s", "c"
    while any(re.fullmatch(rf"(?:{sp_}|{cp})(?:m?\d+|\d+_\d+)", n) for n in taken):
        sp_, cp = "_" + sp_, "_" + cp
    revolute = [qi for name, qi in q.items() if description.joint(name).kind.is_revolute]
    # sin(D x) in sin x, cos x has degree D: beyond a few, the polynomial costs accuracy and size,
    # so D collects the denominators (smallest first) while it stays within MAX_ANGLE_DENOMINATOR;
    # an angle whose coefficient it does not clear gets a (sin, cos) pair of its own
    dens: dict[sp.Symbol, set[int]] = {qi: set() for qi in revolute}
    for k, j in enumerate(description.joints):
        coeffs = _linear_coefficients(thetas[k], set(revolute)) if j.kind.is_revolute else None
        for qi, a in (coeffs or {}).items():
            dens[qi].add(int(sp.Rational(a).q))
    denominators = {}
    for qi, ds in dens.items():
        D = 1
        for d in sorted(ds):
            if int(sp.ilcm(D, d)) <= MAX_ANGLE_DENOMINATOR:
                D = int(sp.ilcm(D, d))
        denominators[qi] = D
    defs: list[tuple[sp.Symbol, sp.Expr]] = []
    expanded: list[tuple[sp.Symbol, sp.Expr]] = []
    per_joint: list[tuple[sp.Expr, sp.Expr] | None] = []
    own: dict[sp.Symbol, tuple[sp.Symbol, sp.Symbol]] = {}
    base_trig: dict[sp.Symbol, tuple[sp.Symbol, sp.Symbol, int]] = {}  # q_i -> (sin, cos of q_i/D_i, D_i)
    for i, (name, qi) in enumerate(q.items(), start=1):
        if description.joint(name).kind.is_revolute:
            s, c = sp.Symbol(f"{sp_}{i}", real=True), sp.Symbol(f"{cp}{i}", real=True)
            own[qi] = (s, c)
            D = denominators[qi]
            if D == 1:
                defs += [(s, sp.sin(qi)), (c, sp.cos(qi))]
                base_trig[qi] = (s, c, 1)
            else:
                sd, cd = sp.Symbol(f"{sp_}{i}_{D}", real=True), sp.Symbol(f"{cp}{i}_{D}", real=True)
                defs += [(sd, sp.sin(qi / D)), (cd, sp.cos(qi / D))]
                base_trig[qi] = (sd, cd, D)
                ss, cc = _multiple_angle(D, sd, cd)
                expanded += [(s, ss), (c, cc)]
    extra = 0
    shared: dict[sp.Expr, tuple[sp.Expr, sp.Expr]] = {}  # one pair per distinct dependent angle
    for k, j in enumerate(description.joints):
        if not j.kind.is_revolute:
            per_joint.append(None)
            continue
        th = thetas[k]
        if th in shared:
            per_joint.append(shared[th])
        elif th in own:
            per_joint.append(own[th])
        elif (-th) in own:
            s, c = own[-th]
            per_joint.append((-s, c))
        elif not th.free_symbols:  # a mimic with multiplier 0: a constant angle
            per_joint.append((sp.sin(th), sp.cos(th)))
        else:
            extra += 1
            s, c = sp.Symbol(f"{sp_}m{extra}", real=True), sp.Symbol(f"{cp}m{extra}", real=True)
            lin = _linear_trig(th, base_trig)
            if lin is None and is_closed_form(th):
                # a closed form (atan2, sqrt): sin and cos of it are algebraic expressions, plain definitions
                expanded += [(s, sp.sin(th)), (c, sp.cos(th))]
            elif lin is None:  # its own pair, of the argument without a leading minus sign
                sign = -1 if th.could_extract_minus_sign() else 1
                defs += [(s, sp.sin(sign * th)), (c, sp.cos(sign * th))]
                shared[th] = (sign * s, c)
                per_joint.append(shared[th])
                continue
            else:  # a rational combination of revolute coordinates: products of their sin/cos
                expanded += [(s, lin[0]), (c, lin[1])]
            shared[th] = (s, c)
            per_joint.append((s, c))
    return defs, expanded, per_joint


def _multiple_angle(n: int, s, c):
    """``(sin(n x), cos(n x))`` as polynomials in ``s = sin x``, ``c = cos x`` (exact)."""
    x = sp.Dummy("x", real=True)
    out = []
    for f in (sp.sin, sp.cos):
        e = sp.expand(sp.expand_trig(f(n * x)))
        out.append(e.xreplace({sp.sin(x): s, sp.cos(x): c}))
    return tuple(out)


def _linear_coefficients(th, revolute: set):
    """``{q_i: a_i}`` when ``th`` is ``sum a_i q_i + b`` with rational ``a_i`` over revolute
    coordinates and a constant ``b``; else None."""
    if is_closed_form(th):
        return None  # atan2, sqrt, ...: a nonlinear closure
    th = sp.expand(th)
    qs = th.free_symbols
    if not qs or not qs <= revolute:
        return None
    poly = sp.Poly(th, *sorted(qs, key=lambda x: x.name))
    if poly.total_degree() > 1:
        return None
    coeffs = {qi: poly.coeff_monomial(qi) for qi in qs}
    if not all(a.is_Rational for a in coeffs.values()):
        return None
    return coeffs


def _linear_trig(th, base_trig: dict):
    """``(sin th, cos th)`` as polynomials in the coordinates' trigonometric symbols when ``th``
    is a rational combination of revolute coordinates plus a constant (mimics, parallelograms,
    pantographs); else None. ``base_trig`` maps ``q_i`` to the symbols of ``sin(q_i/D_i)``,
    ``cos(q_i/D_i)`` and ``D_i``, the common denominator of ``q_i``'s coefficients."""
    coeffs = _linear_coefficients(th, set(base_trig))
    if coeffs is None:
        return None
    if any(not (a * base_trig[qi][2]).is_Integer for qi, a in coeffs.items()):
        return None  # a denominator above MAX_ANGLE_DENOMINATOR: the angle has a pair of its own
    const = sp.expand(th) - sum(a * qi for qi, a in coeffs.items())
    u = {qi: sp.Dummy(f"u_{qi}", real=True) for qi in coeffs}
    arg = sum(sp.Integer(a * base_trig[qi][2]) * u[qi] for qi, a in coeffs.items()) + const
    trig = {}
    for qi, (s, c, _) in base_trig.items():
        if qi in u:
            trig[sp.sin(u[qi])] = s
            trig[sp.cos(u[qi])] = c
    out = []
    for f in (sp.sin, sp.cos):
        e = sp.expand(sp.expand_trig(f(arg)))
        e = e.xreplace(trig)
        if any(a.free_symbols for a in e.atoms(sp.sin, sp.cos)):
            return None
        out.append(e)
    return tuple(out)


def derive_tree(description: RobotDescription, *, regressor: bool = True) -> GravityModel:
    """Derive ``tau_g(q)`` and ``Y(q)`` recursively (without the base parameters: see
    :func:`gravsym.derivation.derive`).

    Parameters
    ----------
    description : RobotDescription
        An open tree, or a closed chain: its passive joints are solved from the loops first
        (:func:`gravsym.derivation.closed_chain.solve`) and gravity is projected to the actuated joints
        by virtual work.

    regressor : bool
        ``False``: ``tau_g`` only, ``Y`` left empty (``0 x 0``): the run-time gravity routine
        (:func:`gravsym.codegen.routine.gravity_g_routine`) needs no regressor, and with a
        symbolic gravity vector it is most of the work.

    Returns
    -------
    GravityModel
        ``tau_g = Y(q) pi`` with ``tau_g = dV/dq``, the torque that holds the robot static
        (Pinocchio's ``computeGeneralizedGravity``).

    Notes
    -----
    .. math:: \\tau_g(q) = \\frac{\\partial V}{\\partial q} = Y(q)\\,\\pi, \\qquad
              V = -g^T \\sum_k \\left(m_k\\, p_{0k} + R_{0k}\\, mc_k\\right)
    """
    desc = description
    if desc.is_closed:
        from .closed_chain import solve

        desc = solve(desc)
    taken = {s.name for s in desc.symbols()} | {q.name for q in desc.coordinates()}
    trig_defs, lin_defs, trig = _trig_symbols(desc, taken)
    d = _Definitions(taken | {s.name for s, _ in trig_defs + lin_defs})
    n = len(desc.joints)
    parents = desc.parent_index()
    thetas = desc.joint_coordinates()
    children: list[list[int]] = [[] for _ in range(n)]
    for k, p in enumerate(parents):
        if p >= 0:
            children[p].append(k)

    # Local transforms, gravity in every frame (forward recursion).
    R, p = [], []
    for k, j in enumerate(desc.joints):
        r, t = local_transform(j, thetas[k], trig=trig[k])
        R.append(r)
        p.append(sp.Matrix([d(e) for e in t]))
    g0 = sp.Matrix(desc.gravity)
    g: list[sp.Matrix] = []
    for k in range(n):
        gp = g0 if parents[k] < 0 else g[parents[k]]
        g.append(d.vector(_mul(R[k].T, gp)))
    axes = [sp.Matrix(j.axis) for j in desc.joints]

    # tau by the subtree first moments (backward recursion), with the parameters.
    bodies = desc.moving_bodies
    M: list[sp.Expr] = [sp.Integer(0)] * n
    H: list[sp.Matrix] = [sp.zeros(3, 1)] * n
    for k in reversed(range(n)):
        inert = bodies[k].inertial
        mk = inert.mass
        hk = sp.Matrix(inert.first_moment)
        for c in children[k]:
            mk = mk + M[c]
            hk = hk + M[c] * p[c] + _mul(R[c], H[c])
        M[k] = d(mk)
        H[k] = d.vector(hk)
    # tau_k = -a_k . (H_k x g_k) (revolute), -M_k g_k . a_k (prismatic). A revolute child c about
    # a parallel axis (R_c^T a_k = a_c, as along a UR arm's shoulder, elbow and wrist 1)
    # contributes -a_k . (R_c H_c x g_k) = -(R_c^T a_k) . (H_c x g_c) = tau_c, so
    # tau_k = -a_k . (u_k x g_k) + sum of those tau_c, u_k being H_k without their R_c H_c: an
    # addition instead of rotating their first moments. Taken where nothing else needs H_k
    # (parents come first, so each joint knows whether its parent's vector takes H_k).
    direct = [
        -M[k] * _dot(g[k], axes[k]) if j.kind is JointKind.PRISMATIC else -_dot(axes[k], H[k].cross(g[k]))
        for k, j in enumerate(desc.joints)
    ]
    par = {
        k: [
            c
            for c in children[k]
            if desc.joints[c].kind is not JointKind.PRISMATIC
            and all(sp.expand(e) == 0 for e in _mul(R[c].T, axes[k]) - axes[c])
        ]
        for k, j in enumerate(desc.joints)
        if j.kind is not JointKind.PRISMATIC
    }
    short, need_h = [False] * n, [False] * n  # need_h[k]: an ancestor's vector contains H_k
    for k in range(n):
        up = parents[k]
        if up >= 0:
            uses_h = up in par and direct[up] != 0 and (not short[up] or k not in par[up])
            need_h[k] = need_h[up] or uses_h
        short[k] = bool(par.get(k)) and not need_h[k] and direct[k] != 0
    tau_tree: list = [None if short[k] else d(direct[k]) for k in range(n)]
    for k in reversed(range(n)):
        if short[k]:
            u = sp.Matrix(bodies[k].inertial.first_moment)
            for c in children[k]:
                u = u + M[c] * p[c] + (sp.zeros(3, 1) if c in par[k] else _mul(R[c], H[c]))
            tau_tree[k] = d(-_dot(axes[k], d.vector(u).cross(g[k])) + sp.Add(*(tau_tree[c] for c in par[k])))

    # Regressor: w and s carried down each joint's subtree.
    P = 10 * n
    Ytree = sp.zeros(n, P)
    for jj, jnt in enumerate(desc.joints if regressor else ()):
        if jnt.kind is JointKind.PRISMATIC:
            ga = d(-_dot(g[jj], axes[jj]))
            stack = [jj]
            while stack:
                k = stack.pop()
                Ytree[jj, 10 * k] = ga
                stack.extend(children[k])
            continue
        w = {jj: d.vector(g[jj].cross(axes[jj]))}
        s = {jj: sp.Integer(0)}
        stack = list(children[jj])
        while stack:
            k = stack.pop()
            wp, sp_ = w[parents[k]], s[parents[k]]
            w[k] = d.vector(_mul(R[k].T, wp))
            s[k] = d(sp_ + _dot(p[k], wp))
            stack.extend(children[k])
        for k in w:
            Ytree[jj, 10 * k] = -s[k]
            for i in range(3):
                Ytree[jj, 10 * k + 1 + i] = -w[k][i]

    J = coordinate_jacobian(desc)
    tau = sp.ImmutableMatrix(_mul(J.T, sp.Matrix(tau_tree)))
    Y = sp.ImmutableMatrix(_mul(J.T, Ytree)) if regressor else sp.ImmutableMatrix(0, 0, [])
    model = GravityModel(
        description=desc,
        q=desc.coordinates(),
        pi=desc.parameters(),
        parameter_names=desc.parameter_names(),
        definitions=tuple(trig_defs) + tuple(lin_defs) + tuple(d.items),
        tau=tau,
        Y=Y,
        trig=tuple(trig_defs),
    )
    return model


def gravity_scale(model: GravityModel):
    """The gravity magnitude ``G`` when gravity lies along one base axis (else ``None``):
    papers print ``tau = Y_b(q)/G * p`` with ``p = G beta`` in N m."""
    nz = [g for g in model.description.gravity if g != 0]
    if len(nz) != 1:
        return None
    return -nz[0] if sp.sympify(nz[0]).could_extract_minus_sign() else nz[0]


def potential_energy(description: RobotDescription) -> sp.Expr:
    """Potential energy ``V(q)`` in J, from the world transforms (not expanded).

    Notes
    -----
    .. math:: V = -g^T \\sum_k \\left(m_k\\, p_{0k} + R_{0k}\\, mc_k\\right)
    """
    if description.is_closed:
        from .closed_chain import solve

        description = solve(description)
    g0 = sp.Matrix(description.gravity)
    v = sp.Integer(0)
    for (r, pos), body in zip(world_transforms(description), description.moving_bodies):
        inert = body.inertial
        v -= g0.dot(inert.mass * pos + r * sp.Matrix(inert.first_moment))
    return v


def potential_gradient(description: RobotDescription) -> tuple[tuple[tuple[sp.Symbol, sp.Expr], ...], sp.Matrix]:
    r"""``tau_g = dV/dq`` by the potential-energy route, written over definitions.

    The same route as :func:`tau_from_potential` (world transforms, potential energy,
    differentiation), kept as a DAG so that it scales with the chain length: every entry of
    each world transform :math:`(R_{0k}, p_{0k})` is a named definition, and the derivatives
    are carried forward through the definitions by the chain rule,
    :math:`\frac{dx}{dq_i} = \frac{\partial e}{\partial q_i} + \sum_y \frac{\partial e}{\partial y}\frac{dy}{dq_i}`
    for each definition :math:`x = e(y, q)` (SymPy's ``diff`` on each small expression), so
    nothing is expanded or differentiated as a tree (a 20-joint chain's tree takes minutes).

    Only for open trees whose joint coordinates are the independent ones (no mimic, no loop);
    the expressions are in ``sin(q_i)``, ``cos(q_i)``.

    Returns
    -------
    definitions : tuple of (sympy.Symbol, sympy.Expr)
        In evaluation order (names not clashing with the description's symbols).
    tau : sympy.Matrix
        ``dV/dq`` (N x 1) over ``definitions``: the holding torque, Pinocchio's
        ``computeGeneralizedGravity``, in N m or N.
    """
    desc = description
    if desc.is_closed or any(j.dependent for j in desc.joints):
        raise ValueError("potential_gradient needs an open tree without dependent joints")
    q = desc.coordinates()
    index = {qi: i for i, qi in enumerate(q)}
    d = _Definitions({s.name for s in desc.symbols()} | {qi.name for qi in q}, prefix="v")
    parents = desc.parent_index()
    thetas = desc.joint_coordinates()
    world: list[tuple[sp.Matrix, sp.Matrix]] = []
    for k, joint in enumerate(desc.joints):
        r, p = local_transform(joint, thetas[k])
        if parents[k] >= 0:
            rp, pp = world[parents[k]]
            r, p = rp * r, pp + rp * p
        world.append((sp.Matrix(3, 3, [d(e) for e in r]), d.vector(p)))
    g0 = sp.Matrix(desc.gravity)
    v = sp.Integer(0)
    for (r, pos), body in zip(world, desc.moving_bodies):
        v -= g0.dot(body.inertial.mass * pos + r * sp.Matrix(body.inertial.first_moment))
    deriv: dict = {}  # definition -> {coordinate index: its derivative}

    def gradient(e) -> dict:
        deps = [y for y in e.free_symbols if y in deriv]
        wrt = {index[x] for x in e.free_symbols if x in index} | {i for y in deps for i in deriv[y]}
        out = {}
        for i in sorted(wrt):
            terms = [sp.diff(e, q[i])] + [
                sp.diff(e, y) * deriv[y][i] for y in sorted(deps, key=lambda y: y.name) if i in deriv[y]
            ]
            gi = sp.Add(*terms)
            if gi != 0:
                out[i] = gi
        return out

    for sym, e in list(d.items):
        deriv[sym] = {i: d(gi) for i, gi in gradient(e).items()}
    gv = gradient(v)
    return tuple(d.items), sp.Matrix([gv.get(i, sp.Integer(0)) for i in range(len(q))])


def tau_from_potential(description: RobotDescription, *, expand: bool = False) -> sp.Matrix:
    """``tau_g = dV/dq`` by differentiating :func:`potential_energy` (the independent route).

    With ``expand=True`` the energy is expanded first: the naive route of ``bench/derive.py``.
    """
    v = potential_energy(description)
    if expand:
        v = sp.expand(v)
    q = description.coordinates()
    return sp.Matrix([sp.diff(v, qi) for qi in q])


def model_fingerprint(model: GravityModel) -> str:
    """SHA-256 (hex) of what a generated file was built from: the source description's hash,
    the sub-chain, gravity, the joint order and the base parameters with their values (the
    description's, or identified ones: :func:`gravsym.measure.identify.with_base_values`).
    Written as ``<P>_MODEL_SHA256`` / ``MODEL_SHA256`` by :mod:`gravsym.codegen`;
    ``verify --generated`` compares it."""
    import hashlib
    import json

    d = model.description
    doc = {
        "source_sha256": d.source_hash,
        "chain": None if d.chain is None else [d.chain.base, d.chain.tip],
        "gravity": [sp.sstr(g) for g in d.gravity],
        "joints": list(d.joint_names),
        "beta": [[n, sp.sstr(b)] for n, b in zip(model.base.names, model.base.beta)],
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()
