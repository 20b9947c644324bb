"""The code of a learned model (``gravsym learn -o MODEL.json``, or ``generate ROBOT --data``'s
fallback): the C header and the NumPy module of the structured energy model **with its
residual trees**, so that the code a user deploys computes what ``gravsym predict`` does.

The structured part is printed as for a derived model (:func:`gravsym.codegen.c.c_header`,
:func:`gravsym.codegen.numpy.numpy_module` of
:meth:`~gravsym.learn.structured.StructuredGravity.gravity_model`, renamed
``<prefix>_gravity_structured`` / ``_gravity_structured``); ``<prefix>_gravity`` /
``gravity`` add the residual: the mean of the Extra Trees times the learner's
``residual_scale_`` (a power of two, built into the leaf values: exact).

The trees are ``static const`` arrays, split nodes and leaves apart (:func:`residual_arrays`):

``FEATURE`` (unsigned char), ``THRESHOLD`` (float), ``LEFT``, ``RIGHT`` (int16_t or int32_t)
    one entry per split node: go left when ``(float)q[FEATURE] <= THRESHOLD``; a child ``>= 0``
    is a split node, ``-1 - k`` is leaf ``k``;
``ROOT`` (one per tree, coded as a child), ``VALUE`` (``leaves x N``, the real type).

scikit-learn's trees compare the configuration rounded to ``float32`` with a ``double``
threshold; for a float ``x``, ``x <= t`` exactly when ``x <= t32`` with ``t32`` the largest
float not above ``t``, so the thresholds are stored as those floats and the walk is the same
walk in double, in float and under ``-ffast-math`` (finite values: no NaN is involved). The
walk is a loop (no recursion); a path is at most ``DEPTH`` steps.

The residual can be capped (``max_trees``: the first K trees; ``max_depth``: split nodes at
depth D become leaves holding their node's mean): the code then differs from ``predict``, by
what :func:`residual_summary` measures on the model's stored training poses.
"""

from __future__ import annotations

import base64
import hashlib
import math

import numpy as np

__all__ = ["ResidualArrays", "residual_arrays", "learned_description", "learned_code", "residual_summary"]

LEAF = -1


class ResidualArrays:
    """The residual trees as the compact arrays the code holds (see the module notes)."""

    def __init__(self, feature, threshold, left, right, root, value, *, n_joints: int, depth: int, trees_in_model: int,
                 capped: bool):
        self.feature = np.asarray(feature, np.int64)
        self.threshold = np.asarray(threshold, np.float32)
        self.left = np.asarray(left, np.int64)
        self.right = np.asarray(right, np.int64)
        self.root = np.asarray(root, np.int64)
        self.value = np.asarray(value, np.float64).reshape(-1, n_joints)
        self.n_joints, self.depth, self.trees_in_model, self.capped = n_joints, depth, trees_in_model, capped

    @property
    def trees(self) -> int:
        return len(self.root)

    @property
    def splits(self) -> int:
        return len(self.feature)

    @property
    def leaves(self) -> int:
        return len(self.value)

    @property
    def index_type(self) -> tuple[str, int]:
        """``(C type, bytes)`` of the child and root arrays."""
        big = max(self.splits, self.leaves) + 1
        return ("int16_t", 2) if big < 2 ** 15 else ("int32_t", 4)

    def nbytes(self, real: str = "double") -> int:
        """Bytes of the ``static const`` arrays in the C header."""
        r = 8 if real == "double" else 4
        _, ib = self.index_type
        return self.splits * (1 + 4 + 2 * ib) + self.trees * ib + self.leaves * self.n_joints * r

    def stack_bytes(self, real: str = "double") -> int:
        """Bytes of the walk's local arrays (the float features and the sum)."""
        return self.n_joints * (4 + (8 if real == "double" else 4))

    def predict(self, Q) -> np.ndarray:
        """``(M, N)``: what the generated code computes (double), with NumPy."""
        x = np.asarray(Q, dtype=np.float64)
        with np.errstate(over="ignore"):
            x = x.astype(np.float32)
        M = len(x)
        acc = np.zeros((M, self.n_joints))
        rows = np.arange(M)
        for t in range(self.trees):
            n = np.full(M, self.root[t])
            for _ in range(self.depth):
                inner = np.flatnonzero(n >= 0)
                if inner.size == 0:
                    break
                k = n[inner]
                go = x[rows[inner], self.feature[k]] <= self.threshold[k]
                n[inner] = np.where(go, self.left[k], self.right[k])
            acc += self.value[-1 - n]
        return acc / self.trees


