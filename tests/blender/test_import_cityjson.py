"""File › Import › CityJSON (ProcAge): every shared city model imports as ageable objects equal to the core's
reading (faces, symbols, coordinates), with a material per symbol and the default scenario fitted (roofs tiles,
flat roofs the flat_roof preset, walls the scenario's wall preset); imports of one file line up; the objects
bake and scrub; a bad file creates nothing and its error names the file, the key and the value."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from tests.cityjson_files import cube_pair

bpy = pytest.importorskip("bpy")

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "data", "cityjson")
FILES = sorted(f for f in os.listdir(DATA) if f.endswith(".json")) if os.path.isdir(DATA) else []
needs_data = pytest.mark.skipif(not FILES, reason=f"no shared CityJSON files in {DATA}")
EXPECTED_PRESET = {"wall": "plaster", "roof": "roof_tile", "flat_roof": "flat_roof"}  # general_degradation, fitted


def _path(name):
    return os.path.abspath(os.path.join(DATA, name))


def _core(blender, name, **kw):
    return blender.mod("core.importers.cityjson").read_cityjson(_path(name), **kw)


def _imported():
    return [ob for ob in bpy.data.objects if ob.get("procage_cityjson_file")]


def _datablocks():
    return (len(bpy.data.objects), len(bpy.data.meshes), len(bpy.data.collections))


@needs_data
@pytest.mark.parametrize("name", FILES)
def test_every_shared_file_imports_as_the_core_reads_it(m, blender, name):
    city = _core(blender, name)
    assert bpy.ops.procage.import_cityjson(filepath=_path(name)) == {"FINISHED"}
    objs = _imported()
    assert len(objs) == len(city.ids) and {ob.name for ob in objs} == {i[:63] for i in city.ids}
    owner = city.mesh.attrs["object"]
    assert sum(len(ob.data.polygons) for ob in objs) == city.mesh.n_faces
    fitted_check = {}
    for ob in objs:
        i = city.ids.index(ob[m.importer.IDS_PROP][0])
        part = city.mesh.subset(owner == i)
        st = ob.procage
        assert (st.role, st.source) == ("BUILDING", "MESH") and st.source_mesh in bpy.data.meshes
        np.testing.assert_allclose(np.asarray(ob[m.importer.SHIFT_PROP]), city.shift)
        assert ob[m.importer.LOD_PROP] == city.lod
        # faces, symbols and coordinates as the core reads them (recentred by the file's shift)
        mesh = m.bridge.read_mesh(ob.data)
        assert mesh.n_faces == part.n_faces
        assert list(mesh.face_symbols()) == list(part.face_symbols())
        np.testing.assert_allclose(mesh.points[mesh.face_points], part.points[part.face_points], atol=1e-3)
        assert m.models.model_of(ob).mesh.symbol_counts() == part.symbol_counts()
        # one aging material per symbol, on the faces of that symbol
        idx = np.zeros(len(ob.data.polygons), np.int32)
        ob.data.polygons.foreach_get("material_index", idx)
        slots = [mat.name for mat in ob.data.materials]
        assert [slots[k] for k in idx] == [f"ProcAge {s}" for s in mesh.face_symbols()]
        # the default scenario fitted: roof tiles on roofs, the flat_roof preset on flat roofs, never tiles
        pipeline = m.props.pipeline_from_object(ob)
        symbols = list(part.symbol_counts())
        presets = m.stacks.symbol_presets(pipeline.stage("semantics"), symbols)
        for sym in symbols:
            if sym in EXPECTED_PRESET:
                assert presets[sym] == EXPECTED_PRESET[sym], (ob.name, sym)
                technique = m.semantics.load_material(presets[sym]).technique
                assert m.stacks.acts_on(pipeline.stage("aging"), technique, sym), (ob.name, sym)
        grid = set(pipeline.stage("grid")[0].params.input)
        assert grid == set(symbols) - {"ground"}
        fitted_check[ob.name] = presets
    assert all(p.get("flat_roof") != "roof_tile" for p in fitted_check.values())


@needs_data
def test_merged_object_and_the_report(m, blender):
    city = _core(blender, "DH_01_subs.city.json")
    made, got = m.importer.import_cityjson(bpy.context, _path("DH_01_subs.city.json"), merged=True)
    assert len(made) == 1 and made[0].name == "DH_01_subs"
    ob = made[0]
    assert list(ob[m.importer.IDS_PROP]) == city.ids and got.mesh.n_faces == city.mesh.n_faces
    assert m.bridge.read_mesh(ob.data).symbol_counts() == city.mesh.symbol_counts()
    assert ob.select_get() and bpy.context.view_layer.objects.active == ob
    shading = blender.mod("procage_addon.shading")
    assert [shading.palette_key(s) for s in ("flat_roof", "roof", "wall", "ground")] == [
        "flat_roof", "roof_tile", "plaster", "stone"]  # flat roofs never look like terracotta tiles
    panels = blender.mod("procage_addon.ui.panels")
    from test_panels import _Layout

    log = []
    panels.hooks.call("building", _Layout(log), bpy.context, ob)
    assert ("label", "DH_01_subs.city.json") in log and ("label", "LoD 2: 4 buildings") in log


@needs_data
def test_one_building_then_another_line_up(m, blender):
    name = "DH_01_subs.city.json"
    full = _core(blender, name)
    first, second = full.ids[0], full.ids[-1]
    assert bpy.ops.procage.import_cityjson(filepath=_path(name), object_id=first) == {"FINISHED"}
    alone = _core(blender, name, object_id=first)
    assert bpy.data.objects[first][m.importer.SHIFT_PROP].to_list() == pytest.approx(list(alone.shift))
    assert bpy.ops.procage.import_cityjson(filepath=_path(name), object_id=second) == {"FINISHED"}
    ob = bpy.data.objects[second]
    np.testing.assert_allclose(np.asarray(ob[m.importer.SHIFT_PROP]), alone.shift)  # the first import's shift
    beside = _core(blender, name, object_id=second, shift=alone.shift)
    np.testing.assert_allclose(m.bridge.read_mesh(ob.data).points.min(axis=0), beside.mesh.points.min(axis=0),
                               atol=1e-3)


@needs_data
def test_options_lod_slope_and_semantics(m, blender):
    name = "DH_01_subs.city.json"
    made, city = m.importer.import_cityjson(bpy.context, _path(name), lod="2", merged=True, flat_slope=30.0,
                                            semantics="RoofSurface=roof_tile, ClosureSurface=")
    want = _core(blender, name, lod="2", flat_slope=30.0, semantics={"RoofSurface": "roof_tile",
                                                                     "ClosureSurface": None})
    counts = m.bridge.read_mesh(made[0].data).symbol_counts()
    assert counts == want.mesh.symbol_counts() and "roof" not in counts
    pipeline = m.props.pipeline_from_object(made[0])
    assert m.stacks.symbol_presets(pipeline.stage("semantics"), ["roof_tile"]) == {"roof_tile": "roof_tile"}
    assert made[0].procage.flat_slope == pytest.approx(30.0)


def _bad_files(tmp_path):
    good = json.load(open(_path("rotterdam_one.json"), encoding="utf-8"))
    old = dict(good, version="0.9")
    (tmp_path / "old.json").write_text(json.dumps(old))
    (tmp_path / "broken.json").write_text("{ not json")
    (tmp_path / "notcity.json").write_text(json.dumps({"type": "FeatureCollection"}))
    return [(str(tmp_path / "old.json"), {}, "version", "0.9"),
            (str(tmp_path / "broken.json"), {}, "", "JSON"),
            (str(tmp_path / "notcity.json"), {}, "type", "FeatureCollection"),
            (str(tmp_path / "missing.json"), {}, "", "missing.json"),
            (_path("rotterdam_one.json"), {"lod": "5"}, "lod", "5"),
            (_path("rotterdam_one.json"), {"object_id": "no_such_building"}, "CityObjects", "no_such_building"),
            (_path("rotterdam_one.json"), {"semantics": "RoofSurface"}, "semantics", "RoofSurface")]


@needs_data
def test_a_bad_file_creates_nothing_and_names_file_key_and_value(m, blender, tmp_path):
    before = _datablocks()
    for path, kw, key, value in _bad_files(tmp_path):
        with pytest.raises(RuntimeError) as err:
            bpy.ops.procage.import_cityjson(filepath=path, **kw)
        text = str(err.value)
        assert os.path.basename(path) in text or kw.get("semantics") in text, text
        assert key in text and value in text, text
        assert _datablocks() == before, path
    with pytest.raises(TypeError):
        bpy.ops.procage.import_cityjson(filepath=_path("rotterdam_one.json"), scenario="general_degradaton")
    with pytest.raises(m.errors.ParameterError, match="general_degradation"):
        m.importer.import_cityjson(bpy.context, _path("rotterdam_one.json"), scenario="general_degradaton")
    assert _datablocks() == before


@needs_data
@pytest.mark.parametrize("name", ["rotterdam_one.json", "delft_1b.json"])
def test_an_imported_building_bakes_and_scrubs(m, blender, grid_layers, tmp_path, name):
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "city.blend"))
    assert bpy.ops.procage.import_cityjson(filepath=_path(name)) == {"FINISHED"}
    ob = bpy.context.active_object
    assert bpy.ops.procage.subdivide_grid(cell_size=0.5) == {"FINISHED"}
    assert bpy.ops.procage.bake(frame_start=1, frame_end=4) == {"FINISHED"}
    first, later = grid_layers.revisit(ob, 4, 1)
    assert float(first["composite"].mean()) >= float(later["composite"].mean())
    for frame in (2, 3, 1, 4):
        bpy.context.scene.frame_set(frame)
        assert len(ob.data.polygons) > 0


def test_import_menu_entry(blender):
    importer = blender.mod("procage_addon.ops.importer")
    assert importer.menu_func in bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()
    rna = bpy.ops.procage.import_cityjson.get_rna_type()
    assert rna.properties["filter_glob"].default == "*.json"
    assert {"lod", "object_id", "mode", "flat_slope", "semantics", "scenario"} <= set(rna.properties.keys())


def test_the_other_buildings_of_the_file_shelter_an_imported_one_as_in_the_cli(m, blender, tmp_path):
    """In Blender as in ``python -m core simulate --building FILE#ID``: the file's other buildings block rain
    (the general scenario's rain falls toward +x: the west cube shelters the east one's west wall)."""
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "city.blend"))
    path = cube_pair(tmp_path)
    assert bpy.ops.procage.import_cityjson(filepath=path) == {"FINISHED"}
    ob = bpy.data.objects["east"]
    for o in bpy.context.view_layer.objects:
        o.select_set(o is ob)
    bpy.context.view_layer.objects.active = ob
    assert bpy.ops.procage.subdivide_grid(cell_size=0.25) == {"FINISHED"}
    run = blender.mod("procage_addon.timeline.runtime").get(ob).run
    assert run.occluders is not None and run.occluders.n_faces == 6 + 1  # the west cube and its own ground
    west_wall = run.grid.normals[:, 0] < -0.9
    def landed(r):  # the rain that fell on the wall in frame 1 (rain_cast's own figure, before it runs down)
        r.state(1)
        k = r.simulator.order.index("rain_cast")
        return r.simulator.caches[k]["new"][west_wall].mean()

    alone = blender.mod("core.run").Run(run.pipeline, run.seed, None, model=run.model)
    assert landed(run) < 0.9 * landed(alone)
    cli = blender.mod("core.scenario").open_scenario(
        blender.mod("core.presets").preset_path("scenarios", "general_degradation"), building=f"{path}#east",
        cell_size=0.25)
    # the same neighbour in the same place relative to the building (each recentres its own way)
    here = run.occluders.points.min(axis=0) - run.model.mesh.bounds()[0]
    there = cli.occluders.points.min(axis=0) - cli.model.mesh.bounds()[0]
    np.testing.assert_allclose(here, there, atol=1e-6)
