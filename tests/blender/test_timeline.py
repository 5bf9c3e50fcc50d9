"""The timeline in real Blender: the frame handler, cache loading and stepping, outdated caches, save and
reload, Edit Mode, subframes and unsaved files (docs/DEVELOPING.md)."""

from __future__ import annotations

import os
import tempfile

import numpy as np
import pytest

SCENARIO = "general_degradation"
LAYERS = ("rain", "shield", "support", "composite")


def core_state(blender, frame: int, pipeline=None):
    presets = blender.mod("core.presets")
    run = blender.mod("core.run")
    pipe = pipeline or presets.load_scenario(presets.preset_path("scenarios", SCENARIO))
    return run.Run(pipe, None, None).state(frame)


def test_bake_then_scrub_is_identical_and_equals_core(blender, tmp_path, building_with_grid, grid_layers):
    import bpy

    name = building_with_grid().name
    obj = bpy.data.objects[name]
    runtime = blender.mod("procage_addon.timeline.runtime")
    grid = runtime.grid_object(obj)
    assert grid is not None and grid.procage.role == "GRID" and grid.procage.building == name
    assert bpy.ops.procage.bake(frame_start=1, frame_end=20) == {"FINISHED"}
    status = runtime.cache_status(obj)
    assert status["state"] == "cached" and status["text"] == "frames 1–20 cached"
    assert status["folder"] == os.path.join(str(tmp_path), "procage_cache", name)
    assert os.path.isdir(status["folder"])

    bpy.context.scene.frame_set(10)
    verts10 = len(obj.data.vertices)
    first, _ = grid_layers.revisit(obj, 10, 5)
    assert len(obj.data.vertices) == verts10

    ref = core_state(blender, 10)
    for k in LAYERS:
        np.testing.assert_array_equal(first[k], getattr(ref, k), err_msg=f"{k} differs from core.run")
    # the building shows the aged mesh with the layers carried over for the shipped material
    bridge = blender.mod("procage_addon.bridge")
    comp = bridge.read_point_float(obj.data, "composite")
    assert comp is not None and len(comp) == len(obj.data.vertices)
    # the shell's faces share points (side walls stand on the corners of the faces they join) and are drawn flat
    assert len(obj.data.vertices) < len(obj.data.loops) / 2
    shown = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    smooth = np.ones(len(shown.polygons), bool)
    shown.polygons.foreach_get("use_smooth", smooth)
    assert len(smooth) and not smooth.any()
    assert obj.data.color_attributes.get(bridge.COLOR_ATTR) is not None


def test_next_frame_after_cache_and_jump_ahead_are_simulated_and_saved(blender, building_with_grid, grid_layers):
    import bpy

    obj = building_with_grid(frames=3)
    runtime = blender.mod("procage_addon.timeline.runtime")
    scene = bpy.context.scene
    scene.frame_set(4)  # the next frame after the last cached one
    assert runtime.cache_status(obj)["frames"] == [1, 2, 3, 4]
    scene.frame_set(9)  # a jump ahead simulates the gap
    assert runtime.cache_status(obj)["frames"] == list(range(1, 10))
    ref = core_state(blender, 9)
    np.testing.assert_array_equal(grid_layers(obj)["composite"], ref.composite)


def test_same_frame_twice_does_not_recompute(blender, building_with_grid):
    import bpy

    name = building_with_grid().name
    runtime = blender.mod("procage_addon.timeline.runtime")
    scene = bpy.context.scene
    scene.frame_set(3)
    orun = runtime.peek(name)
    calls = []
    real = orun.run.state
    orun.run.state = lambda *a, **k: calls.append(a) or real(*a, **k)
    try:
        scene.frame_set(3)
        scene.frame_set(3)
        assert calls == []
        scene.frame_set(2)
        assert len(calls) == 1
    finally:
        orun.run.state = real


