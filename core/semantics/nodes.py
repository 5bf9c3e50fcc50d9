"""The semantics nodes (thesis 4.2 "Semantics Transfer", 5.3.1 "Transfer Support"): ``transfer_support``
and ``material``, and :func:`initial_state`, which runs a pipeline's semantics nodes.

The procedural model knows what is a window, a roof tile or a beam; the grid model does not. Each
semantics node takes the model faces with some symbols and writes a value into one of the four state
layers at the grid points those faces cover:

- ``sbox`` (the thesis' under-estimate box): the face's own bounding rectangle, in the face's frame
  (x along the face, y up its slope, n its normal; for an axis-aligned face that is its world bounding
  box), flat in n;
- ``box`` (the over-estimate box): the same rectangle grown by one ``cell_size`` (at least
  :data:`RING_REACH`) on every side and by :data:`RING_REACH` off the plane — the ring around the face.

What a face covers is weighed by area (:mod:`.cover`): a point takes the share of its cell (its piece of the
grid surface) inside the sbox, and ``fraction`` of the share inside the ring only. A point whose cell lies
inside the faces gets the full value; a strip narrower than a cell (a rafter under 0.2 m cells) gives the
points it crosses the share of their cells it covers, so what it gives per square metre does not depend on
where the lattice falls. A point's cell covers only the surface, so a point on the surface's boundary is
covered whole by the face it lies on. Overlapping faces count once, so the result does not depend on face
order, and ``add`` adds once per point.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..geom.csr import owners
from ..grid import GridModel
from ..mesh import Mesh
from ..node_files import reads_file
from ..schema import Node, NodeSchema, Param, enabled_nodes, register
from ..state import State
from .cover import face_cover
from .materials import LAYER_NAMES, load_material, material_path

MODES = ("set", "max", "min", "add")

RING_REACH = 0.1
"""Reach (m) of a face's ring off its plane, and its least reach in the plane: in the plane one cell on grids
of 0.1 m and coarser, the same 0.1 m on finer grids; off the plane (onto a reveal, the next wall) 0.1 m on any
grid, measured by the share of each point's cell it takes in."""


# ---------------------------------------------------------------------------------------------- weights
def face_boxes(mesh: Mesh, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The frame and bounds of each face, for box tests.

    faces : (S,) int64 face indices. Returns ``(origin (S, 3), axes (S, 3, 3), bounds (S, 2, 2))``:
    ``axes[s]`` rows are the face's x, y, n unit vectors (Mesh.frames), ``bounds[s] = [[xmin, xmax],
    [ymin, ymax]]`` the face's extent in that frame measured from ``origin`` (its first corner), float64.
    """
    faces = np.asarray(faces, dtype=np.int64)
    x, y, n = mesh.frames()
    axes = np.stack([x[faces], y[faces], n[faces]], axis=1)
    sizes = mesh.face_sizes()[faces]
    starts = mesh.face_offsets[faces]
    corner = np.repeat(starts, sizes) + (np.arange(int(sizes.sum())) - np.repeat(np.cumsum(sizes) - sizes, sizes))
    owner = owners(sizes)
    origin = mesh.points[mesh.face_points[starts]]
    local = np.einsum("ckj,cj->ck", axes[owner][:, :2], mesh.points[mesh.face_points[corner]] - origin[owner])
    first = np.cumsum(sizes) - sizes
    lo = np.minimum.reduceat(local, first, axis=0) if len(faces) else np.zeros((0, 2))
    hi = np.maximum.reduceat(local, first, axis=0) if len(faces) else np.zeros((0, 2))
    return origin, axes, np.stack([lo, hi], axis=2)


def transfer_cover(grid: GridModel, mesh: Mesh, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the faces cover of each grid point's cell (:func:`core.semantics.cover.face_cover`).

    Returns ``(points (K,) int64 sorted, share (K,) float64, ring (K,) float64)``: the share of each point's cell
    inside some face's sbox, and the share inside a box only (the ring, reaching :data:`RING_REACH` or one
    cell around the faces and off their planes); ``share + ring <= 1``.
    """
    faces = np.asarray(faces, dtype=np.int64)
    faces = faces[mesh.areas()[faces] > 0]
    if len(faces) == 0 or grid.n == 0:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    origin, axes, bounds = face_boxes(mesh, faces)
    pts, share, reached = face_cover(grid, origin, axes, bounds, max(float(grid.cell_size), RING_REACH),
                                     RING_REACH)
    return pts, share, np.maximum(reached - share, 0.0)


