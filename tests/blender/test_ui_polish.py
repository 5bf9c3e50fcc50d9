"""The artist's UI details: the grid object never hides the aged building, short node labels with the whole
description as tooltip, sub-panels, poll messages, the Object menu, enum descriptions and the preferences."""

from __future__ import annotations

import types

import pytest

bpy = pytest.importorskip("bpy")


def test_the_grid_object_is_hidden_for_the_aged_look_and_drawn_in_front_for_the_layer_view(
        m, blender, building_with_grid):
    obj = building_with_grid(2)
    grid = bpy.data.objects[obj.procage.grid]
    assert obj.procage.display_mode == "AGED"
    assert grid.hide_viewport and grid.hide_render  # no z-fighting with the building after a bake
    obj.procage.display_mode = "LAYER"
    assert not grid.hide_viewport and grid.show_in_front and grid.hide_render
    obj.procage.display_mode = "AGED"
    assert grid.hide_viewport and not grid.show_in_front
    # a grid made again keeps the building's choice
    obj.procage.display_mode = "LAYER"
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.procage.subdivide_grid() == {"FINISHED"}
    assert not bpy.data.objects[obj.procage.grid].hide_viewport
    # a file whose grid was left visible opens with the aged look unobstructed
    obj.procage.display_mode = "AGED"
    grid = bpy.data.objects[obj.procage.grid]
    grid.hide_viewport = False
    name = obj.name
    bpy.ops.wm.save_mainfile()
    bpy.ops.wm.open_mainfile(filepath=bpy.data.filepath)
    obj = bpy.data.objects[name]
    assert bpy.data.objects[obj.procage.grid].hide_viewport
    items = obj.procage.bl_rna.properties["display_mode"].enum_items
    assert {i.identifier for i in items} == {"AGED", "LAYER"} and all(i.description for i in items)


def test_node_labels_are_short_and_never_cut_inside_a_word(m, blender):
    panels = blender.mod("procage_addon.ui.panels")
    for schema in m.schema_props.all_schemas():
        text = panels.short_label(schema.description)
        assert len(text) <= panels.SHORT_LABEL + 1, text
        full = " ".join(schema.description.split())
        shown = text.removesuffix("…")
        assert full.startswith(shown), (text, schema.type)
        after = full[len(shown):len(shown) + 1]
        assert not after.isalnum(), f"{schema.type}: {text!r} cuts a word of {full!r}"
        props = types.SimpleNamespace(node_type=schema.type)
        assert panels.PROCAGE_OT_node_info.description(bpy.context, props) == schema.description
    assert panels.short_label("Add a box solid (CGA's primitive) whose corner is the minimum corner.") == \
        "Add a box solid"
    assert panels.short_label("word " * 30).endswith("word…")


def test_cache_and_display_are_sub_panels(m, blender):
    panels = blender.mod("procage_addon.ui.panels")
    top = [p for p in panels.PANELS if not getattr(p, "bl_parent_id", "")]
    assert [p.bl_label for p in top] == ["Building", "Grid", "Semantics", "Simulation", "Aging"]
    assert panels.PROCAGE_PT_cache.bl_parent_id == "PROCAGE_PT_simulation"
    assert panels.PROCAGE_PT_display.bl_parent_id == "PROCAGE_PT_aging"
    for p in panels.PANELS:
        assert hasattr(bpy.types, p.__name__)


def _procage_operators():
    for name in dir(bpy.types):
        if name.startswith("PROCAGE_OT_"):
            yield getattr(bpy.types, name)


def test_every_operator_that_can_be_greyed_out_says_why(m, blender, monkeypatch):
    contexts = [types.SimpleNamespace(active_object=None, mode="OBJECT", scene=bpy.context.scene),
                types.SimpleNamespace(active_object=None, mode="EDIT_CURVE", scene=bpy.context.scene)]
    bpy.ops.object.empty_add()
    contexts.append(types.SimpleNamespace(active_object=bpy.context.active_object, mode="OBJECT",
                                          scene=bpy.context.scene))
    checked = 0
    for cls in _procage_operators():
        if "poll" not in dir(cls):
            continue
        for ctx in contexts:
            said: list[str] = []
            monkeypatch.setattr(cls, "poll_message_set", classmethod(lambda c, msg, *a, said=said: said.append(msg)),
                                raising=False)
            try:
                ok = cls.poll(ctx)
            except AttributeError:  # a poll reading what the fake context lacks
                continue
            if not ok:
                checked += 1
                assert said and said[-1], f"{cls.__name__}.poll says nothing when it fails"
    assert checked >= 10


