"""The compiled extension: the C header's functions as a small CPython extension module.

``<prefix>_gravity_ext<EXT_SUFFIX>`` (e.g. ``ur5_gravity_ext.cpython-311-x86_64-linux-gnu.so``)
is built at export time from the double C header (:func:`gravsym.codegen.c.c_header`, the
same text, pasted into one translation unit) and a wrapper per function: plain C API,
``METH_FASTCALL``, NumPy's C API for the output array. A call on one configuration costs the
argument conversion, one array allocation and the header's function (tens of ns), where the
NumPy module pays a dozen array operations per temporary; a batch costs the header's own time
per configuration plus one allocation.

Every function of the NumPy module (``gravity``, ``gravity_beta``, ``base_regressor``,
``gravity_measured``, ``gravity_g``, ``gravity_payload``, ``gravity_arm``, where it has them)
is there, for one configuration or a batch:

- one configuration: each vector argument a sequence or 1-D array of its numbers (a contiguous
  or strided float64 array is copied directly), each number (``m``, ``s``) a number; the result
  a new float64 array of shape ``(N,)`` (``(N, B)`` for the regressor).
- a batch: ``q`` an array of shape ``(..., N)`` with two dimensions or more (any dtype that
  casts safely to float64, any strides: copied to a C-contiguous float64 array where it is not
  one); each other vector argument one vector for every configuration (as above) or an array of
  shape ``q.shape[:-1] + (k,)``, each number one number or an array of shape ``q.shape[:-1]``.
  The result is a new array of shape ``q.shape[:-1] + (N,)`` (``+ (N, B)``), computed row by row
  in C by the header's function, with the GIL released from :data:`NOGIL_ROWS` configurations on
  (other Python threads run meanwhile). Zero configurations give an empty result.

A wrong length or shape or a non-number raises :class:`ValueError` or :class:`TypeError`.
Non-finite inputs compute what the header computes (NaN), row by row. ``_<name>`` (leading
underscore) is the NumPy module's entry: it returns ``None`` instead of raising for anything but
one configuration given as a float64 1-D array or a list/tuple of floats, or a batch of float64
arrays of exactly these shapes (no broadcasting: ``beta`` of shape ``(1, B)`` against ``q`` of
shape ``(M, N)`` returns ``None``), and the NumPy module then computes the vectorised way (its
own broadcasting, checks and messages).

The module records ``N``, ``B``, ``GRAVSYM_VERSION``, ``SOURCE_SHA256``, ``MODEL_SHA256`` and
``ROUTINES_SHA256`` (:func:`gravsym.codegen.scalar.routines_sha256`), and ``PAYLOAD_LINK`` /
``K`` where the NumPy module has them.

Building needs a C compiler (``$CC``, else ``cc``, ``gcc`` or ``clang`` on ``PATH``) and
Python's headers; :func:`build_extension` says in :class:`NotBuilt` why it cannot, and raises
:class:`ExtensionError` when the toolchain works but the generated code does not compile (a
bug of gravsym).
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

from ..derivation.gravity import GravityModel
from ..errors import ExtensionError
from .c import _c_string, all_routines, c_header, check_prefix, default_prefix
from .routine import model_fingerprint
from .scalar import routines_sha256

COMPILE_TIMEOUT = 300.0
"""Seconds a compile may take before the extension is given up (not built)."""

CFLAGS = ["-O2", "-fPIC"]


class NotBuilt(Exception):
    """The extension cannot be built here (no compiler, no Python headers, ...): ``str`` says why."""


def extension_name(prefix: str) -> str:
    """The extension module's name, ``<prefix>_gravity_ext``."""
    return f"{prefix}_gravity_ext"


def extension_filename(prefix: str) -> str:
    """``<prefix>_gravity_ext`` + this Python's ``EXT_SUFFIX`` (its ABI tag and platform)."""
    return extension_name(prefix) + (sysconfig.get_config_var("EXT_SUFFIX") or ".so")


NOGIL_ROWS = 64
"""Batches of at least this many configurations run with the GIL released (a smaller one would pay
more for handing the GIL over than its loop takes, as NumPy's own threshold for its loops)."""


