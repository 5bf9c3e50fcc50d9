"""Bake District (procage_addon/ops/district.py): imported buildings of a CityJSON file aged in the background by
``python -m core district`` (the extension's core, in a subprocess) while the operator has returned; a timer
follows it and points each building at its folder of the district; then every building shows, frame by frame,
the same aged mesh as the headless district run. And the district's glb imports into Blender with each
building's vertices."""

from __future__ import annotations

import importlib.util
import os
import time
import types

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "data", "cityjson")
NAME = "DH_01_subs.city.json"  # 4 Buildings of 8 BuildingParts, LoD2
needs_data = pytest.mark.skipif(not os.path.isfile(os.path.join(DATA, NAME)), reason=f"no {NAME} in {DATA}")
FRAMES = 3
CELL = 0.5


def _path() -> str:
    return os.path.abspath(os.path.join(DATA, NAME))


def _headless(blender, out, ids, formats=("ply",)) -> dict:
    """The district of ``ids`` run headless in this process (no Dask), every frame aged."""
    runner = blender.mod("core.district.runner")
    scenario = blender.mod("core.presets").preset_path("scenarios", "general_degradation")
    return runner.run_district(_path(), scenario, FRAMES, str(out), workers=0, cell_size=CELL, only=ids,
                               aged_frames=list(range(1, FRAMES + 1)), aged_formats=formats, dashboard=None)


@needs_data
def test_a_district_bakes_in_the_background_and_each_building_scrubs_its_own_frames(m, blender, tmp_path):
    district = blender.mod("procage_addon.ops.district")
    read_ply = blender.mod("core.meshio").read_ply
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "city.blend"))
    assert bpy.ops.procage.import_cityjson(filepath=_path()) == {"FINISHED"}
    objs = sorted((ob for ob in bpy.data.objects if ob.get(m.importer.FILE_PROP)), key=lambda ob: ob.name)
    assert len(objs) == 4
    picked, left = objs[:3], objs[3]
    left_faces = len(left.data.polygons)
    for ob in objs:
        ob.select_set(ob in picked)
    bpy.context.view_layer.objects.active = picked[0]
    assert [ob.name for ob in district.district_objects(bpy.context)] == [ob.name for ob in picked]

    dask = importlib.util.find_spec("distributed") is not None
    t0 = time.perf_counter()
    assert bpy.ops.procage.district_bake(frames=FRAMES, cell_size=CELL, workers=int(dask)) == {"FINISHED"}
    assert time.perf_counter() - t0 < 3.0  # the operator only starts the subprocess
    bake = district._BAKES[district.district_folder(_path())]
    assert bake.out.startswith(str(tmp_path)) and bake.state == "running" and bake.proc.poll() is None
    assert bpy.app.timers.is_registered(bake.timer)
    assert not any(ob.get(district.DIR_PROP) for ob in picked)
    deadline = time.perf_counter() + 300
    polls = 0
    while bake.timer() is not None:  # what Blender's timer loop does, every POLL_SECONDS
        polls += 1
        assert time.perf_counter() < deadline, bake.progress
        time.sleep(0.2)
    assert bake.state == "done", bake.message
    assert polls >= 1 and "3 buildings baked" in bake.message
    with open(os.path.join(bake.out, district.LOG), encoding="utf-8") as fh:
        log = fh.read()
    assert ("Dask: 1 workers" in log) == dask, log
    assert "buildings 3/3" in bake.progress or "3 buildings" in bake.progress
    assert bake.timer() is None  # a late call of the timer stops it

    ids = [str(ob[m.importer.IDS_PROP][0]) for ob in picked]
    ref = _headless(blender, tmp_path / "headless", ids)
    assert set(ref["buildings"]) == set(ids) and not ref["failed"]
    first = read_ply(str(tmp_path / "headless" / ref["buildings"][ids[0]]["folder"] / "aged_0001.ply"))
    second = read_ply(str(tmp_path / "headless" / ref["buildings"][ids[0]]["folder"] / "aged_0002.ply"))
    assert np.abs(first.points - second.points).max() > 1e-4  # the frames can be told apart
    for frame in (2, 1, 3, 2):
        bpy.context.scene.frame_set(frame)
        for ob, bid in zip(picked, ids):
            want = read_ply(str(tmp_path / "headless" / ref["buildings"][bid]["folder"] / f"aged_{frame:04d}.ply"))
            got = m.bridge.read_mesh(ob.data)
            delta = np.asarray(ref["shift"]) - np.asarray(ob[m.importer.SHIFT_PROP])
            assert got.n_faces == want.n_faces, (ob.name, frame)
            np.testing.assert_array_equal(got.face_offsets, want.face_offsets)
            np.testing.assert_array_equal(got.face_points, want.face_points)
            assert list(got.face_symbols()) == list(want.face_symbols())
            np.testing.assert_allclose(got.points, want.points + delta, atol=2e-5, err_msg=f"{ob.name} {frame}")
            idx = np.zeros(len(ob.data.polygons), np.int32)
            ob.data.polygons.foreach_get("material_index", idx)
            slots = [mat.name for mat in ob.data.materials]
            assert [slots[k] for k in idx] == [f"ProcAge {s}" for s in want.face_symbols()]
    assert not left.get(district.DIR_PROP) and len(left.data.polygons) == left_faces  # not picked: untouched
    bpy.context.scene.frame_set(0)  # frame 0: the unaged building
    assert len(picked[0].data.polygons) == m.models.model_of(picked[0]).mesh.n_faces
    bpy.context.scene.frame_set(FRAMES + 5)  # past the last frame baked: the last one
    want = read_ply(str(tmp_path / "headless" / ref["buildings"][ids[0]]["folder"] / f"aged_{FRAMES:04d}.ply"))
    assert len(picked[0].data.polygons) == want.n_faces

    # a second bake of the same buildings resumes: every building is complete
    assert bpy.ops.procage.district_bake(frames=FRAMES, cell_size=CELL, workers=0) == {"FINISHED"}
    again = district._BAKES[bake.out]
    while again.timer() is not None:
        assert time.perf_counter() < deadline
        time.sleep(0.2)
    assert again.state == "done" and "3 complete" in again.progress, again.progress


