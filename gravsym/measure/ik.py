"""Forward and inverse kinematics of a description's tool point (its ``tool`` frame).

Used where measurements come as Cartesian positions (the HomeRehab data are ``x, y, z``
of the handle). The forward map is exact (SymPy) and compiled once; the inverse is a
batched Newton iteration from the nearest of a grid of seeds inside the joint limits, for
robots whose actuated coordinates are as many as the tool point's (three).
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from ..errors import DescriptionError, GravsymError
from ..derivation.kinematics import world_transforms
from ..model import RobotDescription

__all__ = ["tool_position", "forward", "inverse", "WorkspaceError"]


class WorkspaceError(GravsymError):
    """A Cartesian point the tool cannot reach inside the joint limits."""


def tool_position(description: RobotDescription) -> sp.Matrix:
    """The tool frame's origin in the base frame, as expressions of ``q1 .. qN`` (m)."""
    d = description
    if d.tool is None:
        raise DescriptionError(d.source, "no tool frame: set [robot] tool = \"<frame>\" to use Cartesian points")
    body, T = d.frame(d.tool)
    if body == d.root:
        return sp.Matrix(T)[:3, 3]
    k = [j.child for j in d.joints].index(body)
    R, p = world_transforms(d)[k]
    return p + R * sp.Matrix(T)[:3, 3]


def _compile(description: RobotDescription, *, jacobian: bool = True):
    q = list(description.coordinates())
    x = tool_position(description)
    f = sp.lambdify([q], list(x), modules="numpy", cse=True)
    fj = sp.lambdify([q], x.jacobian(sp.Matrix(q)), modules="numpy", cse=True) if jacobian else None

    def fx(Q):
        out = np.array(np.broadcast_arrays(*f(list(Q.T))), dtype=float)
        return out.T

    def fJ(Q):
        out = np.array([np.array(fj(list(qq)), dtype=float) for qq in Q])
        return out

    return fx, fJ


def forward(description: RobotDescription, Q: np.ndarray) -> np.ndarray:
    """Tool positions ``(M, 3)`` at configurations ``Q`` ``(M, N)``."""
    fx, _ = _compile(description, jacobian=False)
    return fx(np.atleast_2d(np.asarray(Q, dtype=float)))


def _limits(description):
    lo, hi = [], []
    for j in description.independent_joints:
        a = -np.pi if j.lower is None else float(j.lower)
        b = np.pi if j.upper is None else float(j.upper)
        lo.append(a)
        hi.append(b)
    return np.array(lo), np.array(hi)


def inverse(description: RobotDescription, X: np.ndarray, *, where: str = "", tol: float = 1e-10, seeds: int = 9) -> np.ndarray:
    """Configurations ``(M, N)`` inside the joint limits that put the tool at ``X`` ``(M, 3)``.

    Raises
    ------
    WorkspaceError
        The first point (row number, coordinates) with no solution inside the limits.
    """
    d = description
    N = d.dof
    if N != 3:
        raise DescriptionError(d.source, f"inverse kinematics of the tool point needs 3 actuated joints, the robot has {N}")
    X = np.atleast_2d(np.asarray(X, dtype=float))
    fx, fJ = _compile(d)
    lo, hi = _limits(d)
    dep = [(k, j) for k, j in enumerate(d.joints) if j.dependent and (j.lower is not None or j.upper is not None)]
    th = sp.lambdify([list(d.coordinates())], [d.joint_coordinates()[k] for k, _ in dep], modules="numpy") if dep else None

    def dependent_inside(q):
        if th is None:
            return np.ones(len(q), bool)
        vals = np.array(np.broadcast_arrays(*th(list(q.T))), dtype=float)
        ok = np.ones(len(q), bool)
        for row, (_, j) in zip(vals, dep):
            a = -np.inf if j.lower is None else float(j.lower)
            b = np.inf if j.upper is None else float(j.upper)
            if j.kind.is_revolute and np.isfinite(a):
                row = a + np.mod(row - a + 1e-12, 2 * np.pi) - 1e-12
            ok &= (row >= a - 1e-9) & (row <= b + 1e-9)
        return ok

    axes = [np.linspace(a, b, seeds) for a, b in zip(lo, hi)]
    S = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, N)
    XS = fx(S)
    Q = np.empty((len(X), N))
    ok = np.zeros(len(X), bool)
    dist = ((X[:, None, :] - XS[None, :, :]) ** 2).sum(-1)
    order = np.argsort(dist, axis=1)
    for attempt in range(min(12, len(S))):
        todo = np.flatnonzero(~ok)
        if not len(todo):
            break
        q = S[order[todo, attempt]].copy()
        for _ in range(50):
            r = fx(q) - X[todo]
            J = fJ(q)
            try:
                step = np.linalg.solve(J, r[..., None])[..., 0]
            except np.linalg.LinAlgError:
                step = np.array([np.linalg.lstsq(Jk, rk, rcond=None)[0] for Jk, rk in zip(J, r)])
            q = q - step
            if np.abs(step).max() < 1e-14:
                break
        rev = np.array([j.kind.is_revolute for j in d.independent_joints])
        q[:, rev] = lo[rev] + np.mod(q[:, rev] - lo[rev] + 1e-12, 2 * np.pi) - 1e-12  # the turn that starts at the lower limit
        res = np.abs(fx(q) - X[todo]).max(axis=1)
        inside = np.all((q >= lo - 1e-9) & (q <= hi + 1e-9), axis=1) & dependent_inside(q)
        good = (res < tol) & inside
        Q[todo[good]] = q[good]
        ok[todo[good]] = True
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        x = ", ".join(f"{v:.6g}" for v in X[i])
        raise WorkspaceError(where or d.source, f"row {i + 1}: point ({x}) m is outside the reachable workspace inside the joint limits")
    return Q
