"""A payload's mass and centre of mass from a few held poses, the robot's own parameters known
(``gravsym identify --payload LINK``, ``gravsym plan --payload LINK``).

A payload of mass ``m`` with its centre of mass at ``c`` in the frame of link ``L`` adds to the
holding torque

.. math:: \\tau(q) - \\tau_{robot}(q) = Y_p(q)\\,\\theta, \\qquad \\theta = [m,\\; m c_x,\\; m c_y,\\; m c_z]^T,

with ``Y_p`` the ``N x 4`` payload regressor (:func:`gravsym.derivation.payload.payload_regressor`).
In one pose the component of ``m c`` along gravity (in the link's frame) does not enter, the
point mass being anywhere on the vertical through its centre of mass: one pose gives rank 3 at
most. Two poses whose link orientations differ by a rotation about a horizontal axis give rank 4;
:func:`payload_poses` picks ``count`` poses (3 by default: one more than the minimum, so that the
residual gives standard errors) that maximise the smallest singular value of the stacked,
column-scaled regressor, among random configurations inside the joint limits.

Standard errors: ordinary least squares, :math:`\\mathrm{cov}\\,\\theta = \\hat\\sigma^2 (A^T A)^{-1}`
with :math:`\\hat\\sigma^2 = \\mathrm{RSS} / (n - 4)` over the ``n`` equations of the joints the
payload loads; for ``m`` and ``c = (m c) / m`` by first-order propagation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..derivation.gravity import GravityModel
from .identify import DataError, finite_json

__all__ = ["PayloadEstimate", "identify_payload", "payload_functions", "payload_poses", "DEFAULT_POSES"]

DEFAULT_POSES = 3
"""Poses :func:`payload_poses` proposes: two fix the four unknowns, a third gives the residual."""


def payload_functions(model: GravityModel, link: str):
    """``(tau_robot(Q), Y_p(Q))``, compiled: the robot's own holding torque (its built-in
    parameters, ``dV/dq``) and the payload regressor at ``link``, for ``Q`` of shape ``(..., N)``."""
    from ..derivation.payload import payload_regressor
    from ..derivation.numeric import compile_matrix

    Yp = payload_regressor(model, link)
    f_tau = compile_matrix(model.definitions, model.tau, model.q)
    f_Y = compile_matrix(model.definitions, Yp, model.q)
    return (lambda Q: f_tau(np.asarray(Q, dtype=float))[..., 0]), (lambda Q: f_Y(np.asarray(Q, dtype=float)))


def check_known(model: GravityModel, where: str) -> None:
    """The robot's own parameters must be numbers: the payload is what the torques add to them."""
    syms = sorted(s.name for s in model.description.symbols())
    if syms:
        raise DataError(where, f"a payload is identified with the robot's own parameters known; these are symbols: "
                               f"{', '.join(syms[:10])}{' ...' if len(syms) > 10 else ''} (give them values, or identify the robot first)")


def _stack(Y: np.ndarray):
    """Rows of the joints the payload loads (others are identically zero in ``Y``), stacked."""
    loaded = np.abs(Y).max(axis=(0, 2)) > 1e-12 * max(float(np.abs(Y).max()), 1e-300)
    return Y[:, loaded, :].reshape(-1, 4), loaded


