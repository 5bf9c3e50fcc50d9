"""The simulation state lives in :mod:`core.state` (every stage uses it); re-exported here."""

from ..state import LAYERS, State

__all__ = ["LAYERS", "State"]
