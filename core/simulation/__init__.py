"""Per-frame simulation steps (thesis 4.2, 5.3.1): ruin_shield, rain_cast, cascade, corrode, collapse.

Each step is one module with its schema (declared reads/writes of the four state layers) registered
as a node of stage "simulation"; :class:`Simulator` runs a list of them frame after frame.
"""

from . import cascade, collapse, corrode, growth, rain_cast, ruin_shield, stain  # noqa: F401  (node registration)
from .simulator import RECOMMENDED_ORDER, GuardedState, Simulator, default_nodes, make_node
from .state import LAYERS, State
from .step import REFERENCE_CELL, StepContext, StepDeclarationError, on_check, on_init, step

__all__ = ["LAYERS", "RECOMMENDED_ORDER", "REFERENCE_CELL", "GuardedState", "Simulator", "State", "StepContext",
           "StepDeclarationError", "default_nodes", "make_node", "on_check", "on_init", "step"]
