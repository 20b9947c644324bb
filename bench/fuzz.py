"""Mutation fuzzer for gravsym's command line: hostile and broken input must give a clean
success or a clean refusal, never a traceback, a hang, a stray file or code that does not
compile.

Every bundled input (``robots/*.toml``, ``robots/*.urdf``, optionally example-robot-data's
UR5 and Panda) and the files gravsym writes itself (the CSVs of ``simulate`` and ``plan``, the
estimates JSON of ``identify``) are mutated with seeded mutations (byte flips, numbers
replaced by hostile values, deleted and duplicated lines and elements, deleted attributes,
deep nesting, unicode, code-execution attempts, truncation) and each subcommand is run on
them in a fresh temporary folder with a time limit. Each run is classified:

``success``    exit 0; every generated ``.h`` compiles (``cc -std=c99 -Wall -Wextra -Werror
               -pedantic -fsyntax-only``, when a compiler exists) and every ``.py`` compiles
``verdict``    exit 1 of ``verify``, ``check`` or ``validate`` (a FAIL, infeasible or not-held verdict, printed as a table)
``refusal``    exit 2, exactly one ``gravsym: error:`` line (``gravsym: warning:`` lines
               allowed), nothing written in the output folder
``messy``      exit 2 with other output on stderr or files written
``noisy``      exit 0 or a verdict, with stderr lines that are not ``gravsym: warning:`` (NumPy
               RuntimeWarnings; in ``--subprocess`` mode also C++ messages of urdfdom)
``traceback``  an exception escaped (in-process) or a traceback on stderr
``hang``       over the time limit
``bad-output`` generated code that does not compile
``stray``      a file created outside the output folder
``executed``   a code-execution payload ran (its sentinel file exists)

Learned-model files (one per stored kind, written by ``gravsym learn``) are also mutated as
JSON documents (``json_value``: a value replaced by a hostile one or a payload, ``json_delete``:
a key deleted or an unknown one added, ``json_shape``: a list or base64 array cut, extended or
emptied, ``json_huge``: an integer, list or string made huge) and run through ``predict`` and
``evaluate``; the simulated data through ``learn`` (structured, trees, KNN, residual),
``predict``, ``evaluate`` and ``compare``.

Usage::

    python bench/fuzz.py --runs 300 --seed 1            # in-process (fast), long profile
    python bench/fuzz.py --runs 100 --subprocess        # each run as ``python -m gravsym``
    python bench/fuzz.py --runs 300 --learned           # only the learned-model files and data

The exit status is 1 when any run is a traceback, hang, bad-output, stray, executed, messy or
noisy.
``tests/test_fuzz.py`` runs a short seeded profile in CI; ``make fuzz`` a long one.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import logging
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import traceback
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FAILURES = ("traceback", "hang", "bad-output", "stray", "executed", "messy", "noisy")

# -- mutations ----------------------------------------------------------------------------------

HOSTILE_NUMBERS = ["1e308", "-1e308", "1e9999", "nan", "inf", "-0", "0", "1e-300", "9**9**9", "1" * 400,
                   "1" * 100000, "sqrt(-1)", "1/0", "-90", "1e400", "0.0000000000000000001", "3.0e+0"]
CODE = ["__import__('os').system('touch {sentinel}')", "open('{sentinel}', 'w')", "[0.4][0]",
        "0.3 if 1 else 5", "lambda: pi/2", "pi.__class__", "exec('open(\"{sentinel}\",\"w\")')"]
UNICODE = ["\u00e9", "\u202e", "\u0663", "\ufeff", "\x00", "\u2028", "\U0001f600", "\ud7ff"]
_NUMBER = re.compile(rb"-?[0-9]+(?:\.[0-9]*)?(?:[eE][+-]?[0-9]+)?")


def _numbers(data: bytes) -> list[re.Match]:
    return list(_NUMBER.finditer(data))


def m_byte_flip(data: bytes, rng: random.Random, ctx) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        if b:
            b[rng.randrange(len(b))] = rng.randrange(256)
    return bytes(b)


def m_number(data: bytes, rng: random.Random, ctx) -> bytes:
    nums = _numbers(data)
    if not nums:
        return data
    m = rng.choice(nums)
    v = rng.choice(HOSTILE_NUMBERS)
    if ctx.kind == "toml" and not v.replace(".", "").replace("-", "").replace("e", "").replace("+", "").isdigit():
        v = f'"{v}"'
    return data[:m.start()] + v.encode() + data[m.end():]


def m_code(data: bytes, rng: random.Random, ctx) -> bytes:
    nums = _numbers(data)
    if not nums:
        return data
    m = rng.choice(nums)
    payload = rng.choice(CODE).format(sentinel=ctx.sentinel)
    if ctx.kind == "toml":
        payload = '"' + payload.replace('"', '\\"') + '"'
    elif ctx.kind == "csv":
        payload = payload.replace(",", " ")
    elif ctx.kind == "urdf":
        payload = payload.replace('"', "&quot;").replace("<", "&lt;")
    return data[:m.start()] + payload.encode() + data[m.end():]


def m_delete_line(data: bytes, rng: random.Random, ctx) -> bytes:
    lines = data.split(b"\n")
    if len(lines) > 1:
        del lines[rng.randrange(len(lines))]
    return b"\n".join(lines)


def m_duplicate_line(data: bytes, rng: random.Random, ctx) -> bytes:
    lines = data.split(b"\n")
    k = rng.randrange(len(lines))
    lines.insert(k, lines[k])
    return b"\n".join(lines)


def m_truncate(data: bytes, rng: random.Random, ctx) -> bytes:
    return data[:rng.randrange(max(1, len(data)))]


def m_unicode(data: bytes, rng: random.Random, ctx) -> bytes:
    k = rng.randrange(max(1, len(data)))
    u = rng.choice(UNICODE).encode("utf-8", "surrogatepass")
    return data[:k] + u + data[k:]


def m_deep(data: bytes, rng: random.Random, ctx) -> bytes:
    depth = rng.choice([50, 500, 5000])
    if ctx.kind == "toml":
        return data.replace(b"[robot]\n", b"[robot]\n", 1) + b"\n[constants]\nzz = " + b"[" * depth + b"]" * depth + b"\n"
    if ctx.kind == "json":
        return b"[" * depth * 20 + b"]" * depth * 20
    if ctx.kind == "urdf":
        k = data.rfind(b"</robot>")
        return data[:k] + b"<a>" * depth + b"</a>" * depth + data[k:] if k > 0 else data
    nums = _numbers(data)
    if not nums:
        return data
    m = rng.choice(nums)
    return data[:m.start()] + b"(" * depth + m.group() + b")" * depth + data[m.end():]


def m_duplicate_element(data: bytes, rng: random.Random, ctx) -> bytes:
    if ctx.kind == "urdf":
        blocks = list(re.finditer(rb"<joint\b.*?</joint>", data, re.S))
    elif ctx.kind == "toml":
        blocks = list(re.finditer(rb"\[\[link\]\].*?(?=\n\[\[|\n\[|\Z)", data, re.S))
    else:
        return m_duplicate_line(data, rng, ctx)
    if not blocks:
        return data
    b = rng.choice(blocks)
    return data[:b.end()] + b"\n" + b.group() + data[b.end():]


def m_delete_attribute(data: bytes, rng: random.Random, ctx) -> bytes:
    if ctx.kind == "urdf":
        attrs = list(re.finditer(rb'\s[a-z_]+="[^"]*"', data))
    elif ctx.kind == "toml":
        attrs = list(re.finditer(rb"\n[a-z_]+ = [^\n]*", data))
    elif ctx.kind == "csv":
        first = data.split(b"\n", 1)[0]
        cols = first.split(b",")
        if len(cols) > 1:
            k = rng.randrange(len(cols))
            return b",".join(cols[:k] + cols[k + 1:]) + data[len(first):]
        return data
    else:
        attrs = list(re.finditer(rb'"[a-z_]+":\s*[^,}\]]*,?', data))
    if not attrs:
        return data
    a = rng.choice(attrs)
    return data[:a.start()] + data[a.end():]


def m_empty_value(data: bytes, rng: random.Random, ctx) -> bytes:
    if ctx.kind == "urdf":
        attrs = list(re.finditer(rb'="[^"]*"', data))
        if attrs:
            a = rng.choice(attrs)
            return data[:a.start()] + rng.choice([b'=""', b'=" "', b'="0 0 0"', b'="1e308 0 0"']) + data[a.end():]
    return m_number(data, rng, ctx)


# -- structure-aware mutations of JSON documents (model files, estimates) ---------------------

HOSTILE_JSON = ["x", "", 0, -1, 1.5, 10 ** 18, -10 ** 18, 1e308, -1e-308, None, True, [], {}, [0, 0, 0], [[]], "A" * 100000,
                {"__class__": "os.system", "__module__": "sklearn.utils._testing"}, "sklearn.utils._testing.check_output",
                "../../../etc/passwd", "/dev/zero", "\x00", "\u202e", "\x1b[2J", "q1", "trees", "forest", "linear", "RRR"]


def _slots(doc, path=()):
    """Every ``(container, key)`` of a JSON document, depth first."""
    out = []
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for k, v in items:
        out.append((doc, k))
        if len(out) < 20000:
            out += _slots(v, path + (k,))
    return out


def _json_mutation(data: bytes, rng: random.Random, ctx, change) -> bytes:
    import json

    if ctx.kind != "json":
        return m_number(data, rng, ctx)
    try:
        doc = json.loads(data)
    except ValueError:
        return m_byte_flip(data, rng, ctx)
    slots = _slots(doc)
    if not slots:
        return data
    change(doc, slots, rng, ctx)
    return json.dumps(doc).encode()


def m_json_value(data: bytes, rng: random.Random, ctx) -> bytes:
    """A value anywhere in the document replaced by a hostile one (wrong types, extremes, payloads)."""
    def change(doc, slots, rng, ctx):
        c, k = rng.choice(slots)
        v = rng.choice(HOSTILE_JSON + [str(ctx.sentinel), f"__import__('os').system('touch {ctx.sentinel}')"])
        c[k] = v
    return _json_mutation(data, rng, ctx, change)


def m_json_delete(data: bytes, rng: random.Random, ctx) -> bytes:
    """A key deleted, or a key added (unknown ones must be refused)."""
    def change(doc, slots, rng, ctx):
        objs = [(c, k) for c, k in slots if isinstance(c, dict)]
        if not objs:
            return
        c, k = rng.choice(objs)
        if rng.random() < 0.7:
            del c[k]
        else:
            c[rng.choice(["__class__", "__reduce__", "skops", "type", k + "_"])] = rng.choice(HOSTILE_JSON)
    return _json_mutation(data, rng, ctx, change)


def m_json_shape(data: bytes, rng: random.Random, ctx) -> bytes:
    """A list or a base64 array made shorter, longer, empty or of other entries."""
    def change(doc, slots, rng, ctx):
        lists = [(c, k) for c, k in slots if isinstance(c[k], (list, str)) and len(c[k]) > 0]
        if not lists:
            return
        c, k = rng.choice(lists)
        v = c[k]
        op = rng.choice(["truncate", "extend", "empty", "one", "swap"])
        if op == "truncate":
            c[k] = v[:rng.randrange(len(v))]
        elif op == "extend":
            c[k] = v + v[:rng.randrange(1, len(v) + 1)]
        elif op == "empty":
            c[k] = v[:0]
        elif op == "one":
            c[k] = v[:1] if isinstance(v, list) else v[:4]
        else:
            i = rng.randrange(len(v))
            c[k] = (v[:i] + [rng.choice(HOSTILE_JSON)] + v[i + 1:]) if isinstance(v, list) else v[:i] + rng.choice("A/+=-!") + v[i + 1:]
    return _json_mutation(data, rng, ctx, change)


def m_json_huge(data: bytes, rng: random.Random, ctx) -> bytes:
    """A size made huge: an integer (nodes, rows, n_neighbors, max_order), a list repeated, a long string."""
    def change(doc, slots, rng, ctx):
        ints = [(c, k) for c, k in slots if type(c[k]) is int]
        lists = [(c, k) for c, k in slots if isinstance(c[k], list) and c[k]]
        strs = [(c, k) for c, k in slots if isinstance(c[k], str)]
        pick = rng.choice([p for p in (ints, lists, strs) if p] or [slots])
        c, k = rng.choice(pick)
        v = c[k]
        if type(v) is int:
            c[k] = rng.choice([2 ** 31 - 1, 2 ** 31, 10 ** 9, 2 ** 53, 10 ** 18, -2 ** 31])
        elif isinstance(v, list):
            c[k] = v * rng.choice([100, 5000, 200000 // max(1, len(v))])
        elif isinstance(v, str):
            c[k] = v * rng.choice([2, 10, max(1, 3_000_000 // max(1, len(v)))])
    return _json_mutation(data, rng, ctx, change)


MUTATORS = {f.__name__[2:]: f for f in (m_byte_flip, m_number, m_code, m_delete_line, m_duplicate_line, m_truncate,
                                        m_unicode, m_deep, m_duplicate_element, m_delete_attribute, m_empty_value,
                                        m_json_value, m_json_delete, m_json_shape, m_json_huge)}

# -- inputs and commands ----------------------------------------------------------------------------

SMALL_ROBOTS = ["elbow3.urdf", "elbow3_dh.toml", "elbow3_mdh.toml", "fivebar.toml", "homerehab_numeric.toml",
                "moubarak_exo_numeric.toml", "homerehab.toml", "moubarak_exo.toml"]
DESCRIPTION_COMMANDS = [
    ["info", "{in}"], ["generate", "{in}", "-o", "{out}"], ["export-c", "{in}", "-o", "{out}"],
    ["export-numpy", "{in}", "-o", "{out}"], ["verify", "{in}", "--samples", "5", "--identities", "none"],
    ["plan", "{in}", "-o", "{out}/plan.csv"], ["simulate", "{in}", "-o", "{out}/sim.csv", "--count", "30"],
    ["validate", "{in}", "--n-estimators", "2"],
]
LEARNED = {"": ["--robot", "elbow3"], "_linear": ["--model", "linear"], "_energy": [],
           "_residual": ["--residual", "--n-estimators", "2"], "_trees": ["--model", "extra_trees", "--n-estimators", "3"],
           "_tree": ["--model", "decision_tree"], "_boosting": ["--model", "gradient_boosting", "--n-estimators", "2"],
           "_knn": ["--model", "knn"]}
"""The model files the fuzzer starts from: ``learned<key>.json`` = ``gravsym learn sim.csv <options>``."""
DATA_COMMANDS = {
    "sim.csv": [["identify", "{robot}", "{in}", "-o", "{out}/est.json"],
                ["learn", "{in}", "--robot", "{robot}", "-o", "{out}/learned.json"],
                ["learn", "{in}", "--model", "linear", "-o", "{out}/learned.json"],
                ["evaluate", "{seed}/learned.json", "{in}"],
                ["compare", "{in}", "-o", "{out}/compare.csv", "--n-estimators", "2", "--no-memory"],
                ["learn", "{in}", "--model", "extra_trees", "--n-estimators", "2", "-o", "{out}/learned.json"],
                ["learn", "{in}", "--model", "knn", "-o", "{out}/learned.json"],
                ["learn", "{in}", "--residual", "--n-estimators", "2", "-o", "{out}/learned.json"],
                ["predict", "{seed}/learned_trees.json", "{in}", "-o", "{out}/pred.csv"],
                ["evaluate", "{seed}/learned_boosting.json", "{in}"]],
    # learned model files (gravsym learn of the simulated data, one per stored kind): the file itself is mutated
    **{f"learned{k}.json": [["predict", "{in}", "{seed}/sim.csv", "-o", "{out}/pred.csv"], ["evaluate", "{in}", "{seed}/sim.csv"]]
       for k in LEARNED},
    "plan.csv": [["plan", "{robot}", "--check", "{in}"], ["export-c", "{robot}", "--plan", "{in}", "-o", "{out}"]],
    "meas.csv": [["calibrate", "{robot}", "{in}", "-o", "{out}/est.json"]],
    "est.json": [["export-c", "{robot}", "--beta", "{in}", "-o", "{out}"], ["export-numpy", "{robot}", "--beta", "{in}", "-o", "{out}"],
                 ["check", "{robot}", "{in}"]],
}
DATA_ROBOT = "elbow3"
VERDICT_COMMANDS = ("verify", "check", "validate")
"""Commands whose exit code 1 is a verdict printed as a table (a FAIL, an infeasible estimate,
a posture not held), not an error."""
LEARNED_SOURCES = [f"learned{k}.json" for k in LEARNED] + ["sim.csv"]
"""The learned-model surfaces: every stored model kind, and the data of learn/predict/evaluate/compare."""


@dataclass
class Ctx:
    kind: str
    sentinel: Path


@dataclass
class Result:
    outcome: str
    command: list
    source: str
    mutator: str
    detail: str = ""


def seeds_inputs(work: Path, *, erd: bool) -> dict[str, tuple[str, bytes]]:
    """``name -> (kind, bytes)``: the bundled robots, and the CSVs/JSON gravsym writes."""
    out = {}
    for n in SMALL_ROBOTS:
        p = REPO / "robots" / n
        if p.exists():
            out[n] = (p.suffix[1:], p.read_bytes())
    if erd:
        sys.path.insert(0, str(REPO))
        from gravsym.io import example_robot_data_dir

        d = example_robot_data_dir()
        for rel in ("ur_description/urdf/ur5_robot.urdf", "panda_description/urdf/panda.urdf"):
            if d is not None and (d / rel).exists():
                out[Path(rel).name] = ("urdf", (d / rel).read_bytes())
    gen = work / "seed"
    gen.mkdir()
    for argv in (["simulate", DATA_ROBOT, "-o", str(gen / "sim.csv"), "--count", "40"],
                 ["plan", DATA_ROBOT, "-o", str(gen / "plan.csv")],
                 ["identify", DATA_ROBOT, str(gen / "sim.csv"), "-o", str(gen / "est.json")],
                 *[["learn", str(gen / "sim.csv"), *opts, "-o", str(gen / f"learned{k}.json")] for k, opts in LEARNED.items()]):
        code, _, err, exc = _inprocess(argv, gen, 120)
        if code != 0:
            raise RuntimeError(f"seed command {argv} failed: {err or exc}")
    # a measured plan: the plan's postures with torques (simulated: the model's at its beta)
    plan = (gen / "plan.csv").read_text().splitlines()
    meas = [plan[0] + ",tau"] + [row + f",{0.5 + 0.1 * k:.3f}" for k, row in enumerate(plan[1:])]
    (gen / "meas.csv").write_text("\n".join(meas) + "\n")
    for n in DATA_COMMANDS:
        out[n] = (Path(n).suffix[1:], (gen / n).read_bytes())
    return out


class _Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise _Timeout()


def _inprocess(argv, cwd: Path, limit: float):
    """``(exit code, stdout, stderr, traceback text or None)``; code None on time-out."""
    from gravsym.cli import main

    root = logging.getLogger()
    for h in list(root.handlers):
        root.removeHandler(h)
    out, err = io.StringIO(), io.StringIO()
    old = os.getcwd()
    os.chdir(cwd)
    prev = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, limit)
    tb = None
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main([str(a) for a in argv])
            except SystemExit as exc:  # argparse
                code = exc.code if isinstance(exc.code, int) else 2
    except _Timeout:
        code = None
    except BaseException:  # noqa: BLE001 - that is what we look for
        code, tb = -1, traceback.format_exc()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, prev)
        os.chdir(old)
        for h in list(root.handlers):
            root.removeHandler(h)
    return code, out.getvalue(), err.getvalue(), tb


def _subprocess(argv, cwd: Path, limit: float):
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    try:
        r = subprocess.run([sys.executable, "-m", "gravsym", *map(str, argv)], cwd=cwd, capture_output=True,
                           text=True, errors="replace", timeout=limit, env=env)
    except subprocess.TimeoutExpired:
        return None, "", "", None
    tb = r.stderr if "Traceback (most recent call last)" in r.stderr else None
    return r.returncode, r.stdout, r.stderr, tb


def _compiles(out: Path) -> str:
    """An empty string when every generated .h and .py in ``out`` compiles, else the reason."""
    cc = shutil.which("cc") or shutil.which("gcc")
    for p in sorted(out.rglob("*")):
        if p.suffix == ".py":
            try:
                compile(p.read_text(encoding="utf-8"), str(p), "exec")  # compile only: never run it
            except (SyntaxError, ValueError, UnicodeDecodeError) as exc:
                return f"{p.name}: {type(exc).__name__}: {exc}"
        elif p.suffix == ".h" and cc:
            src = p.with_suffix(".fuzz.c")
            src.write_text(f'#include "{p.name}"\nint main(void) {{ return 0; }}\n')
            r = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-fsyntax-only", str(src)],
                               capture_output=True, text=True, timeout=60)
            src.unlink()
            if r.returncode != 0:
                return f"{p.name}: {r.stderr.strip().splitlines()[0] if r.stderr.strip() else 'cc failed'}"
    return ""


def _snapshot(d: Path, skip: Path) -> set[str]:
    return {str(p.relative_to(d)) for p in d.rglob("*") if skip not in p.parents and p != skip}


def classify(code, stdout, stderr, tb, *, command, out: Path, sentinel: Path, stray: set[str]) -> tuple[str, str]:
    if sentinel.exists():
        return "executed", str(sentinel)
    if code is None:
        return "hang", ""
    if tb:
        last = [line for line in tb.strip().splitlines() if line.strip()][-1]
        where = re.findall(r'File "([^"]*gravsym[^"]*)", line (\d+)', tb)
        return "traceback", last[:200] + (f" (at {Path(where[-1][0]).name}:{where[-1][1]})" if where else "")
    if stray:
        return "stray", ", ".join(sorted(stray))[:200]
    lines = [line for line in stderr.splitlines() if line.strip()]
    written = [str(p.relative_to(out)) for p in out.rglob("*")] if out.exists() else []
    noise = [line for line in lines if not line.startswith("gravsym: warning:")]
    if code == 0 or (code == 1 and command[0] in VERDICT_COMMANDS):
        bad = _compiles(out) if code == 0 and out.exists() else ""
        if bad:
            return "bad-output", bad
        if noise:
            return "noisy", f"exit {code}; stderr: {noise[0][:150]}"
        return ("success", "") if code == 0 else ("verdict", stdout.strip().splitlines()[-1] if stdout.strip() else "")
    errors = [line for line in lines if line.startswith("gravsym: error:")]
    others = [line for line in lines if not line.startswith(("gravsym: error:", "gravsym: warning:"))]
    if code == 2 and len(errors) == 1 and not others and not written:
        return "refusal", errors[0][:200]
    return "messy", f"exit {code}; stderr {len(stderr)} chars: {(others or errors or [''])[0][:150]}; written {written[:3]}"


def run_case(k: int, src: str, kind: str, data: bytes, mut: str, template: list, rng: random.Random, work: Path,
             *, limit: float, runner) -> Result:
    """One run: mutate ``data`` with ``mut``, run ``template`` on it in a fresh folder, classify."""
    case = work / f"run{k:05d}"
    case.mkdir()
    sentinel = case / "SENTINEL"
    mutated = MUTATORS[mut](data, rng, Ctx(kind, sentinel))
    inp = case / f"input{Path(src).suffix}"
    inp.write_bytes(mutated)
    out = case / "out"
    argv = [a.format(**{"in": inp, "out": out, "robot": DATA_ROBOT, "seed": work / "seed"}) for a in template]
    before = _snapshot(case, out)
    code, stdout, stderr, tb = runner(argv, case, limit)
    stray = _snapshot(case, out) - before - {"SENTINEL"}
    outcome, detail = classify(code, stdout, stderr, tb, command=template, out=out, sentinel=sentinel, stray=stray)
    if outcome in FAILURES and os.environ.get("GRAVSYM_FUZZ_KEEP"):
        keep = REPO / "bench" / "fuzz-failures"
        keep.mkdir(exist_ok=True)
        shutil.copy(inp, keep / f"run{k}-{mut}{inp.suffix}")
    shutil.rmtree(case, ignore_errors=True)
    return Result(outcome, template, src, mut, detail)


def run(runs: int, seed: int, *, limit: float = 60.0, use_subprocess: bool = False, erd: bool = False,
        mutators=None, sources=None, log=print) -> list[Result]:
    """``runs`` seeded random (input, mutation, command) runs; the list of results."""
    rng = random.Random(seed)
    results = []
    runner = _subprocess if use_subprocess else _inprocess
    with tempfile.TemporaryDirectory(prefix="gravsym-fuzz-") as tmp:
        work = Path(tmp)
        inputs = seeds_inputs(work, erd=erd)
        names = sorted(n for n in inputs if sources is None or n in sources)
        muts = sorted(mutators or MUTATORS)
        for k in range(runs):
            src = rng.choice(names)
            kind, data = inputs[src]
            mut = rng.choice(muts)
            template = rng.choice(DATA_COMMANDS.get(src, DESCRIPTION_COMMANDS))
            r = run_case(k, src, kind, data, mut, template, rng, work, limit=limit, runner=runner)
            results.append(r)
            if r.outcome in FAILURES:
                log(f"[{k}] {r.outcome}: {' '.join(template)} on {src} mutated by {mut}: {r.detail}")
    return results


def every_command(seed: int, mutators, *, robot: str = "elbow3_mdh.toml", limit: float = 60.0) -> list[Result]:
    """Every subcommand on ``robot`` and on the written CSV/JSON, once per mutator (seeded)."""
    rng = random.Random(seed)
    results = []
    with tempfile.TemporaryDirectory(prefix="gravsym-fuzz-") as tmp:
        work = Path(tmp)
        inputs = seeds_inputs(work, erd=False)
        cases = [(robot, t) for t in DESCRIPTION_COMMANDS] + [(n, t) for n, ts in DATA_COMMANDS.items() for t in ts]
        k = 0
        for src, template in cases:
            for mut in mutators:
                kind, data = inputs[src]
                results.append(run_case(k, src, kind, data, mut, template, rng, work, limit=limit, runner=_inprocess))
                k += 1
    return results


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--limit", type=float, default=60.0, help="seconds per run (default 60)")
    p.add_argument("--subprocess", action="store_true", help="run each command as python -m gravsym")
    p.add_argument("--erd", action="store_true", help="also mutate example-robot-data's UR5 and Panda URDFs")
    p.add_argument("--mutators", nargs="*", choices=sorted(MUTATORS))
    p.add_argument("--learned", action="store_true", help="only the learned-model files and data (LEARNED_SOURCES)")
    a = p.parse_args(argv)
    sys.path.insert(0, str(REPO))
    results = run(a.runs, a.seed, limit=a.limit, use_subprocess=a.subprocess, erd=a.erd, mutators=a.mutators,
                  sources=LEARNED_SOURCES if a.learned else None)
    counts = Counter(r.outcome for r in results)
    print(f"{len(results)} runs (seed {a.seed}): " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    by = Counter((r.outcome, r.source, r.mutator) for r in results if r.outcome in FAILURES)
    for (o, s, m), n in sorted(by.items()):
        print(f"  {o:<10} {s:<26} {m:<18} x{n}")
    return 1 if any(r.outcome in FAILURES for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