def _batch(prefix: str, r) -> list[str]:
    """The batch path of one routine: q of shape (..., N) (2 dimensions or more), each other vector
    argument one vector for every configuration or an array of shape q.shape[:-1] + (k,), each number
    one number or an array of shape q.shape[:-1]; the header's function called row by row in C with
    the GIL released (no Python API inside the loop)."""
    p, name = prefix, r.name
    (q, qsyms), rest = r.inputs[0], r.inputs[1:]
    n, size = len(qsyms), 1
    for d in r.shape:
        size *= d
    params = ["npy_intp M", "const double *q"]
    decl, read, ptrs, call = [], [], [], [f"q + i * {n}"]
    for j, (arg, syms) in enumerate(rest, start=1):
        if arg in r.scalars:
            decl.append(f"    double {arg}1;")
            read.append(
                f'    if ((r = {p}_py_bnum_(args[{j}], a[0], &{arg}1, &a[{j}], strict, "{arg}")) <= 0) goto done;'
            )
            params += [f"const double *{arg}", f"npy_intp {arg}_s"]
            ptrs.append(f"a[{j}] ? (const double *)PyArray_DATA(a[{j}]) : &{arg}1, a[{j}] ? 1 : 0")
            call.append(f"{arg}[i * {arg}_s]")
        else:
            decl.append(f"    double {arg}1[{len(syms)}];")
            read.append(
                f"    if ((r = {p}_py_bvec_(args[{j}], a[0], {len(syms)}, {arg}1, &a[{j}], strict, "
                f'"{arg}")) <= 0) goto done;'
            )
            params += [f"const double *{arg}", f"npy_intp {arg}_s"]
            ptrs.append(f"a[{j}] ? (const double *)PyArray_DATA(a[{j}]) : {arg}1, a[{j}] ? {len(syms)} : 0")
            call.append(f"{arg} + i * {arg}_s")
    nargs = len(r.inputs)
    tail = [f"    dims[nd++] = {d};" for d in r.shape]
    rows = f"{p}_py_{name}_rows_(M, (const double *)PyArray_DATA(a[0]), " + "".join(f"{x}, " for x in ptrs) + "o)"
    return [
        f"/* {name} on M configurations, no Python API: safe without the GIL */",
        f"static void {p}_py_{name}_rows_({', '.join(params)}, double *out)",
        "{",
        "    npy_intp i;",
        f"    for (i = 0; i < M; ++i) {p}_{name}({', '.join(call)}, out + i * {size});",
        "}",
        f"static PyObject *{p}_py_{name}_batch_(PyObject *const *args, int strict)",
        "{",
        f"    PyArrayObject *a[{nargs}] = {{NULL}};",
        *decl,
        "    PyObject *out = NULL;",
        "    npy_intp dims[NPY_MAXDIMS], M;",
        "    int r, nd;",
        f'    if ((r = {p}_py_rows_(args[0], {n}, strict, "{q}", &a[0])) <= 0) goto done;',
        *read,
        "    nd = PyArray_NDIM(a[0]) - 1;",
        "    memcpy(dims, PyArray_DIMS(a[0]), (size_t)nd * sizeof(npy_intp));",
        "    M = PyArray_MultiplyList(dims, nd);",
        *tail,
        "    out = PyArray_SimpleNew(nd, dims, NPY_DOUBLE);",
        "    if (out != NULL) {",
        "        double *o = (double *)PyArray_DATA((PyArrayObject *)out);",
        f"        if (M < {p.upper()}_PY_NOGIL_ROWS_) {{",
        f"            {rows};",
        "        } else {",
        "            Py_BEGIN_ALLOW_THREADS",
        f"            {rows};",
        "            Py_END_ALLOW_THREADS",
        "        }",
        "    }",
        "done:",
        f"    for (nd = 0; nd < {nargs}; ++nd) Py_XDECREF(a[nd]);",
        "    if (r <= 0) return " + f"{p}_py_done_(r);",
        "    return out;",
        "}",
    ]


