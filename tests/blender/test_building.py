"""Generated properties, the pipeline stack, Add Building, regeneration, undo, and the grammar tools on
selected faces of a plain mesh."""

from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
import mathutils  # noqa: E402  (only importable once bpy is)


# ---------------------------------------------------------------------------------------- schema → properties
def _all_kinds(schema):
    P = schema.Param
    return schema.NodeSchema("test_all_kinds", "facade", "All Kinds", "one parameter of every kind", (
        P("length", "float", 2.5, "a length", min=0.0, max=100.0, unit="m"),
        P("angle", "float", 30.0, "an angle", min=-90.0, max=90.0, unit="deg"),
        P("ratio", "float", 0.8, "a plain number"),
        P("count", "int", 3, "a count", min=1, max=10),
        P("flag", "bool", True, "a flag"),
        P("label", "str", "wall", "a string"),
        P("axis", "enum", "Y", "an axis", choices=("X", "Y", "Z")),
        P("offset", "vec3", (0.1, 0.2, -0.3), "an offset", unit="m"),
        P("turn", "vec3", (0.0, 45.0, 90.0), "a rotation", unit="deg"),
        P("weights", "floats", (1.0, 2.5), "numbers"),
        P("input", "strs", ("wall", "door wall"), "symbols"),
        P("width", "size", "1r", "a size"),
        P("sections", "sections", ({"size": 2, "symbol": "a"}, {"size": "1r", "symbol": ""}), "sections"),
        P("layers", "table", {"plaster": [0.0, 0.3], "brick": [0.3, 1.0]}, "a table"),
        P("steps", "tables", ({"a": 1}, {"b": "x"}), "tables"),
    ))


@pytest.fixture
def kinds(m):
    schema = _all_kinds(m.schema)
    cls = type("PROCAGE_PG_test_all_kinds", (bpy.types.PropertyGroup,),
               {"__annotations__": m.schema_props.annotations(schema)})
    bpy.utils.register_class(cls)
    bpy.types.Scene.procage_test = bpy.props.PointerProperty(type=cls)
    try:
        yield schema, bpy.context.scene.procage_test
    finally:
        del bpy.types.Scene.procage_test
        bpy.utils.unregister_class(cls)


def test_property_types_follow_the_schema(kinds):
    schema, pg = kinds
    rna = pg.bl_rna.properties
    assert (rna["length"].type, rna["length"].subtype, rna["length"].hard_min, rna["length"].hard_max) == (
        "FLOAT", "DISTANCE", 0.0, 100.0)
    assert rna["angle"].subtype == "ANGLE"
    assert rna["angle"].hard_max == pytest.approx(math.radians(90.0))
    assert (rna["count"].type, rna["count"].hard_min, rna["count"].hard_max) == ("INT", 1, 10)
    assert rna["flag"].type == "BOOLEAN" and rna["label"].type == "STRING"
    assert rna["axis"].type == "ENUM" and [i.identifier for i in rna["axis"].enum_items] == ["X", "Y", "Z"]
    assert (rna["offset"].array_length, rna["offset"].subtype) == (3, "XYZ_LENGTH")
    assert rna["turn"].subtype == "EULER"
    assert rna["weights"].type == "STRING" and rna["input"].type == "STRING"
    assert rna["width"].type == "FLOAT" and rna["width_relative"].type == "BOOLEAN"
    assert rna["sections"].type == "COLLECTION" and rna["sections"].fixed_type.identifier == "PROCAGE_PG_section"
    assert rna["layers"].type == "STRING"
    assert rna["length"].description == "a length"


def test_defaults_round_trip_exactly(kinds, m):
    schema, pg = kinds
    m.schema_props.fill_defaults(schema, pg)
    defaults = schema.make(**{p.name: p.default for p in schema.params})  # the coerced defaults
    assert m.schema_props.to_params(schema, pg) == defaults


