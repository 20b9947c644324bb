"""Sub-chains (``--base LINK --tip LINK``) against Pinocchio's reduced model: the whole URDF
parsed by Pinocchio, every joint off the chain locked at zero (``buildReducedModel`` merges
their bodies), its gravity the URDF's; and, exactly, against gravsym's own model of the whole
tree with the frozen joints at zero."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import gravsym
from gravsym.cli import main
from gravsym.derivation import derive
from gravsym.derivation.subchain import subchain
from gravsym.prove.pinocchio import compare_pinocchio


def _passes(model, samples=30):
    checks = compare_pinocchio(model, samples=samples)
    assert checks and all(c.passed for c in checks), [(c.name, c.max_abs) for c in checks]
    return checks


# two example-robot-data robots with several branches (baxter: head + two arms + grippers;
# tiago: wheels, head, arm, a 20-joint hand), and panda's fingers hanging off link 7
CASES = [
    ("baxter", dict(tip="left_wrist"), ("left_s0", "left_s1", "left_e0", "left_e1", "left_w0", "left_w1", "left_w2")),
    ("baxter", dict(base="left_upper_shoulder", tip="left_lower_forearm"), ("left_s1", "left_e0", "left_e1", "left_w0", "left_w1")),
    ("tiago", dict(base="torso_lift_link", tip="arm_7_link"), tuple(f"arm_{k}_joint" for k in range(1, 8))),
    ("tiago", dict(base="arm_2_link", tip="arm_7_link"), tuple(f"arm_{k}_joint" for k in range(3, 8))),  # tilted base
    ("panda", dict(base="panda_link2", tip="panda_link7"), tuple(f"panda_joint{k}" for k in range(3, 8))),
]


@pytest.mark.parametrize("robot, kw, joints", CASES, ids=[f"{r}-{kw.get('base', 'root')}-{kw['tip']}" for r, kw, _ in CASES])
def test_subchain_matches_pinocchio_reduced_model(erd, robot, kw, joints):
    d = subchain(gravsym.load(robot), **kw)
    assert d.joint_names == joints  # the chain's order, base to tip
    assert (d.chain.base, d.chain.tip) == (kw.get("base", d.root), kw["tip"])
    _passes(derive(d))


def test_tilted_base_rotates_gravity(erd):
    # arm_2_link's frame at zero has the world's z along its -y: gravity (0, -9.81, 0) there
    d = subchain(gravsym.load("tiago"), base="arm_2_link", tip="arm_7_link")
    assert d.gravity == (0, sp.Rational(-981, 100), 0)
    # the reference can tell: the source's gravity left unrotated fails against it
    from dataclasses import replace

    checks = compare_pinocchio(derive(replace(d, gravity=(0, 0, sp.Rational(-981, 100)))), samples=5)
    assert not checks[0].passed


def test_subchain_equals_whole_tree_with_frozen_joints(erd):
    """panda to link 7: the fingers lumped in; gravsym's model of the whole robot with the
    finger at zero gives the same torques on joints 1..7 (a second route: no lumping)."""
    from gravsym.derivation.numeric import compile_matrix

    full = derive(gravsym.load("panda"), base=False)
    sub = derive(subchain(gravsym.load("panda"), tip="panda_link7"), base=False)
    Q = np.random.default_rng(3).uniform(-2.5, 2.5, (20, 7))
    fa = compile_matrix(full.definitions, full.tau, full.q, [])
    fb = compile_matrix(sub.definitions, sub.tau, sub.q, [])
    ta = fa(np.hstack([Q, np.zeros((20, 1))]), [])[..., 0][:, :7]
    tb = fb(Q, [])[..., 0]
    assert np.abs(ta).max() > 1
    np.testing.assert_allclose(tb, ta, rtol=0, atol=1e-12 * np.abs(ta).max())


def test_whole_chain_is_the_robot(erd):
    """ur5 has one branch: root to its last link is the robot itself, same joints, same torques."""
    d = gravsym.load("ur5")
    s = subchain(d, tip=d.joints[-1].child)
    assert s.joint_names == d.joint_names and s.gravity == d.gravity
    assert [b.inertial for b in s.moving_bodies] == [b.inertial for b in d.moving_bodies]


def test_bundled_robot_subchain(erd):
    d = subchain(gravsym.load("elbow3"), base=gravsym.load("elbow3").joints[0].child)
    assert d.dof == 2
    _passes(derive(d))


@pytest.mark.parametrize("argv, message", [
    (["--tip", "left_s0"], "is a joint: give a body (link), e.g. its child 'left_upper_shoulder'"),
    (["--tip", "head", "--base", "left_wrist"], "--tip 'head' is not below --base 'left_wrist'"),
    (["--base", "left_upper_elbow"], "2 leaf bodies below 'left_upper_elbow', name one of them: l_gripper_l_finger, l_gripper_r_finger"),
    (["--tip", "nosuch"], "--tip 'nosuch': not a body of 'baxter'"),
    (["--tip", "base"], "no joint between them"),
])
def test_subchain_errors_one_line(erd, capsys, argv, message):
    assert main(["info", "baxter", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and err.startswith("gravsym: error: ")


def test_closed_chain_refused(capsys):
    assert main(["info", "homerehab", "--tip", "x"]) == 2
    assert "sub-chains of closed chains are not supported" in capsys.readouterr().err


def test_info_prints_chain_order(erd, capsys):
    assert main(["info", "baxter", "--tip", "left_wrist"]) == 0
    out = capsys.readouterr().out
    assert "sub-chain: base -> left_wrist" in out
    lines = [ln.split() for ln in out.splitlines() if ln.strip().startswith("q")]
    assert [ln[1] for ln in lines] == ["left_s0", "left_s1", "left_e0", "left_e1", "left_w0", "left_w1", "left_w2"]
    assert [ln[0] for ln in lines] == [f"q{k}" for k in range(1, 8)]


def test_gravity_then_subchain_matches_pinocchio(erd):
    """``--gravity`` (the root's frame) and ``--base/--tip`` together, as the CLI applies them:
    gravity replaced first, then rotated into the chain's base. Pinocchio's reference is the
    whole URDF with that vector as ``model.gravity`` in the root frame, the other joints locked;
    the vector used unrotated in the base frame fails against it."""
    import argparse
    from dataclasses import replace

    from gravsym.cli.common import gravity_vector, load

    args = argparse.Namespace(robot="tiago", fix_base=False, allow_massless=False, symbolic=False,
                              gravity=gravity_vector("3,-4,-8.5"), mount=None, base="arm_2_link", tip="arm_7_link")
    d = load(args)
    assert d.chain.source_gravity == (3, -4, sp.Rational(-17, 2))
    assert d.gravity != d.chain.source_gravity  # rotated into arm_2_link's frame
    _passes(derive(d))
    checks = compare_pinocchio(derive(replace(d, gravity=d.chain.source_gravity)), samples=5)
    assert not checks[0].passed
