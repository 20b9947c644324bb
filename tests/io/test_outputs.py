"""Where outputs go: a FIFO, a character device or a /proc/self/fd link is written through and
never replaced by a regular file; a link to a file is replaced at its target; a folder or a
socket is refused with one line; and a command writes all its outputs or none."""

from __future__ import annotations

import os
import socket
import stat
import sys
import threading

import pytest

from gravsym.cli import main
from gravsym.errors import OutputError
from gravsym.io.files import all_or_none, write, write_file

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX nodes (FIFO, devices, /proc)")


def _reader(path, out: list):
    def run():
        with open(path, "rb") as fh:
            out.append(fh.read())

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def test_fifo_is_written_through(tmp_path):
    fifo = tmp_path / "out.csv"
    os.mkfifo(fifo)
    got: list[bytes] = []
    t = _reader(fifo, got)
    assert write_file(fifo, "a,b\n1,2\n") == fifo
    t.join(10)
    assert got == [b"a,b\n1,2\n"]
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]  # no temporary left


def test_cli_output_to_a_fifo(tmp_path, capsys):
    fifo = tmp_path / "plan.csv"
    os.mkfifo(fifo)
    got: list[bytes] = []
    t = _reader(fifo, got)
    assert main(["plan", "elbow3", "-o", str(fifo)]) == 0
    t.join(30)
    assert got and got[0].startswith(b"q1,q2,q3,joint\n")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


@pytest.fixture
def null_device(tmp_path):
    """A character device to write to: a node of /dev/null's numbers made in tmp_path when the
    process may (root: a regression must not destroy the machine's own /dev/null), else
    /dev/null itself (then the process cannot replace it anyway)."""
    node = tmp_path / "null"
    try:
        os.mknod(node, stat.S_IFCHR | 0o666, os.makedev(1, 3))
        return node
    except (PermissionError, OSError, AttributeError):
        pass
    if os.geteuid() == 0 or os.access("/dev", os.W_OK):
        pytest.skip("cannot make a device node and /dev is writable: not risking /dev/null")
    return "/dev/null"


def test_character_device_is_kept(null_device, tmp_path, capsys):
    rdev = os.stat(null_device).st_rdev
    write_file(null_device, "anything\n")
    assert main(["plan", "elbow3", "-o", str(null_device)]) == 0
    assert f"wrote {null_device}" in capsys.readouterr().out
    st = os.lstat(null_device)
    assert stat.S_ISCHR(st.st_mode) and st.st_rdev == rdev
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="needs /proc")
def test_proc_self_fd_pipe_is_written_through():
    r, w = os.pipe()
    try:
        write_file(f"/proc/self/fd/{w}", "tau1\n0.5\n")
        os.close(w)
        w = -1
        assert os.read(r, 100) == b"tau1\n0.5\n"
    finally:
        os.close(r)
        if w >= 0:
            os.close(w)


def test_symlink_to_a_file_is_replaced_at_its_target(tmp_path):
    real = tmp_path / "data" / "est.json"
    real.parent.mkdir()
    real.write_text("old")
    link = tmp_path / "latest.json"
    link.symlink_to(real)
    write_file(link, "new")
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_text() == "new"
    assert sorted(p.name for p in real.parent.iterdir()) == ["est.json"]


def test_dangling_symlink_creates_what_it_names(tmp_path):
    link = tmp_path / "out.csv"
    link.symlink_to(tmp_path / "target.csv")
    write_file(link, "x")
    assert link.is_symlink() and (tmp_path / "target.csv").read_text() == "x"


def test_folder_and_socket_are_refused(tmp_path, capsys):
    (tmp_path / "d").mkdir()
    with pytest.raises(OutputError, match="is a folder"):
        write_file(tmp_path / "d", "x")
    sock_path = tmp_path / "s"
    s = socket.socket(socket.AF_UNIX)
    try:
        s.bind(str(sock_path))
        with pytest.raises(OutputError, match="is a socket"):
            write_file(sock_path, "x")
    finally:
        s.close()
    assert main(["plan", "elbow3", "-o", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"gravsym: error: {tmp_path / 'd'}: is a folder")
    assert stat.S_ISSOCK(os.lstat(sock_path).st_mode) and list((tmp_path / "d").iterdir()) == []


def test_all_or_none_across_folders(tmp_path):
    with all_or_none():
        write(tmp_path / "a" / "b", {"one.txt": "1"})
        write_file(tmp_path / "c.txt", "2")
        assert not (tmp_path / "c.txt").exists()  # staged, not yet in place
    assert (tmp_path / "a" / "b" / "one.txt").read_text() == "1" and (tmp_path / "c.txt").read_text() == "2"


def test_a_failure_writes_nothing(tmp_path):
    (tmp_path / "keep.txt").write_text("old")
    with pytest.raises(RuntimeError):
        with all_or_none():
            write(tmp_path / "new" / "deep", {"one.txt": "1"})
            write_file(tmp_path / "keep.txt", "new")
            raise RuntimeError("the second output failed")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]  # no temporaries, no folders made
    assert (tmp_path / "keep.txt").read_text() == "old"


def test_the_same_file_twice_is_refused(tmp_path):
    with pytest.raises(OutputError, match="named twice"):
        with all_or_none():
            write_file(tmp_path / "x.json", "1")
            write_file(tmp_path / "sub" / ".." / "x.json", "2")
    assert list(tmp_path.iterdir()) == []


def test_identify_failing_plot_leaves_no_estimates(tmp_path, capsys):
    data = tmp_path / "data.csv"
    assert main(["simulate", "elbow3", "--count", "60", "-o", str(data)]) == 0
    (tmp_path / "plotdir").mkdir()
    est = tmp_path / "est.json"
    assert main(["identify", "elbow3", str(data), "-o", str(est), "--plot", str(tmp_path / "plotdir")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is a folder" in err
    assert not est.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data.csv", "plotdir"]
    assert main(["identify", "elbow3", str(data), "-o", str(est), "--plot", str(tmp_path / "fit.png")]) == 0
    assert est.exists() and (tmp_path / "fit.png").read_bytes()[:4] == b"\x89PNG"


class _ClosedPipe:
    """A standard output whose reader has gone (``| head``)."""

    def write(self, text):
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self):
        pass

    def fileno(self):
        raise OSError("no descriptor")


def test_closed_stdout_does_not_lose_the_files(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "stdout", _ClosedPipe())
    out = tmp_path / "gen"
    assert main(["export-numpy", "elbow3", "-o", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["elbow3_gravity.py", "elbow3_gravity_scalar.py"]
