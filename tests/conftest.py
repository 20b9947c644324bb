from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def erd():
    from gravsym.io import example_robot_data_dir

    d = example_robot_data_dir()
    if d is None:
        pytest.skip("example-robot-data wheel not installed")
    return d


def _pinocchio_loads(path) -> bool:
    import pinocchio as pin

    try:
        pin.buildModelFromUrdf(str(path))
    except Exception:  # noqa: BLE001
        return False
    return True


@pytest.fixture(scope="session")
def pinocchio_loads():
    """``pinocchio_loads(path) -> bool``: whether Pinocchio's URDF parser takes the file (the
    independent reference for what a URDF reader should accept)."""
    return _pinocchio_loads


# Generating code builds the compiled extension by default (a C compile per robot): the suite
# opts out (as --no-compile), and the tests of the compiled path opt in with
# monkeypatch.delenv("GRAVSYM_NO_COMPILE"). Subprocesses inherit it.
import os  # noqa: E402

os.environ.setdefault("GRAVSYM_NO_COMPILE", "1")
