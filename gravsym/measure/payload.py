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

import logging
import math
from dataclasses import dataclass, replace

import numpy as np

from ..derivation.gravity import GravityModel
from ..errors import DataError
from .estimates import finite_json

log = logging.getLogger(__name__)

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


def check_known(model: GravityModel, where: str, what: str = "a payload") -> None:
    """The robot's own parameters must be numbers: the payload (``what``) is what the torques add to them."""
    syms = sorted(s.name for s in model.description.symbols())
    if syms:
        raise DataError(
            where,
            f"{what} is identified with the robot's own parameters known; these are symbols: "
            f"{', '.join(syms[:10])}{' ...' if len(syms) > 10 else ''} (give them values, or identify the robot first)",
        )


def _stack(Y: np.ndarray):
    """Rows of the joints the payload loads (others are identically zero in ``Y``), stacked."""
    loaded = np.abs(Y).max(axis=(0, 2)) > 1e-12 * max(float(np.abs(Y).max()), 1e-300)
    return Y[:, loaded, :].reshape(-1, Y.shape[-1]), loaded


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
    noise: np.ndarray | None = (
        None  # per joint, the noise standard deviation the fit estimated (nan: a joint it does not load)
    )
    pooled: bool = True  # one noise variance pooled over the joints (too few poses for one per joint)
    lack_of_fit: LackOfFit | None = None
    robot: str = "the description's parameters"  # where the robot's own gravity came from

    def table(self, joint_names=()) -> str:
        lines = [
            f"payload at link {self.link!r} from {self.poses} poses ({self.equations} torque equations of the joints it loads)",
            f"{'':<14} {'estimate':>12} {'std err':>10}",
            f"{'mass (kg)':<14} {self.mass:>12.6g} {_num(self.se_mass):>10}",
        ]
        for axis, v, s in zip("xyz", self.com, self.se_com):
            lines.append(f"{'c_' + axis + ' (m)':<14} {v:>12.6g} {_num(s):>10}")
        names = list(joint_names) or [f"tau{i + 1}" for i in range(len(self.rms))]
        lines.append("residual rms per joint: " + "; ".join(f"{n} {r:.3g}" for n, r in zip(names, self.rms)))
        lines.append(f"condition number (columns scaled to unit norm): {self.condition:.4g}")
        lines.append(f"robot's own gravity: {self.robot}")
        lines.append(error_model_text(self.equations > 4, self.pooled))
        lines.append(self.lack_of_fit_text())
        return "\n".join(lines)

    def lack_of_fit_text(self) -> str:
        return lack_of_fit_text(self.lack_of_fit, "the payload's 4")

    def document(self, joint_names=()) -> dict:
        return finite_json(
            {
                "link": self.link,
                "mass": self.mass,
                "mass_std_err": self.se_mass,
                "com": [float(v) for v in self.com],
                "com_std_err": [float(v) for v in self.se_com],
                "theta": [float(v) for v in self.theta],
                "theta_names": ["m", "m*c_x", "m*c_y", "m*c_z"],
                "theta_covariance": [[float(v) for v in row] for row in self.cov],
                "poses": self.poses,
                "equations": self.equations,
                "rank": self.rank,
                "condition_number": self.condition,
                "rms_per_joint": {
                    n: float(r) for n, r in zip(joint_names or [f"tau{i + 1}" for i in range(len(self.rms))], self.rms)
                },
                "noise_std_per_joint": {
                    n: (float(v) if v == v else None)
                    for n, v in zip(
                        joint_names or [f"tau{i + 1}" for i in range(len(self.rms))],
                        self.noise if self.noise is not None else np.full(len(self.rms), math.nan),
                    )
                },
                "noise_pooled": self.pooled,
                "robot_parameters": self.robot,
                "lack_of_fit": None
                if self.lack_of_fit is None
                else {
                    "F": self.lack_of_fit.F,
                    "df": [self.lack_of_fit.df1, self.lack_of_fit.df2],
                    "p": self.lack_of_fit.p,
                    "residual_over_noise": self.lack_of_fit.ratio,
                    "rejects": self.lack_of_fit.rejects,
                },
                "units": "kg; m in the frame of the link; torques N m (N)",
            }
        )


