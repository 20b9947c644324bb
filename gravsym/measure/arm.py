"""The user's arm from a few held postures, the robot's own parameters known (issue 33:
``gravsym identify ROBOT DATA --arm FILE``, ``gravsym plan ROBOT --arm FILE``).

With the segment lengths known (the user's, measured), the arm's holding torque is linear in
two numbers per segment, its mass and first moment ``theta_i = [m_i, m_i d_i]``:

.. math:: \\tau(q) - \\tau_{robot}(q) = \\sum_i Y_{p,i}(q)\\,T_i\\,\\theta_i, \\qquad
          T_i = \\begin{bmatrix} 1 & 0 \\\\ o_i & a_i \\end{bmatrix},

since ``[m_i, m_i c_i] = [m_i, m_i o_i + (m_i d_i) a_i]`` with ``o_i`` the proximal joint centre
(for a segment that ``follows`` another, its distal end: known from that one's length) and
``Y_p,i`` the payload regressor of the segment's link. This is ``Y_arm(q) theta`` (``N x 2S``).

Not all ``2S`` are identifiable on most devices: forearm and hand on one link along one axis
merge, and where the shoulder axes meet at the shoulder centre only the first moments about it
reach the torques. :func:`arm_structure` finds the identifiable combinations as the robot's
base parameters are found: the columns of ``Y_arm`` stacked over random configurations are
taken in order (per segment ``m_i`` then ``m_i d_i``), each kept when independent of those kept
before, and every other one written in terms of them (``Y_2 = Y_1 K``). Each combination is one
kept parameter plus multiples of the dropped ones, ``b = K theta``, and the torque depends on
``b`` only: ``tau_arm(q) = Y_1(q) b``.

The per-segment values are the table's, moved least to fit: ``theta = theta_t + K^+ (b - K theta_t)``
(the minimum-norm correction of the table's vector in the identified row space). Their
``arm`` vector gives the identified torque at every posture, so the same torque as the true arm.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from ..derivation.gravity import GravityModel
from ..errors import DataError
from .estimates import finite_json
from .payload import (
    _lack_of_fit,
    _num,
    _stack,
    _weighted_fit,
    check_known,
    error_model_text,
    lack_of_fit_text,
    LackOfFit,
)

log = logging.getLogger(__name__)

__all__ = ["ArmStructure", "ArmEstimate", "arm_structure", "arm_functions", "identify_arm", "arm_poses"]

SAMPLES = 200
"""Random configurations (seeded, inside the joint limits) :func:`arm_structure` stacks."""
RANK_TOL = 1e-8
"""A column is independent of those kept when its smallest singular value (columns scaled to
unit norm) exceeds this."""


def _origins(arm, lengths) -> list[np.ndarray]:
    """Per segment, its proximal joint centre in its link's frame (a ``follows`` segment's from
    the known length of the one it follows)."""
    ends, out = {}, []
    for s, length in zip(arm.segments, lengths):
        a = np.array(s.axis, dtype=float)
        o = ends[s.follows] if s.follows is not None else np.array(s.origin, dtype=float)
        ends[s.name] = o + float(length) * a
        out.append(o)
    return out


def arm_functions(model: GravityModel, arm, lengths=None):
    """``(tau_robot(Q), Y_arm(Q))``, compiled: the robot's own holding torque and the arm
    regressor (``(..., N, 2S)``, columns ``m_i, m_i d_i`` per segment) for the segment
    ``lengths`` (default: the file's)."""
    from ..derivation.numeric import compile_matrix
    from ..derivation.payload import payload_regressor

    lengths = [s.length for s in arm.segments] if lengths is None else [float(v) for v in lengths]
    f_tau = compile_matrix(model.definitions, model.tau, model.q)
    per_link: dict = {}
    for s in arm.segments:
        if s.link not in per_link:
            per_link[s.link] = compile_matrix(model.definitions, payload_regressor(model, s.link), model.q)
    T = []
    for s, o in zip(arm.segments, _origins(arm, lengths)):
        t = np.zeros((4, 2))
        t[0, 0] = 1.0
        t[1:, 0] = o
        t[1:, 1] = s.axis
        T.append(t)

    def f_Y(Q):
        Q = np.asarray(Q, dtype=float)
        cache = {link: f(Q) for link, f in per_link.items()}
        return np.concatenate([cache[s.link] @ t for s, t in zip(arm.segments, T)], axis=-1)

    return (lambda Q: f_tau(np.asarray(Q, dtype=float))[..., 0]), f_Y


def parameter_names(arm) -> tuple[str, ...]:
    out = []
    for s in arm.segments:
        out += [f"m_{s.name}", f"m_{s.name}*d_{s.name}"]
    return tuple(out)


def _coefficient(k: float) -> str:
    return f"{k:.6g}"


@dataclass(frozen=True)
class ArmStructure:
    """The identifiable combinations ``b = K theta`` of ``theta = [m_i, m_i d_i]`` (``names``):
    ``independent`` the kept parameters (one per row of ``K``, coefficient 1 there)."""

    names: tuple[str, ...]
    independent: tuple[int, ...]
    K: np.ndarray

    @property
    def rank(self) -> int:
        return len(self.independent)

    def expressions(self) -> list[str]:
        """Each combination readably: ``m_upper_arm*d_upper_arm + 0.3*m_forearm + 0.3*m_hand``."""
        out = []
        for row, j in zip(self.K, self.independent):
            terms = [self.names[j]]
            for k, v in enumerate(row):
                if k == j or v == 0.0:
                    continue
                mag = _coefficient(abs(v))
                terms.append(("- " if v < 0 else "+ ") + (self.names[k] if mag == "1" else f"{mag}*{self.names[k]}"))
            out.append(" ".join(terms))
        return out

    def identified(self) -> np.ndarray:
        """Per parameter of ``theta``, whether the combinations fix it (it lies in their row space)."""
        if not self.rank:
            return np.zeros(len(self.names), dtype=bool)
        P = np.linalg.pinv(self.K) @ self.K
        return np.linalg.norm(P - np.eye(len(self.names)), axis=0) < 1e-9


def arm_structure(model: GravityModel, arm, lengths=None, *, f_Y=None, samples: int = SAMPLES) -> ArmStructure:
    """The identifiable combinations of the arm's ``[m_i, m_i d_i]`` on this robot (module docstring)."""
    from ..derivation.base import random_configurations

    if f_Y is None:
        f_Y = arm_functions(model, arm, lengths)[1]
    Q = random_configurations(model, samples, np.random.default_rng(0), within_limits=True)
    A = f_Y(Q).reshape(-1, 2 * len(arm.segments))
    norms = np.linalg.norm(A, axis=0)
    top = float(norms.max()) if norms.size else 0.0
    kept: list[int] = []
    for j in range(A.shape[1]):
        if not norms[j] > 1e-12 * max(top, 1e-300):
            continue
        trial = A[:, kept + [j]] / norms[kept + [j]]
        sv = np.linalg.svd(trial, compute_uv=False)
        if sv[-1] > RANK_TOL * sv[0]:
            kept.append(j)
    names = parameter_names(arm)
    if not kept:
        return ArmStructure(names, (), np.zeros((0, len(names))))
    A1 = A[:, kept]
    K = np.linalg.lstsq(A1, A, rcond=None)[0]
    K = np.where(np.abs(K) < 1e-10, 0.0, K)
    K = np.array([[float(f"{v:.12g}") for v in row] for row in K])
    for r, j in enumerate(kept):
        K[:, j] = 0.0
        K[r, j] = 1.0
    return ArmStructure(names, tuple(kept), K)


@dataclass(frozen=True)
class ArmEstimate:
    """The identified arm: the combinations ``b`` (``structure``) with covariance, the table's
    prediction ``b_table``, the per-segment ``theta`` (the table's moved least to fit) with their
    standard errors and ``identified`` flags, the ``arm`` vector, the scale of the table's arm
    torque onto the identified one, the fit's statistics as for a payload."""

    arm_file: str
    segments: tuple[str, ...]
    lengths: tuple[float, ...]
    lengths_from: str
    citation: str
    body_mass: float
    structure: ArmStructure
    b: np.ndarray
    cov: np.ndarray
    b_table: np.ndarray
    theta: np.ndarray
    theta_se: np.ndarray
    theta_cov: np.ndarray
    theta_table: np.ndarray
    identified: np.ndarray
    arm: tuple[float, ...]
    scale: float
    scale_se: float
    poses: int
    equations: int
    rank: int
    condition: float
    rms: np.ndarray
    noise: np.ndarray
    pooled: bool
    lack_of_fit: LackOfFit | None
    robot: str
    largest_torque: float

    @property
    def se(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diag(self.cov), 0.0)) if self.cov.size else np.zeros(0)

    def comparison(self) -> str:
        """The one line against the table's prediction for this user."""
        s, e = self.scale, self.scale_se
        way = "lighter" if s < 1 else "heavier"
        return (
            f"against {self.citation}, {self.body_mass:g} kg, lengths {'/'.join(f'{v:g}' for v in self.lengths)} m: "
            f"the identified arm's torque is {s:.3f} +- {_num(e)} x the table's ({abs(1 - s) * 100:.0f} % {way})"
        )

    def c_initializer(self) -> str:
        return f"double arm[{len(self.arm)}] = {{{', '.join(f'{v:.9g}' for v in self.arm)}}};"

    def table(self, joint_names=()) -> str:
        S = len(self.segments)
        exprs = self.structure.expressions()
        w = max([len(e) for e in exprs] + [11])
        lines = [
            f"the user's arm ({self.arm_file}: {', '.join(self.segments)}) from {self.poses} poses "
            f"({self.equations} torque equations of the joints it loads)",
            f"segment lengths (m, known, {self.lengths_from}): "
            + ", ".join(f"{n} {v:g}" for n, v in zip(self.segments, self.lengths)),
            f"identifiable on this robot: {self.rank} combination{'s' if self.rank != 1 else ''} of the {2 * S} "
            "(m_i, m_i d_i); the arm's torque depends on these only",
            f"  {'combination':<{w}} {'estimate':>10} {'std err':>9} {'table':>10}",
        ]
        for e, v, s, t in zip(exprs, self.b, self.se, self.b_table):
            lines.append(f"  {e:<{w}} {v:>10.5g} {_num(s):>9} {t:>10.5g}")
        lines.append("per segment (the table's values moved least to fit the combinations):")
        lines.append(
            f"  {'segment':<10} {'mass kg':>9} {'std err':>8} {'CoM m':>8} {'std err':>8} {'length m':>8}  source"
        )
        for i, name in enumerate(self.segments):
            m, d = self.arm[3 * i], self.arm[3 * i + 1]
            idm, idd = bool(self.identified[2 * i]), bool(self.identified[2 * i + 1])
            se_m = self.theta_se[2 * i] if idm else math.nan
            se_d = self._se_d(i) if idm and idd else math.nan
            if idm and idd:
                src = "identified"
            elif idd:
                src = "first moment identified; mass: the table's, adjusted (not identifiable on this device)"
            elif idm:
                src = "mass identified; CoM: the table's, adjusted (not identifiable on this device)"
            else:
                src = "the table's, adjusted to fit (not identifiable on this device)"
            lines.append(
                f"  {name:<10} {m:>9.4g} {_num(se_m):>8} {d:>8.4g} {_num(se_d):>8} {self.lengths[i]:>8.4g}  {src}"
            )
        lines.append(f"arm vector for <prefix>_gravity_arm: {self.c_initializer()}")
        lines.append(self.comparison())
        names = list(joint_names) or [f"tau{i + 1}" for i in range(len(self.rms))]
        lines.append("residual rms per joint: " + "; ".join(f"{n} {r:.3g}" for n, r in zip(names, self.rms)))
        lines.append(f"condition number (columns scaled to unit norm): {self.condition:.4g}")
        lines.append(f"robot's own gravity: {self.robot}")
        lines.append(error_model_text(self.equations > self.rank, self.pooled))
        lines.append(lack_of_fit_text(self.lack_of_fit, "the arm's combinations"))
        return "\n".join(lines)

    def _se_d(self, i: int) -> float:
        c = self.theta_cov[2 * i : 2 * i + 2, 2 * i : 2 * i + 2]
        return _se_d(float(self.theta[2 * i]), float(self.theta[2 * i + 1]), c)

    def document(self, joint_names=()) -> dict:
        names = list(joint_names) or [f"tau{i + 1}" for i in range(len(self.rms))]
        segs = []
        for i, name in enumerate(self.segments):
            idm, idd = bool(self.identified[2 * i]), bool(self.identified[2 * i + 1])
            segs.append(
                {
                    "name": name,
                    "mass": float(self.arm[3 * i]),
                    "mass_std_err": float(self.theta_se[2 * i]) if idm else None,
                    "mass_identified": idm,
                    "com_distance": float(self.arm[3 * i + 1]),
                    "com_distance_std_err": self._se_d(i) if idm and idd else None,
                    "first_moment": float(self.theta[2 * i + 1]),
                    "first_moment_std_err": float(self.theta_se[2 * i + 1]) if idd else None,
                    "first_moment_identified": idd,
                    "length": float(self.lengths[i]),
                    "table_mass": float(self.theta_table[2 * i]),
                    "table_first_moment": float(self.theta_table[2 * i + 1]),
                }
            )
        f = self.lack_of_fit
        return finite_json(
            {
                "arm_file": self.arm_file,
                "segments": segs,
                "lengths_from": self.lengths_from,
                "parameters": list(self.structure.names),
                "combinations": [
                    {"name": e, "estimate": float(v), "std_err": float(s), "table": float(t)}
                    for e, v, s, t in zip(self.structure.expressions(), self.b, self.se, self.b_table)
                ],
                "combination_matrix": [[float(v) for v in row] for row in self.structure.K],
                "covariance": [[float(v) for v in row] for row in self.cov],
                "arm": [float(v) for v in self.arm],
                "arm_c": self.c_initializer(),
                "table": {
                    "citation": self.citation,
                    "body_mass": self.body_mass,
                    "scale": self.scale,
                    "scale_std_err": self.scale_se,
                    "line": self.comparison(),
                },
                "poses": self.poses,
                "equations": self.equations,
                "rank": self.rank,
                "condition_number": self.condition,
                "rms_per_joint": {n: float(r) for n, r in zip(names, self.rms)},
                "noise_std_per_joint": {n: (float(v) if v == v else None) for n, v in zip(names, self.noise)},
                "noise_pooled": self.pooled,
                "robot_parameters": self.robot,
                "lack_of_fit": None
                if f is None
                else {"F": f.F, "df": [f.df1, f.df2], "p": f.p, "residual_over_noise": f.ratio, "rejects": f.rejects},
                "units": "kg, m (segment frames: the arm file), kg m for m_i d_i; torques N m",
            }
        )