def test_from_params_then_to_params_is_identity(kinds, m):
    schema, pg = kinds
    params = schema.make(length=7.25, angle=-12.5, ratio=0.1, count=10, flag=False, label="roof", axis="Z",
                         offset=[1.5, -2.0, 0.001], turn=[10.0, 0.0, -33.3], weights=[0.25, 1e-05, 3.0],
                         input=["tile"], width=0.8,
                         sections=[{"size": "2r", "symbol": "x"}, {"size": 0.3, "symbol": "y"}],
                         layers={"a": [1, 2]}, steps=[{"k": {"n": 1}}])
    m.schema_props.from_params(schema, params, pg)
    assert m.schema_props.to_params(schema, pg) == params
    assert math.isclose(pg.angle, math.radians(-12.5), rel_tol=1e-6)  # Blender stores radians
    assert (len(pg.sections), pg.sections[0].relative, pg.sections[1].value) == (2, True, pytest.approx(0.3))
    table = m.schema_props.to_table(schema, pg)
    assert table["width"] == 0.8 and table["sections"][0]["size"] == "2.0r"


def test_fractions_and_the_repeat_group_survive_the_panel_rows(kinds, m):
    # CGA sizes a preset may hold: the rows show them (' and * toggles) and give the same sections back
    schema, pg = kinds
    m.schema_props.fill_defaults(schema, pg)
    sections = [{"size": 1.0, "symbol": "a"},
                {"repeat": [{"size": "~1", "symbol": "w"}, {"size": 0.2, "symbol": "p"},
                            {"size": "'0.1", "symbol": "q"}]},
                {"size": "'0.25", "symbol": "b"}]
    params = schema.make(**{**{p.name: getattr(m.schema_props.to_params(schema, pg), p.name) for p in schema.params},
                            "sections": sections})
    m.schema_props.from_params(schema, params, pg)
    rows = [(r.value, r.relative, r.fraction, r.repeat, r.symbol) for r in pg.sections]
    assert rows == [(1.0, False, False, False, "a"), (1.0, True, False, True, "w"),
                    (pytest.approx(0.2), False, False, True, "p"), (pytest.approx(0.1), False, True, True, "q"),
                    (0.25, False, True, False, "b")]
    assert m.schema_props.to_params(schema, pg) == params
    # a size is floating or a fraction: setting one clears the other
    pg.sections[4].relative = True
    assert (pg.sections[4].relative, pg.sections[4].fraction) == (True, False)
    pg.sections[4].fraction = True
    assert (pg.sections[4].relative, pg.sections[4].fraction) == (False, True)
    # rows marked repeat apart are two groups: refused, naming the parameter
    pg.sections[2].repeat = False
    with pytest.raises(m.errors.ProblemList, match="one repeat group per split"):
        m.schema_props.to_params(schema, pg, "obj", "nodes[0]")
    # operator arguments take the same group
    args = m.schema_props.section_args(sections)
    assert [a["repeat"] for a in args] == [False, True, True, True, False]
    assert [a["fraction"] for a in args] == [False, False, False, True, True]


def test_bad_values_are_the_cores_errors_naming_key_and_value(kinds, m):
    schema, pg = kinds
    m.schema_props.fill_defaults(schema, pg)
    # CGA: a section of size 0 is valid and never generated (issue 12)
    pg.sections[0].value = 0.0
    assert m.schema_props.to_params(schema, pg, "Cube", "nodes[3]").sections[0].size.value == 0.0
    pg.sections[0].value = 1.0
    pg.weights = "1, x"
    pg.layers = "not a table"
    with pytest.raises(m.errors.ProblemList) as err:
        m.schema_props.to_params(schema, pg)
    assert len(err.value.problems) == 2
    assert {p.key for p in err.value.problems} == {"weights", "layers"}
    with pytest.raises(m.errors.ProblemList, match="count"):
        m.schema_props.from_params(schema, {"count": 99}, pg)


def test_listeners_fire_on_changes_but_not_on_bulk_loads(kinds, m):
    schema, pg = kinds
    seen = []

    def listener(struct, context):
        seen.append(struct)

    m.listeners.add_listener(listener)
    try:
        m.schema_props.from_params(schema, schema.defaults(), pg)
        assert seen == []
        pg.length = 3.0
        pg.sections[0].symbol = "b"
        assert len(seen) == 2
    finally:
        m.listeners.remove_listener(listener)


