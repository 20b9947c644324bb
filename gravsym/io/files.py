"""Atomic file writing: every output of gravsym (generated code, estimates, plans, plots,
simulated data) is written to a temporary file in the target folder and renamed into place,
so that a failure leaves nothing half-written."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

from ..errors import OutputError

__all__ = ["write", "write_file", "read_json"]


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


MAX_JSON_BYTES = 64 * 2 ** 20
"""Largest JSON file gravsym reads by default (estimates; learned models have their own bound)."""
MAX_JSON_VALUES = 1 << 20
"""Most JSON values (numbers, strings, lists, objects, keys) a document may hold by default."""
_MAX_INT_DIGITS = 18


def _refuse_constant(token: str):
    raise ValueError(f"non-finite number {token}")


def _finite_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise ValueError(f"number {text[:40]} beyond the double range")
    return v


def _bounded_int(text: str) -> int:
    if len(text.lstrip("-")) > _MAX_INT_DIGITS:
        raise ValueError(f"integer of {len(text.lstrip('-'))} digits")
    return int(text)


def read_json(path, *, max_bytes: int = MAX_JSON_BYTES, max_values: int = MAX_JSON_VALUES):
    """Read a JSON file that gravsym wrote (or a stranger edited), strictly and within bounds.

    Only finite numbers (no ``NaN``/``Infinity`` tokens, no literal beyond the double range,
    integers of at most 18 digits), at most ``max_bytes`` bytes (read from the open file, so a
    device, a FIFO or a pipe is bounded too, whatever ``stat`` says), at most ``max_values``
    values (counted from the ``, : [ {`` bytes before parsing: each parsed value costs at most
    ~80 bytes of memory), at most ``max_bytes / 4`` bytes if any is beyond ASCII (a character
    may then take 4 bytes; gravsym writes ASCII). A document therefore takes at most about
    ``2 max_bytes + 80 max_values`` bytes of memory while it is read. Nesting is bounded by
    Python's recursion limit. Callers wrap the errors
    in their own :class:`~gravsym.errors.GravsymError` naming the file.

    Raises
    ------
    FileNotFoundError, OSError, UnicodeDecodeError
        The file cannot be read as UTF-8 text.
    ValueError
        Not JSON, or over a bound (the message says which).
    """
    p = Path(path)
    with open(p, "rb") as fh:
        st = os.fstat(fh.fileno())
        if st.st_size > max_bytes:  # a regular file: refused without reading it
            raise ValueError(f"larger than {max_bytes / 2 ** 20:g} MB")
        data = bytearray()
        while len(data) <= max_bytes:  # in pieces: read(n) would reserve n bytes whatever the file holds
            piece = fh.read(min(1 << 20, max_bytes + 1 - len(data)))
            if not piece:
                break
            data += piece
    if len(data) > max_bytes:
        raise ValueError(f"larger than {max_bytes / 2 ** 20:g} MB")
    if len(data) > max_bytes // 4 and not data.isascii():  # its text may take 4 bytes a character (gravsym writes ASCII)
        raise ValueError(f"larger than {max_bytes / 2 ** 22:g} MB with characters beyond ASCII")
    values = data.count(b",") + data.count(b":") + data.count(b"[") + data.count(b"{") + 1
    if values > max_values:
        raise ValueError(f"more than {max_values} values")
    text = data.decode("utf-8")
    del data
    try:
        return json.loads(text, parse_constant=_refuse_constant, parse_float=_finite_float, parse_int=_bounded_int)
    except RecursionError:
        raise ValueError("nested too deeply") from None
