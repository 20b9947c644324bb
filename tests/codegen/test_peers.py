"""bench/peers.py's agreement verdict and its choice of urdf2casadi's chain (no timing)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("bench_peers", ROOT / "bench" / "peers.py")
peers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(peers)


def _erd(name: str) -> str:
    import gravsym

    try:
        return str(gravsym.io.resolve(name))
    except gravsym.GravsymError:
        pytest.skip(f"example-robot-data's {name} is not installed")


@pytest.fixture(scope="module")
def ur5_reference():
    """Pinocchio's gravity of example-robot-data's ur5 at seeded configurations."""
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(_erd("ur5"))
    data = model.createData()
    rng = np.random.default_rng(3)
    Q = rng.uniform(-np.pi, np.pi, (50, model.nq))
    return np.array([pin.computeGeneralizedGravity(model, data, q) for q in Q])


def test_agreement_accepts_rounding_and_flags_a_wrong_torque(ur5_reference):
    ref = ur5_reference
    same = peers.agreement(ref * (1 + 1e-13), ref)
    assert same["ok"] and same["max_abs"] < 1e-10
    wrong = ref.copy()
    wrong[17, 2] += 1e-5 * np.abs(ref).max()  # one torque of one configuration off
    bad = peers.agreement(wrong, ref)
    assert not bad["ok"]
    assert bad["max_abs"] == pytest.approx(1e-5 * np.abs(ref).max())
    swapped = ref[:, [1, 0, 2, 3, 4, 5]]  # a joint-order mistake
    assert not peers.agreement(swapped, ref)["ok"]


def test_agreement_flags_nan_and_shape():
    ref = np.ones((4, 3))
    nan = ref.copy()
    nan[2, 1] = np.nan
    assert not peers.agreement(nan, ref)["ok"]
    assert peers.agreement(nan, ref)["max_abs"] == np.inf
    assert not peers.agreement(ref[:, :2], ref)["ok"]


def test_longest_chain_of_a_tree():
    """panda's fingers branch from the hand: one root-to-tip chain holds 8 of its 9 moving joints."""
    root, tip, n = peers.longest_chain(_erd("panda"))
    assert root == "panda_link0"
    assert tip in ("panda_leftfinger", "panda_rightfinger")
    assert n == 8
