"""Scale: derivation and code generation on long random chains and a branching tree.

Seeded random serial URDF chains of n = 2, 4, 8, ..., 64 revolute joints (axes along x, y or
z, origins quarter turns about a random axis with random offsets, random masses and centres
of mass) and a branching tree; per n: derivation time (load to base parameters), code
generation time of each routine (the CSE) and of ``export-c``, operation counts of the
generated routines, the generated C's ns per call (gcc -O2, double), and the growth exponents
fitted over the chains (least squares of log time or count against log n).

    .venv/bin/python bench/scale.py                 # n = 2 .. 64 and the tree, then g1
    .venv/bin/python bench/scale.py --max-n 16 --no-c --no-g1

End to end (``--e2e N,...``, default 32,64): ``gravsym export-c chainN.urdf`` in a fresh process,
imports included, the fastest of ``--e2e-runs`` runs, against its anchor in the same run: CasADi's
C of the same URDF through adam-robotics (imports, graph, ``Function.generate``; the child of
``bench/peers.py --casadi-generate``), and against issue 34's targets (32 joints <= 3 s,
64 <= 10 s).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import gravsym  # noqa: E402
from gravsym.codegen.c import c_header  # noqa: E402
from gravsym.codegen import routine as _routine_module  # noqa: E402

AXES = ["1 0 0", "0 1 0", "0 0 1"]
QUARTER = [
    "0 0 0",
    "1.5707963267948966 0 0",
    "0 1.5707963267948966 0",
    "0 0 1.5707963267948966",
    "-1.5707963267948966 0 0",
    "0 0 -1.5707963267948966",
]


def random_urdf(n: int, *, seed: int, branching: bool = False) -> str:
    """A URDF of ``n`` revolute joints: a serial chain, or (``branching``) a tree whose joint k
    hangs from a random earlier link. Seeded: the same arguments give the same text."""
    rng = np.random.default_rng(seed)
    links = ['<link name="base"/>']
    joints = []
    for k in range(n):
        parent = "base" if k == 0 else (f"l{rng.integers(0, k)}" if branching else f"l{k - 1}")
        xyz = " ".join(f"{v:.3f}" for v in rng.uniform(-0.3, 0.3, 3))
        rpy = QUARTER[rng.integers(0, len(QUARTER))] if k else QUARTER[0]
        axis = AXES[rng.integers(0, 3)] if k else AXES[1]  # the first axis horizontal: gravity acts on it
        m = rng.uniform(0.5, 5.0)
        com = " ".join(f"{v:.3f}" for v in rng.uniform(-0.1, 0.1, 3))
        links.append(
            f'<link name="l{k}"><inertial><origin xyz="{com}"/><mass value="{m:.3f}"/>'
            f'<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial></link>'
        )
        joints.append(
            f'<joint name="j{k}" type="revolute"><parent link="{parent}"/><child link="l{k}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>'
            f'<limit lower="-3" upper="3" effort="1" velocity="1"/></joint>'
        )
    name = f"{'tree' if branching else 'chain'}{n}"
    return f'<robot name="{name}">\n' + "\n".join(links + joints) + "\n</robot>\n"


def fit_exponent(ns, ys) -> float:
    ns, ys = np.asarray(ns, float), np.asarray(ys, float)
    keep = ys > 0
    return float(np.polyfit(np.log(ns[keep]), np.log(ys[keep]), 1)[0])


C_MAIN = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include HEADER
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
int main(int argc, char **argv) {
    const int M = 2000; int reps = atoi(argv[1]);
    static double q[2000][P_N]; double tau[P_N], acc = 0.0, best = 1e30;
    unsigned s = 12345u;
    for (int i = 0; i < M; ++i) for (int j = 0; j < P_N; ++j) { s = s * 1103515245u + 12345u; q[i][j] = 6.0 * (s >> 8) / 16777216.0 - 3.0; }
    for (int r = 0; r < reps; ++r) {
        double t0 = now();
        for (int i = 0; i < M; ++i) { FN(q[i], tau); for (int j = 0; j < P_N; ++j) acc += tau[j]; }
        double t = (now() - t0) / M; if (t < best) best = t;
    }
    printf("%.6g %g\n", best * 1e9, acc);
    return 0;
}
"""


def c_ns_per_call(header: str, prefix: str, tmp: Path) -> float:
    (tmp / f"{prefix}_gravity.h").write_text(header)
    src = tmp / "main.c"
    src.write_text(C_MAIN)
    exe = tmp / "main"
    subprocess.run(
        [
            "gcc",
            "-std=c99",
            "-O2",
            f'-DHEADER="{prefix}_gravity.h"',
            f"-DP_N={prefix.upper()}_N",
            f"-DFN={prefix}_gravity",
            "-D_POSIX_C_SOURCE=199309L",
            "-I",
            str(tmp),
            str(src),
            "-o",
            str(exe),
            "-lm",
        ],
        check=True,
        capture_output=True,
    )
    out = subprocess.run([str(exe), "5"], check=True, capture_output=True, text=True).stdout.split()
    return float(out[0])