def test_every_node_type_has_a_generated_group(m):
    for t in m.schema.node_types():
        cls = m.schema_props.group_class(t.schema)
        assert cls.is_registered, t.schema.type
        names = set(cls.bl_rna.properties.keys())
        assert {p.name for p in t.schema.params} <= names, t.schema.type


# ---------------------------------------------------------------------------------------- the stack
def _all_preset_pipelines(m):
    out = [(n, m.presets.load_building(m.presets.preset_path("buildings", n)))
           for n in m.presets.list_presets("buildings")]
    out += [(n, m.presets.load_scenario(m.presets.preset_path("scenarios", n)))
            for n in m.presets.list_presets("scenarios")]
    return out


def test_every_shipped_preset_survives_the_stack_exactly(m):
    pipelines = _all_preset_pipelines(m)
    assert pipelines, "no presets shipped"
    obj = bpy.data.objects.new("stack", bpy.data.meshes.new("stack"))
    for name, pipeline in pipelines:
        m.props.load_pipeline(obj, pipeline)
        back = m.props.pipeline_from_object(obj)
        assert len(obj.procage.nodes) == len(pipeline.nodes), name
        for i, (a, b) in enumerate(zip(back.nodes, pipeline.nodes)):
            assert (a.type, a.enabled) == (b.type, b.enabled), (name, i)
            assert a.params == b.params, (name, i, a.type)
        assert back.seed == pipeline.seed


# ---------------------------------------------------------------------------------------- add building
def _building_presets(m):
    return m.presets.list_presets("buildings")


GRAMMAR = ("mass", "component", "facade", "insert")
AGING = ("grid", "semantics", "simulation", "aging")


def _nodes(pipeline, stages=None):
    return [(n.type, n.enabled, n.params) for n in pipeline.nodes if stages is None or n.schema.stage in stages]


def test_scenarios_written_for_each_building(m):
    path = m.presets.preset_path
    found = {n: m.stacks.scenarios_for(path("buildings", n)) for n in _building_presets(m)}
    assert found["mudbrick_house"] == ["general_degradation", "weathering_marks"]
    assert found["shed_house"] == ["humidity_unprotected", "humidity_wall"]
    assert found["roof_test"] == ["roof_beams", "roof_no_beams"]
    assert found["cga_example"] == []
    assert m.stacks.scenarios_for("") == []


def test_add_building_for_each_preset(m):
    names = _building_presets(m)
    assert "mudbrick_house" in names
    stacks = m.stacks
    for name in names:
        bpy.ops.wm.read_homefile(use_empty=True)
        assert bpy.ops.procage.add_building(preset=name) == {"FINISHED"}
        obj = bpy.context.active_object
        assert obj.name == name and obj.select_get() and obj.procage.role == "BUILDING"
        building = m.presets.load_building(m.presets.preset_path("buildings", name))
        got = m.props.pipeline_from_object(obj)
        mine = m.stacks.scenarios_for(m.presets.preset_path("buildings", name))
        if mine:  # the building's own scenario, exactly: what `python -m core simulate` runs
            scenario = m.presets.load_scenario(m.presets.preset_path("scenarios", mine[0]))
            assert _nodes(got) == _nodes(scenario) and got.seed == scenario.seed
            assert obj[m.ops_building.SCENARIO_PROP] == mine[0]
            expect = m.grammar.build(scenario, scenario.seed).realize()
        else:  # the default aging stack, gridding the symbols this building has
            assert _nodes(got, GRAMMAR) == _nodes(building) and got.seed == building.seed
            model = m.grammar.build(building, building.seed)
            default = stacks.fit_grid_input(stacks.aging_pipeline(), model.mesh.symbol_counts())
            assert _nodes(got, AGING) == _nodes(default, AGING)
            expect = model.realize()
        assert {n.schema.stage for n in got.nodes} >= set(AGING), name
        assert got.stage("simulation"), name
        assert m.models.model_of(obj).mesh.select(got.stage("grid")[-1].params.input).any(), name
        assert len(obj.data.polygons) == expect.n_faces > 0
        assert m.bridge.read_mesh(obj.data).symbol_counts() == expect.symbol_counts()
        assert obj.procage.last_error == ""


