"""What every subcommand shares: argument types, the robot arguments, loading, printing."""

from __future__ import annotations

import argparse

__all__ = ["robot_args", "positive_int", "nonnegative_int", "nonnegative_float", "fraction", "positive_float", "load",
           "value", "num", "print_json", "gravity_vector"]


def robot_args(p):
    p.add_argument("robot", help="a .urdf file, a .toml DH/MDH table, an MJCF .xml (through MuJoCo), a bundled robot name (elbow3) or an example-robot-data name (panda, ur5)")
    p.add_argument("--fix-base", action="store_true", help="weld a floating root joint to the world (humanoids, legged robots)")
    p.add_argument("--allow-massless", action="store_true", help="take a moved leaf link without <inertial> as massless (URDF)")
    p.add_argument("--symbolic", action="store_true", help="replace every inertial parameter by a Khalil-style symbol (M3, MX3, ...)")
    # where the robot is mounted (issue 19): gravity in the base frame
    g = p.add_mutually_exclusive_group()
    g.add_argument("--gravity", type=gravity_vector, metavar="GX,GY,GZ",
                   help="gravity in the base frame, m/s^2 (default: the description's, (0, 0, -9.81) for a URDF)")
    g.add_argument("--mount", choices=list(MOUNT_CHOICES),
                   help="which base axis points up: floor (+z), ceiling (-z, hanging), wall (+x up, z out of the wall), "
                        "or +x, -x, +y, -y, +z, -z; the description's gravity magnitude")
    # a sub-chain (issue 19); applied after --gravity/--mount, which are in the root's frame
    p.add_argument("--base", metavar="LINK", help="sub-chain: the body it starts from (default the root); --gravity/--mount (root frame) is rotated into its frame")
    p.add_argument("--tip", metavar="LINK", help="sub-chain: its last body; subtrees hanging off the chain are lumped in, joints frozen at 0")


MOUNT_CHOICES = ("floor", "ceiling", "wall", "+x", "-x", "+y", "-y", "+z", "-z")  # gravsym.io.MOUNTS, without importing io here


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
    return tuple(parts)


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
    import math

    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {s!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {s!r}")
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


def load(args):
    from ..io import load

    # order: --gravity/--mount replace the description's gravity, given in the frame of its
    # root; a --base/--tip sub-chain then rotates that gravity into the frame of its base
    d = load(args.robot, fix_base=args.fix_base, allow_massless=args.allow_massless, symbolic=args.symbolic,
             gravity=getattr(args, "gravity", None), mount=getattr(args, "mount", None))
    if getattr(args, "base", None) is not None or getattr(args, "tip", None) is not None:
        from ..derivation.subchain import subchain

        d = subchain(d, base=args.base, tip=args.tip)
    return d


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

    from ..measure.identify import finite_json

    print(json.dumps(finite_json(doc), indent=1, allow_nan=False))


def num(v) -> str:
    if v is None:
        return "-"
    return f"{float(v):.6g}" if v.is_number else str(v)

