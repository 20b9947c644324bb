"""The torque of a human arm carried by the robot (issue 33): each segment of an
:class:`~gravsym.io.arm.ArmModel` a point mass on its link, through the payload regressor.

A segment of mass ``m`` whose centre of mass is ``d`` along its unit axis ``a`` from its
proximal joint centre ``o`` (the link's frame) loads the joints as a payload at
``c = o + d a`` (:func:`~gravsym.derivation.payload.payload_regressor`); a segment that starts
at the distal end of another on the same link (the hand at the wrist) has ``o = o_f + l_f a_f``
with that segment's length ``l_f``. Segment inertia does not enter gravity. Used by the
generated ``gravity_arm`` (:func:`gravsym.codegen.routine.arm_routine`) and its tests.
"""

from __future__ import annotations

import sympy as sp

from .gravity import GravityModel
from .payload import payload_regressor

__all__ = ["ARM_FIELDS", "arm_symbols", "arm_torque", "segment_centres", "with_arm"]

ARM_FIELDS = 3
"""Run-time numbers per segment: mass (kg), centre-of-mass distance from the proximal joint
centre (m), segment length (m)."""


def arm_symbols(arm) -> tuple[sp.Symbol, ...]:
    """The run-time ``arm`` vector's symbols, :data:`ARM_FIELDS` per segment (``arm[3 i]``
    mass, ``arm[3 i + 1]`` CoM distance, ``arm[3 i + 2]`` length)."""
    return tuple(sp.Symbol(f"_arm{k}", real=True) for k in range(ARM_FIELDS * len(arm.segments)))


def _exact(v: float):
    return sp.Rational(v) if v != int(v) else sp.Integer(int(v))


def segment_centres(arm, values) -> list:
    """Per segment ``(link, m, c)``: its mass and centre of mass in its link's frame (a 3-vector
    of expressions), for the run-time values ``values`` (:func:`arm_symbols` or numbers)."""
    ends: dict = {}
    out = []
    for i, s in enumerate(arm.segments):
        m, d, length = values[3 * i], values[3 * i + 1], values[3 * i + 2]
        a = sp.Matrix([_exact(v) for v in s.axis])
        o = ends[s.follows] if s.follows is not None else sp.Matrix([_exact(v) for v in s.origin])
        ends[s.name] = o + length * a
        out.append((s.link, m, o + d * a))
    return out


def arm_torque(model: GravityModel, arm, values=None) -> list:
    """The joint torques (``N`` expressions) holding the whole arm (support 1) at ``q``, for the
    run-time values ``values`` (default :func:`arm_symbols`).

    Notes
    -----
    .. math:: \\tau_{arm}(q) = \\sum_i Y_{p,i}(q)\\,[m_i,\\; m_i (o_i + d_i a_i)]^T
    """
    values = arm_symbols(arm) if values is None else values
    tau = [sp.Integer(0)] * model.dof
    regressors: dict = {}
    for link, m, c in segment_centres(arm, values):
        if link not in regressors:
            regressors[link] = payload_regressor(model, link)
        Yp = regressors[link]
        theta = [m] + [sp.expand(m * ci) for ci in c]
        for r in range(model.dof):
            tau[r] += sp.Add(*(Yp[r, j] * theta[j] for j in range(4)))
    return tau


def with_arm(description, arm, values, support: float = 1.0):
    """``description`` carrying the user's arm: each segment a point mass ``support * m_i`` at
    its centre of mass, lumped into the body its link rides on (the plant of a device with the
    arm resting in it, for MuJoCo, Pinocchio or :func:`gravsym.derivation.derive`; its gravity is
    ``tau_g(q) + support * tau_arm(q)`` of :func:`arm_torque`). ``values``: the run-time ``arm``
    vector (numbers, :meth:`gravsym.io.arm.ArmModel.user`)."""
    from dataclasses import replace

    from ..model import Inertial
    from .payload import payload_frame

    exact = lambda v: sp.Rational(repr(float(v)))
    names = [b.name for b in description.moving_bodies]
    add: dict = {}
    for link, m, c in segment_centres(arm, [exact(v) for v in values]):
        k, c0, R = payload_frame(description, link)
        point = Inertial.from_com(exact(support) * m, tuple(c0 + R * c), (0, 0, 0, 0, 0, 0))
        add[names[k]] = add[names[k]] + point if names[k] in add else point
    bodies = tuple(replace(b, inertial=b.inertial + add[b.name]) if b.name in add else b for b in description.bodies)
    return replace(description, bodies=bodies)
