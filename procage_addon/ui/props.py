"""Object-level ProcAge settings: the pipeline stack (a modifier-like list of nodes) and the object's role.

``Object.procage`` (:class:`PROCAGE_PG_object`) holds

- ``nodes``: the pipeline stack, one :class:`PROCAGE_PG_node` per node: ``type`` (node type name),
  ``enabled``, ``expanded`` (UI collapse) and one PointerProperty per node type, named after the type,
  to its generated parameter group (``node.subdivide_facade.sections`` …; see :func:`node_params`);
- ``seed``, ``preset`` (the preset it was made from), ``role`` ("BUILDING", "GRID" or "NONE"),
  ``source`` ("GRAMMAR": the mesh is generated from the stack; "MESH": an existing mesh made ageable),
  ``grid``/``building`` (names of the linked grid object / building object), ``display_layer``;
- ``symbol_map``: material (or attribute value) → symbol rows of a mesh made ageable, ``known_symbols`` (the
  symbols its rows choose from) and ``flat_slope`` (how faces mapped by normal tell flat roofs from roofs).

Any change of a parameter, an enable toggle, the seed or the order calls the change hooks
(:func:`add_change_hook`) with the object and the stage that changed.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import bpy

from ...core.errors import Problem, ProblemList
from ...core.schema import STAGES, FrozenDict, Node, Pipeline, get_node_type
from ...core.state import LAYERS
from . import listeners, schema_props

_change_hooks: list[Callable[[bpy.types.Object, str | None], None]] = []
_classes: list[type] = []
_NODE_RE = re.compile(r"nodes\[(\d+)\]")


# ---------------------------------------------------------------------------------------- change hooks
def add_change_hook(fn: Callable[[bpy.types.Object, str | None], None]) -> None:
    """Call ``fn(obj, stage)`` whenever the stack or settings of ``obj`` change (``stage`` is the node's stage,
    or None for object settings such as the seed). Hooks run inside property update callbacks: keep them
    cheap and never add or remove objects there."""
    if fn not in _change_hooks:
        _change_hooks.append(fn)


def remove_change_hook(fn: Callable[[bpy.types.Object, str | None], None]) -> None:
    """Stop calling ``fn``."""
    if fn in _change_hooks:
        _change_hooks.remove(fn)


def notify(obj: bpy.types.Object, stage: str | None) -> None:
    """Call every change hook for ``obj`` (done automatically by property updates)."""
    if listeners.is_suspended():
        return
    for fn in list(_change_hooks):
        fn(obj, stage)


def _on_param_change(struct: Any, context: Any) -> None:
    obj = getattr(struct, "id_data", None)
    if not isinstance(obj, bpy.types.Object):
        return  # operator properties (redo panels) own no object
    try:
        path = struct.path_from_id()
    except ValueError:
        path = ""
    m = _NODE_RE.search(path)
    stage = None
    if m:
        idx = int(m.group(1))
        nodes = obj.procage.nodes
        if idx < len(nodes):
            stage = stage_of(nodes[idx].type)
    notify(obj, stage)


def _on_setting_change(self: Any, context: Any) -> None:
    if isinstance(self.id_data, bpy.types.Object):
        notify(self.id_data, None)


DISPLAY_MODES = (
    ("AGED", "Aged Look", "The aged building with its materials; the grid object is hidden in the viewport"),
    ("LAYER", "Layer View", "The grid object drawn over the building (in front, no z-fighting) in the colour of "
                            "the chosen layer"),
)


def apply_display_mode(obj: bpy.types.Object) -> None:
    """Show or hide building ``obj``'s grid object in the viewport for its ``display_mode``: hidden for the aged
    look (it lies exactly on the building and would z-fight with it), drawn in front for the layer view."""
    st = getattr(obj, "procage", None)
    grid = bpy.data.objects.get(st.grid) if st is not None and st.grid else None
    if grid is None:
        return
    layer = st.display_mode == "LAYER"
    if grid.hide_viewport == layer:
        grid.hide_viewport = not layer
    if grid.show_in_front != layer:
        grid.show_in_front = layer


@bpy.app.handlers.persistent
def apply_display_modes(*_args: Any) -> None:
    """After a file loads: every building's grid object shown or hidden for its ``display_mode`` (files saved
    before the switch existed, or with a grid unhidden by hand, open with the aged look unobstructed)."""
    for obj in bpy.data.objects:
        st = getattr(obj, "procage", None)
        if st is not None and st.role == "BUILDING" and st.grid:
            apply_display_mode(obj)


DISPLAY_STAGE = "display"
"""The ``stage`` the change hooks get when only what the viewport shows changed (the display mode)."""


def _on_display_mode(self: Any, context: Any) -> None:
    if isinstance(self.id_data, bpy.types.Object):
        apply_display_mode(self.id_data)
        notify(self.id_data, DISPLAY_STAGE)  # the timeline draws the frame again: a grid shown needs its colours


def _on_weak_point(self: Any, context: Any) -> None:
    obj = self.id_data
    if isinstance(obj, bpy.types.Object) and self.role == "WEAK_POINT":
        building = bpy.data.objects.get(self.building)
        if building is not None:
            notify(building, "simulation")


def _on_node_toggle(self: Any, context: Any) -> None:
    if isinstance(self.id_data, bpy.types.Object):
        notify(self.id_data, stage_of(self.type))


# ---------------------------------------------------------------------------------------- helpers
def stage_of(node_type: str) -> str | None:
    """Stage of a node type (None when the type is unknown)."""
    try:
        return get_node_type(node_type).schema.stage
    except KeyError:
        return None


def node_params(node: Any) -> Any:
    """The generated parameter group of a stack entry."""
    return getattr(node, node.type)


def add_node(obj: bpy.types.Object, node_type: str, params: Any = None, enabled: bool = True,
             index: int | None = None) -> Any:
    """Append (or insert at ``index``) a node of ``node_type`` to the stack of ``obj``; its parameters are
    the schema defaults, or ``params`` (a parameter instance or a raw table, validated). Returns the entry.
    Raises KeyError for an unknown type and ProblemList for bad params (the stack is left unchanged)."""
    schema = get_node_type(node_type).schema
    if isinstance(params, dict):
        parsed, problems = schema.parse(params, obj.name)
        if problems:
            raise ProblemList(problems)
        params = parsed
    nodes = obj.procage.nodes
    with listeners.suspended():
        item = nodes.add()
        item.type = node_type
        item.name = schema.label or node_type
        item.enabled = enabled
        item.expanded = True
        schema_props.from_params(schema, params if params is not None else schema.defaults(), node_params(item))
        if index is not None and 0 <= index < len(nodes) - 1:
            nodes.move(len(nodes) - 1, index)
            item = nodes[index]
    return item


def insert_index(obj: bpy.types.Object, node_type: str) -> int:
    """Where a new node of ``node_type`` goes in the stack to keep the stage order: after the last node of
    the same or an earlier stage."""
    stage = STAGES.index(get_node_type(node_type).schema.stage)
    idx = 0
    for i, n in enumerate(obj.procage.nodes):
        s = stage_of(n.type)
        if s is not None and STAGES.index(s) <= stage:
            idx = i + 1
    return idx


def load_pipeline(obj: bpy.types.Object, pipeline: Pipeline, preset: str | None = None) -> None:
    """Replace the stack of ``obj`` by ``pipeline`` (its nodes, seed and name); no hook fires."""
    st = obj.procage
    with listeners.suspended():
        st.nodes.clear()
        for node in pipeline.nodes:
            add_node(obj, node.type, node.params, node.enabled)
        st.seed = int(pipeline.seed)
        st.preset = preset if preset is not None else pipeline.name
        st.active_node = 0


def pipeline_from_object(obj: bpy.types.Object, stages: tuple[str, ...] | None = None) -> Pipeline:
    """The core Pipeline of the stack of ``obj`` (every node, disabled ones flagged), optionally only the
    nodes of some stages. Raises ProblemList with every bad parameter (``<object>: nodes[i].<param>``)."""
    st = obj.procage
    nodes: list[Node] = []
    problems: list[Problem] = []
    for i, item in enumerate(st.nodes):
        try:
            schema = get_node_type(item.type).schema
        except KeyError as exc:
            problems.append(Problem(obj.name, f"nodes[{i}].type", item.type, str(exc.args[0])))
            continue
        if stages is not None and schema.stage not in stages:
            continue
        try:
            params = schema_props.to_params(schema, node_params(item), obj.name, f"nodes[{i}]")
        except ProblemList as exc:
            problems.extend(exc.problems)
            continue
        if item.type == WEAK_POINT_NODE and item.enabled:
            from ..ops.damage_mask import painted_weak_points

            placed = viewport_weak_points(obj) + painted_weak_points(obj)
            if placed:  # the weak points placed in the viewport join the node's own, read as a preset's are
                table = schema.to_table(params)
                table["weak_points"] = [*table["weak_points"], *placed]
                params, more = schema.parse(table, obj.name, f"nodes[{i}]")
                if more:
                    problems.extend(more)
                    continue
        nodes.append(Node(item.type, params, bool(item.enabled)))
    if problems:
        raise ProblemList(problems)
    return Pipeline(tuple(nodes), st.preset or obj.name, int(st.seed), FrozenDict({"name": st.preset or obj.name}))


WEAK_POINT_NODE = "ruin_shield"
"""The node whose ``weak_points`` the weak points placed in the viewport join."""


def weak_point_objects(obj: bpy.types.Object) -> list[bpy.types.Object]:
    """The weak point empties of building ``obj`` (role WEAK_POINT, ``building`` its name), by name."""
    return sorted((o for o in bpy.data.objects if o.type == "EMPTY" and getattr(o, "procage", None) is not None
                   and o.procage.role == "WEAK_POINT" and o.procage.building == obj.name), key=lambda o: o.name)


def viewport_weak_points(obj: bpy.types.Object) -> list[dict]:
    """The weak points placed in the viewport for building ``obj`` as ``ruin_shield`` weak point tables
    ``{position, radius, damage}`` in the building's own coordinates (the grid's): each empty's world position
    taken into the building's frame, its display size (times its world scale, over the building's) as radius."""
    out = []
    inv = obj.matrix_world.inverted_safe()
    own = sum(obj.matrix_world.to_scale()) / 3.0 or 1.0
    for e in weak_point_objects(obj):
        if e.hide_viewport and e.hide_render:
            continue
        pos = inv @ e.matrix_world.translation
        scale = sum(abs(v) for v in e.matrix_world.to_scale()) / 3.0
        radius = float(e.empty_display_size) * scale / abs(own)
        if radius <= 0.0:
            continue
        out.append({"position": [round(float(v), 6) for v in pos], "radius": round(radius, 6),
                    "damage": round(float(e.procage.damage), 6)})
    return out


def has_grammar(obj: bpy.types.Object) -> bool:
    """True when the object's mesh is generated from its stack (it has enabled mass-stage nodes)."""
    st = getattr(obj, "procage", None)
    if st is None or st.source != "GRAMMAR":
        return False
    return any(n.enabled and stage_of(n.type) == "mass" for n in st.nodes)