def _se_d(m: float, md: float, cov2: np.ndarray) -> float:
    """Standard error of ``d = (m d) / m`` by first-order propagation over ``(m, m d)``."""
    if m == 0:
        return math.nan
    J = np.array([-md / m**2, 1.0 / m])
    return float(math.sqrt(max(float(J @ cov2 @ J), 0.0)))


def _robot(model: GravityModel, beta, robot: str, where: str):
    if beta is None:
        check_known(model, where, "the user's arm")
        return model, robot or "the description's parameters"
    from .identify import with_base_values

    return with_base_values(model, beta), robot or "identified base parameters"


def _no_arm(arm, where: str, model) -> DataError:
    return DataError(
        where,
        f"the arm ({', '.join(s.name + ' on ' + repr(s.link) for s in arm.segments)}) loads no joint of "
        f"{model.description.name!r} in any posture (its links turn about vertical axes only): nothing to identify",
    )


def _theta(arm, vector) -> np.ndarray:
    """``[m_i, m_i d_i]`` per segment of a run-time ``arm`` vector."""
    out = []
    for i in range(len(arm.segments)):
        m, d = float(vector[3 * i]), float(vector[3 * i + 1])
        out += [m, m * d]
    return np.array(out)


def identify_arm(
    model: GravityModel,
    arm,
    Q,
    tau,
    *,
    lengths=None,
    lengths_from: str = "the arm file's",
    body_mass: float | None = None,
    beta=None,
    robot: str = "",
    where: str = "",
) -> ArmEstimate:
    """Estimate the user's arm from torques ``tau`` (M x N, N m) held at ``Q`` (M x N) with the
    arm resting in the device, the segment ``lengths`` known (default the file's) and the
    robot's own parameters known (``model``'s, or with ``beta`` identified base parameters).
    The table's prediction is the file's table for ``body_mass`` (default the file's) and the lengths.

    Raises
    ------
    DataError
        An arm that loads no joint; poses that do not determine the identifiable combinations;
        a fit that is not finite.
    """
    where = where or arm.source
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    tau = np.atleast_2d(np.asarray(tau, dtype=float))
    model, robot = _robot(model, beta, robot, where)
    lengths = tuple(float(s.length) for s in arm.segments) if lengths is None else tuple(float(v) for v in lengths)
    M = arm.body_mass if body_mass is None else float(body_mass)
    f_tau, f_Y = arm_functions(model, arm, lengths)
    st = arm_structure(model, arm, lengths, f_Y=f_Y)
    if not st.rank:
        raise _no_arm(arm, where, model)
    Y1 = f_Y(Q)[..., list(st.independent)]
    A, loaded = _stack(Y1)
    if not loaded.any():
        raise DataError(where, f"the arm loads no joint in these {len(Q)} poses")
    with np.errstate(all="ignore"):
        norms = np.linalg.norm(A, axis=0)
        sv = np.linalg.svd(A / np.where(norms > 0, norms, 1.0), compute_uv=False)
    rank = int(np.sum(sv > RANK_TOL * sv[0])) if sv.size and sv[0] > 0 else 0
    if rank < st.rank:
        raise DataError(
            where,
            f"{len(Q)} pose{'s' if len(Q) != 1 else ''} determine{'s' if len(Q) == 1 else ''} only {rank} of the "
            f"arm's {st.rank} identifiable combination{'s' if st.rank != 1 else ''} on this robot: hold it in "
            "postures that differ more ('gravsym plan ROBOT --arm FILE' proposes them)",
        )
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    L = int(loaded.sum())
    groups = np.tile(np.arange(L), len(Q))
    with np.errstate(all="ignore"):
        tau_robot = f_tau(Q)
        y = (tau - tau_robot)[:, loaded].reshape(-1)
        b, s2, cov, pooled = _weighted_fit(A, y, groups)
        res = (tau - tau_robot) - Y1 @ b
        rms = np.sqrt(np.mean(res**2, axis=0))
        lof = _lack_of_fit(model, Q, tau, Y1, A, y, loaded, groups) if np.all(np.isfinite(y)) else None
        table_vec = arm.parameters(M, lengths)
        th_t = _theta(arm, table_vec)
        b_t = st.K @ th_t
        Kp = np.linalg.pinv(st.K)
        theta = th_t + Kp @ (b - b_t)
        theta_cov = Kp @ cov @ Kp.T
        theta_se = np.sqrt(np.maximum(np.diag(theta_cov), 0.0))
        # the least-squares scale of the table's arm torque onto the identified one, weighted as the fit
        wr = 1.0 / s2[groups] if np.all(np.isfinite(s2)) and np.all(s2 > 0) else np.ones(len(y))
        t_tab = A @ b_t
        den = float(np.sum(wr * t_tab**2))
        g = (A.T @ (wr * t_tab)) / den
        scale = float(g @ b)
        scale_se = float(math.sqrt(max(float(g @ cov @ g), 0.0))) if np.all(np.isfinite(cov)) else math.nan
    vec = []
    for i in range(len(arm.segments)):
        m, md = float(theta[2 * i]), float(theta[2 * i + 1])
        d = md / m if m != 0 else math.nan
        vec += [m, d, lengths[i]]
    sigma = np.full(len(rms), math.nan)
    sigma[loaded] = np.sqrt(s2)
    est = ArmEstimate(
        str(arm.source),
        arm.names,
        lengths,
        lengths_from,
        arm.citation,
        M,
        st,
        b,
        cov,
        b_t,
        theta,
        theta_se,
        theta_cov,
        th_t,
        st.identified(),
        tuple(vec),
        scale,
        scale_se,
        len(Q),
        len(y),
        rank,
        cond,
        rms,
        sigma,
        pooled,
        lof,
        robot,
        float(np.max(np.abs(tau), initial=0.0)),
    )
    _check_finite(est, where)
    if lof is not None and lof.rejects:
        log.warning(
            "%s: the arm fit's residual is %.3g x the noise of a fit with the robot's own parameters free "
            "(lack-of-fit F = %.3g on (%d, %d), p = %.2g): the robot's own gravity (%s) does not match these "
            "torques, and the arm absorbs the difference; identify the robot and pass --beta",
            where,
            lof.ratio,
            lof.F,
            lof.df1,
            lof.df2,
            lof.p,
            robot,
        )
    return est


