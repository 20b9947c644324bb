"""The single-call paths of the NumPy module (issue 22): the compiled extension
``<prefix>_gravity_ext`` and the pure-Python ``<prefix>_gravity_scalar.py``.

Each is proved against Pinocchio by ``verify --generated`` (its own rows), on ur5, panda, a
closed loop (the HomeRehab pantograph) and a prismatic robot; the extension computes bit for bit what the C
header computes (non-finite inputs included); the NumPy module's single call is served by
the extension (else the scalar module) and only by one built with it; bad arguments raise,
never crash; no compiler means one line and the scalar module; a compile failure of the
generated code writes nothing.

The suite sets GRAVSYM_NO_COMPILE (tests/conftest.py): these tests remove it.
"""

from __future__ import annotations

import importlib.util
import shutil
import sysconfig
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import gravsym
from gravsym.cli import main
from gravsym.derivation.base import random_configurations
from gravsym.prove.generated import build_c, check_generated, reference_gravity, _call

ROOT = Path(__file__).resolve().parents[2]
EXT = sysconfig.get_config_var("EXT_SUFFIX")
CC = shutil.which("cc") or shutil.which("gcc")
PY_H = (Path(sysconfig.get_paths()["include"]) / "Python.h").is_file()
needs_cc = pytest.mark.skipif(CC is None or not PY_H, reason="no C compiler or no Python.h")
PRISMATIC = str(ROOT / "tests" / "data" / "prismatic_fixed_dh.toml")


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _export(out: Path, robot: str, *extra: str, compile: bool = True) -> int:
    with pytest.MonkeyPatch.context() as mp:
        if compile:
            mp.delenv("GRAVSYM_NO_COMPILE", raising=False)
        return main(["export-numpy", robot, "-o", str(out), *extra])


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """robot -> (model, folder) with the NumPy module, the scalar module and the extension."""
    out = {}

    def get(robot):
        if robot not in out:
            d = tmp_path_factory.mktemp("ext")
            assert _export(d, robot) == 0
            out[robot] = (gravsym.derive(gravsym.load(robot)), d)
        return out[robot]

    return get


@needs_cc
@pytest.mark.parametrize(
    "robot", ["ur5", "panda", "homerehab_numeric", PRISMATIC], ids=["ur5", "panda", "closed_loop", "prismatic"]
)
def test_compiled_and_scalar_against_pinocchio(built, robot, capsys):
    model, d = built(robot)
    capsys.readouterr()
    prefix = next(d.glob("*_gravity.py")).name[: -len("_gravity.py")]
    so, scalar = f"{prefix}_gravity_ext{EXT}", f"{prefix}_gravity_scalar.py"
    assert (d / so).is_file() and (d / scalar).is_file()
    checks = check_generated(model, d, samples=100, seed=2)
    by_name = {c.name: c for c in checks}
    failed = [(c.name, c.detail) for c in checks if not c.passed]
    assert not failed, failed
    for f in (so, scalar):
        for fn in ["gravity", "gravity_beta", "base_regressor"] + (
            ["gravity_g"] if "gravity_g" in (d / scalar).read_text() else []
        ):
            assert f"{f} {fn}" in by_name or f"{f} {fn} (random g)" in by_name, (f, fn, sorted(by_name))
            c = by_name.get(f"{f} {fn}") or by_name[f"{f} {fn} (random g)"]
            assert c.max_rel <= 1e-12
    for fn in ["gravity", "gravity_beta", "base_regressor"]:  # the batch path, proved on its own rows
        assert by_name[f"{so} {fn} (batch)"].max_rel <= 1e-12
    dispatch = by_name[f"{prefix}_gravity.py single calls via {so}"]
    assert "identical to" in dispatch.detail and "gravity_beta" in dispatch.detail
    # the NumPy module: single calls through the extension, batches vectorised, the same values
    mod = _load(d / f"{prefix}_gravity.py", f"_t_{prefix}")
    assert mod.SINGLE_CALL == so and mod.SINGLE_CALL_SKIPPED == ()
    Q = random_configurations(model, 20, np.random.default_rng(5), within_limits=True)
    single = np.array([mod.gravity(q) for q in Q])
    assert np.allclose(single, mod.gravity(Q), rtol=1e-13, atol=1e-13 * np.abs(single).max())
    ext = _load(d / so, f"{prefix}_gravity_ext")
    assert np.array_equal(single, np.array([ext.gravity(q) for q in Q]))
    assert np.array_equal(single, np.array([ext.gravity(q.tolist()) for q in Q]))  # list fast path
    assert np.array_equal(single[:1], np.array([ext.gravity(Q[0, ::1].copy()[::-1][::-1])]))  # strided view
    assert abs(single - reference_gravity(model, Q)).max() <= 1e-12 * max(1.0, np.abs(single).max())


