"""Routines computed in a forked child (issue 22): the same routines, node for node, and the
same files as computed in one process; a failing child changes nothing but the time."""

import os
import sys

import pytest
import sympy as sp

from gravsym.codegen import c as cgen
from gravsym.codegen import parallel
from gravsym.codegen import routine as rt
from gravsym.derivation import derive
from gravsym.io import load

needs_fork = pytest.mark.skipif(
    not (sys.platform.startswith("linux") and len(os.sched_getaffinity(0)) >= 2),
    reason="the child is used on Linux with two CPUs or more",
)


def _clear():
    for memo in (rt.base_routine, rt.gravity_g_routine, rt.payload_routine):
        memo.cache_clear()


@pytest.fixture
def fresh(monkeypatch):
    monkeypatch.delenv(parallel.JOBS_ENV, raising=False)
    monkeypatch.setattr(parallel, "MIN_NODES", 0)  # ur5 (quick to derive) through the child too
    _clear()
    yield
    for child in parallel._children():
        child.cancel()
    _clear()


def _serial_header(monkeypatch, model, **kw):
    with monkeypatch.context() as m:
        m.setenv(parallel.JOBS_ENV, "1")
        _clear()
        text = cgen.c_header(model, **kw)
        _clear()
    return text


@pytest.mark.parametrize("robot", ["panda", "fivebar", "homerehab_numeric", "moubarak_exo_numeric"])
def test_routines_decode_to_the_same_trees(robot, monkeypatch):
    monkeypatch.setenv(parallel.JOBS_ENV, "1")
    m = derive(load(robot))
    rs, _ = cgen.all_routines(m)
    back = parallel.decode(parallel.encode(list(rs.values())))
    assert [r.name for r in back] == list(rs)
    for a, b in zip(rs.values(), back):
        assert a == b
        # the same tree, argument for argument in the same order (srepr prints args as stored)
        assert [sp.srepr(e) for _, e in a.assignments] == [sp.srepr(e) for _, e in b.assignments]
        assert [sp.srepr(e) for e in a.outputs] == [sp.srepr(e) for e in b.outputs]
        assert [s.assumptions0 for s, _ in a.assignments] == [s.assumptions0 for s, _ in b.assignments]


def test_every_node_kind_round_trips():
    x, y = sp.symbols("x y", real=True)
    z = sp.Symbol("z", positive=True)
    exprs = [
        sp.Float("0.1", 30) * x + sp.Rational(-7, 3) * sp.sqrt(y),
        sp.Float(0.0) + 0 * x,
        sp.pi * sp.E * x,
        sp.atan2(y, x) - sp.Abs(z) ** -2,
        sp.UnevaluatedExpr(x * x) / sp.UnevaluatedExpr(y * y * y),
        sp.Integer(2) ** 200 * sp.cos(sp.sin(x)),
        sp.Float("-1.5e-300") * sp.Max(x, y),
        sp.Mul(2, x + y, evaluate=False),
    ]
    r = rt.Routine("f", (("q", (x, y)),), "tau", ((z, sp.sin(x)),), ((y, exprs[0]),), tuple(exprs), (len(exprs),))
    (back,) = parallel.decode(parallel.encode([r]))
    assert back == r
    assert [sp.srepr(e) for e in back.outputs] == [sp.srepr(e) for e in r.outputs]
    assert back.trig[0][0].is_positive


@pytest.mark.parametrize(
    "expr",
    [
        sp.Dummy("d") + 1,
        sp.Piecewise((1, sp.Symbol("x") > 0), (0, True)),
        sp.oo * sp.Symbol("x"),
        sp.Float("inf") + sp.Symbol("x"),
        sp.I * sp.Symbol("x"),
    ],
)
def test_what_the_codec_does_not_know_is_refused(expr):
    r = rt.Routine("f", (), "tau", (), (), (expr,), (1,))
    with pytest.raises(parallel._Unsupported):
        parallel.encode([r])


def test_a_message_of_unknown_kind_is_refused():
    with pytest.raises(ValueError):
        parallel.decode(b'{"nodes": [["eval", "__import__(\'os\')"]], "routines": []}')