@dataclass(frozen=True)
class PayloadEstimate:
    """The estimated payload: ``mass`` (kg), ``com`` (m, in ``link``'s frame), their standard
    errors, ``theta = [m, m c]`` with its covariance, the fit's per-joint residual rms (N m)
    over ``poses`` poses, the rank and condition number of the column-scaled regressor."""

    link: str
    mass: float
    com: np.ndarray
    se_mass: float
    se_com: np.ndarray
    theta: np.ndarray
    cov: np.ndarray
    poses: int
    equations: int
    rank: int
    condition: float
    rms: np.ndarray
    largest_torque: float = math.nan  # max |tau| of the data, N m (for the message of an overflow)

    def table(self, joint_names=()) -> str:
        lines = [f"payload at link {self.link!r} from {self.poses} poses ({self.equations} torque equations of the joints it loads)",
                 f"{'':<14} {'estimate':>12} {'std err':>10}",
                 f"{'mass (kg)':<14} {self.mass:>12.6g} {_num(self.se_mass):>10}"]
        for axis, v, s in zip("xyz", self.com, self.se_com):
            lines.append(f"{'c_' + axis + ' (m)':<14} {v:>12.6g} {_num(s):>10}")
        names = list(joint_names) or [f"tau{i + 1}" for i in range(len(self.rms))]
        lines.append("residual rms per joint: " + "; ".join(f"{n} {r:.3g}" for n, r in zip(names, self.rms)))
        lines.append(f"condition number (columns scaled to unit norm): {self.condition:.4g}")
        if self.equations <= 4:
            lines.append("no residual degrees of freedom: standard errors need more poses")
        return "\n".join(lines)

    def document(self, joint_names=()) -> dict:
        return finite_json({"link": self.link, "mass": self.mass, "mass_std_err": self.se_mass,
                            "com": [float(v) for v in self.com], "com_std_err": [float(v) for v in self.se_com],
                            "theta": [float(v) for v in self.theta], "theta_names": ["m", "m*c_x", "m*c_y", "m*c_z"],
                            "theta_covariance": [[float(v) for v in row] for row in self.cov],
                            "poses": self.poses, "equations": self.equations, "rank": self.rank, "condition_number": self.condition,
                            "rms_per_joint": {n: float(r) for n, r in zip(joint_names or [f"tau{i + 1}" for i in range(len(self.rms))], self.rms)},
                            "units": "kg; m in the frame of the link; torques N m (N)"})


def _num(v: float) -> str:
    return f"{v:.3g}" if math.isfinite(v) else "-"


def identify_payload(model: GravityModel, link: str, Q, tau, *, where: str = "") -> PayloadEstimate:
    """Estimate a payload at ``link`` from torques ``tau`` (M x N, N m) held at ``Q`` (M x N),
    the robot's own parameters known (those built into ``model``).

    Raises
    ------
    DataError
        Poses that do not determine the four unknowns (rank below 4: one pose, or poses that
        only turn the link about the vertical), with what to change.
    """
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    tau = np.atleast_2d(np.asarray(tau, dtype=float))
    check_known(model, where or link)
    f_tau, f_Y = payload_functions(model, link)
    Y = f_Y(Q)
    A, loaded = _stack(Y)
    if not loaded.any():
        raise DataError(where or link, f"a payload at {link!r} loads no joint in these poses")
    with np.errstate(all="ignore"):  # an overflow is refused below, naming what it reached
        est = _fit(model, link, Q, tau, f_tau, Y, A, loaded, where)
    _check_finite(est, where or link)
    return est


def _check_finite(est: "PayloadEstimate", where: str) -> None:
    """Refuse a fit whose numbers are not finite (torques near the double range: ``1e308`` N m
    overflows the sums of squares) instead of printing ``nan``. A standard error is undefined
    (``nan``, printed ``-``) only without residual degrees of freedom (4 equations)."""
    checks = [("the payload's mass", [est.mass]), ("its centre of mass", est.com), ("the residual rms", est.rms)]
    if est.equations > 4:
        checks += [("the mass's standard error", [est.se_mass]), ("the centre of mass's standard error", est.se_com),
                   ("the covariance of (m, m c)", np.ravel(est.cov))]
    for what, values in checks:
        if not np.all(np.isfinite(np.asarray(values, dtype=float))):
            raise DataError(where, f"{what} is not a finite number (torques of magnitude "
                                   f"{est.largest_torque:.3g} N m overflow the least-squares fit): check the units of the torque columns")


