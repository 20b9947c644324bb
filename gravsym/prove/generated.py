"""Checks of generated code already written: compile the C header, import the NumPy module,
call both at seeded configurations and compare with Pinocchio (``gravsym verify --generated``).

Pinocchio loads the geometry as gravsym holds it (:func:`gravsym.io.write_urdf`), so the
comparison measures the generated code alone; the reading of the source file is what the
ordinary ``verify`` checks.
"""

from __future__ import annotations

import ast
import ctypes
from dataclasses import dataclass, replace
import importlib.machinery
import importlib.util
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import sympy as sp

from ..errors import GeneratedError, GravsymError
from ..derivation.gravity import GravityModel
from ..engines.pinocchio import pinocchio_at, pinocchio_model
from .check import Check, numeric_check

C_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-fPIC", "-shared"]


def reference_gravity(model: GravityModel, Q: np.ndarray) -> np.ndarray:
    """Pinocchio's gravity at ``Q`` on the geometry gravsym holds (projected on ``q``)."""
    return pinocchio_at(model, pinocchio_model(model.description, from_source=False), Q)[0]


def build_c(header: Path, workdir: Path) -> tuple[ctypes.CDLL, str, str]:
    """Compile ``header`` with a small shim into a shared library; ``(lib, prefix, real)``."""
    text = header.read_text()
    m = re.search(r"typedef (double|float) (\w+)_real;", text)
    if m is None:
        raise GeneratedError(str(header), "not a gravsym header (no '<prefix>_real' typedef)")
    real, prefix = m.group(1), m.group(2)
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise GeneratedError(str(header), "no C compiler found (gcc or cc)")
    shim = workdir / "shim.c"
    shim.write_text(
        f'#include "{header.resolve()}"\n'
        f"void w_gravity_beta(const {real} *q, const {real} *b, {real} *t) {{ {prefix}_gravity_beta(q, b, t); }}\n"
        f"void w_regressor(const {real} *q, {real} *y) {{ {prefix}_base_regressor(q, y); }}\n"
        + (
            f"void w_gravity(const {real} *q, {real} *t) {{ {prefix}_gravity(q, t); }}\n"
            if f"{prefix}_gravity(const" in text
            else ""
        )
        + (
            f"void w_gravity_g(const {real} *q, const {real} *g, {real} *t) {{ {prefix}_gravity_g(q, g, t); }}\n"
            if f"{prefix}_gravity_g(const" in text
            else ""
        )
        + (
            f"void w_gravity_payload(const {real} *q, const {real} *mc, {real} *t) {{ {prefix}_gravity_payload(q, mc[0], mc + 1, t); }}\n"
            if f"{prefix}_gravity_payload(const" in text
            else ""
        )
        + (
            f"void w_gravity_arm(const {real} *q, const {real} *sa, {real} *t) {{ {prefix}_gravity_arm(q, sa + 1, sa[0], t); }}\n"
            if f"{prefix}_gravity_arm(const" in text
            else ""
        )
    )
    lib = workdir / "libgen.so"
    res = subprocess.run([cc, *C_FLAGS, str(shim), "-o", str(lib), "-lm"], capture_output=True, text=True)
    if res.returncode != 0:
        first = (res.stderr.strip().splitlines() or ["?"])[0]
        raise GeneratedError(str(header), f"does not compile with {' '.join(C_FLAGS[:5])}: {first}")
    return ctypes.CDLL(str(lib)), prefix, real


def header_payload_link(text: str, prefix: str) -> str | None:
    """The link of a header's ``<prefix>_gravity_payload`` (its ``<P>_PAYLOAD_LINK`` string,
    octal escapes decoded), or ``None``."""
    m = re.search(rf'#define {prefix.upper()}_PAYLOAD_LINK "((?:[^"\\]|\\.)*)"', text)
    if m is None:
        return None
    raw = re.sub(
        rb"\\([0-7]{3}|.)",
        lambda e: bytes([int(e.group(1), 8)]) if len(e.group(1)) == 3 else e.group(1),
        m.group(1).encode("ascii"),
    )
    return raw.decode("utf-8", errors="replace")


def _c_strings(text: str) -> list[str]:
    """The C string literals in ``text``, octal escapes decoded."""
    out = []
    for lit in re.findall(r'"((?:[^"\\]|\\.)*)"', text):
        raw = re.sub(
            rb"\\([0-7]{3}|.)",
            lambda e: bytes([int(e.group(1), 8)]) if len(e.group(1)) == 3 else e.group(1),
            lit.encode("ascii"),
        )
        out.append(raw.decode("utf-8", errors="replace"))
    return out