def test_parameter_change_marks_cache_outdated_and_never_serves_stale_frames(blender, building_with_grid,
                                                                             grid_layers):
    import bpy

    obj = building_with_grid(frames=6)
    runtime = blender.mod("procage_addon.timeline.runtime")
    props = blender.mod("procage_addon.ui.props")
    scene = bpy.context.scene
    before = grid_layers(obj, 6)
    item = next(i for i in obj.procage.nodes if props.stage_of(i.type) == "simulation")
    group = props.node_params(item)
    schema = blender.mod("core.schema").get_node_type(item.type).schema
    fp = next(p for p in schema.params if p.kind == "float" and p.unit == "" and p.max is not None)
    old = getattr(group, fp.name)
    setattr(group, fp.name, fp.max if old != fp.max else (fp.min or 0.0))
    status = runtime.cache_status(obj)
    assert status["state"] == "outdated" and "outdated" in status["text"]
    scene.frame_set(5)
    after = grid_layers(obj, 6)
    ref = core_state(blender, 6, props.pipeline_from_object(obj))
    for k in LAYERS:
        np.testing.assert_array_equal(after[k], getattr(ref, k), err_msg=k)
    assert any(not np.array_equal(after[k], before[k]) for k in LAYERS), "stale frame served"
    assert runtime.cache_status(obj)["text"] == "frames 1–6 cached"


def test_save_reload_keeps_pipeline_parameters_and_cache(blender, tmp_path, building_with_grid, grid_layers):
    import bpy

    path = str(tmp_path / "scene.blend")
    obj = building_with_grid(frames=5)
    name = obj.name
    props = blender.mod("procage_addon.ui.props")
    runtime = blender.mod("procage_addon.timeline.runtime")
    pipeline = props.pipeline_from_object(obj)
    four = grid_layers(obj, 4)
    bpy.ops.wm.save_mainfile()

    bpy.ops.wm.read_homefile(use_empty=True)
    assert name not in bpy.data.objects
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects[name]
    assert props.pipeline_from_object(obj) == pipeline
    assert runtime.cache_status(obj)["text"] == "frames 1–5 cached"
    bpy.context.scene.frame_set(2)
    bpy.context.scene.frame_set(4)
    orun = runtime.peek(name)
    assert orun is not None and orun.run.cache.frames()[-1] == 5  # nothing beyond the bake was simulated
    for k in LAYERS:
        np.testing.assert_array_equal(grid_layers(obj)[k], four[k], err_msg=k)


def test_edit_mode_is_skipped(blender, building_with_grid, grid_layers):
    import bpy

    obj = building_with_grid()
    scene = bpy.context.scene
    two = grid_layers(obj, 2)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        scene.frame_set(5)  # must not fail nor write
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
    for k in LAYERS:
        np.testing.assert_array_equal(grid_layers(obj)[k], two[k], err_msg=k)
    scene.frame_set(5)
    assert not np.array_equal(grid_layers(obj)["composite"], two["composite"]) or not np.array_equal(
        grid_layers(obj)["rain"], two["rain"])


def test_subframes_are_skipped(blender, building_with_grid, grid_layers):
    import bpy

    obj = building_with_grid()
    three = grid_layers(obj, 3)
    bpy.context.scene.frame_set(6, subframe=0.5)
    for k in LAYERS:
        np.testing.assert_array_equal(grid_layers(obj)[k], three[k], err_msg=k)


def test_unsaved_file_caches_in_a_temporary_folder_and_says_so(blender, building_with_grid):
    import bpy

    assert bpy.data.filepath == ""
    obj = building_with_grid(save=None)
    name = obj.name
    runtime = blender.mod("procage_addon.timeline.runtime")
    folder, temporary = runtime.cache_folder(obj)
    assert temporary
    assert os.path.commonpath([folder, tempfile.gettempdir()]) == tempfile.gettempdir()
    assert not folder.startswith(os.path.join(os.getcwd(), "procage_cache"))
    assert "not saved" in runtime.notice(obj) and folder in runtime.notice(obj)
    bpy.context.scene.frame_set(2)
    assert runtime.cache_status(obj)["temporary"]
    assert 2 in runtime.peek(name).run.cache.frames()
    assert not os.path.exists(os.path.join(os.getcwd(), "procage_cache"))


