"""Weak points placed by a click on the surface: the ray through the mouse meets the building as shown (moved in
the scene or not), and the weak point lands there, read by the Ruin Shield node."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")


def test_a_ray_meets_the_building_where_its_surface_is(blender, building_with_grid):
    wp = blender.mod("procage_addon.ops.weak_points")
    props = blender.mod("procage_addon.ui.props")
    obj = building_with_grid(1, cell_size=0.3)
    name = obj.name
    obj.location = (5.0, -2.0, 0.0)
    bpy.context.view_layer.update()
    bpy.context.scene.frame_set(1)
    obj = bpy.data.objects[name]
    corners = np.array([obj.matrix_world @ v.co for v in obj.data.vertices])
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    mid = (lo + hi) / 2
    # from 20 m in front (−Y), straight at the middle of the front at 1.3 m height
    origin = (float(mid[0]), float(lo[1]) - 20.0, float(lo[2]) + 1.3)
    hit = wp.surface_hit(bpy.context, obj, origin, (0.0, 1.0, 0.0))
    assert hit is not None
    loc, normal = hit
    assert loc.x == pytest.approx(origin[0], abs=1e-4) and loc.z == pytest.approx(origin[2], abs=1e-4)
    assert lo[1] - 1e-3 <= loc.y <= lo[1] + 0.6  # on the front (a window is set in by less than that)
    assert normal.y < -0.5  # the face turned toward the ray
    assert wp.surface_hit(bpy.context, obj, origin, (0.0, -1.0, 0.0)) is None  # away from the building: a miss
    assert wp.surface_hit(bpy.context, obj, (origin[0], origin[1], hi[2] + 50), (0.0, 1.0, 0.0)) is None

    wp.add_weak_point(bpy.context, obj, loc, 0.4, 0.7)
    placed = props.viewport_weak_points(bpy.data.objects[name])
    assert len(placed) == 1
    local = np.asarray(loc) - np.array([5.0, -2.0, 0.0])
    np.testing.assert_allclose(placed[0]["position"], local, atol=1e-5)
    assert placed[0]["radius"] == pytest.approx(0.4) and placed[0]["damage"] == pytest.approx(0.7)


def test_the_click_tool_needs_a_building_and_a_viewport(blender):
    bpy.ops.mesh.primitive_cube_add()
    assert not bpy.ops.procage.weak_point_place.poll()