@dataclass(frozen=True)
class ArmGeometry:
    """What a generated file records of the arm it was built with (``--arm``): per segment its
    name, link, proximal joint centre (``None`` where it follows another), unit axis, and
    ``-1`` or the segment at whose distal end it starts; and ``ARM_DEFAULT``, the nominal user."""

    names: tuple
    links: tuple
    origins: tuple
    axes: tuple
    follows: tuple
    default: tuple

    def centres(self, x) -> list:
        """Per segment ``(link, m, c)``: mass and centre of mass (link frame) for the run-time
        vector ``x`` (mass, CoM distance, length per segment)."""
        out, ends = [], {}
        for i, link in enumerate(self.links):
            m, d, length = (float(v) for v in x[3 * i : 3 * i + 3])
            a = np.array(self.axes[i], dtype=float)
            o = ends[self.follows[i]] if self.follows[i] >= 0 else np.array(self.origins[i], dtype=float)
            ends[i] = o + length * a
            out.append((link, m, o + d * a))
        return out


def _geometry(names, links, origins, axes, follows, default, where: str) -> ArmGeometry:
    """An :class:`ArmGeometry` of recorded constants, checked for shape; else one line."""
    try:
        n = len(names)
        geo = ArmGeometry(
            tuple(str(v) for v in names),
            tuple(str(v) for v in links),
            tuple(None if o is None else tuple(float(v) for v in o) for o in origins),
            tuple(tuple(float(v) for v in a) for a in axes),
            tuple(int(v) for v in follows),
            tuple(float(v) for v in default),
        )
        ok = (
            len(geo.links) == len(geo.origins) == len(geo.axes) == len(geo.follows) == n
            and len(geo.default) == 3 * n
            and all(len(a) == 3 for a in geo.axes)
            and all(
                -1 <= f < i and (f >= 0 or (o is not None and len(o) == 3))
                for i, (f, o) in enumerate(zip(geo.follows, geo.origins))
            )
        )
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise GeneratedError(
            where,
            "its recorded arm (ARM_NAMES, ARM_LINKS, ARM_ORIGINS, ARM_AXES, ARM_FOLLOWS, ARM_DEFAULT) is malformed",
        )
    return geo


def header_arm(text: str, prefix: str, where: str) -> ArmGeometry | None:
    """The arm a header's ``<prefix>_gravity_arm`` was built with (its ``<P>_ARM_*`` macros),
    ``None`` without that function; one line if it records no geometry (an older gravsym)."""
    if f"{prefix}_gravity_arm(const" not in text:
        return None
    P = prefix.upper()
    macro = {}
    for key in ("NAMES", "LINKS", "ORIGINS", "AXES", "FOLLOWS", "DEFAULT"):
        m = re.search(rf"^#define {P}_ARM_{key} (\{{.*\}})", text, re.M)
        if m is None:
            raise GeneratedError(
                where,
                f"has {prefix}_gravity_arm but no {P}_ARM_{key} (not generated by this gravsym version): regenerate it",
            )
        macro[key] = m.group(1)

    def numbers(s: str):
        s = re.sub(r"(?<=[0-9.])[fF]\b", "", s).replace("{", "[").replace("}", "]")
        try:
            return ast.literal_eval(s)
        except (ValueError, SyntaxError):
            raise GeneratedError(where, f"{P}_ARM_*: not a list of numbers: {s[:60]!r}") from None

    follows = numbers(macro["FOLLOWS"])
    origins = [None if f >= 0 else o for o, f in zip(numbers(macro["ORIGINS"]), follows)]
    return _geometry(
        _c_strings(macro["NAMES"]),
        _c_strings(macro["LINKS"]),
        origins,
        numbers(macro["AXES"]),
        follows,
        numbers(macro["DEFAULT"]),
        where,
    )


def module_arm(mod, where: str) -> ArmGeometry | None:
    """The arm a Python module's ``gravity_arm`` was built with (its ``ARM_*`` constants),
    ``None`` without that function or without the constants (the compiled extension)."""
    if not hasattr(mod, "gravity_arm") or not hasattr(mod, "ARM_ORIGINS"):
        return None
    return _geometry(
        *(getattr(mod, f"ARM_{k}", None) for k in ("NAMES", "LINKS", "ORIGINS", "AXES", "FOLLOWS", "DEFAULT")), where
    )


ARM_SPREAD = (0.5, 1.5)
"""Random users of the arm checks: each number of ``ARM_DEFAULT`` times a factor in this range."""


