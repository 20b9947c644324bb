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
