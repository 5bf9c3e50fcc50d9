"""The thesis' grid, semantics, simulation and aging tools as operators, one per node type.

Each operator's properties are generated from its node schema (never written twice), so its redo
panel is the node's parameter box. Operators act on the active building (or the building of the
active grid object):

- ``procage.subdivide_grid`` sets (or adds) the building's grid node and creates or refreshes the grid
  object ``<building> Grid`` carrying the four layers as FLOAT point attributes;
- ``procage.transfer_support`` and the simulation tools (``ruin_shield``, ``rain_cast``, ``cascade``,
  ``corrode``, ``collapse``, ``stain``, ``growth``) run one step on the grid's current layers and write them back;
- the aging tools (``deepening``, ``peeling``, ``no_insert``) apply one technique for the grid's
  current layers and write the aged mesh into the building.

The frame handler recomputes everything from the pipeline on the next frame change; these tools are
for trying one step by hand, as in the thesis' Houdini network.
"""

from __future__ import annotations

import bpy
import numpy as np

from ...core.errors import ProcAgeError
from ...core.schema import Node, get_node_type
from ...core.state import LAYERS, State
from .. import bridge, prefs
from ..timeline import display, handlers, runtime
from ..ui import hooks, poll, props, schema_props
from .generated import NodeOperator, register_operators, unregister_operators

GRID_SUFFIX = " Grid"
SIM_TOOLS = ("ruin_shield", "rain_cast", "cascade", "corrode", "collapse", "stain", "growth")
AGING_TOOLS = ("deepening", "peeling", "no_insert")
TOOLS = ("subdivide_grid", "transfer_support", *SIM_TOOLS, *AGING_TOOLS)

_classes: list[type] = []


# ---------------------------------------------------------------------------------------- helpers
def building_of_context(context):
    """The building the tools act on: the active object, or the building of the active grid object."""
    return runtime.source_of(context.active_object)


def read_state(grid_obj, n: int) -> State | None:
    """The four layers stored on a grid object's mesh as a State, or None when any is missing or the
    point count is not ``n``."""
    me = grid_obj.data
    if len(me.vertices) != n:
        return None
    arrays = [bridge.read_point_float(me, name) for name in LAYERS]
    if any(a is None for a in arrays):
        return None
    return State(*(np.ascontiguousarray(a, dtype=np.float32) for a in arrays))


def ensure_grid_object(context, obj):
    """The grid object of building ``obj``, created (named ``<building> Grid``, parented to the building,
    hidden in renders) when missing, shown in the viewport for the building's ``display_mode``
    (props.apply_display_mode: hidden for the aged look), and the building's hide modifier
    (runtime.ensure_hide_modifier). Call from operators only, never from a frame handler."""
    grid_obj = runtime.grid_object(obj)
    if grid_obj is None:
        name = obj.name + GRID_SUFFIX
        me = bpy.data.meshes.new(name)
        grid_obj = bpy.data.objects.new(name, me)
        coll = obj.users_collection[0] if obj.users_collection else context.scene.collection
        coll.objects.link(grid_obj)
        obj.procage.grid = grid_obj.name
    st = grid_obj.procage
    st.role = "GRID"
    st.building = obj.name
    if grid_obj.parent is not obj:
        grid_obj.parent = obj
    grid_obj.matrix_parent_inverse.identity()
    grid_obj.matrix_basis.identity()
    grid_obj.hide_render = True
    props.apply_display_mode(obj)  # hidden for the aged look: it lies on the building and would z-fight
    runtime.ensure_hide_modifier(obj)  # the frame handler only uses it (it adds no data)
    from .. import shading

    mat = shading.display_material()
    if list(grid_obj.data.materials) != [mat]:
        grid_obj.data.materials.clear()
        grid_obj.data.materials.append(mat)
    return grid_obj


def _grid_node(obj):
    for item in obj.procage.nodes:
        if item.type == "subdivide_grid":
            return item
    return None


def _set_grid_node(obj, params) -> None:
    schema = get_node_type("subdivide_grid").schema
    item = _grid_node(obj)
    if item is None:
        props.add_node(obj, "subdivide_grid", params, index=props.insert_index(obj, "subdivide_grid"))
    else:
        schema_props.from_params(schema, params, props.node_params(item))
        item.enabled = True


