"""Generated code against Pinocchio: ns per gravity call in C, batch throughput in NumPy.

For each robot, in one run on this machine:

1. ``<prefix>_gravity`` from the generated C header (``bench/harness/gen_gravity.c``, gcc -O2,
   double and float) and ``pinocchio::computeGeneralizedGravity`` on the same URDF
   (``bench/harness/pin_gravity.cpp``, g++ -O2 against Pinocchio's wheel, double and float),
   timed over the same M seeded random configurations inside the joint limits: ns per call,
   best of 5 repetitions; the ratio Pinocchio / generated; the largest difference between the
   two (the C harness reads the torques the Pinocchio harness writes).
2. Operation counts of the generated gravity routine.
3. The generated NumPy module's ``gravity(Q)`` on a batch against a Python loop over
   ``pinocchio.computeGeneralizedGravity``, configurations per second (the vectorised code, no
   extension beside it); and ns per configuration of the batch through the compiled extension
   (the default with it beside the module, and the extension itself) against the vectorised code
   and the C header's own ns per call of part 1.
4. One configuration per call from Python, us per call (best of 5 over the same configurations):
   the NumPy module's vectorised code on a 1-D ``q`` (the path before issue 22), the scalar
   module ``<prefix>_gravity_scalar.gravity(list)``, the compiled extension
   ``<prefix>_gravity_ext.gravity(q)``, the default ``<prefix>_gravity.gravity(q)`` (dispatching to
   the extension; and without it, to the scalar module), and Pinocchio's binding
   ``computeGeneralizedGravity(model, data, q)`` with ``data`` reused, the anchor: ratios are
   Pinocchio's time over each row's.

    .venv/bin/python bench/codegen.py                      # panda and ur5
    .venv/bin/python bench/codegen.py --robots ur5
    .venv/bin/python bench/codegen.py --seconds 2 --rebuild
    .venv/bin/python bench/codegen.py --runs 10                # min / median / max over 10 runs

Binaries are cached in bench/.build/ (keyed by source, flags and compiler); the Pinocchio
harness takes a minute or two to compile the first time. It needs the cmeel-eigen and
cmeel-urdfdom-headers wheels (``.venv/bin/pip install cmeel-eigen cmeel-urdfdom-headers``).
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import gravsym  # noqa: E402
from gravsym.derivation.base import random_configurations  # noqa: E402
from gravsym.derivation.kinematics import coordinate_jacobian  # noqa: E402

HARNESS = Path(__file__).resolve().parent / "harness"
BUILD = Path(__file__).resolve().parent / ".build"
PIN_DEFINES = [
    "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "-DBOOST_MPL_LIMIT_LIST_SIZE=30",
    "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "-DPINOCCHIO_WITH_URDFDOM",
]
PIN_LIBS = ["-lpinocchio_default", "-lpinocchio_parsers", "-lurdfdom_model"]
FLOOR_TARGET = 1.3
"""Issue 34: the generated gravity routine at -O2 within this factor of its own sincos calls alone."""


class Skip(Exception):
    """A part of the benchmark that cannot run here; the message says why."""


# ----------------------------------------------------------------------------- building


def _compiler_id(cc: str) -> str:
    try:
        return subprocess.run([cc, "--version"], capture_output=True, text=True, check=True).stdout.splitlines()[0]
    except (OSError, subprocess.CalledProcessError, IndexError):
        raise Skip(f"compiler {cc!r} not found") from None


def build(
    name: str, cc: str, source: Path, flags: list[str], extra_inputs: list[Path] = (), rebuild: bool = False
) -> Path:
    """Compile ``source`` to ``bench/.build/<name>-<hash>``, reusing a binary built from the same
    source, inputs, flags and compiler. Raises :class:`Skip` with the compiler's errors."""
    h = hashlib.sha256()
    for part in [_compiler_id(cc), *flags, source.read_text(), *(p.read_text() for p in extra_inputs)]:
        h.update(part.encode() + b"\0")
    out = BUILD / f"{name}-{h.hexdigest()[:16]}"
    if out.exists() and not rebuild:
        return out
    BUILD.mkdir(parents=True, exist_ok=True)
    gitignore = BUILD.parent / ".gitignore"
    if not gitignore.exists():
        gitignore.write_text(".build/\n")
    for old in BUILD.glob(f"{name}-*"):  # one binary per harness variant
        old.unlink()
    tmp = out.with_suffix(".tmp")
    cmd = [cc, str(source), "-o", str(tmp), *flags]
    t = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        errors = [ln for ln in res.stderr.splitlines() if "error" in ln][:5] or res.stderr.splitlines()[-5:]
        raise Skip(f"{name} does not compile:\n      " + "\n      ".join(errors))
    tmp.replace(out)
    print(f"  built {out.relative_to(ROOT)} in {time.perf_counter() - t:.0f} s", file=sys.stderr)
    return out