def run_one(label: str, path: str | None, *, name: str | None = None, opts=None, c: bool = True):
    opts = opts or {}
    t0 = time.perf_counter()
    model = gravsym.derive(gravsym.load(path or name, **opts))
    t_derive = time.perf_counter() - t0
    times = {}
    inner = _routine_module._routine

    def timed(model_, name_, *a):
        t = time.perf_counter()
        r = inner(model_, name_, *a)
        times[name_] = time.perf_counter() - t
        return r

    _routine_module._routine = timed
    _routine_module.base_routine.cache_clear()  # export-c from scratch: CSE and printing
    try:
        t0 = time.perf_counter()
        files = c_header(model)
        t_export = time.perf_counter() - t0
    finally:
        _routine_module._routine = inner
    rs = _routine_module.routines(model)
    counts = {k: r.counts() for k, r in rs.items()}
    ns = float("nan")
    if c:
        ((hname, text),) = files.items()
        with tempfile.TemporaryDirectory() as d:
            ns = c_ns_per_call(text, hname[: -len("_gravity.h")], Path(d))
    return {
        "label": label,
        "n": model.dof,
        "B": model.base.count,
        "defs": len(model.definitions),
        "derive": t_derive,
        "cse": times,
        "export": t_export,
        "counts": counts,
        "ns": ns,
    }


def main(argv=None):
    return _recorded(argv)


