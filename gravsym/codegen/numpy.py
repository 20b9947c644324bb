"""The NumPy module: the same functions as the C header, vectorised over ``q`` of shape
``(..., N)``, importable with only NumPy.

A single configuration (``q`` of shape ``(N,)``, the other arguments unbatched) is served by a
faster module beside it when one is there: the compiled extension
``<prefix>_gravity_ext<EXT_SUFFIX>`` (:mod:`.extension`), else the pure-Python scalar module
``<prefix>_gravity_scalar.py`` (:mod:`.scalar`). Either is loaded from the module's own folder
only (never from ``sys.path``) and only if it records the module's ``MODEL_SHA256`` and
``ROUTINES_SHA256`` (a stale file of another build is ignored); ``SINGLE_CALL`` names the file
that serves single calls (``None``: the vectorised code does), ``SINGLE_CALL_SKIPPED`` the files
found and not used, with the reason. A batch (``q`` of shape ``(..., N)``) is computed by the
compiled extension too when every array is float64 and the run-time arguments are one vector for
all configurations or one row each (no broadcasting: :mod:`.extension`), in C with the GIL
released; any other batch, and every batch without the extension, takes the vectorised code.
"""

from __future__ import annotations

import sympy as sp
from sympy.printing.numpy import NumPyPrinter

from ..version import __version__
from ..derivation.gravity import GravityModel
from ..model import SIGN_CONVENTION
from .c import check_constants, check_prefix, default_prefix
from .routine import Routine, model_fingerprint
from .scalar import FloatLiterals, _lit, arm_constants, arm_table_py, doc_text  # noqa: F401 (doc_text re-exported: the docstring escape of both modules)


class _Printer(FloatLiterals, NumPyPrinter):
    def __init__(self):
        super().__init__({"fully_qualified_modules": True, "inline": True})


def _body(r: Routine, printer: _Printer) -> list[str]:
    names = {}
    for arg, syms in r.inputs:
        for k, s in enumerate(syms):
            names[s] = sp.Symbol(arg if arg in r.scalars else f"{arg}[..., {k}]")
    pr = lambda e: printer.expression(e.xreplace(names))  # noqa: E731
    lines = []
    for s, e in r.trig:
        lines.append(f"    {s} = numpy.{e.func.__name__}({pr(e.args[0])})")
    for s, e in r.assignments:
        lines.append(f"    {s} = {pr(e)}")
    shape = ", ".join(str(n) for n in r.shape)
    lines.append(f"    {r.output} = numpy.empty(batch + ({shape},))")
    for i, e in enumerate(r.outputs):
        idx = i if len(r.shape) == 1 else f"{i // r.shape[1]}, {i % r.shape[1]}"
        lines.append(f"    {r.output}[..., {idx}] = {pr(e)}")
    lines.append(f"    return {r.output}")
    return lines


