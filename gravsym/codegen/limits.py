"""The limits of the generated code's checked calls (issue 30): ``<P>_Q_LO``, ``<P>_Q_HI`` and
``<P>_TAU_MAX`` in the C header, ``Q_LO``, ``Q_HI``, ``TAU_MAX`` in the NumPy module.

Joint limits
    The description's limits widened by a margin, :data:`MARGIN_DEFAULT` (0.05 rad on a
    revolute joint, 0.005 m on a prismatic one; ``--limit-margin RAD[,M]``, each in
    ``[0, MARGIN_MAX]``): a posture a few encoder counts past a limit is not a fault, a
    posture beyond the margin is. A side the description does not limit (a continuous joint,
    a URDF limit beyond the readers' bound, a table without ``limits``) is
    ``+-NO_LIMIT`` (1e4 rad or m, "no limit in the description"), so that a spike of 1e5 is
    still caught. A learned model without description limits takes its training box widened
    by the margin (the box itself stays its trust region, ``<P>_TRAIN_LO``/``_HI``).

Torque limits
    Per joint, in this order: ``--tau-max`` (one value for every joint, or one per joint);
    the description's effort limit (:attr:`gravsym.model.Joint.effort`); else the model's
    own largest ``|tau_g|`` over the joint limits times :data:`TAU_FACTOR` (1.25):
    :data:`SAMPLES` pseudo-random configurations (seeded: the same bound every run) inside
    ``Q_LO..Q_HI`` (a side without a limit sampled over one period, ``[-pi, pi]``, or
    ``[-1, 1]`` m, gravsym's default window), then a local refinement around each joint's
    worst sample (:data:`REFINE_ROUNDS` rounds of :data:`REFINE_SAMPLES` Gaussian steps,
    shrinking), rounded up to 4 significant digits, and at least :data:`TAU_FLOOR` of the
    largest such bound (a joint whose gravity torque is zero everywhere, a vertical first
    axis, would otherwise clamp its rounding errors). A model with symbolic parameters has
    no such maximum: its joints without effort get :data:`NO_TAU` ("no bound known").

The user's arm (``--arm``)
    With an arm, the model maximum is that of ``max(|tau_g(q)|, |tau_g(q) + tau_arm(q)|)``,
    ``tau_arm`` the torque holding a heavy user's arm: the file's nominal user with every
    segment mass times :data:`ARM_TAU_SCALE` (1.5; the nominal lengths). ``|tau_g + k s
    tau_arm|`` is convex in ``k s``, so its largest value over ``0 <= k s <= 1.5`` is at one of
    the two ends: the bound covers every support level ``s`` in [0, 1] and every user up to
    1.5 x the nominal's segment masses at the nominal lengths (a 75 kg nominal: up to about
    112 kg), before the x 1.25. Effort limits and ``--tau-max`` still come first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import LimitOptionError

MARGIN_DEFAULT = (0.05, 0.005)
"""Default margin added to the description's joint limits: rad (revolute), m (prismatic)."""
MARGIN_MAX = 1.0
"""Largest margin accepted, rad or m."""
NO_LIMIT = 1e4
"""The bound (rad or m) of a side the description does not limit."""
TAU_FACTOR = 1.25
"""A joint without effort limit: ``TAU_MAX`` is the model's sampled maximum times this."""
TAU_FLOOR = 1e-3
"""A model-derived ``TAU_MAX`` is at least this fraction of the largest model-derived one."""
NO_TAU = 1e9
"""``TAU_MAX`` (N m or N) of a joint with no effort limit on a model with symbolic parameters."""
SAMPLES = 4096
REFINE_ROUNDS = 4
REFINE_SAMPLES = 256
MAX_TAU_OPTION = 1e9
"""Largest ``--tau-max``, N m or N."""
ARM_TAU_SCALE = 1.5
"""With ``--arm``: the model-derived ``TAU_MAX`` holds the arm at full support of a user whose
segment masses are the file's nominal user's times this (see the module notes)."""