# one C function per routine: (argument names of the header function, kinds), in order
def _wrapper(prefix: str, r) -> list[str]:
    name = r.name
    decl, read, call = [], [], []
    for arg, syms in r.inputs:
        if arg in r.scalars:
            decl.append(f"    double {arg};")
            read.append(
                f'    if ((r = {prefix}_py_num_(args[{len(read)}], &{arg}, strict, "{arg}")) <= 0) return {prefix}_py_done_(r);'
            )
            call.append(arg)
        else:
            decl.append(f"    double {arg}[{len(syms)}];")
            read.append(
                f'    if ((r = {prefix}_py_vec_(args[{len(read)}], {len(syms)}, {arg}, strict, "{arg}")) <= 0) '
                f"return {prefix}_py_done_(r);"
            )
            call.append(arg)
    nargs = len(r.inputs)
    dims = ", ".join(str(n) for n in r.shape)
    out = [
        *_batch(prefix, r),
        f"static PyObject *{prefix}_py_{name}_impl_(PyObject *const *args, Py_ssize_t nargs, int strict)",
        "{",
        *decl,
        "    int r;",
        "    PyObject *out;",
        f"    npy_intp dims[{len(r.shape)}] = {{{dims}}};",
        f"    if (nargs != {nargs}) {{",
        f'        PyErr_Format(PyExc_TypeError, "{name}() takes {nargs} argument{"s" if nargs > 1 else ""} (%zd given)", nargs);',
        "        return NULL;",
        "    }",
        "    if (PyArray_Check(args[0]) && PyArray_NDIM((PyArrayObject *)args[0]) >= 2)",
        f"        return {prefix}_py_{name}_batch_(args, strict);",
        *read,
        f"    out = PyArray_SimpleNew({len(r.shape)}, dims, NPY_DOUBLE);",
        "    if (out == NULL) return NULL;",
        f"    {prefix}_{name}({', '.join(call)}, (double *)PyArray_DATA((PyArrayObject *)out));",
        "    return out;",
        "}",
        f"static PyObject *{prefix}_py_{name}(PyObject *self, PyObject *const *args, Py_ssize_t nargs)",
        f"{{ (void)self; return {prefix}_py_{name}_impl_(args, nargs, 1); }}",
        f"static PyObject *{prefix}_py__{name}(PyObject *self, PyObject *const *args, Py_ssize_t nargs)",
        f"{{ (void)self; return {prefix}_py_{name}_impl_(args, nargs, 0); }}",
        "",
    ]
    return out


_DOCS = {
    "gravity": "gravity(q): tau_g(q), shape (N,), (..., N) for a batch q of shape (..., N); the description's parameters built in.",
    "gravity_beta": "gravity_beta(q, beta): tau_g(q) = Y_b(q) beta, shape (N,), (..., N) for a batch q of shape (..., N).",
    "base_regressor": "base_regressor(q): Y_b(q), shape (N, B), (..., N, B) for a batch.",
    "gravity_measured": "gravity_measured(q, c): tau_g(q) = W(q) c, c the K measured torques, shape (N,), (..., N) for a batch q of shape (..., N).",
    "gravity_g": "gravity_g(q, g): tau_g(q) for gravity g (m/s^2, base frame), shape (N,), (..., N) for a batch q of shape (..., N).",
    "gravity_payload": "gravity_payload(q, m, c): tau_g(q) with a payload of mass m (kg) at c (m) in PAYLOAD_LINK's frame, "
    "shape (N,), (..., N) for a batch q of shape (..., N).",
    "gravity_arm": "gravity_arm(q, arm, s): tau_g(q) plus s times the torque holding the user's arm (ARM_SIZE numbers), "
    "shape (N,), (..., N) for a batch q of shape (..., N).",
}