# ---------------------------------------------------------------------------------------- classes
class PROCAGE_PG_symbol_map(bpy.types.PropertyGroup):
    """One row of a mesh's material/attribute → symbol table (see ops/ageable.py)."""

    # ``name`` (built in) holds the material name or the attribute value
    symbol: bpy.props.StringProperty(name="Symbol", update=_on_setting_change,
                                     description="ProcAge symbol of these faces (by_normal: walls, roofs, flat "
                                                 "roofs and ground from the faces' normals)")
    faces: bpy.props.IntProperty(name="Faces", description="Number of faces with this material or value", min=0)


class PROCAGE_PG_symbol_name(bpy.types.PropertyGroup):
    """One symbol a symbol-map row may choose (``name``, built in)."""


def _node_class() -> type:
    ann: dict[str, Any] = {
        "type": bpy.props.StringProperty(name="Type", description="Node type"),
        "enabled": bpy.props.BoolProperty(name="Enabled", description="Run this node", default=True,
                                          update=_on_node_toggle),
        "expanded": bpy.props.BoolProperty(name="Expanded", description="Show the parameters", default=True),
    }
    for schema in schema_props.all_schemas():
        if schema.type in ann or schema.type in ("name", "rna_type"):
            raise ValueError(f"node type name {schema.type!r} is reserved")
        ann[schema.type] = bpy.props.PointerProperty(type=schema_props.group_class(schema))
    return type("PROCAGE_PG_node", (bpy.types.PropertyGroup,), {
        "__annotations__": ann, "__doc__": "One node of an object's ProcAge pipeline"})


