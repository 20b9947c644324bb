"""Identification of the base parameters from measured static torques.

Static measurements ``(q_m, tau_m)`` stack into the linear system

.. math:: \\begin{bmatrix} Y_b(q_1) \\\\ \\vdots \\\\ Y_b(q_M) \\end{bmatrix} \\beta =
          \\begin{bmatrix} \\tau_1 \\\\ \\vdots \\\\ \\tau_M \\end{bmatrix}, \\qquad W \\beta = y,

solved by linear least squares (SciPy), or with a robust loss (``scipy.optimize.least_squares``
with ``huber``, ``soft_l1`` or ``cauchy``) when some measurements are outliers. Standard
errors come from :math:`\\mathrm{cov}\\,\\hat\\beta = \\hat\\sigma^2 (W^T W)^{-1}`, with
:math:`\\hat\\sigma^2 = \\lVert r \\rVert^2 / (MN - B)` (linear) or the robust scale
:math:`(1.4826\\,\\mathrm{MAD}(r))^2` (robust losses). The data must excite every base
parameter: a rank-deficient ``W`` is refused, naming the parameters it cannot determine.

Measurement files are CSV with a header: the configuration as joint columns (``q1 .. qN`` or
the joint names) or, for a robot with a ``tool`` frame, Cartesian columns ``x, y, z`` (m, solved
by :func:`gravsym.measure.ik.inverse`), and the torques as ``tau1 .. tauN`` or ``tau_<joint>``.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import sympy as sp

from ..version import __version__
from ..errors import DescriptionError, GravsymError
from ..derivation.gravity import GravityModel
from ..derivation.numeric import compile_matrix

__all__ = ["Measurements", "Identification", "read_measurements", "identify", "write_estimates", "read_estimates",
           "with_base_values", "plot_fit", "DataError", "LOSSES"]

LOSSES = ("linear", "huber", "soft_l1", "cauchy")


class DataError(GravsymError):
    """A measurement file that cannot be used (columns, numbers, rank)."""


@dataclass(frozen=True)
class Measurements:
    """Configurations ``Q`` (M x N), torques ``tau`` (M x N) and, if given, the Cartesian points."""

    Q: np.ndarray
    tau: np.ndarray
    points: np.ndarray | None
    source: str


def read_csv(path) -> tuple[list[str], dict[str, int], list[list[str]]]:
    """``(header, column index, data rows)`` of a CSV with a header row; blank lines and lines
    starting with ``#`` are skipped. Raises :class:`DataError` for a missing, unreadable or
    empty file and for duplicate column names."""
    where = str(path)
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise DataError(where, "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(where, f"cannot read ({exc})") from None
    rows = [r for r in rows if r and not (len(r) == 1 and not r[0].strip()) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise DataError(where, "empty file (expected a header and data rows)")
    header = [h.strip() for h in rows[0]]
    col = {h: i for i, h in enumerate(header)}
    if len(col) != len(header):
        raise DataError(where, f"header: duplicate column names in {header}")
    return header, col, rows[1:]


def read_measurements(path, model: GravityModel) -> Measurements:
    """Read a measurement CSV for ``model`` (see the module notes for the columns)."""
    where = str(path)
    d = model.description
    N = model.dof
    header, col, rows = read_csv(path)
    names = list(d.joint_names)

    def pick(options: list[list[str]], what: str):
        for opt in options:
            if all(o in col for o in opt):
                return [col[o] for o in opt]
        want = " or ".join("(" + ", ".join(o) + ")" for o in options)
        raise DataError(where, f"header: missing {what} columns, expected {want}; found {', '.join(header)}")

    cart = all(c in col for c in ("x", "y", "z"))
    if cart:
        cfg_cols = [col["x"], col["y"], col["z"]]
    else:
        cfg_cols = pick([[f"q{i + 1}" for i in range(N)], names], "configuration")
    tau_cols = pick([[f"tau{i + 1}" for i in range(N)], [f"tau_{n}" for n in names]], "torque")
    data = []
    for r, row in enumerate(rows, start=2):
        vals = []
        for c in cfg_cols + tau_cols:
            if c >= len(row) or not row[c].strip():
                raise DataError(where, f"line {r}: missing value in column '{header[c]}'")
            try:
                v = float(row[c])
            except ValueError:
                raise DataError(where, f"line {r}: column '{header[c]}': not a number: {row[c].strip()!r}") from None
            if not math.isfinite(v):
                raise DataError(where, f"line {r}: column '{header[c]}': non-finite value {row[c].strip()!r}")
            vals.append(v)
        data.append(vals)
    if not data:
        raise DataError(where, "no data rows after the header")
    A = np.array(data)
    k = len(cfg_cols)
    tau = A[:, k:]
    if cart:
        from .ik import inverse

        points = A[:, :k]
        Q = inverse(d, points, where=where)
    else:
        points = None
        Q = A[:, :k]
    return Measurements(Q=Q, tau=tau, points=points, source=where)


@dataclass(frozen=True)
class Identification:
    """Estimated base parameters and the quality of the fit.

    ``beta`` and ``se`` in the units of the base parameters (kg, kg m); ``scale`` is the
    gravity magnitude ``G`` when gravity lies along one axis, so that ``G beta`` are the
    parameters in N m that papers print (``None`` otherwise). ``rms`` and ``r2`` per joint;
    ``condition`` is the condition number of the stacked regressor with its columns scaled to
    unit norm.
    """

    names: tuple[str, ...]
    beta: np.ndarray
    se: np.ndarray
    rms: np.ndarray
    r2: np.ndarray
    condition: float
    rows: int
    loss: str
    predicted: np.ndarray
    scale: float | None

    def table(self, model_beta=None) -> str:
        """Plain-text report; ``model_beta`` adds the description's own values for comparison."""
        G = self.scale
        head = f"{'k':>2}  {'base parameter':<18} {'estimate':>13} {'std err':>10}"
        if G is not None:
            head += f" {'p = G*beta':>12} {'std err':>9}"
        if model_beta is not None:
            head += f" {'model value':>12} {'|err|/se':>8}"
        lines = [f"identified {len(self.names)} base parameters from {self.rows} measurements ({self.loss} loss)", head, "-" * len(head)]
        for k, n in enumerate(self.names):
            line = f"{k + 1:>2}  {n:<18} {self.beta[k]:>13.6g} {self.se[k]:>10.3g}"
            if G is not None:
                line += f" {G * self.beta[k]:>12.6g} {G * self.se[k]:>9.3g}"
            if model_beta is not None:
                mv = float(model_beta[k]) * (G if G is not None else 1.0)
                z = abs(float(model_beta[k]) - self.beta[k]) / self.se[k] if self.se[k] > 0 else float("inf")
                line += f" {mv:>12.6g} {z:>8.2f}"
            lines.append(line)
        lines.append("per joint: " + "; ".join(f"tau{i + 1} rms {r:.4g} N m, R^2 {q:.6f}" for i, (r, q) in enumerate(zip(self.rms, self.r2))))
        lines.append(f"condition number (columns scaled to unit norm): {self.condition:.4g}")
        return "\n".join(lines)


