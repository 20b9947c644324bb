"""gravsym: exact symbolic gravity compensation for robots.

>>> import gravsym
>>> robot = gravsym.load("elbow3")            # a bundled robot, a .urdf or a .toml
>>> model = gravsym.derive(robot)             # tau_g(q), Y(q), base parameters
>>> report = gravsym.verify(model)            # against Pinocchio and exact identities

``tau_g(q)`` is the torque the actuators apply to hold the robot static, dV/dq, the same
quantity as ``pinocchio.computeGeneralizedGravity``.
"""

__version__ = "0.1.0"

from .errors import GravsymError, DescriptionError, UnsupportedError, OutputError, VerificationError  # noqa: E402
from .model import RobotDescription, Body, Joint, JointKind, Inertial, Mimic, LoopClosure  # noqa: E402
from .io import load, write_urdf  # noqa: E402
from .gravity import GravityModel, derive  # noqa: E402
from .verify import verify  # noqa: E402

__all__ = [
    "GravsymError", "DescriptionError", "UnsupportedError", "OutputError", "VerificationError",
    "RobotDescription", "Body", "Joint", "JointKind", "Inertial", "Mimic", "LoopClosure",
    "load", "write_urdf", "GravityModel", "derive", "verify", "__version__",
]
