"""Semantics transfer (thesis 4.2 "Semantics Transfer", 5.3.1 "Transfer Support") and material presets.

:mod:`core.semantics.nodes` holds the ``transfer_support`` and ``material`` nodes and
:func:`initial_state`; :mod:`core.semantics.cover` measures the share of each point's cell a face or a disc
covers; :mod:`core.semantics.materials` reads the material presets. Importing this package
registers both node types; every public name is importable from here.
"""

from .cover import SBOX_REL, disc_share, face_cover, quarters
from .materials import LAYER_NAMES, TECHNIQUES, Material, list_materials, load_material, material_path, parse_material
from .nodes import (
    MATERIAL_SCHEMA,
    MODES,
    TRANSFER_SCHEMA,
    face_boxes,
    initial_state,
    material,
    transfer_cover,
    transfer_support,
    transfer_weights,
)

__all__ = ["LAYER_NAMES", "MATERIAL_SCHEMA", "MODES", "SBOX_REL", "TECHNIQUES", "TRANSFER_SCHEMA", "Material",
           "disc_share", "face_boxes", "face_cover", "initial_state", "list_materials", "load_material", "material",
           "material_path", "parse_material", "quarters", "transfer_cover", "transfer_support", "transfer_weights"]
