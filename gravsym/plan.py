"""Measurement plans: which static torques fix the gravity model, and the model in
measurement form.

A plan is a list of measurements ``(posture, joint)``: the static torque of one joint at one
posture. Stacking the corresponding rows of the base regressor gives ``A`` (K x B) with
``c = A beta`` for the measured torques ``c``. When ``A`` has full column rank the plan fixes
the model, and

.. math:: \\tau_g(q) = Y_b(q)\\,\\beta = Y_b(q)\\,A^{+} c = W(q)\\,c,

the gravity model in *measurement form*: no mass is identified, the measured torques enter
directly (the Moubarak exoskeleton's eight measurements, eqs. 4-11, are such a ``W``). With
exact postures (multiples of pi/12) and K = B, ``W`` is exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from .errors import GravsymError
from .gravity import GravityModel

__all__ = ["Measurement", "PlanError", "stacked_regressor", "check_plan", "measurement_form", "MOUBARAK_PLAN"]


class PlanError(GravsymError):
    """A plan that does not fix the model (the message names what stays unidentified)."""


@dataclass(frozen=True)
class Measurement:
    """The static torque of joint ``joint`` (0-based, in the model's coordinate order) at ``posture``."""

    posture: tuple
    joint: int


MOUBARAK_PLAN = tuple(Measurement(p, j) for j, p in [
    (3, (0, 0, 0, 0)), (3, (0, -sp.pi / 2, 0, 0)), (2, (0, 0, 0, 0)), (2, (0, 0, -sp.pi / 2, 0)),
    (1, (0, 0, 0, 0)), (1, (0, -sp.pi / 2, 0, 0)), (0, (0, 0, 0, 0)), (0, (-sp.pi / 2, 0, 0, 0)),
])
"""The paper's eight measurements C1..C8 for the exoskeleton (joint index 0-based)."""


def stacked_regressor(model: GravityModel, plan, *, exact: bool = True) -> sp.Matrix:
    """``A`` (K x B): row i is row ``joint_i`` of ``Y_b(posture_i)``, exact for exact postures."""
    Yb = sp.Matrix(model.Yb)
    rows = []
    for m in plan:
        if len(m.posture) != model.dof or not 0 <= m.joint < model.dof:
            raise PlanError(model.description.source, f"measurement {m}: posture of {len(m.posture)} values or joint "
                                                      f"{m.joint} for a {model.dof}-joint model")
        subs = dict(zip(model.q, [sp.sympify(v) for v in m.posture]))
        row = [model.expand_definitions(Yb[m.joint, k]).xreplace(subs) for k in range(Yb.cols)]
        rows.append([sp.nsimplify(sp.expand(v)) if exact else sp.Float(v) for v in row])
    return sp.Matrix(rows)


def check_plan(model: GravityModel, plan) -> tuple[int, float]:
    """``(rank, condition number)`` of the plan's stacked regressor; raises :class:`PlanError`
    naming the base parameters that stay unidentified when the rank is short. Free geometry
    symbols (``g``, lengths) are set to 1 for this numeric test."""
    As = stacked_regressor(model, plan)
    A = np.array(As.xreplace({x: 1 for x in As.free_symbols}).evalf(), dtype=float)
    B = model.base.count
    s = np.linalg.svd(A, compute_uv=False) if A.size else np.zeros(0)
    rank = int(np.sum(s > 1e-10 * (s[0] if s.size else 1.0)))
    if rank < B:
        _, _, Vt = np.linalg.svd(A) if A.size else (None, None, np.eye(B))
        null = Vt[rank:]
        bad = [model.base.names[k] for k in range(B) if np.abs(null[:, k]).max() > 1e-6]
        raise PlanError(model.description.source, f"the plan fixes {rank} of {B} base parameters; unidentified: {', '.join(bad)}")
    return rank, float(s[0] / s[-1])


def measurement_form(model: GravityModel, plan) -> sp.Matrix:
    """``W(q)`` (N x K) with ``tau_g(q) = W(q) c`` for the plan's measured torques ``c``.

    Exact (in ``sin q_i``, ``cos q_i``) when the plan has exactly ``B`` measurements at exact
    postures; otherwise ``Y_b(q) A^+`` with the pseudo-inverse (least squares).
    """
    check_plan(model, plan)
    A = stacked_regressor(model, plan)
    Ainv = A.inv() if A.rows == A.cols else A.pinv()
    Yb = model.expand_definitions(sp.Matrix(model.Yb))
    return (Yb * Ainv).applyfunc(sp.expand)