def _num(v: float) -> str:
    return f"{v:.3g}" if math.isfinite(v) else "-"


def error_model_text(residual: bool, pooled: bool) -> str:
    """The table line saying where the standard errors come from (``residual``: the fit has
    residual degrees of freedom; ``pooled``: one noise variance for all joints)."""
    if not residual:
        return "no residual degrees of freedom: standard errors need more poses"
    return "standard errors: " + (
        "one noise variance pooled over the joints (too few poses for one per joint)"
        if pooled
        else "weighted least squares, a noise variance per joint from its residuals"
    )


def lack_of_fit_text(f: LackOfFit | None, unknowns: str) -> str:
    """The table line of the lack-of-fit test ``f`` (``None``: not possible), ``unknowns`` the
    fit's own unknowns beside which the robot's base parameters did not fit."""
    if f is None:
        return (
            "robot model check (lack-of-fit F test against the robot's own parameters freed): not possible here "
            f"(exact data, or too few poses for the robot's base parameters beside {unknowns})"
        )
    verdict = "REJECTED: the robot's own gravity does not match these torques" if f.rejects else "passed"
    return (
        f"robot model check (lack-of-fit F test against the robot's own parameters freed): F = {f.F:.3g} on "
        f"({f.df1}, {f.df2}), p = {f.p:.2g}, residual {f.ratio:.3g} x the noise: {verdict}"
    )


def identify_payload(
    model: GravityModel, link: str, Q, tau, *, beta=None, robot: str = "", where: str = ""
) -> PayloadEstimate:
    """Estimate a payload at ``link`` from torques ``tau`` (M x N, N m) held at ``Q`` (M x N),
    the robot's own parameters known: those built into ``model`` or, with ``beta``, identified
    base parameters (``tau_robot = Y_b(q) beta``, :func:`gravsym.measure.identify.with_base_values`;
    ``robot`` says where they came from, for the table).

    Standard errors from a noise variance per joint (:func:`noise_per_joint`); a
    ``gravsym: warning`` is logged when the lack-of-fit F test (:class:`LackOfFit`) rejects the
    robot's own parameters at :data:`LACK_OF_FIT_P`.

    Raises
    ------
    DataError
        Poses that do not determine the four unknowns (rank below 4: one pose, or poses that
        only turn the link about the vertical), with what to change.
    """
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    tau = np.atleast_2d(np.asarray(tau, dtype=float))
    if beta is None:
        check_known(model, where or link)
        robot = robot or "the description's parameters"
    else:
        from .identify import with_base_values

        model = with_base_values(model, beta)
        robot = robot or "identified base parameters"
    f_tau, f_Y = payload_functions(model, link)
    Y = f_Y(Q)
    A, loaded = _stack(Y)
    if not loaded.any():
        raise DataError(where or link, f"a payload at {link!r} loads no joint in these poses")
    with np.errstate(all="ignore"):  # an overflow is refused below, naming what it reached
        est = replace(_fit(model, link, Q, tau, f_tau, Y, A, loaded, where), robot=robot)
    _check_finite(est, where or link)
    f = est.lack_of_fit
    if f is not None and f.rejects:
        log.warning(
            "%s: the payload fit's residual is %.3g x the noise of a fit with the robot's own parameters free "
            "(lack-of-fit F = %.3g on (%d, %d), p = %.2g): the robot's own gravity (%s) does not match these torques, "
            "and the payload absorbs the difference; identify the robot ('gravsym identify ROBOT DATA -o est.json') "
            "and pass --beta est.json",
            where or link,
            f.ratio,
            f.F,
            f.df1,
            f.df2,
            f.p,
            robot,
        )
    return est


