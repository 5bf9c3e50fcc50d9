"""Weak points placed in the viewport: *Add Weak Point* puts an empty at the 3D cursor (Shift + right click on the
building's surface places the cursor there) whose display size is the spot's radius and whose ``procage.damage`` is
the composite its grid points start with.

*Place Weak Points* (a modal tool) puts one where each left click meets the building's surface (the ray
from the mouse through the view, cast on the building as shown: :func:`surface_hit`); right click or Esc ends it.

The empties are saved with the file. ``ui.props.pipeline_from_object`` adds them to the building's Ruin Shield node
as ``weak_points`` tables (``{position, radius, damage}`` in the building's coordinates), exactly as a scenario's
TOML weak points, so they take part in the cache's parameter hash: moving one marks the cache outdated.

A damage mask is painted on the building's surface — its grid object, whose points are the simulation's — in Weight
Paint mode: *Paint Damage* enters it on the vertex group :data:`DAMAGE_GROUP` (weight = the composite the point starts
with). Leaving Weight Paint (the same button, or any mode switch) stores the weights as the grid object's FLOAT point
attribute :data:`DAMAGE_ATTR`, which is saved with the file and read on every frame change without a loop over
points (a script may write it directly). :func:`painted_weak_points` turns it into ``weak_points`` tables
``{positions, radius, damage}`` (``ops/damage_mask.py``: the painted points, one table per damage step), read like
the others. The mask belongs to the grid it was painted on: a new grid (another cell size) starts without one.
"""

from __future__ import annotations

import bpy
import numpy as np
from mathutils import Vector

from .. import bridge
from ..ui import poll, props
from .damage_mask import DAMAGE_ATTR, DAMAGE_GROUP, forget_painted, grid_of, painted_weak_points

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
    context.view_layer.update()  # its world matrix, which the Ruin Shield node reads, is the one set here
    return empty


class _SpotSettings:
    """The radius and damage a weak point gets (the operators that add weak points share them)."""

    radius: bpy.props.FloatProperty(name="Radius", default=0.5, min=0.01, soft_max=10.0, subtype="DISTANCE",
                                    unit="LENGTH", description="Radius of each damaged spot")
    damage: bpy.props.FloatProperty(name="Damage", default=0.8, min=0.0, max=1.0,
                                    description="Composite a spot's grid points start with (1: destroyed)")


class PROCAGE_OT_weak_point_add(_SpotSettings, bpy.types.Operator):
    """Add a weak point of the building at the 3D cursor: an empty whose size is the radius of the damaged spot"""

    bl_idname = "procage.weak_point_add"
    bl_label = "Add Weak Point"
    bl_options = {"REGISTER", "UNDO"}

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


def surface_hit(context, building, origin, direction):
    """Where the ray from world ``origin`` along world ``direction`` first meets ``building`` as evaluated now (the
    aged frame shown, its hidden faces gone), as ``(world location, world normal)`` — or None when it misses."""
    inv = building.matrix_world.inverted_safe()
    o = inv @ Vector(origin)
    d = (inv.to_3x3() @ Vector(direction)).normalized()
    depsgraph = context.evaluated_depsgraph_get()
    hit, loc, normal, _face = building.evaluated_get(depsgraph).ray_cast(o, d, depsgraph=depsgraph)
    if not hit:
        return None
    mw = building.matrix_world
    return mw @ loc, (mw.to_3x3().inverted_safe().transposed() @ normal).normalized()


def mouse_ray(context, x: int, y: int):
    """(origin, direction) in world space of the ray through region pixel (``x``, ``y``) of the 3D Viewport."""
    from bpy_extras import view3d_utils

    region, rv3d = context.region, context.region_data
    return (view3d_utils.region_2d_to_origin_3d(region, rv3d, (x, y)),
            view3d_utils.region_2d_to_vector_3d(region, rv3d, (x, y)))


_PANEL_REGIONS = {"UI", "TOOLS", "HEADER", "TOOL_HEADER", "ASSET_SHELF", "ASSET_SHELF_HEADER", "NAVIGATION_BAR"}


def _over_view(context, event) -> bool:
    """True when the mouse is over the viewport's main region itself, not over a sidebar, toolbar or header drawn
    on top of it (clicks there go to their buttons)."""
    area = context.area
    if area is None:
        return False
    mx, my = event.mouse_x, event.mouse_y
    inside = [r.type for r in area.regions if r.x <= mx < r.x + r.width and r.y <= my < r.y + r.height]
    return "WINDOW" in inside and not _PANEL_REGIONS.intersection(inside)


class PROCAGE_OT_weak_point_place(_SpotSettings, bpy.types.Operator):
    """Click on the building's surface to put a weak point there (each click one); right click or Esc ends"""

    bl_idname = "procage.weak_point_place"
    bl_label = "Place Weak Points"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            return poll.refuse(cls, "Weak points are placed in Object Mode")
        if getattr(context, "area", None) is None or context.area.type != "VIEW_3D":
            return poll.refuse(cls, "Works in the 3D Viewport")
        return _building(context) is not None or poll.refuse(cls, "Select a ProcAge building first")

    def invoke(self, context, event):
        self.building = _building(context).name
        self.placed = 0
        context.window_manager.modal_handler_add(self)
        context.workspace.status_text_set("Click on the building: add a weak point · Right click / Esc: done")
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type in {"RIGHTMOUSE", "ESC"} and event.value == "PRESS":
            context.workspace.status_text_set(None)
            self.report({"INFO"}, f"{self.placed} weak point(s) placed")
            return {"FINISHED"} if self.placed else {"CANCELLED"}
        if event.type == "LEFTMOUSE" and event.value == "PRESS" and _over_view(context, event):
            building = bpy.data.objects.get(self.building)
            if building is None:
                return {"CANCELLED"}
            hit = surface_hit(context, building, *mouse_ray(context, event.mouse_region_x, event.mouse_region_y))
            if hit is not None:
                add_weak_point(context, building, hit[0], self.radius, self.damage)
                self.placed += 1
                props.notify(building, "simulation")
            return {"RUNNING_MODAL"}
        return {"PASS_THROUGH"}  # navigation keeps working