def _current_state(orun, grid_obj, scene) -> tuple[State, int]:
    """The grid object's layers (or the pipeline's state at the current frame when they are missing) and
    the simulation frame they stand for."""
    obj = bpy.data.objects.get(orun.name)
    frame = handlers.sim_frame(obj, scene.frame_current)
    state = read_state(grid_obj, orun.run.grid.n)
    if state is None:
        state = orun.run.state(frame)
    return state, frame


# ---------------------------------------------------------------------------------------- execution
def run_subdivide_grid(context, obj, params):
    """Set the grid node of ``obj`` to ``params``, build the grid and write it with the current frame's
    layers into the grid object. Returns the grid object."""
    _set_grid_node(obj, params)
    runtime.forget(obj.name)
    orun = runtime.get(obj)
    grid_obj = ensure_grid_object(context, obj)
    bridge.write_mesh(grid_obj.data, orun.run.grid.mesh)
    handlers.show_frame(context.scene, obj, force=True)
    return grid_obj


def run_tool(context, node_type: str, params) -> str:
    """Run one step of ``node_type`` with ``params`` on the active building's grid; returns a summary."""
    obj = building_of_context(context)
    if obj is None or not runtime.is_source(obj):
        raise ProcAgeError("select a ProcAge building with a grid (run Subdivide Grid first)")
    orun = runtime.get(obj)
    run = orun.run
    grid_obj = runtime.grid_object(obj)
    if grid_obj is None:
        grid_obj = ensure_grid_object(context, obj)
        bridge.write_mesh(grid_obj.data, run.grid.mesh)
    if grid_obj.mode == "EDIT" or obj.mode == "EDIT":
        raise ProcAgeError(f"{grid_obj.name}: leave Edit Mode first")
    state, frame = _current_state(orun, grid_obj, context.scene)
    node = Node(node_type, params)
    stage = get_node_type(node_type).schema.stage
    if stage == "semantics":
        from ...core.semantics import transfer_support

        state = state.copy()
        transfer_support(run.grid, state, run.model.mesh, params)
    elif stage == "simulation":
        from ...core.simulation import Simulator

        state = Simulator(run.grid, [node], run.seed, run.occluders).step(state, frame + 1)
    elif stage == "aging":
        from ...core.aging import age_model

        aged = age_model(run.model, run.grid, state, [node], frame=frame, seed=run.seed)
        mesh = aged.mesh
        if aged.debris is not None and aged.debris.n_faces:
            from ...core.mesh import merge

            mesh = merge([aged.mesh, aged.debris])
        display.write_aged_mesh(orun, obj, mesh, state, handlers.display_layer(obj))
        orun.shown.clear()
        return f"{node_type}: aged mesh with {aged.mesh.n_faces} faces"
    else:  # pragma: no cover - TOOLS lists the stages handled above
        raise ProcAgeError(f"{node_type}: not a grid tool")
    display.write_grid_state(grid_obj, state, handlers.display_layer(obj), display.wetness_scale(run.grid))
    orun.shown.clear()
    destroyed = float(np.mean(state.composite >= 1.0)) if state.n else 0.0
    return f"{node_type}: {state.n} points, {destroyed:.1%} destroyed, mean rain {float(state.rain.mean()):.3f}"


def _node_item(obj, node_type: str):
    if obj is None:
        return None
    return next((item for item in obj.procage.nodes if item.type == node_type), None)


def _fill_unset_from_node(op, schema, obj) -> None:
    """Parameters the caller did not set come from the building's node of the same type (when it has one),
    so ``bpy.ops.procage.subdivide_grid()`` in a script uses the pipeline's own cell size."""
    item = _node_item(obj, schema.type)
    if item is None:
        if schema.type == "subdivide_grid" and not op.properties.is_property_set("cell_size"):
            op.cell_size = prefs.default_cell_size()  # a building's first grid starts at the preferred size
        return
    unset = [p for p in schema.params if not op.properties.is_property_set(p.name)]
    if not unset:
        return
    try:
        node_params = schema_props.to_params(schema, props.node_params(item))
    except ProcAgeError:
        return
    mine = schema_props.to_table(schema, op)
    theirs = schema.to_table(node_params)
    for p in unset:
        mine[p.name] = theirs[p.name]
    params, problems = schema.parse(mine, schema.type)
    if not problems:
        schema_props.from_params(schema, params, op)


