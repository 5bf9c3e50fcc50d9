"""Memory budget of the aged model: its bytes estimated for the chosen resolutions before a frame is aged.

Deepening and peeling cut their faces into lattice pieces of side ``resolution`` (``refine``), and everything
an aged frame holds — the working mesh, the plan's kept results, the shell for display — grows with those
pieces. :func:`check_aging_budget` counts them with the grid's lattice estimate (the same families cut both)
and prices them per piece (:mod:`core.budget`), on top of the realized model; a node whose running total
exceeds its ``max_memory`` is refused with the estimate and a resolution that fits, before anything is
allocated. A plan remembers the nodes it was checked for, so the frames after the first pay nothing.
"""

from __future__ import annotations

import weakref

import numpy as np

from ..budget import (
    AGED_BYTES_PER_FACE,
    DEEPENING_BYTES_PER_PIECE,
    PEELING_BYTES_PER_PIECE,
    gib,
    memory_limit,
)
from ..errors import BudgetError
from ..geom.csr import next_in_row
from ..grammar.budget import realized_faces
from ..grammar.model import ProceduralModel
from ..grid import GridModel, estimate_points, fitting_cell_size
from ..mesh import Mesh
from ..schema import Node, enabled_nodes
from .refine import AUTO_CELLS
from .select import select_faces

BYTES_PER_PIECE = {"deepening": DEEPENING_BYTES_PER_PIECE, "peeling": PEELING_BYTES_PER_PIECE}
"""Peak bytes per refined piece of the aging nodes that cut faces by a ``resolution``."""

MAX_RESOLUTION = 100.0
"""The largest resolution the nodes take (m); a fit above it is no fit."""

_CHECKED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # AgingPlan -> key of the nodes it passed


def _longest_edges(mesh: Mesh) -> np.ndarray:
    """(F,) float64 longest edge of every face of ``mesh``."""
    if mesh.n_faces == 0:
        return np.zeros(0)
    p = mesh.points[mesh.face_points]
    edge = np.linalg.norm(p[next_in_row(mesh.face_offsets)] - p, axis=1)
    return np.maximum.reduceat(edge, mesh.face_offsets[:-1])


def refined_pieces(model: ProceduralModel, grid: GridModel, params) -> tuple[int, Mesh, float]:
    """``(pieces, selected faces, resolution)``: about how many faces a node with ``params.input`` and
    ``params.resolution`` ages in place of the model's faces it selects (slot faces left out), the Mesh of those
    faces and the resolution in metres (automatic: only the faces longer than it are cut, the others count
    one each)."""
    mesh = model.mesh
    sub = mesh.subset(select_faces(mesh, params.input) & ~model.slot_mask())
    auto = params.resolution <= 0
    r = float(params.resolution) if not auto else AUTO_CELLS * float(grid.cell_size)
    if sub.n_faces == 0:
        return 0, sub, r
    if not auto:
        return estimate_points(sub, r), sub, r
    long = _longest_edges(sub) > r
    cut = sub.subset(long) if long.any() else None
    return (estimate_points(cut, r) if cut is not None else 0) + int((~long).sum()), sub, r


def _key(nodes: list[Node]) -> tuple:
    return tuple((n.type, repr(n.params)) for n, _ in enabled_nodes(nodes, "aging"))


def check_aging_budget(model: ProceduralModel, grid: GridModel, nodes: list[Node], plan=None) -> None:
    """Refuse to age ``model`` on ``grid`` with the aging nodes among ``nodes`` when the aged model's estimated
    bytes exceed a node's ``max_memory`` (GiB, 0 = the default budget).

    The estimate starts from the realized model (:data:`~core.budget.AGED_BYTES_PER_FACE` per face) and adds,
    node by node in pipeline order, the refined pieces of every deepening and peeling (:func:`refined_pieces`
    times :data:`BYTES_PER_PIECE`); each such node is checked against its own limit with the nodes before it.
    ``plan`` (an AgingPlan) remembers the nodes it passed: the next frames with the same nodes cost nothing.

    Raises BudgetError naming the node, its resolution, the estimate, the budget and a resolution that fits
    (or that none does: the nodes before it already need the budget).
    """
    key = _key(nodes)
    if plan is not None and _CHECKED.get(plan) == key:
        return
    total = realized_faces(model) * AGED_BYTES_PER_FACE
    for node, _ in enabled_nodes(nodes, "aging"):
        per = BYTES_PER_PIECE.get(node.type)
        if per is None:
            continue
        pieces, sub, r = refined_pieces(model, grid, node.params)
        limit = memory_limit(getattr(node.params, "max_memory", 0.0))
        if total + pieces * per > limit:
            allowed = (limit - total) // per
            fit = fitting_cell_size(sub, int(allowed)) if allowed > 0 else float("inf")
            res = f"{r:g} m" + (f" (automatic: {AUTO_CELLS:g} grid cells)" if node.params.resolution <= 0 else "")
            hint = (f"a resolution of {fit:g} m or more would fit" if fit <= MAX_RESOLUTION else
                    f"no resolution fits: the aged model needs about {gib(total)} before this node")
            raise BudgetError(f"{node.type}: resolution {res}: the aged model is estimated at about {pieces:,} "
                              f"pieces of the {sub.n_faces:,} faces it selects and {gib(total + pieces * per)} "
                              f"in all, over the memory budget of {gib(limit)} (max_memory); {hint}")
        total += pieces * per
    if plan is not None:
        _CHECKED[plan] = key
