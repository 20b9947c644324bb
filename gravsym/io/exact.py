"""Exact numbers from files.

* A decimal string becomes the rational it spells: ``"0.0825"`` is ``33/400``.
* A float (as parsed by a library) becomes the rational of its shortest repr, which is the
  decimal string it was parsed from for any literal of up to 15 significant digits.
* An angle within ``ANGLE_SNAP`` rad of a multiple of pi/12 becomes that exact multiple;
  any other angle stays an exact rational (and later sits inside ``sin``/``cos``).
* Strings may be expressions (``"pi/2"``, ``"l1 + 0.1"``) in the grammar of
  :mod:`gravsym.io.expression` (read without ``eval``); their decimals become rationals too,
  and every free name becomes a real SymPy symbol.
"""

from __future__ import annotations

import math

import sympy as sp

from ..errors import DescriptionError
from .expression import CONSTANTS, FUNCTIONS, MAX_BITS, parse

ANGLE_SNAP = 1e-9
AXIS_NOISE = 1e-12
_PI12 = math.pi / 12
_ALLOWED_FUNCS = {**{n: f for n, (f, _) in FUNCTIONS.items()}, **CONSTANTS}
"""Names with a meaning in the grammar (functions and constants): not usable as symbols."""


def exact_number(value, where: str, what: str) -> sp.Expr:
    """Make ``value`` (str, int, float or SymPy) exact, or raise :class:`DescriptionError`."""
    if isinstance(value, bool):
        raise DescriptionError(where, f"{what}: expected a number, got {value!r}")
    if isinstance(value, int):
        if value.bit_length() > MAX_BITS:
            raise DescriptionError(where, f"{what}: integer of {value.bit_length()} bits (at most {MAX_BITS})")
        return sp.Integer(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise DescriptionError(where, f"{what}: non-finite number {value!r}")
        return sp.Rational(repr(value))
    if isinstance(value, sp.Basic):
        return _check_finite(value, where, what)
    if isinstance(value, str):
        return parse_expression(value, where, what)
    try:  # numpy scalars
        return exact_number(float(value), where, what)
    except (TypeError, ValueError):
        raise DescriptionError(where, f"{what}: expected a number, got {value!r}") from None


def parse_expression(text: str, where: str, what: str) -> sp.Expr:
    """Parse ``text`` into an exact SymPy expression; free names become real symbols.

    The grammar and its bounds are :func:`gravsym.io.expression.parse`'s; nothing is evaluated
    as Python. A number that is not a finite real (``sqrt(-1)``, ``asin(2)``) is refused.
    """
    return _check_finite(parse(text, where, what), where, what)


def _check_finite(expr: sp.Expr, where: str, what: str) -> sp.Expr:
    if expr.has(sp.zoo, sp.oo, -sp.oo, sp.nan):
        raise DescriptionError(where, f"{what}: non-finite value {expr}")
    if expr.is_number:
        v = complex(expr.evalf())
        if not (math.isfinite(v.real) and abs(v.imag) < 1e-300):
            raise DescriptionError(where, f"{what}: non-finite or complex value {expr}")
    return expr


def exact_angle(value, where: str, what: str) -> sp.Expr:
    """An exact angle (rad): multiples of pi/12 within :data:`ANGLE_SNAP` become exact."""
    a = exact_number(value, where, what)
    if a.is_number and not a.has(sp.pi):
        f = float(a)
        k = round(f / _PI12)
        if abs(f - k * _PI12) <= ANGLE_SNAP:
            return sp.pi * sp.Rational(k, 12)
    return a


def rot_x(a) -> sp.Matrix:
    c, s = sp.cos(a), sp.sin(a)
    return sp.Matrix([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a) -> sp.Matrix:
    c, s = sp.cos(a), sp.sin(a)
    return sp.Matrix([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a) -> sp.Matrix:
    c, s = sp.cos(a), sp.sin(a)
    return sp.Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rpy_matrix(roll, pitch, yaw) -> sp.Matrix:
    """URDF fixed-axis roll-pitch-yaw: ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    return rot_z(yaw) * rot_y(pitch) * rot_x(roll)


def homogeneous(rotation=None, translation=None) -> sp.Matrix:
    t = sp.eye(4)
    if rotation is not None:
        t[:3, :3] = sp.Matrix(rotation)
    if translation is not None:
        t[:3, 3] = sp.Matrix(translation)
    return t


def trans(x=0, y=0, z=0) -> sp.Matrix:
    return homogeneous(translation=[x, y, z])


def hrot_x(a) -> sp.Matrix:
    return homogeneous(rotation=rot_x(a))


def hrot_z(a) -> sp.Matrix:
    return homogeneous(rotation=rot_z(a))


def unit_axis(axis, where: str, what: str) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """Normalise an exact axis; a zero axis is an error.

    Components below :data:`AXIS_NOISE` in magnitude, next to a unit-size component, are
    floating-point residue of a CAD export (``6.12323e-17`` is ``cos(pi/2)`` in double) and
    become exactly 0; keeping them would put the square root of a 45-digit integer into
    every expression for a change of 1e-17.
    """
    v = [exact_number(a, where, what) for a in axis]
    if all(a.is_number for a in v) and max(abs(float(a)) for a in v) > 0.1:
        v = [sp.Integer(0) if abs(float(a)) < AXIS_NOISE else a for a in v]
    if len(v) != 3:
        raise DescriptionError(where, f"{what}: axis needs 3 components, got {len(v)}")
    n2 = sp.expand(sum(a * a for a in v))
    if n2 == 0:
        raise DescriptionError(where, f"{what}: zero axis")
    if n2 == 1:
        return tuple(v)
    n = sp.sqrt(n2)
    return tuple(sp.radsimp(a / n) for a in v)