@dataclass(frozen=True)
class CodeLimits:
    """What the checked calls check: ``lo``/``hi`` (rad or m), ``tau_max`` (N m or N) per
    joint, with where each comes from (``q_from``: ``"description"``, ``"none"``,
    ``"training box"`` or a mix ``"description/none"`` for a half-limited joint;
    ``tau_from``: ``"--tau-max"``, ``"effort"``, ``"model"`` or ``"none"``), the margin
    ``(rad, m)``, and a learned model's training box ``train`` (``(lo, hi)`` or ``None``)."""

    lo: tuple
    hi: tuple
    tau_max: tuple
    q_from: tuple
    tau_from: tuple
    margin: tuple = MARGIN_DEFAULT
    train: tuple | None = None
    revolute: tuple = ()
    arm_scale: float | None = None
    """With ``--arm``: the model maximum includes the arm at full support for a user of
    ``arm_scale`` x the nominal's segment masses (:data:`ARM_TAU_SCALE`)."""

    @property
    def n(self) -> int:
        return len(self.lo)

    def summary(self) -> str:
        """One line: where the limits come from (printed by export-c / export-numpy / generate)."""
        mr, mm = self.margin
        kinds = set(self.revolute)
        marg = " / ".join(x for x, k in ((f"{mr:g} rad", True), (f"{mm:g} m", False)) if k in kinds)
        parts = []
        for src, text in (("description", "the description"), ("training box", "the training box")):
            n = sum(src in f.split("/") for f in self.q_from)
            if n:
                parts.append(f"{text} on {n}")
        none = sum("none" in f.split("/") for f in self.q_from)
        q = f"q from {', '.join(parts)} + {marg} margin" if parts else "q: no joint limits in the description"
        if none:
            q += f", +-{NO_LIMIT:g} where unlimited ({none} joint{'s' if none != 1 else ''})"
        counts = {k: sum(f == k for f in self.tau_from) for k in ("--tau-max", "effort", "model", "none")}
        arm = (
            ""
            if self.arm_scale is None
            else f" (with the arm at full support, {self.arm_scale:g} x the nominal user's masses)"
        )
        t = f"effort on {counts['effort']} joints, model max{arm} x{TAU_FACTOR:g} on {counts['model']}"
        if counts["--tau-max"]:
            t = f"--tau-max on {counts['--tau-max']} joints, " + t
        if counts["none"]:
            t += f", no bound known ({NO_TAU:g}, symbolic parameters) on {counts['none']}"
        return f"limits: {q}; tau_max: {t}"

    def describe(self, i: int) -> str:
        """Joint ``i``'s limits and their origin, for the files' comments."""
        u = "rad" if self.revolute[i] else "m"
        tu = "N m" if self.revolute[i] else "N"
        qf = {
            "description": "the description's limits + margin",
            "none": f"no limit in the description (+-{NO_LIMIT:g})",
            "training box": "the training box + margin",
        }
        q = " / ".join(qf[f] for f in dict.fromkeys(self.q_from[i].split("/")))
        tf = {
            "--tau-max": "--tau-max",
            "effort": "the description's effort limit",
            "model": f"the model's max |tau_g| over the limits x {TAU_FACTOR:g}"
            if self.arm_scale is None
            else f"the model's max |tau_g| and |tau_g + tau_arm| over the limits, the arm at full support for a user "
            f"of {self.arm_scale:g} x the nominal's segment masses, x {TAU_FACTOR:g}",
            "none": f"no bound known (symbolic parameters, {NO_TAU:g})",
        }[self.tau_from[i]]
        return f"q in [{self.lo[i]!r}, {self.hi[i]!r}] {u} ({q}); |tau| <= {self.tau_max[i]!r} {tu} ({tf})"


def _numbers(text, option: str, bad: str) -> list[float]:
    """The numbers of a comma-separated option value (or of a sequence), or ``bad`` as the
    option's error."""
    parts = [str(v) for v in text] if isinstance(text, (tuple, list)) else [p.strip() for p in str(text).split(",")]
    try:
        return [float(p) for p in parts]
    except ValueError:
        raise LimitOptionError(option, bad) from None


def parse_margin(text) -> tuple[float, float]:
    """``--limit-margin RAD[,M]``: one value sets both margins (rad and m), two set them apart;
    each finite, in ``[0, MARGIN_MAX]``."""
    vals = _numbers(text, "--limit-margin", f"expected RAD or RAD,M (numbers), got {text!r}")
    if len(vals) not in (1, 2):
        raise LimitOptionError("--limit-margin", f"expected RAD or RAD,M, got {len(vals)} values")
    for v in vals:
        if not (math.isfinite(v) and 0 <= v <= MARGIN_MAX):
            raise LimitOptionError("--limit-margin", f"{v!r} is not a finite margin in [0, {MARGIN_MAX:g}] (rad or m)")
    return (vals[0], vals[-1])


