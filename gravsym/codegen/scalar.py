"""The pure-Python scalar module: one configuration per call, straight-line code.

``<prefix>_gravity_scalar.py`` holds the same functions as the NumPy module
(:mod:`gravsym.codegen.numpy`), printed from the same :class:`~.routine.Routine` with SymPy's
Python printer: plain floats, ``math.sin`` and ``math.cos`` of each joint once, no NumPy.
A NumPy call on one configuration pays for a dozen array operations of one element per
temporary; this module pays one float operation per temporary, so it serves the single calls
of ``<prefix>_gravity.gravity(q)`` when no compiled extension (:mod:`.extension`) is built.

Its ``ROUTINES_SHA256`` (the SHA-256 of its function text) is recorded by the NumPy module
and the extension built from the same routines: the NumPy module uses a scalar module or an
extension beside it only if both its ``MODEL_SHA256`` and its ``ROUTINES_SHA256`` match.
"""

from __future__ import annotations

import hashlib

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from ..version import __version__
from ..derivation.gravity import GravityModel
from ..model import SIGN_CONVENTION
from .c import OneExpression, all_routines, check_constants, check_prefix, default_prefix, finite_constant
from .routine import Routine, model_fingerprint


def doc_text(text) -> str:
    """``text`` safe inside a (non-raw) triple-quoted docstring, reading back as itself:
    backslashes, non-ASCII and control characters escaped (``\\N`` or a newline in a robot's
    name would end or break the string), quotes escaped."""
    return str(text).encode("unicode_escape").decode("ascii").replace('"', '\\"')


def _lit(v) -> str:
    return repr(finite_constant(float(v)))


class FloatLiterals(OneExpression):
    """Printer methods shared by the Python modules' printers: every number one float literal,
    and :meth:`~gravsym.codegen.c.OneExpression.expression`."""

    def _print_Rational(self, expr):
        return _lit(expr)

    def _print_Integer(self, expr):
        return _lit(expr)

    def _print_Float(self, expr):
        return _lit(expr)

    def _print_Pow(self, expr, rational=False):
        if expr.is_number:
            return _lit(expr)
        return super()._print_Pow(expr, rational=rational)

    def _print_Function(self, expr):
        if expr.is_number:
            return _lit(expr)
        return super()._print_Function(expr)

    _print_sin = _print_cos = _print_Function


class _Printer(FloatLiterals, PythonCodePrinter):
    """Python's printer (``math.`` functions) with every number as one float literal."""

    def __init__(self):
        super().__init__({"fully_qualified_modules": True, "inline": True})

    def _print_NumberSymbol(self, expr):
        return _lit(expr)


def _function(r: Routine, printer: _Printer) -> list[str]:
    names = {}
    for arg, syms in r.inputs:
        for k, s in enumerate(syms):
            names[s] = sp.Symbol(arg if arg in r.scalars else f"{arg}[{k}]")
    pr = lambda e: printer.expression(e.xreplace(names))  # noqa: E731
    args = [a for a, _ in r.inputs]
    lines = [f"def {r.name}({', '.join(args)}):"]
    lines.append(f'    """{_DOCS[r.name]}"""')
    for arg, syms in r.inputs:
        if arg in r.scalars:
            continue
        lines += [
            f"    if len({arg}) != {len(syms)}:",
            f'        raise ValueError(f"{arg} must hold {len(syms)} numbers, got {{len({arg})}}")',
        ]
    for s, e in r.trig:
        lines.append(f"    {s} = _{e.func.__name__}({pr(e.args[0])})")
    for s, e in r.assignments:
        lines.append(f"    {s} = {pr(e)}")
    outs = [pr(e) for e in r.outputs]
    if len(r.shape) == 1:
        lines.append("    return [" + ", ".join(outs) + "]")
    else:
        n, b = r.shape
        lines.append("    return [")
        lines += [f"        [{', '.join(outs[i * b : (i + 1) * b])}]," for i in range(n)]
        lines.append("    ]")
    return lines


