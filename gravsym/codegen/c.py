"""The embedded C header: C99, one file, usable from C and C++.

No allocation, no I/O, no mutable globals; only ``<math.h>``; caller-owned buffers; the sine
and cosine of each joint computed once; small integer powers as products. Compiles with
``gcc -std=c99 -Wall -Wextra -Werror -pedantic`` and ``g++ -Wall -Wextra -Werror``.
"""

from __future__ import annotations

import math

import re

import sympy as sp
from sympy.codegen.ast import float32, float64, real
from sympy.printing.c import C99CodePrinter
from sympy.printing.precedence import PRECEDENCE

from ..version import __version__
from ..errors import ConstantError, GravsymError, OptionError
from ..derivation.gravity import GravityModel
from ..model import SIGN_CONVENTION
from ..derivation.base import grouping_texts
from ..derivation.numeric import OneExpression
from .routine import Routine, check_numeric_geometry, model_fingerprint, routines

REALS = {"double": float64, "float": float32}


FLOAT_MAX = 3.4028234663852886e38


def finite_constant(v: float, *, real: str = "double") -> float:
    """``v`` if it is finite in ``real`` (a literal that folds to ``inf``, ``1e308 * 10``, or
    beyond ``FLT_MAX`` in float, would not compile or would compute nonsense); else
    :class:`ConstantError`."""
    import math

    if not math.isfinite(v) or (real == "float" and abs(v) > FLOAT_MAX):
        raise ConstantError("code generation", f"constant {v!r} is not a finite {real}")
    return v


def check_constants(model: GravityModel, *, real: str = "double") -> None:
    """Every numeric base parameter (built-in ``BETA_DEFAULT``) finite, naming the first that is not."""
    for k, (name, b) in enumerate(zip(model.base.names, model.base.beta)):
        if sp.sympify(b).is_number:
            try:
                finite_constant(float(b), real=real)
            except (ConstantError, OverflowError, TypeError):
                raise ConstantError(
                    model.description.source or "code generation",
                    f"base parameter beta[{k}] {name!r} = {sp.sstr(b)[:40]} is not a finite {real}: "
                    "refusing to generate code with it",
                ) from None


def c_comment(text) -> str:
    """``text`` safe inside a C block comment: printable ASCII only (other characters, and the
    backslash and ``?`` of line splices and trigraphs such as ``??/``, as ``<U+XXXX>``), and no
    ``/*`` or ``*/``."""
    out = "".join(ch if (" " <= ch <= "~" and ch not in "\\?") else f"<U+{ord(ch):04X}>" for ch in str(text))
    while "*/" in out or "/*" in out:
        out = out.replace("*/", "* /").replace("/*", "/ *")
    return out


MAX_PREFIX = 100
"""Longest prefix (characters): the longest file named after it,
``<prefix>_gravity_ext.cpython-311-x86_64-linux-gnu.so``, must fit the file system's 255-byte
limit on one path component."""
DEFAULT_PREFIX_CHARS = 64
"""Longest default prefix: a longer robot name (names may have 256 characters) is cut to its first
55 characters, ``_`` and the first 8 hexadecimal digits of the SHA-256 of the full name
(:func:`short_name`), deterministic; the files' contents still carry the full name."""


def check_prefix(prefix: str, where: str = "--prefix") -> str:
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", prefix or ""):
        raise OptionError(
            where, f"{prefix[:80]!r} is not a C identifier (letters, digits, underscores; not starting with a digit)"
        )
    if len(prefix) > MAX_PREFIX:
        raise OptionError(
            where,
            f"{len(prefix)} characters, at most {MAX_PREFIX} (the file names built from it must fit "
            "the file system's 255 bytes)",
        )
    return prefix


def short_name(identifier: str, full: str | None = None, *, limit: int = DEFAULT_PREFIX_CHARS) -> str:
    """``identifier`` if at most ``limit`` characters, else its first ``limit - 9`` characters,
    ``_`` and 8 hexadecimal digits of the SHA-256 of ``full`` (default ``identifier``): file and
    folder names built from a robot's name stay within the file system's component limit."""
    if len(identifier) <= limit:
        return identifier
    import hashlib

    digest = hashlib.sha256((identifier if full is None else full).encode("utf-8", "surrogatepass")).hexdigest()[:8]
    return f"{identifier[: limit - 9]}_{digest}"


def default_prefix(model: GravityModel) -> str:
    """The robot's name as a C identifier (``[^A-Za-z0-9_]`` as ``_``, ``robot_`` before a
    leading digit), at most :data:`DEFAULT_PREFIX_CHARS` characters (:func:`short_name`)."""
    name = model.description.name
    p = re.sub(r"[^A-Za-z0-9_]", "_", name)
    return short_name(p if re.fullmatch(r"[A-Za-z_]\w*", p) else f"robot_{p}", name)


class _Printer(OneExpression, C99CodePrinter):
    """C99 printer: rationals and floats as literals of the chosen real type."""

    def __init__(self, real_type):
        super().__init__({"type_aliases": {real: real_type}})
        self._float = real_type is float32

    def _lit(self, v: float) -> str:
        s = repr(finite_constant(float(v), real="float" if self._float else "double"))
        if "e" not in s and "." not in s and "inf" not in s and "nan" not in s:
            s += ".0"
        return s + ("f" if self._float else "")

    def _print_Rational(self, expr):
        return self._lit(float(expr))

    def _print_Integer(self, expr):
        return self._lit(int(expr))

    def _print_Float(self, expr):
        return self._lit(float(expr))

    def _print_NumberSymbol(self, expr):
        return self._lit(float(expr))

    def _print_Pow(self, expr):
        if expr.is_number:
            return self._lit(float(expr))
        return super()._print_Pow(expr)

    def _print_Function(self, expr):
        if expr.is_number:
            return self._lit(float(expr))
        return super()._print_Function(expr)

    _print_sin = _print_cos = _print_Function

    # Sums and products in the order of their operands' latency. C evaluates ``a + b + c`` as
    # ``(a + b) + c``: SymPy's print order can put the operand that is ready last (the end of a
    # chain of rotations) first, so that every later operation waits for it. Here the two
    # operands ready first are combined first (Huffman's rule on the depth, in operations on
    # the longest path from the routine's inputs and sines and cosines), so that the last
    # operand to be ready meets one operation. The same terms and factors, in another order:
    # the value differs by rounding only. ``_depth`` holds the depth of each assigned name
    # (set by :func:`_print_body`; without it every name is ready at once).
    _depth: dict | None = None

    def _ready(self, e) -> int:
        """Operations on the longest path to ``e`` as :meth:`_print_Add` / :meth:`_print_Mul`
        print it."""
        if e.is_Symbol:
            return (self._depth or {}).get(e.name, 0)
        if e.is_Number or not e.args:
            return 0
        if e.is_Add or (e.is_Mul and self._plain_mul(e)):
            return self._combine([(self._ready(a), 0, "") for a in self._operands(e)])[0]
        return 1 + max(self._ready(a) for a in e.args)

    @staticmethod
    def _plain_mul(e) -> bool:
        """A product without a power (a division, ``pow``: printed as SymPy prints them)."""
        return not any(a.is_Pow for a in e.args)

    @staticmethod
    def _operands(e):
        return [a for a in e.args if not (e.is_Mul and a.is_Number)] if e.is_Mul else list(e.args)

    @staticmethod
    def _combine(items, op: str = " + ", neg: str = " - "):
        """Huffman's rule on ``(depth, sign, text)``: the two operands ready first combined
        first, ties in the given order (so the output is deterministic). ``sign`` 1 is a term
        subtracted (sums only)."""
        items = [(d, k, s, t) for k, (d, s, t) in enumerate(items)]
        n = len(items)
        while len(items) > 1:
            items.sort(key=lambda x: (x[0], x[1]))
            (d0, _, s0, a), (d1, _, s1, b), *items = items
            if s0 == s1:
                text, s = f"{a}{op}{b}", s0
            elif s1:
                text, s = f"{a}{neg}{b}", 0
            else:
                text, s = f"{b}{neg}{a}", 0
            items.append((max(d0, d1) + 1, n, s, f"({text})" if items else text))
            n += 1
        d, _, s, t = items[0]
        return d, s, t

    def _print_Add(self, expr, order=None):
        terms = []
        for a in expr.as_ordered_terms():
            negative = a.could_extract_minus_sign()
            b = -a if negative else a
            text = self.parenthesize(b, PRECEDENCE["Add"]) if not b.is_Add else f"({self._print(b)})"
            terms.append((self._ready(b), int(negative), text))
        _, s, text = self._combine(terms)
        if s:  # all subtracted: one with a constant factor carries the sign (-K*x), not a negation
            flip = [k for k, a in enumerate(expr.as_ordered_terms()) if a.is_Mul and _constant_factor(a)]
            if not flip:
                return f"-({text})"
            k = flip[0]
            terms[k] = (terms[k][0], 0, self._print(expr.as_ordered_terms()[k]))
            _, s, text = self._combine(terms)
        return text

    def _print_Mul(self, expr):
        if not self._plain_mul(expr):
            return super()._print_Mul(expr)
        coeff = sp.Mul(*[a for a in expr.args if a.is_Number])
        factors = [(self._ready(a), 0, self.parenthesize(a, PRECEDENCE["Mul"])) for a in self._operands(expr)]
        negative = bool(coeff.is_negative)
        if negative:
            coeff = -coeff
        if coeff != 1 or not factors:
            factors.insert(0, (0, 0, self.parenthesize(coeff, PRECEDENCE["Mul"])))
        _, _, text = self._combine(factors, op="*")
        return f"-{text}" if negative else text