@needs_data
def test_a_bake_without_imported_buildings_or_with_a_bad_setting_is_refused(m, blender, tmp_path):
    district = blender.mod("procage_addon.ops.district")
    errors = blender.mod("core.errors")
    bpy.ops.mesh.primitive_cube_add()
    assert not bpy.ops.procage.district_bake.poll()
    with pytest.raises(errors.ProcAgeError, match="CityJSON"):
        district.start_bake(bpy.context, [], 3, "general_degradation")
    assert bpy.ops.procage.import_cityjson(filepath=_path()) == {"FINISHED"}
    objs = district.district_objects(bpy.context)
    with pytest.raises(errors.ProcAgeError, match="frames 0"):
        district.start_bake(bpy.context, objs, 0, "general_degradation")
    assert district._BAKES.get(district.district_folder(_path())) is None


@needs_data
def test_the_district_glb_imports_with_every_buildings_vertices(m, blender, tmp_path):
    read_glb = blender.mod("core.glb").read_glb
    if not hasattr(bpy.ops.import_scene, "gltf"):
        pytest.skip("Blender's glTF importer is not available")
    city = blender.mod("core.importers.cityjson")
    ids = city.building_ids(city.load_document(_path()))[:3]
    doc = _headless(blender, tmp_path / "d", ids, formats=("glb",))
    path = str(tmp_path / "d" / f"aged_{FRAMES:04d}.glb")
    assert doc["aged"][-1] == os.path.basename(path)
    assert bpy.ops.import_scene.gltf(filepath=path) == {"FINISHED"}
    for bid, entry in doc["buildings"].items():
        ((name, mesh),) = read_glb(str(tmp_path / "d" / entry["folder"] / f"aged_{FRAMES:04d}.glb"))
        ob = bpy.data.objects[bid]
        # Blender makes each primitive's vertices its own: the points of each symbol's triangles
        want = sum(len(np.unique(mesh.face_points.reshape(-1, 3)[mesh.symbol == k])) for k in
                   range(len(mesh.symbols)))
        assert len(ob.data.vertices) == want, bid
        assert len(ob.data.polygons) == mesh.n_faces
        got = np.zeros((len(ob.data.vertices), 3), np.float32)
        ob.data.vertices.foreach_get("co", got.reshape(-1))
        world = np.asarray(ob.matrix_world, np.float64)
        got = got @ world[:3, :3].T + world[:3, 3]
        used = mesh.points[np.unique(mesh.face_points)]
        np.testing.assert_allclose(got.min(axis=0), used.min(axis=0), atol=1e-4)  # Z up again, in place
        np.testing.assert_allclose(got.max(axis=0), used.max(axis=0), atol=1e-4)
        assert {mat.name.split(".")[0] for mat in ob.data.materials} == set(mesh.symbols)


@needs_data
def test_the_district_panel_offers_the_bake_for_an_imported_building(m, blender):
    district = blender.mod("procage_addon.ops.district")
    from test_panels import _Layout

    assert bpy.ops.procage.import_cityjson(filepath=_path()) == {"FINISHED"}
    assert district.PROCAGE_PT_district.poll(bpy.context)
    log = []
    district.PROCAGE_PT_district.draw(types.SimpleNamespace(layout=_Layout(log)), bpy.context)
    assert log == [("operator", "procage.district_bake")]  # the operator exists (checked by _Layout)
    bpy.ops.mesh.primitive_cube_add()
    assert not district.PROCAGE_PT_district.poll(bpy.context)
