"""What every subcommand shares: argument types, the robot arguments, loading, printing."""

from __future__ import annotations

import argparse

__all__ = [
    "robot_args",
    "robot_options",
    "mount_argv",
    "int_in",
    "float_in",
    "SEED",
    "positive_int",
    "nonnegative_int",
    "nonnegative_float",
    "fraction",
    "positive_float",
    "load",
    "load_options",
    "value",
    "num",
    "print_json",
    "gravity_vector",
    "arm_user_args",
    "arm_user",
]


def robot_args(p):
    p.add_argument(
        "robot",
        help="a .urdf file, a .toml DH/MDH table, an MJCF .xml (through MuJoCo), a bundled robot name (elbow3) or an example-robot-data name (panda, ur5)",
    )
    robot_options(p)


def robot_options(p, *, symbolic: bool = True):
    """The options of the robot every command that loads one takes (after its positional
    robot): ``--fix-base``, ``--allow-massless``, ``--symbolic`` (unless ``symbolic=False``),
    ``--gravity`` / ``--mount`` and the ``--base`` / ``--tip`` sub-chain."""
    p.add_argument(
        "--fix-base", action="store_true", help="weld a floating root joint to the world (humanoids, legged robots)"
    )
    p.add_argument(
        "--allow-massless",
        action="store_true",
        help="take a moved link with no <inertial> (nor on a link fixed to it) as massless (URDF)",
    )
    if symbolic:
        p.add_argument(
            "--symbolic",
            action="store_true",
            help="replace every inertial parameter by a Khalil-style symbol (M3, MX3, ...)",
        )
    # where the robot is mounted (issue 19): gravity in the base frame
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--gravity",
        type=gravity_vector,
        metavar="GX,GY,GZ",
        help="gravity in the base frame, m/s^2, norm in [1e-6, 1e6] (default: the description's, (0, 0, -9.81) for a URDF)",
    )
    g.add_argument(
        "--mount",
        choices=list(MOUNT_CHOICES),
        help="which base axis points up: floor (+z), ceiling (-z, hanging), wall (+x up, z out of the wall), "
        "or +x, -x, +y, -y, +z, -z (--mount -y and --mount=-y alike); the description's gravity magnitude",
    )
    # a sub-chain (issue 19); applied after --gravity/--mount, which are in the root's frame
    p.add_argument(
        "--base",
        metavar="LINK",
        help="sub-chain: the body it starts from (default the root); --gravity/--mount (root frame) is rotated into its frame",
    )
    p.add_argument(
        "--tip",
        metavar="LINK",
        help="sub-chain: its last body; subtrees hanging off the chain are lumped in, joints frozen at 0",
    )


def mount_argv(argv: list[str]) -> list[str]:
    """``--mount -y`` as ``--mount=-y``: argparse takes a value that starts with ``-`` for an
    option (``expected one argument``); only the mount values that are signed axes are joined,
    and nothing after a ``--``."""
    out, k = [], 0
    while k < len(argv):
        a = argv[k]
        if a == "--":
            out.extend(argv[k:])
            break
        if a == "--mount" and k + 1 < len(argv) and argv[k + 1] in ("-x", "-y", "-z"):
            out.append(f"--mount={argv[k + 1]}")
            k += 2
            continue
        out.append(a)
        k += 1
    return out


MOUNT_CHOICES = (
    "floor",
    "ceiling",
    "wall",
    "+x",
    "-x",
    "+y",
    "-y",
    "+z",
    "-z",
)  # gravsym.io.MOUNTS, without importing io here


def gravity_vector(s: str) -> tuple[str, str, str]:
    """``GX,GY,GZ``: three finite decimal numbers (kept as text, made exact by the loader)."""
    import math
    import re

    parts = [p.strip() for p in s.split(",")]
    num = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
    if len(parts) != 3 or not all(num.fullmatch(p) and math.isfinite(float(p)) and abs(float(p)) <= 1e6 for p in parts):
        raise argparse.ArgumentTypeError(f"expected GX,GY,GZ, three decimal numbers in m/s^2 (at most 1e6), got {s!r}")
    if all(float(p) == 0 for p in parts):
        raise argparse.ArgumentTypeError(f"a zero gravity vector {s!r}: tau_g would be 0 at every q")
    norm = math.hypot(*(float(p) for p in parts))  # components <= 1e6: no overflow; a denormal is 0 or tiny
    if not (GRAVITY_MIN <= norm <= GRAVITY_MAX):
        raise argparse.ArgumentTypeError(
            f"gravity {s!r} of norm {norm:.3g} m/s^2: expected a norm in [{GRAVITY_MIN:g}, {GRAVITY_MAX:g}] m/s^2"
        )
    return tuple(parts)


GRAVITY_MIN, GRAVITY_MAX = 1e-6, 1e6
"""The norm bounds of ``--gravity`` (m/s^2): :data:`gravsym.io.MIN_GRAVITY` and
:data:`gravsym.io.MAX_GRAVITY`, which :func:`gravsym.io.load` applies again on every path."""


