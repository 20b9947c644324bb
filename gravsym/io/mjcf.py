"""MJCF (MuJoCo's format) to a numeric :class:`~gravsym.model.RobotDescription`.

MuJoCo's own compiler reads the file (``mujoco.MjModel.from_xml_path``): it resolves
``<default>`` classes, ``<compiler angle eulerseq inertiafromgeom>``, frames given as
``euler``/``axisangle``/``xyaxes``/``zaxis``, and computes a body's inertia from its geoms
where it has no ``<inertial>``. gravsym then reads the compiled arrays, not the XML:

* ``body_pos``/``body_quat``: a body's frame in its parent's;
* ``jnt_pos``/``jnt_axis``: a hinge or slide joint's anchor and axis in its body's frame. In
  MuJoCo a body rotates about the axis through its anchor, ``T = T_pos,quat Tr(p) M(q)
  Tr(-p)``; gravsym's joint frame is put at the anchor (``origin = T_pos,quat Tr(p)``) and the
  body's inertia and children are re-expressed there. Several joints in one body are applied
  in order, through massless bodies ``<body>__<joint>``.
* ``body_mass``/``body_ipos``/``body_iquat``/``body_inertia``: mass, centre of mass and the
  principal inertia in the frame ``iquat``;
* ``opt.gravity``: the gravity vector;
* ``<equality joint>`` with a linear ``polycoef`` becomes a mimic joint
  (``q1 = c0 + c1 q2``); other equalities (``connect``, ``weld``: loops) are refused.

Bodies without joints are welded to their parent and lumped in, as URDF fixed joints.
Values are the compiler's doubles, made exact (:func:`gravsym.io.exact.exact_number`); a
quaternion whose components are within 1e-9 of ``0, ±1/2, ±sqrt(2)/2, ±sqrt(3)/2, ±1`` is
snapped to them, and any other gives the rational rotation of its exact components (divided
by their exact norm squared, so it is orthogonal exactly).

Untrusted input: the file size, the element counts and the asset files it names are bounded
before MuJoCo compiles anything, ``<include>`` is refused (every file read is the one named),
and the compiled model's size is checked again.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import sympy as sp

from ..errors import DescriptionError, UnsupportedError
from ..model import Body, Inertial, Joint, JointKind, Mimic, RobotDescription, hash_source
from .exact import exact_number, homogeneous

__all__ = ["load_mjcf", "is_mjcf", "MAX_BYTES", "MAX_ELEMENTS", "MAX_BODIES", "MAX_ASSET_BYTES"]

MAX_BYTES = 8 * 2**20
"""Largest MJCF file read (bytes)."""
MAX_ELEMENTS = 20000
"""Largest number of XML elements before compiling."""
MAX_BODIES = 1000
"""Largest number of bodies (and of joints) in the file and in the compiled model."""
MAX_ASSET_BYTES = 256 * 2**20
"""Largest total size of the asset files (meshes, textures, height fields) the file names."""
MAX_ASSET_SIDE = 4096
"""Largest ``width``/``height``/``nrow``/``ncol`` of a texture or height field (memory)."""
_REFUSED_TAGS = {"include": "<include>: give the robot's own file (gravsym reads only the file named)",
                 "composite": "<composite>: not a rigid robot", "flexcomp": "<flexcomp>: not a rigid robot",
                 "flex": "<flex>: not a rigid robot", "replicate": "<replicate>: write the bodies out"}


def is_mjcf(path) -> bool:
    """Whether the file's root element is ``<mujoco>`` (a cheap look at its first 64 KiB)."""
    try:
        with open(path, "rb") as f:
            head = f.read(65536)
    except OSError:
        return False
    from lxml import etree

    try:
        for _, el in etree.iterparse(__import__("io").BytesIO(head), events=("start",), resolve_entities=False,
                                     no_network=True, recover=True):
            return el.tag == "mujoco"
    except etree.XMLSyntaxError:
        return False
    return False