def _check_finite(est: PayloadEstimate, where: str) -> None:
    """Refuse a fit whose numbers are not finite (torques near the double range: ``1e308`` N m
    overflows the sums of squares) instead of printing ``nan``. A standard error is undefined
    (``nan``, printed ``-``) only without residual degrees of freedom (4 equations)."""
    checks = [("the payload's mass", [est.mass]), ("its centre of mass", est.com), ("the residual rms", est.rms)]
    if est.equations > 4:
        checks += [
            ("the mass's standard error", [est.se_mass]),
            ("the centre of mass's standard error", est.se_com),
            ("the covariance of (m, m c)", np.ravel(est.cov)),
        ]
    for what, values in checks:
        if not np.all(np.isfinite(np.asarray(values, dtype=float))):
            raise DataError(
                where,
                f"{what} is not a finite number (torques of magnitude "
                f"{est.largest_torque:.3g} N m overflow the least-squares fit): check the units of the torque columns",
            )


def _fit(model, link, Q, tau, f_tau, Y, A, loaded, where) -> PayloadEstimate:
    tau_robot = f_tau(Q)
    b = (tau - tau_robot)[:, loaded].reshape(-1)
    L = int(loaded.sum())
    groups = np.tile(np.arange(L), len(Q))  # the joint (among the loaded ones) of each stacked row
    norms = np.linalg.norm(A, axis=0)
    norms = np.where(norms > 0, norms, 1.0)
    sv = np.linalg.svd(A / norms, compute_uv=False)
    rank = int(np.sum(sv > 1e-9 * sv[0])) if sv[0] > 0 else 0
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    if rank < 4:
        reach = structural_rank(model, link)
        if reach < 4:
            raise DataError(
                where or link,
                f"a payload at {link!r} enters this robot's joint torques through only {reach} of its 4 "
                "unknowns (m, m c) in any pose (a planar arm never sees the centre of mass along its "
                f"joint axes): the {4 - reach} other combination{'s' if 4 - reach > 1 else ''} cannot be identified from holding torques",
            )
        raise DataError(
            where or link,
            f"{len(Q)} pose{'s' if len(Q) != 1 else ''} determine{'s' if len(Q) == 1 else ''} only {rank} of the "
            "payload's 4 unknowns (m, m c): in one pose the centre of mass along gravity is invisible; "
            "hold it in at least two poses whose link orientations differ by a turn about a horizontal "
            f"axis ('gravsym plan --payload {link}' proposes {DEFAULT_POSES})",
        )
    n = len(b)
    theta, s2, cov, pooled = _weighted_fit(A, b, groups)
    m, h = np.float64(theta[0]), theta[1:]  # NumPy floats: m ** 2 overflows to inf (refused), not an OverflowError
    com = h / m if m != 0 else np.full(3, math.nan)
    # first-order propagation: c = h / m, dc/dm = -h / m^2, dc/dh = 1 / m
    J = np.zeros((3, 4))
    if m != 0:
        J[:, 0] = -h / m**2
        J[:, 1:] = np.eye(3) / m
    se_com = np.sqrt(np.maximum(np.diag(J @ cov @ J.T), 0.0)) if m != 0 else np.full(3, math.nan)
    res = (tau - tau_robot) - Y @ theta
    rms = np.sqrt(np.mean(res**2, axis=0))
    sigma = np.full(len(rms), math.nan)
    sigma[loaded] = np.sqrt(s2)
    lof = _lack_of_fit(model, Q, tau, Y, A, b, loaded, groups)
    return PayloadEstimate(
        link,
        float(m),
        com,
        math.sqrt(cov[0, 0]) if math.isfinite(cov[0, 0]) and cov[0, 0] >= 0 else math.nan,
        se_com,
        theta,
        cov,
        len(Q),
        n,
        rank,
        cond,
        rms,
        float(np.max(np.abs(tau), initial=0.0)),
        noise=sigma,
        pooled=pooled,
        lack_of_fit=lof,
    )