def _check_finite(est: ArmEstimate, where: str) -> None:
    checks = [("the arm's combinations", est.b), ("the arm vector", est.arm), ("the residual rms", est.rms)]
    if est.equations > est.rank:
        checks += [("their standard errors", est.se), ("their covariance", np.ravel(est.cov))]
    for what, values in checks:
        if not np.all(np.isfinite(np.asarray(values, dtype=float))):
            extra = (
                "a segment's mass came out zero, leaving its centre of mass undefined"
                if what == "the arm vector" and np.all(np.isfinite(est.b))
                else f"torques of magnitude {est.largest_torque:.3g} N m overflow the least-squares fit: "
                "check the units of the torque columns"
            )
            raise DataError(where, f"{what} is not finite ({extra})")


def arm_poses(
    model: GravityModel,
    arm,
    *,
    lengths=None,
    count: int | None = None,
    rng: np.random.Generator,
    candidates: int = 2000,
) -> tuple[np.ndarray, int, ArmStructure]:
    """``(poses, fewest, structure)``: ``count`` poses (inside the joint limits; default one more
    than the fewest that fix the identifiable combinations) for :func:`identify_arm`, chosen
    greedily among ``candidates`` random configurations, each next pose maximising the rank, then
    the product of the singular values, then the smallest one, of the stacked column-scaled
    regressor of the identifiable combinations; ``fewest``: the poses the search needed for the rank."""
    from ..derivation.base import random_configurations

    if count is not None and count < 2:
        raise DataError(
            arm.source,
            f"{count} pose: an arm plan needs at least 2 (standard errors, and the fit tried across postures)",
        )
    _, f_Y = arm_functions(model, arm, lengths)
    st = arm_structure(model, arm, lengths, f_Y=f_Y)
    if not st.rank:
        raise _no_arm(arm, arm.source, model)
    C = random_configurations(model, candidates, rng, within_limits=True)
    Y = f_Y(C)[..., list(st.independent)]
    scale = np.linalg.norm(Y.reshape(-1, st.rank), axis=0)
    Ys = Y / np.where(scale > 0, scale, 1.0)
    G_all = np.einsum("cnr,cns->crs", Ys, Ys)  # per candidate, its Gram matrix
    G = np.zeros((st.rank, st.rank))
    chosen: list[int] = []
    fewest = None
    limit = count if count is not None else None
    while True:
        ev = np.linalg.eigvalsh(G[None] + G_all)
        top = np.maximum(ev[:, -1:], 1e-300)
        good = ev > 1e-12 * top
        r = good.sum(axis=1)
        logs = np.where(good, np.log(np.maximum(ev, 1e-300)), 0.0).sum(axis=1)
        key_min = ev[:, 0]
        order = np.lexsort((key_min, logs, r))[::-1]
        best = next(int(i) for i in order if int(i) not in chosen)
        chosen.append(best)
        G = G + G_all[best]
        if fewest is None and int(r[best]) >= st.rank:
            fewest = len(chosen)
            if limit is None:
                limit = max(fewest + 1, 2)
        if limit is not None and len(chosen) >= limit:
            break
        if fewest is None and len(chosen) >= st.rank + 10:
            break
    if fewest is None or len(chosen) < fewest:
        raise DataError(
            arm.source,
            f"{len(chosen)} poses fix only {int(np.linalg.matrix_rank(G))} of the arm's {st.rank} identifiable "
            f"combinations{'' if fewest is None else f'; the search needed {fewest}'}",
        )
    return C[chosen], fewest, st


