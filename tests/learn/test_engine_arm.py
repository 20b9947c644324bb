"""``validate --engine mujoco --arm FILE --support S`` (issue 33): the user's arm rests in the
plant, the compensator adds s times the table's arm torque. With 100 % support and the table's
user every posture holds; with 0 % the arm's weight alone makes them sink (the same run with a
massless arm holds); a user 15 % heavier than the table lies in between."""

from __future__ import annotations

import re

import numpy as np
import pytest

import gravsym
from gravsym.cli import main
from gravsym.experiments import engine

pytest.importorskip("mujoco")

ROBOT, ARM = "robots/moubarak_exo_numeric.toml", "robots/moubarak_exo_arm.toml"
SHORT = ["--engine", "mujoco", "--postures", "4", "--hold", "0.2", "--duration", "0.6"]
MASSLESS = "0,0.1,0.3,0,0.1,0.27,0,0.05,0.09"  # the table's geometry, no mass: the plant without the arm


def held(text: str) -> dict[float, int]:
    """``{support level: held count}`` from validate's ``support S: held K of M`` lines."""
    return {float(s): int(k) for s, k in re.findall(r"^support ([0-9.e+-]+): held (\d+) of \d+", text, re.M)}


def drift(text: str) -> dict[float, float]:
    return {
        float(s): float(v) for s, v in re.findall(r"^support ([0-9.e+-]+): .*tip drift ([0-9.e+-]+) mm", text, re.M)
    }


def test_support_levels_hold_sink_and_a_heavier_user(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["validate", ROBOT, *SHORT, "--arm", ARM, "-o", str(out)]) == 0  # the highest level held: exit 0
    text = capsys.readouterr().out
    assert held(text) == {0.0: 0, 0.5: 0, 1.0: 4}, text  # 100 %: holds; 0 %, 50 %: the arm's weight sinks it
    assert "plant's arm: the table's user (the file's nominal user), arm 3.705 kg" in text
    assert "compensator's arm: s x the table's arm for the file's nominal user (75 kg body mass, arm 3.705 kg" in text
    assert "through the header's gs_gravity_arm" in text and "with the user's arm resting in it" in text
    rows = (out / "engine_drift.csv").read_text().splitlines()[1:]
    labels = sorted({r.split(",")[0] for r in rows})  # one model per level, the CSV's column free of commas
    assert labels == [f"nominal ({ROBOT}) header; support {s}" for s in ("0", "0.5", "1")] and len(rows) == 12

    # the same run with a massless arm in the plant holds at 0 %: the arm alone made it sink
    assert main(["validate", ROBOT, *SHORT, "--arm", ARM, "--arm-values", MASSLESS, "--support", "0,1"]) == 1
    text = capsys.readouterr().out
    assert held(text) == {0.0: 4, 1.0: 0}, text  # and 100 % of an arm that is not there lifts it away
    assert "the --arm-values user (upper_arm 0 kg, forearm 0 kg, hand 0 kg), arm 0 kg" in text

    # the true user's segments 15 % heavier than the table's estimate: the count is printed, between
    rc = main(["validate", ROBOT, *SHORT, "--arm", ARM, "--arm-scale", "1.15", "--support", "0,0.5,1"])
    text = capsys.readouterr().out
    counts, drifts = held(text), drift(text)
    assert counts[0.0] <= counts[1.0] < 4 and rc == 1, text  # the table's estimate misses part of it
    assert drifts[0.0] > drifts[0.5] > drifts[1.0], text  # more support, less sink
    assert "the table's user x 1.15 in every segment mass (--arm-scale), arm 4.261 kg" in text


def test_numpy_form_and_payload_beside_the_arm(capsys):
    args = ["validate", ROBOT, *SHORT, "--arm", ARM, "--support", "1"]
    assert main([*args, "--torque", "numpy", "--payload", "forearm", "--payload-mass", "0.5"]) == 0
    text = capsys.readouterr().out
    assert held(text) == {1.0: 4} and "through arm_torque compiled for NumPy" in text
    assert "carrying 0.5 kg at forearm, with the user's arm resting in it" in text