def cmeel_prefix() -> Path:
    import pinocchio

    p = Path(pinocchio.__file__).resolve()
    for parent in p.parents:
        if parent.name == "cmeel.prefix":
            return parent
    raise Skip(f"no cmeel.prefix above {p}: Pinocchio is not the pip wheel")


def pin_harness(with_float: bool, inline: bool, rebuild: bool) -> Path:
    """The Pinocchio harness. By default double-precision algorithms come from the wheel's
    libpinocchio_default (PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION, as Pinocchio's CMake target
    sets for its users); ``inline`` compiles them in the harness at -O2 instead. Float is
    always instantiated in the harness (the library has double only)."""
    pre = cmeel_prefix()
    inc = pre / "include"
    for sub, pkg in (("eigen3", "cmeel-eigen"), ("urdfdom_headers", "cmeel-urdfdom-headers")):
        if not (inc / sub).is_dir():
            raise Skip(f"{inc / sub} missing: {Path(sys.executable).parent / 'pip'} install {pkg}")
    flags = [
        "-O2",
        "-std=c++17",
        f"-I{inc}",
        f"-I{inc / 'eigen3'}",
        f"-I{inc / 'urdfdom_headers'}",
        *PIN_DEFINES,
        *([] if inline else ["-DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION"]),
        f"-DPIN_WITH_FLOAT={int(with_float)}",
        f"-L{pre / 'lib'}",
        f"-Wl,-rpath,{pre / 'lib'}",
        *PIN_LIBS,
    ]
    name = "pin_gravity" + ("_inline" if inline else "_lib") + ("_float" if with_float else "_double")
    return build(name, "g++", HARNESS / "pin_gravity.cpp", flags, rebuild=rebuild)


def gen_harness(header: Path, prefix: str, real: str, rebuild: bool, real_type: str | None = None) -> Path:
    flags = [
        "-O2",
        "-std=c99",
        "-Wall",
        f'-DGEN_HEADER="{header}"',
        f"-DGEN_PREFIX={prefix}",
        f"-DGEN_UPPER={prefix.upper()}",
        f"-DGEN_REAL={real_type or real}",
        "-lm",
    ]
    return build(f"gen_gravity_{prefix}_{real}", "gcc", HARNESS / "gen_gravity.c", flags, [header], rebuild=rebuild)


def run(binary: Path, *args) -> dict[str, float]:
    res = subprocess.run([str(binary), *map(str, args)], capture_output=True, text=True)
    if res.returncode != 0:
        raise Skip(f"{binary.name} failed ({res.returncode}): {res.stderr.strip()[-300:]}")
    out = {}
    for line in res.stdout.splitlines():
        k, _, v = line.partition("=")
        out[k.strip()] = float(v)
    return out


# ----------------------------------------------------------------------------- configurations


