"""Stage 2, derivation: :class:`~gravsym.model.RobotDescription` -> :class:`GravityModel`.

Takes a loaded description (open tree or closed chain) and gives, exactly in SymPy, the
gravity torque ``tau_g(q) = dV/dq`` (the torque that holds the robot static, Pinocchio's
``computeGeneralizedGravity``), its regressor ``Y(q)`` and the base parameters
``beta = K pi``.

- :mod:`.kinematics`: joint motion and world transforms of every body frame;
- :mod:`.closed_chain`: loop closures solved for the passive joints;
- :mod:`.gravity`: the recursion on first moments (:func:`~.gravity.derive_tree`), the
  potential-energy route, :class:`GravityModel`;
- :mod:`.base`: the identifiable set (:class:`~.base.BaseParameters`, exact grouping);
- :mod:`.numeric`: compiled NumPy evaluation of definitions and matrices.
"""

from __future__ import annotations

from dataclasses import replace

from ..model import RobotDescription
from .base import BaseParameters, base_parameters
from .gravity import GravityModel, derive_tree

__all__ = ["derive", "GravityModel", "BaseParameters"]


def derive(description: RobotDescription, *, base: bool = True, seed: int = 0, after_recursion=None) -> GravityModel:
    """Derive ``tau_g(q)``, ``Y(q)`` and (by default) the base parameters of ``description``.

    Parameters
    ----------
    description : RobotDescription
        An open tree, or a closed chain: its passive joints are solved from the loops first
        (:func:`gravsym.derivation.closed_chain.solve`) and gravity is projected to the
        actuated joints by virtual work.
    base : bool, keyword-only
        Also compute the base parameters (:func:`gravsym.derivation.base.base_parameters`).
    seed : int, keyword-only
        Seed of the random configurations used by the numeric rank test.
    after_recursion : callable, keyword-only
        Called with the model of the recursion (no base parameters yet) before the base
        parameters are computed: the CLI starts the code generation that does not need them
        (:func:`gravsym.codegen.c.start_run_time_routines`).

    Returns
    -------
    GravityModel
        ``tau_g = Y(q) pi`` with ``tau_g = dV/dq``, the torque that holds the robot static
        (Pinocchio's ``computeGeneralizedGravity``), in N m (revolute) or N (prismatic).

    Notes
    -----
    .. math:: \\tau_g(q) = \\frac{\\partial V}{\\partial q} = Y(q)\\,\\pi, \\qquad
              V = -g^T \\sum_k \\left(m_k\\, p_{0k} + R_{0k}\\, mc_k\\right)
    """
    from ..progress import step

    step("derive %s: kinematics and the gravity recursion", description.name)
    model = derive_tree(description)
    if after_recursion is not None:
        after_recursion(model)
    if base:
        step("derive %s: base parameters (%d parameters)", description.name, len(model.pi))
        model = replace(model, base=base_parameters(model, seed=seed))
    return model