def _floor32(t: np.ndarray) -> np.ndarray:
    """The largest float32 not above each double ``t`` (see the module notes)."""
    t = np.asarray(t, np.float64)
    with np.errstate(over="ignore"):
        f = t.astype(np.float32)
    up = f.astype(np.float64) > t
    f[up] = np.nextafter(f[up], np.float32(-np.inf))
    return f


def residual_arrays(est, *, max_trees: int | None = None, max_depth: int | None = None) -> ResidualArrays | None:
    """The compact arrays of a fitted structured learner's residual (``None`` without one),
    its first ``max_trees`` trees cut at ``max_depth`` (see the module notes)."""
    from .arrays import forest_trees

    if getattr(est, "residual_", None) is None:
        return None
    trees = forest_trees(est.residual_)
    N = int(est.n_joints_)
    scale = float(est.residual_scale_)
    T0 = len(trees)
    keep = trees[: max_trees] if max_trees is not None else trees
    feature, threshold, left, right, root, value = [], [], [], [], [], []
    depth_all = 0
    for t in keep:
        f, thr, cl, cr, val = (np.asarray(t[k]) for k in ("feature", "threshold", "children_left", "children_right", "value"))
        val = np.asarray(val, np.float64).reshape(len(f), N)
        # depth of each node, in node order (a child is numbered after its parent: checked by the loader)
        depth = np.zeros(len(f), np.int64)
        for k in range(len(f)):
            if cl[k] != LEAF:
                depth[cl[k]] = depth[cr[k]] = depth[k] + 1
        reach = np.zeros(len(f), bool)
        reach[0] = True
        split = np.zeros(len(f), bool)
        for k in range(len(f)):
            if not reach[k]:
                continue
            if cl[k] != LEAF and (max_depth is None or depth[k] < max_depth):
                split[k] = True
                reach[cl[k]] = reach[cr[k]] = True
        code = {}
        s0, l0 = len(feature), len(value)
        ns = nl = 0
        for k in range(len(f)):  # node order: a split node's children come after it (the walk's indices increase)
            if not reach[k]:
                continue
            if split[k]:
                code[k] = s0 + ns
                ns += 1
            else:
                code[k] = -1 - (l0 + nl)
                nl += 1
        for k in range(len(f)):
            if not reach[k]:
                continue
            if split[k]:
                feature.append(int(f[k]))
                threshold.append(float(thr[k]))
                left.append(code[int(cl[k])])
                right.append(code[int(cr[k])])
            else:
                value.append(val[k] * scale)  # scale: a power of two, exact
        root.append(code[0])
        depth_all = max(depth_all, int(depth[reach].max()) if reach.any() else 0)
    capped = len(keep) < T0 or (max_depth is not None and depth_all >= max_depth and any(
        np.any(np.asarray(t["children_left"]) != LEAF) for t in keep))
    return ResidualArrays(feature, _floor32(np.asarray(threshold, np.float64)), left, right, root,
                          np.asarray(value, np.float64).reshape(-1, N), n_joints=N, depth=depth_all, trees_in_model=T0,
                          capped=bool(capped))


def residual_summary(est, ra: ResidualArrays | None, real: str = "double") -> str:
    """One line: what the code holds (trees, nodes, bytes), and for a capped residual what the
    cap costs against the full residual on the model's stored training poses."""
    if ra is None:
        return "residual: none (the learner chose the structured part alone)"
    it, _ = ra.index_type
    text = (f"residual in the code: {ra.trees} trees ({ra.splits + ra.leaves} nodes: {ra.splits} splits, {ra.leaves} leaves), "
            f"depth <= {ra.depth}, {ra.nbytes(real)} bytes of const arrays ({real} leaves, float thresholds, {it} children), "
            f"{ra.stack_bytes(real)} bytes of stack")
    if ra.capped:
        P = np.asarray(getattr(est, "poses_", np.zeros((0, ra.n_joints))), float)
        if len(P):
            full = est.residual_.predict(P) * est.residual_scale_
            d = ra.predict(P) - full
            text += (f"; CAPPED from {ra.trees_in_model} trees: differs from predict by RMS {float(np.sqrt(np.mean(d ** 2))):.4g}, "
                     f"max {float(np.abs(d).max()):.4g} N m on the model's {len(P)} stored training poses")
        else:
            text += f"; CAPPED from {ra.trees_in_model} trees: the code differs from predict"
    return text