def test_add_building_offers_the_shipped_rule_files_and_takes_a_rule_file_path(m, tmp_path):
    # a CGA rule file is compiled into the same grammar nodes as `python -m core build FILE.cga`
    rules = m.ops_building.rule_files()
    assert "street_house" in rules
    items = [i[0] for i in m.ops_building._presets(None, bpy.context)]
    assert "rules/street_house" in items and "mudbrick_house" in items
    path = m.ops_building.building_file("rules/street_house")
    ref = m.grammar.build(m.ops_building.load_building_file(path), None).realize()
    assert bpy.ops.procage.add_building(preset="rules/street_house", scenario="none") == {"FINISHED"}
    got = m.bridge.read_mesh(bpy.context.active_object.data)
    assert got.n_faces == ref.n_faces and got.n_points == ref.n_points
    np.testing.assert_allclose(np.sort(got.points, axis=0), np.sort(ref.points, axis=0), atol=1e-5)
    # a rule file given by path, with an error: the file, line and column are reported, nothing is added
    bad = tmp_path / "bad.cga"
    bad.write_text("Lot --> extrude(10) Mass\nMass --> comp(f) { top: Roof | side: }\n", encoding="utf-8")
    n = len(bpy.data.objects)
    with pytest.raises(RuntimeError, match=r"bad\.cga"):
        bpy.ops.procage.add_building(filepath=str(bad), scenario="none")
    assert len(bpy.data.objects) == n


def test_add_building_scenario_option(m):
    path = m.presets.preset_path
    mudbrick = m.presets.load_building(path("buildings", "mudbrick_house"))
    # none: the grammar only
    assert bpy.ops.procage.add_building(preset="mudbrick_house", scenario="none") == {"FINISHED"}
    obj = bpy.context.active_object
    assert _nodes(m.props.pipeline_from_object(obj)) == _nodes(mudbrick)
    assert obj[m.ops_building.SCENARIO_PROP] == ""
    # a scenario written for another building: its aging stages only, gridding the symbols this one has
    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.procage.add_building(preset="roof_test", scenario="general_degradation") == {"FINISHED"}
    obj = bpy.context.active_object
    got = m.props.pipeline_from_object(obj)
    roof_test = m.presets.load_building(path("buildings", "roof_test"))
    other = m.presets.load_scenario(path("scenarios", "general_degradation"))
    assert _nodes(got, GRAMMAR) == _nodes(roof_test) and got.seed == roof_test.seed
    assert [n.type for n in got.nodes if n.schema.stage in AGING] == [
        n.type for n in other.nodes if n.schema.stage in AGING]
    assert tuple(other.stage("grid")[0].params.input) == ("wall", "window", "door", "tile")
    assert tuple(got.stage("grid")[0].params.input) == ("wall", "tile")  # roof_test has no window or door
    # the building's own scenario brings its own grammar nodes too (the protective wall of 6.3)
    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.procage.add_building(preset="shed_house", scenario="humidity_wall") == {"FINISHED"}
    obj = bpy.context.active_object
    wall = m.presets.load_scenario(path("scenarios", "humidity_wall"))
    assert _nodes(m.props.pipeline_from_object(obj)) == _nodes(wall)
    assert "protective_wall" in m.bridge.read_mesh(obj.data).symbol_counts()
    # a pipeline that already ages (a whole scenario, as the batch script passes) is kept as it is
    assert m.stacks.default_stack(wall, path("buildings", "shed_house")) == (wall, "", False)
    with pytest.raises(TypeError):
        bpy.ops.procage.add_building(preset="mudbrick_house", scenario="no_such_scenario")
    with pytest.raises(m.errors.ParameterError, match="no_such_scenario"):
        m.stacks.default_stack(mudbrick, "", "no_such_scenario")