_BATCH_HELPERS = """\
/* Batches: q of shape (..., N), 2 dimensions or more, rows computed in C (the GIL released from
   @U@_PY_NOGIL_ROWS_ rows on). The helpers give 1 done, 0 not a batch of the fast form (strict = 0:
   the caller returns None and NumPy computes it), -1 an exception is set. */
#define @U@_PY_NOGIL_ROWS_ @NOGIL@
static int @P@_py_rows_(PyObject *o, npy_intp n, int strict, const char *name, PyArrayObject **arr)
{
    PyArrayObject *a = (PyArrayObject *)o; /* an array of 2 dimensions or more (the caller checked) */
    const int nd = PyArray_NDIM(a);
    if (!strict && (PyArray_TYPE(a) != NPY_DOUBLE || !PyArray_ISNOTSWAPPED(a) || nd > NPY_MAXDIMS - 2)) return 0;
    if (nd > NPY_MAXDIMS - 2) {
        PyErr_Format(PyExc_ValueError, "%s has %d dimensions, at most %d are supported", name, nd, NPY_MAXDIMS - 2);
        return -1;
    }
    if (PyArray_DIM(a, nd - 1) != n) {
        if (!strict) return 0;
        PyErr_Format(PyExc_ValueError, "%s must have shape (..., %zd), its last dimension is %zd", name, (Py_ssize_t)n,
                     (Py_ssize_t)PyArray_DIM(a, nd - 1));
        return -1;
    }
    *arr = (PyArrayObject *)PyArray_FROMANY(o, NPY_DOUBLE, nd, nd, NPY_ARRAY_IN_ARRAY);
    return *arr == NULL ? -1 : 1;
}

/* a's first nd dimensions (nd of them) are q's batch dimensions, its last (if last >= 0) is last */
static int @P@_py_batch_shape_(PyArrayObject *a, PyArrayObject *q, npy_intp last)
{
    const int nd = PyArray_NDIM(q) - 1;
    int i;
    if (PyArray_NDIM(a) != nd + (last >= 0)) return 0;
    for (i = 0; i < nd; ++i)
        if (PyArray_DIM(a, i) != PyArray_DIM(q, i)) return 0;
    return last < 0 || PyArray_DIM(a, nd) == last;
}

/* A vector argument of a batch: one vector for every row (into buf, *arr stays NULL), or an array
   of shape q.shape[:-1] + (n,) (*arr: its C-contiguous float64 copy or itself). */
static int @P@_py_bvec_(PyObject *o, PyArrayObject *q, npy_intp n, double *buf, PyArrayObject **arr, int strict,
                      const char *name)
{
    if (PyArray_Check(o) && PyArray_NDIM((PyArrayObject *)o) >= 2) {
        PyArrayObject *a = (PyArrayObject *)o;
        if (!strict && (PyArray_TYPE(a) != NPY_DOUBLE || !PyArray_ISNOTSWAPPED(a))) return 0;
        if (!@P@_py_batch_shape_(a, q, n)) {
            if (!strict) return 0;
            PyErr_Format(PyExc_ValueError, "%s must be one vector of %zd numbers or an array of shape q.shape[:-1] + (%zd,)",
                         name, (Py_ssize_t)n, (Py_ssize_t)n);
            return -1;
        }
        *arr = (PyArrayObject *)PyArray_FROMANY(o, NPY_DOUBLE, PyArray_NDIM(a), PyArray_NDIM(a), NPY_ARRAY_IN_ARRAY);
        return *arr == NULL ? -1 : 1;
    }
    return @P@_py_vec_(o, n, buf, strict, name);
}

/* A number of a batch (the payload mass, the support level): one for every row, or an array of
   shape q.shape[:-1]. */
static int @P@_py_bnum_(PyObject *o, PyArrayObject *q, double *v, PyArrayObject **arr, int strict, const char *name)
{
    if (PyArray_Check(o) && PyArray_NDIM((PyArrayObject *)o) >= 1) {
        PyArrayObject *a = (PyArrayObject *)o;
        if (!strict && (PyArray_TYPE(a) != NPY_DOUBLE || !PyArray_ISNOTSWAPPED(a))) return 0;
        if (!@P@_py_batch_shape_(a, q, -1)) {
            if (!strict) return 0;
            PyErr_Format(PyExc_ValueError, "%s must be a number or an array of shape q.shape[:-1]", name);
            return -1;
        }
        *arr = (PyArrayObject *)PyArray_FROMANY(o, NPY_DOUBLE, PyArray_NDIM(a), PyArray_NDIM(a), NPY_ARRAY_IN_ARRAY);
        return *arr == NULL ? -1 : 1;
    }
    return @P@_py_num_(o, v, strict, name);
}
"""