def _weighted_fit(A, b, groups):
    """``(theta, s2 per joint, cov theta, pooled)``: :func:`noise_per_joint`, then
    ``cov = (A^T S^-1 A)^-1`` with ``S`` the rows' variances."""
    theta, s2, *_, pooled = noise_per_joint(A, b, groups)
    if not np.all(np.isfinite(s2)):  # no residual degrees of freedom (4 equations): no standard errors
        return theta, s2, np.full((A.shape[1],) * 2, math.nan), pooled
    top = float(s2.max())
    w = s2 / top if top > 0 else np.ones(len(s2))
    w = np.where(w > 0, 1.0 / np.where(w > 0, w, 1.0), 1.0)
    _, rank, sv, Vt, norms, _, _ = _wls(A, b, groups, w)
    inv = (Vt.T / sv**2) @ Vt
    return theta, s2, top * inv / np.outer(norms, norms), pooled


MIN_JOINT_DOF = 2.0
"""Fewest residual degrees of freedom of a joint (its rows less their leverage) for its own noise
variance; with fewer (few poses) one variance is pooled over the joints (a count, not a unit)."""

EXACT = 1e-9
"""A payload fit whose residual rms is at most this fraction of the torques' rms is exact to
rounding (torques computed from a model with the same parameters): no lack-of-fit test."""

LACK_OF_FIT_P = 1e-3
"""The lack-of-fit test's level: a warning when the F test rejects the robot's own parameters at
this p-value (one false alarm in a thousand fits of a right model)."""


@dataclass(frozen=True)
class LackOfFit:
    """The F test of the payload fit (robot's own parameters fixed) against the richer fit with
    them free (``Y_b`` beside ``Y_p``): ``F`` on ``(df1, df2)`` degrees of freedom, its p-value,
    and ``ratio``, the restricted fit's residual scale over the richer fit's (the noise)."""

    F: float
    df1: int
    df2: int
    p: float
    ratio: float

    @property
    def rejects(self) -> bool:
        return self.p < LACK_OF_FIT_P


def _lack_of_fit(model, Q, tau, Y, A, b, loaded, groups) -> LackOfFit | None:
    """The lack-of-fit F test (weighted by the richer fit's per-joint noise), or ``None`` when
    the poses leave the richer fit no residual degrees of freedom or add nothing to its span."""
    from scipy.stats import f as f_dist

    from .identify import regressor_stack

    if model.base is None:
        return None
    Wb = regressor_stack(model, Q)[:, loaded, :]
    F_ = np.concatenate([Wb, Y[:, loaded, :]], axis=2).reshape(len(b), -1)
    y = tau[:, loaded].reshape(-1)
    _, s2f, rank_f, *_ = noise_per_joint(F_, y, groups)
    n, p = len(b), A.shape[1]  # p: the unknowns of the restricted fit (4 for a payload)
    df1, df2 = rank_f - p, n - rank_f
    if df1 < 1 or df2 < 1 or not np.all(np.isfinite(s2f)) or not np.all(s2f > 0):
        return None
    w = s2f.max() / s2f
    rss_f = _wls(F_, y, groups, w)[5]
    rss_r = _wls(A, b, groups, w)[5]
    wf, wr = float(np.sum(rss_f * w)), float(np.sum(rss_r * w))
    if not (wf > 0 and math.isfinite(wr)):
        return None
    if math.sqrt(float(rss_r.sum()) / n) <= EXACT * float(np.sqrt(np.mean(tau[:, loaded] ** 2))):
        return None  # the fit is exact to rounding (torques from a model with the same parameters): nothing to test
    F = max(wr - wf, 0.0) / df1 / (wf / df2)
    return LackOfFit(
        float(F), int(df1), int(df2), float(f_dist.sf(F, df1, df2)), math.sqrt((wr / (n - p)) / (wf / df2))
    )


