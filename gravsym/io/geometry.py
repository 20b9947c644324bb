"""Bounding boxes of URDF links from their collision (or, lacking it, visual) geometry.

A link's box is the axis-aligned box, in the link frame, that holds every shape of the link:
boxes, cylinders and spheres from their dimensions (exactly: the eight corners of the shape's
own box, carried by its ``<origin>``), meshes from the extents of the mesh file when it is
there (resolved beside the URDF), no larger than :data:`MAX_MESH_BYTES`, and readable by
trimesh (installed with yourdfpy). A mesh that is missing, too large or unreadable leaves the
link without a box (logged), and :mod:`gravsym.measure.physical` falls back to the centre of
mass with a margin. The box is a constraint on the centre of mass, not part of the gravity
model.
"""

from __future__ import annotations

import logging
import math
import os
import stat

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["link_extent", "union", "transformed", "MAX_MESH_BYTES"]

MAX_MESH_BYTES = 32 * 2 ** 20
"""Mesh files larger than this are not read (a stranger's file bounds the work it causes)."""


def _corners(lo, hi) -> np.ndarray:
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])], dtype=float)


def transformed(extent, T) -> tuple:
    """The axis-aligned box, in the frame ``F``, of ``extent`` given in a frame ``B`` with
    ``T = T_F_B`` (4 x 4)."""
    T = np.asarray(T, dtype=float)
    c = _corners(*extent) @ T[:3, :3].T + T[:3, 3]
    return (tuple(float(v) for v in c.min(axis=0)), tuple(float(v) for v in c.max(axis=0)))


def union(a, b):
    """The smallest box holding boxes ``a`` and ``b`` (either may be ``None``)."""
    if a is None:
        return b
    if b is None:
        return a
    return (tuple(np.minimum(a[0], b[0])), tuple(np.maximum(a[1], b[1])))


def _mesh_extent(mesh, base_dir: str):
    name = str(mesh.filename or "")
    path = name[len("file://"):] if name.startswith("file://") else name
    if "://" in path or not path:  # package://: no ROS package path to resolve it by
        log.info("mesh %r not resolved: no box from it", name)
        return None
    full = path if os.path.isabs(path) else os.path.join(base_dir, path)
    try:
        st = os.stat(full)
    except (OSError, ValueError):
        log.info("mesh %r not found: no box from it", name)
        return None
    if not stat.S_ISREG(st.st_mode):  # /dev/zero, a FIFO: never read
        log.info("mesh %r is not a regular file: not read", name)
        return None
    if st.st_size > MAX_MESH_BYTES:
        log.info("mesh %r larger than %d bytes: not read", name, MAX_MESH_BYTES)
        return None
    try:
        import trimesh

        m = trimesh.load(full, force="mesh", process=False)
        b = np.asarray(m.bounds, dtype=float)
    except Exception as exc:  # trimesh raises many kinds on a bad file
        log.info("mesh %r unreadable (%s): no box from it", name, type(exc).__name__)
        return None
    if b.shape != (2, 3) or not np.isfinite(b).all():
        return None
    scale = np.ones(3) if mesh.scale is None else np.broadcast_to(np.asarray(mesh.scale, dtype=float), (3,))
    c = _corners(b[0], b[1]) * scale
    return (tuple(float(v) for v in c.min(axis=0)), tuple(float(v) for v in c.max(axis=0)))


def _shape_extent(geometry, base_dir: str):
    if geometry is None:
        return None
    if geometry.box is not None:
        h = np.abs(np.asarray(geometry.box.size, dtype=float)) / 2
        return (tuple(-h), tuple(h))
    if geometry.cylinder is not None:
        r, l2 = abs(float(geometry.cylinder.radius)), abs(float(geometry.cylinder.length)) / 2
        return ((-r, -r, -l2), (r, r, l2))
    if geometry.sphere is not None:
        r = abs(float(geometry.sphere.radius))
        return ((-r,) * 3, (r,) * 3)
    if geometry.mesh is not None:
        return _mesh_extent(geometry.mesh, base_dir)
    return None


def link_extent(link, base_dir: str):
    """The bounding box of a yourdfpy ``Link`` in its own frame (m), or ``None``: the union of
    its collision shapes, or of its visual shapes when it has no collision shape that gives one.
    A shape whose size cannot be had (an unresolved mesh) makes the whole set unusable, so that
    the box never leaves out part of the link."""
    for shapes in (link.collisions, link.visuals):
        box, complete = None, bool(shapes)
        for s in shapes:
            e = _shape_extent(s.geometry, base_dir)
            if e is None:
                complete = False
                break
            T = np.eye(4) if s.origin is None else np.asarray(s.origin, dtype=float)
            box = union(box, transformed(e, T))
        if complete and box is not None and all(math.isfinite(v) for v in (*box[0], *box[1])):
            return box
    return None
