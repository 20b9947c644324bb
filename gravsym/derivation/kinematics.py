"""Exact transforms of a robot tree.

The transform from the parent body frame to the child body frame of joint ``k`` is

.. math:: {}^{p}T_k(\\theta_k) = O_k \\, M_k(\\theta_k)

with :math:`O_k` the constant ``origin`` and :math:`M_k` the motion: a rotation by
:math:`\\theta_k` about the unit ``axis`` (Rodrigues,
:math:`R = c E + s [a]_\\times + (1-c) a a^T`) or a translation :math:`\\theta_k a`.
"""

from __future__ import annotations

import sympy as sp

from ..model import Joint, JointKind, RobotDescription


def skew(v) -> sp.Matrix:
    x, y, z = v
    return sp.Matrix([[0, -z, y], [z, 0, -x], [-y, x, 0]])


def motion_rotation(axis, s, c) -> sp.Matrix:
    """Rotation about unit ``axis`` with ``sin = s``, ``cos = c`` (exact, sparse for e_i axes)."""
    a = sp.Matrix(axis)
    if sum(1 for v in axis if v != 0) == 1:  # a signed unit vector: keep it sparse
        i = next(k for k, v in enumerate(axis) if v != 0)
        sign = axis[i]
        r = sp.eye(3)
        j, k = (i + 1) % 3, (i + 2) % 3
        r[j, j] = c
        r[k, k] = c
        r[k, j] = sign * s
        r[j, k] = -sign * s
        return r
    return c * sp.eye(3) + s * skew(axis) + (1 - c) * (a * a.T)


def local_transform(joint: Joint, theta, *, trig=None) -> tuple[sp.Matrix, sp.Matrix]:
    """Rotation and translation from the parent body frame to the child body frame.

    ``trig = (s, c)`` replaces ``(sin(theta), cos(theta))`` for a revolute joint (used by the
    recursive derivation, which keeps them as symbols).
    """
    o = sp.Matrix(joint.origin)
    r0, p0 = o[:3, :3], o[:3, 3]
    if joint.kind is JointKind.PRISMATIC:
        return r0, p0 + r0 * sp.Matrix(joint.axis) * theta
    s, c = trig if trig is not None else (sp.sin(theta), sp.cos(theta))
    return r0 * motion_rotation(joint.axis, s, c), p0


def world_transforms(description: RobotDescription) -> list[tuple[sp.Matrix, sp.Matrix]]:
    """``(R_0k, p_0k)`` of every body frame in the base frame, plain products (no expansion)."""
    parents = description.parent_index()
    thetas = description.joint_coordinates()
    out: list[tuple[sp.Matrix, sp.Matrix]] = []
    for k, joint in enumerate(description.joints):
        r, p = local_transform(joint, thetas[k])
        if parents[k] < 0:
            out.append((r, p))
        else:
            rp, pp = out[parents[k]]
            out.append((rp * r, pp + rp * p))
    return out


def coordinate_jacobian(description: RobotDescription) -> sp.Matrix:
    """``J = d theta / d q``: tree joint coordinates against independent ones (n_tree x N)."""
    q = description.coordinates()
    th = sp.Matrix(description.joint_coordinates())
    return th.jacobian(sp.Matrix(q)) if q else sp.zeros(len(th), 0)
