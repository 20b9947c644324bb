"""Reading and writing robot descriptions. Files are read only here."""

from __future__ import annotations

import glob
import os
import site
import sys
from pathlib import Path

from ..errors import DescriptionError
from ..model import RobotDescription

__all__ = ["load", "resolve", "write_urdf", "example_robot_data_dir", "bundled_robots"]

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
    if p.suffix in (".urdf", ".toml", ".xml", ".mjcf") or p.exists():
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
        Take a moved leaf link without ``<inertial>`` as massless instead of refusing it.
    symbolic : bool, keyword-only
        Replace every inertial parameter by a Khalil-style symbol (``M3, MX3, ...``).
    gravity : sequence of 3, optional
        Gravity in the base frame (m/s^2), URDF only; tables carry their own.
    """
    path = resolve(robot)
    if path.suffix == ".toml":
        from .table import load_table

        desc = load_table(path)
    elif path.suffix in (".xml", ".mjcf") and _is_mjcf(path):
        from .mjcf import load_mjcf

        desc = load_mjcf(path, fix_base=fix_base)
        if gravity is not None:
            from dataclasses import replace

            from .exact import exact_number

            desc = replace(desc, gravity=tuple(exact_number(v, str(path), "gravity") for v in gravity))
    else:
        from .urdf import load_urdf

        desc = load_urdf(path, fix_base=fix_base, allow_massless=allow_massless, gravity=gravity)
    return desc.with_symbolic_inertials() if symbolic else desc


def _is_mjcf(path) -> bool:
    from .mjcf import is_mjcf

    return is_mjcf(path)


def write_urdf(description: RobotDescription, path=None) -> str:
    """URDF text of an open-tree description (see :mod:`gravsym.io.urdf_write`)."""
    from .urdf_write import write_urdf as _w

    return _w(description, path)
