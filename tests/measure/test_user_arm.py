"""The user's arm from held postures (issue 33, ``identify --arm``, ``plan --arm``,
``simulate --arm``): a simulated user (the plant: the description with the segments lumped into
their bodies, :func:`gravsym.derivation.arm.with_arm`, derived, not the arm regressor) is
recovered within its standard errors on the Moubarak exoskeleton (2 of 6 combinations
identifiable) and on ur5 (cuffs off the joint axes: all 6); exact data to 1e-9; the identified
``arm`` vector gives the true plant's torque at every posture; the standard errors are honest
over seeds; plans fix the combinations; refusals are one line, exit 2, nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from gravsym.cli import main
from gravsym.derivation import derive
from gravsym.derivation.arm import arm_torque, with_arm
from gravsym.derivation.base import random_configurations
from gravsym.derivation.numeric import compile_matrix
from gravsym.errors import DataError
from gravsym.io import load
from gravsym.io.arm import read_arm
from gravsym.measure.arm import arm_poses, arm_structure, identify_arm

ROOT = Path(__file__).resolve().parents[2]
EXO = ROOT / "robots" / "moubarak_exo_numeric.toml"
EXO_ARM = ROOT / "robots" / "moubarak_exo_arm.toml"

UR5_ARM = """
[arm]
table = "de_leva_1996"
sex = "female"
body_mass = 62.0

[segment.upper_arm]
link = "upper_arm_link"
origin = [0.05, 0.1, 0.02]
axis = [0, 0, 1]
length = 0.29

[segment.forearm]
link = "forearm_link"
origin = [0.0, 0.08, 0.03]
axis = [0.2, 0, 1]
length = 0.25

[segment.hand]
link = "wrist_2_link"
origin = [0.02, 0.0, 0.05]
axis = [0, 1, 0]
length = 0.08
"""

NO_LOAD_ARM = """
[arm]
table = "dempster_winter_2009"
body_mass = 70.0