def store_painted_damage(grid) -> bool:
    """Store the weights of ``grid``'s :data:`DAMAGE_GROUP` vertex group (0 where unpainted) as its
    :data:`DAMAGE_ATTR` attribute; True when the mask changed (the building is then told its simulation did)."""
    me = grid.data
    vg = grid.vertex_groups.get(DAMAGE_GROUP)
    if vg is None:
        return False
    weights = np.zeros(len(me.vertices), np.float32)
    gi = vg.index
    for v in me.vertices:  # once when painting ends (deform weights have no bulk access)
        for g in v.groups:
            if g.group == gi:
                weights[v.index] = g.weight
    old = bridge.read_point_float(me, DAMAGE_ATTR)
    if old is not None and np.array_equal(old, weights):
        return False
    bridge.write_point_float(me, DAMAGE_ATTR, weights)
    building = bpy.data.objects.get(grid.procage.building)
    if building is not None:
        props.notify(building, "simulation")
    return True


def _painting(context, building) -> bool:
    grid = grid_of(building)
    return grid is not None and grid.mode == "WEIGHT_PAINT" and context.mode == "PAINT_WEIGHT"


class PROCAGE_OT_paint_damage(bpy.types.Operator):
    """Paint the damage the building's surface starts with (Weight Paint on its grid object; weight = damage);
    pressed again, store the painted mask and return to Object Mode"""

    bl_idname = "procage.paint_damage"
    bl_label = "Paint Damage"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        building = _building(context)
        if building is None:
            return poll.refuse(cls, "Select a ProcAge building first")
        if grid_of(building) is None:
            return poll.refuse(cls, "The building has no grid object yet: Subdivide Grid first")
        if context.mode not in ("OBJECT", "PAINT_WEIGHT"):
            return poll.refuse(cls, "Works in Object Mode")
        return True

    def execute(self, context):
        building = _building(context)
        grid = grid_of(building)
        if _painting(context, building):
            bpy.ops.object.mode_set(mode="OBJECT")
            store_painted_damage(grid)
            self.report({"INFO"}, f"{grid.name}: painted damage stored")
            return {"FINISHED"}
        grid.hide_set(False)
        grid.hide_viewport = False
        if grid.vertex_groups.get(DAMAGE_GROUP) is None:
            grid.vertex_groups.new(name=DAMAGE_GROUP)
        grid.vertex_groups.active = grid.vertex_groups[DAMAGE_GROUP]
        for ob in context.view_layer.objects:
            ob.select_set(ob == grid)
        context.view_layer.objects.active = grid
        bpy.ops.object.mode_set(mode="WEIGHT_PAINT")
        self.report({"INFO"}, "paint the damage (weight 1: destroyed); Paint Damage again to store it")
        return {"FINISHED"}


_PAINTING: set[str] = set()  # grid objects seen in Weight Paint at the last mode change


def _on_mode_change(*_args) -> None:
    """A grid object leaving Weight Paint stores its painted damage (whatever way the mode was left); grid objects
    that were not painting are left alone (storing reads every point's weights)."""
    now = set()
    for ob in bpy.data.objects:
        st = getattr(ob, "procage", None)
        if st is None or st.role != "GRID" or ob.type != "MESH":
            continue
        if ob.mode == "WEIGHT_PAINT":
            now.add(ob.name)
        elif ob.name in _PAINTING and ob.vertex_groups.get(DAMAGE_GROUP) is not None:
            store_painted_damage(ob)
    _PAINTING.clear()
    _PAINTING.update(now)


_OWNER = object()


@bpy.app.handlers.persistent
def _subscribe(*_args) -> None:
    bpy.msgbus.clear_by_owner(_OWNER)
    bpy.msgbus.subscribe_rna(key=(bpy.types.Object, "mode"), owner=_OWNER, args=(), notify=_on_mode_change)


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
    row = box.row(align=True)
    row.operator(PROCAGE_OT_weak_point_add.bl_idname, text="At 3D Cursor", icon="ADD")
    row.operator(PROCAGE_OT_weak_point_place.bl_idname, text="Click Surface", icon="RESTRICT_SELECT_OFF")
    painting = _painting(context, obj)
    row = box.row(align=True)
    row.operator(PROCAGE_OT_paint_damage.bl_idname, text="Store Painted Damage" if painting else "Paint Damage",
                 icon="CHECKMARK" if painting else "BRUSH_DATA", depress=painting)
    tables = painted_weak_points(obj)
    if tables:
        box.label(text=f"Painted damage: {sum(len(t['positions']) for t in tables):,} points", icon="BRUSH_DATA")


CLASSES = (PROCAGE_OT_weak_point_add, PROCAGE_OT_weak_point_place, PROCAGE_OT_paint_damage)


def register() -> None:
    """Register the operators and the mode watch that stores a painted mask."""
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    _subscribe()
    if _subscribe not in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.append(_subscribe)


def unregister() -> None:
    """Unregister them."""
    for h in [h for h in bpy.app.handlers.load_post if getattr(h, "__name__", "") == _subscribe.__name__]:
        bpy.app.handlers.load_post.remove(h)
    bpy.msgbus.clear_by_owner(_OWNER)
    forget_painted()
    _PAINTING.clear()
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