def _wls(A: np.ndarray, b: np.ndarray, groups: np.ndarray, w: np.ndarray):
    """Weighted least squares of ``b ~ A x`` with weight ``w[g]`` on the rows of group ``g``
    (columns scaled to unit norm, SVD): ``(x, rank, sv, Vt, norms, rss per group, leverage per group)``,
    the leverage of a group the sum of the diagonal of the weighted hat matrix over its rows."""
    sw = np.sqrt(w[groups])
    Aw, bw = A * sw[:, None], b * sw
    norms = np.linalg.norm(Aw, axis=0)
    norms = np.where(norms > 0, norms, 1.0)
    U, sv, Vt = np.linalg.svd(Aw / norms, full_matrices=False)
    rank = int(np.sum(sv > 1e-9 * sv[0])) if sv.size and sv[0] > 0 else 0
    Ur, svr, Vr = U[:, :rank], sv[:rank], Vt[:rank]
    x = (Vr.T @ ((Ur.T @ bw) / svr)) / norms
    r = b - A @ x
    G = int(groups.max()) + 1
    rss = np.bincount(groups, weights=r**2, minlength=G)
    lev = np.bincount(groups, weights=np.sum(Ur**2, axis=1), minlength=G)
    return x, rank, sv, Vt, norms, rss, lev


def noise_per_joint(A: np.ndarray, b: np.ndarray, groups: np.ndarray, *, iterations: int = 50):
    """Per-joint noise variances of ``b ~ A x`` and the weighted fit with them.

    Feasible generalised least squares: the weights ``1 / s_j^2`` and the variances
    ``s_j^2 = RSS_j / (n_j - h_j)`` by fixed-point iteration from ordinary least squares, with
    ``h_j`` the leverage of joint ``j``'s rows (the trace of the weighted hat matrix over them,
    so the ``n_j - h_j`` add up to the fit's residual degrees of freedom ``n - rank``): with the
    weights proportional to the true variances, ``E[RSS_j] = sigma_j^2 (n_j - h_j)``, unbiased.
    When a joint has fewer than :data:`MIN_JOINT_DOF` residual degrees of freedom (few poses) its
    variance cannot be estimated and one variance is pooled over all rows (ordinary least squares,
    ``RSS / (n - rank)``). Ratios of torques only: no unit is fixed.

    Returns ``(x, s2 per group, rank, sv, Vt, norms, rss per group, pooled)`` of the last fit.
    """
    G = int(groups.max()) + 1
    w = np.ones(G)
    x, rank, sv, Vt, norms, rss, lev = _wls(A, b, groups, w)
    n = len(b)
    dof = np.bincount(groups, minlength=G) - lev
    pooled_s2 = np.full(G, float(rss.sum()) / (n - rank) if n > rank else math.nan)
    if not (dof.min() >= MIN_JOINT_DOF and np.all(rss > 0) and np.all(np.isfinite(rss))):
        return x, pooled_s2, rank, sv, Vt, norms, rss, True
    s2 = rss / dof
    for _ in range(iterations):
        x, rank, sv, Vt, norms, rss, lev = _wls(A, b, groups, 1.0 / (s2 / s2.max()))
        dof = np.bincount(groups, minlength=G) - lev
        if not (dof.min() >= MIN_JOINT_DOF and np.all(rss > 0)):
            return x, pooled_s2, rank, sv, Vt, norms, rss, True
        new = rss / dof
        done = np.max(np.abs(new / s2 - 1.0)) <= 1e-10
        s2 = new
        if done:
            break
    return x, s2, rank, sv, Vt, norms, rss, False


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


def payload_poses(
    model: GravityModel, link: str, *, count: int = DEFAULT_POSES, rng: np.random.Generator, candidates: int = 2000
) -> np.ndarray:
    """``count`` poses (``count x N``, inside the joint limits) for :func:`identify_payload`:
    greedily, among ``candidates`` random configurations, each next pose maximises the
    product of the singular values (then the smallest one) of the stacked column-scaled
    payload regressor of the poses so far."""
    from ..derivation.base import random_configurations

    if count < 2:
        raise DataError(
            link, f"{count} pose: a payload needs at least 2 (one leaves its centre of mass along gravity unknown)"
        )
    C = random_configurations(model, candidates, rng, within_limits=True)
    _, f_Y = payload_functions(model, link)
    Y = f_Y(C)
    scale = np.linalg.norm(Y.reshape(-1, 4), axis=0)
    if not np.all(scale > 0):
        raise DataError(
            link,
            f"a payload at {link!r} leaves part of (m, m c) out of every joint's torque in any pose: "
            "it cannot be identified from holding torques",
        )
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
