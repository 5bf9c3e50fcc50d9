"""Weak points placed in the viewport: *Add Weak Point* puts an empty at the 3D cursor (Shift + right click on the
building's surface places the cursor there) whose display size is the spot's radius and whose ``procage.damage`` is
the composite its grid points start with.

The empties are saved with the file. ``ui.props.pipeline_from_object`` adds them to the building's Ruin Shield node
as ``weak_points`` tables (``{position, radius, damage}`` in the building's coordinates), exactly as a scenario's
TOML weak points, so they take part in the cache's parameter hash: moving one marks the cache outdated.
"""

from __future__ import annotations

import bpy

from ..ui import poll, props

DISPLAY = "SPHERE"


def _building(context):
    obj = getattr(context, "active_object", None)
    st = getattr(obj, "procage", None)
    if st is None:
        return None
    if st.role in ("GRID", "WEAK_POINT"):
        return bpy.data.objects.get(st.building)
    return obj if st.role == "BUILDING" else None


def add_weak_point(context, building, location, radius: float, damage: float) -> bpy.types.Object:
    """An empty marking a weak point of ``building`` at world ``location``, parented to it (it moves with the
    building), its display size ``radius`` and its damage ``damage``."""
    name = f"{building.name} Weak Point"
    empty = bpy.data.objects.new(name, None)
    empty.empty_display_type = DISPLAY
    empty.empty_display_size = radius
    coll = building.users_collection[0] if building.users_collection else context.scene.collection
    coll.objects.link(empty)
    empty.parent = building
    empty.matrix_parent_inverse = building.matrix_world.inverted_safe()
    empty.location = location
    empty.hide_render = True
    st = empty.procage
    st.role = "WEAK_POINT"
    st.building = building.name
    st.damage = damage
    empty.show_name = True
    return empty


class PROCAGE_OT_weak_point_add(bpy.types.Operator):
    """Add a weak point of the building at the 3D cursor: an empty whose size is the radius of the damaged spot"""

    bl_idname = "procage.weak_point_add"
    bl_label = "Add Weak Point"
    bl_options = {"REGISTER", "UNDO"}

    radius: bpy.props.FloatProperty(name="Radius", default=0.5, min=0.01, soft_max=10.0, subtype="DISTANCE",
                                    unit="LENGTH", description="Radius of the damaged spot")
    damage: bpy.props.FloatProperty(name="Damage", default=0.8, min=0.0, max=1.0,
                                    description="Composite the spot's grid points start with (1: destroyed)")

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            return poll.refuse(cls, "Weak points are added in Object Mode")
        return _building(context) is not None or poll.refuse(cls, "Select a ProcAge building first")

    def execute(self, context):
        building = _building(context)
        empty = add_weak_point(context, building, context.scene.cursor.location.copy(), self.radius, self.damage)
        if not any(n.type == props.WEAK_POINT_NODE and n.enabled for n in building.procage.nodes):
            self.report({"WARNING"}, f"{building.name} has no enabled Ruin Shield node: weak points act through it")
        else:
            self.report({"INFO"}, f"{empty.name}: radius {self.radius:g} m, damage {self.damage:g}")
        props.notify(building, "simulation")
        return {"FINISHED"}


def draw_weak_points(layout, context, obj) -> None:
    """The building's weak points placed in the viewport (radius and damage of each) and the Add button."""
    box = layout.box()
    empties = props.weak_point_objects(obj)
    box.label(text=f"Weak points in the viewport ({len(empties)})", icon="LIGHT_POINT")
    col = box.column(align=True)
    for e in empties:
        row = col.row(align=True)
        row.label(text=e.name)
        row.prop(e, "empty_display_size", text="Radius")
        row.prop(e.procage, "damage", text="Damage")
    if empties and not any(n.type == props.WEAK_POINT_NODE and n.enabled for n in obj.procage.nodes):
        warn = box.row()
        warn.alert = True
        warn.label(text="no enabled Ruin Shield node: they do nothing", icon="ERROR")
    box.operator(PROCAGE_OT_weak_point_add.bl_idname, text="Add at 3D Cursor", icon="ADD")


def register() -> None:
    """Register the operator."""
    bpy.utils.register_class(PROCAGE_OT_weak_point_add)


def unregister() -> None:
    """Unregister it."""
    bpy.utils.unregister_class(PROCAGE_OT_weak_point_add)
