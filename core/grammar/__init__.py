"""The CGA-style shape grammar (thesis 2.2, 5.2): mass modeling, component split, facade splits, insert.

Importing this package registers every grammar node type with :func:`core.schema.register`.
"""

from . import (  # noqa: F401  (node registration)
    choice,
    component,
    edges,
    extrude_faces,
    facade,
    insert,
    mass,
    offset,
    roofs,
    setback,
    transform,
    vertices,
)
from .assets import load_asset
from .build import GrammarContext, build
from .model import Inserts, ProceduralModel

__all__ = ["GrammarContext", "Inserts", "ProceduralModel", "build", "load_asset"]