def _single_call(prefix: str) -> list[str]:
    """The loader of the module serving single calls (see the module docstring)."""
    return [
        "",
        "",
        "def _single_call():",
        '    """(module, file name, skipped): the compiled extension beside this file, else the scalar module',
        '    beside it, the first that records this module\'s MODEL_SHA256 and ROUTINES_SHA256."""',
        "    import importlib.machinery",
        "    import importlib.util",
        "    import os",
        "",
        "    skipped = []",
        "    try:",
        "        here = os.path.dirname(os.path.abspath(__file__))",
        "    except NameError:  # not loaded from a file",
        "        return None, None, ()",
        f'    for stem, suffix in (("{prefix}_gravity_ext", importlib.machinery.EXTENSION_SUFFIXES[0]), ("{prefix}_gravity_scalar", ".py")):',
        "        path = os.path.join(here, stem + suffix)",
        "        if not os.path.isfile(path):",
        "            continue",
        "        try:",
        "            spec = importlib.util.spec_from_file_location(stem, path)",
        "            mod = importlib.util.module_from_spec(spec)",
        "            spec.loader.exec_module(mod)",
        "        except Exception as exc:  # noqa: BLE001 - a file that cannot be loaded is not used",
        '            skipped.append((stem + suffix, f"cannot be loaded ({type(exc).__name__}: {exc})"))',
        "            continue",
        '        if getattr(mod, "MODEL_SHA256", None) != MODEL_SHA256 or getattr(mod, "ROUTINES_SHA256", None) != ROUTINES_SHA256:',
        '            skipped.append((stem + suffix, "built from another model or with other options (stale)"))',
        "            continue",
        "        return mod, stem + suffix, tuple(skipped)",
        "    return None, None, tuple(skipped)",
        "",
        "",
        "_SINGLE, SINGLE_CALL, SINGLE_CALL_SKIPPED = _single_call()",
        f'_EXT = _SINGLE if SINGLE_CALL is not None and SINGLE_CALL.startswith("{prefix}_gravity_ext.") else None',
        "_SCALAR = _SINGLE if _EXT is None else None",
    ]


def _scalar_fast(r: Routine) -> list[str]:
    """The shortest way to the scalar module (pure Python), taken first: every vector argument a
    float64 1-D array, every number a float; the checks are attribute reads only (no
    ``numpy.asarray``, no shape tuples: about 0.5 us less than :func:`_scalar_call`'s). A wrong
    length raises ValueError in the scalar module and math's domain errors (sin of an infinite
    angle) ArithmeticError or ValueError: the vectorised code then says or computes it."""
    cond, args = [], []
    for arg, _ in r.inputs:
        if arg in r.scalars:
            cond.append(f"{arg}.__class__ is float")
            args.append(arg)
        else:
            cond.append(f"{arg}.__class__ is _ndarray and {arg}.ndim == 1 and {arg}.dtype is _FLOAT")
            args.append(f"{arg}.tolist()")
    return [
        f"    if _SCALAR is not None and {' and '.join(cond)}:",
        "        try:",
        f"            return _array(_SCALAR.{r.name}({', '.join(args)}), _FLOAT)",
        "        except (ArithmeticError, ValueError):",
        "            pass",
    ]


def _scalar_call(r: Routine) -> list[str]:
    """One configuration through the scalar module (pure Python), lists in and out, for the
    forms :func:`_scalar_fast` does not take (lists, tuples, other dtypes, 0-d arrays), after the
    vectorised code's own conversion and checks; math's domain errors (sin of an infinite
    angle) leave it to the vectorised code (NaN)."""
    args = []
    for arg, _ in r.inputs:
        args.append(f"float({arg})" if arg in r.scalars else f"{arg}.tolist()")
    return [
        "    if _SCALAR is not None and not batch:",
        "        try:",
        f"            return _array(_SCALAR.{r.name}({', '.join(args)}), _FLOAT)",
        "        except (ArithmeticError, ValueError):",
        "            pass",
    ]