def _check_xml(path: Path, where: str) -> bytes:
    from lxml import etree

    size = path.stat().st_size
    if size > MAX_BYTES:
        raise DescriptionError(where, f"{size} bytes, beyond the {MAX_BYTES} bytes gravsym reads from an MJCF file")
    data = path.read_bytes()
    try:
        root = etree.fromstring(data, parser=etree.XMLParser(resolve_entities=False, no_network=True, huge_tree=False))
    except etree.XMLSyntaxError as exc:
        raise DescriptionError(where, f"malformed XML: {exc}") from None
    if root.tag != "mujoco":
        raise DescriptionError(where, f"root element is <{root.tag}>, expected <mujoco> (MJCF)")
    n = bodies = joints = 0
    for e in root.iter():
        if not isinstance(e.tag, str):
            continue
        n += 1
        if e.tag in _REFUSED_TAGS:
            raise UnsupportedError(where, f"line {e.sourceline}: {_REFUSED_TAGS[e.tag]}")
        bodies += e.tag == "body"
        joints += e.tag in ("joint", "freejoint")
        if e.tag in ("texture", "hfield"):
            for a in ("width", "height", "nrow", "ncol"):
                v = e.get(a)
                if v is not None and (not v.strip().isdigit() or int(v) > MAX_ASSET_SIDE):
                    raise DescriptionError(where, f"line {e.sourceline}: <{e.tag} {a}={v!r}>: at most {MAX_ASSET_SIDE}")
    if n > MAX_ELEMENTS or bodies > MAX_BODIES or joints > MAX_BODIES:
        raise DescriptionError(where, f"{n} elements, {bodies} bodies, {joints} joints: beyond the bounds "
                                      f"({MAX_ELEMENTS} elements, {MAX_BODIES} bodies or joints)")
    # the asset files MuJoCo would read, relative to <compiler meshdir/texturedir/assetdir>
    comp = root.find("compiler")
    base = path.parent
    dirs = {k: (comp.get(k) if comp is not None else None) for k in ("meshdir", "texturedir", "assetdir")}
    total = 0
    for e in root.iter("mesh", "texture", "hfield", "skin"):
        f = e.get("file")
        if f is None:
            continue
        d = dirs["meshdir" if e.tag in ("mesh", "skin") else "texturedir" if e.tag == "texture" else "assetdir"] or dirs["assetdir"] or ""
        p = base / d / f
        try:
            total += p.stat().st_size
        except OSError:
            raise DescriptionError(where, f"line {e.sourceline}: <{e.tag} file={f!r}>: no such file ({p})") from None
        if total > MAX_ASSET_BYTES:
            raise DescriptionError(where, f"the asset files it names exceed {MAX_ASSET_BYTES} bytes")
    return data


_SNAP = (0.0, 0.5, math.sqrt(2) / 2, math.sqrt(3) / 2, 1.0)
_EXACT = (sp.Integer(0), sp.Rational(1, 2), sp.sqrt(2) / 2, sp.sqrt(3) / 2, sp.Integer(1))