def test_unknown_preset_is_refused(m):
    with pytest.raises(TypeError):
        bpy.ops.procage.add_building(preset="no_such_house")
    with pytest.raises(RuntimeError, match="an existing TOML file"):
        bpy.ops.procage.add_building(filepath="/nonexistent/house.toml")
    assert len(bpy.data.objects) == 0


def _first(obj, node_type):
    for i, n in enumerate(obj.procage.nodes):
        if n.type == node_type:
            return i, n
    raise AssertionError(node_type)


def test_parameter_change_regenerates(m):
    bpy.ops.procage.add_building(preset="mudbrick_house")
    obj = bpy.context.active_object
    me = obj.data
    before = len(me.polygons)
    i, node = _first(obj, "repeat")
    group = m.props.node_params(node)
    group.size = group.size / 2  # finer tiles: more faces
    after = len(obj.data.polygons)
    assert obj.data is me and after > before
    assert after == m.grammar.build(m.props.pipeline_from_object(obj)).realize().n_faces
    node.enabled = False  # toggling a node regenerates too
    assert len(obj.data.polygons) < before
    node.enabled = True
    obj.procage.seed = obj.procage.seed  # the seed is a setting: regenerates, same result
    assert len(obj.data.polygons) == after


def test_bad_parameter_keeps_the_mesh_and_reports(m):
    bpy.ops.procage.add_building(preset="mudbrick_house")
    obj = bpy.context.active_object
    before = m.bridge.read_mesh(obj.data)
    i, node = _first(obj, "subdivide_facade")
    # a section of size 0 is valid CGA (never generated); a symbol no node made is the bad value here
    params = m.props.node_params(node)
    old_input = params.input
    params.input = "no_such_wall"
    err = obj.procage.last_error
    assert f"nodes[{i}].input" in err and "no_such_wall" in err
    after = m.bridge.read_mesh(obj.data)
    assert after.n_faces == before.n_faces
    np.testing.assert_array_equal(after.points, before.points)
    with pytest.raises(RuntimeError, match=rf"nodes\[{i}\]\.input"):
        bpy.ops.procage.rebuild()
    params.input = old_input
    assert obj.procage.last_error == "" and len(obj.data.polygons) == before.n_faces


def test_stack_editing_operators(m):
    bpy.ops.procage.add_building(preset="mudbrick_house", scenario="none")
    obj = bpy.context.active_object
    n0, faces0 = len(obj.procage.nodes), len(obj.data.polygons)
    i, _ = _first(obj, "insert")
    bpy.ops.procage.node_remove(index=i)
    assert len(obj.procage.nodes) == n0 - 1 and len(obj.data.polygons) != faces0
    bpy.ops.procage.node_add(node_type="insert")
    j = obj.procage.active_node
    assert obj.procage.nodes[j].type == "insert" and j == len(obj.procage.nodes) - 1
    # grammar nodes reorder among themselves; a grid node stays after them
    bpy.ops.procage.node_add(node_type="subdivide_grid")
    g, _ = _first(obj, "subdivide_grid")
    assert g == len(obj.procage.nodes) - 1
    assert bpy.ops.procage.node_move(index=g, direction="UP") == {"CANCELLED"}
    assert bpy.ops.procage.node_move(index=g - 1, direction="DOWN") == {"CANCELLED"}
    box, _ = _first(obj, "box")
    assert bpy.ops.procage.node_move(index=box, direction="DOWN") == {"FINISHED"}
    assert [n.type for n in obj.procage.nodes][box:box + 2] == ["roof_extrude", "box"]
    with pytest.raises(RuntimeError, match="unknown node type"):
        bpy.ops.procage.node_add(node_type="no_such_node")


