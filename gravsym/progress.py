"""Progress on stderr, only when stderr is a terminal (tqdm); silent in pipes, logs and tests."""

from __future__ import annotations

import sys
from typing import Iterable, Iterator, TypeVar

__all__ = ["progress", "set_enabled"]

T = TypeVar("T")
_enabled = True


def set_enabled(on: bool) -> None:
    """Switch progress bars off (``gravsym -q``) or back on."""
    global _enabled
    _enabled = bool(on)


def progress(iterable: Iterable[T], *, total: int | None = None, desc: str = "") -> Iterator[T]:
    """``iterable`` itself, wrapped in a tqdm bar on stderr when stderr is a terminal."""
    if _enabled and getattr(sys.stderr, "isatty", lambda: False)():
        try:
            from tqdm import tqdm
        except ImportError:  # pragma: no cover - tqdm is a dependency
            return iter(iterable)
        return iter(tqdm(iterable, total=total, desc=desc, leave=False, file=sys.stderr))
    return iter(iterable)
