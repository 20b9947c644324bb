"""A human arm carried by a device (issue 33): the segment table, and the ``--arm FILE`` reader.

Rehabilitation devices and exoskeletons compensate part of the user's arm weight too. The arm
is three segments, upper arm, forearm and hand, each a point mass on the line from its proximal
joint centre along its long axis (gravity needs no segment inertia), riding on a named link of
the robot (the cuff or handle it rests in). Masses and centres of mass come from a published
body-segment table scaled by the user's body mass and segment lengths (:func:`segment_parameters`):

``de_leva_1996``
    de Leva P. (1996), "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters",
    *J. Biomech.* 29(9):1223-1230, Table 4 (female and male): mass in % of body mass, centre of
    mass in % of the segment length from the proximal end. Upper arm: shoulder joint centre to
    elbow joint centre; forearm: elbow joint centre to stylion (the radial styloid); hand: wrist
    joint centre (stylion) to the 3rd metacarpale.
``dempster_winter_2009``
    Dempster W.T. (1955), "Space requirements of the seated operator", WADC-TR-55-159, as
    tabulated by Winter D.A. (2009), *Biomechanics and Motor Control of Human Movement*, 4th ed.,
    Wiley, Table 4.1 (no sex split). Upper arm: glenohumeral axis to elbow axis; forearm: elbow
    axis to ulnar styloid; hand: wrist axis to knuckle II of the middle finger.

The arm file (format: ``docs/arm.md``), TOML, read strictly (unknown keys refused, finite
numbers, a non-zero axis, links of the robot)::

    [arm]
    table = "de_leva_1996"       # or "dempster_winter_2009"
    sex = "male"                 # de_leva_1996 only: "female" or "male"
    body_mass = 75.0             # kg, the nominal user (ARM_DEFAULT in the generated code)

    [segment.upper_arm]          # upper_arm, forearm, hand; any may be left out
    link = "upper_arm"           # the link it rides on
    origin = [0, 0, -0.3]        # m, its proximal joint centre in the link's frame
    axis = [0, 0, 1]             # its long axis, proximal -> distal, in the link's frame
    length = 0.30                # m, the nominal user's segment length

    [segment.hand]
    link = "forearm"
    origin = "forearm"           # at the distal end of the forearm segment (on the same link)
    axis = [1, 0, 0]
    length = 0.08
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..errors import DescriptionError

__all__ = [
    "FIELDS",
    "SEGMENTS",
    "TABLES",
    "ArmSegment",
    "ArmModel",
    "read_arm",
    "segment_parameters",
    "MAX_ARM_BYTES",
]

FIELDS = 3
"""Run-time numbers per segment in the ``arm`` vector: mass (kg), centre-of-mass distance from
the proximal joint centre (m), segment length (m)."""

SEGMENTS = ("upper_arm", "forearm", "hand")
"""The segments an arm file may name, proximal to distal (their order in the generated code)."""

TABLES = {
    # (mass fraction of body mass, centre of mass as a fraction of the segment length from the proximal end)
    "de_leva_1996": {
        "female": {"upper_arm": (0.0255, 0.5754), "forearm": (0.0138, 0.4559), "hand": (0.0056, 0.7474)},
        "male": {"upper_arm": (0.0271, 0.5772), "forearm": (0.0162, 0.4574), "hand": (0.0061, 0.7900)},
    },
    "dempster_winter_2009": {
        None: {"upper_arm": (0.028, 0.436), "forearm": (0.016, 0.430), "hand": (0.006, 0.506)},
    },
}
"""Per table, per sex (``None``: no sex split), per segment: ``(mass fraction, CoM fraction)``.
de Leva (1996) Table 4; Dempster (1955) via Winter (2009) Table 4.1 (see the module docstring)."""

TABLE_SOURCES = {
    "de_leva_1996": "de Leva (1996), J. Biomech. 29(9):1223-1230, Table 4",
    "dempster_winter_2009": "Dempster (1955) via Winter (2009), Biomechanics and Motor Control of Human Movement, 4th ed., Table 4.1",
}

MAX_ARM_BYTES = 64 * 1024
"""Largest arm file read (bytes)."""
MAX_LENGTH = 2.0
"""Largest segment length, origin coordinate (m) accepted: beyond it a value is a typo (mm for m)."""
MAX_BODY_MASS = 500.0
"""Largest body mass (kg) accepted."""


def segment_parameters(table: str, sex: str | None, body_mass: float, lengths: dict) -> dict:
    """``{segment: (mass kg, centre-of-mass distance m from the proximal joint centre)}`` for
    the segments of ``lengths`` (``{segment: m}``): the table's fractions times ``body_mass``
    and the lengths."""
    rows = _rows(table, sex, "segment_parameters")
    return {s: (rows[s][0] * float(body_mass), rows[s][1] * float(lengths[s])) for s in SEGMENTS if s in lengths}


def _rows(table: str, sex, where: str) -> dict:
    if table not in TABLES:
        raise DescriptionError(where, f"table: unknown table {table!r} (one of {', '.join(TABLES)})")
    sexes = TABLES[table]
    if None in sexes:
        if sex is not None:
            raise DescriptionError(where, f"sex: table {table!r} has no sex split; leave sex out")
        return sexes[None]
    if sex not in sexes:
        raise DescriptionError(where, f"sex: table {table!r} needs sex = {' or '.join(repr(s) for s in sexes)}")
    return sexes[sex]


@dataclass(frozen=True)
class ArmSegment:
    """One segment: the ``link`` it rides on, its proximal joint centre ``origin`` (m, in the
    link's frame) or, with ``follows``, the distal end of that earlier segment (same link), its
    unit ``axis`` proximal -> distal in the link's frame, the table's ``mass_fraction`` and
    ``com_fraction``, and the nominal user's ``length`` (m)."""

    name: str
    link: str
    origin: tuple[float, float, float] | None
    axis: tuple[float, float, float]
    mass_fraction: float
    com_fraction: float
    length: float
    follows: str | None = None


@dataclass(frozen=True)
class ArmModel:
    """The arm of an arm file: the table (``table``, ``sex``), the nominal ``body_mass`` (kg),
    the segments present in :data:`SEGMENTS` order, and the file (``source``, ``source_hash``)."""

    table: str
    sex: str | None
    body_mass: float
    segments: tuple[ArmSegment, ...]
    source: str = ""
    source_hash: str = ""

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.segments)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def parameters(self, body_mass: float | None = None, lengths=None) -> tuple[float, ...]:
        """The run-time ``arm`` vector, three numbers per segment: mass (kg), centre-of-mass
        distance from the proximal joint centre (m), length (m), from the table for
        ``body_mass`` and ``lengths`` (one per segment, in order; default: the file's user)."""
        M = self.body_mass if body_mass is None else float(body_mass)
        L = [s.length for s in self.segments] if lengths is None else [float(v) for v in lengths]
        if len(L) != len(self.segments):
            raise ValueError(f"{len(self.segments)} segment lengths expected, got {len(L)}")
        out = []
        for s, length in zip(self.segments, L):
            out += [s.mass_fraction * M, s.com_fraction * length, length]
        return tuple(out)

    def user(self, *, values=None, scale: float | None = None, where: str = "--arm-values") -> tuple[float, ...]:
        """A user's run-time ``arm`` vector (:meth:`parameters` layout): ``values`` given outright
        (:data:`FIELDS` numbers per segment: mass kg >= 0, centre-of-mass distance m in
        [0, 2 x length], length m > 0), or the file's nominal user with every segment mass
        multiplied by ``scale`` (a user heavier or lighter than the table: 1.15 is 15 % heavier),
        or the nominal user itself. Raises :class:`~gravsym.errors.OptionError` naming ``where``
        (``--arm-values`` / ``--arm-scale``) for a vector of the wrong length or a value out of range."""
        from ..errors import OptionError

        if values is not None and scale is not None:
            raise OptionError(where, "give the user's arm as --arm-values or --arm-scale, not both")
        if scale is not None:
            k = float(scale)
            if not (math.isfinite(k) and 0.0 < k <= 10.0):
                raise OptionError("--arm-scale", f"{k!r}: the segment masses' factor must be in (0, 10]")
            p = list(self.parameters())
            for i in range(len(self.segments)):
                p[FIELDS * i] *= k
            return tuple(p)
        if values is None:
            return self.parameters()
        v = [float(x) for x in values]
        want = FIELDS * len(self.segments)
        if len(v) != want:
            raise OptionError(
                where,
                f"{len(v)} numbers, the arm has {len(self.segments)} segments ({', '.join(self.names)}): "
                f"{want} numbers, mass (kg), centre-of-mass distance (m) and length (m) per segment",
            )
        for i, s in enumerate(self.segments):
            m, d, length = v[FIELDS * i : FIELDS * i + 3]
            if not all(math.isfinite(x) for x in (m, d, length)):
                raise OptionError(where, f"{s.name}: not finite ({m!r}, {d!r}, {length!r})")
            if not 0.0 <= m <= MAX_BODY_MASS:
                raise OptionError(where, f"{s.name}: mass {m:g} kg is outside [0, {MAX_BODY_MASS:g}] kg")
            if not 0.0 < length <= MAX_LENGTH:
                raise OptionError(where, f"{s.name}: length {length:g} m is outside (0, {MAX_LENGTH:g}] m")
            if not 0.0 <= d <= 2 * length:
                raise OptionError(
                    where, f"{s.name}: centre-of-mass distance {d:g} m is outside [0, 2 x its length {length:g} m]"
                )
        return tuple(v)

    @property
    def citation(self) -> str:
        return TABLE_SOURCES[self.table] + (f", {self.sex}" if self.sex else "")


