"""Hold-still in a physics engine: the gravity compensator in closed loop on MuJoCo.

The static test of :mod:`gravsym.experiments.virtual` says a joint holds when the model's torque is
within a friction band of the true one; here MuJoCo, which no one here wrote, judges it with
dynamics, static friction, the control period and sensor noise, the way the HomeRehab paper
did it on the device: hold the robot with a PD controller, switch the PD off and apply the
model's torque alone, and see whether the robot stays.

The engine's robot
------------------
:func:`gravsym.engines.mujoco.mujoco_spec` (MuJoCo's URDF compiler on the robot's own URDF, or
gravsym's URDF writer for a table; its gravity is checked against Pinocchio's by
``gravsym verify --reference mujoco``). Added to it:

* each loop closure a ``connect`` equality between two sites at the cut frames (``mimic``
  joints are joint equalities already), stiff (``solref = (2 dt, 1)``);
* on every actuated joint ``i``: static friction ``frictionloss = F_i``, viscous damping
  ``D_i`` and armature (reflected rotor inertia) ``A_i`` (passive and mimic joints: none),
  all scaled from the robot (:class:`EngineOptions`):

  .. math:: F_i = f \\max(G_i, G_{max}/10), \\quad A_i = a \\bar M_{ii}, \\quad D_i = z \\bar M_{ii} \\omega

  with ``G_i`` the joint's largest holding torque over the postures (MuJoCo's own gravity,
  not the model under test), ``M_ii`` its median inertia there and ``omega = 2 pi rate / 50``
  the PD bandwidth; the floor ``G_max / 10`` (``W L / 10`` N m for a revolute joint, ``W / 10``
  N for a prismatic one, ``W = max(max_rev G / L, max_pris G)`` the robot's weight scale and
  ``L`` its reach) gives a joint that carries no weight (a vertical axis, a finger pair) the
  friction of its robot's size;
* checked first: its gravity at the postures equals Pinocchio's (1e-9 of the largest torque);
* joint limits off (a posture starting against a stop would "hold" by the stop, not by the
  torque), time step ``1 / (rate * substeps)``, the ``implicitfast`` integrator.

The experiment (per posture, all postures stepped together on one model, one MjData each,
reset to its posture)
---------------------------------------------------------------------------------
1. ``hold`` seconds of PD about the posture plus the model's torque,
   ``tau = tau_hat(q_m) + K_p (q^* - q_m) - K_d \\dot q`` with ``K_p = m_i omega^2``,
   ``K_d = 2 m_i omega``, ``m_i = 1 / (M^{-1})_{ii}`` the coordinate's effective inertia at
   the posture (``M = J^T M_tree J``);
2. ``duration`` seconds of the model's torque alone, ``tau = tau_hat(q_m)``, where
   ``q_m = q + n``, ``n ~ N(0, sigma^2)`` is the measured position, the torque computed at
   the control rate and held for the period (zero-order hold);
3. the joint drift (largest ``|q_i(t) - q_i(t_0)|`` over step 2, rad or m) and the
   end-effector drift (largest displacement of any leaf body of the tree, the tool frames,
   m); held when every joint drift is within ``joint_tol`` and the end-effector drift within
   ``ee_tol``. Defaults scaled from the robot: ``ee_tol`` 1 % of its reach ``L`` (the largest
   distance of a leaf body from the root over the postures), ``joint_tol = ee_tol / L`` rad
   (``ee_tol`` for a prismatic joint), ``sigma = joint_tol / 50``.

The torque ``tau_hat`` comes from any path a user ships: the generated C header compiled to a
shared library and called in-process through ctypes (double or float, :func:`header_torque`),
the generated NumPy module (:func:`numpy_torque`), a learned model
(:func:`learned_torque`), identified base parameters (the header built with them), or none.
With a user's arm (``validate --arm FILE --support S``), the plant carries the arm
(:func:`gravsym.derivation.arm.with_arm`) and the compensator adds ``s`` times the table's arm
torque: the header's own ``gravity_arm`` (:func:`header_arm_torque`) or the arm torque compiled
for NumPy (:func:`arm_torque_numpy`).

Sensor faults (``validate --engine mujoco --fault KIND``)
---------------------------------------------------------
A :class:`Fault` corrupts one joint's *measured* position ``q_m`` (never the true one) from
``at`` seconds after the switch to the model's torque: ``nan`` (an encoder dropout: NaN for
``length`` seconds), ``spike`` (``size`` added for ``length`` seconds, default 10^3 rad or m),
``stuck`` (the reading frozen at its value at the onset, to the end) or ``drift`` (``size``
rad/s or m/s added, default 0.5 rad/s or 0.05 m/s, to the end). The drive of the plant
receives the commanded torque, saturated at the joint's effort limit (the description's,
when it has one) as a motor would; what it does with a command that is not finite is the
``drive`` option: keep its last command (default), apply zero, or saturate at minus the
effort limit (a NaN converted to an integer set-point on x86 is the most negative integer).
After the onset the run records, per posture, the largest torque commanded (the
compensator's output before the drive, ``inf`` when it was not finite), whether any command
was not finite, and the largest end-effector speed (m/s, from the leaf bodies' positions at
the control rate); a checked compensator also reports the union of the status bits it
returned (:func:`checked_header_torque`).
"""

from __future__ import annotations

import ctypes
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import EngineError

__all__ = [
    "check_budget",
    "EngineOptions",
    "HoldStill",
    "EngineRobot",
    "EngineValidation",
    "homerehab_engine",
    "engine_counts_table",
    "engine_robot",
    "hold_still",
    "sample_postures",
    "header_torque",
    "numpy_torque",
    "learned_torque",
    "zero_torque",
    "joint_order",
    "reordered",
    "with_payload",
    "payload_torque",
    "header_arm_torque",
    "arm_torque_numpy",
    "summary",
    "drift_figure",
    "map_figure",
    "drift_csv",
    "Fault",
    "FAULT_KINDS",
    "fault_table",
    "checked_header_torque",
    "POLICIES",
]