def test_section_edit_operator(m):
    bpy.ops.procage.add_building(preset="mudbrick_house")
    obj = bpy.context.active_object
    i, node = _first(obj, "subdivide_facade")
    path = m.props.node_params(node).path_from_id("sections")
    faces = len(obj.data.polygons)
    assert bpy.ops.procage.section_edit(id_type="Object", id_name=obj.name, data_path=path, action="ADD",
                                        index=3) == {"FINISHED"}
    assert len(m.props.node_params(node).sections) == 4 and len(obj.data.polygons) > faces
    bpy.ops.procage.section_edit(id_type="Object", id_name=obj.name, data_path=path, action="REMOVE", index=3)
    assert len(obj.data.polygons) == faces


def test_undo_after_add_building_removes_it_and_redo_restores(m):
    bpy.ops.ed.undo_push(message="empty")
    bpy.ops.procage.add_building("EXEC_DEFAULT", True, preset="mudbrick_house")  # undo=True as in the UI
    faces = len(bpy.data.objects["mudbrick_house"].data.polygons)
    bpy.ops.ed.undo()
    assert "mudbrick_house" not in bpy.data.objects
    bpy.ops.ed.redo()
    obj = bpy.data.objects["mudbrick_house"]
    assert len(obj.data.polygons) == faces and len(obj.procage.nodes) > 0
    # a parameter change and its undo keep the mesh matching the parameters
    _, node = _first(obj, "repeat")
    m.props.node_params(node).size = m.props.node_params(node).size / 2
    bpy.ops.ed.undo_push(message="finer tiles")
    assert len(obj.data.polygons) > faces
    bpy.ops.ed.undo()
    obj = bpy.data.objects["mudbrick_house"]
    assert len(obj.data.polygons) == faces


# ---------------------------------------------------------------------------------------- grammar tools
def _cube(m, selected):
    bpy.ops.mesh.primitive_cube_add(size=2.0)
    obj = bpy.context.active_object
    mask = np.zeros(6, bool)
    mask[list(selected)] = True
    m.bridge.set_face_selection(obj.data, mask)
    return obj


def _face_index(m, obj, normal):
    n = m.bridge.read_mesh(obj.data).normals()
    return int(np.argmax(n @ np.asarray(normal, float)))


def test_subdivide_facade_on_selected_faces(m):
    obj = _cube(m, [])
    top = _face_index(m, obj, (0, 0, 1))
    m.bridge.set_face_selection(obj.data, np.arange(6) == top)
    sections = m.schema_props.section_args(["1r", {"size": "1r", "symbol": "mid"}, "1r"])
    assert bpy.ops.procage.subdivide_facade(axis="X", sections=sections) == {"FINISHED"}
    mesh = m.bridge.read_mesh(obj.data)
    assert mesh.n_faces == 8
    sel = m.bridge.face_selection(obj.data)
    assert sel.sum() == 3
    np.testing.assert_allclose(mesh.areas()[sel], 4.0 / 3.0, rtol=1e-6)
    names = mesh.face_symbols()
    assert sorted(names[sel]) == ["", "", "mid"]  # '' keeps the face's own (empty) symbol
    assert "\x00selected" not in mesh.symbols
    np.testing.assert_allclose(mesh.areas().sum(), 24.0, rtol=1e-6)


def test_subdivide_scope_splits_the_solid(m):
    obj = _cube(m, range(6))
    sections = m.schema_props.section_args([0.5, "1r"])
    bpy.ops.procage.subdivide_scope(axis="Z", sections=sections)
    mesh = m.bridge.read_mesh(obj.data)
    assert mesh.n_faces == 12  # four sides in two, top and bottom whole, the cut closed on both pieces (CGA)
    z = mesh.centroids()[:, 2]
    side = np.abs(mesh.normals()[:, 2]) < 0.5
    np.testing.assert_allclose(np.sort(mesh.areas()[side]), [1.0] * 4 + [3.0] * 4, rtol=1e-6)
    assert (z[side] < 1.0).all()