def learned_description(est, *, name: str, source: str, source_hash: str, joint_names):
    """A serial description of the learned model's joints (kinds from the learner, no bodies'
    parameters): what the printers need for names, units and the header's comment."""
    import sympy as sp

    from ..model import Body, Inertial, Joint, JointKind, RobotDescription

    kinds = est.kinds_
    bodies = [Body("base", Inertial.zero())] + [Body(f"link{i + 1}", Inertial.zero()) for i in range(len(kinds))]
    joints = [Joint(n, JointKind.REVOLUTE if k == "R" else JointKind.PRISMATIC, bodies[i].name, bodies[i + 1].name,
                    sp.ImmutableMatrix(sp.eye(4)), (sp.Integer(0), sp.Integer(0), sp.Integer(1)))
              for i, (n, k) in enumerate(zip(joint_names, kinds))]
    return RobotDescription(name=name, root="base", bodies=tuple(bodies), joints=tuple(joints), source=source, source_hash=source_hash)


def file_description(lm, path):
    """The description of a model file's model: the recorded robot's name and hash, else the
    file's stem and its SHA-256."""
    from pathlib import Path

    p = Path(str(path))
    rec = lm.robot
    if rec is not None:
        return learned_description(lm.estimator, name=rec["name"], source=rec["source"] or p.name, source_hash=rec["sha256"],
                                   joint_names=lm.joint_names)
    digest = hashlib.sha256(p.read_bytes()).hexdigest()
    return learned_description(lm.estimator, name=p.stem, source=p.name, source_hash=digest, joint_names=lm.joint_names)


def _c_real(v: float, real: str) -> str:
    if not math.isfinite(v):
        raise ValueError("a residual value that is not finite")
    return repr(float(v)) if real == "double" else f"{float(np.float32(v))!r}f"


def _c_float(v: np.float32) -> str:
    if np.isneginf(v):
        return "-HUGE_VALF"
    return f"{float(v)!r}f"


def _rows(items, per: int = 8, indent: str = "        ") -> list[str]:
    return [indent + ", ".join(items[i:i + per]) + "," for i in range(0, len(items), per)] or [indent + "0,"]


