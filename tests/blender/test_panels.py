"""The sidebar panels drawn through a recording layout: every part of the stack, the panel hooks, the grid
estimate, the simulation settings and the semantics table."""

from __future__ import annotations

import pytest

bpy = pytest.importorskip("bpy")


class _OpProps:
    def __init__(self, rna):
        object.__setattr__(self, "_rna", rna)

    def __setattr__(self, name, value):
        assert name in self._rna.properties.keys(), f"{self._rna.identifier} has no property {name!r}"


class _Layout:
    """Records a panel's drawing and checks every property, operator and menu it names exists."""

    SETTABLE = {"active", "alert", "enabled", "use_property_split", "use_property_decorate", "scale_y",
                "operator_context"}

    def __init__(self, log):
        object.__setattr__(self, "log", log)

    def __setattr__(self, name, value):
        assert name in self.SETTABLE, name

    def _child(self, *args, **kwargs):
        return _Layout(self.log)

    row = column = box = split = grid_flow = column_flow = _child

    def label(self, text="", **kwargs):
        self.log.append(("label", text))

    def separator(self, **kwargs):
        pass

    def prop(self, data, name, **kwargs):
        assert name in data.bl_rna.properties.keys(), f"{data.bl_rna.identifier} has no property {name!r}"
        self.log.append(("prop", name))

    def prop_search(self, data, name, search_data, search_name, **kwargs):
        self.prop(data, name)
        assert search_name in search_data.bl_rna.properties.keys()

    def operator(self, idname, **kwargs):
        mod, name = idname.split(".")
        assert name in dir(getattr(bpy.ops, mod)), idname
        self.log.append(("operator", idname))
        return _OpProps(getattr(getattr(bpy.ops, mod), name).get_rna_type())

    def operator_menu_enum(self, idname, prop, **kwargs):
        self.operator(idname)

    def menu(self, menu_id, **kwargs):
        assert hasattr(bpy.types, menu_id), menu_id
        self.log.append(("menu", menu_id))

    def panel_prop(self, data, name, **kwargs):
        self.prop(data, name)
        return _Layout(self.log), (_Layout(self.log) if getattr(data, name) else None)

    def template_list(self, list_id, _name, data, coll, active_data, active_prop, **kwargs):
        assert hasattr(bpy.types, list_id)
        assert coll in data.bl_rna.properties.keys() and active_prop in active_data.bl_rna.properties.keys()


def _draw_all(m, blender, obj):
    import types

    panels = blender.mod("procage_addon.ui.panels")
    hooks = blender.mod("procage_addon.ui.hooks")
    ctx = types.SimpleNamespace(active_object=obj, object=obj, mode="OBJECT", scene=bpy.context.scene)
    log = []
    names = ("building", "grid", "semantics", "simulation", "cache", "aging", "display")
    saved = dict(hooks.HOOKS)
    for name in names:  # draw our panels only, recording which hooks they call
        hooks.HOOKS.setdefault(name, lambda layout, context, o, name=name: log.append(("hook", name)))
    try:
        for cls in (*panels.PANELS, *panels.MENUS.values(), panels.PROCAGE_MT_object):
            if getattr(cls, "poll", None) is None or cls.poll(ctx):
                cls.draw(types.SimpleNamespace(layout=_Layout(log)), ctx)
    finally:
        hooks.HOOKS.clear()
        hooks.HOOKS.update(saved)
    return log