@pytest.mark.parametrize("size,count,chunks", [(0.5, 0, 4), (0.8, 0, 3), (1.0, 3, 3)])
def test_repeat_on_one_face(m, size, count, chunks):
    obj = _cube(m, [])
    front = _face_index(m, obj, (0, -1, 0))
    m.bridge.set_face_selection(obj.data, np.arange(6) == front)
    bpy.ops.procage.repeat(axis="X", size=size, count=count, symbol="brick")
    mesh = m.bridge.read_mesh(obj.data)
    assert mesh.n_faces == 5 + chunks
    sel = m.bridge.face_selection(obj.data)
    assert sel.sum() == chunks and set(mesh.face_symbols()[sel]) == {"brick"}
    if count == 0 and size == 0.8:  # the last chunk takes the remainder
        np.testing.assert_allclose(np.sort(mesh.areas()[sel]), [0.8, 1.6, 1.6], rtol=1e-6)


def test_insert_places_the_asset_and_consumes_the_slot(m):
    obj = _cube(m, [])
    front = _face_index(m, obj, (0, -1, 0))
    m.bridge.set_face_selection(obj.data, np.arange(6) == front)
    n_window = m.assets.load_asset("window").n_faces
    bpy.ops.procage.insert(asset="window", depth=0.1, occlusion="off", symbol="window")
    mesh = m.bridge.read_mesh(obj.data)
    sel = m.bridge.face_selection(obj.data)
    assert mesh.n_faces == 5 + n_window and sel.sum() == n_window
    assert set(mesh.face_symbols()[sel]) == {"window"}


def test_grammar_tool_in_edit_mode(m):
    obj = _cube(m, [])
    top = _face_index(m, obj, (0, 0, 1))
    m.bridge.set_face_selection(obj.data, np.arange(6) == top)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.procage.subdivide_facade(axis="Y", sections=m.schema_props.section_args(["1r", "1r"]))
    assert obj.mode == "EDIT"
    bpy.ops.object.mode_set(mode="OBJECT")
    assert len(obj.data.polygons) == 7
    assert m.bridge.face_selection(obj.data).sum() == 2


def test_bad_input_cancels_and_keeps_the_mesh(m):
    obj = _cube(m, [0, 1])
    before = m.bridge.read_mesh(obj.data)
    # a section of size 0 is valid CGA (never generated); more sections than a split takes is the bad value here
    with pytest.raises(RuntimeError, match=r"sections.*1,000 items"):
        bpy.ops.procage.subdivide_facade(axis="X", sections=m.schema_props.section_args([1.0] * 1001))
    with pytest.raises(RuntimeError, match="repeat.axis"):
        bpy.ops.procage.repeat(axis="Z", space="facade", size=0.5)
    m.bridge.set_face_selection(obj.data, np.zeros(6, bool))
    with pytest.raises(RuntimeError, match="no face selected"):
        bpy.ops.procage.repeat(axis="X", size=0.5, count=0)
    after = m.bridge.read_mesh(obj.data)
    assert after.n_faces == before.n_faces and obj.name in bpy.data.objects
    np.testing.assert_array_equal(after.points, before.points)
    np.testing.assert_array_equal(after.face_points, before.face_points)


def test_tool_keeps_symbols_of_unselected_faces_and_materials(m):
    obj = _cube(m, [])
    for name in ("a", "b"):
        obj.data.materials.append(bpy.data.materials.new(name))
    obj.data.polygons.foreach_set("material_index", np.array([0, 1, 0, 1, 0, 1], np.int32))
    top = _face_index(m, obj, (0, 0, 1))
    m.bridge.set_face_selection(obj.data, np.arange(6) == top)
    mat_top = obj.data.polygons[top].material_index
    bpy.ops.procage.subdivide_facade(axis="X", sections=m.schema_props.section_args(["1r", "1r"]))
    mats = np.zeros(7, np.int32)
    obj.data.polygons.foreach_get("material_index", mats)
    sel = m.bridge.face_selection(obj.data)
    assert (mats[sel] == mat_top).all()
    assert sorted(mats[~sel].tolist()) == sorted(np.delete(np.array([0, 1, 0, 1, 0, 1]), top).tolist())