def test_header_arm_torque_is_the_lumped_plants():
    """The header's gs_gravity_arm (and the NumPy arm torque) equal the gravity of the
    description with s times the arm lumped in (with_arm), at every level; s = 0 is gravity."""
    from gravsym.derivation.arm import with_arm
    from gravsym.io.arm import read_arm

    d = gravsym.load(ROBOT)
    model = gravsym.derive(d)
    arm = read_arm(ARM, d)
    v = arm.user(scale=1.3)
    Q = np.random.default_rng(5).uniform(-2, 2, (6, 4))
    h = engine.header_arm_torque(model, arm, v, 0.0)
    n = engine.arm_torque_numpy(engine.numpy_torque(model), model, arm, v, 0.0)
    assert np.abs(h(Q) - engine.header_torque(model)(Q)).max() <= 1e-12 * np.abs(h(Q)).max()
    for s in (0.25, 1.0):
        ref = engine.numpy_torque(gravsym.derive(with_arm(d, arm, v, s)))(Q)
        for f in (h.at(s), n.at(s)):
            assert np.abs(f(Q) - ref).max() <= 1e-12 * np.abs(ref).max()
    f32 = engine.header_arm_torque(model, arm, v, 0.5, real="float")(Q)
    assert np.abs(f32 - h.at(0.5)(Q)).max() <= 1e-5 * np.abs(f32).max()
    with pytest.raises(gravsym.errors.EngineError, match="9 numbers"):
        engine.header_arm_torque(model, arm, v[:3], 1.0)


@pytest.mark.parametrize(
    "bad, what",
    [
        (["--support", "0.5"], "--support: the arm weight support level: give the user's arm with --arm FILE"),
        (["--arm-scale", "1.1"], "--arm-scale: describes the user's arm: give the arm file with --arm FILE"),
        (["--arm", ARM, "--support", "1.5"], "support level 1.5 is outside [0, 1]"),
        (["--arm", ARM, "--support=-0.1"], "support level -0.1 is outside [0, 1]"),
        (["--arm", ARM, "--support", "0.5,.5"], "a support level given twice"),
        (["--arm", ARM, "--support", "half"], "expected support levels"),
        (["--arm", ARM, "--fault", "nan"], "--arm: not with --fault"),
        (["--arm", ARM, "--torque", "none"], "none with --arm: no compensator"),
        (["--arm", ARM, "--arm-values", "1,2"], "9 numbers"),
        (
            ["--arm-estimate", "user.json"],
            "--arm-estimate: an identified arm: give the user's arm file with --arm FILE",
        ),
        (["--arm", ARM, "--arm-estimate", "missing.json"], "missing.json: no such file"),
    ],
)
def test_arm_options_refused(bad, what, tmp_path, capsys):
    try:
        rc = main(["validate", ROBOT, *SHORT, *bad, "-o", str(tmp_path / "x")])
    except SystemExit as exc:  # argparse's own check of --support: the same one line
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2 and what in err and err.count("\n") == 1 and err.startswith("gravsym: error:"), err
    assert not (tmp_path / "x").exists()


def test_arm_is_an_engine_option_only(capsys):
    assert main(["validate", ROBOT, "--arm", ARM]) == 2
    assert "--arm: an option of --engine mujoco only" in capsys.readouterr().err


def test_the_arm_loop_plan_measure_identify_hold(tmp_path, capsys):
    """The whole loop for a user 15 % heavier than the table: plan the postures, measure them
    with the arm resting (simulate: the plant with the segments in its bodies), identify the
    arm, and hold that user at full support with the identified arm, where the table's fails.
    The identified masses are not the user's (2 of 6 combinations are identifiable on this
    device), yet the torque is: the run holds."""
    import json

    plan, data, est = tmp_path / "plan.csv", tmp_path / "held.csv", tmp_path / "user.json"
    assert main(["plan", ROBOT, "--arm", ARM, "--poses", "4", "-o", str(plan)]) == 0
    common = ["--arm", ARM, "--arm-scale", "1.15"]
    assert main(["simulate", ROBOT, *common, "--postures", str(plan), "--noise", "0.01", "-o", str(data)]) == 0
    assert main(["identify", ROBOT, str(data), "--arm", ARM, "-o", str(est)]) == 0
    capsys.readouterr()
    run = ["validate", ROBOT, *SHORT, *common, "--support", "1"]
    assert main([*run, "--arm-estimate", str(est)]) == 0
    text = capsys.readouterr().out
    assert held(text) == {1.0: 4}, text
    assert "compensator's arm: s x the identified arm of user.json" in text
    assert main(run) == 1  # the table's arm for the same user: not every posture holds
    assert held(capsys.readouterr().out)[1.0] < 4
    # an estimate for another arm is refused by name
    doc = json.loads(est.read_text())
    doc["segments"] = doc["segments"][:2]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    assert main([*run, "--arm-estimate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.json: segments: upper_arm, forearm; the arm file" in err and err.count("\n") == 1