def arm_cases(geo: ArmGeometry, n: int, rng: np.random.Generator):
    """Random users and support levels, :data:`PAYLOAD_GROUPS` of them each over a slice of the
    ``n`` configurations: ``(X, S)``, ``X`` every number of the file's nominal user times a
    factor in :data:`ARM_SPREAD`, ``S`` uniform in [0, 1] (the first group at full support)."""
    X, S = np.empty((n, len(geo.default))), np.empty(n)
    for k, idx in enumerate(np.array_split(np.arange(n), min(PAYLOAD_GROUPS, n))):
        X[idx] = np.array(geo.default) * rng.uniform(*ARM_SPREAD, len(geo.default))
        S[idx] = 1.0 if k == 0 else rng.uniform(0.0, 1.0)
    return X, S


def reference_arm(model: GravityModel, pm, geo: ArmGeometry, Q, X, S) -> np.ndarray:
    """Pinocchio's gravity at ``Q`` with each segment of the arm appended as a point-mass body
    (mass ``s m_i`` at its centre of mass in its link's frame), one model per group of
    :func:`arm_cases`."""
    from ..engines.pinocchio import with_payload

    out = np.empty((len(Q), model.dof))
    for idx in np.array_split(np.arange(len(Q)), min(PAYLOAD_GROUPS, len(Q))):
        if len(idx):
            pa, s = pm, S[idx[0]]
            for link, m, c in geo.centres(X[idx[0]]):
                pa = with_payload(pa, link, s * m, c)
            out[idx] = pinocchio_at(model, pa, Q[idx])[0]
    return out


PAYLOAD_GROUPS = 8
"""Distinct random payloads per check (each over a slice of the configurations)."""


def run_time_cases(model: GravityModel, Q: np.ndarray, rng: np.random.Generator):
    """Random gravity vectors, one per configuration (uniform directions, the description's
    magnitude), and :data:`PAYLOAD_GROUPS` random payloads (mass up to the robot's moving
    mass, centre of mass within the robot's size), each repeated over a slice of ``Q``:
    ``(G, M, C)``, scaled from the description, never fixed in kg or m."""
    d = model.description
    n = len(Q)
    G = rng.normal(size=(n, 3))
    G *= float(np.linalg.norm([float(v) for v in d.gravity])) / np.linalg.norm(G, axis=1, keepdims=True)
    masses = [sp.sympify(b.inertial.mass) for b in d.moving_bodies]
    total = sum(float(m) for m in masses) if all(m.is_number for m in masses) else 0.0
    size = sum(float(np.linalg.norm(np.array(j.origin[:3, 3], dtype=float))) for j in d.joints)
    M, C = np.empty(n), np.empty((n, 3))
    for idx in np.array_split(np.arange(n), min(PAYLOAD_GROUPS, n)):
        M[idx] = rng.uniform(0.05, 1.0) * (total or 1.0)
        C[idx] = rng.uniform(-0.5, 0.5, 3) * (size or 1.0)
    return G, M, C


def reference_payload(model: GravityModel, pm, link: str, Q, M, C) -> np.ndarray:
    """Pinocchio's gravity at ``Q`` with a payload body (mass ``M[s]`` at ``C[s]`` in ``link``'s
    frame) appended to the model, one model per distinct payload of :func:`run_time_cases`."""
    from ..engines.pinocchio import with_payload

    out = np.empty((len(Q), model.dof))
    for idx in np.array_split(np.arange(len(Q)), min(PAYLOAD_GROUPS, len(Q))):
        if len(idx):
            out[idx] = pinocchio_at(model, with_payload(pm, link, M[idx[0]], C[idx[0]]), Q[idx])[0]
    return out


def _call(fn, real: str, *arrays, out_size: int) -> np.ndarray:
    ctype, dtype = (ctypes.c_double, np.float64) if real == "double" else (ctypes.c_float, np.float32)
    out = np.empty(out_size, dtype=dtype)
    keep = [np.ascontiguousarray(a, dtype=dtype) for a in arrays]
    fn(*[a.ctypes.data_as(ctypes.POINTER(ctype)) for a in keep], out.ctypes.data_as(ctypes.POINTER(ctype)))
    return out.astype(float)


_STAMP = re.compile(
    r'(?:_SOURCE_SHA256 "|SOURCE_SHA256 = ")([0-9a-f]{64})"[\s\S]*?(?:_MODEL_SHA256 "|MODEL_SHA256 = ")([0-9a-f]{64})"'
)


