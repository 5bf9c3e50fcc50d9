"""Detail models for inserts, in asset coordinates: the unit box, x across the slot, y up the slot,
z along the slot's outward normal (z = 0 on the facade, z = 1 at the insert's depth).

Procedural assets: ``window`` (frame, mullion, sill, glass), ``door`` (frame, leaf, handle), ``tile``
(a slightly curved slab whose lower end is raised, so tiles overlap like a real roof) and ``beam``.
Each is a union of closed solids with outward normals; faces carry part symbols (frame, glass …).
External models: an .obj or .ply file, scaled into the unit box by its bounding box. An OBJ exported
from Blender with its default axes (forward −Z, up Y) of a model facing Blender's front view (−Y)
arrives with exactly these axes.
"""

from __future__ import annotations

import functools
import os

import numpy as np

from ..errors import ParameterError
from ..mesh import Mesh, merge
from .mass import BOX_FACES

PROCEDURAL = ("window", "door", "tile", "beam")

NATIVE_SIZE = {"window": (1.2, 1.4, 0.25), "door": (1.0, 2.2, 0.2), "tile": (0.3, 0.4, 0.06), "beam": (0.12, 1.0, 0.15)}
"""The size (across, up, depth; metres) each procedural asset stands for: its proportions, which an insert of
depth 0 keeps (CGA ``i()`` with a zero scope depth)."""


def _box(lo, hi, symbol: str) -> Mesh:
    lo = np.asarray(lo, np.float64)
    hi = np.asarray(hi, np.float64)
    i = np.arange(8)
    pts = np.stack([np.where(i & 1, hi[0], lo[0]), np.where(i & 2, hi[1], lo[1]), np.where(i & 4, hi[2], lo[2])], 1)
    return Mesh.from_faces(pts, BOX_FACES, symbol=symbol)


def window_asset() -> Mesh:
    """A window: frame (4 bars + mullion), glass pane recessed in it, and a sill that sticks out."""
    f, z0, z1 = 0.08, 0.0, 0.7
    parts = [
        _box((0.0, 0.06, z0), (f, 1.0, z1), "frame"),
        _box((1.0 - f, 0.06, z0), (1.0, 1.0, z1), "frame"),
        _box((f, 1.0 - f, z0), (1.0 - f, 1.0, z1), "frame"),
        _box((f, 0.06, z0), (1.0 - f, 0.06 + f, z1), "frame"),
        _box((0.47, 0.06 + f, z0), (0.53, 1.0 - f, z1), "frame"),
        _box((f, 0.06 + f, 0.3), (0.47, 1.0 - f, 0.34), "glass"),
        _box((0.53, 0.06 + f, 0.3), (1.0 - f, 1.0 - f, 0.34), "glass"),
        _box((0.0, 0.0, 0.0), (1.0, 0.06, 1.0), "sill"),
    ]
    return merge(parts)


def door_asset() -> Mesh:
    """A door: frame (two posts and a lintel), a recessed leaf and a handle."""
    f = 0.07
    parts = [
        _box((0.0, 0.0, 0.0), (f, 1.0, 0.8), "frame"),
        _box((1.0 - f, 0.0, 0.0), (1.0, 1.0, 0.8), "frame"),
        _box((f, 1.0 - f, 0.0), (1.0 - f, 1.0, 0.8), "frame"),
        _box((f, 0.0, 0.2), (1.0 - f, 1.0 - f, 0.4), "leaf"),
        _box((0.78, 0.45, 0.4), (0.84, 0.5, 1.0), "handle"),
    ]
    return merge(parts)