def residual_c(ra: ResidualArrays, prefix: str, real: str) -> list[str]:
    """``<prefix>_gravity_residual(q, tau)`` (adds the residual to tau) and the macros."""
    P = prefix.upper()
    it, _ = ra.index_type
    rt = f"{prefix}_real"
    digest = hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes() for a in
                                     (ra.feature, ra.threshold, ra.left, ra.right, ra.root, ra.value))).hexdigest()
    out = [
        f"#define {P}_RESIDUAL_TREES {ra.trees}",
        f"#define {P}_RESIDUAL_SPLITS {ra.splits}",
        f"#define {P}_RESIDUAL_LEAVES {ra.leaves}",
        f"#define {P}_RESIDUAL_DEPTH {ra.depth}",
        f"#define {P}_RESIDUAL_BYTES {ra.nbytes(real)}",
        f'#define {P}_RESIDUAL_SHA256 "{digest}"',
        "",
        f"/* Adds the residual trees' mean to tau: {ra.trees} trees, {ra.splits} splits, {ra.leaves} leaves, depth <= {ra.depth},",
        f"   {ra.nbytes(real)} bytes of const arrays. Split k: go left when (float)q[FEATURE[k]] <= THRESHOLD[k];",
        "   a child >= 0 is a split, -1 - j is leaf j. A loop, no recursion. */",
        f"static inline void {prefix}_gravity_residual(const {rt} q[{P}_N], {rt} tau[{P}_N])",
        "{",
        f"    static const unsigned char feature[{max(1, ra.splits)}] = {{",
        *_rows([str(int(v)) for v in ra.feature], 24),
        "    };",
        f"    static const float threshold[{max(1, ra.splits)}] = {{",
        *_rows([_c_float(v) for v in ra.threshold], 6),
        "    };",
        f"    static const {it} left[{max(1, ra.splits)}] = {{",
        *_rows([str(int(v)) for v in ra.left], 16),
        "    };",
        f"    static const {it} right[{max(1, ra.splits)}] = {{",
        *_rows([str(int(v)) for v in ra.right], 16),
        "    };",
        f"    static const {it} root[{P}_RESIDUAL_TREES] = {{",
        *_rows([str(int(v)) for v in ra.root], 16),
        "    };",
        f"    static const {rt} value[{P}_RESIDUAL_LEAVES * {P}_N] = {{",
        *_rows([_c_real(v, real) for v in ra.value.ravel()], 4 if real == "double" else 6),
        "    };",
        f"    float x[{P}_N];",
        f"    {rt} acc[{P}_N];",
        "    int i, t;",
        f"    for (i = 0; i < {P}_N; ++i) {{",
        "        x[i] = (float)q[i];",
        f"        acc[i] = ({rt})0;",
        "    }",
        f"    for (t = 0; t < {P}_RESIDUAL_TREES; ++t) {{",
        "        long n = root[t];",
        f"        const {rt} *v;",
        "        while (n >= 0)",
        "            n = (x[feature[n]] <= threshold[n]) ? left[n] : right[n];",
        f"        v = &value[(-1 - n) * {P}_N];",
        f"        for (i = 0; i < {P}_N; ++i)",
        "            acc[i] += v[i];",
        "    }",
        f"    for (i = 0; i < {P}_N; ++i)",
        f"        tau[i] += acc[i] / ({rt}){P}_RESIDUAL_TREES;",
        "}",
        "",
    ]
    return out