def parse_tau_max(text, n: int | None = None) -> tuple[float, ...]:
    """``--tau-max V`` or ``V1,...,VN``: each finite, in ``(0, MAX_TAU_OPTION]``; with ``n``
    the count is checked (1 or ``n``)."""
    vals = _numbers(text, "--tau-max", f"expected V or V1,...,VN (numbers, N m or N), got {str(text)[:80]!r}")
    for v in vals:
        if not (math.isfinite(v) and 0 < v <= MAX_TAU_OPTION):
            raise LimitOptionError("--tau-max", f"{v!r} is not a finite bound in (0, {MAX_TAU_OPTION:g}] (N m or N)")
    if n is not None and len(vals) not in (1, n):
        raise LimitOptionError("--tau-max", f"{len(vals)} values for {n} joints: give one, or one per joint")
    return tuple(vals)


def gravity_function(routine, fixed=None):
    """A NumPy function ``tau(Q)`` (``(M, N)`` in, ``(M, N)`` out) of a ``gravity`` routine,
    printed as the NumPy module prints it (:mod:`gravsym.codegen.numpy`; here with the
    derivation's NumPy printer, which the codegen modules sit above). ``fixed``: numbers for
    the routine's other inputs, ``{name: values}`` (``gravity_arm``'s ``arm`` and ``s``)."""
    import sympy as sp

    from ..derivation.numeric import _SETTINGS, _NumPyPrinter

    printer = _NumPyPrinter(_SETTINGS)
    names = {s: sp.Symbol(f"q[..., {k}]") for k, s in enumerate(routine.inputs[0][1])}
    for name, symbols in routine.inputs[1:]:
        values = (fixed or {}).get(name)
        if values is None or len(values) != len(symbols):
            raise ValueError(f"{routine.name}: {len(symbols)} numbers for its input {name!r} expected")
        names.update({s: sp.Float(float(v), 17) for s, v in zip(symbols, values)})
    pr = lambda e: printer.doprint(sp.sympify(e).xreplace(names))  # noqa: E731
    lines = ["def gravity(q):", "    q = numpy.asarray(q, dtype=float)"]
    lines += [f"    {s} = numpy.{e.func.__name__}({pr(e.args[0])})" for s, e in routine.trig]
    lines += [f"    {s} = {pr(e)}" for s, e in routine.assignments]
    lines += ["    tau = numpy.empty(q.shape)"]
    lines += [f"    tau[..., {i}] = {pr(e)}" for i, e in enumerate(routine.outputs)]
    lines += ["    return tau"]
    ns = {"numpy": np}
    exec(compile("\n".join(lines) + "\n", "<gravsym limits>", "exec"), ns)  # noqa: S102 - our own printed routine
    return ns["gravity"]


def _round_up(v: float) -> float:
    if v <= 0:
        return v
    e = math.floor(math.log10(v)) - 3
    r = math.ceil(v / 10.0**e) * 10.0**e
    r = float(f"{r:.4g}")
    return r if r >= v else float(np.nextafter(r, np.inf))


def model_max(evaluate, lo, hi, revolute, *, seed: int = 0) -> np.ndarray:
    """Per joint, the largest ``|tau|`` of ``evaluate`` found over the box ``lo..hi`` (an
    unlimited side, ``+-NO_LIMIT``, sampled over ``[-pi, pi]`` or ``[-1, 1]`` m): seeded random
    samples, then the local refinement of the module notes. Non-finite torques are ignored."""
    lo, hi = np.asarray(lo, float).copy(), np.asarray(hi, float).copy()
    n = len(lo)
    for i in range(n):
        w = math.pi if revolute[i] else 1.0
        if lo[i] <= -NO_LIMIT:
            lo[i] = min(-w, hi[i] - 2 * w)
        if hi[i] >= NO_LIMIT:
            hi[i] = max(w, lo[i] + 2 * w)
    rng = np.random.default_rng(seed)
    Q = lo + (hi - lo) * rng.random((SAMPLES, n))

    def absval(Q):
        with np.errstate(all="ignore"):
            t = np.abs(np.asarray(evaluate(Q), float).reshape(len(Q), n))
        return np.where(np.isfinite(t), t, -np.inf)

    T = absval(Q)
    best = T.max(axis=0)
    for j in range(n):
        q0 = Q[int(np.argmax(T[:, j]))].copy()
        sigma = 0.1
        for _ in range(REFINE_ROUNDS):
            C = np.clip(q0 + sigma * (hi - lo) * rng.standard_normal((REFINE_SAMPLES, n)), lo, hi)
            t = absval(C)[:, j]
            k = int(np.argmax(t))
            if t[k] > best[j]:
                best[j], q0 = t[k], C[k]
            sigma *= 0.3
    return np.where(np.isfinite(best), best, 0.0)