@dataclass(frozen=True)
class EngineOptions:
    """Options of the engine and the experiment (every default scaled from the robot).

    ``friction``: ``f``, static friction as a fraction of the joint's holding-torque scale,
    or ``friction_torque`` (N m or N, scalar or per actuated joint) to give it outright;
    ``damping``: ``z`` (fraction of ``M_ii omega``, default 0: static friction alone);
    ``armature``: ``a`` (fraction of the joint's inertia, default 0.1); ``rate``: control rate
    (Hz); ``substeps``: engine steps per control period; ``hold``, ``duration``: seconds of
    PD and of the model alone; ``noise``: sigma of the position sensor (rad or m, default
    ``joint_tol / 50``); ``ee_tol`` (m), ``joint_tol`` (rad or m): the tolerances.
    """

    friction: float = 0.05
    friction_torque: float | tuple | None = None
    damping: float = 0.0
    armature: float = 0.1
    rate: float = 1000.0
    substeps: int = 1
    hold: float = 0.5
    duration: float = 3.0
    noise: float | None = None
    ee_tol: float | None = None
    joint_tol: float | None = None

    def check(self) -> None:
        for name in ("friction", "damping", "armature"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise EngineError(f"--{name}", f"must be a finite number >= 0, got {v}")
        for name in ("rate", "duration"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise EngineError(f"--{name}", f"must be a finite number > 0, got {v}")
        if self.friction_torque is not None:
            ft = np.asarray(self.friction_torque, float)
            if ft.ndim > 1 or not (np.all(np.isfinite(ft)) and np.all(ft >= 0)):
                raise EngineError("--friction-torque", f"must be finite numbers >= 0, got {self.friction_torque}")
        if not (math.isfinite(self.hold) and self.hold >= 0):
            raise EngineError("--hold", f"must be a finite number >= 0, got {self.hold}")
        if not (isinstance(self.substeps, int) and 1 <= self.substeps <= 100):
            raise EngineError("--substeps", f"must be an integer in 1..100, got {self.substeps}")
        steps = (self.hold + self.duration) * self.rate * self.substeps
        if steps > MAX_STEPS:
            raise EngineError(
                "--duration",
                f"{steps:.3g} engine steps per posture; at most {MAX_STEPS:.3g} "
                "(shorten --duration or --hold, or lower --rate)",
            )
        if round(self.duration * self.rate) < 1:  # no step on the model's torque alone: every posture would "hold"
            raise EngineError(
                "--rate",
                f"{self.duration:g} s at {self.rate:g} Hz is no control period on the model's torque alone; "
                "at least one (raise --rate or --duration)",
            )
        for name in ("noise", "ee_tol", "joint_tol"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= (0 if name == "noise" else 1e-300)):
                raise EngineError(
                    f"--{name.replace('_', '-')}",
                    f"must be a finite number {'>= 0' if name == 'noise' else '> 0'}, got {v}",
                )


MAX_STEPS = 1.5e6
"""Most engine steps of one ``validate --engine mujoco``: postures x runs x control periods x
substeps (each posture is one MjData stepped once per step: 26-40 us a posture-step on elbow3 and
panda on this 2-core machine, so about a minute at the bound; the default run, 20 postures x
3,500 periods, takes 70,000, and the HomeRehab experiment 120 x 3,500 x 3 models, 1.26e6)."""

MAX_POSTURES = 500
"""Most postures one run may hold (one MjData each, all in memory: about 0.5 MB each for panda,
so 250 MB at the bound; 5,000 took 2.5 GB and a MuJoCo FatalError)."""


def check_budget(options: EngineOptions, postures: int, runs: int = 1) -> None:
    """Refuse a run of more than :data:`MAX_STEPS` engine steps in all (``postures`` held
    ``runs`` times, each ``round(hold rate) + round(duration rate)`` control periods of
    ``substeps`` steps)."""
    periods = round(options.hold * options.rate) + round(options.duration * options.rate)
    total = postures * runs * periods * options.substeps
    if total > MAX_STEPS:
        raise EngineError(
            "--duration",
            f"{postures} postures x {runs} run{'s' if runs > 1 else ''} x {periods} control periods x "
            f"{options.substeps} substeps = {total:.3g} engine steps; at most {MAX_STEPS:.3g} (about a minute): "
            "fewer --postures, a shorter --duration or --hold, or a lower --rate",
        )


FAULT_KINDS = ("nan", "spike", "stuck", "drift")
"""Encoder faults :class:`Fault` injects (module notes)."""


@dataclass(frozen=True)
class Fault:
    """One encoder fault on the measured position of joint ``joint`` (index of the independent
    joints), from ``at`` seconds after the switch to the model's torque (module notes).

    ``length`` (s): how long a ``nan`` dropout or a ``spike`` lasts (``stuck`` and ``drift``
    last to the end); ``size``: the spike's offset (rad or m, default 10^3) or the drift's rate
    (rad/s or m/s, default 0.5 rad/s, 0.05 m/s)."""

    kind: str
    joint: int
    at: float = 0.5
    length: float = 0.02
    size: float | None = None

    def check(self, n_joints: int, options: EngineOptions) -> None:
        if self.kind not in FAULT_KINDS:
            raise EngineError("--fault", f"unknown fault {self.kind!r} ({', '.join(FAULT_KINDS)})")
        if not (isinstance(self.joint, (int, np.integer)) and 0 <= self.joint < n_joints):
            raise EngineError("--fault-joint", f"joint index {self.joint} of {n_joints}")
        if not (math.isfinite(self.at) and 0 <= self.at < options.duration):
            raise EngineError(
                "--fault-at",
                f"{self.at:g} s: the fault must start within the {options.duration:g} s on the model's torque",
            )
        if not (math.isfinite(self.length) and self.length > 0):
            raise EngineError("--fault-length", f"must be a finite number > 0, got {self.length}")
        if self.size is not None and not math.isfinite(self.size):
            raise EngineError("--fault-size", f"must be a finite number, got {self.size}")

    def size_for(self, revolute: bool) -> float:
        if self.size is not None:
            return float(self.size)
        if self.kind == "spike":
            return 1e3
        return 0.5 if revolute else 0.05

    def active(self, t: float) -> bool:
        """Whether the fault acts ``t`` seconds after the switch."""
        if t < self.at - 1e-12:
            return False
        return self.kind in ("stuck", "drift") or t < self.at + self.length - 1e-12

    def apply(self, Qm: np.ndarray, t: float, onset: np.ndarray | None, revolute: bool) -> np.ndarray:
        """The measured positions ``Qm`` (M, N) as the faulty encoder reports them at ``t``;
        ``onset``: the joint's readings at the first faulty tick (for ``stuck``)."""
        if not self.active(t):
            return Qm
        Qm = Qm.copy()
        j = self.joint
        if self.kind == "nan":
            Qm[:, j] = np.nan
        elif self.kind == "spike":
            Qm[:, j] += self.size_for(revolute)
        elif self.kind == "stuck":
            Qm[:, j] = onset
        else:
            Qm[:, j] += self.size_for(revolute) * (t - self.at)
        return Qm

    def describe(self, joint_name: str, revolute: bool) -> str:
        u = "rad" if revolute else "m"
        if self.kind == "nan":
            what = f"NaN dropout for {self.length * 1000:g} ms"
        elif self.kind == "spike":
            what = f"spike of {self.size_for(revolute):g} {u} for {self.length * 1000:g} ms"
        elif self.kind == "stuck":
            what = "reading stuck at its value"
        else:
            what = f"drift of {self.size_for(revolute):g} {u}/s"
        return f"{what} on {joint_name}'s encoder from {self.at:g} s after the switch"


def fault_table(result: HoldStill, other: HoldStill | None = None, *, bits=None, names=None) -> str:
    """Per posture, after the fault's onset: the largest torque commanded and end-effector
    speed of ``result`` (and of ``other`` side by side, e.g. the plain and the checked call),
    with the status bits a checked compensator returned (``bits``: ``{bit: name}``); ``names``
    the column labels (default the runs' labels)."""

    def status(r, k):
        if r.status is None:
            return ""
        v = int(r.status[k])
        names = [n for b, n in sorted((bits or {}).items()) if v & b]
        return "ok" if v == 0 else ("+".join(names) or str(v))

    def cells(r, k):
        t = "not finite" if r.nonfinite[k] else f"{r.peak_torque[k]:.4g}"
        return [t, f"{r.peak_speed[k]:.4g}"] + ([status(r, k)] if r.status is not None else [])

    rs = [result] + ([other] if other is not None else [])
    names = list(names) if names is not None else [r.label for r in rs]
    head = ["posture"]
    for r, n in zip(rs, names):
        head += [f"{n}: max abs(tau) (N m)", f"{n}: max tip speed (m/s)"] + (
            [f"{n}: status"] if r.status is not None else []
        )
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for k in range(len(result.postures)):
        row = [str(k + 1)]
        for r in rs:
            row += cells(r, k)
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class EngineRobot:
    """The compiled MuJoCo model and what the experiment needs of it."""

    mm: object  # mujoco.MjModel
    model: object  # the GravityModel of the description (kinematics; not the torque under test)
    qadr: np.ndarray  # qpos addresses of the tree joints
    vadr: np.ndarray  # dof addresses of the tree joints
    iadr: np.ndarray  # dof addresses of the independent (actuated) joints
    tips: np.ndarray  # body ids of the leaf bodies (the end effectors)
    friction: np.ndarray  # (N,) F_i, N m or N
    armature: np.ndarray  # (N,)
    damping: np.ndarray  # (N,)
    inertia: np.ndarray  # (N,) median M_ii over the postures (without armature)
    gravity_scale: np.ndarray  # (N,) G_i
    reach: float  # L, m
    regularized: tuple[str, ...] = ()


@dataclass(frozen=True)
class HoldStill:
    """One run: per posture, the drifts and the verdict."""

    postures: np.ndarray  # (M, N) the commanded postures q*
    joint_drift: np.ndarray  # (M, N) rad or m
    ee_drift: np.ndarray  # (M,) m
    tips: np.ndarray  # (M, 3) position of the farthest tip at the switch (m, base frame)
    joint_tol: np.ndarray  # (N,)
    ee_tol: float
    noise: np.ndarray  # (N,)
    robot: EngineRobot = field(repr=False)
    label: str = ""
    fault: Fault | None = None
    peak_torques: np.ndarray | None = (
        None  # (M, N) after the fault's onset: largest |tau_i| commanded (inf: not finite)
    )
    nonfinite: np.ndarray | None = None  # (M,) bool: a command that was not finite after the onset
    peak_speed: np.ndarray | None = None  # (M,) largest end-effector speed after the onset, m/s
    status: np.ndarray | None = None  # (M,) union of a checked compensator's status bits after the onset

    @property
    def peak_torque(self) -> np.ndarray | None:
        """(M,) after the fault's onset: the largest |tau| commanded on any joint (inf: not finite)."""
        return None if self.peak_torques is None else self.peak_torques.max(axis=1)

    @property
    def held(self) -> np.ndarray:
        return np.all(self.joint_drift <= self.joint_tol, axis=1) & (self.ee_drift <= self.ee_tol)


def sample_postures(model, count: int, rng: np.random.Generator, *, margin: float = 0.1) -> np.ndarray:
    """``count`` postures inside the joint limits, ``margin`` of each range kept free at both
    ends (revolute joints without limits in [-pi, pi], prismatic in [-1, 1] m); for a closed
    chain only postures where the loop assembles inside the passive joints' limits."""
    from ..engines.mujoco import joint_maps

    if not 1 <= count <= MAX_POSTURES:
        raise EngineError("--postures", f"between 1 and {MAX_POSTURES} postures, got {count}")
    d = model.description
    lo, hi = [], []
    for j in d.independent_joints:
        a, b = (-np.pi, np.pi) if j.kind.is_revolute else (-1.0, 1.0)
        a = max(a, float(j.lower)) if j.lower is not None else a
        b = min(b, float(j.upper)) if j.upper is not None else b
        w = b - a
        lo.append(a + margin * w)
        hi.append(b - margin * w)
    lo, hi = np.array(lo), np.array(hi)
    if not d.is_closed:
        return lo + (hi - lo) * rng.random((count, model.dof))
    theta, _ = joint_maps(model)
    limits = [
        (float(j.lower) if j.lower is not None else -np.inf, float(j.upper) if j.upper is not None else np.inf)
        for j in d.joints
    ]
    out = []
    for _ in range(50):
        for q in lo + (hi - lo) * rng.random((count, model.dof)):
            with np.errstate(all="ignore"):
                th = theta(q)
            if np.all(np.isfinite(th)) and all(a <= t <= b for t, (a, b) in zip(th, limits)):
                out.append(q)
        if len(out) >= count:
            return np.array(out[:count])
    raise EngineError(
        d.source, f"the loop assembles at {len(out)} of {50 * count} sampled postures; give postures in a CSV"
    )


def engine_robot(
    model, postures: np.ndarray, *, options: EngineOptions = EngineOptions(), from_source: bool = True
) -> EngineRobot:
    """Build the engine's robot of ``model.description`` (see the module notes) and its scales
    from ``postures`` (M, N); ``from_source=False`` compiles the description as gravsym holds
    it (:func:`gravsym.io.write_urdf`) even when it was read from a URDF."""
    from ..engines.mujoco import (
        compile_spec,
        joint_maps,
        load_mujoco,
        mujoco_gravity,
        mujoco_spec,
        regularize_inertias,
        tree_addresses,
    )

    mujoco = load_mujoco()

    options.check()
    d = model.description
    where = d.source or d.name
    from_source = from_source and d.chain is None  # a sub-chain is its own robot, not the file it was cut from
    spec = mujoco_spec(d, regularize=False, from_source=from_source)
    regularized = tuple(regularize_inertias(spec))
    dt = 1.0 / (options.rate * options.substeps)
    spec.option.timestep = dt
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    for k, c in enumerate(d.closures):
        sites = []
        for body, T in ((c.body_a, c.frame_a), (c.body_b, c.frame_b)):
            pos = [float(np.asarray(T[i, 3].evalf(), float)) for i in range(3)]
            sites.append(spec.body(body).add_site(name=f"_gravsym_loop{k}_{len(sites)}", pos=pos).name)
        spec.add_equality(
            type=mujoco.mjtEq.mjEQ_CONNECT, objtype=mujoco.mjtObj.mjOBJ_SITE, name1=sites[0], name2=sites[1]
        )
    for e in spec.equalities:
        e.solref = [2 * dt, 1.0]
        e.solimp = [0.99, 0.999, 0.001, 0.5, 2.0]
    mm0 = compile_spec(spec, where)
    # scales of the robot: MuJoCo's own gravity and inertia at the postures (not the model under test)
    g_mj = mujoco_gravity(model, mm0, postures)
    _agrees_with_pinocchio(model, g_mj, postures, from_source=from_source)
    G = np.abs(g_mj).max(axis=0)
    qadr, vadr = tree_addresses(mm0, d)
    ind = [k for k, j in enumerate(d.joints) if not j.dependent]
    theta, J = joint_maps(model)
    md = mujoco.MjData(mm0)
    Mii, reach = [], 0.0
    tips = _tips(mm0)
    root = mm0.body(d.root).id if d.root in [mm0.body(i).name for i in range(mm0.nbody)] else 0
    full = np.zeros((mm0.nv, mm0.nv))
    for q in postures:
        md.qpos[:] = mm0.qpos0
        md.qpos[qadr] = theta(q)
        mujoco.mj_forward(mm0, md)
        mujoco.mj_fullM(mm0, md, full)
        Jq = J(q)
        Mii.append(np.diag(Jq.T @ full[np.ix_(vadr, vadr)] @ Jq))
        reach = max(reach, float(np.linalg.norm(md.xpos[tips] - md.xpos[root], axis=1).max()))
    Mbar = np.median(np.array(Mii), axis=0)
    if options.friction_torque is not None:
        F = np.broadcast_to(np.asarray(options.friction_torque, float), (model.dof,)).copy()
    else:
        rev = np.array([j.kind.is_revolute for j in d.independent_joints])
        L = reach or 1.0
        weight = max(G[rev].max(initial=0.0) / L, G[~rev].max(initial=0.0))  # N: the robot's weight scale
        floor = np.where(rev, weight * L, weight) / 10  # N m for revolute joints, N for prismatic
        F = options.friction * np.maximum(G, floor)
    omega = 2 * np.pi * options.rate / 50
    A = options.armature * Mbar
    D = options.damping * Mbar * omega
    for k, i in enumerate(ind):
        jt = spec.joint(d.joints[i].name)
        jt.frictionloss = float(F[k])
        jt.armature = float(A[k])
        jt.damping = [float(D[k]), 0.0, 0.0]  # linear coefficient (MuJoCo 4: polynomial damping)
        jt.solref_friction = [2 * dt, 1.0]
        jt.solimp_friction = [0.99, 0.999, 0.001, 0.5, 2.0]
    mm = compile_spec(spec, where)
    return EngineRobot(mm, model, qadr, vadr, vadr[ind], tips, F, A, D, Mbar, G, reach or 1.0, regularized)


def _agrees_with_pinocchio(model, g_mj: np.ndarray, postures: np.ndarray, *, from_source: bool) -> None:
    """Before MuJoCo judges anything: its gravity at the postures is Pinocchio's (1e-9 of the
    largest torque), or the engine would hold another robot than the one described."""
    from ..engines.mujoco import MujocoError
    from ..engines.pinocchio import pinocchio_at, pinocchio_model

    ref, _ = pinocchio_at(model, pinocchio_model(model.description, from_source=from_source), postures)
    err = float(np.abs(g_mj - ref).max()) if len(ref) else 0.0
    scale = max(float(np.abs(ref).max(initial=0.0)), 1e-300)
    if not err <= 1e-9 * scale:
        raise MujocoError(
            model.description.source or model.description.name,
            f"MuJoCo's gravity differs from Pinocchio's by {err:.3g} (largest torque {scale:.3g}): "
            "the engine would hold another robot than the one described",
        )


def _tips(mm) -> np.ndarray:
    parents = set(int(mm.body_parentid[i]) for i in range(1, mm.nbody))
    leaves = [i for i in range(1, mm.nbody) if i not in parents]
    return np.array(leaves or [mm.nbody - 1], int)


def hold_still(
    robot: EngineRobot,
    torque,
    postures: np.ndarray,
    *,
    options: EngineOptions = EngineOptions(),
    rng: np.random.Generator,
    label: str = "",
    fault: Fault | None = None,
    drive: str = "hold",
) -> HoldStill:
    """Run the experiment (module notes) at ``postures`` (M, N) with ``torque``: a function of
    the measured positions ``(M, N)`` returning the holding torques ``tau_g = dV/dq`` ``(M, N)``
    (N m or N) that are applied. With ``fault``, that encoder fault corrupts the measured
    positions after the switch, and the run records the torques commanded and the end-effector
    speed after its onset; a ``torque`` with a ``status`` attribute (``(M,)`` ints of its last
    call, :func:`checked_header_torque`) has its bits collected. ``drive``: what the plant's
    drive applies for a command that is not finite (fault runs): its last command (``hold``),
    ``zero``, or ``saturate`` (minus the effort limit, or minus 10x the joint's gravity scale
    when the description has none)."""
    from ..engines.mujoco import joint_maps, load_mujoco

    mujoco = load_mujoco()

    options.check()
    mm, model = robot.mm, robot.model
    P = np.atleast_2d(np.asarray(postures, float))
    M, N = P.shape
    if N != model.dof:
        raise EngineError("postures", f"{N} columns, the robot has {model.dof} joints")
    theta, J = joint_maps(model)
    kinds = np.array([j.kind.is_revolute for j in model.description.independent_joints])
    ee_tol = options.ee_tol if options.ee_tol is not None else 0.01 * robot.reach
    jt = options.joint_tol if options.joint_tol is not None else ee_tol / robot.reach
    joint_tol = np.where(kinds, jt, ee_tol) if options.joint_tol is None else np.full(N, jt)
    noise = np.full(N, options.noise) if options.noise is not None else joint_tol / 50
    datas = []
    full = np.zeros((mm.nv, mm.nv))
    Kp, Kd = np.empty((M, N)), np.empty((M, N))
    omega = 2 * np.pi * options.rate / 50
    for k, q in enumerate(P):
        md = mujoco.MjData(mm)
        md.qpos[:] = mm.qpos0
        md.qpos[robot.qadr] = theta(q)
        mujoco.mj_forward(mm, md)
        mujoco.mj_fullM(mm, md, full)
        Jq = J(q)
        # the effective inertia of each coordinate, 1 / (M^-1)_ii <= M_ii: explicit PD gains on
        # it stay stable when the joints are coupled (a light wrist under a heavy arm)
        meff = 1.0 / np.diag(np.linalg.inv(Jq.T @ full[np.ix_(robot.vadr, robot.vadr)] @ Jq))
        Kp[k], Kd[k] = meff * omega**2, 2 * meff * omega
        datas.append(md)
    iadr, tips, sub = robot.iadr, robot.tips, options.substeps
    n_hold, n_free = int(round(options.hold * options.rate)), int(round(options.duration * options.rate))
    qi = robot.qadr[_ind(model)]
    Q = np.array([md.qpos[qi] for md in datas])
    V = np.zeros((M, N))
    q0 = tip0 = None
    drift = np.zeros((M, N))
    ee = np.zeros(M)
    if fault is not None:
        fault.check(N, options)
        fault_rev = bool(kinds[fault.joint])
    effort = np.array(
        [
            float(j.effort) if fault is not None and getattr(j, "effort", None) is not None else np.inf
            for j in model.description.independent_joints
        ]
    )  # the drives saturate (fault runs only: others unchanged)
    applied = np.zeros((M, N))  # what each drive applies: its last valid command, saturated at the effort limit
    peak = np.zeros((M, N))
    bad = np.zeros(M, bool)
    speed = np.zeros(M)
    bits = np.zeros(M, np.int64)
    onset = tip_prev = None
    checked = hasattr(torque, "status")
    for step in range(n_hold + n_free):
        if step == n_hold:
            q0 = Q.copy()
            tip0 = np.array([md.xpos[tips] for md in datas])
            tip_prev = tip0
        Qm = Q + rng.normal(0.0, 1.0, Q.shape) * noise
        t = (step - n_hold) / options.rate
        after = fault is not None and step >= n_hold and t >= fault.at - 1e-12
        if after:
            if onset is None:
                onset = Qm[:, fault.joint].copy()
            Qm = fault.apply(Qm, t, onset, fault_rev)
        with np.errstate(invalid="ignore", over="ignore"):
            tau = np.asarray(torque(Qm), float).reshape(M, N)
            if step < n_hold:
                tau = tau + Kp * (P - Qm) - Kd * V
        if after:
            fin = np.isfinite(tau).all(axis=1)
            bad |= ~fin
            peak = np.maximum(peak, np.where(np.isfinite(tau), np.abs(tau), np.inf))
            if checked:
                bits |= np.asarray(torque.status, np.int64).reshape(M)
        if drive == "hold":
            fallback = applied
        elif drive == "zero":
            fallback = np.zeros_like(applied)
        else:
            fallback = np.broadcast_to(-np.where(np.isfinite(effort), effort, 10 * robot.gravity_scale), applied.shape)
        applied = np.where(np.isfinite(tau), np.clip(np.nan_to_num(tau), -effort, effort), fallback)
        for k, md in enumerate(datas):
            md.qfrc_applied[iadr] = applied[k]
            for _ in range(sub):
                mujoco.mj_step(mm, md)
            Q[k] = md.qpos[qi]
            V[k] = md.qvel[iadr]
        if step >= n_hold:
            drift = np.maximum(drift, np.abs(Q - q0))
            tip = np.array([md.xpos[tips] for md in datas])
            ee = np.maximum(ee, np.linalg.norm(tip - tip0, axis=2).max(axis=1))
            if after:
                speed = np.maximum(speed, np.linalg.norm(tip - tip_prev, axis=2).max(axis=1) * options.rate)
            tip_prev = tip
    if q0 is None:  # no free phase (duration rounds to zero steps)
        tip0 = np.array([md.xpos[tips] for md in datas])
    far = np.array([t[np.argmax(np.linalg.norm(t, axis=1))] for t in tip0])
    if fault is None:
        return HoldStill(P, drift, ee, far, joint_tol, float(ee_tol), noise, robot, label)
    return HoldStill(
        P,
        drift,
        ee,
        far,
        joint_tol,
        float(ee_tol),
        noise,
        robot,
        label,
        fault,
        peak,
        bad,
        speed,
        bits if checked else None,
    )


def _ind(model) -> list[int]:
    return [k for k, j in enumerate(model.description.joints) if not j.dependent]


# -- a plant that is not the model (validate --plant) -------------------------------------------


def joint_order(compensator, plant, where: str) -> np.ndarray | None:
    """The plant's joints matched to the compensator's by name: ``perm`` with
    ``plant.joint_names[i] == compensator.joint_names[perm[i]]`` (``None`` when the order is the
    same). Both descriptions must have the same joints (independent and tree joints, by name);
    otherwise one line naming the joints that differ."""
    a, b = list(compensator.joint_names), list(plant.joint_names)
    ta, tb = {j.name for j in compensator.joints}, {j.name for j in plant.joints}
    if set(a) != set(b) or ta != tb or len(a) != len(b):
        only_p = sorted((set(b) | tb) - (set(a) | ta))
        only_c = sorted((set(a) | ta) - (set(b) | tb))
        if not only_p and not only_c:  # the same names, other roles (a joint passive or mimic in one of them)
            only_p, only_c = sorted(set(b) - set(a)), sorted(set(a) - set(b))
        say = lambda names: ", ".join(names[:12]) + (" ..." if len(names) > 12 else "") or "none"
        raise EngineError(
            where,
            f"the plant's joints differ from the compensator's {compensator.name!r} (matched by name): "
            f"only in the plant: {say(only_p)}; only in the compensator: {say(only_c)}",
        )
    perm = np.array([a.index(n) for n in b], int)
    return None if np.array_equal(perm, np.arange(len(a))) else perm


def reordered(torque, perm: np.ndarray | None):
    """``torque`` of the compensator's joint order as a function of the plant's (``perm`` of
    :func:`joint_order`)."""
    if perm is None:
        return torque
    inv = np.argsort(perm)
    return lambda Q: np.asarray(torque(np.asarray(Q, float)[:, inv]), float).reshape(len(Q), -1)[:, perm]


def with_payload(description, link: str, mass: float, com=(0.0, 0.0, 0.0)):
    """``description`` carrying a point mass ``mass`` (kg) at ``com`` (m, in ``link``'s frame),
    lumped into the body ``link`` rides on (the plant's payload: its gravity is
    :math:`\tau_g(q) + Y_p(q) [m, m c]^T`)."""
    import sympy as sp
    from dataclasses import replace

    from ..derivation.payload import payload_frame
    from ..model import Inertial

    k, c0, R = payload_frame(description, link)
    exact = lambda v: sp.Rational(repr(float(v)))
    c = sp.Matrix(c0) + sp.Matrix(R) * sp.Matrix([exact(v) for v in com])
    name = description.moving_bodies[k].name
    point = Inertial.from_com(exact(mass), tuple(c), (0, 0, 0, 0, 0, 0))
    bodies = tuple(replace(b, inertial=b.inertial + point) if b.name == name else b for b in description.bodies)
    return replace(description, bodies=bodies)


def payload_torque(torque, model, link: str, mass: float, com=(0.0, 0.0, 0.0)):
    """``torque`` plus the payload's, :math:`Y_p(q) [m, m c]^T` (``Y_p`` of ``model`` at
    ``link``, compiled NumPy), the compensator of a robot that carries a known payload."""
    from ..derivation.numeric import compile_matrix
    from ..derivation.payload import payload_regressor

    f_Y = compile_matrix(model.definitions, payload_regressor(model, link), model.q)
    theta = np.array([mass, *(mass * np.asarray(com, float))], float)
    return lambda Q: (
        np.asarray(torque(Q), float).reshape(len(Q), -1)
        + np.asarray(f_Y(np.asarray(Q, float)), float).reshape(len(Q), -1, 4) @ theta
    )


# -- torque sources ----------------------------------------------------------------------------


def zero_torque(model):
    """No compensation: the motors apply nothing."""
    return lambda Q: np.zeros((len(Q), model.dof))


def _header_library(model, *, real: str, function: str, missing: str, shim, library: str, arm=None):
    """Compile the generated header of ``model`` (prefix ``gs``; with ``arm``, an
    :class:`~gravsym.io.arm.ArmModel`, its ``gs_gravity_arm`` too) with the strict flags of
    ``verify --generated`` and the C ``shim(header path, N)`` calling ``gs_<function>`` into a
    shared library loaded in-process; ``(library, header text)``. ``missing``: the message when
    the header has no such function (symbolic parameters)."""
    from ..codegen.c import c_header
    from ..prove.generated import C_FLAGS, GeneratedError

    import shutil
    import subprocess

    files = c_header(model, real=real, prefix="gs", arm=arm)
    name, text = next(iter(files.items()))
    if f"gs_{function}(const" not in text:
        raise EngineError(model.description.source, missing)
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise GeneratedError(name, "no C compiler found (gcc or cc)")
    with tempfile.TemporaryDirectory() as tmp:
        h = Path(tmp) / name
        h.write_text(text)
        src = Path(tmp) / "shim.c"
        src.write_text(shim(h, model.dof))
        lib = Path(tmp) / library
        res = subprocess.run([cc, *C_FLAGS, str(src), "-o", str(lib), "-lm"], capture_output=True, text=True)
        if res.returncode != 0:
            first = (res.stderr.strip().splitlines() or ["?"])[0]
            raise GeneratedError(name, f"does not compile: {first}")
        return ctypes.CDLL(str(lib)), text


def header_torque(model, *, real: str = "double", workdir=None):
    """The generated C header of ``model`` (its ``<prefix>_gravity(q, tau)``), compiled with the
    strict flags of ``verify --generated`` into a shared library and called in-process through
    ctypes, one call per posture and control tick, in ``real`` (double or float) precision."""
    dll, _ = _header_library(
        model,
        real=real,
        function="gravity",
        missing="the header has no gs_gravity(q, tau) (symbolic parameters): identify them first (--beta)",
        shim=lambda h, N: (
            f'#include "{h}"\n'
            f"void w_batch(int n, const gs_real *q, gs_real *t) {{ for (int k = 0; k < n; ++k) gs_gravity(q + {N} * k, t + {N} * k); }}\n"
        ),
        library="libhold.so",
    )
    dtype, ctype = (np.float64, ctypes.c_double) if real == "double" else (np.float32, ctypes.c_float)
    fn = dll.w_batch
    fn.argtypes = [ctypes.c_int, ctypes.POINTER(ctype), ctypes.POINTER(ctype)]
    fn.restype = None

    def torque(Q):
        q = np.ascontiguousarray(Q, dtype=dtype)
        out = np.empty_like(q)
        fn(len(q), q.ctypes.data_as(ctypes.POINTER(ctype)), out.ctypes.data_as(ctypes.POINTER(ctype)))
        return out.astype(float)

    torque.library = dll  # keeps the library loaded as long as the function lives
    return torque


def header_arm_torque(model, arm, values, s: float, *, real: str = "double"):
    """The generated C header of ``model`` built with the arm ``arm`` (``--arm``,
    :class:`~gravsym.io.arm.ArmModel`): its ``<prefix>_gravity_arm(q, arm, s, tau)``, the
    robot's gravity plus ``s`` (the support level) times the torque holding the arm of the
    run-time vector ``values`` (:meth:`~gravsym.io.arm.ArmModel.parameters` layout), compiled
    and called like :func:`header_torque`. The function's ``at(s2)`` is the same library at
    the support level ``s2``."""
    from ..derivation.arm import ARM_FIELDS

    n = ARM_FIELDS * len(arm.segments)
    if len(values) != n:
        raise EngineError("--arm", f"{len(values)} arm numbers, the arm has {len(arm.segments)} segments ({n} numbers)")
    dll, _ = _header_library(
        model,
        real=real,
        function="gravity_arm",
        missing="the header has no gs_gravity_arm (symbolic parameters): identify them first (--beta)",
        shim=lambda h, N: (
            f'#include "{h}"\n'
            f"void w_arm(int n, const gs_real *q, const gs_real *arm, gs_real s, gs_real *t) "
            f"{{ for (int k = 0; k < n; ++k) gs_gravity_arm(q + {N} * k, arm, s, t + {N} * k); }}\n"
        ),
        library="libarm.so",
        arm=arm,
    )
    dtype, ctype = (np.float64, ctypes.c_double) if real == "double" else (np.float32, ctypes.c_float)
    fn = dll.w_arm
    fn.argtypes = [ctypes.c_int, ctypes.POINTER(ctype), ctypes.POINTER(ctype), ctype, ctypes.POINTER(ctype)]
    fn.restype = None
    a = np.ascontiguousarray(values, dtype=dtype)

    def at(level: float):
        def torque(Q):
            q = np.ascontiguousarray(Q, dtype=dtype)
            out = np.empty_like(q)
            fn(
                len(q),
                q.ctypes.data_as(ctypes.POINTER(ctype)),
                a.ctypes.data_as(ctypes.POINTER(ctype)),
                ctype(float(level)),
                out.ctypes.data_as(ctypes.POINTER(ctype)),
            )
            return out.astype(float)

        torque.library = dll  # keeps the library loaded as long as the function lives
        torque.at = at  # the same library at another support level (one compile for every level)
        return torque

    return at(s)


def arm_torque_numpy(torque, model, arm, values, s: float):
    """``torque`` plus ``s`` times the arm's, :func:`gravsym.derivation.arm.arm_torque` of
    ``model`` for the run-time vector ``values`` (compiled NumPy): the compensator of a device
    that supports the user's arm at level ``s`` (``--torque numpy``, ``--learned``); its
    ``at(s2)`` the same at the level ``s2``."""
    from ..derivation.arm import arm_torque
    from ..derivation.numeric import compile_matrix

    import sympy as sp

    exact = [sp.Rational(repr(float(v))) for v in values]
    f = compile_matrix(model.definitions, sp.Matrix(arm_torque(model, arm, exact)), model.q)

    def at(level: float):
        k = float(level)

        def total(Q):
            return np.asarray(torque(Q), float).reshape(len(Q), -1) + k * np.asarray(
                f(np.asarray(Q, float)), float
            ).reshape(len(Q), -1)

        total.at = at  # the same compiled arm torque at another support level
        return total

    return at(s)


POLICIES = ("zero", "hold", "clamp")
"""The checked call's fault policies, in the order of their header values (``<P>_POLICY_*``)."""


def checked_header_torque(model, *, policy: str = "hold", real: str = "double"):
    """The generated header's checked call ``<prefix>_gravity_checked(q, tau, policy)``,
    compiled like :func:`header_torque` and called once per posture and control tick with the
    loop's last torque of that posture in ``tau`` (so ``hold`` keeps the last good one). The
    returned function has ``status`` (``(M,)`` ints of its last call) and ``bits``
    (``{bit: name}``) attributes; its limits are the header's (``Q_LO``, ``Q_HI``, ``TAU_MAX``)."""
    import re

    if policy not in POLICIES:
        raise EngineError("--fault-policy", f"unknown policy {policy!r} ({', '.join(POLICIES)})")
    dll, text = _header_library(
        model,
        real=real,
        function="gravity_checked",
        missing="the header has no gs_gravity_checked (symbolic parameters): identify them first (--beta)",
        shim=lambda h, N: (
            f'#include "{h}"\n'
            f"void w_checked(int n, const gs_real *q, gs_real *t, int policy, int *st) {{\n"
            f"    for (int k = 0; k < n; ++k) st[k] = gs_gravity_checked(q + {N} * k, t + {N} * k, policy);\n}}\n"
            f"void w_tau_max(gs_real *t) {{ static const gs_real m[{N}] = GS_TAU_MAX; for (int i = 0; i < {N}; ++i) t[i] = m[i]; }}\n"
        ),
        library="libchecked.so",
    )
    bits = {
        int(v): k.lower() for k, v in re.findall(r"#define GS_FAULT_(NONFINITE|LIMIT|TORQUE|CLAMPED|TRUST) (\d+)", text)
    }
    N = model.dof
    dtype, ctype = (np.float64, ctypes.c_double) if real == "double" else (np.float32, ctypes.c_float)
    fn = dll.w_checked
    fn.argtypes = [
        ctypes.c_int,
        ctypes.POINTER(ctype),
        ctypes.POINTER(ctype),
        ctypes.c_int,
        ctypes.POINTER(ctypes.c_int),
    ]
    fn.restype = None
    tmax = np.zeros(N, dtype)
    dll.w_tau_max.argtypes = [ctypes.POINTER(ctype)]
    dll.w_tau_max(tmax.ctypes.data_as(ctypes.POINTER(ctype)))
    code = POLICIES.index(policy)
    state = {}

    def torque(Q):
        q = np.ascontiguousarray(Q, dtype=dtype)
        last = state.get("tau")
        if last is None or last.shape != q.shape:
            last = np.zeros_like(q)
        st = np.zeros(len(q), np.intc)
        fn(
            len(q),
            q.ctypes.data_as(ctypes.POINTER(ctype)),
            last.ctypes.data_as(ctypes.POINTER(ctype)),
            code,
            st.ctypes.data_as(ctypes.POINTER(ctypes.c_int)),
        )
        state["tau"] = last  # written in place: the next tick's "last good" torque
        torque.status = st.astype(np.int64)
        return last.astype(float)

    torque.status = np.zeros(0, np.int64)
    torque.bits = bits
    torque.tau_max = tmax.astype(float)
    torque.library = dll
    return torque


def numpy_torque(model):
    """The generated NumPy module of ``model`` (its vectorised ``gravity(Q)``)."""
    import importlib.util

    from ..codegen.numpy import numpy_module

    files = numpy_module(model, prefix="gs")
    name, text = next(iter(files.items()))
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / name
        p.write_text(text)
        spec = importlib.util.spec_from_file_location("_gravsym_hold_numpy", p)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    if not hasattr(mod, "gravity"):
        raise EngineError(
            model.description.source, "the module has no gravity(q) (symbolic parameters): identify them first (--beta)"
        )
    return lambda Q: np.asarray(mod.gravity(Q), float).reshape(len(Q), -1)


def learned_torque(lm, description):
    """A learned model (:class:`gravsym.learn.persist.LearnedModel`); Cartesian inputs through
    the description's forward kinematics of its tool frame."""
    if lm.name != "structured" and lm.inputs == "xyz":
        from ..measure.ik import _compile

        fx, _ = _compile(description, jacobian=False)  # ik.forward, compiled once
        return lambda Q: lm.predict(Q, fx(np.asarray(Q, float)))
    return lambda Q: lm.predict(Q)


# -- the HomeRehab experiment -----------------------------------------------------------------

HOMEREHAB_MODELS = ("analytical", "extra_trees", "structured")


@dataclass(frozen=True)
class EngineValidation:
    """The paper's 120 points held on MuJoCo by each model, beside the virtual device's verdicts."""

    points: np.ndarray  # (120, 3) the handle, m, gravsym's frame
    outside: np.ndarray  # (120,) the paper's 36 outside the box
    results: dict  # model name -> HoldStill
    virtual: dict  # model name -> (120,) held on the virtual device (same models)


def homerehab_engine(
    model,
    *,
    options: EngineOptions | None = None,
    seed: int = 0,
    n_estimators: int | None = None,
    models=HOMEREHAB_MODELS,
) -> EngineValidation:
    """The HomeRehab hold-still experiment on MuJoCo: the paper's 120 points (the translation of
    :func:`gravsym.experiments.virtual.validation_points`), the models trained as
    :func:`gravsym.experiments.validate.run_validation` trains them (the 4920-point grid measured with
    the calibrated friction band and noise, seed ``seed``): the analytical model (identified base
    parameters, through the generated C header), Extra Trees on ``x, y, z`` and the structured
    energy learner on ``q``; the engine's static friction is the calibrated band
    (:data:`gravsym.experiments.virtual.FRICTION`) on each motor."""
    from dataclasses import replace as _replace

    from ..measure.identify import identify, with_base_values
    from ..measure.ik import inverse
    from ..measure.simulate import simulate
    from ..learn.estimators import table3_estimator
    from ..learn.persist import LearnedModel
    from ..learn.structured import StructuredGravity, joint_kinds
    from .virtual import FRICTION, NOISE, holds, validation_points

    d = model.description
    options = options or EngineOptions()
    if options.friction_torque is None:
        options = _replace(options, friction_torque=FRICTION)
    sim = simulate(model, np.random.default_rng(seed), friction=FRICTION, noise=NOISE)
    P, out = validation_points()
    Qv = inverse(d, P)
    from ..derivation.numeric import compile_matrix

    tau_true = np.asarray(compile_matrix(model.definitions, model.tau, model.q)(Qv), float).reshape(len(P), model.dof)
    sources, virtual = {}, {}
    for name in models:
        if name == "analytical":
            analytical = with_base_values(model, identify(model, sim.Q, sim.tau).beta)
            sources[name] = header_torque(analytical)
        elif name == "structured":
            est = StructuredGravity(kinds=joint_kinds(d)).fit(sim.Q, sim.tau)  # energy model: no description used
            sources[name] = learned_torque(LearnedModel("structured", est, "joints", d.joint_names), d)
        else:
            est = table3_estimator(name, n_estimators=n_estimators).fit(sim.points, sim.tau)
            sources[name] = learned_torque(LearnedModel(name, est, "xyz", d.joint_names), d)
        virtual[name] = holds(sources[name](Qv), tau_true, FRICTION)
    robot = engine_robot(model, Qv, options=options)
    results = {}
    for k, (name, src) in enumerate(sources.items()):
        results[name] = hold_still(robot, src, Qv, options=options, rng=np.random.default_rng(seed + 1 + k), label=name)
    return EngineValidation(P, out, results, virtual)


def engine_counts_table(v: EngineValidation) -> str:
    """Markdown: held inside (of 84) and outside (of 36) on MuJoCo, on the virtual device and in the paper."""
    from .compare import LABELS

    paper = {"analytical": ("84", "36"), "extra_trees": ("84", "11")}
    r0 = next(iter(v.results.values()))
    n_in, n_out = int((~v.outside).sum()), int(v.outside.sum())
    lines = [
        f"Hold-still on MuJoCo: {len(v.points)} points, static friction {r0.robot.friction.max():.4g} N m per motor, "
        f"{r0.robot.mm.opt.timestep * 1000:.3g} ms step, tolerances {1000 * r0.ee_tol:.3g} mm and {r0.joint_tol.max():.3g} rad",
        "",
        f"| model | MuJoCo inside ({n_in}) | virtual | paper | MuJoCo outside ({n_out}) | virtual | paper |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, r in v.results.items():
        h, hv = r.held, v.virtual[name]
        pi, po = paper.get(name, ("", ""))
        lines.append(
            f"| {LABELS.get(name, name)} | {int(h[~v.outside].sum())} | {int(hv[~v.outside].sum())} | {pi} | "
            f"{int(h[v.outside].sum())} | {int(hv[v.outside].sum())} | {po} |"
        )
    return "\n".join(lines) + "\n"


# -- reports and figures -----------------------------------------------------------------------


def summary(r: HoldStill) -> str:
    """One line: how many held, the largest drifts, the tolerances."""
    unit = "rad" if all(j.kind.is_revolute for j in r.robot.model.description.independent_joints) else "rad or m"
    return (
        f"{r.label or 'model'}: held {int(r.held.sum())}/{len(r.held)}; largest joint drift {r.joint_drift.max():.3g} {unit}"
        f" (tolerance {r.joint_tol.max():.3g}), end-effector drift {1000 * r.ee_drift.max():.3g} mm (tolerance {1000 * r.ee_tol:.3g} mm)"
    )


def drift_csv(results: list[HoldStill]) -> str:
    """CSV: one row per model and posture: q*, joint drifts, end-effector drift (mm), held."""
    r0 = results[0]
    N = r0.postures.shape[1]
    head = (
        ["model", "posture"]
        + [f"q{i + 1}" for i in range(N)]
        + [f"drift{i + 1}" for i in range(N)]
        + ["ee_drift_mm", "held"]
    )
    lines = [",".join(head)]
    for r in results:
        for k in range(len(r.postures)):
            lines.append(
                ",".join(
                    [r.label, str(k + 1)]
                    + [f"{v:.10g}" for v in r.postures[k]]
                    + [f"{v:.6g}" for v in r.joint_drift[k]]
                    + [f"{1000 * r.ee_drift[k]:.6g}", str(int(r.held[k]))]
                )
            )
    return "\n".join(lines) + "\n"


def drift_figure(results: list[HoldStill]) -> bytes:
    """Fig. 6 analogue for the engine: per joint, each posture's drift (log scale) for every
    model, with the tolerance; the last panel the end-effector drift (PNG bytes)."""
    from .validate import png_bytes, pyplot

    plt = pyplot()
    r0 = results[0]
    M, N = r0.joint_drift.shape
    fig, axes = plt.subplots(N + 1, 1, figsize=(9, 1.9 * (N + 1)), sharex=True, squeeze=False)
    x = np.arange(1, M + 1)
    floor = 1e-9
    for i in range(N + 1):
        ax = axes[i, 0]
        for c, r in enumerate(results):
            y = r.joint_drift[:, i] if i < N else 1000 * r.ee_drift
            ax.semilogy(x, np.maximum(y, floor), "o", ms=2.5, color=f"C{c}", label=r.label)
        tol = r0.joint_tol[i] if i < N else 1000 * r0.ee_tol
        ax.axhline(tol, color="C3", lw=0.8, ls="--", label="tolerance")
        ax.set_ylabel(f"joint {i + 1}" if i < N else "tip (mm)", fontsize=8)
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=7, ncol=4, loc="best")
    axes[0, 0].set_title(
        f"{r0.robot.model.description.name}: drift after the switch to the model's torque "
        "(rad or m per joint, mm at the tip)",
        fontsize=9,
    )
    axes[-1, 0].set_xlabel("posture")
    fig.tight_layout()
    data = png_bytes(fig)
    plt.close(fig)
    return data


def map_figure(results: list[HoldStill], *, points: np.ndarray | None = None) -> bytes:
    """The held / not-held map over the workspace: each posture's tip (or ``points``, e.g. the
    HomeRehab handle) in the x-y and x-z planes, one row per model (PNG bytes)."""
    from .validate import png_bytes, pyplot

    plt = pyplot()
    P = results[0].tips if points is None else np.asarray(points, float)
    fig, axes = plt.subplots(len(results), 2, figsize=(8, 3.2 * len(results)), squeeze=False)
    for row, r in enumerate(results):
        h = r.held
        for col, (a, b, name) in enumerate(((0, 1, "y"), (0, 2, "z"))):
            ax = axes[row, col]
            ax.scatter(P[h, a], P[h, b], s=14, c="C2", marker="o", label=f"held ({int(h.sum())})")
            ax.scatter(P[~h, a], P[~h, b], s=18, c="C3", marker="x", label=f"not held ({int((~h).sum())})")
            ax.set_xlabel("x (m)", fontsize=8)
            ax.set_ylabel(f"{name} (m)", fontsize=8)
            ax.set_title(r.label, fontsize=9)
            ax.grid(alpha=0.3)
            ax.set_aspect("equal", adjustable="datalim")
        axes[row, 0].legend(fontsize=7, loc="best")
    fig.tight_layout()
    data = png_bytes(fig)
    plt.close(fig)
    return data