def numpy_module(
    model: GravityModel,
    *,
    prefix: str | None = None,
    plan=None,
    trust=None,
    payload: str | None = None,
    gravity_g: bool = True,
    limits=None,
    limit_margin=None,
    tau_max=None,
    arm=None,
) -> dict[str, str]:
    """``{"<prefix>_gravity.py": source}`` for ``model``; with ``plan`` (gravsym.measure.plan
    measurements) also ``gravity_measured(q, c)``, the measurement form; with ``trust``
    (``(lo, hi)``, a learned model's training box, rad or m per joint) also ``Q_LO``, ``Q_HI``
    and ``inside(q)``, the check of the C header's ``<prefix>_inside``. With numeric
    parameters also ``gravity_payload(q, m, c)`` at link ``payload`` (default: the last link of
    the chain) and, unless ``gravity_g`` is false (identified parameters), ``gravity_g(q, g)``
    (see :func:`gravsym.codegen.c.run_time_routines`). The checked calls ``<routine>_checked``
    use ``limits`` (:class:`gravsym.codegen.limits.CodeLimits`; default
    :func:`~gravsym.codegen.limits.code_limits` with ``limit_margin`` and ``tau_max``), as
    the C header's (:func:`checked_numpy`). With ``arm`` (:class:`gravsym.io.arm.ArmModel`,
    ``--arm``) also ``gravity_arm(q, arm, s)`` and ``arm_table(body_mass, lengths)``, as the C
    header's (:func:`gravsym.codegen.c.c_header`)."""
    from .c import all_routines
    from .scalar import routines_sha256

    prefix = check_prefix(prefix if prefix is not None else default_prefix(model))
    check_constants(model)
    printer = _Printer()
    rs, link = all_routines(model, plan=plan, payload=payload, gravity_g=gravity_g, arm=arm)
    if limits is None:
        from .limits import code_limits

        limits = code_limits(
            model,
            margin=limit_margin,
            tau_max=tau_max,
            train=trust,
            routine=rs.get("gravity"),
            arm=arm if "gravity_arm" in rs else None,
            arm_routine=rs.get("gravity_arm"),
        )
    d = model.description
    N, B = model.dof, model.base.count
    src = d.source.replace("\\", "/").split("/")[-1]
    out = [
        f'"""{prefix}_gravity: generated by gravsym {__version__}; do not edit.',
        "",
        f"Robot {doc_text(d.name)}, from {doc_text(src)} (sha256 {d.source_hash}).",
        *(
            [
                f"Sub-chain {doc_text(d.chain.base)} -> {doc_text(d.chain.tip)}: gravity in the base frame, "
                "bodies hanging off the chain lumped in (their joints frozen at 0)."
            ]
            if d.chain is not None
            else []
        ),
        f"Sign convention: {SIGN_CONVENTION}.",
        "Units: SI; q in rad (revolute) or m (prismatic), tau in N m or N.",
        "Every function takes q of shape (..., N) and returns matching shapes. One configuration (q of",
        f"shape (N,)) is computed by {prefix}_gravity_ext (compiled) or {prefix}_gravity_scalar.py beside this",
        "file when there (SINGLE_CALL says which): the same values to rounding, much faster per call.",
        f"A batch of float64 arrays is computed by {prefix}_gravity_ext too, in C with the GIL released.",
        '"""',
        "",
        "import numpy",
        "",
        f"N = {N}",
        f"B = {B}",
        f'GRAVSYM_VERSION = "{__version__}"',
        f'SOURCE_SHA256 = "{d.source_hash}"',
        f'MODEL_SHA256 = "{model_fingerprint(model)}"',
        f'ROUTINES_SHA256 = "{routines_sha256(model, plan=plan, payload=payload, gravity_g=gravity_g, arm=arm)}"',
        f"JOINT_NAMES = {tuple(d.joint_names)!r}",
        f"BETA_NAMES = {tuple(model.base.names)!r}",
    ]
    out.append(f"GRAVITY = ({', '.join(_lit(v) for v in d.gravity)})")
    if link is not None:
        out.append(f"PAYLOAD_LINK = {link!r}")
    if plan is not None:
        out.append(f"K = {len(plan)}")
    if "gravity_arm" in rs:
        out += arm_constants(arm)
    if "gravity" in rs:
        out.append(f"BETA_DEFAULT = ({', '.join(_lit(b) for b in model.base.beta)}{',' if B == 1 else ''})")
    out += _single_call(prefix)
    out += ["_ndarray, _array, _FLOAT = numpy.ndarray, numpy.array, numpy.dtype(numpy.float64)"]
    out += [
        "",
        "",
        "def _q(q):",
        "    q = numpy.asarray(q, dtype=float)",
        "    if q.shape[-1:] != (N,):",
        '        raise ValueError(f"q must have shape (..., {N}), got {q.shape}")',
        "    return q, q.shape[:-1]",
        "",
    ]
    docs = {
        "gravity": ("def gravity(q):", "tau_g(q), shape (..., N), with the description's parameters built in."),
        "gravity_beta": ("def gravity_beta(q, beta):", "tau_g(q) = Y_b(q) beta, beta of shape (B,) or (..., B)."),
        "base_regressor": ("def base_regressor(q):", "Y_b(q), shape (..., N, B)."),
    }
    docs["gravity_g"] = (
        "def gravity_g(q, g):",
        "tau_g(q) for gravity g (m/s^2, base frame) of shape (3,) or (..., 3), the parameters of gravity()\n"
        "    built in; GRAVITY is the vector gravity() uses.",
    )
    if link is not None:
        docs["gravity_payload"] = (
            "def gravity_payload(q, m, c):",
            "tau_g(q) of the robot (the parameters of gravity()) carrying a payload of mass m (kg),\n"
            f"    shape () or (...), centre of mass c (m) of shape (3,) or (..., 3) in the frame of link {doc_text(link)}\n"
            "    (PAYLOAD_LINK).",
        )
    if plan is not None:
        names = model.joint_names
        docs["gravity_measured"] = (
            "def gravity_measured(q, c):",
            "tau_g(q) = W(q) c in measurement form; c of shape (K,) or (..., K),\n    "
            + "\n    ".join(
                f"c[{k}]: the static torque of {doc_text(names[m.joint])} at q = ({', '.join(sp.sstr(v) for v in m.posture)})"
                for k, m in enumerate(plan)
            )
            + ".\n    ",
        )
    if "gravity_arm" in rs:
        docs["gravity_arm"] = (
            "def gravity_arm(q, arm, s):",
            "tau_g(q) of the robot (the parameters of gravity()) plus s (the arm weight support, 0..1; shape ()\n"
            "    or (...)) times the torque holding the user's arm; arm of shape (ARM_SIZE,) or (..., ARM_SIZE):\n"
            "    arm[3*i], arm[3*i+1], arm[3*i+2] are segment ARM_NAMES[i]'s mass (kg), centre-of-mass distance\n"
            "    from its proximal joint centre (m) and length (m), on link ARM_LINKS[i]; arm_table() fills it.",
        )
    for key in (
        "gravity",
        "gravity_beta",
        "base_regressor",
        "gravity_measured",
        "gravity_g",
        "gravity_payload",
        "gravity_arm",
    ):
        if key not in rs:
            continue
        sig, doc = docs[key]
        args = [a for a, _ in rs[key].inputs]
        out += [
            "",
            sig,
            f'    """{doc}"""',
            "    if _EXT is not None:",
            f"        out = _EXT._{key}({', '.join(args)})",
            "        if out is not None:",
            "            return out",
            *_scalar_fast(rs[key]),
            "    q, batch = _q(q)",
        ]
        if key == "gravity_beta":
            out += [
                "    beta = numpy.asarray(beta, dtype=float)",
                "    if beta.shape[-1:] != (B,):",
                '        raise ValueError(f"beta must have shape (..., {B}), got {beta.shape}")',
                "    batch = numpy.broadcast_shapes(batch, beta.shape[:-1])",
            ]
        if key == "gravity_g":
            out += [
                "    g = numpy.asarray(g, dtype=float)",
                "    if g.shape[-1:] != (3,):",
                '        raise ValueError(f"g must have shape (..., 3), got {g.shape}")',
                "    batch = numpy.broadcast_shapes(batch, g.shape[:-1])",
            ]
        if key == "gravity_payload":
            out += [
                "    m = numpy.asarray(m, dtype=float)",
                "    c = numpy.asarray(c, dtype=float)",
                "    if c.shape[-1:] != (3,):",
                '        raise ValueError(f"c must have shape (..., 3), got {c.shape}")',
                "    batch = numpy.broadcast_shapes(batch, m.shape, c.shape[:-1])",
            ]
        if key == "gravity_arm":
            out += [
                "    arm = numpy.asarray(arm, dtype=float)",
                "    s = numpy.asarray(s, dtype=float)",
                "    if arm.shape[-1:] != (ARM_SIZE,):",
                '        raise ValueError(f"arm must have shape (..., {ARM_SIZE}), got {arm.shape}")',
                "    batch = numpy.broadcast_shapes(batch, arm.shape[:-1], s.shape)",
            ]
        if key == "gravity_measured":
            out += [
                "    c = numpy.asarray(c, dtype=float)",
                "    if c.shape[-1:] != (K,):",
                '        raise ValueError(f"c must have shape (..., {K}), got {c.shape}")',
                "    batch = numpy.broadcast_shapes(batch, c.shape[:-1])",
            ]
        out += _scalar_call(rs[key])
        out += _body(rs[key], printer)
        out.append("")
        if key == "gravity_arm":
            out += ["", *arm_table_py(arm, "numpy"), ""]
    if trust is not None:
        lo, hi = (tuple(float(v) for v in x) for x in trust)
        if len(lo) != N or len(hi) != N:
            raise ValueError(f"trust: {N} lower and upper bounds expected")
        out += [
            "",
            f"TRAIN_LO = ({', '.join(_lit(v) for v in lo)},)",
            f"TRAIN_HI = ({', '.join(_lit(v) for v in hi)},)",
            "",
            "",
            "def inside(q):",
            '    """True where q (..., N) is inside the training box (every joint within the range it was learned on),',
            "    shape (...): outside it the learned model extrapolates (the C header's _inside). Q_LO/Q_HI are the",
            '    checked calls\' limits."""',
            "    q, _ = _q(q)",
            "    return numpy.all((q >= numpy.asarray(TRAIN_LO)) & (q <= numpy.asarray(TRAIN_HI)), axis=-1)",
            "",
        ]
    out += checked_numpy(
        limits,
        [
            k
            for k in ("gravity", "gravity_beta", "gravity_measured", "gravity_g", "gravity_payload", "gravity_arm")
            if k in rs
        ],
        d.joint_names,
        trust=trust is not None,
    )
    return {f"{prefix}_gravity.py": "\n".join(out).rstrip() + "\n"}


