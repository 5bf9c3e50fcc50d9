"""What the artist edits instead of text: list parameters as rows (UIList data, add/remove/move), symbol pickers
offering the building's own symbols, and weak points placed in the viewport read by the simulation."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
mathutils = pytest.importorskip("mathutils")


def _node(obj, node_type):
    return next(n for n in obj.procage.nodes if n.type == node_type)


def test_list_parameters_are_rows_with_add_remove_and_move(m, blender):
    bpy.ops.procage.add_building(preset="mudbrick_house")
    obj = bpy.context.active_object
    node = _node(obj, "peeling")
    group = m.props.node_params(node)
    schema = m.schema.get_node_type("peeling").schema
    rows = group.layers
    assert group.bl_rna.properties["layers"].type == "COLLECTION" and len(rows) >= 2
    before = m.schema_props.to_params(schema, group).layers
    assert [dict(t)["name"] for t in before] == [r.text.split('"')[1] for r in rows]  # one TOML table per row
    path = group.path_from_id("layers")
    edit = bpy.ops.procage.table_edit
    args = {"id_type": "Object", "id_name": obj.name, "data_path": path}
    assert edit(action="DOWN", index=0, **args) == {"FINISHED"}
    moved = m.schema_props.to_params(schema, group).layers
    assert moved[0] == before[1] and moved[1] == before[0] and group.layers_index == 1
    assert edit(action="ADD", index=1, **args) == {"FINISHED"}
    assert len(group.layers) == len(before) + 1 and group.layers[2].text == group.layers[1].text
    assert edit(action="REMOVE", index=2, **args) == {"FINISHED"}
    assert m.schema_props.to_params(schema, group).layers == moved
    assert edit(action="UP", index=1, **args) == {"FINISHED"}
    assert m.schema_props.to_params(schema, group).layers == before
    # a bad row is the core's error naming the parameter
    group.layers[0].text = "not a table"
    with pytest.raises(m.errors.ProblemList, match="layers"):
        m.schema_props.to_params(schema, group)


def test_weak_point_tables_round_trip_through_rows(m, blender):
    bpy.ops.procage.add_building(preset="mudbrick_house")
    obj = bpy.context.active_object
    group = m.props.node_params(_node(obj, "ruin_shield"))
    schema = m.schema.get_node_type("ruin_shield").schema
    params = m.schema_props.to_params(schema, group)
    spots = [{"relative": [0.5, 0.25, 1.0], "radius": 0.4, "damage": 0.9}, {"position": [1.0, -2.5, 0.5],
                                                                            "radius": 1e-05}]
    table = schema.to_table(params)
    table["weak_points"] = spots
    m.schema_props.from_params(schema, table, group)
    assert len(group.weak_points) == 2 and group.weak_points[0].text.startswith("{relative = [0.5, 0.25, 1.0]")
    back = m.schema_props.to_params(schema, group).weak_points
    assert back == schema.make(weak_points=spots).weak_points


def test_symbol_pickers_offer_the_buildings_symbols_several_at_once(m, blender):
    pickers = blender.mod("procage_addon.ui.pickers")
    bpy.ops.procage.add_building(preset="mudbrick_house")
    obj = bpy.context.active_object
    offered = pickers.building_symbols(obj)
    faces = set(m.models.model_of(obj).mesh.symbol_counts())
    assert faces - {""} <= set(offered) and "tile" in offered and "*" not in offered
    items = pickers.symbol_items(None, bpy.context)
    assert items[0][0] == "*" and [i[0] for i in items[1:]] == offered[:31]
    assert all(i[2] for i in items)
    grid = _node(obj, "subdivide_grid")
    path = m.props.node_params(grid).path_from_id("input")
    assert pickers.is_symbol_param(next(p for p in m.schema.get_node_type("subdivide_grid").schema.params
                                        if p.name == "input"))
    assert not pickers.is_symbol_param(next(p for p in m.schema.get_node_type("choose").schema.params
                                            if p.name == "symbols"))
    assert bpy.ops.procage.symbols_pick(object_name=obj.name, data_path=path, symbols={"wall", "tile"}) == {
        "FINISHED"}
    order = [s for s in offered if s in ("wall", "tile")]
    assert m.props.node_params(grid).input == ", ".join(order)
    assert m.props.pipeline_from_object(obj).stage("grid")[0].params.input == tuple(order)
    assert bpy.ops.procage.symbols_pick(object_name=obj.name, data_path=path, symbols={"*", "wall"}) == {
        "FINISHED"}
    assert m.props.node_params(grid).input == "*"


def test_weak_points_placed_in_the_viewport_start_damaged(m, blender, building_with_grid):
    obj = building_with_grid(0)
    grid = bpy.data.objects[obj.procage.grid]
    co = np.empty(len(grid.data.vertices) * 3)
    grid.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    spot = co[len(co) // 2]
    obj.location = (3.0, -1.0, 0.0)  # the empty's world position is taken into the building's frame
    bpy.context.view_layer.update()
    bpy.context.scene.cursor.location = obj.matrix_world @ mathutils.Vector(spot)
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.procage.weak_point_add(radius=0.3, damage=0.7) == {"FINISHED"}
    empty = next(o for o in bpy.data.objects if o.procage.role == "WEAK_POINT")
    assert empty.empty_display_size == pytest.approx(0.3) and empty.parent is obj
    placed = m.props.viewport_weak_points(obj)
    assert len(placed) == 1 and np.allclose(placed[0]["position"], spot, atol=1e-5)
    assert placed[0]["radius"] == pytest.approx(0.3) and placed[0]["damage"] == pytest.approx(0.7)
    ruin = m.props.pipeline_from_object(obj).stage("simulation")
    ruin = next(n for n in ruin if n.type == "ruin_shield")
    assert ruin.params.weak_points[-1] == m.schema.get_node_type("ruin_shield").schema.make(
        weak_points=placed).weak_points[0]
    runtime = blender.mod("procage_addon.timeline.runtime")
    key = runtime.param_hash(obj)
    assert bpy.ops.procage.bake(frame_start=1, frame_end=1) == {"FINISHED"}
    bpy.context.scene.frame_set(1)
    comp = m.bridge.read_point_float(grid.data, "composite")
    # a spot weakens the share of each point's cell its disc covers: cells wholly inside it start at the damage
    cell = runtime.peek(obj.name).run.grid.cell_size
    dist = np.linalg.norm(co - spot, axis=1)
    whole, near = dist <= 0.3 - cell, dist <= 0.29
    assert whole.sum() >= 1 and (comp[whole] >= 0.7 - 1e-6).all()
    assert near.sum() >= 3 and (comp[near] > 0.0).all()
    empty.location.x += 1.0  # moving it changes the parameters: the cache is outdated
    bpy.context.view_layer.update()
    assert runtime.param_hash(obj) != key
    # the Simulation panel lists it
    log = []
    wp = blender.mod("procage_addon.ops.weak_points")

    class L:
        def __getattr__(self, name):
            return lambda *a, **k: (log.append((name, a, k)), L())[1]
    wp.draw_weak_points(L(), bpy.context, obj)
    assert any(x[0] == "prop" and x[1][1] == "damage" for x in log)


def test_list_rows_are_summarised_for_the_list(m, blender):
    tables = blender.mod("procage_addon.ui.tables")
    text = tables.row_text({"relative": [0.5, 0.25, 1.0], "radius": 0.4, "damage": 0.9})
    assert text == "{relative = [0.5, 0.25, 1.0], radius = 0.4, damage = 0.9}"
    assert tables.row_summary(text) == "relative 0.5 0.25 1 · radius 0.4 · damage 0.9"
    assert tables.row_summary("not a table") == "not a table"