def transfer_weights(grid: GridModel, mesh: Mesh, faces: np.ndarray, fraction: float) -> tuple[np.ndarray,
                                                                                                np.ndarray]:
    """Grid points covered by the boxes of ``faces`` and their weight.

    Returns ``(points (K,) int64 sorted grid point indices, weight (K,) float32)``: ``share + fraction · ring``
    of :func:`transfer_cover` — 1 for a point whose cell lies inside the faces, the share of its cell they
    cover (plus ``fraction`` of the share their ring covers) elsewhere — so what the faces give per square
    metre does not depend on where the lattice falls.
    """
    pts, share, ring = transfer_cover(grid, mesh, faces)
    w = np.minimum(share + float(fraction) * ring, 1.0).astype(np.float32)
    return pts, w


def _apply(layer: np.ndarray, pts: np.ndarray, target: np.ndarray, mode: str, name: str) -> None:
    """Write ``target`` (K,) into ``layer`` at ``pts`` by ``mode``; clip to the layer's range."""
    cur = layer[pts]
    if mode == "set":
        new = target
    elif mode == "max":
        new = np.maximum(cur, target)
    elif mode == "min":
        new = np.minimum(cur, target)
    elif mode == "add":
        new = cur + target
    else:
        raise ParameterError(f"mode = {mode!r}: expected one of {', '.join(MODES)}")
    hi = np.inf if name == "rain" else 1.0
    layer[pts] = np.clip(new, 0.0, hi).astype(np.float32)


def _layer(state: Any, name: str) -> np.ndarray:
    if name not in LAYER_NAMES:
        raise ParameterError(f"layer = {name!r}: expected one of {', '.join(LAYER_NAMES)}")
    return getattr(state, name)


TRANSFER_SCHEMA = NodeSchema(
    "transfer_support", "semantics", "Transfer Support",
    "Write a value into one layer of the grid points covered by the model faces with the given symbols: "
    "the face's box gets the full value, a one-cell ring around it a fraction (thesis 5.3.1).",
    (
        Param("input", "strs", ("window",), "Symbols of the model faces to transfer ('*' = every face)"),
        Param("layer", "enum", "shield", "State layer to write", choices=LAYER_NAMES),
        Param("value", "float", 1.0, "Value written on the faces (shield, support, composite are kept in "
              "[0, 1], rain >= 0)", min=0.0),
        Param("fraction", "float", 0.5, "Share of the value the ring around each face (the over-estimate "
              "box) gets", min=0.0, max=1.0),
        Param("mode", "enum", "set", "How the value meets the layer's current value", choices=MODES),
    ),
)


@register(TRANSFER_SCHEMA)
def transfer_support(grid: GridModel, state: Any, mesh: Mesh, params) -> None:
    """Write ``params.value`` into layer ``params.layer`` of ``state`` (in place) at the grid points
    covered by the faces of ``mesh`` whose symbol is in ``params.input``: ``value`` in the faces' sboxes,
    ``fraction * value`` in the rest of their boxes (module docstring), combined by ``params.mode``.

    state : State (four (N,) float32 layers over the grid points). No face selected: nothing changes.
    """
    layer = _layer(state, params.layer)
    faces = np.flatnonzero(mesh.select(params.input))
    pts, w = transfer_weights(grid, mesh, faces, float(params.fraction))
    if len(pts):
        _apply(layer, pts, w * np.float32(params.value), params.mode, params.layer)


MATERIAL_SCHEMA = NodeSchema(
    "material", "semantics", "Material",
    "Apply a material preset (presets/materials) to the grid points of the model faces with the given "
    "symbols: its shield, support and composite values, with its ring fraction.",
    (
        Param("input", "strs", ("*",), "Symbols of the model faces made of this material ('*' = every face)"),
        Param("preset", "str", "plaster", "Material preset name (" + ", ".join(
            ("plaster", "mudbrick", "stone", "roof_tile", "timber_beam", "window", "door")) + ") or a .toml path"),
    ),
)


@reads_file(MATERIAL_SCHEMA, "preset")
def preset_file(value: str) -> str | None:
    """The material preset file a material node reads (None when there is no such file)."""
    path = material_path(value)
    return path if os.path.isfile(path) else None


@register(MATERIAL_SCHEMA)
def material(grid: GridModel, state: Any, mesh: Mesh, params) -> None:
    """Apply the material ``params.preset`` to the grid points of the faces of ``mesh`` with symbols
    ``params.input`` (:func:`apply_materials`), in place. :func:`initial_state` applies consecutive material
    nodes together, so their order does not matter. Raises ProblemList when the preset cannot be read."""
    cover = material_cover(grid, mesh, params)
    if cover is not None:
        apply_materials(state, [cover])