def test_the_object_menu_has_the_procage_entries(m, blender):
    panels = blender.mod("procage_addon.ui.panels")
    assert panels.object_menu in bpy.types.VIEW3D_MT_object.draw._draw_funcs
    assert hasattr(bpy.types, "PROCAGE_MT_object")


def _structs():
    """Every procage operator's properties and every property group reachable from ``Object.procage``."""
    for name in dir(bpy.ops.procage):
        yield getattr(bpy.ops.procage, name).get_rna_type()
    todo, seen = [bpy.types.Object.bl_rna.properties["procage"].fixed_type], set()
    while todo:
        rna = todo.pop()
        if rna.identifier in seen:
            continue
        seen.add(rna.identifier)
        yield rna
        todo += [p.fixed_type for p in rna.properties if p.type in ("POINTER", "COLLECTION")
                 and p.fixed_type is not None and p.fixed_type.identifier.startswith("PROCAGE")]


def test_every_enum_item_has_a_description(m, blender):
    seen = 0
    for rna in _structs():
        for prop in rna.properties:
            if prop.type != "ENUM" or prop.identifier == "rna_type":
                continue
            for item in prop.enum_items:
                seen += 1
                where = f"{rna.identifier}.{prop.identifier}: item {item.identifier}"
                assert item.description, f"{where} has no description"
    assert seen > 20
    for fn in (m.ops_building._presets, m.ops_building._scenarios, m.ageable.scenario_items):  # items callbacks
        assert all(len(item) >= 3 and item[2] for item in fn(None, bpy.context))


def test_preferences_are_used(m, blender, tmp_path, building_with_grid):
    prefs = blender.mod("procage_addon.prefs")
    runtime = blender.mod("procage_addon.timeline.runtime")
    aged = blender.mod("procage_addon.timeline.aged")
    p = prefs.get()
    assert p is not None and type(p).__name__ == "PROCAGE_AP_preferences"
    try:
        p.cache_root = str(tmp_path / "root")
        p.kept_frames_mb = 64
        p.default_cell_size = 0.25
        assert aged.AGED_CACHE_BYTES == 64 * 2**20
        bpy.ops.procage.add_building(preset="mudbrick_house", scenario="none")
        obj = bpy.context.active_object
        assert obj.procage.cache_dir == ""
        assert runtime.cache_folder(obj)[0] == str(tmp_path / "root" / obj.name)
        assert bpy.ops.procage.node_add(node_type="subdivide_grid") == {"FINISHED"}
        node = next(n for n in obj.procage.nodes if n.type == "subdivide_grid")
        assert node.subdivide_grid.cell_size == pytest.approx(0.25)
        # Subdivide Grid on a building without a grid node starts at the preferred size too
        bpy.ops.procage.add_building(preset="shed_house", scenario="none")
        other = bpy.context.active_object
        assert bpy.ops.procage.subdivide_grid() == {"FINISHED"}
        node = next(n for n in other.procage.nodes if n.type == "subdivide_grid")
        assert node.subdivide_grid.cell_size == pytest.approx(0.25)
    finally:
        p.cache_root = ""
        p.kept_frames_mb = prefs.DEFAULT_KEPT_MB
        p.default_cell_size = prefs.DEFAULT_CELL_SIZE
    assert runtime.CACHE_ROOT == "//procage_cache" and aged.AGED_CACHE_BYTES == 512 * 2**20


def test_the_layer_view_shows_the_colours_of_the_frame_scrubbed_to_while_the_grid_was_hidden(
        m, blender, building_with_grid):
    import numpy as np

    bridge = blender.mod("procage_addon.bridge")
    obj = building_with_grid(3)
    grid = bpy.data.objects[obj.procage.grid]
    scene = bpy.context.scene

    def colors(me):
        out = np.empty(len(me.vertices) * 4, np.float32)
        me.attributes[bridge.COLOR_ATTR].data.foreach_get("color", out)
        return out.reshape(-1, 4)

    def expected(me):
        return bridge.layer_colors(bridge.read_point_float(me, "composite"))

    scene.frame_set(1)
    scene.frame_set(3)  # scrubbed with the aged look: the hidden grid's colours are left as they were
    assert grid.hide_viewport
    # the building's colour attribute (the solid view's attribute colours) follows the frame all the same
    np.testing.assert_array_equal(colors(obj.data), expected(obj.data))
    obj.procage.display_mode = "LAYER"  # the grid is drawn now, in the colours of frame 3
    np.testing.assert_array_equal(colors(grid.data), expected(grid.data))
    scene.frame_set(2)
    np.testing.assert_array_equal(colors(grid.data), expected(grid.data))
    np.testing.assert_array_equal(colors(obj.data), expected(obj.data))