_CHECKED_ARGS = {
    "gravity": ((), ()),
    "gravity_beta": (("beta",), (("beta", "B"),)),
    "gravity_g": (("g",), (("g", 3),)),
    "gravity_payload": (("m", "c"), (("m", None), ("c", 3))),
    "gravity_measured": (("c",), (("c", "K"),)),
    "gravity_arm": (("arm", "s"), (("arm", "ARM_SIZE"), ("s", None))),
}


def checked_numpy(L, keys, names, *, trust: bool = False) -> list[str]:
    """``Q_LO``, ``Q_HI``, ``TAU_MAX``, the status bits and policies, and ``<routine>_checked``
    of the NumPy module: the C header's checked calls (:func:`gravsym.codegen.c.checked_c`),
    vectorised, the same bits and the same torques."""
    arm = "gravity_arm" in keys  # its support level outside [0, 1] is FAULT_LIMIT: _checked takes that mask
    out = [
        "",
        "",
        f"# Limits of the checked calls ({L.summary()}):",
        *[f"#   [{i}] {n!r}: {L.describe(i)}" for i, n in enumerate(names)],
        f"Q_LO = ({', '.join(_lit(v) for v in L.lo)},)",
        f"Q_HI = ({', '.join(_lit(v) for v in L.hi)},)",
        f"TAU_MAX = ({', '.join(_lit(v) for v in L.tau_max)},)",
        f"LIMIT_MARGIN = ({_lit(L.margin[0])}, {_lit(L.margin[1])})  # rad, m",
        "OK = 0",
        "FAULT_NONFINITE = 1  # q, a run-time argument or, with hold, tau_last not finite",
        "FAULT_LIMIT = 2  # a finite q outside [Q_LO, Q_HI]",
        "FAULT_TORQUE = 4  # a computed torque not finite",
        "FAULT_CLAMPED = 8  # a returned torque was limited to +-TAU_MAX",
        "FAULT_TRUST = 16  # learned model: a finite q outside the training box (never set by a derived model)",
        "FAULT_ACTED = FAULT_NONFINITE | FAULT_LIMIT | FAULT_TORQUE  # the faults the policy acts on",
        'POLICIES = ("zero", "hold", "clamp")  # the C header\'s POLICY_ZERO, _HOLD, _CLAMP',
        "",
        "",
        "def _checked(f, q, args, tau_last, policy, trust, limit=None):"
        if arm
        else "def _checked(f, q, args, tau_last, policy, trust):",
        '    """The C header\'s checked call, vectorised: (tau, status)."""',
        "    if policy not in POLICIES:",
        '        raise ValueError(f"policy must be one of {POLICIES}, got {policy!r}")',
        "    q, batch = _q(q)",
        "    arrays = []",
        "    for a, n in args:",
        "        a = numpy.asarray(a, dtype=float)",
        "        if n is not None and a.shape[-1:] != (n,):",
        '            raise ValueError(f"a run-time argument must have shape (..., {n}), got {a.shape}")',
        "        arrays.append((a, n))",
        "        batch = numpy.broadcast_shapes(batch, a.shape if n is None else a.shape[:-1])",
        "    if tau_last is not None:",
        "        tau_last = numpy.asarray(tau_last, dtype=float)",
        "        if tau_last.shape[-1:] != (N,):",
        '            raise ValueError(f"tau_last must have shape (..., {N}), got {tau_last.shape}")',
        "        batch = numpy.broadcast_shapes(batch, tau_last.shape[:-1])",
        '    elif policy == "hold":',
        "        raise ValueError(\"policy 'hold' needs tau_last (the last good torque)\")",
        "    M = int(numpy.prod(batch, dtype=int))",
        "    Q = numpy.broadcast_to(q, batch + (N,)).reshape(M, N)",
        "    lo, hi, tmax = numpy.asarray(Q_LO), numpy.asarray(Q_HI), numpy.asarray(TAU_MAX)",
        "    fin = numpy.isfinite(Q)",
        "    st = numpy.where(fin.all(axis=1), OK, FAULT_NONFINITE)",
        "    Qz = numpy.where(fin, Q, 0.0)",
        "    st |= numpy.where((fin & ((Qz < lo) | (Qz > hi))).any(axis=1), FAULT_LIMIT, OK)  # finite joints only",
        *(
            [
                "    if limit is not None:",
                "        st |= numpy.where(numpy.broadcast_to(limit, batch).reshape(M), FAULT_LIMIT, OK)",
            ]
            if arm
            else []
        ),
        "    Qc = numpy.clip(Qz, lo, hi)",
        "    call = []",
        "    for a, n in arrays:",
        "        A = numpy.broadcast_to(a, batch + (() if n is None else (n,))).reshape((M,) if n is None else (M, n))",
        "        ok = numpy.isfinite(A) if n is None else numpy.isfinite(A).all(axis=1)",
        "        st |= numpy.where(ok, OK, FAULT_NONFINITE)",
        "        call.append(numpy.where(ok if n is None else ok[:, None], A, 0.0))",
        "    if trust:",
        "        st |= numpy.where(((st & FAULT_NONFINITE) == 0) & ~inside(Qz), FAULT_TRUST, OK)",
        "    held = numpy.zeros((M, N)) if tau_last is None else numpy.broadcast_to(tau_last, batch + (N,)).reshape(M, N)",
        '    evaluated = ((st & FAULT_NONFINITE) == 0) & (((st & FAULT_LIMIT) == 0) | (policy == "clamp"))',
        "    tau = numpy.zeros((M, N))",
        "    rows = numpy.flatnonzero(evaluated)",
        "    if rows.size:",
        '        with numpy.errstate(all="ignore"):',
        "            if M == 1 and not batch:  # one configuration: the single-call path of f, as a user's call",
        "                t = numpy.asarray(f(Qc[0], *[c[0] for c in call]), dtype=float).reshape(1, N)",
        "            else:",
        "                t = numpy.asarray(f(Qc[rows], *[c[rows] for c in call]), dtype=float).reshape(len(rows), N)",
        "        tau[rows] = t",
        "        st[rows] |= numpy.where(numpy.isfinite(t).all(axis=1), OK, FAULT_TORQUE)",
        "    acted = (st & FAULT_ACTED) != 0",
        '    if policy == "hold":',
        "        tau = numpy.where(acted[:, None], held, tau)",
        "    else:",
        '        keep = ~acted | ((policy == "clamp") & evaluated & ((st & FAULT_ACTED) == FAULT_LIMIT))',
        "        tau = numpy.where(keep[:, None], tau, 0.0)",
        "    bad = ~numpy.isfinite(tau)",
        "    st |= numpy.where(bad.any(axis=1), FAULT_NONFINITE, OK)",
        "    tau = numpy.where(bad, 0.0, tau)",
        "    over = numpy.abs(tau) > tmax",
        "    st |= numpy.where(over.any(axis=1), FAULT_CLAMPED, OK)",
        "    tau = numpy.where(over, numpy.copysign(tmax, tau), tau)",
        "    if not batch:",
        "        return tau[0], int(st[0])",
        "    return tau.reshape(batch + (N,)), st.reshape(batch)",
    ]
    params = {"beta": "beta", "g": "g", "m": "m", "c": "c", "arm": "arm", "s": "s"}
    for key in keys:
        if key == "gravity_arm":
            out += [
                "",
                "",
                'def gravity_arm_checked(q, arm, s, tau_last=None, policy="zero"):',
                '    """gravity_arm() with the checks of the C header\'s _gravity_arm_checked: (tau, status), as the other',
                "    checked calls; arm and s are tested finite (FAULT_NONFINITE), a finite s outside [0, 1] is FAULT_LIMIT",
                '    ("clamp" then evaluates with s clamped into [0, 1]). Masses and lengths are not range-checked."""',
                "    s = numpy.asarray(s, dtype=float)",
                "    out = numpy.isfinite(s) & ((s < 0.0) | (s > 1.0))",
                "    return _checked(gravity_arm, q, ((arm, ARM_SIZE), (numpy.clip(s, 0.0, 1.0), None)), tau_last, policy, False, out)",
            ]
            continue
        passed, checked = _CHECKED_ARGS[key]
        sig = ", ".join(["q", *(params[a] for a in passed), "tau_last=None", 'policy="zero"'])
        argl = ", ".join(f"({a}, {n})" for a, n in checked)
        out += [
            "",
            "",
            f"def {key}_checked({sig}):",
            f'    """{key}() with the checks of the C header\'s _{key}_checked: (tau, status), tau finite and within',
            "    +-TAU_MAX, status the FAULT_* bits (an int; for a batch, an array of shape (...)). policy on a fault of",
            '    FAULT_ACTED: "zero" (0), "hold" (tau_last, the last good torque, shape (N,) or (..., N)), "clamp" (on',
            '    FAULT_LIMIT alone, the torque at q clamped into [Q_LO, Q_HI]; otherwise 0)."""',
            f"    return _checked({key}, q, ({argl}{',' if len(checked) == 1 else ''}), tau_last, policy, "
            f"{'True' if trust and key == 'gravity' else 'False'})",
        ]
    return out + [""]
