"""The Moubarak exoskeleton with the user's arm resting in it (issue 33, scope 5): the paper's
remark that the eight measurements can be made with the arm in the device, and the
compensation then holds the device and the arm together.

The arm (``robots/moubarak_exo_arm.toml``) is point masses on the links ``upper_arm`` and
``forearm`` (:func:`gravsym.derivation.arm.with_arm`): for gravity it changes those links' mass
parameters and nothing else, and eqs. (4)-(11) with (3) hold for every value of them. Checked
here exactly (SymPy, every mass parameter a symbol, the arm's numbers exact), numerically on
the numeric variant (the calibrated base parameters equal those of the description with the
arm lumped in, and the calibrated torque is ``tau_g + tau_arm``, the arm torque from the payload
regressors: an independent path), and the other way round: a calibration without the arm plus
the generated ``gravity_arm`` at full support gives the same torque."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import gravsym
from gravsym.derivation.arm import arm_torque, with_arm
from gravsym.derivation.numeric import compile_matrix
from gravsym.io.arm import read_arm
from gravsym.measure.plan import MOUBARAK_PLAN, calibrate, measurement_form


ROOT = Path(__file__).resolve().parents[2]
EXO = ROOT / "robots" / "moubarak_exo.toml"
EXO_NUM = ROOT / "robots" / "moubarak_exo_numeric.toml"
EXO_ARM = ROOT / "robots" / "moubarak_exo_arm.toml"
USER = (1.82, 0.171, 0.29, 1.05, 0.118, 0.26, 0.41, 0.068, 0.085)
"""A user who is not the table's: mass, CoM distance, length per segment (kg, m, m)."""


def _zero(e) -> bool:
    return sp.simplify(sp.expand(sp.expand_trig(e))) == 0


def _measured(model, plan) -> np.ndarray:
    """C1..C8 of ``model`` (the device with the arm lumped in): its torque on each plan row's joint."""
    f = compile_matrix(model.definitions, model.tau, model.q)
    return np.array([float(f(np.array([float(v) for v in r.posture], float))[r.joint, 0]) for r in plan])


def test_eight_measurements_with_the_arm_resting_are_exact_symbolically():
    """Every mass parameter of the device a symbol, the user's arm exact numbers: the paper's
    measurement form applied to the eight torques measured with the arm resting is the gravity
    term of device and arm, identically in q and in the device's parameters."""
    d = gravsym.load(EXO)
    arm = read_arm(EXO_ARM, d)
    plain = gravsym.derive(d)
    loaded = gravsym.derive(with_arm(d, arm, USER), base=False)
    W = measurement_form(plain, MOUBARAK_PLAN)  # the plan's W(q): the device's structure only
    tau = loaded.tau_expanded()
    C = [tau[r.joint].xreplace(dict(zip(loaded.q, r.posture))) for r in MOUBARAK_PLAN]
    got = W * sp.Matrix(C)
    assert [_zero(e) for e in got - tau] == [True] * 4
    # not vacuous: the arm changes the measured torques, and the device's own gravity is not it
    C0 = [plain.tau_expanded()[r.joint].xreplace(dict(zip(plain.q, r.posture))) for r in MOUBARAK_PLAN]
    assert any(not _zero(a - b) for a, b in zip(C, C0))
    assert not all(_zero(e) for e in W * sp.Matrix(C0) - tau)


@pytest.fixture(scope="module")
def numeric():
    d = gravsym.load(EXO_NUM)
    arm = read_arm(EXO_ARM, d)
    return d, arm, gravsym.derive(d)


def test_calibrated_with_the_arm_is_device_plus_arm(numeric):
    d, arm, m = numeric
    loaded = gravsym.derive(with_arm(d, arm, USER))
    beta, _, res = calibrate(m, MOUBARAK_PLAN, _measured(loaded, MOUBARAK_PLAN))
    assert np.abs(res).max() < 1e-12  # eight measurements, eight base parameters: exact
    want = np.array([float(b) for b in loaded.base.beta])
    assert np.allclose(beta, want, rtol=1e-12, atol=1e-12)
    # the calibrated torque at random postures: the device's own plus the arm's (payload regressors)
    Q = np.random.default_rng(3).uniform(-np.pi, np.pi, (50, 4))
    Yb = compile_matrix(m.definitions, m.Yb, m.q)(Q)
    tau_cal = Yb @ beta
    tau_dev = compile_matrix(m.definitions, m.tau, m.q)(Q)[..., 0]
    tau_arm = compile_matrix(m.definitions, sp.Matrix(arm_torque(m, arm, USER)), m.q)(Q)[..., 0]
    assert np.abs(tau_arm).max() > 1.0  # the arm matters (N m)
    assert np.abs(tau_cal - (tau_dev + tau_arm)).max() < 1e-10


def test_calibrated_without_the_arm_plus_the_arm_function(numeric, tmp_path):
    """The other way: calibrate the device alone, and the generated gravity_arm at s = 1 for the
    user adds the arm: the same torque as the calibration made with the arm resting."""
    import importlib.util

    from gravsym.codegen.numpy import numpy_module
    from gravsym.measure.identify import with_base_values

    d, arm, m = numeric
    beta0, _, _ = calibrate(m, MOUBARAK_PLAN, _measured(m, MOUBARAK_PLAN))  # the device alone
    files = numpy_module(with_base_values(m, beta0), prefix="exo", arm=arm)
    name, text = next((k, v) for k, v in files.items() if k.endswith(".py"))
    py = tmp_path / name
    py.write_text(text)
    spec = importlib.util.spec_from_file_location("exo_arm_mod", py)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    Q = np.random.default_rng(4).uniform(-np.pi, np.pi, (50, 4))
    got = np.asarray(mod.gravity_arm(Q, np.array(USER), 1.0))
    loaded = gravsym.derive(with_arm(d, arm, USER))
    want = compile_matrix(loaded.definitions, loaded.tau, loaded.q)(Q)[..., 0]
    assert np.abs(got - want).max() < 1e-10