def test_first_save_moves_the_temporary_cache_beside_the_file(blender, tmp_path, building_with_grid, grid_layers):
    import bpy

    name = building_with_grid(save=None).name
    runtime = blender.mod("procage_addon.timeline.runtime")
    three = grid_layers(bpy.data.objects[name], 3)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    obj = bpy.data.objects[name]
    status = runtime.cache_status(obj)
    assert not status["temporary"] and status["folder"] == os.path.join(str(tmp_path), "procage_cache", name)
    assert status["text"] == "frames 1–3 cached"
    bpy.context.scene.frame_set(1)
    for k in LAYERS:
        np.testing.assert_array_equal(grid_layers(obj, 3)[k], three[k], err_msg=k)


def test_a_mesh_that_never_went_through_the_grammar_ages_end_to_end(blender, tmp_path, grid_layers):
    import bpy

    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    bpy.ops.mesh.primitive_cube_add(size=3.0, location=(0.0, 0.0, 1.5))
    obj = bpy.context.active_object
    obj.name = "Shed"
    mat = bpy.data.materials.new("wall")
    obj.data.materials.append(mat)
    assert bpy.ops.procage.make_ageable() == {"FINISHED"}
    assert obj.procage.role == "BUILDING" and obj.procage.source == "MESH"
    source = bpy.data.meshes[obj.procage.source_mesh]
    n_source = len(source.polygons)
    assert bpy.ops.procage.subdivide_grid() == {"FINISHED"}
    runtime = blender.mod("procage_addon.timeline.runtime")
    assert runtime.grid_object(obj) is not None
    assert bpy.ops.procage.bake(frame_start=1, frame_end=8) == {"FINISHED"}
    shed = grid_layers(obj, 8)
    assert len(shed["composite"]) == runtime.peek("Shed").run.grid.n > n_source
    assert runtime.cache_status(obj)["text"] == "frames 1–8 cached"
    bridge = blender.mod("procage_addon.bridge")
    assert bridge.read_point_float(obj.data, "composite") is not None  # the aged mesh shows the frame
    assert len(source.polygons) == n_source  # the unaged source is left alone
    # frame 8 equals the core run of the same model and pipeline
    run_mod = blender.mod("core.run")
    ref = run_mod.Run(blender.mod("procage_addon.ui.props").pipeline_from_object(obj), None, None,
                      model=blender.mod("procage_addon.ops.models").model_of(obj)).state(8)
    for k in LAYERS:
        np.testing.assert_array_equal(shed[k], getattr(ref, k), err_msg=k)


def test_handlers_are_installed_once(blender):
    import bpy

    handlers = blender.mod("procage_addon.timeline.handlers")
    handlers.register()
    handlers.register()
    names = [h.__name__ for h in bpy.app.handlers.frame_change_post]
    assert names.count("procage_frame_change") == 1
    assert [h.__name__ for h in bpy.app.handlers.load_post].count("procage_load_post") == 1
    assert [h.__name__ for h in bpy.app.handlers.save_post].count("procage_save_post") == 1


@pytest.mark.parametrize("frame", [0])
def test_frame_zero_is_the_initial_state(blender, building_with_grid, grid_layers, frame):
    obj = building_with_grid()
    shown = grid_layers(obj, frame)
    ref = core_state(blender, frame)
    for k in LAYERS:
        np.testing.assert_array_equal(shown[k], getattr(ref, k), err_msg=k)


def test_tools_run_one_step_on_the_grid_and_the_timeline_recomputes(blender, building_with_grid, grid_layers):
    import bpy

    obj = building_with_grid()
    schema_of = blender.mod("core.schema").get_node_type
    before = grid_layers(obj, 0)
    assert bpy.ops.procage.ruin_shield(p=1.0, damage=0.5) == {"FINISHED"}
    after = grid_layers(obj)
    assert after["shield"].mean() < before["shield"].mean() and (after["shield"] <= before["shield"]).all()
    for k in set(LAYERS) - set(schema_of("ruin_shield").schema.writes):
        np.testing.assert_array_equal(after[k], before[k], err_msg=k)
    assert bpy.ops.procage.rain_cast() == {"FINISHED"}
    wet = grid_layers(obj)
    assert wet["runoff"].max() > after["runoff"].max()  # rain landed: running water
    np.testing.assert_array_equal(wet["shield"], after["shield"])
    assert bpy.ops.procage.cascade() == {"FINISHED"}
    soaked = grid_layers(obj)
    assert soaked["rain"].max() > wet["rain"].max()  # the material soaked some of it up
    assert bpy.ops.procage.transfer_support(input="*", layer="support", value=0.75, mode="set") == {"FINISHED"}
    assert grid_layers(obj)["support"].max() == np.float32(0.75)
    # the next frame change shows the pipeline's own frame again, not the hand-made state
    shown = grid_layers(obj, 1)
    ref = core_state(blender, 1)
    for k in LAYERS:
        np.testing.assert_array_equal(shown[k], getattr(ref, k), err_msg=k)