def _b64(a: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def residual_numpy(ra: ResidualArrays) -> list[str]:
    """``RESIDUAL_*`` constants and ``gravity_residual(q)`` for the NumPy module."""
    return [
        "",
        "",
        "import base64 as _base64",
        "",
        f"RESIDUAL_TREES = {ra.trees}",
        f"RESIDUAL_SPLITS = {ra.splits}",
        f"RESIDUAL_LEAVES = {ra.leaves}",
        f"RESIDUAL_DEPTH = {ra.depth}",
        "",
        "",
        "def _array(text, dtype, shape=None):",
        "    a = numpy.frombuffer(_base64.b64decode(text), dtype=dtype)",
        "    return a if shape is None else a.reshape(shape)",
        "",
        "",
        f'_FEATURE = _array("{_b64(ra.feature, "<i4")}", "<i4").astype(numpy.intp)',
        f'_THRESHOLD = _array("{_b64(ra.threshold, "<f4")}", "<f4")',
        f'_LEFT = _array("{_b64(ra.left, "<i4")}", "<i4").astype(numpy.intp)',
        f'_RIGHT = _array("{_b64(ra.right, "<i4")}", "<i4").astype(numpy.intp)',
        f'_ROOT = _array("{_b64(ra.root, "<i4")}", "<i4").astype(numpy.intp)',
        f'_VALUE = _array("{_b64(ra.value, "<f8")}", "<f8", (RESIDUAL_LEAVES, N))',
        "",
        "",
        "def gravity_residual(q):",
        '    """The residual trees\' mean, shape (..., N): split k goes left when float32(q[FEATURE[k]]) <= THRESHOLD[k]."""',
        "    q, batch = _q(q)",
        "    with numpy.errstate(over=\"ignore\"):",
        "        x = q.reshape(-1, N).astype(numpy.float32)",
        "    M = len(x)",
        "    acc = numpy.zeros((M, N))",
        "    rows = numpy.arange(M)",
        "    for t in range(RESIDUAL_TREES):",
        "        n = numpy.full(M, _ROOT[t])",
        "        for _ in range(RESIDUAL_DEPTH):",
        "            inner = numpy.flatnonzero(n >= 0)",
        "            if inner.size == 0:",
        "                break",
        "            k = n[inner]",
        "            n[inner] = numpy.where(x[rows[inner], _FEATURE[k]] <= _THRESHOLD[k], _LEFT[k], _RIGHT[k])",
        "        acc += _VALUE[-1 - n]",
        "    return (acc / RESIDUAL_TREES).reshape(batch + (N,))",
        "",
        "",
        "def gravity(q):",
        '    """tau_g(q), shape (..., N): the structured part plus the residual trees (what gravsym predict computes)."""',
        "    return _gravity_structured(q) + gravity_residual(q)",
    ]


def learned_code(est, description, *, real: str = "double", prefix: str | None = None, note: str = "",
                 max_trees: int | None = None, max_depth: int | None = None, c: bool = True, numpy: bool = True):
    """``({filename: text}, summary line)``: the C header and/or the NumPy module of the fitted
    energy-mode structured learner ``est`` on ``description`` (see the module notes)."""
    from ..codegen.c import c_header, check_prefix, default_prefix
    from ..codegen.numpy import numpy_module

    gm = est.gravity_model(description)
    pfx = check_prefix(prefix if prefix is not None else default_prefix(gm))
    trust = (est.lo_, est.hi_) if getattr(est, "lo_", None) is not None else None
    ra = residual_arrays(est, max_trees=max_trees, max_depth=max_depth)
    if ra is not None and not ra.capped:  # the arrays are the model's trees: check before anything is written
        P = np.asarray(getattr(est, "poses_", np.zeros((0, ra.n_joints))), float)[:512]
        if len(P) and not np.array_equal(ra.predict(P), est.residual_.predict(P) * est.residual_scale_):
            raise AssertionError("the residual's code arrays do not reproduce the model's trees")
    summary = residual_summary(est, ra, real)
    what = (" + residual trees" if ra is not None else "") + ("" if ra is None or not ra.capped else " (CAPPED)")
    full_note = f"{note}; " if note else ""
    full_note += f"structured energy model, {len(est.coef_)} terms{what}"
    files = {}
    if c:
        (name, text), = c_header(gm, real=real, prefix=pfx, parameters_note=full_note, trust=trust).items()
        if ra is not None:
            sig = f"static inline void {pfx}_gravity(const {pfx}_real q["
            if text.count(sig) != 1:
                raise AssertionError("the structured header's gravity function was not found once")
            text = text.replace(sig, f"static inline void {pfx}_gravity_structured(const {pfx}_real q[")
            text = text.replace("/* tau_g(q) with the description's parameters built in. */",
                                "/* The structured part of tau_g(q) (the energy terms), without the residual. */")
            P_ = pfx.upper()
            tail = f"#endif /* {P_}_GRAVITY_H */\n"
            body = residual_c(ra, pfx, real) + [
                "/* tau_g(q): the structured part plus the residual trees (what gravsym predict computes). */",
                f"static inline void {pfx}_gravity(const {pfx}_real q[{P_}_N], {pfx}_real tau[{P_}_N])",
                "{",
                f"    {pfx}_gravity_structured(q, tau);",
                f"    {pfx}_gravity_residual(q, tau);",
                "}",
                "",
            ]
            if "#include <stdint.h>" not in text:
                text = text.replace("#include <math.h>\n", "#include <math.h>\n#include <stdint.h>\n", 1)
            text = text[: -len(tail)] + "\n".join(body) + "\n" + tail
        files[name] = text
    if numpy:
        (name, text), = numpy_module(gm, prefix=pfx, trust=trust, gravity_g=False).items()
        text = f"# LEARNED model, not derived: {' '.join(full_note.split())}\n" + text
        if ra is not None:
            if text.count("\ndef gravity(q):\n") != 1:
                raise AssertionError("the structured module's gravity function was not found once")
            text = text.replace("\ndef gravity(q):\n", "\ndef _gravity_structured(q):\n")
            text = text.rstrip("\n") + "\n" + "\n".join(residual_numpy(ra)) + "\n"
        files[name] = text
    return files, summary