def regressor_stack(model: GravityModel, Q: np.ndarray) -> np.ndarray:
    """``Y_b`` at every configuration, ``(M, N, B)``."""
    f = compile_matrix(model.definitions, model.Yb, model.q)
    return np.asarray(f(np.atleast_2d(Q)), dtype=float).reshape(len(Q), model.dof, model.base.count)


def identify(model: GravityModel, Q: np.ndarray, tau: np.ndarray, *, loss: str = "linear", f_scale: float | None = None,
             where: str = "") -> Identification:
    """Fit the base parameters to static torques ``tau`` (M x N) measured at ``Q`` (M x N).

    Raises
    ------
    DataError
        Rank-deficient data (the message names the base parameters the data cannot determine),
        fewer equations than parameters, or an unknown loss.
    """
    import scipy.linalg
    import scipy.optimize

    if loss not in LOSSES:
        raise DataError(where or "identify", f"unknown loss {loss!r} (expected {', '.join(LOSSES)})")
    if model.base is None:
        raise ValueError("identification needs the base parameters")
    B, N = model.base.count, model.dof
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    tau = np.atleast_2d(np.asarray(tau, dtype=float))
    Yb = regressor_stack(model, Q)
    W = Yb.reshape(-1, B)
    y = tau.reshape(-1)
    if W.shape[0] <= B:
        raise DataError(where or "identify", f"{W.shape[0]} torque values for {B} base parameters: need more measurements")
    norms = np.linalg.norm(W, axis=0)
    names = model.base.names
    zero = [names[k] for k in range(B) if norms[k] <= 1e-12 * max(norms.max(), 1e-300)]
    if zero:
        raise DataError(where or "identify", f"rank-deficient data: the configurations do not excite {', '.join(zero)}")
    Ws = W / norms
    U, s, Vt = np.linalg.svd(Ws, full_matrices=False)
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    rank = int(np.sum(s > 1e-9 * s[0]))
    if rank < B:
        null = Vt[rank:]
        bad = [names[k] for k in range(B) if np.abs(null[:, k]).max() > 1e-3]
        raise DataError(where or "identify", f"rank-deficient data: rank {rank} of {B}; these base parameters cannot be "
                                             f"identified from it (only combinations of them): {', '.join(bad)}")
    beta = scipy.linalg.lstsq(W, y)[0]
    r = y - W @ beta
    dof = max(W.shape[0] - B, 1)
    sigma2 = float(r @ r) / dof
    if loss != "linear":
        scale = f_scale if f_scale is not None else max(1.4826 * float(np.median(np.abs(r - np.median(r)))), 1e-12)
        sol = scipy.optimize.least_squares(lambda b: W @ b - y, beta, loss=loss, f_scale=scale, method="trf", x_scale="jac")
        beta = sol.x
        r = y - W @ beta
        sigma2 = (1.4826 * float(np.median(np.abs(r - np.median(r))))) ** 2
    inv = Vt.T @ np.diag(1.0 / s ** 2) @ Vt  # (Ws^T Ws)^-1
    cov = sigma2 * inv / np.outer(norms, norms)
    se = np.sqrt(np.diag(cov))
    pred = (W @ beta).reshape(-1, N)
    res = tau - pred
    rms = np.sqrt(np.mean(res ** 2, axis=0))
    sst = np.sum((tau - tau.mean(axis=0)) ** 2, axis=0)
    r2 = np.where(sst > 0, 1.0 - np.sum(res ** 2, axis=0) / np.where(sst > 0, sst, 1.0), np.nan)
    from ..derivation.gravity import gravity_scale

    G = gravity_scale(model)
    scale_g = float(G) if G is not None and sp.sympify(G).is_number else None
    return Identification(tuple(names), beta, se, rms, r2, cond, len(Q), loss, pred, scale_g)