WEAKER = {"shield": np.minimum, "support": np.minimum}
"""How the weaker of two layer values is taken: less shield or support; more of the other layers (rain,
composite, stain, growth: more water, more damage)."""


def _weaker(name: str):
    return WEAKER.get(name, np.maximum)


def material_cover(grid: GridModel, mesh: Mesh, params) -> tuple | None:
    """``(points (K,) int64, share (K,) float64, ring (K,) float64, fraction, {layer: value})`` of a material node:
    the points its faces' boxes reach, the share of each point's cell its faces cover and the share only its
    ring covers (:func:`transfer_cover`); None when it reaches no point."""
    mat = load_material(params.preset)
    faces = np.flatnonzero(mesh.select(params.input))
    pts, share, ring = transfer_cover(grid, mesh, faces)
    if len(pts) == 0:
        return None
    return pts, share, ring, float(mat.fraction), dict(mat.layers)


FULL = 1.0 - 1e-9
"""A share at least this large covers the whole cell."""


def apply_materials(state: Any, covers: list[tuple]) -> None:
    """Apply material covers (:func:`material_cover`) to ``state`` in place, in an order-free way:

    1. a point whose cell a material covers whole takes its values; a point two materials cover whole takes
       the weaker value of each layer (:data:`WEAKER`); a point the materials cover in part takes the mean
       of their values and its own value, weighed by the shares of its cell (``share`` of each material, the
       rest its own), so a strip narrower than a cell gives its value per square metre at any lattice phase;
    2. each layer then moves toward the weaker of its value ``v`` (after step 1) and the material's ``m`` by
       the material's fraction times the share of the cell its ring covers, ``v + fraction · ring ·
       (weaker(v, m) − v)``; where rings overlap the weakest result holds.

    A material's surroundings share its weakness, never a strength they lack: a strong window leaves the
    plaster around it as it is, a soft patch softens the plaster next to it (thesis 5.3.1's ring)."""
    if not covers:
        return
    names = sorted({name for *_, layers in covers for name in layers})
    for name in names:
        layer = _layer(state, name)
        weaker = _weaker(name)
        claimed = np.full(len(layer), np.nan, np.float32)
        part = np.zeros(len(layer))  # the shares of the cells the materials cover in part, and their values
        mixed = np.zeros(len(layer))
        for pts, share, _, _, layers in covers:
            if name in layers:
                v = np.float32(layers[name])
                full = share >= FULL
                whole = pts[full]
                cur = claimed[whole]
                claimed[whole] = np.where(np.isnan(cur), v, weaker(cur, v))
                part[pts[~full]] += share[~full]
                mixed[pts[~full]] += share[~full] * float(v)
        hit = ~np.isnan(claimed)
        layer[hit] = claimed[hit]
        some = ~hit & (part > 0)
        take = np.minimum(part[some], 1.0)
        layer[some] = (layer[some] * (1.0 - take) + mixed[some] * take / part[some]).astype(np.float32)
        out = layer.copy()
        for pts, _, ring, fraction, layers in covers:
            if name in layers:
                r = ring > 0
                ring_pts = pts[r]
                cur = layer[ring_pts]
                step_ = (fraction * ring[r]).astype(np.float32)
                target = cur + step_ * (weaker(cur, np.float32(layers[name])) - cur)
                out[ring_pts] = weaker(out[ring_pts], target)
        hi = np.inf if name == "rain" else 1.0
        layer[...] = np.clip(out, 0.0, hi).astype(np.float32)


# ---------------------------------------------------------------------------------------------- state
def initial_state(grid: GridModel, model_mesh: Mesh, nodes: list[Node]) -> State:
    """A fresh State over the grid (dry, fully shielded, unsupported, undamaged), then every enabled
    semantics node of ``nodes`` applied in order (nodes of other stages are skipped).

    Consecutive material nodes are applied together (:func:`apply_materials`), so their order does not
    matter. Returns a State of (N,) float32 layers.
    """
    state = State.initial(grid.n)
    covers: list[tuple] = []  # of the current run of material nodes, applied together when it ends
    for node, nt in enabled_nodes(nodes, "semantics"):
        if node.type == "material":
            cover = material_cover(grid, model_mesh, node.params)
            if cover is not None:
                covers.append(cover)
            continue
        apply_materials(state, covers)
        covers = []
        nt.run(grid, state, model_mesh, node.params)
    apply_materials(state, covers)
    return state