class Robot:
    """One robot: the model, the seeded configurations and their Pinocchio counterparts."""

    def __init__(self, name: str, M: int, seed: int):
        import pinocchio as pin
        import sympy as sp

        self.name = name
        self.urdf = str(gravsym.io.resolve(name))
        t = time.perf_counter()
        self.model = gravsym.derive(gravsym.load(name))
        self.derive_s = time.perf_counter() - t
        desc = self.model.description
        self.N, self.B = self.model.dof, self.model.base.count
        self.Q = random_configurations(self.model, M, np.random.default_rng(seed), within_limits=True)

        self.pm = pin.buildModelFromUrdf(self.urdf)
        self.pdata = self.pm.createData()
        theta = sp.lambdify([list(self.model.q)], list(desc.joint_coordinates()), modules="numpy")
        J = np.array(coordinate_jacobian(desc).evalf(), dtype=float)  # n_tree x N, d theta / d q
        # tau (ours) = P g (Pinocchio's), P = J^T placed on Pinocchio's velocity indices
        self.P = np.zeros((self.N, self.pm.nv))
        pin_q = []
        for k, j in enumerate(desc.joints):
            jm = self.pm.joints[self.pm.getJointId(j.name)]
            if jm.nv != 1:
                raise Skip(f"{name}: joint {j.name} has nv={jm.nv} in Pinocchio")
            self.P[:, jm.idx_v] += J[k]
            pin_q.append((k, jm.idx_q, jm.nq))
        TH = np.column_stack(np.broadcast_arrays(*theta(self.Q.T), self.Q[:, 0]))[:, : len(desc.joints)]
        self.Qp = np.tile(pin.neutral(self.pm), (M, 1))
        for k, iq, nq in pin_q:
            if nq == 2:  # continuous joint: (cos, sin)
                self.Qp[:, iq], self.Qp[:, iq + 1] = np.cos(TH[:, k]), np.sin(TH[:, k])
            else:
                self.Qp[:, iq] = TH[:, k]

    @property
    def prefix(self) -> str:
        return self.name

    def write_inputs(self, d: Path) -> tuple[Path, Path]:
        q = d / f"{self.name}_q.bin"
        with q.open("wb") as f:
            np.array(self.Q.shape, dtype=np.int32).tofile(f)
            np.ascontiguousarray(self.Q, dtype=np.float64).tofile(f)
        qp = d / f"{self.name}_pin_q.bin"
        with qp.open("wb") as f:
            np.array([*self.Qp.shape, *self.P.shape], dtype=np.int32).tofile(f)
            np.ascontiguousarray(self.Qp, dtype=np.float64).tofile(f)
            np.ascontiguousarray(self.P, dtype=np.float64).tofile(f)
        return q, qp

    def pinocchio_tau(self, Qp: np.ndarray) -> np.ndarray:
        import pinocchio as pin

        return np.array([self.P @ pin.computeGeneralizedGravity(self.pm, self.pdata, q) for q in Qp])


# ----------------------------------------------------------------------------- parts


def native(robot: Robot, work: Path, args) -> dict:
    """ns per call in C (generated, double and float) and C++ (Pinocchio), and the differences."""
    res: dict = {"notes": []}
    q_bin, qp_bin = robot.write_inputs(work)
    ref = work / f"{robot.name}_pin_tau.bin"
    per_rep = args.seconds / 5
    pin_bin = None
    if not args.no_pinocchio:
        try:
            try:
                pin_bin = pin_harness(not args.no_pin_float, args.pin_inline, args.rebuild)
            except Skip as e:
                if args.no_pin_float:
                    raise
                res["notes"].append(f"Pinocchio float harness: {e}; double only")
                pin_bin = pin_harness(False, args.pin_inline, args.rebuild)
            out = run(pin_bin, robot.urdf, qp_bin, ref, per_rep)
            res["pin_double"] = out["double_ns_per_call"]
            res["pin_float"] = out.get("float_ns_per_call")
            res["pin_float_diff"] = out.get("float_max_abs_diff")
            # the C++ harness's reference must be Python Pinocchio's (same URDF, same q)
            check = robot.pinocchio_tau(robot.Qp[:50])
            written = np.fromfile(ref, dtype=np.float64, offset=8).reshape(-1, robot.N)[:50]
            if not np.allclose(written, check, rtol=0, atol=1e-9):
                res["notes"].append("C++ Pinocchio and Python Pinocchio disagree")
        except Skip as e:
            res["notes"].append(f"Pinocchio C++ harness skipped: {e}")
            ref = None
    else:
        ref = None
    try:
        from gravsym.codegen.c import c_header
    except ImportError as e:
        res["notes"].append(f"generated C skipped: gravsym.codegen.c not available ({e})")
        return res
    for real in ("double", "float"):
        hdir = BUILD / "headers" / real  # a fixed path, so that the cached binary is reused
        hdir.mkdir(parents=True, exist_ok=True)
        files = c_header(robot.model, real=real, prefix=robot.prefix)
        for fname, text in files.items():
            (hdir / fname).write_text(text)
        header = hdir / f"{robot.prefix}_gravity.h"
        try:
            binary = gen_harness(header, robot.prefix, real, args.rebuild)
            out = run(binary, q_bin, ref if ref is not None else "-", per_rep)
        except Skip as e:
            res["notes"].append(f"generated C {real} skipped: {e}")
            continue
        res[f"gen_{real}"] = out["ns_per_call"]
        res[f"gen_{real}_diff"] = out.get("max_abs_diff")
        res[f"gen_{real}_rel"] = out.get("max_rel_diff")
        if real == "double":
            fdir = BUILD / "headers" / "floor"
            fdir.mkdir(parents=True, exist_ok=True)
            fh = fdir / f"{robot.prefix}_gravity.h"
            fh.write_text(floor_header(header.read_text(), robot.prefix))
            try:
                res["floor_double"] = run(
                    gen_harness(fh, robot.prefix, "double_floor", args.rebuild, real_type="double"), q_bin, "-", per_rep
                )["ns_per_call"]
            except Skip as e:
                res["notes"].append(f"sincos floor skipped: {e}")
    return res