def _identify(
    path: Path,
    model: GravityModel,
    identified: GravityModel | None,
    beta_file: str | None,
    stamp: tuple[str, str] | None = None,
) -> bool:
    """Whether ``path`` was built from ``model`` (False) or from ``identified`` (True), read
    from its recorded hashes (``stamp``: those of an imported module); otherwise one line
    saying what it was built from."""
    from ..derivation.gravity import model_fingerprint

    if stamp is None:
        m = _STAMP.search(path.read_text(errors="replace")[:200000])
        if m is None:
            raise GeneratedError(
                str(path), "records no source and model SHA-256 (not generated by this gravsym version): regenerate it"
            )
        stamp = m.groups()
    src, fp = stamp
    if not (isinstance(src, str) and isinstance(fp, str)):
        raise GeneratedError(
            str(path), "records no source and model SHA-256 (not generated by this gravsym version): regenerate it"
        )
    mine = model.description.source_hash
    if src != mine:
        raise GeneratedError(
            str(path),
            f"built from another description (sha256 {src[:16]}...), not from "
            f"{model.description.source or model.description.name} (sha256 {mine[:16]}...): not verified",
        )
    if fp == model_fingerprint(model):
        return False
    if identified is not None and fp == model_fingerprint(identified):
        return True
    if identified is not None:
        raise GeneratedError(
            str(path),
            f"built from this description, but neither with its parameters nor with --beta {beta_file} "
            "(or with another --base/--tip or gravity): not verified",
        )
    raise GeneratedError(
        str(path),
        "built from this description with other parameters (identified ones: give verify the same "
        "--beta ESTIMATES) or options (--base/--tip, gravity): not verified",
    )


