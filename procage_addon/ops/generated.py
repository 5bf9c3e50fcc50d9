"""Operators generated from node schemas: the one way ProcAge makes an operator per node type.

A tool module defines a subclass of :class:`NodeOperator` holding the behaviour (``execute``, ``invoke``,
``poll``, ``draw``) and asks :func:`register_operators` for the node types it offers: each gets the class
``PROCAGE_OT_<type>`` (``bpy.ops.procage.<type>``) made by :func:`operator_class`, whose properties are the
node's parameters (``ui/schema_props.annotations``; never written twice) and whose module is the tool
module's. Node types that are not registered are left out.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import bpy

from ...core.schema import NodeSchema, get_node_type
from ..ui import schema_props


class NodeOperator:
    """Base of the generated operators: ``node_type`` names the node type a class was made for."""

    bl_options = {"REGISTER", "UNDO"}
    node_type = ""

    @classmethod
    def node_schema(cls) -> NodeSchema:
        """The schema of the class's node type."""
        return get_node_type(cls.node_type).schema

    @classmethod
    def class_text(cls, schema: NodeSchema) -> dict[str, str]:
        """The generated class's ``__doc__`` (Blender's tooltip) and optionally its ``bl_description``: by
        default the first line of the schema's description."""
        return {"__doc__": (schema.description or schema.label or schema.type).split("\n")[0].rstrip(".")}

    @classmethod
    def extra_annotations(cls, schema: NodeSchema) -> dict[str, Any]:
        """Properties the generated class has beside the node's parameters (none by default)."""
        return {}


def operator_class(base: type, node_type: str) -> type:
    """The operator class ``PROCAGE_OT_<node_type>`` (``procage.<node_type>``) with ``base`` (a
    :class:`NodeOperator` subclass) as its behaviour and the node's parameters as its properties; its
    ``__module__`` is ``base``'s."""
    schema = get_node_type(node_type).schema
    ann = schema_props.annotations(schema, operator=True)
    ann.update(base.extra_annotations(schema))
    return type(f"PROCAGE_OT_{node_type}", (base, bpy.types.Operator), {
        "__module__": base.__module__,
        "__annotations__": ann,
        "bl_idname": f"procage.{node_type}",
        "bl_label": schema.label or node_type.replace("_", " ").title(),
        "node_type": node_type,
        **base.class_text(schema),
    })


def register_operators(base: type, node_types: Iterable[str]) -> list[type]:
    """Make and register the operator of every name in ``node_types`` whose node type exists, in order;
    returns the classes (for :func:`unregister_operators`)."""
    out = []
    for name in node_types:
        try:
            get_node_type(name)
        except KeyError:
            continue
        cls = operator_class(base, name)
        bpy.utils.register_class(cls)
        out.append(cls)
    return out


def unregister_operators(classes: list[type]) -> None:
    """Unregister ``classes`` in reverse order and empty the list."""
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
    classes.clear()