_DOCS = {
    "gravity": "tau_g(q), a list of N floats, with the description's parameters built in.",
    "gravity_beta": "tau_g(q) = Y_b(q) beta for the B base parameters beta, a list of N floats.",
    "base_regressor": "Y_b(q), a list of N rows of B floats.",
    "gravity_measured": "tau_g(q) = W(q) c in measurement form, c the K measured torques; a list of N floats.",
    "gravity_g": "tau_g(q) for the gravity vector g (m/s^2, 3 numbers, base frame), the parameters of gravity() built in.",
    "gravity_payload": "tau_g(q) of the robot carrying a payload of mass m (kg) with its centre of mass at c (m, 3 numbers)\n"
    "    in the frame of PAYLOAD_LINK.",
    "gravity_arm": "tau_g(q) of the robot plus s (the arm weight support, 0..1) times the torque holding the user's arm;\n"
    "    arm: ARM_SIZE numbers, per segment of ARM_NAMES its mass (kg), CoM distance (m) and length (m); see arm_table.",
}


_MEMO: dict = {}


def scalar_functions(
    model: GravityModel, *, plan=None, payload: str | None = None, gravity_g: bool = True, arm=None
) -> tuple[str, str | None]:
    """``(text, link)``: the function definitions of the scalar module and the payload link.
    A small memo (the NumPy module records the text's SHA-256, the scalar module holds it)."""
    try:
        key = (model, None if plan is None else tuple(plan), payload, gravity_g, arm)
        hash(key)
    except TypeError:
        key = None
    if key is not None and key in _MEMO:
        return _MEMO[key]
    rs, link = all_routines(model, plan=plan, payload=payload, gravity_g=gravity_g, arm=arm)
    printer = _Printer()
    blocks = ["\n".join(_function(r, printer)) for r in rs.values()]
    if "gravity_arm" in rs:
        blocks.append("\n".join(arm_table_py(arm, "scalar")))
    out = ("\n\n\n".join(blocks) + "\n", link)
    if key is not None:
        if len(_MEMO) >= 4:
            _MEMO.pop(next(iter(_MEMO)))
        _MEMO[key] = out
    return out


def routines_sha256(
    model: GravityModel, *, plan=None, payload: str | None = None, gravity_g: bool = True, arm=None
) -> str:
    """The SHA-256 of the scalar module's function text: what the routines compute, printed
    once, recorded by every file built from them (``ROUTINES_SHA256``)."""
    return _sha256(scalar_functions(model, plan=plan, payload=payload, gravity_g=gravity_g, arm=arm)[0])


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def scalar_module(
    model: GravityModel,
    *,
    prefix: str | None = None,
    plan=None,
    payload: str | None = None,
    gravity_g: bool = True,
    arm=None,
) -> dict[str, str]:
    """``{"<prefix>_gravity_scalar.py": source}``: the functions of
    :func:`gravsym.codegen.numpy.numpy_module` (same options) for one configuration each, in
    pure Python.

    Every function takes sequences (fastest: lists or tuples of floats) and returns a list of
    N floats (``base_regressor``: N rows of B floats); a sequence of the wrong length raises
    :class:`ValueError`. Python's ``math`` raises :class:`ValueError` for ``sin`` of an
    infinite angle (NumPy and the C header give NaN); the NumPy module's single call then
    computes the vectorised way.

    Notes
    -----
    The same :class:`~gravsym.codegen.routine.Routine` as the NumPy module and the C header,
    printed by SymPy's Python printer:

    .. math:: \\tau_g(q) = \\partial V / \\partial q
    """
    prefix = check_prefix(prefix if prefix is not None else default_prefix(model))
    check_constants(model)
    text, link = scalar_functions(model, plan=plan, payload=payload, gravity_g=gravity_g, arm=arm)
    d = model.description
    src = d.source.replace("\\", "/").split("/")[-1]
    out = [
        f'"""{prefix}_gravity_scalar: generated by gravsym {__version__}; do not edit.',
        "",
        f"Robot {doc_text(d.name)}, from {doc_text(src)} (sha256 {d.source_hash}).",
        f"Sign convention: {SIGN_CONVENTION}.",
        "Units: SI; q in rad (revolute) or m (prismatic), tau in N m or N.",
        "One configuration per call in pure Python (floats, math.sin and math.cos): sequences in (lists or",
        f"tuples of floats are fastest), lists out. The single-call path of {prefix}_gravity when no compiled",
        "extension is built beside it.",
        '"""',
        "",
        "import math",
        "from math import cos as _cos, sin as _sin",
        "",
        f"N = {model.dof}",
        f"B = {model.base.count}",
        f'GRAVSYM_VERSION = "{__version__}"',
        f'SOURCE_SHA256 = "{d.source_hash}"',
        f'MODEL_SHA256 = "{model_fingerprint(model)}"',
        f'ROUTINES_SHA256 = "{_sha256(text)}"',
        f"JOINT_NAMES = {tuple(d.joint_names)!r}",
    ]
    if link is not None:
        out.append(f"PAYLOAD_LINK = {link!r}")
    if plan is not None:
        out.append(f"K = {len(plan)}")
    if arm is not None:
        out += arm_constants(arm)
    out += ["", "", text.rstrip("\n"), ""]
    body = "\n".join(out)
    if "math." not in text:  # no sqrt, atan2, ...: the import would be unused
        body = body.replace("import math\nfrom math", "from math", 1)
    return {f"{prefix}_gravity_scalar.py": body}