def _constant_factor(e) -> bool:
    """A product with a number factor other than +-1 (its sign is free in the constant)."""
    c = sp.Mul(*[a for a in e.args if a.is_Number])
    return c not in (1, -1)


_BODIES: dict = {}
"""``(routine, real, rtype, P) -> lines``: C bodies printed in a forked child (:func:`_print_there`)."""


def _print_there(real: str, prefix: str):
    """``also`` for :func:`gravsym.codegen.parallel.start`: the child prints the C bodies of
    its routines too (the header's ``real`` and ``prefix``), and they are used here."""
    rtype, P = f"{prefix}_real", prefix.upper()

    def make(routines):
        printer = _Printer(REALS[real])
        return [_print_body(r, printer, rtype, P) for r in routines]

    def take(routines, bodies):
        if not (
            isinstance(bodies, list)
            and len(bodies) == len(routines)
            and all(isinstance(b, list) and all(isinstance(x, str) for x in b) for b in bodies)
        ):
            raise ValueError("C bodies from the child unreadable")
        for r, lines in zip(routines, bodies):
            _BODIES[r, real, rtype, P] = lines
        while len(_BODIES) > 64:  # the oldest first
            del _BODIES[next(iter(_BODIES))]

    return make, take


def _body(r: Routine, printer: _Printer, rtype: str, P: str) -> list[str]:
    real = "float" if printer._float else "double"
    if (r, real, rtype, P) in _BODIES:
        return list(_BODIES[r, real, rtype, P])
    return _print_body(r, printer, rtype, P)


def _two_angle_calls(r: Routine) -> int:
    """The ``<P>_SINCOS2`` calls of the double body of ``r`` (:func:`_print_body`'s pairing)."""
    by_arg: dict = {}
    for _, e in r.trig:
        by_arg.setdefault(e.args[0], set()).add(e.func)
    return sum(len(fs) == 2 for fs in by_arg.values()) // 2


def _print_body(r: Routine, printer: _Printer, rtype: str, P: str) -> list[str]:
    lines = []
    names = {}
    for arg, syms in r.inputs:
        for k, s in enumerate(syms):
            names[s] = arg if arg in r.scalars else f"{arg}[{k}]"
    sub = {k: sp.Symbol(v) for k, v in names.items()}
    printer._depth = {}

    def pr(e, name=None):
        e = e.xreplace(sub)
        if name is not None:
            printer._depth[name] = printer._ready(e)
        return printer.expression(e)

    by_arg: dict = {}
    for s, e in r.trig:  # the argument is q_i, or q_i / D for a coordinate with rational mimics
        by_arg.setdefault(e.args[0], {})[e.func.__name__] = s
    both = [(arg, fs) for arg, fs in by_arg.items() if len(fs) == 2]
    # double: two angles per call, reduced and evaluated together in the lanes of a vector
    paired = [] if printer._float else [both[i : i + 2] for i in range(0, len(both) - 1, 2)]
    for (a0, f0), (a1, f1) in paired:
        lines.append(f"    {rtype} {f0['sin']}, {f0['cos']}, {f1['sin']}, {f1['cos']};")
        lines.append(f"    {P}_SINCOS2({pr(a0)}, {pr(a1)}, &{f0['sin']}, &{f0['cos']}, &{f1['sin']}, &{f1['cos']});")
    done = {a for pair in paired for a, _ in pair}
    for arg, fs in by_arg.items():
        if arg in done:
            continue
        if len(fs) == 2:  # both: one sincos call where the compiler has it
            lines.append(f"    {rtype} {fs['sin']}, {fs['cos']};")
            lines.append(f"    {P}_SINCOS({pr(arg)}, &{fs['sin']}, &{fs['cos']});")
        else:
            ((fn, s),) = fs.items()
            lines.append(f"    const {rtype} {s} = {fn}{'f' if printer._float else ''}({pr(arg)});")
    for s, e in r.assignments:
        lines.append(f"    const {rtype} {s} = {pr(e, str(s))};")
    for i, e in enumerate(r.outputs):
        lines.append(f"    {r.output}[{i}] = {pr(e)};")
    # a robot whose torque ignores an input must still compile with -Wextra
    return [f"    (void){arg};" for arg, _ in r.inputs] + lines


# fdlibm's minimax kernels for sin and cos on [-pi/4, pi/4] (k_sin.c S1..S6, k_cos.c C1..C6)
_SIN = (
    "-1.66666666666666324348e-01",
    "8.33333333332248946124e-03",
    "-1.98412698298579493134e-04",
    "2.75573137070700676789e-06",
    "-2.50507602534068634195e-08",
    "1.58969099521155010221e-10",
)
_COS = (
    "4.16666666666666019037e-02",
    "-1.38888888888741095749e-03",
    "2.48015872894767294178e-05",
    "-2.75573143513906633035e-07",
    "2.08757232129817482790e-09",
    "-1.13596475577881948265e-11",
)
# x * 2/pi + 1.5 * 2^52 rounds x * 2/pi to the integer n held in the low mantissa bits; pi/2 in two parts
_REDUCE = ("6755399441055744.0", "0.63661977236758134308", "1.57079632673412561417", "6.07710050650619224932e-11")


def _estrin(k, z: str, w: str) -> str:
    """k[0] + k[1] z + ... + k[5] z^5 as (k0 + z k1) + w ((k2 + z k3) + w (k4 + z k5)), w = z^2:
    the same operations in the same order in every kernel, so that they agree bit for bit."""
    return f"({k[0]} + {z} * {k[1]}) + {w} * (({k[2]} + {z} * {k[3]}) + {w} * ({k[4]} + {z} * {k[5]}))"