def write_estimates(ident: Identification, model: GravityModel, path, *, data: str = "") -> Path:
    """Write the estimates as JSON (atomic), for ``gravsym export-c --beta``."""
    from ..io.files import write_file

    d = model.description
    doc = {
        "generated_by": f"gravsym {__version__}",
        "robot": d.name,
        "source_sha256": d.source_hash,
        "data": Path(data).name if data else "",
        "loss": ident.loss,
        "rows": ident.rows,
        "condition_number": ident.condition,
        "base_parameters": [{"name": n, "value": float(b), "std_err": float(s)} for n, b, s in zip(ident.names, ident.beta, ident.se)],
        "gravity_scale": ident.scale,
        "rms_per_joint": [float(v) for v in ident.rms],
        "r2_per_joint": [float(v) for v in ident.r2],
    }
    return write_file(path, json.dumps(doc, indent=1) + "\n")


def read_estimates(path, model: GravityModel) -> np.ndarray:
    """The base-parameter values of an estimates file, checked against ``model``'s base set."""
    where = str(path)
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
        entries = doc["base_parameters"]
        names = [e["name"] for e in entries]
        values = [float(e["value"]) for e in entries]
    except FileNotFoundError:
        raise DataError(where, "no such file") from None
    except RecursionError:  # json.loads of deeply nested arrays
        raise DataError(where, "not a gravsym estimates file (nested too deeply)") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DataError(where, f"not a gravsym estimates file ({type(exc).__name__}: {str(exc)[:200]})") from None
    if tuple(names) != tuple(model.base.names):
        raise DataError(where, f"base parameters {names} do not match the model's {list(model.base.names)}")
    if not all(math.isfinite(v) for v in values):
        raise DataError(where, "non-finite base-parameter value")
    return np.array(values)


def with_base_values(model: GravityModel, beta) -> GravityModel:
    """The model with its base parameters replaced by ``beta`` (identified values):
    ``tau_g = Y_b(q) beta``, which the generated code then builds in."""
    b = [sp.Float(float(v), 17) for v in beta]
    tau = sp.ImmutableMatrix(sp.Matrix(model.Yb) * sp.Matrix(b))
    return replace(model, tau=tau, base=replace(model.base, beta=tuple(b)))


def plot_fit(tau: np.ndarray, predicted: np.ndarray, path, *, start: int = 0, count: int = 2000, title: str = "") -> Path:
    """Measured against model torques over ``count`` consecutive points (the paper's Fig. 5), PNG."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise DataError(str(path), "plotting needs matplotlib: pip install 'gravsym[plot]'") from None
    import io

    sl = slice(start, start + count)
    t, p = tau[sl], predicted[sl]
    n = t.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(9, 2.2 * n), sharex=True, squeeze=False)
    x = np.arange(start, start + len(t))
    for i in range(n):
        ax = axes[i, 0]
        ax.plot(x, t[:, i], ".", ms=2.0, color="0.35", label="measured")
        ax.plot(x, p[:, i], lw=0.7, color="C3", label="model")
        ax.set_ylabel(f"tau{i + 1} (N m)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("measurement")
    if title:
        axes[0, 0].set_title(title, fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    from ..io.files import write_file

    return write_file(path, buf.getvalue())


def numeric_variant(description):
    """``description`` if its geometry and gravity are numbers, else its numeric variant
    ``<stem>_numeric.toml`` beside the source (e.g. ``robots/homerehab_numeric.toml``)."""
    if not description.is_symbolic:
        return description
    src = Path(description.source)
    alt = src.with_name(src.stem + "_numeric" + src.suffix)
    if alt.exists():
        from ..io import load

        return load(str(alt))
    syms = ", ".join(sorted(s.name for s in description.symbols()))
    raise DescriptionError(description.source, f"free symbols ({syms}) need values: give them in [constants], or write the numeric variant {alt.name}")
