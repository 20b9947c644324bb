"""The library calls behind ``gravsym generate``, ``export-c`` and ``export-numpy``: each
returns the file set the command writes, and the lines it prints, as data.

>>> import gravsym
>>> out = gravsym.generate("elbow3", compile=False)       # nothing is written
>>> sorted(out)                                            # doctest: +NORMALIZE_WHITESPACE
['elbow3_gravity.h', 'elbow3_gravity.py', 'elbow3_gravity_scalar.py', 'elbow3_model.json', 'elbow3_model.md']
>>> paths = out.write()                                    # generated/elbow3/, as the command does

A call takes the robot (a description file, a bundled or example-robot-data name, a learned
model file of ``gravsym learn -o``, a :class:`~gravsym.model.RobotDescription` or a derived
:class:`~gravsym.derivation.GravityModel`), the code options (:class:`Options`, or the same
names as keywords) and the loading options (:class:`LoadOptions`: the command's
``--fix-base``, ``--gravity``, ``--tip``, ...). It checks the options in the command's order,
derives (or learns, or reads the learned model) and builds every file in memory; an error
raises the :class:`~gravsym.errors.GravsymError` the command prints as its one error line.

:class:`Outputs` is ``{file name: text or bytes}`` (a mapping) with ``notes`` (the lines the
command prints while it works, before the files), ``summary`` (the lines it prints after them)
and ``folder`` (the default output folder, ``generated/<name>``). :meth:`Outputs.write` writes
them all or none (:func:`gravsym.io.files.write`); into the default folder it first refuses to
overwrite another robot's outputs (:func:`refuse_other_robot`), as the command does without
``-o``. ``echo`` (e.g. ``print``) receives each note as it is made, which is how the command
prints them in order even when a later step fails.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field, fields, replace

__all__ = [
    "Options",
    "LoadOptions",
    "Outputs",
    "generate",
    "export_c",
    "export_numpy",
    "load_robot",
    "is_model_file",
    "refuse_other_robot",
    "NO_COMPILE_ENV",
    "EQUATIONS_MAX_DOF",
]

log = logging.getLogger("gravsym")

NO_COMPILE_ENV = "GRAVSYM_NO_COMPILE"
"""Set (non-empty, not ``0``): as ``--no-compile`` / ``compile=False`` (CI jobs, test suites)."""

EQUATIONS_MAX_DOF = 4
"""``generate`` prints the equations for models up to this size (papers' devices); all models
have them in ``<name>_model.md``."""


@dataclass(frozen=True)
class Options:
    """The code options of ``generate``/``export-c``/``export-numpy`` (the command's flags):
    ``real`` (``double``/``float``, the C header), ``prefix`` (a C identifier; default the
    robot's name), ``payload`` (the link of ``<prefix>_gravity_payload``), ``plan`` (a plan
    file: the measurement-form routine, export only), ``beta`` (identified estimates, export-c
    only), ``data`` (generate: measured torques to learn from when the description cannot be
    derived; a learned model's export: its training data for the capped code's
    cross-validation), ``max_trees``/``max_depth``/``max_bytes`` (a learned model's residual
    trees capped), ``limit_margin``/``tau_max`` (the checked calls' limits, as parsed by
    :func:`gravsym.codegen.limits.parse_margin`/``parse_tau_max``) and ``compile`` (build the
    compiled extension beside the NumPy module, unless :data:`NO_COMPILE_ENV` is set), ``arm``
    (an arm file, :mod:`gravsym.io.arm`: ``<prefix>_gravity_arm`` and ``<prefix>_arm_table``)."""

    real: str = "double"
    prefix: str | None = None
    payload: str | None = None
    plan: str | None = None
    beta: str | None = None
    data: str | None = None
    max_trees: int | None = None
    max_depth: int | None = None
    max_bytes: int | None = None
    limit_margin: tuple | None = None
    tau_max: tuple | None = None
    compile: bool = True
    arm: str | None = None


@dataclass(frozen=True)
class LoadOptions:
    """How a robot named by path or name is loaded (:func:`gravsym.io.load`, then
    :func:`gravsym.derivation.subchain.subchain` for ``base``/``tip``): the command's
    ``--fix-base``, ``--allow-massless``, ``--symbolic``, ``--gravity``, ``--mount``,
    ``--base``, ``--tip``."""

    fix_base: bool = False
    allow_massless: bool = False
    symbolic: bool = False
    gravity: tuple | None = None
    mount: str | None = None
    base: str | None = None
    tip: str | None = None


@dataclass(frozen=True)
class Outputs(Mapping):
    """The file set of one command, ``{file name: str or bytes}``, and what it prints:
    ``notes`` before the files are written, ``summary`` after. ``folder``: the default output
    folder (None where the command requires ``-o``); ``source``/``source_sha256``: the
    description the files are generated from, when writing into the default folder must not
    overwrite another robot's outputs (:func:`refuse_other_robot`)."""

    files: dict = field(default_factory=dict)
    notes: tuple = ()
    summary: tuple = ()
    folder: str | None = None
    source: str | None = None
    source_sha256: str | None = None

    def __getitem__(self, name):
        return self.files[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self.files)

    def __len__(self) -> int:
        return len(self.files)

    def write(self, folder=None) -> list:
        """Write every file into ``folder`` (default :attr:`folder`, after
        :func:`refuse_other_robot` when the outputs name their source), all or none
        (:func:`gravsym.io.files.write`); the paths written, in sorted order of the names."""
        from .io.files import write

        if folder is None:
            if self.folder is None:
                raise TypeError("these outputs have no default folder: pass write(folder)")
            folder = self.folder
            if self.source_sha256 is not None:
                refuse_other_robot(folder, self.files, self.source, self.source_sha256)
        return write(folder, self.files)


class _Notes:
    """The lines a command prints while it works, kept and passed to ``echo`` as they come."""

    def __init__(self, echo):
        self.lines, self.echo = [], echo

    def __call__(self, line: str) -> None:
        self.lines.append(line)
        if self.echo is not None:
            self.echo(line)


def _options(options: Options | None, kw: dict) -> Options:
    o = options if options is not None else Options()
    unknown = set(kw) - {f.name for f in fields(Options)}
    if unknown:
        raise TypeError(f"unknown option(s): {', '.join(sorted(unknown))}")
    return replace(o, **kw) if kw else o


def is_model_file(path) -> bool:
    """Whether ``path`` is a JSON document (a learned model file, ``gravsym learn -o``): its
    first non-blank character is ``{``, which no robot description (URDF, MJCF, TOML) starts
    with. The model file's own loader then checks it whole (:func:`gravsym.learn.persist.load_model`)."""
    if not isinstance(path, (str, os.PathLike)) or not os.path.isfile(path):
        return False
    try:
        with open(path, "rb") as f:
            head = f.read(4096)
    except OSError:
        return False
    return head.lstrip(b" \t\r\n\xef\xbb\xbf")[:1] == b"{"


def load_robot(robot, load: LoadOptions | None = None):
    """The description of ``robot`` (a path or name; a :class:`~gravsym.model.RobotDescription`
    is returned as it is when ``load`` is None): loaded with ``load``'s options, in the
    command's order: ``gravity``/``mount`` replace the description's gravity, given in the
    frame of its root; a ``base``/``tip`` sub-chain then rotates that gravity into the frame
    of its base."""
    from .model import RobotDescription

    lo = load if load is not None else LoadOptions()
    if isinstance(robot, RobotDescription):
        if load is not None and (
            lo.fix_base or lo.allow_massless or lo.symbolic or lo.gravity is not None or lo.mount is not None
        ):
            raise TypeError(
                "a loaded RobotDescription takes only base/tip of LoadOptions (load it again with gravsym.load)"
            )
        d = robot
    else:
        from .io import load as io_load

        d = io_load(
            robot,
            fix_base=lo.fix_base,
            allow_massless=lo.allow_massless,
            symbolic=lo.symbolic,
            gravity=lo.gravity,
            mount=lo.mount,
        )
    if lo.base is not None or lo.tip is not None:
        from .derivation.subchain import subchain

        d = subchain(d, base=lo.base, tip=lo.tip)
    return d


def _model(robot, load, o: Options, *, start: bool = True):
    """``(model, arm)``: the derived model of ``robot`` (the run-time routines started on a
    second core while the base parameters are computed, unless ``start`` is false) and the arm
    of ``--arm`` (:func:`_arm`, read once, before the derivation)."""
    from .derivation import GravityModel, derive

    if isinstance(robot, GravityModel):
        if load is not None:
            raise TypeError("a derived GravityModel takes no LoadOptions")
        return robot, _arm(o, robot.description)
    d = load_robot(robot, load)
    arm = _arm(o, d)
    return derive(d, after_recursion=_start_run_time(o, arm) if start else None), arm


def _start_run_time(o: Options, arm):
    """``derive``'s ``after_recursion``: the run-time routines (``gravity_g``, ``gravity_payload``,
    ``gravity_arm`` with ``arm``) started on a second core while the base parameters are computed."""

    def start(tree):
        from .codegen.c import start_run_time_routines

        start_run_time_routines(tree, payload=o.payload, header=(o.real, o.prefix), arm=arm)

    return start


def _code_limits(m, o: Options, arm):
    """The checked calls' limits of a derived model (its one line, ``summary()``, printed
    after the files are written); with ``arm`` the model maximum holds a heavy user's arm too."""
    from .codegen.limits import code_limits
    from .codegen.routine import base_routine, has_numeric_parameters

    numeric = has_numeric_parameters(m)
    return code_limits(
        m,
        margin=o.limit_margin,
        tau_max=o.tau_max,
        routine=base_routine(m, "gravity") if numeric else None,
        arm=arm if numeric else None,
    )


def _arm(o: Options, description):
    """The :class:`~gravsym.io.arm.ArmModel` of ``--arm`` for ``description`` (None without):
    read once per command, at its start, and handed to every step that needs it."""
    if o.arm is None:
        return None
    from .io.arm import read_arm

    return read_arm(o.arm, description)


def _warn_payload(m, o: Options) -> None:
    """One warning line when the default payload function is missing or loads a body where
    the robot's chains part (:func:`gravsym.codegen.c.payload_warning`)."""
    from .codegen.c import payload_warning

    msg = payload_warning(m, payload=o.payload, prefix=o.prefix)
    if msg is not None:
        log.warning("%s", msg)


def _add_extension(
    files: dict, m, o: Options, note, *, prefix, arm=None, plan=None, header: str | None = None, meanwhile=None
) -> None:
    """Add the compiled extension (:mod:`gravsym.codegen.extension`) to ``files``, built from
    the same routines as the NumPy module, unless ``compile`` is false or :data:`NO_COMPILE_ENV`
    is set; when this machine cannot build it, one note says why (the scalar module serves
    single calls). A compile failure of the generated code itself raises. ``meanwhile``: a
    function called (in this thread) while the compiler runs, and called in any case."""
    if not o.compile or os.environ.get(NO_COMPILE_ENV, "") not in ("", "0"):
        if meanwhile is not None:
            meanwhile()
        return
    from .codegen.c import default_prefix
    from .codegen.extension import NotBuilt, build_extension, extension_filename, extension_source

    pfx = prefix if prefix is not None else default_prefix(m)
    t = time.perf_counter()
    source = extension_source(m, prefix=pfx, plan=plan, payload=o.payload, header=header, arm=arm)
    if meanwhile is not None:
        # the compiler runs in its own process: ``meanwhile`` (the model summary) runs here, in
        # this one, while a thread waits for the compiler, which touches no Python object
        import threading

        box: dict = {}

        def build():
            try:
                box["so"] = build_extension(source, pfx)
            except BaseException as exc:  # noqa: BLE001 - re-raised below, in the caller's thread
                box["exc"] = exc

        worker = threading.Thread(target=build, name="gravsym-extension", daemon=True)
        worker.start()
        try:
            meanwhile()
        finally:
            worker.join()
        if "exc" in box:
            if isinstance(box["exc"], NotBuilt):
                note(f"compiled extension not built: {box['exc']}; single calls use {pfx}_gravity_scalar.py")
                return
            raise box["exc"]
        files[extension_filename(pfx)] = box["so"]
    else:
        try:
            files[extension_filename(pfx)] = build_extension(source, pfx)
        except NotBuilt as exc:
            note(f"compiled extension not built: {exc}; single calls use {pfx}_gravity_scalar.py")
            return
    log.info("compiled %s in %.2f s", extension_filename(pfx), time.perf_counter() - t)


def _no_cap(o: Options) -> None:
    from .errors import OptionError

    for opt in ("max_trees", "max_depth", "max_bytes"):
        if getattr(o, opt) is not None:
            raise OptionError(
                "--" + opt.replace("_", "-"),
                "only for a learned model file (the residual trees of gravsym learn -o MODEL.json)",
            )


def _no_learned_data(o: Options) -> None:
    from .errors import OptionError

    if o.data:
        raise OptionError(
            "--data", "only for a learned model file (its training data, for the capped code's cross-validation)"
        )


def _folder_name(name: str) -> str:
    import re

    return re.sub(r"\W", "_", name, flags=re.ASCII) or "chain"


def generate(
    robot,
    options: Options | None = None,
    *,
    load: LoadOptions | None = None,
    echo: Callable[[str], None] | None = None,
    **kw,
) -> Outputs:
    """What ``gravsym generate ROBOT`` writes and prints: the model summary (JSON, Markdown
    with LaTeX), the C header, the NumPy and scalar modules and the compiled extension (when
    the geometry is numeric); with ``data`` and a description that cannot be derived, the
    learned model's (:func:`gravsym.learn.fallback.learn_fallback`); for a learned model file,
    its code (:mod:`gravsym.learn.export`). ``options`` or keywords: :class:`Options`."""
    from .codegen.c import c_header, check_prefix, default_prefix, short_name
    from .errors import UnsupportedError

    o = _options(options, kw)
    note = _Notes(echo)
    if o.prefix is not None:
        check_prefix(o.prefix)  # before any derivation work
    if is_model_file(robot):
        return _export_learned(robot, o, "generate", note)
    if o.data is None:
        _no_cap(o)
    from .derivation import GravityModel, derive

    if isinstance(robot, GravityModel):
        if load is not None:
            raise TypeError("a derived GravityModel takes no LoadOptions")
        d, m = robot.description, robot
        arm = _arm(o, d)
    else:
        d = load_robot(robot, load)
        arm = _arm(o, d)
        t = time.perf_counter()
        try:
            m = derive(d, after_recursion=_start_run_time(o, arm))
        except UnsupportedError as exc:
            if not o.data:
                raise
            return _generate_fallback(d, o, exc, note)
        if o.data:
            note(f"derived {d.name}: --data {o.data} not used (the fallback learns only when derivation is infeasible)")
        log.info("derived %s in %.3f s", d.name, time.perf_counter() - t)
    from .codegen.numpy import numpy_module
    from .report import equations_text, model_json, model_markdown

    prefix = o.prefix  # None: each builder takes the robot's name
    stem = default_prefix(m)  # the robot's name as an identifier: a name may hold '/', newlines, ...
    # the folder's name within the file system's 255 bytes too (a long tip name; short_name)
    folder = "generated/" + (stem if d.chain is None else short_name(f"{stem}_{_folder_name(d.chain.tip)}"))
    files = {f"{stem}_model.json": None, f"{stem}_model.md": None}  # the summary first, filled in below

    def summary_files():
        files[f"{stem}_model.json"] = model_json(m)
        files[f"{stem}_model.md"] = model_markdown(m)

    summary = []
    from .codegen.routine import check_numeric_geometry

    try:
        check_numeric_geometry(m)
        skipped = None
    except UnsupportedError as exc:
        skipped = str(exc)
    if skipped is None:
        from .codegen.scalar import scalar_module

        _warn_payload(m, o)
        L = _code_limits(m, o, arm)
        summary.append(L.summary())
        header = c_header(m, real=o.real, prefix=prefix, payload=o.payload, limits=L, arm=arm)
        files.update(header)
        files.update(numpy_module(m, prefix=prefix, payload=o.payload, limits=L, arm=arm))
        files.update(scalar_module(m, prefix=prefix, payload=o.payload, arm=arm))
        _add_extension(
            files,
            m,
            o,
            note,
            prefix=prefix,
            arm=arm,
            header=next(iter(header.values())) if o.real == "double" else None,
            meanwhile=summary_files,  # while the compiler runs
        )
    else:
        summary_files()
        summary.append(f"no C or NumPy code: {skipped}")
    eq = equations_text(m) if m.dof <= EQUATIONS_MAX_DOF else None
    if eq is not None:
        summary.append(eq)
    return Outputs(
        files, tuple(note.lines), tuple(summary), folder, d.source.replace("\\", "/").split("/")[-1], d.source_hash
    )


def export_c(
    robot,
    options: Options | None = None,
    *,
    load: LoadOptions | None = None,
    echo: Callable[[str], None] | None = None,
    **kw,
) -> Outputs:
    """What ``gravsym export-c ROBOT`` writes and prints: the embedded C header
    ``<prefix>_gravity.h`` (with ``beta``: the identified base parameters built in; with
    ``plan``: the measurement-form routine too); for a learned model file, its code."""
    from .codegen.c import REALS, c_header, check_prefix, default_prefix, start_routines

    o = _options(options, kw)
    note = _Notes(echo)
    if o.prefix is not None:
        check_prefix(o.prefix)  # before any derivation work
    if is_model_file(robot):
        return _export_learned(robot, o, "export-c", note)
    _no_cap(o)
    _no_learned_data(o)
    m, arm = _model(robot, load, o, start=not o.beta)
    parameters_note = None
    if o.beta:
        from .measure.estimates import read_estimates
        from .measure.identify import with_base_values

        m = with_base_values(m, read_estimates(o.beta, m))
        parameters_note = f"base parameters identified ({o.beta.replace(chr(92), '/').split('/')[-1]})"
    plan = None
    if o.plan:
        from .measure.plan import read_plan

        plan, _ = read_plan(o.plan, m)
    if o.real in REALS and m.base is not None:  # the forked routines first: the limits compute gravity
        from .errors import GravsymError

        try:
            header = (o.real, o.prefix if o.prefix is not None else default_prefix(m))
            start_routines(m, payload=o.payload, gravity_g=parameters_note is None, header=header, arm=arm)
        except GravsymError:
            pass  # raised where the routines are computed, as without the early start
    L = _code_limits(m, o, arm)
    files = c_header(
        m,
        real=o.real,
        prefix=o.prefix,
        parameters_note=parameters_note,
        plan=plan,
        payload=o.payload,
        limits=L,
        arm=arm,
    )
    _warn_payload(m, o)
    return Outputs(files, tuple(note.lines), (L.summary(),))


def export_numpy(
    robot,
    options: Options | None = None,
    *,
    load: LoadOptions | None = None,
    echo: Callable[[str], None] | None = None,
    **kw,
) -> Outputs:
    """What ``gravsym export-numpy ROBOT`` writes and prints: the NumPy module
    ``<prefix>_gravity.py``, the scalar module and the compiled extension (with ``plan``: the
    measurement-form routine too); for a learned model file, its NumPy module."""
    from .codegen.c import check_prefix
    from .codegen.numpy import numpy_module

    o = _options(options, kw)
    note = _Notes(echo)
    if o.prefix is not None:
        check_prefix(o.prefix)
    if is_model_file(robot):
        return _export_learned(robot, o, "export-numpy", note)
    _no_cap(o)
    _no_learned_data(o)
    m, arm = _model(robot, load, o)
    plan = None
    if o.plan:
        from .measure.plan import read_plan

        plan, _ = read_plan(o.plan, m)
    from .codegen.scalar import scalar_module

    L = _code_limits(m, o, arm)
    files = {
        **numpy_module(m, prefix=o.prefix, plan=plan, payload=o.payload, limits=L, arm=arm),
        **scalar_module(m, prefix=o.prefix, plan=plan, payload=o.payload, arm=arm),
    }
    _warn_payload(m, o)
    _add_extension(files, m, o, note, prefix=o.prefix, arm=arm, plan=plan)
    return Outputs(files, tuple(note.lines), (L.summary(),))


_STAMP = __import__("re").compile(r"from (\S+?) \(sha256 ([0-9a-f]{64})\)")
"""The source a generated header, module or Markdown summary names in its first lines."""


def _recorded_source(path) -> tuple[str, str] | None:
    """``(source file name, sha256)`` an earlier output records: a model summary's
    ``source``/``source_sha256`` (read as JSON), another file's stamp line; None if it names none."""
    import json
    import re

    text = path.read_text(errors="replace")
    if path.name.endswith("_model.json"):
        try:
            doc = json.loads(text)
        except ValueError:
            return None
        src, sha = (doc.get("source"), doc.get("source_sha256")) if isinstance(doc, dict) else (None, None)
        if isinstance(src, str) and isinstance(sha, str) and re.fullmatch(r"[0-9a-f]{64}", sha):
            return src, sha
        return None
    m = _STAMP.search(text[:100000])
    return None if m is None else (m.group(1), m.group(2))


def refuse_other_robot(folder, files, source: str, source_sha256: str) -> None:
    """Default output names are the robot's name, which several files may share (a vendor's
    URDFs all named 'robot'): refuse to overwrite files in ``folder`` generated from another
    source file (another name and another SHA-256); the same file, edited, is regenerated in
    place. ``source``: the description's file name; ``files``: the names about to be written."""
    from pathlib import Path

    from .errors import OutputError

    for name in files:
        p = Path(folder) / name
        if not p.is_file():
            continue
        rec = _recorded_source(p)
        if rec is None:
            continue
        old_src, old_hash = rec
        if old_hash != source_sha256 and old_src != source:
            raise OutputError(
                str(p),
                f"holds the model of another robot ({old_src}, sha256 {old_hash[:16]}...), not of {source}: "
                "choose the folder with -o (and --prefix)",
            )


def _generate_fallback(d, o: Options, exc, note) -> Outputs:
    """``generate ROBOT --data``: the description cannot be derived, learn from the data
    (:func:`gravsym.learn.fallback.learn_fallback`), the residual trees in the code."""
    from .codegen.c import short_name
    from .learn.fallback import cap_text, learn_fallback

    note(f"derivation infeasible: {exc.what}")
    files, acc, more = learn_fallback(
        d,
        o.data,
        why=exc.what,
        real=o.real,
        prefix=o.prefix,
        max_trees=o.max_trees,
        max_depth=o.max_depth,
        max_bytes=o.max_bytes,
    )
    stem = next(n for n in files if n.endswith("_model.json"))[: -len("_model.json")]
    summary = []
    if more["kept"] is not None:
        summary.append(more["kept"])
    summary.append(f"LEARNED model from {o.data}: {acc}")
    if more["capped_cv"] is not None:
        full, capped = more["capped_cv"]
        fmt = lambda v: ", ".join(f"{n} {x:.4g}" for n, x in zip(d.joint_names, v))  # noqa: E731
        summary += _capped_lines(o.data, cap_text(more["max_trees"], o.max_depth, o.max_bytes), full, capped, fmt, "")
    if more["trust"] is not None:
        summary.append(more["trust"])
    return Outputs(files, tuple(note.lines), tuple(summary), f"generated/{short_name(stem)}")


def _export_learned(path, o: Options, command: str, note) -> Outputs:
    """``generate``, ``export-c``, ``export-numpy`` of a learned model file: the structured
    part and the residual trees (:mod:`gravsym.learn.export`); the model is read and checked
    whole by its loader before any code is made."""
    from pathlib import Path

    from .codegen.c import short_name
    from .errors import OptionError
    from .learn.export import file_description, learned_code, learned_limits, trust_summary
    from .learn.persist import load_model
    from .errors import ModelFileError

    path = str(path)
    for opt, flag in (("beta", "--beta"), ("plan", "--plan"), ("payload", "--payload"), ("arm", "--arm")):
        if getattr(o, opt):
            raise OptionError(flag, "not with a learned model file (its terms and trees are the model)")
    capping = o.max_trees is not None or o.max_depth is not None or o.max_bytes is not None
    if o.data and (command == "generate" or not capping):
        raise OptionError(
            "--data",
            "with a learned model file only for export-c/export-numpy with --max-trees/--max-depth/--max-bytes "
            "(the training data on which the capped code is cross-validated)",
        )
    lm = load_model(path)
    if lm.name != "structured":
        raise ModelFileError(
            path,
            f"model '{lm.name}': code is generated for the structured learner's models "
            "(gravsym learn --model structured)",
        )
    d = file_description(lm, path)
    est = lm.estimator
    real = o.real
    summary = []
    max_trees = o.max_trees
    if o.max_bytes is not None:  # before any code is made: a budget one tree exceeds is refused
        from .learn.export import cap_to_bytes

        k, kept = cap_to_bytes(est, o.max_bytes, real=real, max_trees=o.max_trees, max_depth=o.max_depth)
        if k:
            max_trees = k
        if kept is not None:
            summary.append(kept)
    note_text = f"LEARNED from {lm.data or 'data'} ({lm.rows} rows), model file {Path(path).name}"
    limits = learned_limits(
        est, d, margin=o.limit_margin, tau_max=o.tau_max, max_trees=max_trees, max_depth=o.max_depth
    )
    files, code_summary = learned_code(
        est,
        d,
        real=real,
        prefix=o.prefix,
        note=note_text,
        max_trees=max_trees,
        max_depth=o.max_depth,
        c=command != "export-numpy",
        numpy=command != "export-c",
        unit="(the data's torque units)",
        limits=limits,
    )
    first = next(iter(files))
    pfx = first[: -len("_gravity.h")] if first.endswith(".h") else first[: -len("_gravity.py")]
    folder = "generated/" + short_name(pfx if command != "export-numpy" else Path(path).stem)
    summary += [limits.summary(), code_summary]
    cv = (est.choice_ or {}).get("cv_rmse")
    names = lm.joint_names
    fmt = lambda v: ", ".join(f"{n} {x:.4g}" for n, x in zip(names, v))  # noqa: E731
    if capping and est.residual_ is not None:
        summary += _capped_cv_lines(path, o, max_trees, lm, d, est, fmt, cv)
    elif cv is not None:
        summary.append(
            "pose-grouped cross-validated RMSE per joint of this model, the code as written (recorded by learn, "
            "the data's torque units): " + fmt(cv)
        )
    line = trust_summary(est, prefix=pfx)
    if line is not None:
        summary.append(line)
    return Outputs(files, tuple(note.lines), tuple(summary), folder)


def _learned_data_path(path, o: Options, lm):
    """The training data of a learned model file: ``data``, else the file the model names,
    beside the model file or in the working directory; None if not found."""
    from pathlib import Path

    if o.data:
        return o.data
    if not lm.data:
        return None
    name = Path(lm.data).name
    for p in (Path(path).resolve().parent / name, Path(name)):
        if p.is_file():
            return str(p)
    return None


def _capped_cv_lines(model_path, o: Options, max_trees, lm, d, est, fmt, recorded) -> list[str]:
    """The pose-grouped cross-validated RMSE per joint of the capped code beside the uncapped
    model's, fold by fold on the training data (:func:`gravsym.learn.accuracy.capped_cv`)."""
    from .errors import DataError
    from .learn.accuracy import capped_cv
    from .learn.data import check_finite, read_data
    from .learn.fallback import cap_text

    cap = cap_text(max_trees, o.max_depth, o.max_bytes)
    path = _learned_data_path(model_path, o, lm)
    if path is None:
        out = [
            (
                f"accuracy of the capped code ({cap}): not measured (the training data {lm.data or '(not named)'} was not found "
                "beside the model file: pass --data)"
            )
        ]
        if recorded is not None:
            out.append(
                "pose-grouped cross-validated RMSE per joint of the UNCAPPED model (recorded by learn, the data's torque units; "
                "not the code written): " + fmt(recorded)
            )
        return out
    try:
        meas = read_data(path, description=d)
    except DataError:
        meas = read_data(path)
    try:
        res = capped_cv(est, meas.Q, meas.tau, max_trees=max_trees, max_depth=o.max_depth)
    except (DataError, ValueError) as exc:
        raise DataError(
            path, f"pose-grouped cross-validation of the capped code: {' '.join(str(exc).split())[:200]}"
        ) from None
    if res is None:
        return [f"accuracy of the capped code ({cap}): not measured (fewer than two distinct poses in {path})"]
    full, capped = res
    check_finite(path, "the cross-validated RMSE", capped.rmse, names=[f"tau{i + 1}" for i in range(len(capped.rmse))])
    same = "" if (lm.rows == capped.rows) else f"; {path} has {capped.rows} rows, the model was learned from {lm.rows}"
    return _capped_lines(path, cap, full, capped, fmt, same)


def _capped_lines(path, cap, full, capped, fmt, same) -> list[str]:
    """The capped code's and the uncapped model's pose-grouped cross-validated RMSE per joint
    (:func:`gravsym.learn.accuracy.capped_cv`), each named, and the cap's cost."""
    return [
        (
            f"pose-grouped cross-validation on {path} ({capped.folds}-fold, {capped.poses} poses of {capped.rows} rows, each fold "
            f"refitted with the model's choices and its residual capped as the code caps it{same}), RMSE per joint in the data's "
            "torque units:"
        ),
        f"  the code as written (CAPPED: {cap}): " + fmt(capped.rmse) + f"; overall {capped.overall:.4g}",
        "  the uncapped model (predict):       " + fmt(full.rmse) + f"; overall {full.overall:.4g}",
        f"  cost of the cap: overall {capped.overall - full.overall:+.4g} ({capped.overall / full.overall - 1:+.1%})"
        if full.overall > 0
        else f"  cost of the cap: overall {capped.overall - full.overall:+.4g}",
    ]