def extension_source(
    model: GravityModel,
    *,
    prefix: str | None = None,
    plan=None,
    payload: str | None = None,
    gravity_g: bool = True,
    header: str | None = None,
    arm=None,
) -> str:
    """The C source of the extension for the NumPy module of the same options
    (:func:`gravsym.codegen.numpy.numpy_module`): the double header's text (``header``, if
    the caller already has it, else :func:`~gravsym.codegen.c.c_header`) and the wrappers."""
    from ..version import __version__

    prefix = check_prefix(prefix if prefix is not None else default_prefix(model))
    rs, link = all_routines(model, plan=plan, payload=payload, gravity_g=gravity_g, arm=arm)
    if header is None:
        header = c_header(
            model,
            real="double",
            prefix=prefix,
            plan=plan,
            payload=payload,
            parameters_note=None if gravity_g else "identified",
            arm=arm,
        )[f"{prefix}_gravity.h"]
    name = extension_name(prefix)
    d = model.description
    consts = [
        f'    if (PyModule_AddIntConstant(m, "N", {model.dof}) < 0) return -1;',
        f'    if (PyModule_AddIntConstant(m, "B", {model.base.count}) < 0) return -1;',
        f'    if (PyModule_AddStringConstant(m, "GRAVSYM_VERSION", {_c_string(__version__)}) < 0) return -1;',
        f'    if (PyModule_AddStringConstant(m, "SOURCE_SHA256", "{d.source_hash}") < 0) return -1;',
        f'    if (PyModule_AddStringConstant(m, "MODEL_SHA256", "{model_fingerprint(model)}") < 0) return -1;',
        f'    if (PyModule_AddStringConstant(m, "ROUTINES_SHA256", '
        f'"{routines_sha256(model, plan=plan, payload=payload, gravity_g=gravity_g, arm=arm)}") < 0) return -1;',
    ]
    if link is not None:
        consts.append(f'    if (PyModule_AddStringConstant(m, "PAYLOAD_LINK", {_c_string(link)}) < 0) return -1;')
    if plan is not None:
        consts.append(f'    if (PyModule_AddIntConstant(m, "K", {len(plan)}) < 0) return -1;')
    methods = []
    for key in rs:
        methods.append(
            f'    {{"{key}", (PyCFunction)(void (*)(void)){prefix}_py_{key}, METH_FASTCALL, {_c_string(_DOCS[key])}}},'
        )
        methods.append(
            f'    {{"_{key}", (PyCFunction)(void (*)(void)){prefix}_py__{key}, METH_FASTCALL, '
            f'"the same for one configuration or a batch of float64 arrays, None for anything else '
            f"(the NumPy module's entry)\"}},"
        )
    p = prefix
    out = [
        f"/* {name}.c -- generated by gravsym {__version__}; do not edit. The C header's functions as a",
        "   CPython extension (one configuration or a batch per call); built by gravsym export-numpy / generate. */",
        "#define PY_SSIZE_T_CLEAN",
        "#include <Python.h>",
        "#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION",
        "#include <numpy/arrayobject.h>",
        "#include <string.h>",
        "",
        header.rstrip("\n"),
        "",
        "/* The numbers of one vector argument into buf: 1 done, 0 not one vector of n numbers in the",
        "   fast forms (strict = 0: the caller returns None), -1 an exception is set (strict = 1). */",
        f"static int {p}_py_vec_(PyObject *o, Py_ssize_t n, double *buf, int strict, const char *name)",
        "{",
        "    Py_ssize_t i, size;",
        "    if (PyArray_Check(o)) {",
        "        PyArrayObject *a = (PyArrayObject *)o;",
        "        if (PyArray_NDIM(a) == 1 && PyArray_DIM(a, 0) == n && PyArray_TYPE(a) == NPY_DOUBLE && PyArray_ISNOTSWAPPED(a)) {",
        "            const char *p = PyArray_BYTES(a);",
        "            const npy_intp st = PyArray_STRIDE(a, 0);",
        "            if (st == (npy_intp)sizeof(double)) memcpy(buf, p, (size_t)n * sizeof(double));",
        "            else for (i = 0; i < n; ++i) memcpy(buf + i, p + i * st, sizeof(double));",
        "            return 1;",
        "        }",
        "        if (!strict) return 0;",
        "        if (PyArray_NDIM(a) != 1) {",
        '            PyErr_Format(PyExc_ValueError, "%s must be one vector of %zd numbers, got an array of %d dimensions",',
        "                         name, n, PyArray_NDIM(a));",
        "            return -1;",
        "        }",
        "    } else if (!strict) {",
        "        if (!PyList_CheckExact(o) && !PyTuple_CheckExact(o)) return 0;",
        "        if (PySequence_Fast_GET_SIZE(o) != n) return 0;",
        "        for (i = 0; i < n; ++i) {",
        "            PyObject *x = PySequence_Fast_GET_ITEM(o, i);",
        "            if (PyFloat_Check(x)) buf[i] = PyFloat_AS_DOUBLE(x);",
        "            else if (PyLong_CheckExact(x)) {",
        "                buf[i] = PyLong_AsDouble(x);",
        "                if (buf[i] == -1.0 && PyErr_Occurred()) { PyErr_Clear(); return 0; }",
        "            } else return 0;",
        "        }",
        "        return 1;",
        "    }",
        "    if (!PySequence_Check(o) || PyUnicode_Check(o) || PyBytes_Check(o) || PyByteArray_Check(o)) {",
        '        PyErr_Format(PyExc_TypeError, "%s must be a sequence of %zd numbers, not %.100s", name, n, Py_TYPE(o)->tp_name);',
        "        return -1;",
        "    }",
        "    size = PySequence_Size(o);",
        "    if (size < 0) return -1;",
        "    if (size != n) {",
        '        PyErr_Format(PyExc_ValueError, "%s must hold %zd numbers, got %zd", name, n, size);',
        "        return -1;",
        "    }",
        "    for (i = 0; i < n; ++i) {",
        "        PyObject *x = PySequence_GetItem(o, i);",
        "        if (x == NULL) return -1;",
        "        buf[i] = PyFloat_AsDouble(x);",
        "        Py_DECREF(x);",
        "        if (buf[i] == -1.0 && PyErr_Occurred()) {",
        "            if (PyErr_ExceptionMatches(PyExc_TypeError)) {",
        "                PyErr_Clear();",
        '                PyErr_Format(PyExc_TypeError, "%s[%zd] is not a number", name, i);',
        "            }",
        "            return -1;",
        "        }",
        "    }",
        "    return 1;",
        "}",
        "",
        "/* One number (the payload mass): 1 done, 0 not a float or int (strict = 0), -1 an exception is set. */",
        f"static int {p}_py_num_(PyObject *o, double *v, int strict, const char *name)",
        "{",
        "    if (PyFloat_Check(o)) { *v = PyFloat_AS_DOUBLE(o); return 1; }",
        "    if (!strict && !PyLong_CheckExact(o)) return 0;",
        "    *v = PyFloat_AsDouble(o);",
        "    if (*v == -1.0 && PyErr_Occurred()) {",
        "        if (!strict) { PyErr_Clear(); return 0; }",
        "        if (PyErr_ExceptionMatches(PyExc_TypeError)) {",
        "            PyErr_Clear();",
        '            PyErr_Format(PyExc_TypeError, "%s must be a number, not %.100s", name, Py_TYPE(o)->tp_name);',
        "        }",
        "        return -1;",
        "    }",
        "    return 1;",
        "}",
        "",
        f"static PyObject *{p}_py_done_(int r)",
        "{",
        "    if (r < 0) return NULL;",
        "    Py_RETURN_NONE;",
        "}",
        "",
        *_BATCH_HELPERS.replace("@P@", p).replace("@U@", p.upper()).replace("@NOGIL@", str(NOGIL_ROWS)).split("\n"),
    ]
    for r in rs.values():
        out += _wrapper(prefix, r)
    out += [
        f"static PyMethodDef {p}_py_methods_[] = {{",
        *methods,
        "    {NULL, NULL, 0, NULL}",
        "};",
        "",
        f"static int {p}_py_exec_(PyObject *m)",
        "{",
        "    import_array1(-1);",
        *consts,
        "    return 0;",
        "}",
        "",
        f"static PyModuleDef_Slot {p}_py_slots_[] = {{",
        f"    {{Py_mod_exec, (void *){p}_py_exec_}},",
        "    {0, NULL}",
        "};",
        "",
        f"static struct PyModuleDef {p}_py_module_ = {{",
        f'    PyModuleDef_HEAD_INIT, "{name}",',
        f"    {_c_string(f'{name}: tau_g(q) of {d.name}, one configuration or a batch per call (generated by gravsym; see {prefix}_gravity.py).')},",
        f"    0, {p}_py_methods_, {p}_py_slots_, NULL, NULL, NULL",
        "};",
        "",
        f"PyMODINIT_FUNC PyInit_{name}(void)",
        "{",
        f"    return PyModuleDef_Init(&{p}_py_module_);",
        "}",
    ]
    return "\n".join(out) + "\n"