_ARM_KEYS = ("table", "sex", "body_mass")
_SEGMENT_KEYS = ("link", "origin", "axis", "length")


def read_arm(path, description) -> ArmModel:
    """The :class:`ArmModel` of the arm file ``path`` for the robot ``description``. Raises
    :class:`~gravsym.errors.DescriptionError`, one line naming the file and the key: a missing
    or malformed file, an unknown key, a number that is not finite or out of range, a zero
    axis, a link the robot does not have or one fixed to its base (an arm there loads no
    joint), ``origin`` naming a segment that is not earlier on the same link."""
    from ..model import hash_source
    from .safe import read_checked

    where = str(path)
    p = Path(path)
    if not p.exists():
        raise DescriptionError(where, "--arm: no such file")
    data = read_checked(p, max_bytes=MAX_ARM_BYTES, where=where, what="arm file")
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise DescriptionError(where, f"not UTF-8 text (byte {exc.start})") from None
    except (ValueError, RecursionError) as exc:  # TOMLDecodeError is a ValueError
        raise DescriptionError(where, f"malformed TOML: {str(exc).splitlines()[0][:160] if str(exc) else ''}") from None

    def fail(what):
        raise DescriptionError(where, what)

    for key in doc:
        if key not in ("arm", "segment"):
            fail(f"unknown top-level key '{key[:80]}' (expected [arm], [segment.<name>])")
    arm = doc.get("arm")
    if not isinstance(arm, dict):
        fail("missing table [arm]")
    for key in arm:
        if key not in _ARM_KEYS:
            fail(f"[arm]: unknown key '{key[:80]}' (expected {', '.join(_ARM_KEYS)})")
    table = arm.get("table")
    if not isinstance(table, str):
        fail(f"arm.table: expected a string, one of {', '.join(TABLES)}")
    sex = arm.get("sex")
    if sex is not None and not isinstance(sex, str):
        fail("arm.sex: expected a string")
    try:
        rows = _rows(table, sex, where)
    except DescriptionError as exc:
        fail(f"arm.{exc.what}")
    body_mass = _number(arm.get("body_mass"), where, "arm.body_mass", lo=0.0, hi=MAX_BODY_MASS, unit="kg")
    segs = doc.get("segment")
    if not isinstance(segs, dict) or not segs:
        fail(f"no [segment.<name>] table (names: {', '.join(SEGMENTS)})")
    for name in segs:
        if name not in SEGMENTS:
            fail(f"segment.{name[:80]}: unknown segment (one of {', '.join(SEGMENTS)})")
    out: list[ArmSegment] = []
    for name in SEGMENTS:
        if name not in segs:
            continue
        e = segs[name]
        label = f"segment.{name}"
        if not isinstance(e, dict):
            fail(f"{label}: expected a table")
        for key in e:
            if key not in _SEGMENT_KEYS:
                fail(f"{label}: unknown key '{key[:80]}' (expected {', '.join(_SEGMENT_KEYS)})")
        for key in _SEGMENT_KEYS:
            if key not in e:
                fail(f"{label}.{key}: missing")
        link = e["link"]
        if not isinstance(link, str):
            fail(f"{label}.link: expected a link name")
        _check_link(description, link, where, f"{label}.link")
        follows, origin = None, None
        if isinstance(e["origin"], str):
            follows = e["origin"]
            earlier = {s.name: s for s in out}
            if follows not in earlier:
                fail(
                    f"{label}.origin: {follows[:80]!r} is not an earlier segment "
                    f"(a string names the segment at whose distal end this one starts)"
                )
            if earlier[follows].link != link:
                fail(
                    f"{label}.origin: segment {follows!r} rides on link {earlier[follows].link!r}, not {link!r} "
                    "(the distal end of a segment is known in its own link's frame only)"
                )
        else:
            origin = _vector(e["origin"], where, f"{label}.origin", bound=MAX_LENGTH)
        axis = _vector(e["axis"], where, f"{label}.axis", bound=1e6)
        norm = math.sqrt(sum(v * v for v in axis))
        if not norm > 1e-9:
            fail(f"{label}.axis: a zero vector (the segment's long axis, proximal -> distal)")
        axis = tuple(v / norm for v in axis)
        length = _number(e["length"], where, f"{label}.length", lo=0.0, hi=MAX_LENGTH, unit="m")
        mf, cf = rows[name]
        out.append(ArmSegment(name, link, origin, axis, mf, cf, length, follows))
    return ArmModel(table, sex, body_mass, tuple(out), where, hash_source(data))


