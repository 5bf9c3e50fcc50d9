"""Aging application (thesis 4.3, 5.3.2): transfer, deepening, peeling, no_insert, debris."""

import importlib

from ..geom.spatial import NearestHash
from .apply import AgedModel, age_model, aging_nodes, realize_aged
from .plan import AgingPlan
from .transfer import grid_hash, nearest_grid_points, transfer_to_points

for _name in ("rough_edges", "deepening", "peeling", "no_insert", "debris"):  # each registers its node, panel order
    importlib.import_module(f"{__name__}.{_name}")

__all__ = ["AgedModel", "AgingPlan", "NearestHash", "age_model", "aging_nodes", "grid_hash",
           "nearest_grid_points", "realize_aged", "transfer_to_points"]