class GridTool(NodeOperator):
    """What the grid, semantics, simulation and aging tool operators do (one is generated per tool:
    :func:`generated.operator_class`); they act on the active building, or the building of the active grid."""

    @classmethod
    def poll(cls, context):
        obj = building_of_context(context)
        if obj is None:
            return poll.refuse(cls, "Select a ProcAge building or its grid object")
        if cls.node_type == "subdivide_grid":
            return obj.procage.role == "BUILDING" or poll.refuse(cls, f"{obj.name} is not a ProcAge building")
        return bool(obj.procage.grid) or poll.refuse(cls, f"{obj.name} has no grid yet: Subdivide Grid first")

    def invoke(self, context, event):
        """Start from the building's node parameters when it has a node of this type."""
        obj = building_of_context(context)
        item = _node_item(obj, self.node_type)
        if item is not None:
            schema = get_node_type(item.type).schema
            try:
                schema_props.from_params(schema, schema_props.to_params(schema, props.node_params(item)), self)
            except ProcAgeError:
                pass
        return self.execute(context)

    def execute(self, context):
        schema = self.node_schema()
        try:
            _fill_unset_from_node(self, schema, building_of_context(context))
            schema_props.sync_counts(schema, self)
            params = schema_props.to_params(schema, self, schema.type)
            if schema.type == "subdivide_grid":
                obj = building_of_context(context)
                if obj is None or obj.type != "MESH" or obj.procage.role != "BUILDING":
                    raise ProcAgeError("select a ProcAge building (Add › Mesh › ProcAge Building, or Make Ageable)")
                if obj.mode == "EDIT":
                    raise ProcAgeError(f"{obj.name}: leave Edit Mode first")
                grid_obj = run_subdivide_grid(context, obj, params)
                self.report({"INFO"}, f"{grid_obj.name}: {len(grid_obj.data.vertices):,} grid points")
            else:
                self.report({"INFO"}, run_tool(context, schema.type, params))
        except ProcAgeError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        return {"FINISHED"}

    def draw(self, context):
        schema_props.draw_params(self.layout, self.node_schema(), self)


# ---------------------------------------------------------------------------------------- panel hooks
def _tool_buttons(layout, names) -> None:
    row = layout.row(align=True)
    flow = row.grid_flow(columns=2, even_columns=True, align=True)
    for name in names:
        try:
            label = get_node_type(name).schema.label or name
        except KeyError:
            continue
        flow.operator(f"procage.{name}", text=label)


def draw_grid(layout, context, obj) -> None:
    """Grid panel hook: build or refresh the grid object."""
    layout.operator("procage.subdivide_grid", text="Subdivide Grid", icon="MESH_GRID")


def draw_semantics(layout, context, obj) -> None:
    """Semantics panel hook: run the support transfer once on the grid."""
    layout.operator("procage.transfer_support", icon="GROUP_VERTEX")


def draw_simulation(layout, context, obj) -> None:
    """Simulation panel hook: the one-step tools (the panel itself draws seed, frame range and live toggle)."""
    box = layout.box()
    box.label(text="Run one step on the grid", icon="PHYSICS")
    _tool_buttons(box, SIM_TOOLS)


def draw_aging(layout, context, obj) -> None:
    """Aging panel hook: apply one technique to the building."""
    box = layout.box()
    box.label(text="Apply one technique", icon="MOD_DECIM")
    _tool_buttons(box, AGING_TOOLS)


PANEL_HOOKS = (("grid", draw_grid), ("semantics", draw_semantics), ("simulation", draw_simulation),
               ("aging", draw_aging))
"""The panel hooks this module provides (ui/hooks.py)."""


def register():
    """Register one operator per tool whose node type exists, and the panel hooks."""
    _classes[:] = register_operators(GridTool, TOOLS)
    for panel, fn in PANEL_HOOKS:
        hooks.provide(panel, fn)


def unregister():
    """Unregister the tool operators and the panel hooks."""
    for panel, fn in PANEL_HOOKS:
        hooks.withdraw(panel, fn)
    unregister_operators(_classes)
