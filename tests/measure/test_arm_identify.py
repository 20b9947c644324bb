"""Identification of an arm from random configurations (``simulate --count``): joints that
carry no gravity are flagged instead of a meaningless R^2, the statistics name the joints, the
plot is model against measured; the estimates against the description's own values (the
known answer), the flags against Pinocchio's gravity on those joints."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

import gravsym
from gravsym.cli import main


def _png_size(path):
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


@pytest.fixture(scope="module")
def ur5_run(tmp_path_factory, erd):
    d = tmp_path_factory.mktemp("ur5")
    assert main(["simulate", "ur5", "-o", str(d / "data.csv"), "--count", "400"]) == 0
    return d


def test_flags_and_joint_names(ur5_run, capsys):
    capsys.readouterr()
    assert main(["identify", "ur5", str(ur5_run / "data.csv"), "--plot", str(ur5_run / "fit.png")]) == 0
    out = capsys.readouterr().out
    lines = {ln.split(":")[0].strip(): ln for ln in out.splitlines() if ln.startswith("  tau")}
    assert "its Y_b row is zero" in lines["tau1 (shoulder_pan_joint)"]
    assert "no gravity signal above the noise" in lines["tau5 (wrist_2_joint)"]
    assert "no gravity signal above the noise" in lines["tau6 (wrist_3_joint)"]
    for k in ("tau2 (shoulder_lift_joint)", "tau3 (elbow_joint)"):
        r2 = float(lines[k].split("R^2 ")[1])
        assert r2 > 0.9999
    assert "R^2 -" not in out
    # a grid of panels (model against measured), not one strip per joint along the point index
    w, h = _png_size(ur5_run / "fit.png")
    assert w > h


def test_flags_agree_with_pinocchio(ur5_run):
    """tau1 of ur5 is flagged structurally; Pinocchio says its gravity torque is zero at every
    sampled configuration, and tau2's is not."""
    import pinocchio as pin

    from gravsym.io import resolve

    pm = pin.buildModelFromUrdf(str(resolve("ur5")))
    data = pm.createData()
    Q = np.random.default_rng(0).uniform(-3, 3, (50, pm.nq))
    g = np.array([pin.computeGeneralizedGravity(pm, data, q) for q in Q])
    assert np.abs(g[:, 0]).max() < 1e-12 and np.abs(g[:, 1]).max() > 1


def test_json_flags_and_estimates(ur5_run, capsys):
    capsys.readouterr()
    assert main(["identify", "ur5", str(ur5_run / "data.csv"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["joint_names"][0] == "shoulder_pan_joint"
    assert doc["r2_per_joint"][0] is None and doc["flags_per_joint"][0]
    assert doc["r2_per_joint"][1] > 0.9999 and doc["flags_per_joint"][1] is None
    # the estimates recover the description's own base parameters within 4 standard errors
    z = [row["z"] for row in doc["base_parameters"]]
    assert max(z) < 4


def test_noise_flag_is_scale_free():
    """The noise flag compares two torques of one joint: scaling every torque by 1000 (N m to
    mN m) flags the same joints."""
    from gravsym.derivation import derive
    from gravsym.measure.identify import identify
    from gravsym.measure.simulate import simulate

    m = derive(gravsym.load("elbow3"))
    sim = simulate(m, np.random.default_rng(0), count=200, noise=0.02)
    a = identify(m, sim.Q, sim.tau)
    b = identify(m, sim.Q, 1000 * sim.tau)
    assert [bool(f) for f in a.flags] == [bool(f) for f in b.flags]
    assert a.flags[0] and "Y_b row is zero" in a.flags[0]  # elbow3's first axis is vertical
    assert not a.flags[1] and not a.flags[2]


def test_subchain_identification(tmp_path, erd, capsys):
    """baxter's left arm alone (a robot with a head and two arms): names in chain order."""
    assert main(["simulate", "baxter", "--tip", "left_wrist", "-o", str(tmp_path / "d.csv"), "--count", "300"]) == 0
    capsys.readouterr()
    assert main(["identify", "baxter", "--tip", "left_wrist", str(tmp_path / "d.csv")]) == 0
    out = capsys.readouterr().out
    assert "tau1 (left_s0)" in out and "tau7 (left_w2)" in out
    assert "tau2 (left_s1): rms" in out and "R^2 0.99" in out.split("tau2 (left_s1)")[1].splitlines()[0]
