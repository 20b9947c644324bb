"""Model summaries: JSON and Markdown (with LaTeX), deterministic, returned as strings.

``tau_g`` is written as ``Y_b(q) beta`` with ``s_i = sin(q_i)``, ``c_i = cos(q_i)``, the way
papers print gravity models, and the base parameters with their exact grouping relations.
Large models (a humanoid) are written through the derivation's intermediate definitions
instead of fully expanded expressions.
"""

from __future__ import annotations

import copy
import functools
import json

import sympy as sp

from .version import __version__
from .derivation.base import closed_form_closure, grouping_texts
from .derivation.gravity import GravityModel, gravity_scale
from .derivation.numeric import needed_definitions
from .model import SIGN_CONVENTION, UNITS, is_closed_form

EXPAND_LIMIT = 4000
"""Above this many operations, or terms bounded before expanding, the expanded form is not
written; the definitions are."""


def _trig_only_expand(model: GravityModel, exprs):
    """Substitute the non-trigonometric definitions, keeping ``s_i, c_i`` as symbols (only
    those ``exprs`` need: a model's definitions also serve its other outputs)."""
    trig = {s for s, _ in model.trig}
    subs = {}
    for s, e in needed_definitions(model.definitions, exprs):
        if s in trig:
            continue
        subs[s] = sp.expand(e.xreplace(subs))
    return [sp.expand(sp.sympify(e).xreplace(subs)) for e in exprs]


def expanded_terms_bound(model: GravityModel, exprs) -> int:
    """An upper bound on the number of terms of ``exprs`` expanded in ``s_i, c_i`` (before
    cancellations), computed over the definitions' DAG without expanding anything: a sum
    has at most the terms of its arguments together, a product at most their product."""
    trig = {s for s, _ in model.trig}
    known: dict = {}

    def terms(e) -> int:
        if e.is_Symbol:
            return known.get(e, 1)
        if e.is_Atom:
            return 1
        if e.is_Add:
            return sum(terms(a) for a in e.args)
        if e.is_Mul:
            n = 1
            for a in e.args:
                n *= terms(a)
            return n
        if e.is_Pow and e.exp.is_Integer and e.exp > 0:
            return terms(e.base) ** int(e.exp)
        return 1  # a function of constants or of a closed form: one factor

    for s, e in needed_definitions(model.definitions, exprs):
        if s not in trig:
            known[s] = terms(e)
    return sum(terms(sp.sympify(e)) for e in exprs)


def expanded_base_form(model: GravityModel):
    """``Y_b(q)`` entries expanded in ``s_i, c_i``, or ``None`` if too large (decided before
    expanding, from :func:`expanded_terms_bound`: a 20-joint chain's expansion never ends).
    Memoised (the JSON summary, the Markdown and its LaTeX of one model share it); each call
    returns its own copy."""
    Yb = _expanded_base_form(model)
    return None if Yb is None else Yb.copy()


@functools.lru_cache(maxsize=4)
def _expanded_base_form(model: GravityModel):
    if model.base is None:
        return None
    if closed_form_closure(model):
        return None  # a closed form with sqrt and atan2 (five-bar): no polynomial form to print
    Yb = sp.Matrix(model.Yb)
    if expanded_terms_bound(model, list(Yb)) > EXPAND_LIMIT:
        return None
    vals = _trig_only_expand(model, list(Yb))
    if sum(sp.count_ops(v) for v in vals) > EXPAND_LIMIT:
        return None
    if any(j.dependent for j in model.description.joints):
        vals = [_circle_reduce(model, v) for v in vals]
    return sp.Matrix(Yb.rows, Yb.cols, vals)


def _circle_reduce(model: GravityModel, e):
    """``e`` with every ``s_i^2`` replaced by ``1 - c_i^2`` (the normal form modulo the circle
    relations, lex order with the sines first): closed chains' products of rotations leave
    ``c_i^2 + s_i^2`` factors that this removes."""
    pairs = []
    for s, f in model.trig:
        if f.func is sp.sin:
            c = next(cs for cs, ce in model.trig if ce.func is sp.cos and ce.args[0] == f.args[0])
            pairs.append((s, c))
    if not pairs or e == 0:
        return e
    others = sorted(e.free_symbols - {v for p in pairs for v in p}, key=lambda x: x.name)
    gens = [s for s, _ in pairs] + [c for _, c in pairs] + others
    _, r = sp.reduced(e, [s**2 + c**2 - 1 for s, c in pairs], *gens, order="lex")
    return sp.expand(r)