def _object_class(node_cls: type) -> type:
    ann: dict[str, Any] = {
        "nodes": bpy.props.CollectionProperty(type=node_cls, name="Pipeline"),
        "active_node": bpy.props.IntProperty(name="Active Node", min=0),
        "role": bpy.props.EnumProperty(name="Role", items=[
            ("NONE", "None", "Not a ProcAge object"),
            ("BUILDING", "Building", "A building: its pipeline makes (or ages) this mesh"),
            ("GRID", "Grid", "The grid surface of a building, carrying the simulation layers"),
            ("WEAK_POINT", "Weak Point", "An empty marking a weak spot of a building: its display size is the radius, "
                                         "its damage the composite the spot starts with")], default="NONE"),
        "damage": bpy.props.FloatProperty(name="Damage", default=0.8, min=0.0, max=1.0, update=_on_weak_point,
                                          description="Composite a weak point's grid points start with (1: "
                                                      "destroyed)"),
        "source": bpy.props.EnumProperty(name="Source", items=[
            ("GRAMMAR", "Grammar", "The mesh is generated from the pipeline's grammar nodes"),
            ("MESH", "Mesh", "An existing mesh, its faces mapped to symbols")], default="GRAMMAR"),
        "preset": bpy.props.StringProperty(name="Preset", description="Preset the pipeline was loaded from"),
        "seed": bpy.props.IntProperty(name="Seed", description="Seed of every stochastic choice", default=0,
                                      min=0, update=_on_setting_change),
        "grid": bpy.props.StringProperty(name="Grid Object", description="Name of this building's grid object"),
        "building": bpy.props.StringProperty(name="Building Object",
                                             description="Name of the building this grid belongs to"),
        "source_mesh": bpy.props.StringProperty(
            name="Source Mesh", description="Mesh datablock holding the unaged geometry of a mesh made ageable"),
        "auto_update": bpy.props.BoolProperty(name="Auto Update", default=True,
                                              description="Regenerate the building when a parameter changes"),
        "last_error": bpy.props.StringProperty(name="Last Error", description="Why the last update failed"),
        "display_layer": bpy.props.EnumProperty(name="Display", items=[
            (k.upper(), k.capitalize(), f"Show the {k} layer as colour") for k in LAYERS], default="COMPOSITE",
            update=_on_setting_change),
        "display_mode": bpy.props.EnumProperty(name="Show", items=DISPLAY_MODES, default="AGED",
                                               update=_on_display_mode,
                                               description="What the viewport shows of the building"),
        "symbol_map": bpy.props.CollectionProperty(type=PROCAGE_PG_symbol_map, name="Symbol Map"),
        "symbol_map_index": bpy.props.IntProperty(min=0),
        "known_symbols": bpy.props.CollectionProperty(type=PROCAGE_PG_symbol_name, name="Known Symbols"),
        "flat_slope": bpy.props.FloatProperty(
            name="Flat Roof Slope", default=10.0, min=0.0, max=89.9, precision=1, update=_on_setting_change,
            description="Faces mapped by normal that slope less than this many degrees are flat roofs"),
        "map_source": bpy.props.EnumProperty(name="Map From", items=[
            ("MATERIAL", "Material", "Symbols from the faces' materials"),
            ("ATTRIBUTE", "Attribute", "Symbols from an INT or STRING face attribute")], default="MATERIAL"),
        "map_attribute": bpy.props.StringProperty(name="Attribute", description="Face attribute to map"),
        "cache_dir": bpy.props.StringProperty(
            name="Cache Folder", subtype="DIR_PATH", default="",
            description="Frame cache root; each object caches in <root>/<object name>/ (empty: the preferences' "
                        "cache root, by default //procage_cache/)"),
        "live": bpy.props.BoolProperty(name="Live", default=True,
                                       description="Follow the timeline: load or simulate the current frame"),
        "frame_offset": bpy.props.IntProperty(
            name="Frame Offset", default=0,
            description="Scene frame at which the simulation's frame 0 stands"),
    }
    return type("PROCAGE_PG_object", (bpy.types.PropertyGroup,), {
        "__annotations__": ann, "__doc__": "ProcAge settings of an object"})


