"""Atomic file writing: every output of gravsym (generated code, estimates, plans, plots,
simulated data) is written to a temporary file in the target folder and renamed into place,
so that a failure leaves nothing half-written."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from ..errors import OutputError

__all__ = ["write", "write_file"]


def _file_mode() -> int:
    """The mode ``open()`` would give a new file: ``0o666`` less the process umask (``mkstemp``
    makes ``0o600``, which would hide generated code from the rest of a team)."""
    umask = os.umask(0o022)
    os.umask(umask)
    return 0o666 & ~umask


def write_file(path, content: str | bytes) -> Path:
    """Write one file atomically (:func:`write` into its folder); returns its path."""
    p = Path(path)
    return write(p.parent, {p.name: content})[0]


def write(directory, files: dict[str, str | bytes]) -> list[Path]:
    """Write ``files`` into ``directory`` atomically: every file goes to a temporary file first,
    then all are renamed into place; on any error the temporaries are removed and nothing
    is left half-written. The files get the mode a plain ``open()`` would give them
    (``0o666`` less the umask).

    Raises
    ------
    OutputError
        The directory cannot be created or written.
    """
    d = Path(directory)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(str(d), f"cannot create output folder ({exc.strerror or exc})") from None
    if not os.access(d, os.W_OK):
        raise OutputError(str(d), "output folder is not writable")
    temps: list[tuple[str, Path]] = []
    mode = _file_mode()
    try:
        for name in sorted(files):
            if "/" in name or "\\" in name or name.startswith("."):
                raise OutputError(str(d), f"refusing to write file name {name!r}")
            fd, tmp = tempfile.mkstemp(dir=d, prefix=f".{name}.", suffix=".tmp")
            temps.append((tmp, d / name))
            os.fchmod(fd, mode)
            content = files[name]
            if isinstance(content, bytes):
                with os.fdopen(fd, "wb") as fh:
                    fh.write(content)
            else:
                with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
                    fh.write(content)
        for tmp, final in temps:
            os.replace(tmp, final)
    except OSError as exc:
        raise OutputError(str(d), f"cannot write ({exc.strerror or exc})") from None
    finally:
        for tmp, _ in temps:
            if os.path.exists(tmp):
                os.unlink(tmp)
    return [final for _, final in temps]