def test_redo_panel_section_count_resizes_the_split(m):
    obj = _cube(m, [])
    top = _face_index(m, obj, (0, 0, 1))
    m.bridge.set_face_selection(obj.data, np.arange(6) == top)
    bpy.ops.procage.subdivide_facade(axis="X", sections=m.schema_props.section_args([0.5, "1r"]), sections_count=4)
    mesh = m.bridge.read_mesh(obj.data)
    assert mesh.n_faces == 5 + 4
    sel = m.bridge.face_selection(obj.data)
    # 0.5 m, then three equal relative parts of the remaining 1.5 m (a 2 m face, 2 m deep)
    np.testing.assert_allclose(np.sort(mesh.areas()[sel]), [1.0, 1.0, 1.0, 1.0], rtol=1e-6)


def test_save_and_reopen_keeps_the_pipeline(m, tmp_path):
    bpy.ops.procage.add_building(preset="mudbrick_house")
    obj = bpy.context.active_object
    _, node = _first(obj, "repeat")
    m.props.node_params(node).size = 0.2
    pipeline = m.props.pipeline_from_object(obj)
    faces = len(obj.data.polygons)
    path = str(tmp_path / "house.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(use_empty=True)
    assert "mudbrick_house" not in bpy.data.objects
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["mudbrick_house"]
    assert m.props.pipeline_from_object(obj) == pipeline
    assert len(obj.data.polygons) == faces and obj.procage.role == "BUILDING"
    m.models.forget()
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.procage.rebuild() == {"FINISHED"} and len(obj.data.polygons) == faces


def test_a_rule_file_on_the_selected_face_of_a_mesh_with_attrs_from_the_panel(m):
    # CGA's lot from the scene: a horizontal L-shaped face, moved and turned; attrs as name=value items
    me = bpy.data.meshes.new("lot")
    corners = [(0, 0, 0), (16, 0, 0), (16, 7, 0), (7, 7, 0), (7, 12, 0), (0, 12, 0)]
    me.from_pydata(corners, [], [list(range(6))])
    lot = bpy.data.objects.new("lot", me)
    bpy.context.collection.objects.link(lot)
    lot.location, lot.rotation_euler = (100.0, 50.0, 2.0), (0.0, 0.0, 0.5)
    bpy.context.view_layer.objects.active = lot
    bpy.context.view_layer.update()
    m.bridge.set_face_selection(me, np.ones(1, bool))
    assert bpy.ops.procage.add_building(preset="rules/street_corner", scenario="none", lot_from_selection=True,
                                        attrs="storeys=2") == {"FINISHED"}
    obj = bpy.context.active_object
    got = m.bridge.read_mesh(obj.data)
    world = np.asarray(obj.matrix_world)
    pts = got.points @ world[:3, :3].T + world[:3, 3]
    ground = pts[np.isclose(pts[:, 2], 2.0)]
    want = np.array([lot.matrix_world @ mathutils.Vector(c) for c in corners])
    for c in want:  # every lot corner is a corner of the building's ground
        assert np.min(np.linalg.norm(ground - c, axis=1)) < 1e-4  # float32 coordinates 100 m out
    assert pts[:, 2].max() > 2.0 + 3.6 + 3.0 and pts[:, 2].max() < 2.0 + 3.6 + 2 * 3.0  # two storeys, then a roof
    # errors name what is wrong and add nothing
    n = len(bpy.data.objects)
    bpy.context.view_layer.objects.active = lot
    m.bridge.set_face_selection(me, np.zeros(1, bool))
    with pytest.raises(RuntimeError, match="one selected face"):
        bpy.ops.procage.add_building(preset="rules/street_corner", scenario="none", lot_from_selection=True)
    with pytest.raises(RuntimeError, match="storeys"):
        bpy.ops.procage.add_building(preset="rules/street_corner", scenario="none", attrs="storeys=two")
    with pytest.raises(RuntimeError, match="rule file"):
        bpy.ops.procage.add_building(preset="mudbrick_house", scenario="none", attrs="height=9")
    assert len(bpy.data.objects) == n