def _rotation(quat, where: str, what: str) -> sp.Matrix:
    """Exact rotation of a unit quaternion ``(w, x, y, z)`` (MuJoCo's order)."""
    snapped = []
    for v in quat:
        hit = [e for s, e in zip(_SNAP, _EXACT) if abs(abs(float(v)) - s) < 1e-9]
        snapped.append((hit[0] if v >= 0 else -hit[0]) if hit else None)
    if None not in snapped and sp.simplify(sum(c**2 for c in snapped)) == 1:
        w, x, y, z = snapped
        n2 = sp.Integer(1)
    else:
        w, x, y, z = (exact_number(float(v), where, what) for v in quat)
        n2 = w * w + x * x + y * y + z * z
    r = sp.Matrix([[w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
                   [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
                   [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]]) / n2
    return r.applyfunc(sp.radsimp)


def _vec(v, where, what):
    return [exact_number(float(x), where, what) for x in v]


def load_mjcf(path, *, fix_base: bool = False) -> RobotDescription:
    """Load a fixed-base robot from an MJCF file through MuJoCo's compiler (module notes).

    Parameters
    ----------
    path : str or os.PathLike
        The MJCF file (root ``<mujoco>``).
    fix_base : bool, keyword-only
        A ``<freejoint>`` (or ``type="free"``) on a body under the world is refused unless
        this is true; then that joint is treated as welded at the body's compiled pose.

    Returns
    -------
    RobotDescription
        Numeric, exact; the root body is MuJoCo's ``world``, gravity ``opt.gravity``.
    """
    try:
        import mujoco
    except ImportError:  # pragma: no cover - the mujoco extra
        raise UnsupportedError(str(path), "MJCF needs MuJoCo: pip install 'gravsym[mujoco]'") from None
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise DescriptionError(where, "no such file")
    data = _check_xml(path, where)
    try:
        mj = mujoco.MjModel.from_xml_path(os.fspath(path))
    except (ValueError, RuntimeError) as exc:
        first = (str(exc).strip().splitlines() or ["?"])[0]
        raise DescriptionError(where, f"MuJoCo's compiler refuses it: {first}") from None
    if mj.nbody > MAX_BODIES + 1 or mj.njnt > MAX_BODIES:
        raise DescriptionError(where, f"compiled model has {mj.nbody} bodies and {mj.njnt} joints (at most {MAX_BODIES})")
    J = mujoco.mjtJoint

    def name(obj, i, stem):
        n = mujoco.mj_id2name(mj, obj, i)
        return n if n else f"{stem}{i}"

    bnames = [name(mujoco.mjtObj.mjOBJ_BODY, i, "body") for i in range(mj.nbody)]
    jnames = [name(mujoco.mjtObj.mjOBJ_JOINT, i, "joint") for i in range(mj.njnt)]
    root = bnames[0]

    mimic = {}
    for e in range(mj.neq):
        if not mj.eq_active0[e]:
            continue
        if mj.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT:
            raise UnsupportedError(where, f"equality {name(mujoco.mjtObj.mjOBJ_EQUALITY, e, 'equality')!r}: "
                                          f"{mujoco.mjtEq(mj.eq_type[e]).name[5:].lower()} constraints close loops, "
                                          "which an MJCF description cannot give gravsym (write the loop as an MDH table)")
        j1, j2 = int(mj.eq_obj1id[e]), int(mj.eq_obj2id[e])
        c = [float(v) for v in mj.eq_data[e][:5]]
        if j2 < 0 or any(abs(v) > 0 for v in c[2:]):
            raise UnsupportedError(where, f"equality on joint {jnames[j1]!r}: only a linear coupling to another joint "
                                          "(polycoef=\"c0 c1 0 0 0\") is a mimic joint")
        # MuJoCo: q1 - q1ref = c0 + c1 (q2 - q2ref); q*ref = qpos0, zero for hinges and slides
        # unless the file sets ref; refuse those so the coupling reads as written
        if abs(mj.qpos0[mj.jnt_qposadr[j1]]) > 0 or abs(mj.qpos0[mj.jnt_qposadr[j2]]) > 0:
            raise UnsupportedError(where, f"equality on joint {jnames[j1]!r}: a joint with ref != 0 in a coupling")
        mimic[j1] = Mimic(jnames[j2], exact_number(c[1], where, "polycoef"), exact_number(c[0], where, "polycoef"))

    # frame of each MuJoCo body in the frame of the gravsym body that carries it
    owner: dict[int, tuple[str, sp.Matrix]] = {0: (root, sp.eye(4))}
    inertial: dict[str, Inertial] = {root: Inertial.zero()}
    order = [root]
    joints: list[Joint] = []
    for b in range(1, mj.nbody):
        what = f"body {bnames[b]!r}"
        parent_owner, t_owner_parent = owner[int(mj.body_parentid[b])]
        t = t_owner_parent * homogeneous(_rotation(mj.body_quat[b], where, f"{what} quat"), _vec(mj.body_pos[b], where, f"{what} pos"))
        jids = list(range(mj.body_jntadr[b], mj.body_jntadr[b] + mj.body_jntnum[b])) if mj.body_jntnum[b] > 0 else []
        current = parent_owner
        for n, jid in enumerate(jids):
            jt = mj.jnt_type[jid]
            jn = jnames[jid]
            if jt == J.mjJNT_FREE:
                if not fix_base or mj.body_parentid[b] != 0:
                    raise UnsupportedError(where, f"joint {jn!r}: free joint; only fixed-base robots are supported "
                                                  "(use --fix-base to weld a free body under the world)")
                continue
            if jt == J.mjJNT_BALL:
                raise UnsupportedError(where, f"joint {jn!r}: ball joint; write it as three hinges")
            if float(mj.qpos0[mj.jnt_qposadr[jid]]) != 0.0:
                raise UnsupportedError(where, f"joint {jn!r}: ref={mj.qpos0[mj.jnt_qposadr[jid]]:g}, gravsym takes q = 0 "
                                              "at the body's written pose (drop ref)")
            p = _vec(mj.jnt_pos[jid], where, f"joint {jn!r} pos")
            origin = t * homogeneous(None, p)
            axis = tuple(_vec(mj.jnt_axis[jid], where, f"joint {jn!r} axis"))  # the compiler normalises it
            n2 = sum(a * a for a in axis)
            if n2 != 1:
                axis = tuple(sp.radsimp(a / sp.sqrt(n2)) for a in axis)
            kind = JointKind.PRISMATIC if jt == J.mjJNT_SLIDE else (JointKind.REVOLUTE if mj.jnt_limited[jid] else JointKind.CONTINUOUS)
            lower = upper = None
            if mj.jnt_limited[jid]:
                lower, upper = (exact_number(float(v), where, f"joint {jn!r} range") for v in mj.jnt_range[jid])
            child = bnames[b] if n == len(jids) - 1 else f"{bnames[b]}__{jn}"
            if child in inertial:
                raise DescriptionError(where, f"two bodies named {child!r}")
            joints.append(Joint(name=jn, kind=kind, parent=current, child=child, origin=sp.ImmutableMatrix(origin),
                                axis=axis, lower=lower, upper=upper, mimic=mimic.get(jid)))
            inertial[child] = Inertial.zero()
            order.append(child)
            current, t = child, homogeneous(None, [-v for v in p])
        owner[b] = (current, t)
        m = exact_number(float(mj.body_mass[b]), where, f"{what} mass")
        if m != 0:
            ri = _rotation(mj.body_iquat[b], where, f"{what} iquat")
            tt = t * homogeneous(ri, _vec(mj.body_ipos[b], where, f"{what} ipos"))
            d = _vec(mj.body_inertia[b], where, f"{what} inertia")
            z = sp.Integer(0)
            ic = Inertial.from_com(m, tt[:3, 3], (d[0], z, z, d[1], z, d[2]), rotation=tt[:3, :3])
            inertial[current] = inertial[current] + ic
    if not joints:
        raise DescriptionError(where, "no moving joints: nothing to compensate")
    if any(j.mimic is not None and j.mimic.joint not in {k.name for k in joints} for j in joints):
        raise UnsupportedError(where, "an equality couples a joint gravsym does not keep")
    return RobotDescription(
        name=_model_name(data) or path.stem,
        root=root,
        bodies=tuple(Body(n, inertial[n]) for n in order),
        joints=tuple(joints),
        gravity=tuple(exact_number(float(v), where, "option gravity") for v in mj.opt.gravity),
        source=where,
        source_hash=hash_source(data),
    )


def _model_name(data: bytes) -> str | None:
    from lxml import etree

    root = etree.fromstring(data, parser=etree.XMLParser(resolve_entities=False, no_network=True))
    return root.get("model") or None