def tile_asset(segments: int = 6) -> Mesh:
    """A roof tile: a slab curved across x (an arch rising 0.25) and tilted so its lower end (y = 0)
    sits 0.3 higher than its upper end, thickness 0.3 — all inside the unit box."""
    n = int(segments)
    x = np.linspace(0.0, 1.0, n + 1)
    arch = 0.25 * np.sin(np.pi * x)
    pts = []
    for yv, lift in ((0.0, 0.3), (1.0, 0.0)):
        for layer in (0.0, 0.3):  # bottom, top surface
            pts.append(np.stack([x, np.full(n + 1, yv), arch + lift + layer], axis=1))
    pts = np.concatenate(pts)  # blocks: (y0 bottom, y0 top, y1 bottom, y1 top), n + 1 points each
    b0, t0, b1, t1 = (np.arange(n + 1) + k * (n + 1) for k in range(4))
    i = np.arange(n)
    faces = []
    faces += np.stack([t0[i], t0[i + 1], t1[i + 1], t1[i]], 1).tolist()  # top surface (up)
    faces += np.stack([b0[i], b1[i], b1[i + 1], b0[i + 1]], 1).tolist()  # bottom surface (down)
    faces += np.stack([b0[i], b0[i + 1], t0[i + 1], t0[i]], 1).tolist()  # lower end (−y)
    faces += np.stack([b1[i], t1[i], t1[i + 1], b1[i + 1]], 1).tolist()  # upper end (+y)
    faces += [[b0[0], t0[0], t1[0], b1[0]], [b0[n], b1[n], t1[n], t0[n]]]  # sides x = 0, x = 1
    return Mesh.from_faces(pts, faces, symbol="tile")


def beam_asset() -> Mesh:
    """A beam: a box filling the unit box (x across, y along the beam, z its depth)."""
    return _box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), "beam")


@functools.cache
def _procedural(name: str) -> Mesh:
    return {"window": window_asset, "door": door_asset, "tile": tile_asset, "beam": beam_asset}[name]()


def asset_name(name_or_path: str) -> str:
    """The instance name of an asset: the procedural name or the file's stem."""
    if name_or_path in PROCEDURAL:
        return name_or_path
    return os.path.splitext(os.path.basename(name_or_path))[0]


def resolve_path(path: str) -> str | None:
    """An existing file for ``path``: as given (working directory), else inside the shipped presets."""
    from ..presets import PRESETS_DIR

    for cand in (path, os.path.join(PRESETS_DIR, path), os.path.join(PRESETS_DIR, "assets", path)):
        if os.path.isfile(cand):
            return cand
    return None


def normalize_unit_box(mesh: Mesh) -> Mesh:
    """A copy of ``mesh`` scaled and moved so that its bounding box is the unit box (flat axes → 0.5)."""
    out = mesh.copy()
    lo, hi = out.bounds()
    ext = hi - lo
    flat = ext <= 1e-12
    scale = np.where(flat, 1.0, ext)
    out.points = (out.points - lo) / scale
    out.points[:, flat] = 0.5
    return out


def load_asset(name_or_path: str) -> Mesh:
    """The detail model called ``name_or_path``: a procedural asset (``window``, ``door``, ``tile``,
    ``beam``) or an .obj/.ply file fitted into the unit box. Returns a new Mesh.

    Raises ParameterError (a ProcAgeError) for an unknown name, a missing file or an empty model.
    """
    if name_or_path in PROCEDURAL:
        return _procedural(name_or_path).copy()
    ext = os.path.splitext(name_or_path)[1].lower()
    if ext not in (".obj", ".ply"):
        raise ParameterError(f"unknown asset {name_or_path!r}: expected one of {', '.join(PROCEDURAL)} "
                             "or the path of an .obj or .ply file")
    path = resolve_path(name_or_path)
    if path is None:
        raise ParameterError(f"asset file {name_or_path!r} not found (looked in the working directory and "
                             "the presets folder)")
    from ..meshio import read_obj, read_ply

    mesh = read_obj(path) if ext == ".obj" else read_ply(path)
    if mesh.n_faces == 0:
        raise ParameterError(f"asset file {path!r} has no faces")
    return normalize_unit_box(mesh)


@functools.cache
def _file_extent(path: str) -> tuple[float, float, float]:
    from ..meshio import read_obj, read_ply

    mesh = read_obj(path) if path.lower().endswith(".obj") else read_ply(path)
    lo, hi = mesh.bounds()
    return tuple(float(v) for v in hi - lo)


def native_size(name_or_path: str) -> np.ndarray:
    """(3,) float64 the asset's own size (across, up, depth): a procedural asset's :data:`NATIVE_SIZE`, a file's
    bounding box before it is fitted into the unit box. Raises ParameterError like :func:`load_asset`."""
    if name_or_path in PROCEDURAL:
        return np.array(NATIVE_SIZE[name_or_path], np.float64)
    path = resolve_path(name_or_path)
    if path is None:
        raise ParameterError(f"asset file {name_or_path!r} not found (looked in the working directory and "
                             "the presets folder)")
    return np.array(_file_extent(path), np.float64)