def _number(v, where: str, what: str, *, lo: float, hi: float, unit: str) -> float:
    if v is None:
        raise DescriptionError(where, f"{what}: missing")
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise DescriptionError(where, f"{what}: expected a number ({unit}), got {str(v)[:40]!r}")
    v = float(v)
    if not math.isfinite(v):
        raise DescriptionError(where, f"{what}: not finite ({v!r})")
    if not lo < v <= hi:
        raise DescriptionError(where, f"{what}: {v:g} {unit} is outside ({lo:g}, {hi:g}] {unit}")
    return v


def _vector(v, where: str, what: str, *, bound: float) -> tuple[float, float, float]:
    if not isinstance(v, list) or len(v) != 3:
        raise DescriptionError(where, f"{what}: expected 3 numbers")
    out = []
    for k, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise DescriptionError(where, f"{what}[{k}]: expected a number, got {str(x)[:40]!r}")
        x = float(x)
        if not math.isfinite(x):
            raise DescriptionError(where, f"{what}[{k}]: not finite ({x!r})")
        if abs(x) > bound:
            raise DescriptionError(where, f"{what}[{k}]: {x:g} is beyond {bound:g} in magnitude")
        out.append(x)
    return tuple(out)


def _check_link(description, link: str, where: str, what: str) -> None:
    try:
        body, _ = description.frame(link)
    except DescriptionError:
        known = [b.name for b in description.moving_bodies]
        raise DescriptionError(
            where,
            f"{what}: the robot {description.name!r} has no link {link[:80]!r} "
            f"(links that move: {', '.join(known[:20])}{' ...' if len(known) > 20 else ''})",
        ) from None
    if body == description.root:
        raise DescriptionError(
            where, f"{what}: link {link!r} is fixed to the base: an arm segment there loads no joint"
        )


def is_arm_file(path) -> bool:
    """Whether the TOML file ``path`` is an arm file (its first table is ``[arm]``), not a robot:
    :func:`gravsym.io.bundled_robots` leaves such files out of ``robots/``."""
    try:
        with open(path, "rb") as f:
            head = f.read(4096).decode("utf-8", "replace")
    except OSError:
        return False
    m = re.search(r"^\s*\[([^\]\n]*)\]", head, re.M)
    return m is not None and m.group(1).strip() == "arm"
