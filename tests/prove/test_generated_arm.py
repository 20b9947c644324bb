"""``verify --generated`` on code built with ``--arm`` (issue 33): ``gravity_arm`` of the C
header, the NumPy module (batched, single calls, its dispatch), the scalar module and the
compiled extension against Pinocchio with each segment appended as a point-mass body, from the
geometry the files record (``ARM_ORIGINS``, ``ARM_AXES``, ``ARM_FOLLOWS``); a tampered arm
function fails; and the model-derived ``TAU_MAX`` with an arm holds a heavy user's arm."""

from __future__ import annotations

import importlib.util
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

import gravsym
from gravsym.cli import main

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None, reason="no C compiler")

ROOT = Path(__file__).resolve().parents[2]
EXO = ROOT / "robots" / "moubarak_exo_numeric.toml"
EXO_ARM = ROOT / "robots" / "moubarak_exo_arm.toml"

UR5_ARM = """[arm]
table = "dempster_winter_2009"
body_mass = 80

[segment.upper_arm]
link = "upper_arm_link"
origin = [0, 0, 0]
axis = [0, 0, 1]
length = 0.3

[segment.forearm]
link = "forearm_link"
origin = [0, 0, 0.01]
axis = [0, 0.2, 1]
length = 0.27

[segment.hand]
link = "tool0"
origin = [0, 0, 0.02]
axis = [0, 0, 1]
length = 0.09
"""

ARM_ROW = re.compile(r"^(\S+) gravity_arm( single calls)? \(.*segments, random users, s in \[0, 1\]\).*\b(PASS|FAIL)\b")


def _export(out: Path, robot: str, arm: Path) -> None:
    assert main(["export-c", robot, "--arm", str(arm), "-o", str(out)]) == 0
    assert main(["export-numpy", robot, "--arm", str(arm), "-o", str(out)]) == 0


def _verify(capsys, robot: str, out: Path) -> tuple[int, list[tuple[str, str]], str]:
    capsys.readouterr()
    rc = main(["verify", robot, "--generated", str(out), "--samples", "40", "--identities", "none"])
    table = capsys.readouterr().out
    rows = [(m.group(1) + (m.group(2) or ""), m.group(3)) for line in table.splitlines() if (m := ARM_ROW.match(line))]
    return rc, rows, table


@pytest.fixture(scope="module")
def exo_out(tmp_path_factory):
    """The exoskeleton's header, NumPy module, scalar module and compiled extension, --arm."""
    out = tmp_path_factory.mktemp("exo_arm")
    mp = pytest.MonkeyPatch()
    mp.delenv("GRAVSYM_NO_COMPILE", raising=False)  # the extension too
    try:
        _export(out, str(EXO), EXO_ARM)
    finally:
        mp.undo()
    return out


def test_exo_arm_functions_pass(exo_out, capsys):
    rc, rows, table = _verify(capsys, str(EXO), exo_out)
    assert rc == 0, table
    names = {name for name, _ in rows}
    p = "moubarak_exo_numeric_gravity"
    assert {f"{p}.h", f"{p}.py", f"{p}.py single calls", f"{p}_scalar.py"} <= names, table
    if list(exo_out.glob(f"{p}_ext*")):  # built where Python's headers are
        assert any(n.startswith(f"{p}_ext") for n in names), table
        assert re.search(r"single calls via .*gravity_arm identical to", table), table
    assert all(v == "PASS" for _, v in rows)


def test_exo_tampered_arm_function_fails(exo_out, tmp_path, capsys):
    """A number changed in the header's gravity_arm body (the upper arm's shoulder offset 0.3)
    and in the NumPy module's: those rows fail, verify exits 1, the others still pass."""
    bad = tmp_path / "bad"
    shutil.copytree(exo_out, bad)
    h = bad / "moubarak_exo_numeric_gravity.h"
    text = h.read_text()
    body = text[text.index("moubarak_exo_numeric_gravity_arm(const") :]
    body = body[: body.index("\n}\n")]
    shoulder = re.findall(r"\(?0\.3\)?\*arm\[0\]", body)  # 0.3*arm[0] or (0.3)*arm[0], as the printer orders it
    assert len(shoulder) == 1, body
    h.write_text(text.replace(body, body.replace(shoulder[0], shoulder[0].replace("0.3", "0.31"))))
    py = bad / "moubarak_exo_numeric_gravity.py"
    src = py.read_text()
    assert src.count("0.3*arm[..., 0]") == 1, "the NumPy module's gravity_arm prints arm[..., 0]"
    py.write_text(src.replace("0.3*arm[..., 0]", "0.31*arm[..., 0]"))
    rc, rows, table = _verify(capsys, str(EXO), bad)
    assert rc == 1
    verdict = dict(rows)
    p = "moubarak_exo_numeric_gravity"
    assert verdict[f"{p}.h"] == "FAIL" and verdict[f"{p}.py"] == "FAIL", table
    assert verdict[f"{p}_scalar.py"] == "PASS", table
    assert "overall: FAIL" in table


