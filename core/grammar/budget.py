"""Memory budgets of the grammar: the pieces a split or repeat cuts and the faces inserts realize, counted and
priced (:mod:`core.budget`) before a node allocates them, refused with the estimate and a size that fits.

Each check raises :class:`~core.grammar.common.NodeInputError` naming the parameter to change (``size``,
``count``, ``sections``, ``asset``), which :func:`core.grammar.build.build` reports with the node's index and
type (``nodes[i].size = …``, a user error).
"""

from __future__ import annotations

import numpy as np

from ..budget import REALIZED_BYTES_PER_FACE, SPLIT_BYTES_PER_PIECE, gib, memory_limit
from ..schema import Size
from .common import NodeInputError
from .model import ProceduralModel
from .sizes import MAX_CHUNKS, layout_pieces, repeat_counts


def _over(pieces: int, per: int, limit: int, what: str = "pieces") -> str:
    """The text of an estimate over its budget."""
    return (f"about {pieces:,} {what} need about {gib(pieces * per)}, over the memory budget of {gib(limit)} "
            f"(max_memory)")


def fitting_repeat_size(extent: np.ndarray, size: Size, allowed: int) -> Size | None:
    """The smallest size (three significant digits, rounded up) of the kind of ``size`` whose repeat of the
    scopes ``extent`` (S,) float64 cuts at most ``allowed`` pieces; None when the S scopes alone are more."""
    extent = np.asarray(extent, np.float64)
    if allowed < len(extent):
        return None
    total = int(repeat_counts(extent, size, max_pieces=None)[0].sum())
    v = float(size.value) * max(total / max(allowed - len(extent) + 1, 1), 1.0)
    step = 10.0 ** (np.floor(np.log10(v)) - 2)
    v = float(np.ceil(v / step) * step)
    while int(repeat_counts(extent, Size(v, size.relative, size.fraction), max_pieces=None)[0].sum()) > allowed:
        v = float(np.ceil(v * 1.01 / step) * step)
    return Size(v, size.relative, size.fraction)


def check_repeat(extent: np.ndarray, n: np.ndarray, params) -> None:
    """Refuse a repeat whose ``n`` (S,) int64 chunks of the scopes ``extent`` (S,) float64 are more than
    :data:`~core.grammar.sizes.MAX_CHUNKS` or need more bytes than ``params.max_memory`` allows."""
    pieces = int(n.sum()) if len(n) else 0
    limit = memory_limit(params.max_memory)
    allowed = min(MAX_CHUNKS, limit // SPLIT_BYTES_PER_PIECE)
    if pieces <= allowed:
        return
    over = (_over(pieces, SPLIT_BYTES_PER_PIECE, limit) if pieces * SPLIT_BYTES_PER_PIECE > limit
            else f"{pieces:,} pieces are more than the {MAX_CHUNKS:,} one repeat may cut")
    s = len(extent)
    if params.count > 0:
        fit = allowed // s
        hint = (f"a count of at most {fit:,} would fit ({s:,} faces selected)" if fit
                else f"no count fits: the {s:,} faces selected are more than {allowed:,} pieces")
        raise NodeInputError("count", params.count, f"a count whose pieces fit: {over}; {hint}")
    fit = fitting_repeat_size(extent, params.size, allowed)
    hint = (f"a size of {fit} m or more would fit" if fit is not None and not fit.relative else
            f"a size of '{fit}' or more would fit" if fit is not None
            else f"no size fits: the {s:,} faces selected are more than {allowed:,} pieces")
    raise NodeInputError("size", str(params.size), f"a size whose pieces fit: {over}; {hint}")


def section_pieces(extent: np.ndarray, sizes: list[Size]) -> int:
    """Pieces a split into ``sizes`` makes of the scopes ``extent`` (S,) float64 at most, counted without the (S, k)
    table of lengths: every section that starts inside each scope plus its remainder (a floating section takes
    room only when there is some; sizes of zero or less make nothing)."""
    extent = np.asarray(extent, np.float64)
    fixed = np.array([0.0 if sz.relative or sz.value <= 0 else float(sz.value) for sz in sizes])
    frac = np.array([sz.fraction for sz in sizes], bool)
    live = np.array([sz.value > 0 for sz in sizes], bool)
    rel = np.array([sz.relative for sz in sizes], bool)
    if (live & rel).any():
        return len(extent) * int(live.sum())
    if (live & frac).any():
        return len(extent) * (int(live.sum()) + 1)
    ends = np.cumsum(fixed)
    starts = np.concatenate([[0.0], ends[:-1]])
    starts = starts[live]
    inside = np.searchsorted(starts, extent, side="left")
    return int(inside.sum() + (ends[-1] < extent).sum()) if len(ends) else len(extent)


def check_sections(extent: np.ndarray, sections, max_memory: float) -> None:
    """Refuse a split of the scopes ``extent`` (S,) float64 into ``sections`` whose pieces need more bytes than
    ``max_memory`` (GiB, 0 = the default budget) allows."""
    sizes = [s.size for s in sections if not s.repeat]
    pieces = (layout_pieces(sections, extent) if any(s.repeat for s in sections)
              else section_pieces(extent, sizes))
    limit = memory_limit(max_memory)
    if pieces * SPLIT_BYTES_PER_PIECE <= limit:
        return
    s = len(extent)
    per = limit // SPLIT_BYTES_PER_PIECE // max(s, 1)
    hint = (f"at most {per:,} pieces per face would fit ({s:,} faces selected)" if per
            else f"no split fits: the {s:,} faces selected are more than {limit // SPLIT_BYTES_PER_PIECE:,} pieces")
    raise NodeInputError("sections", [str(sz) for sz in sizes],
                         f"sections whose pieces fit: {_over(pieces, SPLIT_BYTES_PER_PIECE, limit)}; {hint}")


def realized_faces(model: ProceduralModel) -> int:
    """Faces of ``model.realize()``: the non-slot faces plus every instance's asset faces (counted, not built; a
    trimmed instance counts its asset's triangles, the pieces its cuts add along the trim planes left out)."""
    ins = model.inserts
    faces = int((~model.slot_mask()).sum())
    if ins.n:
        per = np.array([model.assets[n].n_faces if n in model.assets else 0 for n in ins.names], np.int64)
        tri = np.array([int((model.assets[n].face_sizes() - 2).sum()) if n in model.assets else 0
                        for n in ins.names], np.int64)
        faces += int(np.where(ins.trimmed(), tri[ins.asset], per[ins.asset]).sum())
    return faces


def check_insert(model: ProceduralModel, slots: int, asset, params) -> None:
    """Refuse an insert of ``asset`` (its Mesh) into ``slots`` more faces of ``model`` (the model
    before it; its slot faces stop being realized) when the realized model would need more bytes than
    ``params.max_memory`` allows."""
    before = realized_faces(model)
    faces = before - slots + slots * asset.n_faces
    limit = memory_limit(params.max_memory)
    if faces * REALIZED_BYTES_PER_FACE <= limit:
        return
    room = limit // REALIZED_BYTES_PER_FACE - before
    fit = room // max(asset.n_faces - 1, 1) if room > 0 else 0
    hint = (f"at most {fit:,} instances of it would fit, or an asset of at most "
            f"{max(room // max(slots, 1) + 1, 0):,} faces" if fit else
            f"nothing more fits: the model before it realizes {before:,} faces")
    raise NodeInputError("asset", params.asset,
                         f"an asset whose {slots:,} instances fit: each has {asset.n_faces:,} faces and "
                         f"{_over(faces, REALIZED_BYTES_PER_FACE, limit, 'realized faces')}; {hint}")
