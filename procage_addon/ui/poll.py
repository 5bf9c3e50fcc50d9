"""Why an operator is greyed out: :func:`refuse` sets the poll message (Blender shows it in the button's tooltip)
and returns False, so every ``poll`` that can fail says why in one line."""

from __future__ import annotations


def refuse(cls, message: str) -> bool:
    """Set ``message`` as ``cls``'s poll message (``Operator.poll_message_set``) and return False."""
    setter = getattr(cls, "poll_message_set", None)
    if setter is not None:
        setter(message)
    return False


def mesh_object(cls, context, what: str = "a mesh object") -> bool:
    """True when the active object is a mesh; otherwise why not (poll message) and False."""
    obj = getattr(context, "active_object", None)
    if obj is None:
        return refuse(cls, f"Select {what} first")
    if obj.type != "MESH":
        return refuse(cls, f"{obj.name} is a {obj.type.lower()}, not a mesh")
    return True