def _fit(model, link, Q, tau, f_tau, Y, A, loaded, where) -> "PayloadEstimate":
    b = (tau - f_tau(Q))[:, loaded].reshape(-1)
    norms = np.linalg.norm(A, axis=0)
    norms = np.where(norms > 0, norms, 1.0)
    U, sv, Vt = np.linalg.svd(A / norms, full_matrices=False)
    rank = int(np.sum(sv > 1e-9 * sv[0])) if sv[0] > 0 else 0
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    if rank < 4:
        reach = structural_rank(model, link)
        if reach < 4:
            raise DataError(where or link, f"a payload at {link!r} enters this robot's joint torques through only {reach} of its 4 "
                                           "unknowns (m, m c) in any pose (a planar arm never sees the centre of mass along its "
                                           f"joint axes): the {4 - reach} other combination{'s' if 4 - reach > 1 else ''} cannot be identified from holding torques")
        raise DataError(where or link, f"{len(Q)} pose{'s' if len(Q) != 1 else ''} determine{'s' if len(Q) == 1 else ''} only {rank} of the "
                                       "payload's 4 unknowns (m, m c): in one pose the centre of mass along gravity is invisible; "
                                       "hold it in at least two poses whose link orientations differ by a turn about a horizontal "
                                       f"axis ('gravsym plan --payload {link}' proposes {DEFAULT_POSES})")
    x = Vt.T @ ((U.T @ b) / sv)
    theta = x / norms
    r = b - A @ theta
    n = len(b)
    dof = n - 4
    sigma2 = float(r @ r) / dof if dof > 0 else math.nan
    inv = (Vt.T / sv ** 2) @ Vt
    cov = sigma2 * inv / np.outer(norms, norms)
    m, h = np.float64(theta[0]), theta[1:]  # NumPy floats: m ** 2 overflows to inf (refused), not an OverflowError
    com = h / m if m != 0 else np.full(3, math.nan)
    # first-order propagation: c = h / m, dc/dm = -h / m^2, dc/dh = 1 / m
    J = np.zeros((3, 4))
    if m != 0:
        J[:, 0] = -h / m ** 2
        J[:, 1:] = np.eye(3) / m
    se_com = np.sqrt(np.maximum(np.diag(J @ cov @ J.T), 0.0)) if m != 0 else np.full(3, math.nan)
    res = (tau - f_tau(Q)) - Y @ theta
    rms = np.sqrt(np.mean(res ** 2, axis=0))
    return PayloadEstimate(link, float(m), com, math.sqrt(cov[0, 0]) if math.isfinite(cov[0, 0]) and cov[0, 0] >= 0 else math.nan,
                           se_com, theta, cov, len(Q), n, rank, cond, rms, float(np.max(np.abs(tau), initial=0.0)))


def structural_rank(model: GravityModel, link: str, *, samples: int = 200) -> int:
    """Rank of the payload regressor stacked over ``samples`` seeded random configurations: how
    many of ``(m, m c)`` reach the joint torques at all."""
    from ..derivation.base import random_configurations

    _, f_Y = payload_functions(model, link)
    A = f_Y(random_configurations(model, samples, np.random.default_rng(0), within_limits=True)).reshape(-1, 4)
    norms = np.linalg.norm(A, axis=0)
    if not norms.any():
        return 0
    sv = np.linalg.svd(A / np.where(norms > 0, norms, 1.0), compute_uv=False)
    return int(np.sum(sv > 1e-9 * sv[0]))


def payload_poses(model: GravityModel, link: str, *, count: int = DEFAULT_POSES, rng: np.random.Generator,
                  candidates: int = 2000) -> np.ndarray:
    """``count`` poses (``count x N``, inside the joint limits) for :func:`identify_payload`:
    greedily, among ``candidates`` random configurations, each next pose maximises the
    product of the singular values (then the smallest one) of the stacked column-scaled
    payload regressor of the poses so far."""
    from ..derivation.base import random_configurations

    if count < 2:
        raise DataError(link, f"{count} pose: a payload needs at least 2 (one leaves its centre of mass along gravity unknown)")
    C = random_configurations(model, candidates, rng, within_limits=True)
    _, f_Y = payload_functions(model, link)
    Y = f_Y(C)
    scale = np.linalg.norm(Y.reshape(-1, 4), axis=0)
    if not np.all(scale > 0):
        raise DataError(link, f"a payload at {link!r} leaves part of (m, m c) out of every joint's torque in any pose: "
                              "it cannot be identified from holding torques")
    Ys = Y / scale
    chosen: list[int] = []
    for _ in range(count):
        best, key = None, None
        for i in range(candidates):
            if i in chosen:
                continue
            A = Ys[chosen + [i]].reshape(-1, 4)
            sv = np.linalg.svd(A, compute_uv=False)
            k = (float(np.sum(np.log(np.maximum(sv, 1e-300)))), float(sv[-1]))
            if key is None or k > key:
                best, key = i, k
        chosen.append(best)
    return C[chosen]
