"""Stage 5, code generation: :class:`~gravsym.derivation.GravityModel` -> source text.

Takes a derived model (optionally identified base parameters or a measurement plan) and gives
``{filename: contents}``: :mod:`.routine` does the common-subexpression elimination once,
language-free (:class:`~.routine.Routine`); :mod:`.c` prints the C99 header, :mod:`.numpy` the
NumPy module. Builders never write: :func:`write` (from :mod:`gravsym.io.files`) does, atomically.
"""

from __future__ import annotations

from ..io.files import write, write_file

__all__ = ["write", "write_file"]