def equations_text(model: GravityModel) -> str | None:
    """``tau_i`` in ``s_i, c_i`` and the gravity-scaled base parameters ``p_k = G beta_k``
    with their values, as plain text (the form papers print), or ``None`` when too large."""
    Yb = expanded_base_form(model)
    if Yb is None:
        return None
    G = gravity_scale(model)
    scale = G if G is not None else sp.Integer(1)
    name = "p" if G is not None else "beta"
    ps = [sp.Symbol(f"{name}{k + 1}") for k in range(model.base.count)]
    lines = [
        "gravity torque, with s_i = sin(q_i), c_i = cos(q_i)"
        + (f" and p_k = {sp.sstr(G)}*beta_k (N m):" if G is not None else ":")
    ]
    for i in range(Yb.rows):
        terms = [sp.expand(Yb[i, k] / scale) * ps[k] for k in range(Yb.cols) if Yb[i, k] != 0]
        e = sp.Add(*terms) if terms else sp.Integer(0)
        lines.append(f"  tau{i + 1} = {sp.sstr(e, order='lex')}")
    lines.append("base parameters" + (f" (p_k = {sp.sstr(G)}*beta_k):" if G is not None else ":"))
    groups = grouping_texts(model)
    for k in range(model.base.count):
        val = sp.expand(model.base.beta[k] * scale)
        lines.append(f"  {ps[k]} = {sp.sstr(val, order='lex')}    [{model.base.names[k]} = {groups[k]}]")
    return "\n".join(lines)


def _beta_symbols(model: GravityModel):
    return [sp.Symbol(f"beta{k + 1}") for k in range(model.base.count)]


def _fmt(e) -> str:
    return sp.sstr(e, order="lex")


def model_dict(model: GravityModel) -> dict:
    """Everything a user needs from the model, JSON-ready and deterministic (memoised: the
    JSON summary and the Markdown of one model share it; each call returns its own copy)."""
    return copy.deepcopy(_model_dict(model))


@functools.lru_cache(maxsize=4)
def _model_dict(model: GravityModel) -> dict:
    d = model.description
    out = {
        "generated_by": f"gravsym {__version__}",
        "do_not_edit": "generated file, do not edit",
        "robot": d.name,
        "source": d.source.replace("\\", "/").split("/")[-1],
        "source_sha256": d.source_hash,
        "sign_convention": SIGN_CONVENTION,
        "units": UNITS,
        "gravity": [_fmt(g) for g in d.gravity],
        "dof": model.dof,
        "joints": [
            {
                "q": str(q),
                "name": j.name,
                "kind": j.kind.value,
                "lower": None if j.lower is None else _fmt(j.lower),
                "upper": None if j.upper is None else _fmt(j.upper),
            }
            for q, j in zip(model.q, d.independent_joints)
        ],
        "dependent_joints": [
            {
                "name": j.name,
                "mimics": j.mimic.joint,
                "multiplier": _fmt(j.mimic.multiplier),
                "offset": _fmt(j.mimic.offset),
            }
            for j in d.joints
            if j.mimic is not None
        ],
        "passive_joints": [
            {
                "name": j.name,
                "coordinate": "closed form (atan2, sqrt): see the definitions"
                if is_closed_form(j.coordinate)
                else _fmt(j.coordinate),
            }
            for j in d.joints
            if j.passive and j.coordinate is not None
        ],
        "loops": [{"name": c.name, "frames": [c.body_a, c.body_b]} for c in d.closures],
        "parameters": [{"name": n, "value": _fmt(v)} for n, v in zip(model.parameter_names, model.pi)],
        "trig": [[str(s), _fmt(e)] for s, e in model.trig],
    }
    if model.base is not None:
        b = model.base
        groups = grouping_texts(model, order="lex")
        out["base_parameters"] = {
            "count": b.count,
            "exact": b.exact,
            "list": [
                {
                    "symbol": f"beta{k + 1}",
                    "name": name,
                    "grouping": groups[k],
                    "value": _fmt(beta),
                    **({"numeric": float(beta)} if sp.sympify(beta).is_number else {}),
                }
                for k, (name, beta) in enumerate(zip(b.names, b.beta))
            ],
        }
        Yb = expanded_base_form(model)
        if Yb is not None:
            bs = _beta_symbols(model)
            out["form"] = "expanded"
            out["Y_b"] = [[_fmt(Yb[i, k]) for k in range(Yb.cols)] for i in range(Yb.rows)]
            out["tau_g"] = [
                _fmt(sp.expand(sum((Yb[i, k] * bs[k] for k in range(Yb.cols)), sp.Integer(0)))) for i in range(Yb.rows)
            ]
        else:
            Ybm = sp.Matrix(model.Yb)
            defs = needed_definitions(model.definitions, list(Ybm))
            out["form"] = "definitions"
            out["definitions"] = [[str(s), _fmt(e)] for s, e in defs if s not in {t for t, _ in model.trig}]
            out["Y_b"] = [[_fmt(Ybm[i, k]) for k in range(Ybm.cols)] for i in range(Ybm.rows)]
    return out