def test_subdivide_grid_operator_sets_the_node_and_rebuilds_the_grid(blender, building_with_grid):
    import bpy

    obj = building_with_grid()
    name = obj.name
    runtime = blender.mod("procage_addon.timeline.runtime")
    props = blender.mod("procage_addon.ui.props")
    n_fine = len(runtime.grid_object(obj).data.vertices)
    bpy.context.view_layer.objects.active = obj
    cell = props.node_params(next(i for i in obj.procage.nodes if i.type == "subdivide_grid")).cell_size
    assert bpy.ops.procage.subdivide_grid(cell_size=cell * 2) == {"FINISHED"}
    grids = [o for o in bpy.data.objects if o.procage.role == "GRID"]
    assert len(grids) == 1 and grids[0].parent == obj and grids[0].hide_render
    n_coarse = len(grids[0].data.vertices)
    assert n_coarse < n_fine
    node = next(i for i in obj.procage.nodes if i.type == "subdivide_grid")
    assert abs(props.node_params(node).cell_size - cell * 2) < 1e-6
    assert runtime.peek(name).run.grid.n == n_coarse


def _polygons(me) -> np.ndarray:
    """(F, 3) float64 vertex means of a Blender mesh's faces."""
    n = len(me.polygons)
    pts = np.empty(len(me.vertices) * 3, np.float32)
    me.attributes["position"].data.foreach_get("vector", pts)
    pts = pts.reshape(-1, 3)
    corners = np.empty(len(me.loops), np.int32)
    me.attributes[".corner_vert"].data.foreach_get("value", corners)
    starts = np.empty(n, np.int32)
    me.polygons.foreach_get("loop_start", starts)
    sizes = np.diff(np.append(starts, len(corners)))
    return np.add.reduceat(pts[corners].astype(np.float64), starts, axis=0) / sizes[:, None]


def test_scrubbing_moves_points_only_and_shows_exactly_the_aged_frame(blender, building_with_grid):
    import bpy

    obj = building_with_grid(frames=8)
    name = obj.name
    runtime = blender.mod("procage_addon.timeline.runtime")
    bridge = blender.mod("procage_addon.bridge")
    aging = blender.mod("core.aging")
    merge = blender.mod("core.mesh").merge
    scene = bpy.context.scene
    scene.frame_set(1)
    assert obj.modifiers.get("ProcAge Hide") is not None
    writes = []
    real = bridge.write_mesh
    bridge.write_mesh = lambda me, mesh: writes.append(me.name) or real(me, mesh)
    try:
        for f in (4, 8, 2, 8, 5, 1):
            scene.frame_set(f)
            run = runtime.peek(name).run
            aged = aging.age_model(run.model, run.grid, run.state(f), run.pipeline.stage("aging"), frame=f,
                                   seed=run.seed)
            want = merge([aged.mesh, aged.debris])
            shown = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
            assert len(shown.polygons) == want.n_faces, f
            sizes = want.face_sizes()
            mean = np.add.reduceat(want.points[want.face_points], want.face_offsets[:-1], axis=0) / sizes[:, None]
            got = _polygons(shown)
            for a, b in ((got, mean), (mean, got)):  # every face shown is an aged face and the other way round
                assert aging.NearestHash(b, 0.05).nearest(a)[1].max() < 1e-4, f"frame {f}"
    finally:
        bridge.write_mesh = real
    assert writes == [], "scrubbing baked frames rewrote the building's topology"
    # the hidden faces stay in the data; the modifier removes them from what is drawn and rendered
    assert len(obj.data.polygons) > len(obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data.polygons)
    comp = bridge.read_point_float(obj.data, "composite")
    assert comp is not None and len(comp) == len(obj.data.vertices)
    # the shell's faces share points (side walls stand on the corners of the faces they join) and are drawn flat
    assert len(obj.data.vertices) < len(obj.data.loops) / 2
    shown = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    smooth = np.ones(len(shown.polygons), bool)
    shown.polygons.foreach_get("use_smooth", smooth)
    assert len(smooth) and not smooth.any()


