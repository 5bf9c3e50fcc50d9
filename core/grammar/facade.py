"""Facade operations (thesis 5.2.1–5.2.3): Subdivide Scope, Subdivide Facade, Repeat, and Copy.

All splits cut every selected face at once with :func:`core.grammar.split.split` (vectorized; no
loop over faces). A split's sections tile each face exactly: the pieces' areas add up to the face's.
"""

from __future__ import annotations

import numpy as np

from ..budget import max_memory_param
from ..geom.csr import owners
from ..mesh import Mesh
from ..schema import NodeSchema, Param, register
from .budget import check_repeat, check_sections
from .caps import close_split
from .common import (
    NodeInputError,
    ensure_attrs,
    input_param,
    next_facade,
    next_part,
    replace,
    select,
    symbol_param,
    with_mesh,
)
from .scope import facade_scope, part_scope
from .sizes import flat_sections, layout, repeat_counts, repeat_cuts
from .split import split

SECTIONS_DOC = ("Successors (CGA split): a list of {size, symbol}; size in metres, \"'0.5\" a fraction of the scope, "
                "'~1' (or '1r') floating: shares what the others leave, by weight; sizes of zero or less are skipped; "
                "{repeat = [...]} repeats its sections along the room left ({...}*); symbol '' keeps the "
                "predecessor's")
REMAINDER = Param("remainder", "str", "", "Symbol of the part of a scope no section covers (sizes shorter "
                  "than the scope; '' keeps the predecessor's symbol)")
UNDERFLOW = Param("underflow", "enum", "keep", "The part of a scope no section covers: 'keep' it (with the "
                  "remainder symbol: no hole opens) or leave a 'gap' as CityEngine does", choices=("keep", "gap"))
CLOSE = Param("close", "bool", True, "Close every piece of a solid with the faces of its cuts, each piece a "
              "solid of its own (CGA); off keeps only the outer faces (facade bands, no floor slabs)")
SET_FLOOR = Param("set_floor", "bool", False, "Store the section index as the face attribute 'floor' (a story "
                  "split), for conditions of later nodes")
MAX_MEMORY = max_memory_param("cuts whose pieces are")


def _assign(pieces: Mesh, section: np.ndarray, names: list[str]) -> None:
    """Give piece i the symbol ``names[section[i]]`` ('' keeps its own), in place; registers every name."""
    ids = np.array([pieces.symbol_id(n) if n else -1 for n in names], np.int64)
    new = ids[section]
    pieces.symbol = np.where(new >= 0, new, pieces.symbol).astype(np.int32)


def _register(model_mesh: Mesh, names: list[str]) -> None:
    for n in names:
        if n:
            model_mesh.symbol_id(n)


def _unchanged(model, names: list[str]):
    """The model on a copy of its mesh with the symbols ``names`` registered (when no face is selected)."""
    out = model.mesh.copy()
    _register(out, names)
    return with_mesh(model, out)


def _replaced(model, faces: np.ndarray, pieces: Mesh):
    """The model with ``faces`` (S,) int64 replaced by ``pieces``."""
    remove = np.zeros(model.mesh.n_faces, bool)
    remove[faces] = True
    return replace(model, remove, pieces)


