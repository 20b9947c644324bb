"""Reading and writing robot descriptions. Files are read only here."""

from __future__ import annotations

import glob
import os
import site
import sys
from pathlib import Path

from ..errors import DescriptionError
from ..model import RobotDescription

__all__ = ["load", "check_mass", "resolve", "write_urdf", "example_robot_data_dir", "bundled_robots"]

_REPO_ROBOTS = Path(__file__).resolve().parents[2] / "robots"

# Short names for the arms of the example-robot-data wheel.
_ERD_ALIASES = {
    "panda": "panda_description/urdf/panda.urdf",
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
    "g1": "g1_description/urdf/g1_29dof_rev_1_0.urdf",
}


def example_robot_data_dir() -> Path | None:
    """The ``robots`` folder of the example-robot-data wheel, if installed."""
    candidates = list(sys.path) + site.getsitepackages()
    for base in candidates:
        p = Path(base) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if p.is_dir():
            return p
    return None


def bundled_robots() -> dict[str, Path]:
    """Robots shipped in ``robots/``: name -> file."""
    out = {}
    for d in (Path.cwd() / "robots", _REPO_ROBOTS):
        if d.is_dir():
            for f in sorted(list(d.glob("*.urdf")) + list(d.glob("*.toml"))):
                out.setdefault(f.stem, f)
    return out


def resolve(robot: str | os.PathLike) -> Path:
    """A path, the name of a robot in ``robots/``, or an example-robot-data name (``panda``)."""
    p = Path(robot)
    if p.suffix in (".urdf", ".toml", ".xml") or p.exists():
        return p
    name = str(robot)
    bundled = bundled_robots()
    if name in bundled:
        return bundled[name]
    erd = example_robot_data_dir()
    if erd is not None:
        if name in _ERD_ALIASES and (erd / _ERD_ALIASES[name]).is_file():
            return erd / _ERD_ALIASES[name]
        hits = sorted(glob.glob(str(erd / "*" / "*" / f"{name}.urdf")))
        if hits:
            return Path(hits[0])
    known = ", ".join(sorted(bundled)) or "none"
    raise DescriptionError(name, f"no such file or bundled robot (bundled: {known}; example-robot-data names such as panda, ur5 also work)")


def load(robot, *, fix_base: bool = False, allow_massless: bool = False, symbolic: bool = False, gravity=None) -> RobotDescription:
    """Load a robot description.

    Parameters
    ----------
    robot : str or os.PathLike
        A ``.urdf`` file, a ``.toml`` DH/MDH table, a bundled robot name (``elbow3``) or an
        example-robot-data name (``panda``, ``ur5``).
    fix_base : bool, keyword-only
        Weld a floating root joint to the world instead of refusing it.
    allow_massless : bool, keyword-only
        Take a moved link without ``<inertial>`` as massless instead of refusing it (URDF).
        A robot with no moving mass at all is refused even then (``tau_g = 0``), and more
        than :data:`MAX_QUIET_MASSLESS` massless moving links are warned about
        (:func:`check_mass`); with ``symbolic`` neither, the parameters being unknowns.
    symbolic : bool, keyword-only
        Replace every inertial parameter by a Khalil-style symbol (``M3, MX3, ...``).
    gravity : sequence of 3, optional
        Gravity in the base frame (m/s^2), URDF only; tables carry their own.
    """
    path = resolve(robot)
    if path.suffix == ".toml":
        from .table import load_table

        desc = load_table(path)
    else:
        from .urdf import load_urdf

        desc = load_urdf(path, fix_base=fix_base, allow_massless=allow_massless, gravity=gravity)
    if symbolic:
        return desc.with_symbolic_inertials()
    check_mass(desc)
    return desc


MAX_QUIET_MASSLESS = 2
"""More massless moving links than this is warned about (a spherical joint written as three
revolute ones has two massless links between them; a file with forgotten inertials has more)."""


def check_mass(description: RobotDescription) -> None:
    """Refuse a description whose moving links have no mass at all (``tau_g(q) = 0`` at every
    ``q``: a header writing ``tau[i] = 0.0`` and a verify that passes with zero errors), and warn
    when more than :data:`MAX_QUIET_MASSLESS` moving links are massless (a lighter model than
    the robot). Symbolic masses are not judged."""
    import logging

    import sympy as sp

    masses = [(b.name, sp.sympify(b.inertial.mass)) for b in description.moving_bodies]
    if not all(m.is_number for _, m in masses):
        return
    massless = [n for n, m in masses if m == 0]
    where = description.source or description.name
    if len(massless) == len(masses):
        raise DescriptionError(where, f"no moving link has mass (all {len(masses)} massless: no <inertial>, or mass 0): "
                                      "tau_g(q) would be 0 at every q; give the links' inertials, "
                                      "or pass --symbolic to identify them from measured torques")
    if len(massless) > MAX_QUIET_MASSLESS:
        shown = ", ".join(repr(n) for n in massless[:12]) + (f" and {len(massless) - 12} more" if len(massless) > 12 else "")
        logging.getLogger("gravsym").warning(
            "%s: %d of %d moving links are massless (%s): tau_g leaves out whatever they weigh", where, len(massless), len(masses), shown)
def write_urdf(description: RobotDescription, path=None) -> str:
    """URDF text of an open-tree description (see :mod:`gravsym.io.urdf_write`)."""
    from .urdf_write import write_urdf as _w

    return _w(description, path)
