"""Shared helpers of the grammar nodes: selections, solids, face replacement that keeps inserts valid.

Every grammar node treats its input model as read-only and returns a new :class:`ProceduralModel`.
Faces consumed by an insert (``attrs["slot"] == 1``) are terminal: selections never return them.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from ..errors import GeometryError
from ..geom.csr import offsets_of, row_gather
from ..mesh import Mesh, merge
from ..schema import Param
from .model import Inserts, ProceduralModel

FACE_ATTRS = {"part": np.int64, "floor": np.int64, "slot": np.int8, "heading": np.float64, "spin": np.float64}
"""Per-face attributes every grammar mesh carries, with their dtypes (-1 = unknown for part/floor). ``heading``
(degrees) is the turn about Z of the scope frame of the shape a face belongs to (CGA's scope: x along the lot's
first edge; a rotated solid turns it), which the component split labels in. ``spin`` (degrees) turns a face's own
frame about its normal from the facade frame (0: x horizontal along the face; a component split with ``scope =
"edge"`` sets it so x runs along the face's first edge, CGA's component scope)."""

FILL = {"slot": 0, "heading": 0.0, "spin": 0.0}
"""The value a missing attribute starts with (-1 for the others)."""

UP = np.array([0.0, 0.0, 1.0])


class NodeInputError(GeometryError):
    """A node cannot run with one of its parameter values on the current model.

    ``key`` names the parameter, ``value`` the offending value and ``expected`` what would work;
    :func:`core.grammar.build.build` turns it into a Problem naming the node (``nodes[i].key``).
    """

    def __init__(self, key: str, value: object, expected: str) -> None:
        self.key = key
        self.value = value
        self.expected = expected
        super().__init__(f"{key} = {value!r}: expected {expected}")


# ---------------------------------------------------------------------------------------------- params
def input_param(default: Sequence[str] | str = ("*",), what: str = "faces") -> Param:
    """The ``input`` parameter of a node: the predecessor symbols ("*" = every face)."""
    d = (default,) if isinstance(default, str) else tuple(default)
    return Param("input", "strs", d, f"Symbols of the {what} to work on (the predecessor; '*' = all)")


def symbol_param(default: str = "", what: str = "the result") -> Param:
    """The output ``symbol`` parameter ("" keeps the predecessor's symbol)."""
    return Param("symbol", "str", default, f"Symbol of {what} ('' keeps the predecessor's symbol)")


# ---------------------------------------------------------------------------------------------- selection
def select(mesh: Mesh, names: Iterable[str], key: str = "input") -> np.ndarray:
    """(F,) bool mask of the non-slot faces whose symbol is in ``names``.

    A name that is not in the model's symbol table (no earlier node made or mentioned it) raises
    :class:`NodeInputError` naming ``key`` — a misspelt symbol is an error, not an empty selection.
    """
    names = [names] if isinstance(names, str) else list(names)
    for n in names:
        if n != "*" and n not in mesh.symbols:
            known = ", ".join(repr(s) for s in mesh.symbols if s) or "none yet"
            raise NodeInputError(key, n, f"a symbol of the model (known: {known})")
    mask = mesh.select(names)
    slot = mesh.attrs.get("slot")
    if slot is not None:
        mask &= slot == 0
    return mask


def ensure_attrs(mesh: Mesh) -> Mesh:
    """Add the standard per-face attributes (``FACE_ATTRS``) when missing (in place); returns ``mesh``."""
    for k, dt in FACE_ATTRS.items():
        if k not in mesh.attrs:
            mesh.attrs[k] = np.full(mesh.n_faces, FILL.get(k, -1), dtype=dt)
        elif mesh.attrs[k].dtype != dt:
            mesh.attrs[k] = mesh.attrs[k].astype(dt)
    return mesh


def next_part(mesh: Mesh) -> int:
    """The smallest part id larger than every part id in ``mesh``."""
    part = mesh.attrs.get("part")
    return int(part.max()) + 1 if part is not None and len(part) and part.max() >= 0 else 0


def next_facade(mesh: Mesh) -> int:
    """The smallest facade id larger than every facade id in ``mesh``."""
    return int(mesh.facade.max()) + 1 if mesh.n_faces and mesh.facade.max() >= 0 else 0


def solid(points: np.ndarray, faces: Sequence[Sequence[int]], symbol: str, part: int) -> Mesh:
    """A closed solid as a Mesh: every face gets ``symbol`` and ``attrs["part"] = part``.

    points : (P, 3) float64; faces : lists of point indices, counter-clockwise seen from outside.
    """
    m = Mesh.from_faces(np.asarray(points, np.float64), faces, symbol=symbol)
    ensure_attrs(m)
    m.attrs["part"][:] = part
    return m


def face_arrays(points: np.ndarray, sizes: np.ndarray, corners: np.ndarray, symbol: str, part: np.ndarray | int,
                facade: np.ndarray | int = -1) -> Mesh:
    """A Mesh from CSR arrays: sizes (F,) int corner counts, corners (C,) int64 point indices."""
    sizes = np.asarray(sizes, np.int64)
    offsets = offsets_of(sizes)
    n = len(sizes)
    m = Mesh(np.asarray(points, np.float64).reshape(-1, 3), offsets, np.asarray(corners, np.int64),
             np.zeros(n, np.int32), [symbol], np.broadcast_to(np.asarray(facade, np.int64), (n,)).copy(), {})
    ensure_attrs(m)
    m.attrs["part"][:] = part
    return m


# ---------------------------------------------------------------------------------------------- replacement
def replace(model: ProceduralModel, remove: np.ndarray | None, pieces: Mesh | None) -> ProceduralModel:
    """A new model: the faces where ``remove`` (F,) bool is true are dropped, ``pieces`` appended.

    Kept faces keep their order (then the pieces follow); insert slots are renumbered, and instances
    whose slot face was removed are dropped. Symbol ids of kept faces stay valid (``merge`` keeps the
    first mesh's symbol table in order).
    """
    mesh = model.mesh
    remove = np.zeros(mesh.n_faces, bool) if remove is None else np.asarray(remove, bool)
    keep = ~remove
    parts = [mesh.subset(keep) if remove.any() else mesh.copy()]
    if pieces is not None and pieces.n_faces:
        parts.append(ensure_attrs(pieces))
    out = ensure_attrs(merge(parts) if len(parts) > 1 else parts[0])
    ins = model.inserts
    if ins.n and remove.any():
        new_index = np.cumsum(keep) - 1
        alive = keep[ins.slot]
        ins = ins.subset(alive)
        ins.slot = new_index[ins.slot]
    return ProceduralModel(out, ins, dict(model.assets))


def with_mesh(model: ProceduralModel, mesh: Mesh) -> ProceduralModel:
    """A new model with the same faces (same order) but another mesh (symbols or attributes changed)."""
    return ProceduralModel(ensure_attrs(mesh), model.inserts, dict(model.assets))


def add_inserts(model: ProceduralModel, mesh: Mesh, new: Inserts) -> ProceduralModel:
    """A new model with ``mesh`` (same faces as ``model.mesh``) and ``new`` instances appended."""
    old = model.inserts
    names = list(old.names)
    remap = np.zeros(len(new.names), np.int32)
    for i, n in enumerate(new.names):  # a handful of asset names
        if n not in names:
            names.append(n)
        remap[i] = names.index(n)
    asset = remap[new.asset] if new.n else np.zeros(0, np.int32)
    trim = None
    if old.trim is not None or new.trim is not None:
        k = max(t.shape[1] for t in (old.trim, new.trim) if t is not None)
        trim = np.concatenate([_pad_trim(old.trim, old.n, k), _pad_trim(new.trim, new.n, k)])
    ins = Inserts(np.concatenate([old.asset, asset]).astype(np.int32), names,
                  np.concatenate([old.transform, new.transform]), np.concatenate([old.slot, new.slot]),
                  np.concatenate([old.symbol, new.symbol]).astype(np.int32), trim)
    return ProceduralModel(ensure_attrs(mesh), ins, dict(model.assets))


def _pad_trim(trim: np.ndarray | None, n: int, k: int) -> np.ndarray:
    """(n, k, 4) trim planes: ``trim`` (n, j, 4) or None padded with planes keeping everything."""
    out = np.zeros((n, k, 4))
    out[:, :, 3] = 1.0
    if trim is not None:
        out[:, :trim.shape[1]] = trim
    return out


def part_groups(part: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dense group index per face from part ids: ``(group (S,) int64, unique parts (G,) int64)``."""
    uniq, group = np.unique(part, return_inverse=True)
    return group.reshape(-1).astype(np.int64), uniq


def face_minmax(values: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-face min and max of a per-corner array: values (C,) float64, offsets (S + 1,) → two (S,) arrays."""
    if len(offsets) <= 1:
        return np.zeros(0), np.zeros(0)
    return np.minimum.reduceat(values, offsets[:-1]), np.maximum.reduceat(values, offsets[:-1])


def corner_offsets(mesh: Mesh, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Corners of the selected faces ``faces`` (S,) int: ``(corner index (C',) int64, CSR offsets (S + 1,) int64)``
    (:func:`core.geom.csr.row_gather` over the face offsets)."""
    return row_gather(mesh.face_offsets, faces)
