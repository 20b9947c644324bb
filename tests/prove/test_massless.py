"""Massless bodies (allowed by the docs; every massless table row): the Pinocchio reference is
finite and verify passes, for the description and for the generated code."""

from __future__ import annotations

import numpy as np
import pytest

import gravsym
from gravsym.codegen import write
from gravsym.codegen.c import c_header
from gravsym.codegen.numpy import numpy_module
from gravsym.prove import verify
from gravsym.prove.generated import check_generated
from gravsym.prove.pinocchio import pinocchio_inertia

ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]


def test_pinocchio_inertia_matches_pinocchio_for_massive_and_is_finite_for_massless():
    import pinocchio as pin

    rng = np.random.default_rng(5)
    for _ in range(20):
        ref = pin.Inertia.Random()
        params = np.asarray(ref.toDynamicParameters())
        ours = pinocchio_inertia(params)
        assert np.allclose(ours.toDynamicParameters(), params, rtol=1e-12, atol=1e-12)
        assert np.allclose(ours.matrix(), ref.matrix(), rtol=1e-12, atol=1e-12)
    params = np.zeros(10)
    params[4:] = rng.uniform(0, 0.1, 6) * [1, 0, 1, 0, 0, 1]
    ours = pinocchio_inertia(params)
    assert ours.mass == 0 and np.all(np.isfinite(ours.matrix()))
    assert np.allclose(ours.toDynamicParameters(), params)
    assert np.isnan(pin.Inertia.FromDynamicParameters(params).matrix()).any()  # the trap avoided
    with pytest.raises(ValueError, match="no centre of mass"):
        pinocchio_inertia(np.array([0, 0.1, 0, 0, 0, 0, 0, 0, 0, 0], dtype=float))


@pytest.mark.parametrize("row", [0, 1, 2])
def test_massless_table_row_verifies(tmp_path, row):
    text = (ROOT / "robots" / "elbow3_mdh.toml").read_text()
    lines = text.splitlines()
    idx = [i for i, ln in enumerate(lines) if ln.startswith("inertial = {")][row]
    lines[idx] = "inertial = { mass = 0, com = [0, 0, 0], inertia = [0.01, 0, 0, 0.01, 0, 0.01] }"
    path = tmp_path / "massless.toml"
    path.write_text("\n".join(lines) + "\n")
    model = gravsym.derive(gravsym.load(str(path)))
    report = verify(model, samples=100)
    assert report.passed, report.table()
    out = tmp_path / "gen"
    write(out, {**c_header(model), **numpy_module(model)})
    checks = check_generated(model, out, samples=100)
    assert checks and all(c.passed for c in checks), "\n".join(map(str, checks))