# -- building -------------------------------------------------------------------------------------


def compiler() -> list[str]:
    """The C compiler command: ``$CC`` (split as a shell would), else ``cc``, ``gcc`` or
    ``clang`` on ``PATH``; :class:`NotBuilt` if there is none."""
    cc = os.environ.get("CC", "").strip()
    if cc:
        try:
            cmd = shlex.split(cc)
        except ValueError:
            raise NotBuilt(f"CC={cc!r} cannot be split into a command") from None
        if shutil.which(cmd[0]) is None:
            raise NotBuilt(f"the compiler CC={cc!r} is not found")
        return cmd
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path is not None:
            return [path]
    raise NotBuilt("no C compiler (cc, gcc or clang) on PATH")


def _includes() -> list[str]:
    inc = sysconfig.get_paths().get("include") or sysconfig.get_config_var("INCLUDEPY")
    if not inc or not (Path(inc) / "Python.h").is_file():
        raise NotBuilt(f"no Python.h in {inc} (install Python's development headers, e.g. python3-dev)")
    try:
        import numpy

        npinc = numpy.get_include()
    except Exception as exc:  # noqa: BLE001 - any failure means: no NumPy headers
        raise NotBuilt(f"NumPy's C headers are not found ({type(exc).__name__})") from None
    return [f"-I{inc}", f"-I{npinc}"]