def register() -> None:
    """Register the generated parameter groups, the stack entry and ``Object.procage``."""
    schema_props.register()
    listeners.add_listener(_on_param_change)
    node_cls = _node_class()
    obj_cls = _object_class(node_cls)
    _classes[:] = [PROCAGE_PG_symbol_map, PROCAGE_PG_symbol_name, node_cls, obj_cls]
    for cls in _classes:
        bpy.utils.register_class(cls)
    bpy.types.Object.procage = bpy.props.PointerProperty(type=obj_cls, name="ProcAge")
    _remove_load_handler()
    bpy.app.handlers.load_post.append(apply_display_modes)


def _remove_load_handler() -> None:
    for h in list(bpy.app.handlers.load_post):  # by name: a reloaded module's handler is another function
        if getattr(h, "__name__", "") == apply_display_modes.__name__ and "procage" in getattr(h, "__module__", ""):
            bpy.app.handlers.load_post.remove(h)


def unregister() -> None:
    """Unregister everything :func:`register` registered."""
    _remove_load_handler()
    if hasattr(bpy.types.Object, "procage"):
        del bpy.types.Object.procage
    for cls in reversed(_classes):
        bpy.utils.unregister_class(cls)
    _classes.clear()
    listeners.remove_listener(_on_param_change)
    schema_props.unregister()