def read_arm_estimate(path, arm) -> tuple[float, ...]:
    """The ``arm`` vector of an arm estimate file (``gravsym identify --arm FILE -o``) for the
    arm ``arm`` (:class:`~gravsym.io.arm.ArmModel`): its segment names must be the arm's, in
    order, and its numbers pass :meth:`~gravsym.io.arm.ArmModel.user`'s ranges. Raises
    :class:`~gravsym.errors.DataError`, one line naming the file and the key."""
    from ..errors import OptionError
    from ..io.files import json_number, read_json

    where = str(path)
    try:
        doc = read_json(path)
    except FileNotFoundError:
        raise DataError(where, "no such file") from None
    except (OSError, ValueError) as exc:
        raise DataError(where, f"not a gravsym arm estimate ({type(exc).__name__}: {str(exc)[:200]})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("arm"), list) or not isinstance(doc.get("segments"), list):
        raise DataError(where, "not a gravsym arm estimate (expected 'arm' and 'segments', from 'identify --arm -o')")
    names = [s.get("name") if isinstance(s, dict) else None for s in doc["segments"]]
    if names != list(arm.names):
        shown = ", ".join(str(n)[:40] for n in names[:5])
        raise DataError(where, f"segments: {shown}; the arm file {arm.source} has {', '.join(arm.names)}")
    try:
        values = [json_number(v, f"arm[{k}]") for k, v in enumerate(doc["arm"])]
    except ValueError as exc:
        raise DataError(where, str(exc)) from None
    try:
        return arm.user(values=values, where=where)
    except OptionError as exc:
        raise DataError(where, f"arm: {exc.what}") from None