def split_sections(model, faces: np.ndarray, direction: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                   sections, remainder: str, set_floor: bool, max_memory: float = 0.0, underflow: str = "keep",
                   close: bool = False):
    """Split each face between ``lo`` and ``hi`` along ``direction`` into the given sections (CGA semantics:
    :func:`core.grammar.sizes.layout`; pieces of length 0 are not created).

    faces : (S,) int64; direction : (S, 3) float64 unit; lo, hi : (S,) float64 scope bounds per face.
    ``underflow`` "gap" drops the uncovered remainder instead of giving it the ``remainder`` symbol; ``close``
    (3D splits) closes every piece with the faces of its cuts and makes it a part of its own
    (:func:`core.grammar.caps.close_split`).
    Returns the new model. Raises NodeInputError (key ``sections``) when the pieces would need more memory
    than ``max_memory`` (GiB, 0 = the default budget) allows.
    """
    mesh = model.mesh
    flat = flat_sections(sections)
    names = [s.symbol for s in flat] + [remainder]
    if len(faces) == 0:
        return _unchanged(model, names)
    extent = hi - lo
    check_sections(extent, sections, max_memory)
    offsets, cuts, labels = layout(sections, extent)
    owner = owners(np.diff(offsets))
    pieces, parent, section = split(mesh, faces, direction, offsets, lo[owner] + cuts)
    ensure_attrs(pieces)
    label = labels[offsets[parent] + parent + section]
    rest = label == len(flat)
    if underflow == "gap" and rest.any():
        pieces = pieces.subset(~rest)
        label, section, parent, rest = label[~rest], section[~rest], parent[~rest], rest[~rest]
    _assign(pieces, label, names)
    if set_floor:
        pieces.attrs["floor"] = np.where(~rest, section, pieces.attrs["floor"]).astype(np.int64)
    if close:
        pieces = close_split(pieces, parent, section, mesh.attrs["part"][faces], direction, offsets,
                             lo[owner] + cuts, lo, hi, next_part(mesh))
    return _replaced(model, faces, pieces)


# ---------------------------------------------------------------------------------------------- nodes
SUBDIVIDE_SCOPE = NodeSchema(
    "subdivide_scope", "facade", "Subdivide Scope",
    "Split the solid of each part (its faces of the input symbols) along a world axis into sections "
    "(thesis 5.2.1, CGA split on a 3D scope): e.g. a building into stories.",
    (
        input_param("building", "solids"),
        Param("axis", "enum", "Z", "World axis of the split (Z up)", choices=("X", "Y", "Z")),
        Param("sections", "sections", ({"size": "1r", "symbol": ""},), SECTIONS_DOC),
        REMAINDER,
        UNDERFLOW,
        CLOSE,
        SET_FLOOR,
        MAX_MEMORY,
    ),
)


@register(SUBDIVIDE_SCOPE)
def subdivide_scope(model, params, ctx):
    """Split the selected faces by world-axis planes; each part's scope is the bounding box of its
    selected faces. Faces perpendicular to the axis go whole into the section that holds them."""
    mask = select(model.mesh, params.input)
    faces = np.flatnonzero(mask)
    d, lo, hi = part_scope(model.mesh, faces, params.axis)
    return split_sections(model, faces, d, lo, hi, params.sections, params.remainder, params.set_floor,
                          params.max_memory, params.underflow, params.close)


SUBDIVIDE_FACADE = NodeSchema(
    "subdivide_facade", "facade", "Subdivide Facade",
    "Split each facade in its own frame (x along the facade, y up its slope) into sections (thesis 5.2.2); "
    "sloped roofs split like walls.",
    (
        input_param("wall", "facades"),
        Param("axis", "enum", "X", "Facade axis: X along the facade (left to right seen from outside), Y up it",
              choices=("X", "Y")),
        Param("sections", "sections", ({"size": "1r", "symbol": ""},), SECTIONS_DOC),
        REMAINDER,
        UNDERFLOW,
        SET_FLOOR,
        MAX_MEMORY,
    ),
)


@register(SUBDIVIDE_FACADE)
def subdivide_facade(model, params, ctx):
    """Split every selected face along its own frame axis; the scope is the face's extent on that axis."""
    mask = select(model.mesh, params.input)
    faces = np.flatnonzero(mask)
    d, lo, hi = facade_scope(model.mesh, faces, params.axis)
    return split_sections(model, faces, d, lo, hi, params.sections, params.remainder, params.set_floor,
                          params.max_memory, params.underflow)