def _barrier(prefix: str, P: str) -> list[str]:
    """``<P>_BARRIER_(v)``: the compiler must take the value of the variable ``v`` as unknown
    where it stands. Without it, reassociation (``-ffast-math``, ``-Ofast``,
    ``-fassociative-math``, ``-funsafe-math-optimizations``, GCC and Clang alike) folds
    ``(x 2/pi + 1.5 2^52) - 1.5 2^52`` back into ``x 2/pi``, so the rounding to an integer is
    lost and the torques are tens of N m off; and it may merge the two steps of the two-part
    reduction into one product by pi/2. An empty ``__asm__`` with the variable in the register
    that holds it (``x`` on x86 SSE2, ``w`` on AArch64 and ARM VFP with double registers, ``r`` on
    ARM without them, where a double is a pair of core registers) costs no instruction; any other
    compiler or target gets a volatile store and load, which standard C does not let it fold.
    ``__FAST_MATH__`` cannot be tested instead: ``-fassociative-math`` alone does not define it."""
    return [
        f"/* {P}_BARRIER_(v): the compiler must take v as unknown here. It keeps the range reduction",
        "   exact under every optimisation flag: without it, reassociation (-ffast-math, -Ofast,",
        "   -fassociative-math, -funsafe-math-optimizations) folds (x*2/pi + 1.5*2^52) - 1.5*2^52 into",
        "   x*2/pi and the rounding to an integer is lost, or merges the two steps by the two-part",
        "   pi/2. No instruction on x86 SSE2, AArch64 and ARM (an empty asm on the register: a VFP",
        "   register, or the core registers that hold a double without a double FPU, as on the",
        "   Cortex-M4F); elsewhere a volatile store and load. */",
        "#if defined(__GNUC__) && defined(__SSE2__)",
        f'#define {P}_BARRIER_(v) __asm__("" : "+x"(v))',
        "#elif defined(__GNUC__) && (defined(__aarch64__) || (defined(__ARM_FP) && (__ARM_FP & 8)))",
        f'#define {P}_BARRIER_(v) __asm__("" : "+w"(v))',
        "#elif defined(__GNUC__) && defined(__arm__)",
        f'#define {P}_BARRIER_(v) __asm__("" : "+r"(v))',
        "#else",
        f"#define {P}_BARRIER_(v) do {{ volatile double {prefix}_barrier_ = (v); (v) = {prefix}_barrier_; }} while (0)",
        "#endif",
    ]


def _double_sincos(prefix: str, P: str, always_inline: bool = False) -> list[str]:
    """The double header's sincos: a portable scalar kernel and, for GCC/Clang, one angle with
    its sine and cosine in the two lanes of a vector and two angles in the lanes of vectors.
    The three do the same IEEE operations per angle, so they give the same bits.
    ``always_inline``: the two-angle kernel is declared so (a routine has three calls or more)."""
    v, l = f"{prefix}_v2d_", f"{prefix}_v2l_"
    inline2 = "static inline __attribute__((always_inline))" if always_inline else "static inline"
    M, INV, P1, P2 = _REDUCE
    k1 = [f"k[{i}]" for i in range(len(_SIN))]  # the one-angle kernel's constants: {S_i, C_i}
    table2 = (*_REDUCE, *_SIN, *_COS, "0.5", "1.0")  # the two-angle kernel's, both lanes alike
    k2 = {c: f"k[{i}]" for i, c in enumerate(table2)}
    return [
        "/* Double: range reduction to [-pi/4, pi/4] by n*pi/2 (two-part pi/2) and fdlibm's",
        "   minimax kernels (k_sin.c, k_cos.c; error below 1 ulp), about 40 flops for both; libm",
        f"   outside |x| < 1e5 and for NaN. Define {P}_LIBM_SINCOS to use libm's sin and cos always. */",
        *_barrier(prefix, P),
        f"static inline void {prefix}_sincos_(double x, double *s, double *c)",
        "{",
        "    if (!(fabs(x) < 1e5)) { *s = sin(x); *c = cos(x); return; }",
        "    {",
        f"        double y = x * {INV} + {M}, r;",
        f"        {P}_BARRIER_(y);",
        f"        const double fn = y - {M};",
        "        const int n = (int)fn;  /* |fn| < 63662 */",
        f"        r = x - fn * {P1};",
        f"        {P}_BARRIER_(r);",
        f"        r = r - fn * {P2};",
        "        const double z = r * r, w = z * z, hz = 0.5 * z, v = 1.0 - hz;",
        f"        const double sr = r + (z * r) * ({_estrin(_SIN, 'z', 'w')});",
        f"        const double cr = v + (((1.0 - v) - hz) + w * ({_estrin(_COS, 'z', 'w')}));",
        # quadrant: the signs are exact multiplications by +-1
        "        const int odd = n & 1;",
        "        const double a = odd ? cr : sr, b = odd ? sr : cr;",
        "        *s = a * (double)(1 - (n & 2));",
        "        *c = b * (double)(1 - ((n + 1) & 2));",
        "    }",
        "}",
        "/* GCC/Clang vectors where the CPU has two double lanes (x86-64 SSE2, AArch64 NEON; elsewhere",
        "   the scalar kernel): the same kernel in the lanes of a vector. One angle has its",
        "   sine and cosine polynomials in the two lanes; two angles are reduced and evaluated side by",
        "   side. The quadrant comes from the bits of the rounded angle (a mask swap and a sign-bit",
        "   flip, no branch, no int/double conversion). Constants are read through an opaque pointer:",
        "   GCC would otherwise build each two-lane constant from a scalar with a shuffle (a vector",
        "   ALU operation), and those ALUs are what a gravity routine waits for (bench/codegen.py:",
        "   ur5 17 ns against 22 ns, panda 36 ns against 41 ns, against the previous kernel).",
        *(
            [
                "   The two-angle kernel is always inlined (a routine here calls it three times or more):",
                "   GCC -O2 inlines two such calls, of three one, and calls the others, their results",
                "   passed through memory (bench/codegen.py: panda 47 ns against 42 ns). Not declared so",
                "   with two calls or fewer (ur5: 21.2 ns against 20.6 ns), nor the one-angle kernel.",
            ]
            if always_inline
            else []
        ),
        f"   Define {P}_NO_VECTOR_SINCOS for the scalar kernel. */",
        f"#if defined(__GNUC__) && (defined(__SSE2__) || defined(__aarch64__)) && !defined({P}_NO_VECTOR_SINCOS) \\",
        f"    && !defined({P}_LIBM_SINCOS)",
        f"typedef double {v} __attribute__((vector_size(16)));",
        f"typedef unsigned long long {l} __attribute__((vector_size(16)));",
        f"static const {v} {prefix}_sincos1_k_[{len(k1)}] = {{"
        + ", ".join(f"{{{a}, {b}}}" for a, b in zip(_SIN, _COS))
        + "};",
        f"static inline void {prefix}_sincos1_(double x, double *s, double *c)",
        "{",
        "    if (!(fabs(x) < 1e5)) { *s = sin(x); *c = cos(x); return; }",
        "    {",
        f"        const {v} *k = {prefix}_sincos1_k_;",
        '        __asm__("" : "+r"(k));  /* opaque: the constants stay memory operands */',
        f"        double y = x * {INV} + {M}, r;",
        f"        {P}_BARRIER_(y);",
        f"        const double fn = y - {M};",
        f"        r = x - fn * {P1};",
        f"        {P}_BARRIER_(r);",
        f"        r = r - fn * {P2};",
        "        const double z = r * r, w = z * z, hz = 0.5 * z, v = 1.0 - hz;",
        f"        const {v} Z = {{z, z}}, W = {{w, w}}, U = {{z * r, w}}, A = {{r, (1.0 - v) - hz}}, B = {{-0.0, v}}, Y = {{y, y}};",
        f"        const {v} p = {_estrin(k1, 'Z', 'W')};",
        f"        const {l} R = ({l})(B + (A + U * p)), n = ({l})Y, sw = {{R[1], R[0]}};",
        f"        const {l} cos_lane = {{0, 0x8000000000000000ULL}};",
        f"        const {l} d = (R ^ sw) & -(n & 1);",
        f"        const {v} sc = ({v})(R ^ d ^ ((n & 2) << 62) ^ ((n << 63) & cos_lane));",
        "        *s = sc[0]; *c = sc[1];",
        "    }",
        "}",
        f"static const {v} {prefix}_sincos2_k_[{len(table2)}] = {{" + ", ".join(f"{{{a}, {a}}}" for a in table2) + "};",
        f"{inline2} void {prefix}_sincos2_(double x0, double x1, double *s0, double *c0, double *s1, double *c1)",
        "{",
        f"    if (!(fabs(x0) < 1e5) || !(fabs(x1) < 1e5)) {{ {prefix}_sincos1_(x0, s0, c0); {prefix}_sincos1_(x1, s1, c1); return; }}",
        "    {",
        f"        const {v} *k = {prefix}_sincos2_k_;",
        '        __asm__("" : "+r"(k));',
        f"        const {v} x = {{x0, x1}};",
        f"        {v} y = x * {k2[INV]} + {k2[M]}, r;",
        f"        {P}_BARRIER_(y);",
        f"        const {v} fn = y - {k2[M]};",
        f"        r = x - fn * {k2[P1]};",
        f"        {P}_BARRIER_(r);",
        f"        r = r - fn * {k2[P2]};",
        f"        const {v} z = r * r, w = z * z, hz = {k2['0.5']} * z, v = {k2['1.0']} - hz;",
        f"        const {l} n = ({l})y;",
        f"        const {l} bs = ({l})(r + (z * r) * ({_estrin([k2[c] for c in _SIN], 'z', 'w')}));",
        f"        const {l} bc = ({l})(v + ((({k2['1.0']} - v) - hz) + w * ({_estrin([k2[c] for c in _COS], 'z', 'w')})));",
        f"        const {l} d = (bs ^ bc) & -(n & 1), ss = (n & 2) << 62;",
        f"        const {v} s = ({v})(bs ^ d ^ ss), c = ({v})(bc ^ d ^ ss ^ (n << 63));",
        "        *s0 = s[0]; *c0 = c[0]; *s1 = s[1]; *c1 = c[1];",
        "    }",
        "}",
        f"#define {P}_SINCOS(x, s, c) {prefix}_sincos1_((x), (s), (c))",
        f"#define {P}_SINCOS2(x0, x1, s0, c0, s1, c1) {prefix}_sincos2_((x0), (x1), (s0), (c0), (s1), (c1))",
        f"#elif !defined({P}_LIBM_SINCOS)",
        f"#define {P}_SINCOS(x, s, c) {prefix}_sincos_((x), (s), (c))",
        f"#define {P}_SINCOS2(x0, x1, s0, c0, s1, c1) ({prefix}_sincos_((x0), (s0), (c0)), {prefix}_sincos_((x1), (s1), (c1)))",
        "#else",
        f"#define {P}_SINCOS(x, s, c) (*(s) = sin(x), *(c) = cos(x))",
        f"#define {P}_SINCOS2(x0, x1, s0, c0, s1, c1) ({P}_SINCOS((x0), (s0), (c0)), {P}_SINCOS((x1), (s1), (c1)))",
        "#endif",
    ]


