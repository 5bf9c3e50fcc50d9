"""The procedural model of each building object, kept between calls.

A grammar building's model is a pure function of its stack's grammar nodes and seed, so it is built once and
reused until they change; a mesh made ageable is read once from its unaged source mesh. Everything that needs
a building's model (regeneration, the grid, the runs, the panels) asks :func:`model_of`; what changes the
model's input without changing the stack (Rebuild, a new symbol map) calls :func:`forget`.
"""

from __future__ import annotations

from typing import Any

import bpy

from ...core.grammar import build as grammar_build
from ...core.grammar.build import GRAMMAR_STAGES
from ...core.grammar.model import ProceduralModel
from .. import bridge
from ..ui import props

_models: dict[str, tuple[Any, ProceduralModel]] = {}


def model_of(obj: bpy.types.Object) -> ProceduralModel:
    """The procedural model of a building object: built from its stack's grammar nodes (cached until they
    or the seed change), or for a mesh made ageable, its unaged source mesh. Raises ProcAgeError."""
    st = obj.procage
    if st.source == "MESH":
        me = bpy.data.meshes.get(st.source_mesh) if st.source_mesh else None
        me = me if me is not None else obj.data
        key = ("MESH", me.name, len(me.vertices), len(me.polygons), tuple(bridge.symbols_of(me)))
        hit = _models.get(obj.name)
        if hit is not None and hit[0] == key:
            return hit[1]
        model = ProceduralModel(bridge.read_mesh(me, ("material_index",)))
        _models[obj.name] = (key, model)
        return model
    pipeline = props.pipeline_from_object(obj, GRAMMAR_STAGES)
    hit = _models.get(obj.name)
    if hit is not None and hit[0] == pipeline:
        return hit[1]
    model = grammar_build(pipeline, pipeline.seed)
    _models[obj.name] = (pipeline, model)
    return model


def forget(obj_name: str | None = None) -> None:
    """Drop the cached model of one object (or of all)."""
    if obj_name is None:
        _models.clear()
    else:
        _models.pop(obj_name, None)