def int_in(lo: int, hi: int, what: str = "an integer"):
    """An argparse type: an ASCII decimal integer in ``[lo, hi]`` (argparse names the flag:
    ``argument --samples: expected an integer in [1, 10000], got '1e9'``). The upper bounds of
    counts keep one command within about a minute and a few hundred MB on a 2-core machine
    (measured per flag, docs/conventions.md, "Bounds of the options")."""
    import re

    def parse(s: str) -> int:
        t = s.strip()
        if not re.fullmatch(r"[+-]?[0-9]{1,30}", t) or not lo <= int(t) <= hi:
            raise argparse.ArgumentTypeError(f"expected {what} in [{lo}, {hi}], got {s[:40]!r}")
        return int(t)

    parse.__name__ = "int"
    return parse


def float_in(lo: float, hi: float, *, above: bool = False, unit: str = ""):
    """An argparse type: a finite decimal number in ``[lo, hi]`` (``(lo, hi]`` with ``above``),
    ``unit`` said in the message."""
    import math
    import re

    left = "(" if above else "["
    u = f" {unit}" if unit else ""

    def parse(s: str) -> float:
        t = s.strip()
        ok = re.fullmatch(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", t) is not None
        v = float(t) if ok else math.nan
        if not (math.isfinite(v) and (v > lo if above else v >= lo) and v <= hi):
            raise argparse.ArgumentTypeError(f"expected a number in {left}{lo:g}, {hi:g}]{u}, got {s[:40]!r}")
        return v

    parse.__name__ = "float"
    return parse


SEED = int_in(0, 2**32 - 1, "a seed, an integer")
"""``--seed``: 0 .. 2^32 - 1 (NumPy refuses a negative seed with a traceback)."""


def positive_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {s!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {s!r}")
    return v


def nonnegative_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {s!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {s!r}")
    return v


def nonnegative_float(s: str) -> float:
    """An argparse type: a finite number >= 0."""
    import math

    try:
        v = float(s)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {s!r}")
    return v


def fraction(s: str) -> float:
    v = nonnegative_float(s)
    if v >= 1:
        raise argparse.ArgumentTypeError(f"expected a fraction in [0, 1), got {s!r}")
    return v


def positive_float(s: str) -> float:
    import math

    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {s!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {s!r}")
    return v


def load_options(args):
    """The robot options of ``args`` (:class:`gravsym.pipeline.LoadOptions`)."""
    from ..pipeline import LoadOptions

    return LoadOptions(
        fix_base=args.fix_base,
        allow_massless=args.allow_massless,
        symbolic=getattr(args, "symbolic", False),
        gravity=getattr(args, "gravity", None),
        mount=getattr(args, "mount", None),
        base=getattr(args, "base", None),
        tip=getattr(args, "tip", None),
    )


def load(args):
    """The description ``args`` name, loaded with its robot options (:func:`gravsym.pipeline.load_robot`)."""
    from ..pipeline import load_robot

    return load_robot(args.robot, load_options(args))


def value(v):
    """A number of a description for JSON: a float when numeric, its text when symbolic, ``None`` if absent."""
    if v is None:
        return None
    if isinstance(v, (int, float)):
        return float(v)
    return float(v) if v.is_number else str(v)


def print_json(doc) -> None:
    """One strict JSON document on stdout (non-finite numbers as ``null``)."""
    import json

    from ..measure.estimates import finite_json

    print(json.dumps(finite_json(doc), indent=1, allow_nan=False))


def num(v) -> str:
    if v is None:
        return "-"
    return f"{float(v):.6g}" if v.is_number else str(v)


def arm_user_args(p) -> None:
    """``--arm-values`` / ``--arm-scale``: the true user's arm (simulate's, validate's plant),
    beside the arm file's nominal user (:meth:`gravsym.io.arm.ArmModel.user`)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--arm-values",
        metavar="M,D,L,...",
        help="with --arm: the user's own arm, 3 numbers per segment in the file's order: mass (kg), "
        "centre-of-mass distance from the proximal joint centre (m), length (m) (default: the file's user)",
    )
    g.add_argument(
        "--arm-scale",
        type=float_in(0, 10, above=True),
        metavar="K",
        help="with --arm: the file's user with every segment mass times K, in (0, 10] (1.15: 15%% heavier than the table)",
    )


def arm_user(args, arm) -> tuple[float, ...]:
    """The user's ``arm`` vector from ``--arm-values`` / ``--arm-scale`` (the file's user without)."""
    from ..errors import OptionError

    text = getattr(args, "arm_values", None)
    scale = getattr(args, "arm_scale", None)
    if arm is None:
        for opt, given in (("--arm-values", text), ("--arm-scale", scale)):
            if given is not None:
                raise OptionError(opt, "describes the user's arm: give the arm file with --arm FILE")
        return ()
    values = None
    if text is not None:
        parts = [t.strip() for t in text.split(",")]
        try:
            values = [float(t) for t in parts if len(t) <= 40]
        except ValueError:
            raise OptionError("--arm-values", f"expected comma-separated numbers, got {text[:60]!r}") from None
        if len(values) != len(parts):
            raise OptionError("--arm-values", "a number longer than 40 characters")
    return arm.user(values=values, scale=scale)