def _c_string(s: str) -> str:
    """A C string literal of ``s``'s UTF-8 bytes: printable ASCII as itself (``?`` as ``\\?``, so
    that no trigraph forms), every other byte as a three-digit octal escape."""
    out = []
    for b in str(s).encode("utf-8"):
        ch = chr(b)
        if ch in '\\"?':
            out.append("\\" + ch)
        elif 0x20 <= b < 0x7F:
            out.append(ch)
        else:
            out.append(f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def run_time_routines(
    model: GravityModel, rs: dict, *, payload: str | None = None, gravity_g: bool = True, arm=None
) -> tuple[dict, str | None]:
    """``gravity_g`` and ``gravity_payload`` for the C header and the NumPy module (issue 19):
    both for a derived robot with numeric parameters (``gravity`` in ``rs``); ``gravity_g``
    only with the description's own parameters (``gravity_g=False`` for identified ones);
    ``gravity_payload`` at ``payload`` or :func:`~gravsym.derivation.payload.default_payload_link`
    (none when the branches part at the base and no link is named); with ``arm`` (an
    :class:`~gravsym.io.arm.ArmModel`) ``gravity_arm``. Returns ``(routines, link)``."""
    out = {}
    jobs, link = _run_time_jobs(model, payload=payload, gravity_g=gravity_g, numeric="gravity" in rs, arm=arm)
    for name, (builder, args) in jobs.items():
        out[name] = builder(*args)
    return out, link


def _run_time_jobs(
    model: GravityModel, *, payload, gravity_g: bool, numeric: bool, arm=None
) -> tuple[dict, str | None]:
    """``({name: (builder, args)}, link)`` of :func:`run_time_routines`."""
    from ..derivation.payload import default_payload_link
    from .routine import arm_routine, gravity_g_routine, is_derived, payload_routine, without_base

    if not numeric or not is_derived(model):
        if payload is not None:
            raise OptionError("--payload", "a payload function needs a derived model with numeric parameters")
        if arm is not None:
            raise OptionError("--arm", "an arm function needs a derived model with numeric parameters")
        return {}, None
    jobs = {}
    tree = without_base(model)  # neither uses the base parameters
    if gravity_g:
        jobs["gravity_g"] = (gravity_g_routine, (tree,))
    link = payload if payload is not None else default_payload_link(model.description)
    if link is not None:
        jobs["gravity_payload"] = (payload_routine, (tree, link))
    if arm is not None:
        jobs["gravity_arm"] = (arm_routine, (tree, arm))
    return jobs, link


def payload_warning(model: GravityModel, *, payload: str | None = None, prefix: str | None = None) -> str | None:
    """The caveat of a default ``<prefix>_gravity_payload`` on a robot with no single tip
    (:func:`~gravsym.derivation.payload.payload_branches`): none written because the robot
    branches at its base, or written at the body where its chains part. ``None`` when a link
    is named (``payload``), the robot has one tip, or no payload function would be written
    (symbolic parameters). The CLI logs it as a warning."""
    from ..derivation.payload import payload_branches
    from .routine import is_derived

    d = model.description
    if (
        payload is not None
        or d.geometry_symbols()
        or not all(sp.sympify(p).is_number for p in model.pi)
        or not is_derived(model)
    ):
        return None
    found = payload_branches(d)
    if found is None:
        return None
    body, tips = found
    fn = f"{prefix if prefix is not None else default_prefix(model)}_gravity_payload"
    names = ", ".join(repr(t) for t in tips[:8]) + (f" and {len(tips) - 8} more" if len(tips) > 8 else "")
    what = (
        f"no {fn}: {d.name!r} branches at its base {body!r} into {len(tips)} chains ({names}), so no link carries "
        "them all"
        if body == d.root
        else f"{fn} is at {body!r}, where {d.name!r} branches into {len(tips)} chains ({names}), not at a tip"
    )
    if d.is_closed:  # sub-chains of closed chains are refused
        return f"{what}; pass --payload LINK"
    return f"{what}; pass --tip LINK (a sub-chain, its payload at LINK) or --payload LINK"


def start_run_time_routines(
    model: GravityModel,
    *,
    payload: str | None = None,
    gravity_g: bool = True,
    header: tuple[str, str | None] | None = None,
    arm=None,
) -> None:
    """Start computing ``model``'s run-time routines (:func:`run_time_routines`) in a forked
    child (:mod:`gravsym.codegen.parallel`), e.g. right after the recursion, while this process
    computes the base parameters and the other routines; the routines' first use collects them.
    Nothing is started where it would not be used (a symbolic parameter, no second CPU, ...).
    With ``header=(real, prefix)`` (prefix ``None``: the robot's) the child prints their C
    bodies for that header too."""
    from .parallel import start

    if model.description.geometry_symbols() or not all(sp.sympify(p).is_number for p in model.pi):
        return
    try:
        jobs, _ = _run_time_jobs(model, payload=payload, gravity_g=gravity_g, numeric=True, arm=arm)
    except GravsymError:
        return  # reported where the routines are needed
    also = None
    if header is not None and header[0] in REALS:
        also = _print_there(header[0], header[1] if header[1] is not None else default_prefix(model))
    start(list(jobs.values()), also)


ORDER = ("gravity", "gravity_beta", "base_regressor", "gravity_measured", "gravity_g", "gravity_payload", "gravity_arm")
"""The routines in the order every generated file lists them."""


def start_routines(
    model: GravityModel,
    *,
    payload: str | None = None,
    gravity_g: bool = True,
    header: tuple[str, str] | None = None,
    arm=None,
) -> None:
    """Start :func:`all_routines`' forked child (its arguments): the run-time routines, unless
    started after the recursion already, and ``base_regressor`` (the costliest base routine:
    N x B outputs, where ``gravity`` and ``gravity_beta`` are recursions), on a second core
    while this process computes the others (:mod:`gravsym.codegen.parallel`). Called early
    (before the checked calls' limits compute ``gravity``), the child starts sooner."""
    from .routine import base_routine, has_numeric_parameters

    jobs, _ = _run_time_jobs(
        model, payload=payload, gravity_g=gravity_g, numeric=has_numeric_parameters(model), arm=arm
    )
    if not base_routine.has(model, "base_regressor"):
        from .parallel import start

        check_numeric_geometry(model)
        start(
            [*jobs.values(), (base_routine, (model, "base_regressor"))],
            None if header is None else _print_there(*header),
        )


def all_routines(
    model: GravityModel,
    *,
    plan=None,
    payload: str | None = None,
    gravity_g: bool = True,
    header: tuple[str, str] | None = None,
    arm=None,
) -> tuple[dict, str | None]:
    """Every routine of the generated files, in :data:`ORDER`: ``gravity`` (numeric
    parameters), ``gravity_beta``, ``base_regressor``, with ``plan`` ``gravity_measured``, and
    the run-time ``gravity_g`` / ``gravity_payload`` / ``gravity_arm`` (:func:`run_time_routines`). Returns
    ``(routines, payload link)``. With ``header=(real, prefix)`` a forked child computing some
    of them (:mod:`gravsym.codegen.parallel`) prints their C bodies for that header too."""
    from .routine import require_base

    require_base(model)
    start_routines(model, payload=payload, gravity_g=gravity_g, header=header, arm=arm)
    rs = routines(model)
    if plan is not None:
        from .routine import measured_routine

        rs["gravity_measured"] = measured_routine(model, plan)
    extra, link = run_time_routines(model, rs, payload=payload, gravity_g=gravity_g, arm=arm)
    rs.update(extra)
    return {k: rs[k] for k in ORDER if k in rs}, link


def c_header(
    model: GravityModel,
    *,
    real: str = "double",
    prefix: str | None = None,
    parameters_note: str | None = None,
    plan=None,
    trust=None,
    payload: str | None = None,
    limits=None,
    limit_margin=None,
    tau_max=None,
    arm=None,
) -> dict[str, str]:
    """``{"<prefix>_gravity.h": source}`` for ``model``.

    Parameters
    ----------
    real : {"double", "float"}, keyword-only
        The real type of every argument and temporary.
    prefix : str, keyword-only
        C identifier prefixing every function and macro (default: the robot's name).
    parameters_note : str, keyword-only
        Where the built-in parameters come from, when not the description (identified ones,
        :func:`gravsym.measure.identify.with_base_values`); written into the header's comment.
    plan : sequence of gravsym.measure.plan.Measurement, keyword-only
        Also write ``<prefix>_gravity_measured(q, c, tau)``, the model in measurement form
        with the plan's measured torques ``c`` (K of them, ``<P>_K``) given at run time.
    trust : (lo, hi), keyword-only
        A learned model's training box (per-joint ranges, rad or m): also write ``<P>_TRAIN_LO``,
        ``<P>_TRAIN_HI`` and ``int <prefix>_inside(q)``, 1 when every joint is within its range
        (a controller falls back to a safe mode outside it); ``<prefix>_gravity_checked`` sets
        ``<P>_FAULT_TRUST`` outside it.
    limits : gravsym.codegen.limits.CodeLimits, keyword-only
        ``<P>_Q_LO``, ``<P>_Q_HI``, ``<P>_TAU_MAX`` of the checked calls
        (``<prefix>_<routine>_checked``); default :func:`gravsym.codegen.limits.code_limits`
        of the model with ``limit_margin`` and ``tau_max`` (``--limit-margin``, ``--tau-max``).
    payload : str, keyword-only
        The link of ``<prefix>_gravity_payload(q, m, c, tau)`` (default: the last link of the
        chain, :func:`gravsym.derivation.payload.default_payload_link`). With the description's
        parameters built in the header also has ``<prefix>_gravity_g(q, g, tau)``, gravity
        given at run time (not with identified ones, ``parameters_note``).
    arm : gravsym.io.arm.ArmModel, keyword-only
        A user's arm carried by the robot (``--arm FILE``): also write
        ``<prefix>_gravity_arm(q, arm, s, tau)``, the robot's gravity plus the support level
        ``s`` times the arm's, the segments' masses, centre-of-mass distances and lengths
        given at run time, and ``<prefix>_arm_table(body_mass, lengths, arm)`` filling them
        from the file's body-segment table (:func:`arm_c`).
    """
    if real not in REALS:
        raise OptionError("--real", f"unknown real type {real!r} (double or float)")
    prefix = check_prefix(prefix if prefix is not None else default_prefix(model))
    P = prefix.upper()
    check_constants(model, real=real)
    printer = _Printer(REALS[real])
    rs, link = all_routines(
        model, plan=plan, payload=payload, gravity_g=parameters_note is None, header=(real, prefix), arm=arm
    )
    if limits is None:
        from .limits import code_limits

        limits = code_limits(
            model,
            margin=limit_margin,
            tau_max=tau_max,
            train=trust,
            routine=rs.get("gravity"),
            arm=arm if "gravity_arm" in rs else None,
            arm_routine=rs.get("gravity_arm"),
        )
    d = model.description
    N, B = model.dof, model.base.count
    rtype = f"{prefix}_real"
    src = d.source.replace("\\", "/").split("/")[-1]
    units = [("rad" if j.kind.is_revolute else "m") for j in d.independent_joints]
    tunits = [("N m" if j.kind.is_revolute else "N") for j in d.independent_joints]
    out = [
        f"/* {prefix}_gravity.h -- generated by gravsym {__version__}; do not edit. */",
        "/*",
        f" * Robot: {c_comment(d.name)}, from {c_comment(src)} (sha256 {d.source_hash})",
        f" * Sign convention: {SIGN_CONVENTION}.",
        " * Units: SI. Joint order (q[i], tau[i]):",
    ]
    if d.chain is not None:
        out.insert(
            -2,
            f" * Sub-chain {c_comment(d.chain.base)} -> {c_comment(d.chain.tip)}: gravity in the base frame, "
            "bodies hanging off the chain lumped in (their joints frozen at 0).",
        )
    for i, (j, u, tu) in enumerate(zip(d.independent_joints, units, tunits)):
        out.append(f" *   [{i}] {c_comment(j.name)}: q in {u}, tau in {tu}")
    out.append(
        f" * Gravity of the built-in functions, base frame: ({', '.join(repr(float(v)) for v in d.gravity)}) m/s^2"
        + (f"; {prefix}_gravity_g takes it at run time." if "gravity_g" in rs else ".")
    )
    if parameters_note:
        out.append(f" * Built-in parameters: {c_comment(parameters_note)}.")
    groups = grouping_texts(model)
    regrouped = [g != n for g, n in zip(groups, model.base.names)]  # a learned model's coefficients never are
    kind = "exact grouping" if model.base.exact else f"numeric grouping ({c_comment(model.base.reason)})"
    out.append(
        " * Base parameters beta[k]"
        + (f" and their {kind} (parameters in the body frames):" if any(regrouped) else ":")
    )
    for k, (name, beta) in enumerate(zip(model.base.names, model.base.beta)):
        val = f" = {float(beta):.17g}" if sp.sympify(beta).is_number else ""
        out.append(f" *   beta[{k}] {c_comment(name)}" + (f" = {c_comment(groups[k])}" if regrouped[k] else "") + val)
    out += [
        f" * {prefix}_base_regressor writes Y row-major: Y[i*{P}_B + k] = d tau[i] / d beta[k].",
        " * No allocation, no I/O, no mutable state: every function is reentrant.",
        f" * Checked calls (fail safe): <prefix>_<routine>_checked(..., tau, policy) return a status of {P}_FAULT_*",
        f" * bits and write torques always finite and within {P}_TAU_MAX; see the last block of this file.",
        " */",
        f"#ifndef {P}_GRAVITY_H",
        f"#define {P}_GRAVITY_H",
        "",
        "#include <math.h>",
        "#include <stdint.h>",
        "#include <string.h>",
        "",
        f"#define {P}_N {N}",
        f"#define {P}_B {B}",
        f'#define {P}_GRAVSYM_VERSION "{__version__}"',
        f'#define {P}_SOURCE_SHA256 "{d.source_hash}"',
        f'#define {P}_MODEL_SHA256 "{model_fingerprint(model)}"',
        f"#define {P}_JOINT_NAMES {{{', '.join(_c_string(n) for n in d.joint_names)}}}",
        f"#define {P}_BETA_NAMES {{{', '.join(_c_string(n) for n in model.base.names)}}}",
        *([f"#define {P}_K {len(plan)}"] if plan is not None else []),
        *([f"#define {P}_PAYLOAD_LINK {_c_string(link)}"] if "gravity_payload" in rs else []),
        *(arm_macros(arm, P, printer) if "gravity_arm" in rs else []),
    ]
    if "gravity" in rs:
        out.append(f"#define {P}_BETA_DEFAULT {{{', '.join(printer._lit(float(b)) for b in model.base.beta)}}}")
    out += ["", *limits_macros(limits, P, printer, d.joint_names)]
    out += [
        "",
        f"typedef {real} {rtype};",
        "",
        "/* sin and cos of one angle in one call. */",
    ]
    if real == "double":
        out += _double_sincos(prefix, P, always_inline=max(map(_two_angle_calls, rs.values()), default=0) > 2)
    else:
        out += [
            "/* Float: GCC's sincos builtin (libm's sincosf), else sinf and cosf (Clang, which has no",
            f"   __builtin_sincosf, and other compilers). Define {P}_NO_SINCOS for the latter. */",
            f"#if defined(__GNUC__) && !defined(__clang__) && !defined({P}_NO_SINCOS)",
            f"#define {P}_SINCOS(x, s, c) __builtin_sincosf((x), (s), (c))",
            "#else",
            f"#define {P}_SINCOS(x, s, c) (*(s) = sinf(x), *(c) = cosf(x))",
            "#endif",
        ]
    out += [
        "",
    ]
    sigs = {
        "gravity": (
            f"void {prefix}_gravity(const {rtype} q[{P}_N], {rtype} tau[{P}_N])",
            "tau_g(q) with the description's parameters built in.",
        ),
        "gravity_beta": (
            f"void {prefix}_gravity_beta(const {rtype} q[{P}_N], const {rtype} beta[{P}_B], {rtype} tau[{P}_N])",
            "tau_g(q) = Y_b(q) beta with the base parameters given at run time.",
        ),
        "base_regressor": (
            f"void {prefix}_base_regressor(const {rtype} q[{P}_N], {rtype} Y[{P}_N * {P}_B])",
            "the base regressor Y_b(q), row-major.",
        ),
    }
    if "gravity_g" in rs:
        sigs["gravity_g"] = (
            f"void {prefix}_gravity_g(const {rtype} q[{P}_N], const {rtype} g[3], {rtype} tau[{P}_N])",
            "tau_g(q) for the gravity vector g (m/s^2) given at run time in the base frame (a tilted or\n"
            "   moving base, an IMU's reading), the description's parameters built in; linear in g.",
        )
    if "gravity_payload" in rs:
        sigs["gravity_payload"] = (
            f"void {prefix}_gravity_payload(const {rtype} q[{P}_N], {rtype} m, const {rtype} c[3], {rtype} tau[{P}_N])",
            f"tau_g(q) of the robot (the parameters of {prefix}_gravity) carrying a payload of mass m (kg) with its centre\n"
            f"   of mass at c (m) in the frame of link {c_comment(link)} ({P}_PAYLOAD_LINK); m = 0 gives {prefix}_gravity.",
        )
    if "gravity_arm" in rs:
        sigs["gravity_arm"] = (
            f"void {prefix}_gravity_arm(const {rtype} q[{P}_N], const {rtype} arm[{P}_ARM_SIZE], {rtype} s, {rtype} tau[{P}_N])",
            f"tau_g(q) of the robot (the parameters of {prefix}_gravity) plus s (the arm weight support, 0..1) times the\n"
            f"   torque holding the user's arm: arm[3*i], arm[3*i+1], arm[3*i+2] are segment i's mass (kg), centre-of-mass\n"
            f"   distance from its proximal joint centre (m) and length (m), segments {P}_ARM_NAMES on links {P}_ARM_LINKS;\n"
            f"   {prefix}_arm_table fills arm from the body-segment table. s = 0 gives {prefix}_gravity.",
        )
    if plan is not None:
        names = model.joint_names
        sigs["gravity_measured"] = (
            f"void {prefix}_gravity_measured(const {rtype} q[{P}_N], const {rtype} c[{P}_K], {rtype} tau[{P}_N])",
            "tau_g(q) = W(q) c in measurement form: c[k] is the static torque measured on joint\n   "
            + "\n   ".join(
                f"c[{k}]: {c_comment(names[m.joint])} at q = ({', '.join(sp.sstr(v) for v in m.posture)})"
                for k, m in enumerate(plan)
            )
            + "\n   (recalibrate by measuring again; no recompile).",
        )
    if trust is not None:
        lo, hi = (tuple(float(v) for v in x) for x in trust)
        if len(lo) != N or len(hi) != N or not all(math.isfinite(v) for v in lo + hi):
            raise ValueError(f"trust: {N} finite lower and upper bounds expected")
        out += [
            f"#define {P}_TRAIN_LO {{{', '.join(printer._lit(v) for v in lo)}}}",
            f"#define {P}_TRAIN_HI {{{', '.join(printer._lit(v) for v in hi)}}}",
            "",
            "/* 1 when q is inside the training box (every joint within the range it was learned on), else 0:",
            f"   outside it the learned model extrapolates. ({P}_Q_LO/_Q_HI are the checked calls' limits.) */",
            f"static inline int {prefix}_inside(const {rtype} q[{P}_N])",
            "{",
            f"    static const {rtype} lo[{P}_N] = {P}_TRAIN_LO;",
            f"    static const {rtype} hi[{P}_N] = {P}_TRAIN_HI;",
            f"    for (int i = 0; i < {P}_N; ++i)",
            "        if (!(q[i] >= lo[i] && q[i] <= hi[i])) return 0;",
            "    return 1;",
            "}",
            "",
        ]
    for key in ORDER:
        if key not in rs:
            continue
        sig, doc = sigs[key]
        out.append(f"/* {doc} */")
        out.append(f"static inline {sig}")
        out.append("{")
        out += _body(rs[key], printer, rtype, P)
        out.append("}")
        out.append("")
    if "gravity_arm" in rs:
        out += arm_c(arm, prefix, printer)
    out += checked_c([k for k in CHECKED_ARGS if k in rs], prefix, real, trust=trust is not None)
    out.append(f"#endif /* {P}_GRAVITY_H */")
    return {f"{prefix}_gravity.h": "\n".join(out) + "\n"}


def operation_counts(model: GravityModel) -> dict[str, int]:
    """Multiplications, additions and trig calls of the generated ``gravity`` routine
    (``gravity_beta`` for a symbolic robot)."""
    rs = routines(model)
    return (rs.get("gravity") or rs["gravity_beta"]).counts()


CHECKED_MARK = "/* ---- checked calls (fail safe) ---- */"
"""The line that starts the header's checked calls, its last block: a learned model's code
(:mod:`gravsym.learn.export`) inserts its residual and full ``<prefix>_gravity`` before it."""

CHECKED_ARGS = {
    "gravity": ((), ()),
    "gravity_beta": (("beta",), (("beta", "P_B"),)),
    "gravity_g": (("g",), (("g", "3"),)),
    "gravity_payload": (("m", "c"), (("&m", "1"), ("c", "3"))),
    "gravity_measured": (("c",), (("c", "P_K"),)),
    "gravity_arm": (("arm", "s"), (("arm", "P_ARM_SIZE"), ("&s", "1"))),
}
"""Per routine: the run-time arguments passed on, and the ones checked finite (pointer, count).
``gravity_arm``'s support level ``s`` is also checked within [0, 1]: outside it (finite) is
``FAULT_LIMIT``, and CLAMP evaluates with ``s`` clamped into [0, 1] (and ``q`` into its limits)."""


def limits_macros(L, P: str, printer, names) -> list[str]:
    """``<P>_Q_LO``, ``<P>_Q_HI``, ``<P>_TAU_MAX`` (:mod:`gravsym.codegen.limits`), the status
    bits and the policies, with a comment saying per joint where each limit comes from."""
    lit = lambda vs: "{" + ", ".join(printer._lit(v) for v in vs) + "}"  # noqa: E731
    return [
        f"/* Limits of the checked calls ({c_comment(L.summary())}):",
        *[f"   [{i}] {c_comment(n)}: {c_comment(L.describe(i))}" for i, n in enumerate(names)],
        f"   The joint-limit margin is {L.margin[0]!r} rad / {L.margin[1]!r} m (--limit-margin). */",
        f"#define {P}_Q_LO {lit(L.lo)}",
        f"#define {P}_Q_HI {lit(L.hi)}",
        f"#define {P}_TAU_MAX {lit(L.tau_max)}",
        f"#define {P}_LIMIT_MARGIN_RAD {printer._lit(L.margin[0])}",
        f"#define {P}_LIMIT_MARGIN_M {printer._lit(L.margin[1])}",
        "/* Status bits of the checked calls (an int, OR of these). */",
        f"#define {P}_OK 0",
        f"#define {P}_FAULT_NONFINITE 1  /* q, a run-time argument (beta, g, m, c) or, with HOLD, tau on entry not finite */",
        f"#define {P}_FAULT_LIMIT 2      /* a finite q outside [{P}_Q_LO, {P}_Q_HI] */",
        f"#define {P}_FAULT_TORQUE 4     /* a computed torque not finite (finite inputs that overflow) */",
        f"#define {P}_FAULT_CLAMPED 8    /* a written torque was limited to +-{P}_TAU_MAX */",
        f"#define {P}_FAULT_TRUST 16     /* learned model: a finite q outside the training box (never set by a derived model) */",
        f"#define {P}_FAULT_ACTED ({P}_FAULT_NONFINITE | {P}_FAULT_LIMIT | {P}_FAULT_TORQUE)  /* the faults the policy acts on */",
        "/* What a checked call writes on a fault of FAULT_ACTED (its last argument, chosen per call). */",
        f"#define {P}_POLICY_ZERO 0   /* zero torque */",
        f"#define {P}_POLICY_HOLD 1   /* tau as given on entry (the caller's last good torque; tau is in/out) */",
        f"#define {P}_POLICY_CLAMP 2  /* on LIMIT alone: the torque at q clamped into the limits; otherwise zero */",
    ]


def checked_c(keys, prefix: str, real: str, *, trust: bool = False, has_measured: bool = False) -> list[str]:
    """The checked calls of the routines ``keys`` (of :data:`CHECKED_ARGS`), and their helpers:
    the header's last block, from :data:`CHECKED_MARK`."""
    P, rt = prefix.upper(), f"{prefix}_real"
    ut, mask, expo = (
        ("uint64_t", "UINT64_C(0x7FF0000000000000)", "11")
        if real == "double"
        else ("uint32_t", "UINT32_C(0x7F800000)", "8")
    )
    out = [
        CHECKED_MARK,
        "/* <prefix>_<routine>_checked(q, [run-time arguments,] tau, policy) returns a status (the bits",
        f"   {P}_FAULT_*, {P}_OK when none) and writes a tau that is always finite and within +-{P}_TAU_MAX:",
        "   * every q[i] and every run-time argument is first tested finite from its bits (exponent not all",
        "     ones), which -ffast-math (-ffinite-math-only) cannot optimise away as it may isfinite(x) or",
        f"     x != x; only finite q are compared with [{P}_Q_LO, {P}_Q_HI] (FAULT_LIMIT);",
        "   * without NONFINITE or LIMIT the plain call is made at q: the same torques, bit for bit; a",
        "     non-finite result is FAULT_TORQUE;",
        "   * on NONFINITE, LIMIT or TORQUE (FAULT_ACTED) the policy decides: ZERO writes 0; HOLD keeps tau",
        "     as given on entry (the caller's last good torque; a non-finite entry becomes 0, FAULT_NONFINITE);",
        "     CLAMP, when LIMIT is the only fault, writes the plain call at q clamped into the limits, and 0",
        "     otherwise (no finite q to clamp); any other policy value acts as ZERO;",
        f"   * every written torque beyond +-{P}_TAU_MAX is set to the bound (FAULT_CLAMPED, also without",
        "     another fault: the torque written is the clamped value).",
        "   A learned model's gravity_checked also sets FAULT_TRUST outside the training box (torque",
        "   computed as usual: the policy does not act on it). No allocation, no static mutable state. */",
        f"static inline int {prefix}_finite_({rt} x)",
        "{",
        f"    {ut} u;",
        "    memcpy(&u, &x, sizeof u);",
        f"    return (u & {mask}) != {mask};  /* {expo} exponent bits all ones: inf or NaN */",
        "}",
        "",
        f"/* {P}_FAULT_NONFINITE and {P}_FAULT_LIMIT of q; qc = q clamped into the limits (0 where not finite). */",
        f"static inline int {prefix}_check_q_(const {rt} q[{P}_N], {rt} qc[{P}_N])",
        "{",
        f"    static const {rt} lo[{P}_N] = {P}_Q_LO;",
        f"    static const {rt} hi[{P}_N] = {P}_Q_HI;",
        f"    int st = {P}_OK, i;",
        f"    for (i = 0; i < {P}_N; ++i) {{",
        f"        if (!{prefix}_finite_(q[i])) {{ st |= {P}_FAULT_NONFINITE; qc[i] = ({rt})0; }}",
        f"        else if (q[i] < lo[i]) {{ st |= {P}_FAULT_LIMIT; qc[i] = lo[i]; }}",
        f"        else if (q[i] > hi[i]) {{ st |= {P}_FAULT_LIMIT; qc[i] = hi[i]; }}",
        "        else qc[i] = q[i];",
        "    }",
        "    return st;",
        "}",
        "",
        f"/* {P}_FAULT_NONFINITE when one of x[0..n-1] is not finite. */",
        f"static inline int {prefix}_check_n_(const {rt} *x, int n)",
        "{",
        "    int i;",
        "    for (i = 0; i < n; ++i)",
        f"        if (!{prefix}_finite_(x[i])) return {P}_FAULT_NONFINITE;",
        f"    return {P}_OK;",
        "}",
        "",
        "/* 1 when the plain call is to be made: no non-finite input, and within the limits or CLAMP. */",
        f"static inline int {prefix}_evaluate_(int st, int policy)",
        "{",
        f"    return !(st & {P}_FAULT_NONFINITE) && (!(st & {P}_FAULT_LIMIT) || policy == {P}_POLICY_CLAMP);",
        "}",
        "",
        f"/* The policy on FAULT_ACTED, then the clamp to +-{P}_TAU_MAX; the final status. */",
        f"static inline int {prefix}_finish_({rt} tau[{P}_N], const {rt} held[{P}_N], int st, int evaluated, int policy)",
        "{",
        f"    static const {rt} tmax[{P}_N] = {P}_TAU_MAX;",
        "    int i;",
        f"    if (st & {P}_FAULT_ACTED) {{  /* not evaluated only on NONFINITE, or LIMIT without CLAMP */",
        f"        if (policy == {P}_POLICY_HOLD)",
        f"            for (i = 0; i < {P}_N; ++i) tau[i] = held[i];",
        f"        else if (!(policy == {P}_POLICY_CLAMP && evaluated && (st & {P}_FAULT_ACTED) == {P}_FAULT_LIMIT))",
        f"            for (i = 0; i < {P}_N; ++i) tau[i] = ({rt})0;",
        "    }",
        f"    for (i = 0; i < {P}_N; ++i) {{",
        f"        if (!{prefix}_finite_(tau[i])) {{ tau[i] = ({rt})0; st |= {P}_FAULT_NONFINITE; }}  /* a held value only */",
        f"        else if (tau[i] > tmax[i]) {{ tau[i] = tmax[i]; st |= {P}_FAULT_CLAMPED; }}",
        f"        else if (tau[i] < -tmax[i]) {{ tau[i] = -tmax[i]; st |= {P}_FAULT_CLAMPED; }}",
        "    }",
        "    return st;",
        "}",
        "",
    ]
    for key in keys:
        passed, checked = CHECKED_ARGS[key]
        params = {
            "beta": f"const {rt} beta[{P}_B]",
            "g": f"const {rt} g[3]",
            "m": f"{rt} m",
            "c": f"const {rt} c[3]",
            "arm": f"const {rt} arm[{P}_ARM_SIZE]",
            "s": f"{rt} s",
        }
        if key == "gravity_measured":
            params["c"] = f"const {rt} c[{P}_K]"
        sig = ", ".join([f"const {rt} q[{P}_N]", *(params[a] for a in passed), f"{rt} tau[{P}_N]", "int policy"])
        out += [
            f"/* {prefix}_{key} with the checks and the policy above; returns the status. */"
            if key != "gravity_arm"
            else f"/* {prefix}_gravity_arm with the checks and the policy above; returns the status. arm and s are tested\n"
            f"   finite ({P}_FAULT_NONFINITE); a finite s outside [0, 1] is {P}_FAULT_LIMIT, like a q outside its limits\n"
            f"   ({P}_POLICY_CLAMP then evaluates with s clamped into [0, 1]). Masses and lengths are not range-checked. */",
            f"static inline int {prefix}_{key}_checked({sig})",
            "{",
            f"    {rt} qc[{P}_N], held[{P}_N];",
            "    int i, evaluated;",
            f"    int st = {prefix}_check_q_(q, qc);",
        ]
        for ptr, cnt in checked:
            out.append(f"    st |= {prefix}_check_n_({ptr}, {cnt.replace('P_', P + '_')});")
        call = ["qc", *passed, "tau"]
        if key == "gravity_arm":  # the support level within [0, 1]: FAULT_LIMIT, clamped for CLAMP
            out += [
                f"    {rt} sc = s;",
                f"    if ({prefix}_finite_(s) && !(s >= ({rt})0 && s <= ({rt})1)) {{",
                f"        st |= {P}_FAULT_LIMIT;",
                f"        sc = s < ({rt})0 ? ({rt})0 : ({rt})1;",
                "    }",
            ]
            call = ["qc", "arm", "sc", "tau"]
        if trust and key == "gravity":
            out.append(f"    if (!(st & {P}_FAULT_NONFINITE) && !{prefix}_inside(q)) st |= {P}_FAULT_TRUST;")
        out += [
            f"    for (i = 0; i < {P}_N; ++i) held[i] = policy == {P}_POLICY_HOLD ? tau[i] : ({rt})0;",
            f"    evaluated = {prefix}_evaluate_(st, policy);",
            "    if (evaluated) {",
            f"        {prefix}_{key}({', '.join(call)});",
            f"        st |= {prefix}_check_n_(tau, {P}_N) ? {P}_FAULT_TORQUE : {P}_OK;",
            "    }",
            f"    return {prefix}_finish_(tau, held, st, evaluated, policy);",
            "}",
            "",
        ]
    return out


def arm_macros(arm, P: str, printer) -> list[str]:
    """The arm's macros (``--arm``): segment count and names, their links, the size of the
    run-time ``arm`` vector, the table and the file's nominal user (``<P>_ARM_DEFAULT``), and
    the segments' geometry from the arm file (``<P>_ARM_ORIGINS``, ``<P>_ARM_AXES``,
    ``<P>_ARM_FOLLOWS``: what ``gravsym verify --generated`` rebuilds the reference from)."""
    from ..derivation.arm import ARM_FIELDS

    origins, axes, follows = arm_geometry(arm)
    vec = lambda v: "{" + ", ".join(printer._lit(x) for x in v) + "}"  # noqa: E731
    return [
        f"#define {P}_ARM_SEGMENTS {len(arm.segments)}",
        f"#define {P}_ARM_SIZE {ARM_FIELDS * len(arm.segments)}  /* per segment: mass (kg), CoM distance (m), length (m) */",
        f"#define {P}_ARM_NAMES {{{', '.join(_c_string(s.name) for s in arm.segments)}}}",
        f"#define {P}_ARM_LINKS {{{', '.join(_c_string(s.link) for s in arm.segments)}}}",
        f"#define {P}_ARM_TABLE {_c_string(arm.citation)}",
        f"#define {P}_ARM_DEFAULT {{{', '.join(printer._lit(v) for v in arm.parameters())}}}  "
        f"/* {c_comment(f'{arm.body_mass:g} kg')}, lengths {c_comment(', '.join(f'{s.length:g}' for s in arm.segments))} m */",
        f"#define {P}_ARM_ORIGINS {{{', '.join(vec(o or (0.0, 0.0, 0.0)) for o in origins)}}}  "
        f"/* m: segment i's proximal joint centre in its link's frame (where {P}_ARM_FOLLOWS[i] is -1) */",
        f"#define {P}_ARM_AXES {{{', '.join(vec(a) for a in axes)}}}  "
        "/* segment i's unit long axis, proximal -> distal, in its link's frame */",
        f"#define {P}_ARM_FOLLOWS {{{', '.join(str(f) for f in follows)}}}  "
        "/* -1, or the earlier segment at whose distal end segment i starts (same link) */",
    ]


def arm_geometry(arm) -> tuple[tuple, tuple, tuple]:
    """``(origins, axes, follows)`` of the arm's segments: the proximal joint centre (``None``
    where the segment follows another), the unit axis, and ``-1`` or the index of the segment
    at whose distal end it starts; the ``ARM_ORIGINS``, ``ARM_AXES``, ``ARM_FOLLOWS`` of the
    generated files."""
    names = arm.names
    return (
        tuple(None if s.follows is not None else tuple(float(v) for v in s.origin) for s in arm.segments),
        tuple(tuple(float(v) for v in s.axis) for s in arm.segments),
        tuple(-1 if s.follows is None else names.index(s.follows) for s in arm.segments),
    )


def arm_c(arm, prefix: str, printer) -> list[str]:
    """``<prefix>_arm_table(body_mass, lengths, arm)``: the run-time ``arm`` vector of
    ``<prefix>_gravity_arm`` from the file's body-segment table, scaled by the user's body mass
    and segment lengths (:meth:`gravsym.io.arm.ArmModel.parameters`)."""
    P, rt = prefix.upper(), f"{prefix}_real"
    lines = [
        f"/* arm[] of {prefix}_gravity_arm for a user of body_mass (kg) and segment lengths (m, in the order of",
        f"   {P}_ARM_NAMES) from {c_comment(arm.citation)}: segment mass = fraction * body_mass,",
        "   centre of mass = fraction * length from the proximal joint centre. */",
        f"static inline void {prefix}_arm_table({rt} body_mass, const {rt} lengths[{P}_ARM_SEGMENTS], {rt} arm[{P}_ARM_SIZE])",
        "{",
    ]
    for i, s in enumerate(arm.segments):
        lines += [
            f"    arm[{3 * i}] = {printer._lit(s.mass_fraction)} * body_mass;  /* {s.name} */",
            f"    arm[{3 * i + 1}] = {printer._lit(s.com_fraction)} * lengths[{i}];",
            f"    arm[{3 * i + 2}] = lengths[{i}];",
        ]
    return lines + ["}", ""]
