"""The grid model (thesis 4.2 "Grid Model"): points on the building surface with a CSR neighbour graph.

``subdivide_grid`` (thesis 5.3.1 "Subdivide Grid") cuts a building surface by a world lattice of spacing
``cell_size`` and welds the pieces into one connected surface; ``GridModel.from_mesh`` turns an already
fine mesh into a grid model (points welded, adjacency from the mesh edges).

Axes: the thesis works in Houdini (Y up) and cuts along X, then Z (the two horizontal axes), then Y (up)
on vertical faces only. Here Z is up, so the cuts run along X, then Y, then Z on vertical faces only:
horizontal and sloped faces already get a grid from the two horizontal families, and a vertical cut
would add a second family of lines parallel to one of them (the thesis' "double splits").

The package: :mod:`.model` (GridModel), :mod:`.weld`, :mod:`.estimate` (the point budget), :mod:`.convex`
(convex split), :mod:`.lattice` (the lattice cut and T-junction repair) and :mod:`.node` (subdivide_grid).
"""

from ..geom.spatial import BoxHash, hash_cell
from ..geom.weld import weld_labels
from .convex import split_convex
from .estimate import VERTICAL_NZ, cut_families, estimate_points, fitting_cell_size
from .lattice import CUT_EPS, cut_lattice_axis
from .model import GridModel
from .node import GRID_SCHEMA, subdivide_grid
from .weld import WELD_REL, weld_mesh

__all__ = ["CUT_EPS", "GRID_SCHEMA", "VERTICAL_NZ", "WELD_REL", "BoxHash", "GridModel", "cut_families",
           "cut_lattice_axis", "estimate_points", "fitting_cell_size", "hash_cell", "split_convex", "subdivide_grid",
           "weld_labels", "weld_mesh"]