@needs_cc
def test_extension_is_the_header_bit_for_bit(built, tmp_path, capsys):
    """The same C as the header: identical bits on random, huge, NaN and infinite angles."""
    model, d = built("ur5")
    assert main(["export-c", "ur5", "-o", str(tmp_path)]) == 0
    capsys.readouterr()
    lib, prefix, real = build_c(tmp_path / "ur5_gravity.h", tmp_path)
    ext = _load(d / f"ur5_gravity_ext{EXT}", "ur5_gravity_ext")
    Q = np.random.default_rng(1).uniform(-4, 4, (50, 6))
    Q[1, 1], Q[2, 2], Q[3, 1], Q[4, 3] = np.nan, np.inf, -np.inf, 3e7
    for q in Q:
        a, b = ext.gravity(q), _call(lib.w_gravity, real, q, out_size=6)
        assert np.array_equal(a, b, equal_nan=True), (q, a, b)
    assert np.isnan(ext.gravity(Q[1])).any() and np.isnan(ext.gravity(Q[2])).any()


@needs_cc
def test_bad_arguments_raise(built):
    model, d = built("ur5")
    ext = _load(d / f"ur5_gravity_ext{EXT}", "ur5_gravity_ext")
    mod = _load(d / "ur5_gravity.py", "_t_bad")
    for bad, exc in [
        (np.zeros((2, 7)), ValueError),
        (np.zeros((2, 0)), ValueError),
        (np.zeros(7), ValueError),
        ([0.0] * 5, ValueError),
        ("abcdef", TypeError),
        (3.0, TypeError),
        (None, TypeError),
        ([None] * 6, TypeError),
        ([[0.0]] * 6, TypeError),
    ]:
        with pytest.raises(exc):
            ext.gravity(bad)
        assert ext._gravity(bad) is None  # the NumPy module's entry: not one configuration -> vectorised code
    with pytest.raises(TypeError):
        ext.gravity()
    with pytest.raises(TypeError):
        ext.gravity(np.zeros(6), np.zeros(6))
    with pytest.raises(TypeError):
        ext.gravity(q=np.zeros(6))
    with pytest.raises(TypeError):
        ext.gravity_payload(np.zeros(6), "1", [0.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        ext.gravity_beta(np.zeros(6), np.zeros(model.base.count + 1))
    with pytest.raises(ValueError):
        ext.gravity_g(np.zeros(6), [0.0, -9.81])
    # other dtypes and sequences work in the strict entry
    q = np.linspace(-1, 1, 6)
    assert np.array_equal(ext.gravity(q.astype(np.float32)), ext.gravity(q.astype(np.float32).astype(float)))
    assert np.array_equal(ext.gravity(tuple(q)), ext.gravity(q))
    assert ext.base_regressor(q).shape == (6, model.base.count)
    # the NumPy module keeps its own behaviour for everything but one configuration
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 6\)"):
        mod.gravity(np.zeros(7))
    assert mod.gravity(np.zeros((3, 4, 6))).shape == (3, 4, 6)
    assert mod.gravity_beta(q, np.tile(mod.BETA_DEFAULT, (5, 1))).shape == (5, 6)
    assert mod.gravity_payload(q, np.array([0.5, 1.0]), [0.0, 0.0, 0.1]).shape == (2, 6)
    assert np.allclose(mod.gravity_payload(q, 0.0, [0, 0, 0]), mod.gravity(q), rtol=0, atol=1e-12)


def _vectorised(d: Path, prefix: str, tmp: Path):
    """The NumPy module of ``d`` alone in ``tmp``: every call the vectorised code."""
    shutil.copy(d / f"{prefix}_gravity.py", tmp / f"{prefix}_gravity.py")
    mod = _load(tmp / f"{prefix}_gravity.py", f"_t_vec_{prefix}")
    assert mod.SINGLE_CALL is None
    return mod


@needs_cc
@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_batch_is_the_vectorised_code_and_the_single_calls(built, robot, tmp_path):
    """A batch in one call: what the NumPy module's vectorised code gives (1e-12 relative), bit
    for bit what the extension gives configuration by configuration, for every routine with its
    run-time arguments shared or one row each; the NumPy module hands float64 batches to it."""
    model, d = built(robot)
    ext = _load(d / f"{robot}_gravity_ext{EXT}", f"{robot}_gravity_ext")
    mod = _load(d / f"{robot}_gravity.py", f"_t_batch_{robot}")
    vec = _vectorised(d, robot, tmp_path)
    N, B, M = model.dof, model.base.count, 300
    rng = np.random.default_rng(7)
    Q = random_configurations(model, M, rng, within_limits=True)
    beta, G, m, C = (
        rng.normal(size=(M, B)),
        rng.normal(0, 9.81, (M, 3)),
        rng.uniform(0, 3, M),
        rng.normal(0, 0.1, (M, 3)),
    )
    cases = [
        ("gravity", (Q,)),
        ("gravity_beta", (Q, beta)),
        ("gravity_beta", (Q, beta[0])),
        ("gravity_beta", (Q, list(beta[0]))),
        ("base_regressor", (Q,)),
        ("gravity_g", (Q, G)),
        ("gravity_g", (Q, [0.0, 0.0, -9.81])),
        ("gravity_payload", (Q, m, C)),
        ("gravity_payload", (Q, 1.5, C)),
        ("gravity_payload", (Q, m, C[0])),
    ]
    assert {f for f, _ in cases} == {k for k in dir(ext) if not k.startswith("_") and callable(getattr(ext, k))}
    for fn, args in cases:
        got = getattr(ext, fn)(*args)
        want = getattr(vec, fn)(*args)
        assert got.shape == want.shape == (M, N, B)[: 3 if fn == "base_regressor" else 2] and got.dtype == np.float64
        assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max(), fn
        row = lambda x, i: x[i] if isinstance(x, np.ndarray) and x.shape[:1] == (M,) else x  # noqa: E731
        single = np.array([getattr(ext, fn)(*(row(x, i) for x in args)) for i in range(M)])
        assert np.array_equal(got, single), fn
        assert np.array_equal(getattr(mod, fn)(*args), got), fn  # the NumPy module: through the extension
        assert getattr(ext, "_" + fn)(*args) is not None
    # any batch shape, any strides (copied), zero configurations
    assert np.array_equal(ext.gravity(Q.reshape(3, 100, N)), ext.gravity(Q).reshape(3, 100, N))
    assert np.array_equal(
        mod.gravity_g(Q.reshape(3, 100, N), G.reshape(3, 100, 3)), ext.gravity_g(Q, G).reshape(3, 100, N)
    )
    assert np.array_equal(ext.gravity(np.asfortranarray(Q)), ext.gravity(Q))
    assert np.array_equal(mod.gravity(Q[::3]), ext.gravity(Q)[::3])
    assert np.array_equal(mod.base_regressor(np.repeat(Q, 2, axis=1)[:, ::2]), ext.base_regressor(Q))
    for fn in ("gravity", "base_regressor"):
        assert getattr(ext, fn)(np.zeros((0, N))).shape == getattr(vec, fn)(np.zeros((0, N))).shape
        assert getattr(mod, fn)(np.zeros((4, 0, N))).shape == getattr(vec, fn)(np.zeros((4, 0, N))).shape
    # non-finite rows: what the header computes, row by row (the others untouched)
    Qn = Q[:8].copy()
    Qn[1, 1], Qn[2, 2], Qn[3, 3], Qn[4, 1] = np.nan, np.inf, -np.inf, 3e7
    tn = ext.gravity(Qn)
    assert np.array_equal(tn, np.array([ext.gravity(q) for q in Qn]), equal_nan=True)
    assert np.isnan(tn[1:4]).any(axis=1).all() and np.isfinite(tn[[0, 4, 5, 6, 7]]).all()
    # other dtypes: the strict entry casts; the NumPy module's entry leaves them to NumPy
    q32 = Q.astype(np.float32)
    assert np.array_equal(ext.gravity(q32), ext.gravity(q32.astype(float)))
    assert ext._gravity(q32) is None and ext._gravity(Q.astype(">f8")) is None
    assert np.allclose(mod.gravity(q32), vec.gravity(q32), rtol=1e-12, atol=1e-12)
    # broadcasting is NumPy's: the extension's entry says None, the module computes it
    assert ext._gravity_beta(Q, beta[:1]) is None and ext._gravity_payload(Q, m[:1], C) is None
    assert np.allclose(mod.gravity_beta(Q, beta[:1]), vec.gravity_beta(Q, beta[:1]), rtol=1e-12, atol=1e-12)
    assert mod.gravity_beta(Q[0], beta).shape == (M, N)
    # wrong shapes: the NumPy module's own errors; the strict entry its own
    with pytest.raises(ValueError, match=rf"q must have shape \(\.\.\., {N}\), got \(5, {N + 1}\)"):
        mod.gravity(np.zeros((5, N + 1)))
    with pytest.raises(ValueError, match="shape mismatch|broadcast"):
        mod.gravity_beta(Q, beta[:7])
    with pytest.raises(ValueError, match=rf"beta must have shape \(\.\.\., {B}\)"):
        mod.gravity_beta(Q, np.zeros((M, B + 1)))
    with pytest.raises(ValueError, match=r"q must have shape \(\.\.\., "):
        ext.gravity(np.zeros((5, N + 1)))
    with pytest.raises(ValueError, match="beta must be one vector"):
        ext.gravity_beta(Q, beta[:7])
    with pytest.raises(ValueError, match="m must be a number or an array of shape"):
        ext.gravity_payload(Q, m[:7], C)
    with pytest.raises(ValueError, match="c must hold 3 numbers"):
        ext.gravity_payload(Q, m, [0.0, 0.0])
    with pytest.raises(TypeError):
        ext.gravity(np.zeros((2, N), dtype=complex))


@needs_cc
def test_batch_releases_the_gil(built):
    """Every batch loop sits between Py_BEGIN_ALLOW_THREADS and Py_END_ALLOW_THREADS (the generated
    C), and another Python thread makes progress during one call: with a switch interval of
    100 s the GIL is never taken from the calling thread, so the counter can only move while the
    extension has let it go."""
    import sys
    import threading
    import time

    from gravsym.codegen.extension import NOGIL_ROWS, extension_source

    model, d = built("ur5")
    src = extension_source(model, prefix="ur5")
    for fn in ("gravity", "gravity_beta", "base_regressor", "gravity_g", "gravity_payload"):
        body = src[src.index(f"static PyObject *ur5_py_{fn}_batch_(") :]
        body = body[: body.index("\n}\n")]
        loop = body[body.index("Py_BEGIN_ALLOW_THREADS") : body.index("Py_END_ALLOW_THREADS")]
        assert f"ur5_py_{fn}_rows_(" in loop and "Py" not in loop.replace("Py_BEGIN_ALLOW_THREADS", "").replace(
            "PyArray_DATA", ""
        )
    rows = src[src.index("static void ur5_py_gravity_rows_(") :]
    assert "Py" not in rows[: rows.index("\n}\n")]  # no Python API in the loop itself
    ext = _load(d / f"ur5_gravity_ext{EXT}", "ur5_gravity_ext")
    Q = np.random.default_rng(3).uniform(-3, 3, (400_000, 6))
    count, stop = [0], threading.Event()

    def counter():
        while not stop.is_set():
            count[0] += 1
            time.sleep(0)  # lets the GIL go, so that the calling thread gets it back

    interval = sys.getswitchinterval()
    sys.setswitchinterval(100.0)
    t = threading.Thread(target=counter)
    try:
        t.start()
        small = count[0]
        ext.gravity(Q[: NOGIL_ROWS - 1])  # below the threshold: the GIL is kept
        assert count[0] == small
        moved = []
        for _ in range(20):
            before = count[0]
            ext.gravity(Q)
            moved.append(count[0] - before)
            if moved[-1] > 0:
                break
        assert moved[-1] > 0, moved
    finally:
        stop.set()
        t.join()
        sys.setswitchinterval(interval)


@needs_cc
def test_stale_extension_is_ignored(built, tmp_path, capsys):
    """A .so of another build beside the module is not used: another payload link (same
    model, other routines) and another robot under the same prefix."""
    model, d = built("ur5")
    so = f"ur5_gravity_ext{EXT}"
    other = tmp_path / "other"
    assert _export(other, "ur5", "--payload", "forearm_link", compile=False) == 0
    shutil.copy(d / so, other / so)
    mod = _load(other / "ur5_gravity.py", "_t_stale")
    assert mod.SINGLE_CALL == "ur5_gravity_scalar.py"
    assert [f for f, why in mod.SINGLE_CALL_SKIPPED] == [so] and "stale" in mod.SINGLE_CALL_SKIPPED[0][1]
    assert mod.PAYLOAD_LINK == "forearm_link"
    checks = check_generated(model, other, samples=30)
    dispatch = [c for c in checks if "single calls" in c.name]
    assert dispatch and dispatch[0].passed and dispatch[0].name.endswith("via ur5_gravity_scalar.py")
    # another robot's extension under the same prefix, no scalar module: the vectorised code
    elbow = tmp_path / "elbow"
    assert _export(elbow, "elbow3", "--prefix", "ur5") == 0
    third = tmp_path / "third"
    assert _export(third, "ur5", compile=False) == 0
    (third / "ur5_gravity_scalar.py").unlink()
    shutil.copy(elbow / so, third / so)
    capsys.readouterr()
    mod = _load(third / "ur5_gravity.py", "_t_stale3")
    assert mod.SINGLE_CALL is None and mod.SINGLE_CALL_SKIPPED[0][0] == so
    assert mod.gravity(np.zeros(6)).shape == (6,)
    # verify names the extension of the other robot instead of comparing numbers
    with pytest.raises(gravsym.errors.GravsymError, match="another description"):
        check_generated(model, third, samples=5)


@needs_cc
def test_no_compiler_falls_back_to_the_scalar_module(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("GRAVSYM_NO_COMPILE", raising=False)
    monkeypatch.setenv("CC", "false")
    assert main(["export-numpy", "elbow3", "-o", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if "not built" in ln]
    assert len(lines) == 1 and "elbow3_gravity_scalar.py" in lines[0], out
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["elbow3_gravity.py", "elbow3_gravity_scalar.py"]
    monkeypatch.delenv("CC")
    empty = tmp_path / "bin"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    assert main(["generate", "elbow3", "-o", str(tmp_path / "b")]) == 0
    out = capsys.readouterr().out
    assert "compiled extension not built: no C compiler" in out
    assert not list((tmp_path / "b").glob("*.so"))
    mod = _load(tmp_path / "b" / "elbow3_gravity.py", "_t_nocc")
    assert mod.SINGLE_CALL == "elbow3_gravity_scalar.py"
    q = [0.3, -0.7, 1.1]
    assert isinstance(mod.gravity(q), np.ndarray) and np.allclose(
        mod.gravity(q), mod.gravity(np.array([q]))[0], rtol=1e-14, atol=1e-14
    )
    with np.errstate(invalid="ignore"):
        assert np.isnan(mod.gravity([0.0, np.inf, 0.0])).any()  # math's domain error: the vectorised code's NaN
    # --no-compile: nothing said, nothing built
    monkeypatch.setenv("PATH", "/usr/bin:/bin")
    assert main(["export-numpy", "elbow3", "-o", str(tmp_path / "c"), "--no-compile"]) == 0
    assert "not built" not in capsys.readouterr().out and not list((tmp_path / "c").glob("*.so"))


@needs_cc
def test_compile_failure_writes_nothing(tmp_path, capsys, monkeypatch):
    import gravsym.codegen.extension as extension

    monkeypatch.delenv("GRAVSYM_NO_COMPILE", raising=False)
    real = extension.extension_source
    monkeypatch.setattr(extension, "extension_source", lambda *a, **k: real(*a, **k) + "\nthis is not C;\n")
    out = tmp_path / "o"
    assert main(["export-numpy", "elbow3", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert (
        err.count("\n") == 1 and err.startswith("gravsym: error: elbow3_gravity_ext.c:") and "does not compile" in err
    ), err
    assert not out.exists()
    assert main(["generate", "elbow3", "-o", str(out)]) == 2
    assert not out.exists()


@needs_cc
def test_hostile_names_compile_and_read_back(tmp_path, monkeypatch, capsys):
    """Robot, joint and link names reach the extension only as escaped C strings."""
    from gravsym.codegen.extension import build_extension, extension_source

    from gravsym.model import Body

    def _renamed(desc, robot, joints, bodies):  # as tests/codegen/test_hostile_names.py
        body_map = dict(zip([b.name for b in desc.bodies], bodies))
        joint_map = dict(zip([j.name for j in desc.joints], joints))
        new_bodies = tuple(Body(body_map[b.name], b.inertial) for b in desc.bodies)
        new_joints = tuple(
            replace(j, name=joint_map[j.name], parent=body_map[j.parent], child=body_map[j.child]) for j in desc.joints
        )
        return replace(desc, name=robot, root=body_map[desc.root], bodies=new_bodies, joints=new_joints)

    desc = replace(gravsym.load("elbow3"), tip_frames=(), tool=None)
    names = ["x */ int y; /*", "??/", 'q"uote\n\u00e9', "\U0001f916 back\\slash"]
    hostile = _renamed(desc, '"""robot\n??/ */', names[:3], ["base %s", names[3], "b\u202e2", 'l"3\\'])
    model = gravsym.derive(hostile)
    src = extension_source(model, prefix="h")
    so = tmp_path / f"h_gravity_ext{EXT}"
    so.write_bytes(build_extension(src, "h"))
    ext = _load(so, "h_gravity_ext")
    assert ext.PAYLOAD_LINK == 'l"3\\' and ext.N == 3
    ref = gravsym.derive(desc)
    Q = np.random.default_rng(4).uniform(-2, 2, (10, 3))
    assert np.allclose([ext.gravity(q) for q in Q], reference_gravity(ref, Q), rtol=0, atol=1e-12)


def test_no_python_headers_or_a_hanging_compiler_is_not_built(tmp_path, monkeypatch):
    """No Python.h, or a compiler that exceeds the timeout: NotBuilt, with the reason."""
    import sysconfig as sc

    from gravsym.codegen import extension

    real = sc.get_paths
    monkeypatch.setattr(sc, "get_paths", lambda *a, **k: {**real(*a, **k), "include": str(tmp_path)})
    with pytest.raises(extension.NotBuilt, match="no Python.h"):
        extension.build_extension("int x;\n", "x")
    monkeypatch.setattr(sc, "get_paths", real)
    slow = tmp_path / "slowcc"
    slow.write_text("#!/bin/sh\nsleep 30\n")
    slow.chmod(0o755)
    monkeypatch.setenv("CC", str(slow))
    if not PY_H:
        pytest.skip("no Python.h")
    with pytest.raises(extension.NotBuilt, match="took more than"):
        extension.build_extension("int x;\n", "x", timeout=0.5)