def test_ur5_arm_functions_pass(erd, tmp_path, capsys):
    """ur5: cuffs on the upper arm and forearm links (the forearm's axis skewed), the hand on
    the fixed frame tool0 (rotated from wrist_3_link); a float header too."""
    arm = tmp_path / "ur5_arm.toml"
    arm.write_text(UR5_ARM)
    out = tmp_path / "out"
    _export(out, "ur5", arm)
    assert main(["export-c", "ur5", "--arm", str(arm), "-o", str(out), "--real", "float", "--prefix", "uf"]) == 0
    rc, rows, table = _verify(capsys, "ur5", out)
    assert rc == 0, table
    names = {name for name, _ in rows}
    assert {"ur5_gravity.h", "uf_gravity.h", "ur5_gravity.py", "ur5_gravity_scalar.py"} <= names, table
    assert re.search(r"uf_gravity.h gravity_arm \(float;", table)


def test_header_without_geometry_is_one_line(exo_out, tmp_path, capsys):
    """A header with gravity_arm but no <P>_ARM_ORIGINS (an older gravsym) is not verified."""
    old = tmp_path / "old"
    old.mkdir()
    h = exo_out / "moubarak_exo_numeric_gravity.h"
    text = re.sub(r"^#define MOUBARAK_EXO_NUMERIC_ARM_ORIGINS .*\n", "", h.read_text(), flags=re.M)
    (old / h.name).write_text(text)
    capsys.readouterr()
    assert main(["verify", str(EXO), "--generated", str(old), "--samples", "5", "--identities", "none"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no MOUBARAK_EXO_NUMERIC_ARM_ORIGINS" in err and "regenerate it" in err


# -- TAU_MAX with the arm -----------------------------------------------------------------------


def _module(path: Path):
    spec = importlib.util.spec_from_file_location(f"_t_arm_{path.stem}_{path.parent.name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_tau_max_holds_a_heavy_users_arm(exo_out, tmp_path):
    """The checked arm call at full support for a user of 1.4 x the nominal's segment masses
    clamps no torque at random postures within the limits; the bound without --arm would
    (the check can fail), and TAU_MAX without --arm is the committed golden file's."""
    from gravsym.derivation.base import random_configurations
    from gravsym.io.arm import read_arm

    mod = _module(exo_out / "moubarak_exo_numeric_gravity.py")
    golden = _module(ROOT / "generated" / "moubarak_exo_numeric" / "moubarak_exo_numeric_gravity.py")
    assert "x the nominal's segment masses" in (exo_out / "moubarak_exo_numeric_gravity.h").read_text()
    h = (exo_out / "moubarak_exo_numeric_gravity.h").read_text()
    c_tau = re.search(r"#define MOUBARAK_EXO_NUMERIC_TAU_MAX \{([^}]*)\}", h).group(1)
    assert tuple(float(v) for v in c_tau.split(",")) == mod.TAU_MAX
    d = gravsym.load(str(EXO))
    x = np.array(read_arm(EXO_ARM, d).user(scale=1.4))
    model = gravsym.derive(d)
    Q = random_configurations(model, 4000, np.random.default_rng(5), within_limits=True)
    _, st = mod.gravity_arm_checked(Q, x, 1.0, policy="clamp")
    assert not np.any(st & mod.FAULT_CLAMPED), int(np.sum((st & mod.FAULT_CLAMPED) != 0))
    tau = mod.gravity_arm(Q, x, 1.0)
    assert np.all(np.abs(tau) <= np.array(mod.TAU_MAX))
    # the robot-alone bound (without --arm: the golden file's, unchanged) clamps this user
    assert np.any(np.abs(tau) > np.array(golden.TAU_MAX))
    out = tmp_path / "plain"
    assert main(["export-numpy", str(EXO), "-o", str(out)]) == 0
    assert _module(out / "moubarak_exo_numeric_gravity.py").TAU_MAX == golden.TAU_MAX