[segment.upper_arm]
link = "shoulder_link"
origin = [0, 0, 0]
axis = [0, 0, 1]
length = 0.3
"""


def _user(arm):
    """A user ~15 % off the table: masses x1.15, CoM distances x0.9, lengths x1.05."""
    v = list(arm.parameters())
    for i in range(len(arm.segments)):
        v[3 * i] *= 1.15
        v[3 * i + 2] *= 1.05
        v[3 * i + 1] = 0.9 * arm.segments[i].com_fraction * v[3 * i + 2]
    return v


def _truth(arm, values, structure):
    """The true combinations, from the true vector: theta = [m, m d] per segment, typed here."""
    theta = []
    for i in range(len(arm.segments)):
        m, d = values[3 * i], values[3 * i + 1]
        theta += [m, m * d]
    return structure.K @ np.array(theta)


def _plant(d, arm, values):
    mt = derive(with_arm(d, arm, values, 1.0))
    f = compile_matrix(mt.definitions, mt.tau, mt.q)
    return lambda Q: f(np.asarray(Q, dtype=float))[..., 0]


@pytest.fixture(scope="module")
def exo():
    d = load(EXO)
    return d, derive(d), read_arm(EXO_ARM, d)


@pytest.fixture(scope="module")
def ur5(erd, tmp_path_factory):
    p = tmp_path_factory.mktemp("arm") / "ur5_arm.toml"
    p.write_text(UR5_ARM)
    d = load("ur5")
    return d, derive(d), read_arm(p, d)


@pytest.fixture(params=["exo", "ur5"])
def case(request):
    return request.getfixturevalue(request.param)


def test_combinations_of_the_exoskeleton(exo):
    """The shoulder axes meet at the shoulder centre, forearm and hand share a link and an axis:
    the first moments about the shoulder and about the elbow, 2 of 6."""
    _, m, arm = exo
    st = arm_structure(m, arm)
    assert st.expressions() == [
        "m_upper_arm*d_upper_arm + 0.3*m_forearm + 0.3*m_hand",
        "m_forearm*d_forearm + 0.27*m_hand + m_hand*d_hand",
    ]
    assert not st.identified().any()


def test_ur5_identifies_every_segment(ur5):
    _, m, arm = ur5
    st = arm_structure(m, arm)
    assert st.rank == 6 and st.identified().all()


def test_exact_data_and_the_arm_vector_torque(case):
    """Exact torques of the true plant: the combinations to 1e-9, and the identified arm vector's
    gravity_arm torque equals the plant's at random postures to 1e-9 N m (the torque depends on
    the combinations only, identifiable or not per segment)."""
    d, m, arm = case
    values = _user(arm)
    lengths = [values[3 * i + 2] for i in range(len(arm.segments))]
    plant = _plant(d, arm, values)
    P, fewest, st = arm_poses(m, arm, lengths=lengths, rng=np.random.default_rng(1))
    assert len(P) == fewest + 1
    est = identify_arm(m, arm, P, plant(P), lengths=lengths)
    truth = _truth(arm, values, st)
    assert np.max(np.abs(est.b - truth)) <= 1e-9 * max(1.0, np.max(np.abs(truth)))
    tau = sp.Matrix(m.tau) + sp.Matrix(arm_torque(m, arm, [sp.Float(v, 17) for v in est.arm]))
    f = compile_matrix(m.definitions, tau, m.q)
    Q = random_configurations(m, 50, np.random.default_rng(7))
    assert np.max(np.abs(f(Q)[..., 0] - plant(Q))) <= 1e-9
    if st.identified().all():  # ur5: the segments themselves
        assert np.max(np.abs(np.array(est.arm) - np.array(values))) <= 1e-8


def test_noisy_user_within_three_standard_errors(case):
    d, m, arm = case
    values = _user(arm)
    lengths = [values[3 * i + 2] for i in range(len(arm.segments))]
    plant = _plant(d, arm, values)
    P, _, st = arm_poses(m, arm, lengths=lengths, count=8, rng=np.random.default_rng(2))
    tau = plant(P) + np.random.default_rng(3).normal(0.0, 0.02, (len(P), m.dof))
    est = identify_arm(m, arm, P, tau, lengths=lengths)
    z = (est.b - _truth(arm, values, st)) / est.se
    assert np.all(np.abs(z) < 3), z
    assert np.all(est.se > 0)


def test_standard_errors_are_honest(exo, ur5):
    """Over 30 noise seeds at fixed poses, the z-scores of every combination have spread ~1."""
    for d, m, arm in (exo, ur5):
        values = _user(arm)
        lengths = [values[3 * i + 2] for i in range(len(arm.segments))]
        plant = _plant(d, arm, values)
        P, _, st = arm_poses(m, arm, lengths=lengths, count=10, rng=np.random.default_rng(4))
        tau0, truth = plant(P), _truth(arm, values, st)
        rng = np.random.default_rng(5)
        sigma = np.linspace(0.01, 0.04, m.dof)  # a noise level per joint
        Z = np.array([_z(m, arm, P, tau0 + rng.normal(0.0, sigma, tau0.shape), lengths, truth) for _ in range(30)])
        spread = float(np.sqrt(np.mean(Z**2)))
        assert 0.7 < spread < 1.35, (d.name, spread)


def _z(m, arm, P, tau, lengths, truth):
    est = identify_arm(m, arm, P, tau, lengths=lengths)
    return (est.b - truth) / est.se


def test_plan_fixes_the_combinations_and_refuses_one_pose(case):
    d, m, arm = case
    P, fewest, st = arm_poses(m, arm, rng=np.random.default_rng(0))
    assert len(P) == max(fewest + 1, 2)
    est = identify_arm(m, arm, P, _plant(d, arm, list(arm.parameters()))(P))
    assert est.rank == st.rank
    lo = np.array([-np.inf if j.lower is None else float(j.lower) for j in d.independent_joints])
    hi = np.array([np.inf if j.upper is None else float(j.upper) for j in d.independent_joints])
    assert np.all((P >= lo) & (P <= hi))
    with pytest.raises(DataError, match="1 pose: an arm plan needs at least 2"):
        arm_poses(m, arm, count=1, rng=np.random.default_rng(0))


def test_too_few_poses_and_symbolic_robot_refused(ur5):
    d, m, arm = ur5
    Q = random_configurations(m, 1, np.random.default_rng(0))
    with pytest.raises(DataError, match="1 pose determines only .* of the arm's 6 identifiable combinations"):
        identify_arm(m, arm, Q, np.zeros((1, m.dof)))
    ds = load(ROOT / "robots" / "moubarak_exo.toml")
    ms = derive(ds)
    with pytest.raises(DataError, match="the user's arm is identified with the robot's own parameters known"):
        identify_arm(ms, read_arm(EXO_ARM, ds), np.zeros((3, 4)), np.zeros((3, 4)))


def test_cli_scale_line_recovers_a_lighter_user(tmp_path, capsys):
    """simulate --arm-scale 0.85 at a plan's postures, identify: the one comparison line's scale
    is 0.85 within its standard error (3 SE); -o writes the arm vector, --json prints it."""
    plan, data, out = tmp_path / "plan.csv", tmp_path / "held.csv", tmp_path / "arm.json"
    assert main(["plan", str(EXO), "--arm", str(EXO_ARM), "--poses", "6", "-o", str(plan)]) == 0
    args = ["--arm", str(EXO_ARM), "--arm-scale", "0.85", "--postures", str(plan), "--friction", "0"]
    assert main(["simulate", str(EXO), *args, "--noise", "0.02", "-o", str(data), "--seed", "3"]) == 0
    assert "with the user's arm resting (support 1): moubarak_exo_arm.toml" in data.read_text()
    capsys.readouterr()
    assert main(["identify", str(EXO), str(data), "--arm", str(EXO_ARM), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    line = next(ln for ln in text.splitlines() if ln.startswith("against de Leva (1996)"))
    assert "male, 75 kg, lengths 0.3/0.27/0.09 m: the identified arm's torque is" in line
    doc = json.loads(out.read_text())
    s, se = doc["table"]["scale"], doc["table"]["scale_std_err"]
    assert abs(s - 0.85) < 3 * se and se < 0.01
    assert len(doc["arm"]) == 9 and doc["arm_c"].startswith("double arm[9] = {")
    assert [c["name"] for c in doc["combinations"]][0] == "m_upper_arm*d_upper_arm + 0.3*m_forearm + 0.3*m_hand"
    assert main(["identify", str(EXO), str(data), "--arm", str(EXO_ARM), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["arm"] == doc["arm"]


def test_cli_refusals_write_nothing(ur5, tmp_path, capsys):
    d, m, arm = ur5
    arm_file = Path(arm.source)
    one = tmp_path / "one.csv"
    assert main(["simulate", "ur5", "--arm", str(arm_file), "--count", "1", "-o", str(one)]) == 0
    no_load = tmp_path / "no_load.toml"
    no_load.write_text(NO_LOAD_ARM)
    out = tmp_path / "out.json"
    cases = [
        (["identify", "ur5", str(one), "--arm", str(arm_file)], "1 pose determines only"),
        (["identify", "ur5", str(one), "--arm", str(no_load)], "loads no joint of 'ur5' in any posture"),
        (["identify", "ur5", str(one), "--arm", str(arm_file), "--payload", "tool0"], "not both"),
        (["identify", "ur5", str(one), "--arm", str(arm_file), "--arm-scale", "0.9"], "--arm-scale"),
        (["identify", "ur5", str(one), "--arm-values", "1,0.1,0.3"], "give the arm file with --arm FILE"),
        (["plan", "ur5", "--arm", str(no_load)], "loads no joint"),
        (["plan", "ur5", "--arm", str(arm_file), "--payload", "tool0"], "not both"),
    ]
    for argv, message in cases:
        capsys.readouterr()
        assert main([*argv, "-o", str(out)]) == 2, argv
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err, (argv, err)
        assert not out.exists()
    with pytest.raises(SystemExit) as exc:  # --poses 1: refused by the option itself
        main(["plan", "ur5", "--arm", str(arm_file), "--poses", "1", "-o", str(out)])
    assert exc.value.code == 2 and not out.exists()