def _main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-n", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-c", action="store_true", help="do not compile and time the C")
    ap.add_argument("--no-g1", action="store_true")
    ap.add_argument("--e2e", default="32,64", help="chains timed end to end against adam-robotics ('' for none)")
    ap.add_argument("--e2e-runs", type=int, default=1, help="fresh processes per end-to-end figure, the fastest kept")
    args = ap.parse_args(argv)
    ns = [n for n in (2, 4, 8, 16, 32, 64, 128) if n <= args.max_n]
    rows = []
    print(
        "derivation (load to base parameters) and code generation, seconds; operation counts (mul+add) of the generated routines"
    )
    print("  cse: seconds in each routine (gravity / gravity_beta / base_regressor), part of export-c")
    head = (
        f"{'robot':8} {'n':>3} {'B':>4} {'defs':>6} | {'derive':>7} {'cse grav/beta/regr':>18} {'export-c':>8} {'total':>7} | "
        f"{'gravity':>8} {'grav_beta':>9} {'regressor':>9} | {'C ns/call':>9}"
    )
    print(head)
    print("-" * len(head))
    with tempfile.TemporaryDirectory() as d:
        todo = [(f"chain{n}", random_urdf(n, seed=args.seed + n)) for n in ns]
        todo.append((f"tree{ns[-1] // 2}", random_urdf(max(ns[-1] // 2, 2), seed=args.seed + 1000, branching=True)))
        for label, text in todo:
            path = os.path.join(d, f"{label}.urdf")
            Path(path).write_text(text)
            r = run_one(label, path, c=not args.no_c)
            rows.append(r)
            _print(r)
        if not args.no_g1:
            r = run_one("g1", None, name="g1", opts={"fix_base": True}, c=not args.no_c)
            _print(r)
        e2e = [int(v) for v in args.e2e.split(",") if v.strip()]
        if e2e:
            end_to_end(e2e, d, args)
    chains = [r for r in rows if r["label"].startswith("chain")]
    n = [r["n"] for r in chains]
    print()
    print(f"growth exponents over the chains n = {n[0]}..{n[-1]} (y ~ n^k, least squares in log-log)")
    series = {
        "derive s": [r["derive"] for r in chains],
        "cse s (all routines)": [sum(r["cse"].values()) for r in chains],
        "export-c s": [r["export"] for r in chains],
        "gravity ops": [_ops(r, "gravity") for r in chains],
        "base regressor ops": [_ops(r, "base_regressor") for r in chains],
        "base regressor ops / B": [_ops(r, "base_regressor") / max(r["B"], 1) for r in chains],
        "B": [r["B"] for r in chains],
        "definitions": [r["defs"] for r in chains],
    }
    if not args.no_c:
        series["C ns/call"] = [r["ns"] for r in chains]
    for k, ys in series.items():
        big = [(a, b) for a, b in zip(n, ys) if a >= 8]
        tail = f"   (n >= 8: {fit_exponent(*zip(*big)):.2f})" if len(big) >= 2 else ""
        print(f"  {k:24} {fit_exponent(n, ys):5.2f}{tail}")
        _EXTRA.setdefault("exponents", {})[k] = round(fit_exponent(n, ys), 2)


TARGETS = {32: 3.0, 64: 10.0}
"""Issue 34's end-to-end targets, seconds: export-c of a 32-joint chain, of a 64-joint chain."""


def end_to_end(ns, d: str, args) -> None:
    """``gravsym export-c`` of chain n in fresh processes against adam-robotics' CasADi C of the
    same URDF, same run (the anchor), and against :data:`TARGETS`."""
    import importlib.util
    import json

    sys.path.insert(0, str(ROOT / "bench"))
    from peers import _child_env, timed_run

    have_adam = importlib.util.find_spec("adam") is not None and importlib.util.find_spec("casadi") is not None
    print()
    print(
        f"end to end, fresh processes (imports included), the fastest of {args.e2e_runs}: gravsym export-c "
        "against CasADi via adam-robotics (imports, graph from the URDF, Function.generate), same run"
    )
    print(f"{'robot':8} {'export-c s':>10} {'adam s':>8} {'export-c/adam':>14} {'target s':>9} {'met':>4}")
    cols = ["robot", "export-c s", "adam s", "export-c / adam", "target s", "met"]
    table = _EXTRA.setdefault("end_to_end", {"columns": cols, "rows": []})
    for n in ns:
        path = os.path.join(d, f"e2e_chain{n}.urdf")
        Path(path).write_text(random_urdf(n, seed=args.seed + n))
        out = os.path.join(d, f"e2e_out{n}")
        cmd = [sys.executable, "-m", "gravsym", "export-c", path, "-o", out, "-q"]
        res, ours = timed_run(cmd, args.e2e_runs, env=_child_env(), timeout=1800)
        if res.returncode != 0:
            print(f"chain{n}: gravsym export-c failed: {res.stderr.strip().splitlines()[-1:]}")
            continue
        adam = float("nan")
        if have_adam:
            adir = os.path.join(d, f"e2e_adam{n}")
            os.makedirs(adir, exist_ok=True)
            joints = [f"j{k}" for k in range(n)]
            acmd = [sys.executable, str(ROOT / "bench" / "peers.py"), "--casadi-generate", "adam", path, adir]
            acmd += [json.dumps(joints), json.dumps([0.0, 0.0, -9.81]), json.dumps(["", ""])]
            ares, wall = timed_run(acmd, args.e2e_runs, env=_child_env(), timeout=1800)
            adam = wall if ares.returncode == 0 else float("nan")
        target = TARGETS.get(n)
        met = "-" if target is None else ("yes" if ours <= target else "NO")
        ratio = ours / adam if adam == adam else float("nan")
        row = [
            f"chain{n}",
            f"{ours:.2f}",
            f"{adam:.2f}",
            f"{ratio:.1f}x",
            "-" if target is None else f"{target:g}",
            met,
        ]
        table["rows"].append(row)
        print(f"{row[0]:8} {row[1]:>10} {row[2]:>8} {row[3]:>14} {row[4]:>9} {row[5]:>4}", flush=True)
    if not have_adam:
        print("  adam-robotics is not installed (pip install -e '.[bench]'): no anchor")


def _ops(r, key):
    c = r["counts"].get(key)
    return c["mul"] + c["add"] if c else 0


def _print(r):
    tot = r["derive"] + r["export"]
    cse = "/".join(f"{r['cse'].get(k, 0):.2f}" for k in ("gravity", "gravity_beta", "base_regressor"))
    cols = ["robot", "n", "B", "defs", "derive s", "cse grav/beta/regr s", "export-c s", "total s"]
    cols += ["gravity ops", "grav_beta ops", "regressor ops", "C ns/call"]
    _EXTRA.setdefault("table", {"columns": cols, "rows": []})["rows"].append(
        [r["label"], r["n"], r["B"], r["defs"], f"{r['derive']:.2f}", cse, f"{r['export']:.2f}", f"{tot:.2f}"]
        + [_ops(r, "gravity"), _ops(r, "gravity_beta"), _ops(r, "base_regressor"), f"{r['ns']:.1f}"]
    )
    print(
        f"{r['label']:8} {r['n']:3d} {r['B']:4d} {r['defs']:6d} | {r['derive']:7.2f} {cse:>18} {r['export']:8.2f} {tot:7.2f} | "
        f"{_ops(r, 'gravity'):8d} {_ops(r, 'gravity_beta'):9d} {_ops(r, 'base_regressor'):9d} | {r['ns']:9.1f}",
        flush=True,
    )


def _recorded(argv=None):
    """:func:`_main`, its printout kept in bench/records/scale.json (bench/record.py)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import record

    record.start()
    with record.Tee() as out:
        rc = _main(argv)
    figures = record.printed_figures(out.text)
    figures["exit_code"] = rc
    figures.update(_EXTRA)
    record.record("scale", figures, argv=sys.argv[1:] if argv is None else argv, script=__file__, compilers=("gcc",))
    return rc


_EXTRA: dict = {}
"""Structured figures of the run beside the printout (filled by :func:`_main`)."""


if __name__ == "__main__":
    sys.exit(main())