def _counts(obj) -> tuple:
    import bpy

    return (len(bpy.data.node_groups), len(obj.modifiers), len(bpy.data.objects), len(bpy.data.meshes),
            len(bpy.data.materials))


def test_the_handler_adds_no_datablocks_to_a_prepared_building(blender, building_with_grid):
    import bpy

    obj = building_with_grid()
    name = obj.name
    runtime = blender.mod("procage_addon.timeline.runtime")
    assert runtime.hide_ready(obj), "Subdivide Grid did not give the building its hide modifier"
    assert obj.modifiers[0].name == runtime.HIDE_MODIFIER
    before = _counts(obj)
    runtime.forget()  # a run set up inside the handler (as after loading a file) prepares nothing either
    scene = bpy.context.scene
    for f in (3, 7, 2):
        scene.frame_set(f)
        assert _counts(obj) == before, f"frame {f}"
    assert runtime.peek(name).shown["frame"] == 2


def test_without_the_hide_modifier_the_handler_shows_the_plain_aged_mesh_and_adds_nothing(blender,
                                                                                          building_with_grid):
    import bpy

    obj = building_with_grid()
    name = obj.name
    runtime = blender.mod("procage_addon.timeline.runtime")
    aging = blender.mod("core.aging")
    merge = blender.mod("core.mesh").merge
    obj.modifiers.remove(obj.modifiers[runtime.HIDE_MODIFIER])
    before = _counts(obj)
    scene = bpy.context.scene
    scene.frame_set(4)
    assert _counts(obj) == before and not runtime.hide_ready(obj)
    run = runtime.peek(name).run
    aged = aging.age_model(run.model, run.grid, run.state(4), run.pipeline.stage("aging"), frame=4, seed=run.seed)
    want = merge([aged.mesh, aged.debris])
    assert len(obj.data.polygons) == want.n_faces and len(obj.data.vertices) == want.n_points
    assert obj.data.attributes.get(runtime.HIDDEN_ATTR) is None
    # a run set up outside the handler (Subdivide Grid) gives the modifier back, and the shell is shown again
    assert bpy.ops.procage.subdivide_grid() == {"FINISHED"}
    assert runtime.hide_ready(obj)
    shown = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    assert len(obj.data.polygons) >= len(shown.polygons)
    assert obj.data.attributes.get(runtime.HIDDEN_ATTR) is not None


def test_caches_of_unsaved_files_of_gone_or_old_processes_are_removed(blender, tmp_path, monkeypatch):
    import subprocess
    import sys
    import tempfile
    import time

    runtime = blender.mod("procage_addon.timeline.runtime")
    root = tmp_path / "tmp"
    monkeypatch.setattr(tempfile, "gettempdir", lambda: str(root))
    monkeypatch.setattr(runtime, "_UNSAVED", [])
    live = [subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"]) for _ in range(2)]
    try:
        cache = root / "procage_cache"  # a gone process's, a running one's, and a running one's a day old
        gone, running, stale = (cache / f"unsaved-{p}" for p in (2**22 + 12345, live[0].pid, live[1].pid))
        for folder in (gone, running, stale):
            (folder / "house").mkdir(parents=True)
        old = time.time() - runtime.UNSAVED_MAX_AGE - 60
        os.utime(stale, (old, old))
        base = runtime.unsaved_base()
        assert base == str(cache / f"unsaved-{os.getpid()}")
        assert not gone.exists() and running.exists() and not stale.exists()
    finally:
        for p in live:
            p.kill()
            p.wait(timeout=30)