def _header_counted(model, monkeypatch, counted: str):
    """The header of ``model`` through the child (counted as ``counted``), equal to the serial one."""
    before = dict(parallel.STATS)
    text = cgen.c_header(model)
    assert {k: parallel.STATS[k] - before[k] for k in before} == {k: int(k == counted) for k in before}
    assert text == _serial_header(monkeypatch, model)


@needs_fork
@pytest.mark.parametrize("real", ["double", "float"])
def test_forked_header_is_the_serial_header(fresh, monkeypatch, real):
    cgen._BODIES.clear()
    m = derive(load("ur5"))
    before = parallel.STATS["forked"]
    forked = cgen.c_header(m, real=real, prefix="arm")
    assert parallel.STATS["forked"] == before + 1
    # the child printed the C of its routines (base_regressor, gravity_g, gravity_payload) for this header
    printed = {(r.name, real_, rtype, P) for r, real_, rtype, P in cgen._BODIES}
    assert printed == {(n, real, "arm_real", "ARM") for n in ("base_regressor", "gravity_g", "gravity_payload")}
    assert forked == _serial_header(monkeypatch, m, real=real, prefix="arm")


@needs_fork
def test_forked_routines_are_the_serial_routines(fresh, monkeypatch):
    m = derive(load("panda"))
    before = parallel.STATS["forked"]
    forked, link = cgen.all_routines(m)  # no header: routines only
    assert parallel.STATS["forked"] == before + 1
    with monkeypatch.context() as mp:
        mp.setenv(parallel.JOBS_ENV, "1")
        _clear()
        serial, link_serial = cgen.all_routines(m)
    assert link == link_serial and list(forked) == list(serial)
    for name in serial:
        assert [sp.srepr(e) for e in forked[name].outputs] == [sp.srepr(e) for e in serial[name].outputs]
        assert forked[name] == serial[name]


@needs_fork
def test_started_after_the_recursion_and_collected_by_the_header(fresh, monkeypatch):
    before = dict(parallel.STATS)
    m = derive(load("ur5"), after_recursion=lambda tree: cgen.start_run_time_routines(tree))
    assert len(rt.PENDING) == 2  # gravity_g and gravity_payload, one child, still to be collected
    text = cgen.c_header(m)
    # that child, and one for base_regressor started by the header while it computes the others
    assert not rt.PENDING and parallel.STATS["forked"] == before["forked"] + 2
    assert text == _serial_header(monkeypatch, m)


@needs_fork
def test_a_failing_child_changes_nothing_but_the_time(fresh, monkeypatch):
    m = derive(load("ur5"))
    monkeypatch.setattr(parallel, "encode", lambda routines: 1 / 0)  # in the forked copy too
    _header_counted(m, monkeypatch, "fallback")


@needs_fork
def test_an_error_in_the_child_is_raised_here_as_in_one_process(fresh, monkeypatch):
    from gravsym.errors import DescriptionError

    m = derive(load("ur5"), after_recursion=lambda tree: cgen.start_run_time_routines(tree, payload="no_such_link"))
    with pytest.raises(DescriptionError, match="no_such_link"):
        cgen.c_header(m, payload="no_such_link")
    assert not rt.PENDING


def test_jobs_env_turns_the_child_off(fresh, monkeypatch):
    monkeypatch.setenv(parallel.JOBS_ENV, "1")
    assert not parallel.enabled()
    derive(load("ur5"), after_recursion=lambda tree: cgen.start_run_time_routines(tree))
    assert not rt.PENDING


def test_only_a_large_recursion_is_worth_a_child():
    assert parallel.MIN_NODES == 500
    assert not parallel.worth_forking(derive(load("ur5"), base=False))  # 275 nodes
    assert parallel.worth_forking(derive(load("panda"), base=False))  # 1,068 nodes


@needs_fork
def test_a_small_robot_is_computed_here(monkeypatch):
    monkeypatch.delenv(parallel.JOBS_ENV, raising=False)
    _clear()
    m = derive(load("ur5"), after_recursion=lambda tree: cgen.start_run_time_routines(tree))
    before = dict(parallel.STATS)
    cgen.c_header(m)
    assert not rt.PENDING and parallel.STATS == before
    _clear()
