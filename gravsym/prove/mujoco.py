"""Proof of a model read from MJCF against MuJoCo's own gravity.

MuJoCo compiles the source file itself; at zero velocity its bias force ``qfrc_bias`` is the
gravity term of ``M qacc + qfrc_bias = tau`` (Coriolis terms vanish), the torque that holds
the robot static: the same quantity, and sign, as gravsym's ``tau_g = dV/dq``. A mimic joint
(``<equality joint>``) is independent in MuJoCo's ``qfrc_bias``: its result is projected on
the independent coordinates with ``J^T``, as for Pinocchio.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from ..derivation.base import random_configurations
from ..derivation.gravity import GravityModel
from ..derivation.kinematics import coordinate_jacobian
from ..derivation.numeric import compile_matrix
from .check import Check, numeric_check

__all__ = ["mujoco_gravity", "compare_mujoco"]


def mujoco_gravity(model: GravityModel, Q: np.ndarray) -> np.ndarray:
    """MuJoCo's ``qfrc_bias`` at zero velocity for the configurations ``Q`` of ``model``
    (its MJCF source compiled by MuJoCo), projected on the independent coordinates."""
    import mujoco

    desc = model.description
    mj = mujoco.MjModel.from_xml_path(desc.source)
    mj.opt.gravity[:] = [float(g) for g in (desc.gravity if desc.chain is None else desc.chain.source_gravity)]
    data = mujoco.MjData(mj)
    theta = sp.lambdify([list(model.q)], list(desc.joint_coordinates()), modules="numpy")
    J = np.array(coordinate_jacobian(desc).evalf(), dtype=float)
    jid = [mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, j.name) for j in desc.joints]
    qadr = [int(mj.jnt_qposadr[i]) for i in jid]
    vadr = [int(mj.jnt_dofadr[i]) for i in jid]
    out = np.empty((len(Q), model.dof))
    for s, q in enumerate(Q):
        th = np.array(np.broadcast_arrays(*theta(list(q))), dtype=float).ravel()
        data.qpos[:] = mj.qpos0
        data.qpos[qadr] = th
        data.qvel[:] = 0
        mujoco.mj_forward(mj, data)
        out[s] = J.T @ data.qfrc_bias[vadr]
    return out


def compare_mujoco(model: GravityModel, *, samples: int = 1000, seed: int = 0, tol: float = 1e-9) -> list[Check]:
    """``tau_g`` and ``Y_b beta`` against MuJoCo's gravity at random configurations."""
    desc = model.description
    Q = random_configurations(model, samples, np.random.default_rng(seed + 1), within_limits=True)
    ref = mujoco_gravity(model, Q)
    tau = compile_matrix(model.definitions, model.tau, model.q, [])(Q, [])[..., 0]
    checks = [numeric_check("tau_g vs MuJoCo qfrc_bias", tau, ref, tol, samples)]
    if model.base is not None and all(sp.sympify(b).is_number for b in model.base.beta):
        beta = np.array([float(b) for b in model.base.beta])
        checks.append(numeric_check("Y_b beta vs MuJoCo qfrc_bias",
                                    compile_matrix(model.definitions, model.Yb, model.q, [])(Q, []) @ beta, ref, tol, samples))
    return checks