def model_json(model: GravityModel) -> str:
    return json.dumps(model_dict(model), indent=1, sort_keys=False) + "\n"


def model_latex(model: GravityModel) -> str:
    """``tau_g = Y_b(q) beta`` and the grouping relations, as a LaTeX ``aligned`` block."""
    if model.base is None:
        return "$" + sp.latex(model.tau) + "$"
    Yb = expanded_base_form(model)
    bs = _beta_symbols(model)
    lines = []
    if Yb is None:
        return f"$\\tau_g(q) = Y_b(q)\\,\\beta$ ({model.dof} joints, {model.base.count} base parameters; too large to print)"
    for i in range(Yb.rows):
        terms = [sp.factor_terms(Yb[i, k]) * bs[k] for k in range(Yb.cols) if Yb[i, k] != 0]
        e = sp.Add(*terms, evaluate=False) if terms else sp.Integer(0)
        lines.append(f"\\tau_{{{i + 1}}} &= {sp.latex(e, order='none')}")
    return "$$\\begin{aligned}" + " \\\\ ".join(lines) + "\\end{aligned}$$"


def model_markdown(model: GravityModel) -> str:
    d = model.description
    md = model_dict(model)
    out = [
        f"<!-- generated by gravsym {__version__} from {md['source']} (sha256 {d.source_hash}); do not edit -->",
        f"# {d.name}: gravity model",
        "",
        f"- Source: `{md['source']}` (sha256 `{d.source_hash[:16]}...`)",
        f"- Degrees of freedom: {model.dof}; parameters: {len(model.pi)}; base parameters: {model.base.count if model.base else '-'}"
        + ("" if model.base is None or model.base.exact else f" (grouping numeric, not exact: {model.base.reason})"),
        f"- Gravity (base frame, m/s^2): ({', '.join(md['gravity'])})",
        f"- Sign convention: {SIGN_CONVENTION}.",
        f"- Units: {UNITS}.",
        "",
        "## Joints",
        "",
        "| q | joint | kind | lower | upper |",
        "| --- | --- | --- | --- | --- |",
    ]
    for j in md["joints"]:
        lo = "-" if j["lower"] is None else f"{float(sp.sympify(j['lower'])):.6g}"
        hi = "-" if j["upper"] is None else f"{float(sp.sympify(j['upper'])):.6g}"
        out.append(f"| {j['q']} | {j['name']} | {j['kind']} | {lo} | {hi} |")
    for j in md["dependent_joints"]:
        out.append(f"| - | {j['name']} | mimic of {j['mimics']} (x{j['multiplier']} + {j['offset']}) | | |")
    for j in md["passive_joints"]:
        out.append(f"| - | {j['name']} | passive (closed loop): `{j['coordinate']}` | | |")
    out += ["", "With $s_i = \\sin q_i$, $c_i = \\cos q_i$.", ""]
    if model.base is not None:
        out += [
            "## Gravity torque",
            "",
            model_latex(model),
            "",
            "## Base parameters",
            "",
            "| beta | name | grouping | value |",
            "| --- | --- | --- | --- |",
        ]
        for b in md["base_parameters"]["list"]:
            val = f"{b['numeric']:.10g}" if "numeric" in b else f"`{b['value']}`"
            out.append(f"| {b['symbol']} | {b['name']} | `{b['grouping']}` | {val} |")
    return "\n".join(out) + "\n"


# The notebook display of a model is presentation: registered here, so that the model type
# (below this module) never imports it.
GravityModel._repr_latex_ = model_latex


__all__ = [
    "model_dict",
    "model_json",
    "model_markdown",
    "model_latex",
    "equations_text",
    "gravity_scale",
    "SIGN_CONVENTION",
    "UNITS",
]
