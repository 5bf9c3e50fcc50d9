"""A damage mask painted on the building (Weight Paint on its grid object): the painted points start damaged, the
others as without a mask; the mask is saved with the file and marks the cache outdated like any parameter."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")


def _paint(grid, chosen: np.ndarray, weight: float) -> None:
    vg = grid.vertex_groups.get("procage_damage") or grid.vertex_groups.new(name="procage_damage")
    vg.add([int(i) for i in chosen], weight, "REPLACE")


def test_painting_a_region_damages_it_and_only_it(blender, building_with_grid, tmp_path):
    wp = blender.mod("procage_addon.ops.weak_points")
    runtime = blender.mod("procage_addon.timeline.runtime")
    obj = building_with_grid(0, cell_size=0.25)
    name = obj.name
    grid = runtime.grid_object(obj)
    before_key = runtime.param_hash(obj)
    base = runtime.get(obj).run
    base0 = base.state(0)
    base_comp, base_shield = base0.composite.copy(), base0.shield.copy()
    base3 = base.state(3).composite.copy()
    pts = np.asarray(base.grid.points)
    # a patch of the front: the points in a 1.5 m box at one end of the wall, above the ground
    lo = pts.min(axis=0)
    chosen = np.flatnonzero((pts[:, 0] < lo[0] + 1.5) & (pts[:, 2] > lo[2] + 1.0) & (pts[:, 2] < lo[2] + 2.5))
    assert 10 < len(chosen) < len(pts) // 4
    assert len(grid.data.vertices) == len(pts)
    _paint(grid, chosen, 0.9)
    assert wp.store_painted_damage(grid) is True
    assert wp.store_painted_damage(grid) is False  # the same weights: nothing changes
    tables = wp.painted_weak_points(bpy.data.objects[name])
    assert [t["damage"] for t in tables] == [0.9] and len(tables[0]["positions"]) == len(chosen)
    after_key = runtime.param_hash(bpy.data.objects[name])
    assert after_key != before_key  # a painted mask is a parameter: the cache of the unpainted one is outdated
    run = runtime.get(bpy.data.objects[name]).run
    s0 = run.state(0)
    painted = np.zeros(len(pts), bool)
    painted[chosen] = True
    np.testing.assert_array_equal(s0.composite[painted], np.maximum(base_comp[painted], np.float32(0.9)))
    assert (s0.shield[painted] == 0).all()
    np.testing.assert_array_equal(s0.composite[~painted], base_comp[~painted])  # nothing elsewhere
    np.testing.assert_array_equal(s0.shield[~painted], base_shield[~painted])
    s3 = run.state(3).composite
    assert s3[painted].mean() > base3[painted].mean() + 0.5

    # saved with the file: reopened, the same mask and the same parameter hash
    path = str(tmp_path / "painted.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects[name]
    again = wp.painted_weak_points(obj)
    assert [len(t["positions"]) for t in again] == [len(chosen)]
    assert runtime.param_hash(obj) == after_key


def test_weights_are_read_in_steps_and_zero_is_no_damage(blender, building_with_grid):
    wp = blender.mod("procage_addon.ops.weak_points")
    runtime = blender.mod("procage_addon.timeline.runtime")
    obj = building_with_grid(0, cell_size=0.3)
    grid = runtime.grid_object(obj)
    assert wp.painted_weak_points(obj) == []  # no mask yet
    _paint(grid, np.arange(0, 20), 0.42)
    _paint(grid, np.arange(20, 30), 0.01)  # under half a step: no damage
    _paint(grid, np.arange(30, 35), 1.0)
    wp.store_painted_damage(grid)
    tables = wp.painted_weak_points(obj)
    assert [(t["damage"], len(t["positions"])) for t in tables] == [(0.4, 20), (1.0, 5)]
    me = grid.data
    pts = np.empty(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", pts)
    np.testing.assert_allclose(np.asarray(tables[1]["positions"]), pts.reshape(-1, 3)[30:35], atol=1e-6)


def test_paint_damage_enters_weight_paint_and_stores_on_the_way_out(blender, building_with_grid):
    wp = blender.mod("procage_addon.ops.weak_points")
    runtime = blender.mod("procage_addon.timeline.runtime")
    obj = building_with_grid(0, cell_size=0.3)
    name = obj.name
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.procage.paint_damage() == {"FINISHED"}
    grid = runtime.grid_object(bpy.data.objects[name])
    assert bpy.context.mode == "PAINT_WEIGHT" and bpy.context.active_object == grid
    assert grid.vertex_groups.active.name == wp.DAMAGE_GROUP
    _paint(grid, np.arange(5), 1.0)
    assert bpy.ops.procage.paint_damage() == {"FINISHED"}
    assert bpy.context.mode == "OBJECT"
    assert [len(t["positions"]) for t in wp.painted_weak_points(bpy.data.objects[name])] == [5]
    bpy.ops.mesh.primitive_cube_add()
    assert not bpy.ops.procage.paint_damage.poll()


def test_leaving_weight_paint_any_way_stores_the_mask(blender, building_with_grid):
    wp = blender.mod("procage_addon.ops.weak_points")
    runtime = blender.mod("procage_addon.timeline.runtime")
    obj = building_with_grid(0, cell_size=0.3)
    name = obj.name
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.procage.paint_damage() == {"FINISHED"}
    grid = runtime.grid_object(bpy.data.objects[name])
    wp._on_mode_change()  # what the mode watch (bpy.msgbus, on Object.mode) calls: the grid is painting
    _paint(grid, np.arange(7), 0.5)
    bpy.ops.object.mode_set(mode="OBJECT")  # left by hand, not by the button
    wp._on_mode_change()
    assert [(t["damage"], len(t["positions"])) for t in wp.painted_weak_points(bpy.data.objects[name])] == [(0.5, 7)]
