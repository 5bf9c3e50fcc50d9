"""What the list editors of the panels share (the section rows of ``ui/sections.py``, the table rows of
``ui/tables.py``): the data-block that owns a node's properties, and the collection an edit operator names."""

from __future__ import annotations

from typing import Any

import bpy


def owner_id(props: Any) -> Any:
    """The Object or Scene that owns the property group ``props`` (None for anything else)."""
    idd = getattr(props, "id_data", None)
    return idd if isinstance(idd, bpy.types.Object | bpy.types.Scene) else None


def resolve_rows(op: Any) -> tuple[Any, Any] | None:
    """``(owner, collection)`` named by an edit operator's ``id_type``, ``id_name`` and ``data_path``; None
    (with the reason reported on ``op``) when either is gone."""
    coll_of = {"Object": bpy.data.objects, "Scene": bpy.data.scenes}.get(op.id_type)
    owner = coll_of.get(op.id_name) if coll_of is not None else None
    if owner is None:
        op.report({"ERROR"}, f"{op.id_type} {op.id_name!r} not found")
        return None
    try:
        return owner, owner.path_resolve(op.data_path)
    except ValueError:
        op.report({"ERROR"}, f"{op.data_path!r} not found on {op.id_name!r}")
        return None