def test_panels_draw_every_part_of_the_stack(m, blender):
    bpy.ops.procage.add_building(preset="mudbrick_house", scenario="none")
    obj = bpy.context.active_object
    bpy.ops.procage.node_add(node_type="subdivide_grid")
    log = _draw_all(m, blender, obj)
    drawn = [x[1] for x in log if x[0] == "prop"]
    assert drawn.count("expanded") == len(obj.procage.nodes)  # one box header per node
    assert drawn.count("sections") == 0 and "symbol" in drawn  # sections drawn as rows, not as one field
    assert ("operator", "procage.node_add") in log and ("operator", "procage.section_edit") in log
    labels = " ".join(x[1] for x in log if x[0] == "label")
    assert "points at 0.1 m" in labels and "MB per cached frame" in labels  # the grid estimate
    estimate = blender.mod("procage_addon.ui.estimate")
    full = m.models.model_of(obj).mesh  # the facade faces the grid cuts, not the realized inserts
    expect = blender.mod("core.grid").estimate_points(full, 0.1)
    assert f"≈ {expect:,} points at 0.1 m" in labels
    roof_only = blender.mod("core.grid").estimate_points(full.subset(full.select(["roof"])), 0.1)
    assert estimate.grid_estimate(obj, 0.1, ("roof",)) == roof_only < expect
    # a plain mesh offers Make Ageable; nothing at all still draws the Building panel
    bpy.ops.mesh.primitive_cube_add(size=2.0)
    log = _draw_all(m, blender, bpy.context.active_object)
    assert ("operator", "procage.make_ageable") in log
    _draw_all(m, blender, None)


@pytest.mark.parametrize("preset", ["mudbrick_house", "cga_example", "shed_house", "roof_test"])
def test_grid_estimate_is_within_15_percent_of_the_built_grid(m, blender, preset):
    estimate = blender.mod("procage_addon.ui.estimate")
    bpy.ops.procage.add_building(preset=preset)
    obj = bpy.context.active_object
    cell, symbols = estimate.grid_settings(obj)
    est = estimate.grid_estimate(obj, cell, symbols)
    assert bpy.ops.procage.subdivide_grid() == {"FINISHED"}
    built = len(bpy.data.objects[obj.procage.grid].data.vertices)
    assert abs(est - built) <= 0.15 * built, (est, built)


def test_grid_estimate_of_an_imported_cityjson_building(m, blender):
    import os

    path = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "data", "cityjson",
                        "rotterdam_one.json")
    if not os.path.exists(path):
        pytest.skip("shared CityJSON data not present")
    estimate = blender.mod("procage_addon.ui.estimate")
    assert bpy.ops.procage.import_cityjson(filepath=os.path.abspath(path)) == {"FINISHED"}
    obj = bpy.context.selected_objects[0]
    bpy.context.view_layer.objects.active = obj
    cell, symbols = estimate.grid_settings(obj)
    est = estimate.grid_estimate(obj, cell, symbols)
    assert bpy.ops.procage.subdivide_grid() == {"FINISHED"}
    built = len(bpy.data.objects[obj.procage.grid].data.vertices)
    assert abs(est - built) <= 0.15 * built, (est, built)


def test_panel_hooks(m, blender):
    hooks = blender.mod("procage_addon.ui.hooks")
    bpy.ops.procage.add_building(preset="mudbrick_house")
    calls = []
    hooks.set_hook("cache", lambda layout, context, obj: calls.append(obj.name))
    try:
        log = _draw_all(m, blender, bpy.context.active_object)
    finally:
        hooks.set_hook("cache", None)
    assert calls == ["mudbrick_house"]
    assert [x[1] for x in log if x[0] == "hook"] == ["building", "grid", "semantics", "simulation", "aging",
                                                      "display"]
    # without a hook set, the one a module provides (ui/hooks.provide in its register()) is found
    for name in ("simulation", "cache"):
        fn = hooks.hook(name)
        if fn is not None:
            assert fn.__name__ == f"draw_{name}" and fn.__module__.startswith(blender.package)
    hooks.set_hook("display", lambda layout, context, obj: 1 / 0)  # a failing hook shows an error label
    try:
        log = _draw_all(m, blender, bpy.context.active_object)
    finally:
        hooks.set_hook("display", None)
    assert any(x[0] == "label" and "ZeroDivisionError" in x[1] for x in log)


def _draw_panel(blender, name, obj):
    import types

    panels = blender.mod("procage_addon.ui.panels")
    cls = getattr(panels, f"PROCAGE_PT_{name}")
    ctx = types.SimpleNamespace(active_object=obj, object=obj, mode="OBJECT", scene=bpy.context.scene)
    log = []
    cls.draw(types.SimpleNamespace(layout=_Layout(log)), ctx)
    return log