def code_limits(
    model, *, margin=None, tau_max=None, train=None, evaluate=None, routine=None, arm=None, arm_routine=None
) -> CodeLimits:
    """The :class:`CodeLimits` of ``model`` (see the module notes). ``margin``: ``(rad, m)`` or
    the ``--limit-margin`` text; ``tau_max``: a sequence (1 or N values) or the ``--tau-max``
    text; ``train``: a learned model's training box ``(lo, hi)``; ``evaluate``: ``tau(Q)`` for
    the model maximum (default: ``routine``, a ``gravity`` routine, printed for NumPy, by
    default the model's; a model with symbolic parameters has none: joints without effort
    get :data:`NO_TAU`); ``arm``: the user's arm (:class:`~gravsym.io.arm.ArmModel`, ``--arm``),
    whose ``gravity_arm`` routine (``arm_routine``, default the model's) at full support for
    :data:`ARM_TAU_SCALE` x the nominal user's masses joins the model maximum."""
    d = model.description
    joints = d.independent_joints
    n = len(joints)
    mr, mm = (
        MARGIN_DEFAULT
        if margin is None
        else (parse_margin(margin) if isinstance(margin, str) else parse_margin(margin))
    )
    rev = tuple(bool(j.kind.is_revolute) for j in joints)
    if train is not None:
        tlo, thi = (tuple(float(v) for v in x) for x in train)
        if len(tlo) != n or len(thi) != n or not all(math.isfinite(v) for v in tlo + thi):
            raise ValueError(f"train: {n} finite lower and upper bounds expected")
        train = (tlo, thi)
    lo, hi, qf = [], [], []
    for i, j in enumerate(joints):
        m = mr if rev[i] else mm
        src = []
        sides = []
        for side, v, sign in (("lo", j.lower, -1), ("hi", j.upper, 1)):
            if v is not None and sp_number(v):
                sides.append(float(v) + sign * m)
                src.append("description")
            elif train is not None:
                sides.append(train[0 if side == "lo" else 1][i] + sign * m)
                src.append("training box")
            else:
                sides.append(sign * NO_LIMIT)
                src.append("none")
        a, b = (max(-NO_LIMIT, min(NO_LIMIT, s)) for s in sides)
        lo.append(a)
        hi.append(b)
        qf.append("/".join(dict.fromkeys(src)))
    opt = None
    if tau_max is not None:
        opt = parse_tau_max(tau_max, n)
        opt = opt * n if len(opt) == 1 else opt
    efforts = [None if j.effort is None else float(j.effort) for j in joints]
    need_model = any(opt is None and e is None for e in efforts)
    mx = None
    if need_model:
        if evaluate is None and routine is None:
            from .routine import base_routine, has_numeric_parameters

            if has_numeric_parameters(model):
                routine = base_routine(model, "gravity")
        if evaluate is None and routine is not None:
            evaluate = gravity_function(routine)
        if evaluate is not None and arm is not None:
            evaluate = _with_arm(model, evaluate, arm, arm_routine)
        if evaluate is not None:
            raw = model_max(evaluate, lo, hi, rev)
            bound = np.array([_round_up(TAU_FACTOR * v) for v in raw])
            floor = TAU_FLOOR * float(bound.max()) if bound.size and bound.max() > 0 else 1e-9
            mx = [_round_up(max(float(v), floor, 1e-9)) for v in bound]
    tau, tf = [], []
    for i in range(n):
        if opt is not None:
            tau.append(float(opt[i]))
            tf.append("--tau-max")
        elif efforts[i] is not None:
            tau.append(efforts[i])
            tf.append("effort")
        elif mx is not None:
            tau.append(mx[i])
            tf.append("model")
        else:
            tau.append(NO_TAU)
            tf.append("none")
    arm_scale = ARM_TAU_SCALE if arm is not None and "model" in tf else None
    return CodeLimits(tuple(lo), tuple(hi), tuple(tau), tuple(qf), tuple(tf), (mr, mm), train, rev, arm_scale)


def _with_arm(model, evaluate, arm, routine=None):
    """``evaluate`` and the arm together for :func:`model_max`: per configuration and joint
    ``max(|tau_g|, |tau_g + tau_arm|)``, ``tau_arm`` at full support for :data:`ARM_TAU_SCALE`
    x the nominal user's segment masses (the ends of the convex ``|tau_g + k tau_arm|``)."""
    if routine is None:
        from .routine import arm_routine, without_base

        routine = arm_routine(without_base(model), arm)
    heavy = list(arm.user(scale=ARM_TAU_SCALE))
    with_arm = gravity_function(routine, {"arm": heavy, "s": [1.0]})

    def both(Q):
        return np.maximum(np.abs(np.asarray(evaluate(Q), float)), np.abs(np.asarray(with_arm(Q), float)))

    return both


def sp_number(v) -> bool:
    import sympy as sp

    return bool(sp.sympify(v).is_number)
