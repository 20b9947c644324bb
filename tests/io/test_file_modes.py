"""Written files get the mode a plain open() gives (0o666 less the umask), not mkstemp's 0o600."""

from __future__ import annotations

import os
import stat

import pytest

import gravsym
from gravsym.cli import main
from gravsym.io.files import write, write_file


@pytest.fixture(params=[0o022, 0o002, 0o077])
def umask(request):
    old = os.umask(request.param)
    yield request.param
    os.umask(old)


def _mode(p) -> int:
    return stat.S_IMODE(os.stat(p).st_mode)


def test_write_respects_umask(tmp_path, umask):
    paths = write(tmp_path / "out", {"a.txt": "x", "b.bin": b"y"})
    assert [_mode(p) for p in paths] == [0o666 & ~umask] * 2
    plain = tmp_path / "plain.txt"
    with open(plain, "w") as fh:  # the reference: what any other program would create
        fh.write("z")
    assert _mode(write_file(tmp_path / "one.txt", "z")) == _mode(plain)
    urdf = tmp_path / "arm.urdf"
    gravsym.write_urdf(gravsym.load("elbow3"), urdf)
    assert _mode(urdf) == _mode(plain)


def test_generated_code_is_readable_by_the_group(tmp_path, capsys, umask):
    assert main(["export-numpy", "elbow3", "-o", str(tmp_path / "gen")]) == 0
    capsys.readouterr()
    files = sorted((tmp_path / "gen").iterdir())
    assert [f.name for f in files] == ["elbow3_gravity.py", "elbow3_gravity_scalar.py"]
    assert all(_mode(f) == 0o666 & ~umask for f in files)
