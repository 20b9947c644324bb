"""Progress on long work: which step is running (logged, ``gravsym -v`` shows it) and, when
stderr is a terminal, a tqdm bar over the step's parts. Nothing is printed otherwise: the
library logs, never prints, and pipes and files stay clean; ``gravsym -q`` switches the bars
off (:func:`set_enabled`)."""

from __future__ import annotations

import logging
import sys

__all__ = ["step", "progress", "set_enabled"]

log = logging.getLogger("gravsym")
_enabled = True


def set_enabled(on: bool) -> None:
    """Switch progress bars off (``gravsym -q``) or back on."""
    global _enabled
    _enabled = bool(on)


def step(what: str, *args) -> None:
    """Log the step starting now (``gravsym -v``: ``gravsym: <what>``)."""
    log.info(what, *args)


def progress(iterable, *, desc: str = "", total: int | None = None):
    """``iterable``, with a tqdm bar on stderr when it is a terminal (and bars are enabled)."""
    if desc:
        step("%s", desc)
    try:
        tty = sys.stderr.isatty()
    except (AttributeError, ValueError):  # a closed or replaced stream
        tty = False
    if not (tty and _enabled):
        return iterable
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return iterable
    return tqdm(iterable, desc=f"gravsym: {desc}" if desc else None, total=total, file=sys.stderr, leave=False)
