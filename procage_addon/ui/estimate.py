"""The Grid panel's estimate: the points and memory the first grid node would cost, before it is built."""

from __future__ import annotations

from typing import Any

import bpy

from ...core.errors import ProcAgeError
from ...core.state import LAYERS
from . import props

STATE_BYTES_PER_POINT = 4 * len(LAYERS)  # every float32 layer of a cached frame
GRID_BYTES_PER_POINT = 120  # position + normal (float64), symbol, facade, CSR adjacency (~6 neighbours)
_estimates: dict[tuple, int | str] = {}


def forget() -> None:
    """Drop the kept estimates (on unregister)."""
    _estimates.clear()


def grid_estimate(obj: bpy.types.Object, cell_size: float, symbols: tuple[str, ...] = ("*",)) -> int | str:
    """Grid points the building's faces of ``symbols`` would get at ``cell_size`` (cached per model, cell size
    and symbols), or why not."""
    from ..ops import models

    try:
        model = models.model_of(obj)
    except ProcAgeError as exc:
        return str(exc).splitlines()[0]
    key = (obj.name, id(model), float(cell_size), tuple(symbols))
    hit = _estimates.get(key)
    if hit is None:
        try:
            from ...core.grid import estimate_points

            mesh = model.mesh  # the grid cuts the facade faces; inserts are instances on them, never gridded
            if "*" not in symbols:
                mesh = mesh.subset(mesh.select(symbols))
            hit = int(estimate_points(mesh, float(cell_size)))
        except (ProcAgeError, ImportError, ValueError) as exc:
            hit = str(exc).splitlines()[0]
        if len(_estimates) > 64:
            _estimates.clear()
        _estimates[key] = hit
    return hit


def grid_settings(obj: bpy.types.Object) -> tuple[float, tuple[str, ...]] | None:
    """Cell size and input symbols of the first enabled grid node."""
    for node in obj.procage.nodes:
        if node.enabled and props.stage_of(node.type) == "grid":
            group = props.node_params(node)
            if hasattr(group, "cell_size"):
                symbols = tuple(t.strip() for t in getattr(group, "input", "*").split(",") if t.strip())
                return float(group.cell_size), symbols or ("*",)
    return None


def draw_grid_estimate(layout: Any, context: Any, obj: bpy.types.Object) -> None:
    """The point count and memory the first grid node would cost, and the grid object's name."""
    settings = grid_settings(obj)
    box = layout.box()
    if settings is None:
        box.label(text="Add a grid node to choose the cell size", icon="INFO")
    else:
        cell, symbols = settings
        est = grid_estimate(obj, cell, symbols)
        if isinstance(est, int):
            box.label(text=f"≈ {est:,} points at {cell:g} m", icon="MESH_GRID")
            box.label(text=f"grid ≈ {est * GRID_BYTES_PER_POINT / 2**20:.1f} MB, "
                           f"{est * STATE_BYTES_PER_POINT / 2**20:.1f} MB per cached frame")
        else:
            box.label(text=est, icon="ERROR")
    st = obj.procage
    if st.grid:
        box.label(text=f"grid object: {st.grid}", icon="OBJECT_DATA")