def arm_constants(arm) -> list[str]:
    """``ARM_NAMES``, ``ARM_LINKS``, ``ARM_SIZE``, ``ARM_TABLE``, ``ARM_DEFAULT``,
    ``ARM_ORIGINS``, ``ARM_AXES``, ``ARM_FOLLOWS`` of the Python modules (the C header's
    ``<P>_ARM_*``; an origin is ``None`` where the segment follows another)."""
    from ..derivation.arm import ARM_FIELDS
    from .c import arm_geometry

    origins, axes, follows = arm_geometry(arm)
    vec = lambda v: "None" if v is None else "(" + ", ".join(_lit(x) for x in v) + ")"  # noqa: E731
    tup = lambda items: "(" + ", ".join(items) + ("," if len(items) == 1 else "") + ")"  # noqa: E731
    return [
        f"ARM_NAMES = {arm.names!r}",
        f"ARM_LINKS = {tuple(s.link for s in arm.segments)!r}",
        f"ARM_SIZE = {ARM_FIELDS * len(arm.segments)}  # per segment: mass (kg), CoM distance (m), length (m)",
        f"ARM_TABLE = {arm.citation!r}",
        f"ARM_DEFAULT = ({', '.join(_lit(v) for v in arm.parameters())},)  "
        f"# {arm.body_mass:g} kg, lengths {', '.join(f'{s.length:g}' for s in arm.segments)} m",
        f"ARM_ORIGINS = {tup([vec(o) for o in origins])}  "
        "# m: segment i's proximal joint centre in its link's frame (None: it follows ARM_FOLLOWS[i])",
        f"ARM_AXES = {tup([vec(a) for a in axes])}  # segment i's unit long axis, proximal -> distal",
        f"ARM_FOLLOWS = {tup([str(f) for f in follows])}  "
        "# -1, or the earlier segment at whose distal end segment i starts (same link)",
    ]


def arm_table_py(arm, kind: str) -> list[str]:
    """``arm_table(body_mass, lengths)`` of the NumPy (``kind="numpy"``: batched) or scalar
    module: the C header's ``<prefix>_arm_table``."""
    n = len(arm.segments)
    doc = (
        f'    """The arm vector of gravity_arm for a user of body_mass (kg) and segment lengths (m, the {n} of ARM_NAMES)\n'
        f"    from {arm.citation}: mass = fraction * body_mass, centre of mass = fraction * length from the proximal\n"
        '    joint centre."""'
    )
    if kind == "numpy":
        lines = [
            "def arm_table(body_mass, lengths):",
            doc,
            "    body_mass = numpy.asarray(body_mass, dtype=float)",
            "    lengths = numpy.asarray(lengths, dtype=float)",
            f"    if lengths.shape[-1:] != ({n},):",
            f'        raise ValueError(f"lengths must have shape (..., {n}), got {{lengths.shape}}")',
            "    batch = numpy.broadcast_shapes(body_mass.shape, lengths.shape[:-1])",
            f"    arm = numpy.empty(batch + ({3 * n},))",
        ]
        for i, s in enumerate(arm.segments):
            lines += [
                f"    arm[..., {3 * i}] = {_lit(s.mass_fraction)} * body_mass  # {s.name}",
                f"    arm[..., {3 * i + 1}] = {_lit(s.com_fraction)} * lengths[..., {i}]",
                f"    arm[..., {3 * i + 2}] = lengths[..., {i}]",
            ]
        return lines + ["    return arm"]
    lines = [
        "def arm_table(body_mass, lengths):",
        doc,
        f"    if len(lengths) != {n}:",
        f'        raise ValueError(f"lengths must hold {n} numbers, got {{len(lengths)}}")',
        "    return [",
    ]
    for i, s in enumerate(arm.segments):
        lines.append(
            f"        {_lit(s.mass_fraction)} * body_mass, {_lit(s.com_fraction)} * lengths[{i}], lengths[{i}] + 0.0,  # {s.name}"
        )
    return lines + ["    ]"]
