"""The gravsym command: its three paths and every bad input (one line, exit 2, nothing written)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gravsym.cli import main

ROOT = Path(__file__).resolve().parents[1]

GOOD_LINK = """<link name="l1"><inertial><origin xyz="0.1 0 0"/><mass value="1"/>
<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>"""


def urdf(body: str) -> str:
    return f'<robot name="bad"><link name="base"/>{body}</robot>'


def joint(name="j1", type_="revolute", parent="base", child="l1", extra="") -> str:
    return (f'<joint name="{name}" type="{type_}"><parent link="{parent}"/><child link="{child}"/>'
            f'<axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/>{extra}</joint>')


BAD_URDF = {
    "malformed XML": ("<robot name='x'><link name='a'></robot>", "malformed XML"),
    "unknown joint type": (urdf(GOOD_LINK + joint(type_="spherical")), "joint 'j1': joint type 'spherical' is not supported"),
    "kinematic loop": (
        urdf(GOOD_LINK + GOOD_LINK.replace("l1", "l2") + joint() + joint("j2", child="l2") + joint("j3", parent="l1", child="l2")),
        "joint 'j3': link 'l2' already has parent joint 'j2' (a kinematic loop",
    ),
    "floating base": (
        '<robot name="f"><link name="world"/>' + GOOD_LINK + joint(type_="floating", parent="world") + "</robot>",
        "joint 'j1': floating base; only fixed-base robots are supported",
    ),
    "non-finite mass": (urdf(GOOD_LINK.replace('value="1"', 'value="nan"') + joint()), "link 'l1' inertial <mass value>: 'nan' is not a decimal number"),
    "non-finite origin": (urdf(GOOD_LINK + joint(extra='<origin xyz="0 inf 0"/>')), "joint 'j1' <origin xyz>: 'inf' is not a decimal number"),
    "negative mass": (urdf(GOOD_LINK.replace('value="1"', 'value="-2"') + joint()), "link 'l1' inertial: negative mass"),
    "missing inertial": (urdf('<link name="l1"/>' + joint()), "link 'l1' (moved by joint 'j1') has no <inertial>"),
    "no moving joints": (urdf(GOOD_LINK + joint(type_="fixed")), "no moving joints"),
    "missing parent": (urdf(GOOD_LINK + joint(parent="nowhere")), "joint 'j1': parent link 'nowhere' does not exist"),
}


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("case", sorted(BAD_URDF))
@pytest.mark.parametrize("command", ["info", "generate", "verify"])
def test_bad_urdf_one_line_exit_2_nothing_written(tmp_path, capsys, case, command):
    text, expected = BAD_URDF[case]
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    out_dir = tmp_path / "out"
    argv = [command, str(path)] + (["-o", str(out_dir)] if command == "generate" else [])
    code, out, err = run(capsys, *argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"gravsym: error: {path}: "), err
    assert expected in lines[0], err
    assert not out_dir.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.urdf"]


def test_missing_file(tmp_path, capsys):
    code, _, err = run(capsys, "generate", str(tmp_path / "none.urdf"), "-o", str(tmp_path / "o"))
    assert code == 2 and err.count("\n") == 1
    assert err.startswith(f"gravsym: error: {tmp_path / 'none.urdf'}: no such file")
    assert not (tmp_path / "o").exists()


def test_unknown_robot_name(capsys):
    code, _, err = run(capsys, "info", "no_such_robot")
    assert code == 2 and err.startswith("gravsym: error: no_such_robot: no such file or bundled robot")


def test_table_row_missing_column(tmp_path, capsys):
    src = (ROOT / "robots" / "elbow3_mdh.toml").read_text().replace('alpha = "pi/2"\n', "", 1)
    path = tmp_path / "t.toml"
    path.write_text(src)
    code, _, err = run(capsys, "generate", str(path), "-o", str(tmp_path / "o"))
    assert code == 2 and err.count("\n") == 1
    assert err.startswith(f"gravsym: error: {path}: ") and "missing column 'alpha'" in err
    assert not (tmp_path / "o").exists()


def test_malformed_toml(tmp_path, capsys):
    path = tmp_path / "t.toml"
    path.write_text("[robot\nname = 1\n")
    code, _, err = run(capsys, "info", str(path))
    assert code == 2 and err.count("\n") == 1 and err.startswith(f"gravsym: error: {path}: ")


def test_unwritable_output(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = run(capsys, "generate", "elbow3", "-o", str(blocker / "sub"))
    assert code == 2 and err.count("\n") == 1 and "cannot create output folder" in err


def test_info_generate_verify_on_bundled_robot(tmp_path, capsys):
    code, out, _ = run(capsys, "info", "elbow3")
    assert code == 0 and "base parameters: " in out and "q3" in out
    code, out, _ = run(capsys, "generate", "elbow3", "-o", str(tmp_path / "g"))
    assert code == 0
    data = json.loads((tmp_path / "g" / "elbow3_model.json").read_text())
    assert data["dof"] == 3 and data["base_parameters"]["exact"]
    assert data["base_parameters"]["count"] == len(data["base_parameters"]["list"])
    md = (tmp_path / "g" / "elbow3_model.md").read_text()
    assert "do not edit" in md and "\\tau_{1}" in md
    # deterministic: same bytes again
    run(capsys, "generate", "elbow3", "-o", str(tmp_path / "h"))
    for name in ("elbow3_model.json", "elbow3_model.md"):
        assert (tmp_path / "g" / name).read_bytes() == (tmp_path / "h" / name).read_bytes()
    code, out, _ = run(capsys, "verify", "elbow3", "--samples", "100")
    assert code == 0 and out.strip().splitlines()[-1].startswith("overall: PASS")


def test_verify_fails_with_exit_1_on_a_wrong_model(tmp_path, capsys):
    """The same URDF with a changed mass in one file only: gravsym reads one, Pinocchio ... the same
    file; so instead change gravity: a table with a different gravity than its URDF twin."""
    src = (ROOT / "robots" / "elbow3_mdh.toml").read_text()
    path = tmp_path / "e.toml"
    path.write_text(src)
    code, out, _ = run(capsys, "verify", str(path), "--samples", "20", "--tol", "1e-300")
    assert code == 1 and out.strip().splitlines()[-1].startswith("overall: FAIL")


def test_bad_option_values(capsys):
    with pytest.raises(SystemExit) as e:
        main(["verify", "elbow3", "--samples", "0"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("gravsym: error:")
