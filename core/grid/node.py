"""The Subdivide Grid node (thesis 5.3.1): the selected faces cut by a world lattice and welded into a
:class:`~core.grid.model.GridModel`."""

from __future__ import annotations

import numpy as np

from ..budget import GRID_BYTES_PER_POINT, gib, memory_limit
from ..errors import BudgetError, GeometryError, ParameterError
from ..mesh import Mesh
from ..schema import NodeSchema, Param, register
from .convex import split_convex
from .estimate import estimate_points, fitting_cell_size
from .lattice import _lattice_cells, _repair_t_junctions
from .model import GridModel, _grid_model
from .weld import WELD_REL, weld_mesh

GRID_SCHEMA = NodeSchema(
    "subdivide_grid", "grid", "Subdivide Grid",
    "Cut the building surface by a world lattice into uniform cells welded across facades: the grid "
    "points that carry the simulation's layers (thesis 5.3.1).",
    (
        Param("input", "strs", ("*",), "Symbols of the faces to grid ('*' = every face)"),
        Param("cell_size", "float", 0.1, "Spacing of the world lattice that cuts the surface", min=0.001,
              unit="m"),
        Param("max_points", "int", 5_000_000, "Refuse grids estimated to have more points than this", min=1),
        Param("max_memory", "float", 0.0, "Refuse grids whose build is estimated to need more memory than "
              "this, in GiB (0 = half of this machine's memory)", min=0.0, max=1e6),
    ),
)


@register(GRID_SCHEMA)
def subdivide_grid(mesh: Mesh, params) -> GridModel:
    """Cut the faces of ``mesh`` whose symbol is in ``params.input`` by the world lattice of spacing
    ``params.cell_size`` and weld them into a :class:`GridModel`.

    Faces are cut along X, then Y, then Z, each by the families :func:`cut_families` gives it (thesis
    5.3.1 with Z up: Z cuts vertical faces only). Non-convex faces are split into convex pieces first.
    Points within ``WELD_REL * cell_size`` are one point (across facades too), and points of one face
    lying on another face's edge are inserted into it, so the grid mesh is conforming.
    ``GridModel.mesh`` keeps the cells (per-face symbol, facade and attrs of their source face, plus
    ``attrs["source_face"]``, the index of the source face in ``mesh``).

    Raises BudgetError when :func:`estimate_points` exceeds ``params.max_points`` or the build's estimated
    bytes exceed ``params.max_memory`` (nothing is allocated),
    GeometryError when no face is selected, ParameterError for a non-positive cell size.
    """
    if hasattr(mesh, "mesh") and not isinstance(mesh, Mesh):  # a ProceduralModel: grid its facade mesh
        mesh = mesh.mesh
    cell = float(params.cell_size)
    if not np.isfinite(cell) or cell <= 0:
        raise ParameterError(f"subdivide_grid: cell_size = {params.cell_size!r}: expected a positive length")
    sel = mesh.select(params.input)
    if not sel.any():
        raise GeometryError(f"subdivide_grid: input {list(params.input)!r} selects no face "
                            f"(symbols: {', '.join(s for s in mesh.symbols if s) or 'none'})")
    src = mesh.copy()
    src.attrs["source_face"] = np.arange(mesh.n_faces, dtype=np.int64)
    src = src.subset(sel)
    src = src.subset(src.areas() > (1e-9 * cell) ** 2)
    if src.n_faces == 0:
        raise GeometryError(f"subdivide_grid: the faces selected by {list(params.input)!r} have no area")
    est = estimate_points(src, cell)
    if est > params.max_points:
        fit = fitting_cell_size(src, int(params.max_points))
        raise BudgetError(f"subdivide_grid: about {est:,} grid points at cell_size {cell:g} m exceed max_points "
                          f"{int(params.max_points):,}; a cell_size of {fit:g} m or more would fit "
                          f"(about {estimate_points(src, fit):,} points)")
    limit = memory_limit(params.max_memory)
    if est * GRID_BYTES_PER_POINT > limit:
        fit = fitting_cell_size(src, max(1, limit // GRID_BYTES_PER_POINT))
        raise BudgetError(f"subdivide_grid: about {est:,} grid points at cell_size {cell:g} m need about "
                          f"{gib(est * GRID_BYTES_PER_POINT)} to build, over the memory budget of {gib(limit)} "
                          f"(max_memory); a cell_size of {fit:g} m or more would fit")
    tol = cell * WELD_REL
    m = _lattice_cells(weld_mesh(split_convex(weld_mesh(src, tol)), tol), cell)
    m, edges = _repair_t_junctions(weld_mesh(m, tol), tol, cell)
    return _grid_model(GridModel, m, edges, cell)