def floor_header(text: str, prefix: str) -> str:
    """The header with ``<prefix>_gravity`` cut down to its sine and cosine calls (their sum
    goes to tau[0], so that none is optimised away): the floor of the routine's time."""
    start = text.index(f"static inline void {prefix}_gravity(")
    end = text.index("\n}\n", start)
    body = text[start:end].split("\n")
    keep = [ln for ln in body[:2]] + [
        ln
        for ln in body[2:]
        if "SINCOS" in ln
        or ln.strip().startswith(f"{prefix}_real s")
        or "(void)" in ln
        or (" = sin" in ln or " = cos" in ln)
    ]
    names = [v.strip(" &);") for ln in keep if "SINCOS" in ln for v in ln.split(",") if v.strip().startswith("&")]
    names += [ln.split("=")[0].split()[-1] for ln in keep if " = sin" in ln or " = cos" in ln]
    n = text[text.index(f"#define {prefix.upper()}_N ") :].split()[2]
    keep.append(f"    tau[0] = {' + '.join(names) or '0.0'};")
    keep += [f"    tau[{i}] = 0.0;" for i in range(1, int(n))]
    return text[:start] + "\n".join(keep) + text[end:]


def numpy_part(robot: Robot, work: Path, args) -> dict:
    """Configurations per second: generated NumPy module on a batch, Python loop over Pinocchio."""
    import pinocchio as pin

    res: dict = {"notes": []}
    rng = np.random.default_rng(args.seed + 1)
    n_loop = min(args.pin_loop, len(robot.Qp))
    Qp = robot.Qp[:n_loop]
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        for q in Qp:
            pin.computeGeneralizedGravity(robot.pm, robot.pdata, q)
        best = min(best, time.perf_counter() - t)
    res["pin_loop"] = n_loop / best
    try:
        from gravsym.codegen.numpy import numpy_module
    except ImportError as e:
        res["notes"].append(f"NumPy module skipped: gravsym.codegen.numpy not available ({e})")
        return res
    files = numpy_module(robot.model, prefix=robot.prefix)
    d = work / "numpy"
    d.mkdir(exist_ok=True)
    for fname, text in files.items():
        (d / fname).write_text(text)
    path = d / f"{robot.prefix}_gravity.py"
    spec = importlib.util.spec_from_file_location(f"_bench_{robot.prefix}_gravity", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    Qb = random_configurations(robot.model, args.batch, rng, within_limits=True)
    mod.gravity(Qb[:10])  # warm-up
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        tau = mod.gravity(Qb)
        best = min(best, time.perf_counter() - t)
    res["numpy_batch"] = args.batch / best
    res["numpy_batch_ns"] = best / args.batch * 1e9
    res["numpy_diff"] = float(np.abs(mod.gravity(robot.Q[:n_loop]) - robot.pinocchio_tau(Qp)).max())
    assert tau.shape == (args.batch, robot.N)
    return res


def _per_call(fn, items, reps: int = 5) -> float:
    """us per call of ``fn(x)`` over ``items``, best of ``reps`` passes (the loop is the same
    for every row, the anchor included)."""
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        for x in items:
            fn(x)
        best = min(best, time.perf_counter() - t)
    return best / len(items) * 1e6


def single_part(robot: Robot, work: Path, args) -> dict:
    """us per single-configuration call from Python: the NumPy module's vectorised code, the
    scalar module, the compiled extension, the default dispatch (with and without the
    extension) and Pinocchio's binding."""
    import pinocchio as pin

    res: dict = {"notes": []}
    try:
        from gravsym.codegen.extension import NotBuilt, build_extension, extension_filename, extension_source
        from gravsym.codegen.numpy import numpy_module
        from gravsym.codegen.scalar import scalar_module
    except ImportError as e:
        res["notes"].append(f"single calls skipped: {e}")
        return res
    p = robot.prefix
    dirs = {k: work / f"single_{k}" for k in ("numpy", "scalar", "ext")}
    for k, d in dirs.items():
        d.mkdir(exist_ok=True)
        files = dict(numpy_module(robot.model, prefix=p))
        if k != "numpy":
            files.update(scalar_module(robot.model, prefix=p))
        for fname, text in files.items():
            (d / fname).write_text(text)
    try:
        t = time.perf_counter()
        so = build_extension(extension_source(robot.model, prefix=p), p)
        res["ext_build_s"] = time.perf_counter() - t
        (dirs["ext"] / extension_filename(p)).write_bytes(so)
    except NotBuilt as e:
        res["notes"].append(f"compiled extension not built: {e}")

    def load(path: Path, name: str):
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod

    mods = {k: load(d / f"{p}_gravity.py", f"_bench_single_{k}_{p}") for k, d in dirs.items()}
    n = min(args.single, len(robot.Q))
    Q = [np.ascontiguousarray(q) for q in robot.Q[:n]]
    QL = [q.tolist() for q in Q]
    Qp = [np.ascontiguousarray(q) for q in robot.Qp[:n]]
    res["single_pin"] = _per_call(lambda q: pin.computeGeneralizedGravity(robot.pm, robot.pdata, q), Qp)
    assert mods["numpy"].SINGLE_CALL is None
    res["single_numpy"] = _per_call(mods["numpy"].gravity, Q)
    scalar = load(dirs["scalar"] / f"{p}_gravity_scalar.py", f"_bench_scalar_{p}")
    res["single_scalar"] = _per_call(scalar.gravity, QL)
    res["single_default_scalar"] = _per_call(mods["scalar"].gravity, Q)
    res["single_default_scalar_via"] = mods["scalar"].SINGLE_CALL
    if mods["ext"].SINGLE_CALL == extension_filename(p):
        ext = mods["ext"]._SINGLE
        res["single_ext"] = _per_call(ext.gravity, Q)
        res["single_default"] = _per_call(mods["ext"].gravity, Q)
        ref = np.array([robot.P @ pin.computeGeneralizedGravity(robot.pm, robot.pdata, q) for q in Qp])
        res["single_diff"] = float(np.abs(np.array([mods["ext"].gravity(q) for q in Q]) - ref).max())
        # the batch through the extension (the same configurations as numpy_part's batch)
        Qb = random_configurations(robot.model, args.batch, np.random.default_rng(args.seed + 1), within_limits=True)
        for key, fn in (("batch_ext_ns", ext.gravity), ("batch_default_ns", mods["ext"].gravity)):
            fn(Qb[:10])
            best = np.inf
            for _ in range(5):
                t = time.perf_counter()
                fn(Qb)
                best = min(best, time.perf_counter() - t)
            res[key] = best / args.batch * 1e9
        res["batch_diff"] = float(np.abs(mods["ext"].gravity(Qb) - mods["numpy"].gravity(Qb)).max())
    else:
        res["notes"].append(f"the default single call is served by {mods['ext'].SINGLE_CALL}, not the extension")
    return res


# ----------------------------------------------------------------------------- table


def _f(v, fmt: str, width: int) -> str:
    return f"{'-':>{width}}" if v is None else f"{v:{width}{fmt}}"


def _spread(vals, fmt: str) -> str:
    """``min / median / max`` of ``vals``, or ``-`` for none."""
    if not vals:
        return "-"
    return " / ".join(f"{v:{fmt}}" for v in (min(vals), float(np.median(vals)), max(vals)))


def _ratio(a, b, width: int) -> str:
    return f"{'-':>{width}}" if a is None or b is None else f"{a / b:{width - 1}.1f}x"


def main(argv=None) -> int:
    return _recorded(argv)


def _main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["panda", "ur5"])
    ap.add_argument("--configs", type=int, default=10000, help="M configurations for the C/C++ timing (default 10000)")
    ap.add_argument(
        "--seconds", type=float, default=0.5, help="timed seconds per measurement, over 5 repetitions (default 0.5)"
    )
    ap.add_argument("--batch", type=int, default=100000, help="NumPy batch size (default 10^5)")
    ap.add_argument(
        "--pin-loop", type=int, default=10000, help="configurations in the Python Pinocchio loop (default 10^4)"
    )
    ap.add_argument("--single", type=int, default=2000, help="configurations of the single-call timing (default 2000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-pinocchio", action="store_true", help="skip the C++ Pinocchio harness")
    ap.add_argument("--no-pin-float", action="store_true", help="build the Pinocchio harness for double only")
    ap.add_argument(
        "--pin-inline",
        action="store_true",
        help="compile Pinocchio's double algorithms into the harness at -O2 instead of using libpinocchio_default",
    )
    ap.add_argument("--rebuild", action="store_true", help="ignore cached binaries in bench/.build/")
    ap.add_argument(
        "--runs",
        type=int,
        default=1,
        help="repeat the C/C++ timing K times, robots in turn (each run best of 5 as always), and print "
        "min, median and max over the runs (default 1)",
    )
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error("--runs must be at least 1")

    rows = []
    with tempfile.TemporaryDirectory(prefix="gravsym-bench-") as tmp:
        for name in args.robots:
            print(f"{name}: deriving, building, timing ...", file=sys.stderr)
            work = Path(tmp) / name
            work.mkdir()
            try:
                robot = Robot(name, args.configs, args.seed)
            except Skip as e:
                rows.append((name, None, {"notes": [str(e)]}, {"notes": []}, None))
                continue
            nat = native(robot, work, args)
            nat["runs"] = [nat]
            try:
                from gravsym.codegen.c import operation_counts

                ops = operation_counts(robot.model)
            except ImportError:
                ops = None
            npy = numpy_part(robot, work, args)
            single = single_part(robot, work, args)
            npy["notes"] += single.pop("notes")
            npy.update(single)
            rows.append((name, robot, nat, npy, ops))
        for k in range(1, args.runs):  # robots in turn, so that a slow spell of the machine hits all of them
            for name, robot, nat, _, _ in rows:
                if robot is not None:
                    print(f"{name}: run {k + 1} of {args.runs} ...", file=sys.stderr)
                    nat["runs"].append(native(robot, Path(tmp) / name, args))

    print(
        f"\nns per gravity call, best of 5, M = {args.configs} configurations inside the joint limits "
        f"(gcc/g++ -O2; Pinocchio {_pin_version()}, double "
        + ("compiled in the harness" if args.pin_inline else "from libpinocchio_default")
        + ", float compiled in the harness)"
    )
    w = 9
    print(
        f"{'robot':<6} {'N':>2} {'B':>3} | {'gen dbl':>{w}} {'pin dbl':>{w}} {'pin/gen':>{w - 1}} | "
        f"{'gen flt':>{w}} {'pin flt':>{w}} {'pin/gen':>{w - 1}} | {'|diff| dbl':>10} {'rel dbl':>8} {'|diff| flt':>10} {'rel flt':>8}"
    )
    for name, robot, nat, _, _ in rows:
        if robot is None:
            print(f"{name:<6} skipped")
            continue
        print(
            f"{name:<6} {robot.N:>2} {robot.B:>3} | {_f(nat.get('gen_double'), '.1f', w)} {_f(nat.get('pin_double'), '.1f', w)} "
            f"{_ratio(nat.get('pin_double'), nat.get('gen_double'), w - 1)} | {_f(nat.get('gen_float'), '.1f', w)} "
            f"{_f(nat.get('pin_float'), '.1f', w)} {_ratio(nat.get('pin_float'), nat.get('gen_float'), w - 1)} | "
            f"{_f(nat.get('gen_double_diff'), '.1e', 10)} {_f(nat.get('gen_double_rel'), '.0e', 8)} "
            f"{_f(nat.get('gen_float_diff'), '.1e', 10)} {_f(nat.get('gen_float_rel'), '.0e', 8)}"
        )
    print(
        "  |diff|: max abs difference to Pinocchio double (N m), rel: divided by max |tau|; "
        "pin flt vs pin dbl max |diff|: "
        + ", ".join(f"{n} {_f(nat.get('pin_float_diff'), '.1e', 0)}" for n, r, nat, _, _ in rows if r is not None)
    )

    print(
        "\nfloor (double): the gravity routine's sincos calls alone, same harness and run; "
        f"target gen/floor <= {FLOOR_TARGET}x (issue 34)"
    )
    print(f"{'robot':<6} {'gen dbl':>{w}} {'floor':>{w}} {'gen/floor':>10} {'target':>8} {'pin/gen':>8}")
    for name, robot, nat, _, _ in rows:
        if robot is None:
            continue
        gen, flo = nat.get("gen_double"), nat.get("floor_double")
        met = "-" if gen is None or flo is None else ("met" if gen / flo <= FLOOR_TARGET else "missed")
        print(
            f"{name:<6} {_f(gen, '.1f', w)} {_f(flo, '.1f', w)} {'-' if met == '-' else f'{gen / flo:.2f}x':>10} {met:>8} "
            f"{_ratio(nat.get('pin_double'), gen, 8)}"
        )

    if args.runs > 1:
        print(f"\nover {args.runs} runs (each best of 5): min / median / max (double)")
        print(
            f"{'robot':<6} {'gen dbl ns':>20} {'pin dbl ns':>22} {'pin/gen':>20} {'floor ns':>20} {'gen/floor':>17} "
            f"{'best/best':>10} {'gen/floor best':>15}"
        )
        for name, robot, nat, _, _ in rows:
            if robot is None:
                continue
            runs = nat["runs"]
            gen = [r["gen_double"] for r in runs if r.get("gen_double")]
            pin = [r["pin_double"] for r in runs if r.get("pin_double")]
            flo = [r["floor_double"] for r in runs if r.get("floor_double")]
            ratio = [r["pin_double"] / r["gen_double"] for r in runs if r.get("pin_double") and r.get("gen_double")]
            gf = [r["gen_double"] / r["floor_double"] for r in runs if r.get("gen_double") and r.get("floor_double")]
            best = f"{min(pin) / min(gen):9.1f}x" if gen and pin else f"{'-':>10}"
            gf_best = f"{min(gen) / min(flo):.2f}x of {FLOOR_TARGET}x" if gen and flo else "-"
            print(
                f"{name:<6} {_spread(gen, '.1f'):>20} {_spread(pin, '.0f'):>22} {_spread(ratio, '.1f'):>20} "
                f"{_spread(flo, '.1f'):>20} {_spread(gf, '.2f'):>17} {best} {gf_best:>15}"
            )
        print(
            "  pin/gen and gen/floor are per run; best/best: Pinocchio's fastest run over the generated code's fastest. "
            "A busy spell of the\n  machine slows whichever binary runs in it, so the spread is the machine's; "
            "the fastest runs are the code's."
        )

    print("\noperation counts of the generated gravity routine")
    print(f"{'robot':<6} {'mul':>6} {'add':>6} {'trig':>6}")
    for name, robot, _, _, ops in rows:
        if robot is None:
            continue
        if ops is None:
            print(f"{name:<6} skipped: gravsym.codegen.c.operation_counts not available")
        else:
            print(f"{name:<6} {ops['mul']:>6} {ops['add']:>6} {ops['trig']:>6}")

    print(
        f"\nconfigurations per second: generated NumPy gravity(Q) on a batch of {args.batch}, "
        f"Python loop over pinocchio.computeGeneralizedGravity on {args.pin_loop}"
    )
    print(f"{'robot':<6} {'numpy batch':>12} {'pin loop':>12} {'numpy/pin':>10} {'|diff|':>9}")
    for name, robot, _, npy, _ in rows:
        if robot is None:
            continue
        print(
            f"{name:<6} {_f(npy.get('numpy_batch'), ',.0f', 12)} {_f(npy.get('pin_loop'), ',.0f', 12)} "
            f"{_ratio(npy.get('numpy_batch'), npy.get('pin_loop'), 10)} {_f(npy.get('numpy_diff'), '.1e', 9)}"
        )

    print(
        f"\nns per configuration, gravity(Q) on a batch of {args.batch} in one call: the NumPy module with the extension "
        "beside it (default), the extension itself (ext), the vectorised NumPy code (numpy, no extension), the C header "
        "(gen dbl above, same run)"
    )
    print(
        f"{'robot':<6} {'default':>9} {'ext':>9} {'numpy':>9} {'header':>9} | {'dflt/header':>11} {'ext/header':>10} "
        f"{'numpy/dflt':>10} | {'|diff|':>8}"
    )
    for name, robot, nat, npy, _ in rows:
        if robot is None:
            continue
        hdr = nat.get("gen_double")
        print(
            f"{name:<6} {_f(npy.get('batch_default_ns'), '.1f', 9)} {_f(npy.get('batch_ext_ns'), '.1f', 9)} "
            f"{_f(npy.get('numpy_batch_ns'), '.1f', 9)} {_f(hdr, '.1f', 9)} | "
            f"{_ratio(npy.get('batch_default_ns'), hdr, 11)} {_ratio(npy.get('batch_ext_ns'), hdr, 10)} "
            f"{_ratio(npy.get('numpy_batch_ns'), npy.get('batch_default_ns'), 10)} | {_f(npy.get('batch_diff'), '.1e', 8)}"
        )
    print(
        "  default: <prefix>_gravity.gravity(Q), Q float64 (M, N), handed to the extension (the rows in C, the GIL released);\n"
        "  header: <prefix>_gravity in the C harness (a loop over the same kind of configurations); |diff|: default vs the\n"
        "  vectorised code, N m."
    )

    print(
        f"\nus per call from Python, one configuration per call, best of 5 over {args.single} configurations; "
        "pin/x: Pinocchio's binding over the row (same run)"
    )
    cols = [
        ("numpy1d", "single_numpy"),
        ("scalar", "single_scalar"),
        ("dflt-sc", "single_default_scalar"),
        ("ext", "single_ext"),
        ("default", "single_default"),
        ("pin", "single_pin"),
    ]
    print(
        f"{'robot':<6} "
        + " ".join(f"{c:>10}" for c, _ in cols)
        + " | "
        + " ".join(f"{'pin/' + c:>11}" for c, _ in cols[:-1])
        + f" | {'|diff|':>8} {'build s':>8}"
    )
    for name, robot, _, npy, _ in rows:
        if robot is None:
            continue
        pin_us = npy.get("single_pin")
        print(
            f"{name:<6} "
            + " ".join(_f(npy.get(k), ".3f", 10) for _, k in cols)
            + " | "
            + " ".join(_ratio(pin_us, npy.get(k), 11) for _, k in cols[:-1])
            + f" | {_f(npy.get('single_diff'), '.1e', 8)} {_f(npy.get('ext_build_s'), '.2f', 8)}"
        )
    print(
        "  numpy1d: the NumPy module's vectorised code on q of shape (N,) (no single-call file beside it); scalar:\n"
        "  <prefix>_gravity_scalar.gravity(list); dflt-sc: <prefix>_gravity.gravity(q) with only the scalar module beside\n"
        "  it (no compiler); ext: <prefix>_gravity_ext.gravity(q); default: <prefix>_gravity.gravity(q) with the extension\n"
        "  beside it (what export-numpy / generate write); pin: pinocchio.computeGeneralizedGravity(model, data, q), data\n"
        "  reused; |diff|: default vs Pinocchio on the URDF's decimals, N m; build s: compiling the extension."
    )

    notes = [(name, n) for name, _, nat, npy, _ in rows for n in nat["notes"] + npy["notes"]]
    if notes:
        print("\nnotes")
        for name, n in notes:
            print(f"  {name}: {n}")
    return 0


def _pin_version() -> str:
    import pinocchio

    return pinocchio.__version__


def _recorded(argv=None):
    """:func:`_main`, its printout kept in bench/records/codegen.json (bench/record.py)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import record

    record.start()
    with record.Tee() as out:
        rc = _main(argv)
    figures = record.printed_figures(out.text)
    figures["exit_code"] = rc
    figures.update(_EXTRA)
    record.record(
        "codegen", figures, argv=sys.argv[1:] if argv is None else argv, script=__file__, compilers=("gcc", "g++")
    )
    return rc


_EXTRA: dict = {}
"""Structured figures of the run beside the printout (filled by :func:`_main`)."""


if __name__ == "__main__":
    sys.exit(main())