def check_generated(
    model: GravityModel,
    directory,
    *,
    samples: int = 1000,
    seed: int = 0,
    tol: float = 1e-12,
    identified: GravityModel | None = None,
    beta_file: str | None = None,
) -> list[Check]:
    """Checks of every ``*_gravity.h`` and ``*_gravity.py`` in ``directory`` against Pinocchio.

    Each file's recorded SHA-256 of its source description and of its model
    (:func:`gravsym.codegen.routine.model_fingerprint`) must be ``model``'s: a file of another
    robot, or built with other options, is reported in one line (:class:`GeneratedError`)
    instead of numeric failures. A file built with identified base parameters
    (``export-c --beta``) is checked, given the same estimates as ``identified`` (``model``
    with them: :func:`gravsym.measure.identify.with_base_values`), against
    ``Y_b(q) beta_hat`` (``Y_b`` being proved against Pinocchio by the other rows).

    The reference is Pinocchio on the geometry as gravsym holds it (angles within 1e-9 of a
    multiple of pi/12 snapped); where that differs from Pinocchio on the source file's own
    decimals, each row's detail says by how much.

    ``gravity_g`` is compared with Pinocchio's gravity with ``model.gravity`` set to a random
    vector per configuration (uniform direction, the description's magnitude);
    ``gravity_payload`` with Pinocchio's model with a payload body appended at the link the file
    names (``appendBodyToJoint`` at Pinocchio's own frame of that link), eight random payloads.
    ``gravity_arm`` (``--arm``) with Pinocchio's model with each segment of the arm the file
    records (``ARM_LINKS``, ``ARM_ORIGINS``, ``ARM_AXES``, ``ARM_FOLLOWS``) appended as a
    point-mass body of mass ``s m_i`` at its centre of mass, eight random users (every number of
    ``ARM_DEFAULT`` times 0.5..1.5) and support levels ``s`` in [0, 1] (the first at 1); the
    compiled extension, which records no geometry, with that of the Python module of its build
    beside it (the same ``ROUTINES_SHA256``).
    A file built with identified parameters has no ``gravity_g``; its ``gravity_payload`` and
    ``gravity_arm`` are checked against ``Y_b(q) beta_hat`` plus the payload's (the arm's) own
    torque (Pinocchio with the bodies, minus Pinocchio without them).

    Double-precision code must agree to ``tol`` (relative); float code is reported with its
    error and checked against 1e-4.
    """
    from ..derivation.base import random_configurations
    from ..derivation.numeric import compile_matrix

    d = Path(directory)
    headers, modules = sorted(d.glob("*_gravity.h")), sorted(d.glob("*_gravity.py"))
    scalars, exts = sorted(d.glob("*_gravity_scalar.py")), sorted(d.glob(f"*_gravity_ext{EXT_SUFFIX}"))
    if not headers and not modules and not scalars and not exts:
        raise GeneratedError(
            str(d), "no generated code (*_gravity.h, *_gravity.py, *_gravity_scalar.py or *_gravity_ext) here"
        )
    kinds = {p: _identify(p, model, identified, beta_file) for p in headers + modules + scalars}
    loaded = {p: _import(p, p.name[: -len(EXT_SUFFIX)]) for p in exts}
    kinds.update(
        {
            p: _identify(
                p,
                model,
                identified,
                beta_file,
                (getattr(mod, "SOURCE_SHA256", None), getattr(mod, "MODEL_SHA256", None)),
            )
            for p, mod in loaded.items()
        }
    )
    Q = random_configurations(model, samples, np.random.default_rng(seed), within_limits=True)
    ref = reference_gravity(model, Q)
    note = _snap_note(model, Q, ref)
    ref_identified = None
    if any(kinds.values()):
        beta_hat = np.array([float(b) for b in identified.base.beta])
        ref_identified = compile_matrix(identified.definitions, identified.Yb, identified.q, [])(Q, []) @ beta_hat
    N, B = model.dof, model.base.count
    pm = pinocchio_model(model.description, from_source=False)
    G, M, C = run_time_cases(model, Q, np.random.default_rng(seed + 1))
    ref_g = pinocchio_at(model, pm, Q, gravity=G)[0]
    ref_p = {}  # payload link -> Pinocchio's gravity with the payload body

    def payload_ref(link, path):
        if link not in ref_p:
            try:
                ref_p[link] = reference_payload(model, pm, link, Q, M, C)
            except KeyError:
                raise GeneratedError(
                    str(path),
                    f"its payload link {link!r} is not a link of {model.description.name!r}: "
                    "generated for another robot?",
                ) from None
        return ref_p[link]

    ref_a = {}  # arm geometry -> (X, S, Pinocchio's gravity with the segments' bodies)

    def arm_ref(geo: ArmGeometry, path):
        if geo not in ref_a:
            X, S = arm_cases(geo, len(Q), np.random.default_rng(seed + 2))
            try:
                ref_a[geo] = (X, S, reference_arm(model, pm, geo, Q, X, S))
            except KeyError as exc:
                raise GeneratedError(
                    str(path),
                    f"its arm link {exc.args[0]!r} is not a link of {model.description.name!r}: generated for another robot?",
                ) from None
        return ref_a[geo]

    def arm_check(name, tau, geo, path, t, real=None):
        _, _, r = arm_ref(geo, path)
        name = f"{name} ({real + '; ' if real else ''}{len(geo.names)} segments, random users, s in [0, 1])"
        if kinds[path]:  # identified robot + the arm's own torque
            c = numeric_check(name + " [identified beta]", tau, ref_identified + r - ref, t, samples)
            return replace(c, detail=c.detail + f"; against Y_b(q) beta of {beta_file} plus Pinocchio's arm torque")
        return numeric_check(name, tau, r, t, samples)

    def ext_arm(so: Path) -> ArmGeometry | None:
        """The arm of a compiled extension: that of the Python module of its build beside it."""
        prefix = so.name[: -len(f"_gravity_ext{EXT_SUFFIX}")]
        mod = loaded[so]
        for cand in (d / f"{prefix}_gravity.py", d / f"{prefix}_gravity_scalar.py"):
            if cand.is_file():
                other = _import(cand, f"_gravsym_generated_{cand.stem}")
                if getattr(other, "ROUTINES_SHA256", None) == getattr(mod, "ROUTINES_SHA256", None):
                    return module_arm(other, str(cand))
        return None

    beta = (
        np.array([float(b) for b in model.base.beta]) if all(sp.sympify(b).is_number for b in model.base.beta) else None
    )

    def builtin_check(name, tau, path, t):
        if kinds[path]:
            c = numeric_check(name + " [identified beta]", tau, ref_identified, t, samples)
            return replace(c, detail=c.detail + f"; against Y_b(q) beta of {beta_file}")
        return _noted(numeric_check(name, tau, ref, t, samples), note)

    def payload_check(name, tau, link, path, t):
        if kinds[path]:  # identified robot + the payload's own torque (linear in the bodies' parameters)
            c = numeric_check(
                name + " [identified beta]", tau, ref_identified + payload_ref(link, path) - ref, t, samples
            )
            return replace(c, detail=c.detail + f"; against Y_b(q) beta of {beta_file} plus Pinocchio's payload torque")
        return numeric_check(name, tau, payload_ref(link, path), t, samples)

    def single_checks(path: Path, mod, call, geo: ArmGeometry | None = None) -> list[Check]:
        """The functions of a scalar module or a compiled extension, one call per configuration."""
        out = []
        tau = _single_calls(mod, "gravity", call, Q, beta, G, M, C)
        if tau is not None:
            out.append(builtin_check(f"{path.name} gravity", tau, path, tol))
        tg = _single_calls(mod, "gravity_g", call, Q, beta, G, M, C)
        if tg is not None:
            out.append(numeric_check(f"{path.name} gravity_g (random g)", tg, ref_g, tol, samples))
        link = getattr(mod, "PAYLOAD_LINK", None)
        tp = _single_calls(mod, "gravity_payload", call, Q, beta, G, M, C)
        if tp is not None and isinstance(link, str):
            out.append(payload_check(f"{path.name} gravity_payload (at {link})", tp, link, path, tol))
        if hasattr(mod, "gravity_arm"):
            if geo is None:
                out.append(
                    Check(
                        f"{path.name} gravity_arm",
                        False,
                        detail="records no arm geometry (ARM_ORIGINS ...), and no module of its build is beside it",
                    )
                )
            else:
                X, S, _ = arm_ref(geo, path)
                ta = _single_calls(mod, "gravity_arm", call, Q, beta, G, M, C, arm=(X, S))
                out.append(arm_check(f"{path.name} gravity_arm", ta, geo, path, tol))
        if beta is not None:
            tb = _single_calls(mod, "gravity_beta", call, Q, beta, G, M, C)
            Yb = _single_calls(mod, "base_regressor", call, Q, beta, G, M, C)
            out.append(_noted(numeric_check(f"{path.name} gravity_beta", tb, ref, tol, samples), note))
            out.append(_noted(numeric_check(f"{path.name} base_regressor", Yb @ beta, ref, tol, samples), note))
        return out

    def batch_checks(path: Path, mod, geo=None) -> list[Check]:
        """The compiled extension's batch calls: every configuration in one call (q of shape
        (samples, N), the run-time arguments one row each)."""
        out = []
        if hasattr(mod, "gravity"):
            out.append(builtin_check(f"{path.name} gravity (batch)", mod.gravity(Q), path, tol))
        if hasattr(mod, "gravity_g"):
            out.append(
                numeric_check(f"{path.name} gravity_g (batch; random g)", mod.gravity_g(Q, G), ref_g, tol, samples)
            )
        link = getattr(mod, "PAYLOAD_LINK", None)
        if hasattr(mod, "gravity_payload") and isinstance(link, str):
            tp = mod.gravity_payload(Q, M, C)
            out.append(payload_check(f"{path.name} gravity_payload (batch; at {link})", tp, link, path, tol))
        if hasattr(mod, "gravity_arm") and geo is not None:
            X, S, _ = arm_ref(geo, path)
            out.append(arm_check(f"{path.name} gravity_arm (batch)", mod.gravity_arm(Q, X, S), geo, path, tol))
        if beta is not None:
            tb, Yb = mod.gravity_beta(Q, beta), mod.base_regressor(Q)
            out.append(_noted(numeric_check(f"{path.name} gravity_beta (batch)", tb, ref, tol, samples), note))
            out.append(_noted(numeric_check(f"{path.name} base_regressor (batch)", Yb @ beta, ref, tol, samples), note))
        return out

    def dispatch_check(py: Path, mod) -> Check | None:
        """The NumPy module's single calls: served by the file beside it that should serve them
        (the compiled extension of its prefix if it is there and was built with it, else the
        scalar module), identical to that file's own results, and right against Pinocchio."""
        prefix = py.name[: -len("_gravity.py")]
        expected = None
        for cand in (d / f"{prefix}_gravity_ext{EXT_SUFFIX}", d / f"{prefix}_gravity_scalar.py"):
            if cand.is_file():
                other = loaded.get(cand) or _import(cand, f"_gravsym_generated_{cand.stem}")
                if getattr(other, "MODEL_SHA256", None) == getattr(mod, "MODEL_SHA256", None) and getattr(
                    other, "ROUTINES_SHA256", None
                ) == getattr(mod, "ROUTINES_SHA256", None):
                    expected = (cand, other)
                    break
        used = mod.SINGLE_CALL
        name = f"{py.name} single calls via {used}"
        if expected is None:  # nothing to dispatch to: no row (a module written alone), unless it claims one
            return (
                None
                if used is None
                else Check(name, False, detail=f"uses {used} although no file of this build is there")
            )
        cand, other = expected
        if used != cand.name:
            skipped = "; ".join(f"{f}: {why}" for f, why in getattr(mod, "SINGLE_CALL_SKIPPED", ()))
            return Check(
                name,
                False,
                detail=f"{cand.name} is there and built with this module, but not used"
                + (f" ({skipped})" if skipped else ""),
            )
        own = _call_lists if cand.suffix == ".py" else _call_arrays
        same, names = True, []
        geo = module_arm(mod, str(py))
        xs = arm_ref(geo, py)[:2] if geo is not None else None
        for fn in SINGLE_FUNCTIONS:
            a = _single_calls(mod, fn, _call_arrays, Q, beta, G, M, C, getattr(mod, "K", None), arm=xs)
            b = _single_calls(other, fn, own, Q, beta, G, M, C, getattr(mod, "K", None), arm=xs)
            if a is None or b is None:
                continue
            names.append(fn)
            same &= bool(np.array_equal(a, b, equal_nan=True)) and all(isinstance(x, np.ndarray) for x in a[:1])
        if "gravity" in names:
            c = builtin_check(name, np.array([mod.gravity(q) for q in Q]), py, tol)
        elif beta is not None:
            c = _noted(numeric_check(name, np.array([mod.gravity_beta(q, beta) for q in Q]), ref, tol, samples), note)
        else:
            c = Check(name, True, detail=f"{samples} samples")
        detail = (
            f"{', '.join(names)} identical to {cand.name}'s own on every sample"
            if same
            else f"{', '.join(names)}: results differ from {cand.name}'s own: not served by it"
        )
        return replace(c, passed=c.passed and same, detail=f"{c.detail}; {detail}")

    checks: list[Check] = []
    for h in headers:
        with tempfile.TemporaryDirectory() as tmp:
            lib, prefix, real = build_c(h, Path(tmp))
            t = tol if real == "double" else 1e-4
            if hasattr(lib, "w_gravity"):
                tau = np.array([_call(lib.w_gravity, real, q, out_size=N) for q in Q])
                checks.append(builtin_check(f"{h.name} gravity ({real})", tau, h, t))
            if hasattr(lib, "w_gravity_g"):
                tg = np.array([_call(lib.w_gravity_g, real, q, g, out_size=N) for q, g in zip(Q, G)])
                checks.append(numeric_check(f"{h.name} gravity_g ({real}; random g)", tg, ref_g, t, samples))
            link = header_payload_link(h.read_text(), prefix)
            if hasattr(lib, "w_gravity_payload") and link is not None:
                tp = np.array(
                    [_call(lib.w_gravity_payload, real, q, np.r_[m, c], out_size=N) for q, m, c in zip(Q, M, C)]
                )
                checks.append(payload_check(f"{h.name} gravity_payload ({real}; at {link})", tp, link, h, t))
            geo = header_arm(h.read_text(), prefix, str(h))
            if hasattr(lib, "w_gravity_arm") and geo is not None:
                X, S, _ = arm_ref(geo, h)
                ta = np.array([_call(lib.w_gravity_arm, real, q, np.r_[s, x], out_size=N) for q, x, s in zip(Q, X, S)])
                checks.append(arm_check(f"{h.name} gravity_arm", ta, geo, h, t, real))
            Yb = np.array([_call(lib.w_regressor, real, q, out_size=N * B).reshape(N, B) for q in Q])
            if beta is not None:
                tb = np.array([_call(lib.w_gravity_beta, real, q, beta, out_size=N) for q in Q])
                checks.append(_noted(numeric_check(f"{h.name} gravity_beta ({real})", tb, ref, t, samples), note))
                checks.append(
                    _noted(numeric_check(f"{h.name} base_regressor ({real})", Yb @ beta, ref, t, samples), note)
                )
    for py in scalars:  # one configuration per call, lists in and out
        mod = _import(py, f"_gravsym_generated_{py.stem}")
        checks += single_checks(py, mod, _call_lists, module_arm(mod, str(py)))
    for so, mod in loaded.items():
        geo = ext_arm(so) if hasattr(mod, "gravity_arm") else None
        checks += single_checks(so, mod, _call_arrays, geo)
        checks += batch_checks(so, mod, geo)
    for py in modules:
        served = _import(py, f"_gravsym_generated_{py.stem}")
        # the module's own vectorised code: its single calls and batches would otherwise be
        # served by the extension or the scalar module beside it (checked above, and by the
        # dispatch row below), and a wrong NumPy body would go unseen
        mod = _import(py, f"_gravsym_generated_{py.stem}_vectorised")
        for name in ("_EXT", "_SCALAR"):
            if hasattr(mod, name):
                setattr(mod, name, None)
        if hasattr(mod, "gravity"):
            checks.append(builtin_check(f"{py.name} gravity", mod.gravity(Q), py, tol))
        if hasattr(mod, "gravity_g"):
            checks.append(numeric_check(f"{py.name} gravity_g (random g)", mod.gravity_g(Q, G), ref_g, tol, samples))
        if hasattr(mod, "gravity_payload") and isinstance(getattr(mod, "PAYLOAD_LINK", None), str):
            checks.append(
                payload_check(
                    f"{py.name} gravity_payload (at {mod.PAYLOAD_LINK})",
                    mod.gravity_payload(Q, M, C),
                    mod.PAYLOAD_LINK,
                    py,
                    tol,
                )
            )
        geo = module_arm(mod, str(py))
        if hasattr(mod, "gravity_arm"):
            if geo is None:
                checks.append(
                    Check(
                        f"{py.name} gravity_arm",
                        False,
                        detail="records no arm geometry (ARM_ORIGINS ...): regenerate it",
                    )
                )
            else:
                X, S, _ = arm_ref(geo, py)
                checks.append(arm_check(f"{py.name} gravity_arm", mod.gravity_arm(Q, X, S), geo, py, tol))
                t1 = np.array([mod.gravity_arm(q, x, s) for q, x, s in zip(Q, X, S)])
                checks.append(arm_check(f"{py.name} gravity_arm single calls", t1, geo, py, tol))
        if beta is not None:
            checks.append(
                _noted(numeric_check(f"{py.name} gravity_beta", mod.gravity_beta(Q, beta), ref, tol, samples), note)
            )
            checks.append(
                _noted(
                    numeric_check(f"{py.name} base_regressor", mod.base_regressor(Q) @ beta, ref, tol, samples), note
                )
            )
        if hasattr(served, "SINGLE_CALL") and (row := dispatch_check(py, served)) is not None:
            checks.append(row)
    return checks