def _link_flags() -> list[str]:
    if sys.platform == "darwin":
        return ["-bundle", "-undefined", "dynamic_lookup"]
    return ["-shared"]


def _compile(cmd: list[str], src: Path, out: Path, timeout: float) -> subprocess.CompletedProcess:
    """Run the compiler in its own process group: on a timeout the whole group is killed (the
    driver's ``cc1`` and ``as`` too, which would otherwise keep the pipes open)."""
    import signal

    argv = [*cmd, *CFLAGS, *_includes(), str(src), "-o", str(out), *_link_flags(), "-lm"]
    with subprocess.Popen(
        argv,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
        start_new_session=True,
    ) as proc:
        try:
            stdout, stderr = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except OSError:
                proc.kill()
            proc.communicate()
            raise
    return subprocess.CompletedProcess(argv, proc.returncode, stdout, stderr)


_PROBE = (
    "#define PY_SSIZE_T_CLEAN\n#include <Python.h>\n#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION\n"
    "#include <numpy/arrayobject.h>\n#include <math.h>\nPyMODINIT_FUNC PyInit_gravsym_probe(void) { return NULL; }\n"
)


def _first_line(res: subprocess.CompletedProcess) -> str:
    lines = [ln for ln in (res.stderr or res.stdout or "").splitlines() if ln.strip()]
    errors = [ln for ln in lines if "error" in ln.lower()]
    return (errors or lines or [f"exit status {res.returncode}"])[0].strip()


def build_extension(source: str, prefix: str, *, timeout: float = COMPILE_TIMEOUT) -> bytes:
    """Compile ``source`` (:func:`extension_source`) in a temporary folder; the shared
    object's bytes, to be written as :func:`extension_filename` with the other files.

    Raises :class:`NotBuilt` when this machine cannot build a Python extension (no compiler,
    no ``Python.h``, not POSIX, a compiler that fails on a trivial extension too, a compile
    that exceeds ``timeout`` seconds) and :class:`ExtensionError` with the compiler's first
    error line when only the generated source fails (a bug: please report it).
    """
    if os.name != "posix":
        raise NotBuilt(f"building the extension is supported on POSIX systems only (this is {os.name})")
    cmd = compiler()
    _includes()
    name = extension_name(check_prefix(prefix))
    with tempfile.TemporaryDirectory(prefix="gravsym-ext-") as tmp:
        src, out = Path(tmp) / f"{name}.c", Path(tmp) / extension_filename(prefix)
        src.write_text(source)
        try:
            res = _compile(cmd, src, out, timeout)
        except subprocess.TimeoutExpired:
            raise NotBuilt(f"{' '.join(cmd)} took more than {timeout:g} s") from None
        except OSError as exc:
            raise NotBuilt(f"{' '.join(cmd)} cannot be run ({exc.strerror or exc})") from None
        if res.returncode == 0 and out.is_file():
            return out.read_bytes()
        # our code, or the toolchain? A trivial extension tells
        probe = Path(tmp) / "probe.c"
        probe.write_text(_PROBE)
        try:
            pres = _compile(cmd, probe, Path(tmp) / "probe.so", timeout)
        except (subprocess.TimeoutExpired, OSError):
            pres = None
        if pres is None or pres.returncode != 0:
            why = "does not run" if pres is None else _first_line(pres)
            raise NotBuilt(f"{' '.join(cmd)} cannot build a Python extension here ({why})")
        raise ExtensionError(
            f"{name}.c",
            f"the generated extension does not compile with {' '.join(cmd)} "
            f"(a gravsym bug, please report it): {_first_line(res)}",
        )
