"""A sub-chain of a robot tree: the arm alone, from a base body to a tip body.

A robot with a head, a torso, a second arm or a hand is often compensated one arm at a time
(KDL's ``Tree.getChain(base, tip)``, the Robotics Toolbox's ``ERobot.ets(start, end)``).
:func:`subchain` keeps the moving joints on the path from ``base`` to ``tip``, in that
order: they become the coordinates ``q1 .. qn``.

What happens to the other bodies
--------------------------------
* Bodies hanging off a *moving* body of the chain (a hand beyond the tip, a camera on the
  forearm, the fingers of a gripper) are part of the arm's load: each such subtree is kept,
  its joints frozen at zero (a mimic joint at its offset), and its inertia lumped exactly
  into the chain body it hangs on. This is what ``pinocchio.buildReducedModel`` does with
  locked joints.
* Bodies fixed to the base, or hanging off it through other joints (the head, the other
  arm, the wheels), and everything above the base, carry no torque on the chain's joints and
  are dropped.
* The joints between the description's root and ``base`` are frozen at zero too; gravity is
  rotated into the ``base`` frame, so the model is exact for the robot standing with those
  joints at zero (or for a base frame whose gravity direction is known at run time).

A chain joint that mimics a joint outside the chain, or a frozen joint that mimics a chain
joint, has no consistent frozen value and is refused; so are closed chains.
"""

from __future__ import annotations

from dataclasses import replace

import sympy as sp

from ..errors import DescriptionError, UnsupportedError
from ..model import Body, Inertial, RobotDescription, SubChain
from .kinematics import local_transform

__all__ = ["subchain"]


def _frozen(joint) -> sp.Matrix:
    """The joint's transform with its coordinate frozen: zero, or a mimic joint's offset."""
    theta = joint.mimic.offset if joint.mimic is not None else sp.Integer(0)
    r, p = local_transform(joint, theta)
    t = sp.eye(4)
    t[:3, :3], t[:3, 3] = r, p
    return t


def subchain(description: RobotDescription, *, base: str | None = None, tip: str | None = None) -> RobotDescription:
    """The chain of ``description`` from body ``base`` to body ``tip`` (see the module notes).

    Parameters
    ----------
    description : RobotDescription
        An open tree.
    base : str, optional, keyword-only
        The body the chain starts from (default: the root). It does not move; the chain's
        gravity is expressed in its frame.
    tip : str, optional, keyword-only
        The last body of the chain (default: the only leaf below ``base``; refused when there
        are several, naming them).

    Returns
    -------
    RobotDescription
        Root ``base``, the path's joints in order from ``base`` to ``tip``, each chain body
        with the frozen subtrees hanging on it lumped in; ``chain`` says so.

    Notes
    -----
    A subtree body ``b`` hanging on chain body ``c`` through frozen joints enters ``c`` as
    ``b.inertial.transformed(T_cb(0))``; gravity becomes :math:`g_{base} = R_{0,base}(0)^T g_0`.
    """
    d = description
    where = d.source
    if d.is_closed:
        raise UnsupportedError(where, "--base/--tip: sub-chains of closed chains are not supported")
    names = [b.name for b in d.bodies]
    base = d.root if base is None else base
    for label, name in (("--base", base), ("--tip", tip)):
        if name is not None and name not in names:
            child = {j.name: j.child for j in d.joints}.get(name)
            if child is not None:
                raise DescriptionError(where, f"{label} {name!r} is a joint: give a body (link), e.g. its child {child!r}")
            raise DescriptionError(where, f"{label} {name!r}: not a body of {d.name!r} (links welded by fixed joints are merged "
                                          f"into the moving body they hang on; bodies: {', '.join(names)})")
    by_child = {j.child: j for j in d.joints}
    children: dict[str, list] = {}
    for j in d.joints:
        children.setdefault(j.parent, []).append(j)

    def below(body):  # bodies of the subtree under ``body`` (itself excluded), depth first
        out = []
        for j in children.get(body, []):
            out.append(j.child)
            out.extend(below(j.child))
        return out

    if tip is None:
        leaves = [b for b in below(base) if b not in children]
        if len(leaves) != 1:
            raise DescriptionError(where, f"--tip: {len(leaves)} leaf bodies below {base!r}, name one of them: "
                                          f"{', '.join(leaves) or 'none'}")
        tip = leaves[0]
    path = []  # joints from base to tip
    b = tip
    while b != base:
        if b not in by_child:
            raise DescriptionError(where, f"--tip {tip!r} is not below --base {base!r}")
        path.append(by_child[b])
        b = by_child[b].parent
    path.reverse()
    if not path:
        raise DescriptionError(where, f"--base and --tip are the same body {base!r}: no joint between them")
    chain_joints = {j.name for j in path}
    chain_bodies = [base] + [j.child for j in path]
    for j in path:
        if j.mimic is not None and j.mimic.joint not in chain_joints:
            raise UnsupportedError(where, f"joint {j.name!r} of the chain mimics {j.mimic.joint!r}, which is not in it")

    # Every body hanging on a moving chain body: lumped into it, joints frozen.
    lumped = {c: d.body(c).inertial for c in chain_bodies[1:]}
    frozen = []
    for c in chain_bodies[1:]:
        stack = [(j, sp.eye(4)) for j in children.get(c, []) if j.name not in chain_joints]
        while stack:
            j, t_parent = stack.pop()
            if j.mimic is not None and j.mimic.joint in chain_joints:
                raise UnsupportedError(where, f"joint {j.name!r} hangs off the chain and mimics its joint {j.mimic.joint!r}: "
                                              "it cannot be frozen; end the chain beyond it (--tip)")
            t = sp.Matrix(t_parent * _frozen(j))
            frozen.append(j.name)
            lumped[c] = lumped[c] + d.body(j.child).inertial.transformed(t)
            stack.extend((k, t) for k in children.get(j.child, []))

    # Gravity in the base frame: joints from the root to the base frozen.
    r = sp.eye(3)
    b = base
    while b != d.root:
        j = by_child[b]
        r = _frozen(j)[:3, :3] * r
        b = j.parent
    g = tuple(sp.expand(v) for v in r.T * sp.Matrix(d.gravity))

    # Tip frames on kept bodies, re-expressed on the body they were lumped into.
    owner = {c: (c, sp.eye(4)) for c in chain_bodies}
    for c in chain_bodies[1:]:
        stack = [(j, sp.eye(4)) for j in children.get(c, []) if j.name not in chain_joints]
        while stack:
            j, t_parent = stack.pop()
            t = sp.Matrix(t_parent * _frozen(j))
            owner[j.child] = (c, t)
            stack.extend((k, t) for k in children.get(j.child, []))
    tips = tuple((n, owner[bn][0], sp.ImmutableMatrix(owner[bn][1] * sp.Matrix(t))) for n, bn, t in d.tip_frames if bn in owner)
    tool = d.tool if d.tool in {t[0] for t in tips} else None
    bodies = (Body(base, Inertial.zero()),) + tuple(Body(c, lumped[c]) for c in chain_bodies[1:])
    return replace(d, root=base, bodies=bodies, joints=tuple(path), gravity=g, tip_frames=tips, tool=tool,
                   workspace=d.workspace if tool is not None else None, known_zeros=d.known_zeros and not frozen,
                   chain=SubChain(base, tip, tuple(d.gravity) if d.chain is None else d.chain.source_gravity))