EXT_SUFFIX = importlib.machinery.EXTENSION_SUFFIXES[0]
"""The file name ending of an extension this Python loads (``.cpython-311-x86_64-linux-gnu.so``)."""


def _import(path: Path, name: str):
    """The module in ``path`` (Python source or a compiled extension), imported under
    ``name`` without touching ``sys.modules``; any failure as one line."""
    spec = importlib.util.spec_from_file_location(name, path)
    try:
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    except Exception as exc:  # noqa: BLE001 - any error in a generated file is reported
        raise GeneratedError(str(path), f"cannot be imported ({type(exc).__name__}: {exc})") from None
    return mod


def _call_arrays(f, *args):
    """One call of a function that takes arrays (the extension, the NumPy module)."""
    return f(*args)


def _call_lists(f, *args):
    """One call of a scalar-module function: lists in, a list out, as an array."""
    return np.array(f(*(np.asarray(x).tolist() for x in args)), dtype=float)


SINGLE_FUNCTIONS = (
    "gravity",
    "gravity_beta",
    "base_regressor",
    "gravity_g",
    "gravity_payload",
    "gravity_arm",
    "gravity_measured",
)


def _single_calls(mod, name: str, call, Q, beta, G, M, C, K: int | None = None, arm=None) -> np.ndarray | None:
    """``name`` of ``mod`` called once per configuration (``call(f, *args)`` adapts the
    arguments), stacked; ``None`` if the module has no such function (``gravity_arm``: or no
    ``arm``, the users and support levels ``(X, S)`` of :func:`arm_cases`)."""
    f = getattr(mod, name, None)
    if f is None:
        return None
    if name == "gravity_arm":
        return None if arm is None else np.array([call(f, q, x, float(s)) for q, x, s in zip(Q, *arm)])
    if name == "gravity":
        return np.array([call(f, q) for q in Q])
    if name == "gravity_beta":
        return None if beta is None else np.array([call(f, q, beta) for q in Q])
    if name == "base_regressor":
        return np.array([call(f, q) for q in Q])
    if name == "gravity_g":
        return np.array([call(f, q, g) for q, g in zip(Q, G)])
    if name == "gravity_payload":
        return np.array([call(f, q, float(m), c) for q, m, c in zip(Q, M, C)])
    if (
        name == "gravity_measured" and K is not None
    ):  # the measured torques: the model's own at the plan's postures are not known here
        return np.array([call(f, q, np.linspace(-1.0, 1.0, K)) for q in Q])
    return None


def _noted(check: Check, note: str | None) -> Check:
    return check if note is None else replace(check, detail=f"{check.detail}; {note}")


def _snap_note(model: GravityModel, Q: np.ndarray, ref: np.ndarray) -> str | None:
    """What the reference is, when it is not the source file read by Pinocchio: the snapped
    geometry, and how far that is from the file's own decimals (a URDF only)."""
    desc = model.description
    if not desc.source.endswith(".urdf") or desc.geometry_symbols() or desc.chain is not None:
        return None
    try:
        src = pinocchio_at(model, pinocchio_model(desc, from_source=True), Q)[0]
    except GravsymError:
        return None
    diff = float(np.abs(src - ref).max()) if len(Q) else 0.0
    if diff <= 1e-12 * max(float(np.abs(ref).max()) if len(Q) else 0.0, 1e-300):  # rounding, not snapping
        return None
    return f"reference: gravsym's snapped geometry, {diff:.2g} from Pinocchio on the file's decimals"