def _labels(log):
    return [x[1] for x in log if x[0] == "label"]


def test_simulation_panel_shows_seed_frame_range_and_live(m, blender):
    bpy.ops.procage.add_building(preset="mudbrick_house")
    obj = bpy.context.active_object
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 3, 42
    log = _draw_panel(blender, "simulation", obj)
    drawn = [x[1] for x in log if x[0] == "prop"]
    for name in ("seed", "frame_start", "frame_end", "live"):
        assert name in drawn, name
    assert drawn.count("expanded") == len(m.props.pipeline_from_object(obj).stage("simulation"))
    assert "simulation frames 3–42 (scene range)" in _labels(log)
    assert "aging stack from general_degradation" in _labels(log)
    obj.procage.frame_offset = 2
    assert "simulation frames 1–40 (scene range)" in _labels(_draw_panel(blender, "simulation", obj))
    bake = blender.mod("procage_addon.timeline.bake")
    assert bake.NO_SIMULATION not in _labels(log)
    # without a simulation step the panel says nothing will change
    while m.props.pipeline_from_object(obj).stage("simulation"):
        i = next(i for i, n in enumerate(obj.procage.nodes) if m.props.stage_of(n.type) == "simulation")
        assert bpy.ops.procage.node_remove(index=i) == {"FINISHED"}
    assert bake.NO_SIMULATION in _labels(_draw_panel(blender, "simulation", obj))
    assert bake.simulation_warning(obj) == f"{obj.name}: {bake.NO_SIMULATION}"


def test_semantics_panel_shows_materials_and_adds_the_suggested_aging(m, blender):
    bpy.ops.procage.add_building(preset="mudbrick_house")
    obj = bpy.context.active_object
    panels = blender.mod("procage_addon.ui.panels")
    rows = {r["symbol"]: r for r in panels.semantics_rows(obj)}
    counts = m.models.model_of(obj).mesh.symbol_counts()
    assert {s: r["faces"] for s, r in rows.items()} == counts
    presets = {"wall": "plaster", "tile": "roof_tile", "window": "window", "door": "door"}  # general_degradation
    for sym, preset in presets.items():
        r = rows[sym]
        assert r["preset"] == preset and r["error"] == "", r
        assert r["technique"] == m.semantics.load_material(preset).technique
        assert r["present"], r  # the scenario's aging nodes cover every material's technique
    assert rows["ground"]["preset"] == "" and rows["ground"]["technique"] == ""
    log = _draw_panel(blender, "semantics", obj)
    assert f"wall: {counts['wall']} faces → plaster → peeling" in _labels(log)
    assert ("operator", "procage.technique_add") not in log
    # without the peeling node the panel offers it, and the button adds it for the walls
    i = next(i for i, n in enumerate(obj.procage.nodes) if n.type == "peeling")
    bpy.ops.procage.node_remove(index=i)
    assert not {r["symbol"]: r for r in panels.semantics_rows(obj)}["wall"]["present"]
    assert ("operator", "procage.technique_add") in _draw_panel(blender, "semantics", obj)
    assert bpy.ops.procage.technique_add(symbol="wall") == {"FINISHED"}
    pipeline = m.props.pipeline_from_object(obj)
    peel = [n for n in pipeline.stage("aging") if n.type == "peeling"]
    assert len(peel) == 1 and peel[0].params == m.semantics.load_material("plaster").aging_node(("wall",)).params
    assert [n.schema.stage for n in pipeline.nodes][-len(pipeline.stage("aging")):] == ["aging"] * len(
        pipeline.stage("aging"))
    assert {r["symbol"]: r for r in panels.semantics_rows(obj)}["wall"]["present"]
    assert bpy.ops.procage.technique_add(symbol="wall") == {"CANCELLED"}  # present already: nothing doubled
    assert len([n for n in obj.procage.nodes if n.type == "peeling"]) == 1
    with pytest.raises(RuntimeError, match="no material node covers symbol 'ground'"):
        bpy.ops.procage.technique_add(symbol="ground")