REPEAT = NodeSchema(
    "repeat", "facade", "Repeat",
    "Cut each facade (or each part's solid) into equal chunks along an axis (thesis 5.2.3, figure 2.5): "
    "chunks of a fixed size with the last one taking the remainder, a floating size ('~2': the count that "
    "fits best, stretched), or a fixed count.",
    (
        input_param("wall", "facades"),
        Param("axis", "enum", "X", "Axis: X/Y in the facade's frame, or a world axis X/Y/Z with space 'world'",
              choices=("X", "Y", "Z")),
        Param("space", "enum", "facade", "'facade': each face's own frame; 'world': each part's solid on world "
              "axes (like Subdivide Scope)", choices=("facade", "world")),
        Param("size", "size", 1.0, "Chunk size in metres; '~2' (or '2r') is a floating size that stretches", unit="m"),
        Param("count", "int", 0, "Number of equal chunks (0: use size)", min=0, max=100000),
        symbol_param("", "every chunk"),
        Param("close", "bool", True, "With space 'world': close every chunk of a solid with the faces of its cuts, "
              "each a solid of its own (CGA)"),
        SET_FLOOR,
        MAX_MEMORY,
    ),
)


@register(REPEAT)
def repeat(model, params, ctx):
    """Repeat split of every selected face (vectorized: per-face chunk counts become CSR cuts)."""
    mesh = model.mesh
    if params.space == "facade" and params.axis == "Z":
        raise NodeInputError("axis", "Z", "X or Y for a facade repeat (Z needs space = 'world')")
    faces = np.flatnonzero(select(mesh, params.input))
    if params.space == "facade":
        d, lo, hi = facade_scope(mesh, faces, params.axis)
    else:
        d, lo, hi = part_scope(mesh, faces, params.axis)
    if len(faces) == 0:
        return _unchanged(model, [params.symbol])
    extent = hi - lo
    n, step = repeat_counts(extent, params.size, params.count, max_pieces=None)
    check_repeat(extent, n, params)
    offsets, cuts = repeat_cuts(extent, n, step)
    owner = owners(np.diff(offsets))
    pieces, parent, section = split(mesh, faces, d, offsets, lo[owner] + cuts)
    ensure_attrs(pieces)
    if params.symbol:
        pieces.symbol[:] = pieces.symbol_id(params.symbol)
    if params.set_floor:
        pieces.attrs["floor"] = section.astype(np.int64)
    if params.space == "world" and params.close:
        pieces = close_split(pieces, parent, section, mesh.attrs["part"][faces], d, offsets, lo[owner] + cuts,
                             lo, hi, next_part(mesh))
    return _replaced(model, faces, pieces)


COPY = NodeSchema(
    "copy", "facade", "Copy Faces",
    "Duplicate faces under a new symbol, optionally moved along their normal and flipped (e.g. the "
    "underside of a roof, where beams are inserted). Copies belong to no solid (part −1).",
    (
        input_param("roof", "faces"),
        Param("symbol", "str", "copy", "Symbol of the copies"),
        Param("offset", "float", 0.0, "Distance to move the copies along the face normal (negative: inward)",
              min=-100.0, max=100.0, unit="m"),
        Param("flip", "bool", False, "Reverse the copies' orientation (their normal points the other way)"),
    ),
)


@register(COPY)
def copy_faces(model, params, ctx):
    """Append moved (and optionally flipped) copies of the selected faces with a fresh facade id each."""
    if not params.symbol:
        raise NodeInputError("symbol", params.symbol, "a symbol name for the copies")
    mesh = model.mesh
    mask = select(mesh, params.input)
    sub = mesh.subset(mask)
    # every copy gets its own corners, moved along its own normal (copies stay parallel to their faces)
    corner_pts = sub.points[sub.face_points] + params.offset * np.repeat(sub.normals(), sub.face_sizes(), axis=0)
    sub = Mesh(corner_pts, sub.face_offsets, np.arange(len(sub.face_points), dtype=np.int64), sub.symbol,
               list(sub.symbols), sub.facade, dict(sub.attrs))
    if params.flip:
        sub = sub.flipped()
    ensure_attrs(sub)
    sub.symbol[:] = sub.symbol_id(params.symbol)
    sub.attrs["part"][:] = -1
    sub.attrs["slot"][:] = 0
    sub.facade = next_facade(mesh) + np.arange(sub.n_faces, dtype=np.int64)
    if sub.n_faces == 0:
        out = mesh.copy()
        out.symbol_id(params.symbol)
        return with_mesh(model, out)
    return replace(model, None, sub)
