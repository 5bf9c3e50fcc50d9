"""Revisits in real Blender: the shell's face flags are written only when they changed, a kept frame keeps its
state, and whatever the order of visits every attribute equals a fresh write."""

from __future__ import annotations

import numpy as np

from tests.blender.attributes import mesh_attributes


def test_a_revisit_after_jumps_shows_exactly_what_a_fresh_write_shows(blender, building_with_grid):
    """The shell's face flags are written only when they changed (and neighbouring kept frames share them): after
    jumps back and forth, a failed frame and revisits, every attribute of the building equals a fresh write."""
    import bpy

    obj = building_with_grid(frames=8)
    name = obj.name
    runtime = blender.mod("procage_addon.timeline.runtime")
    handlers = blender.mod("procage_addon.timeline.handlers")
    display = blender.mod("procage_addon.timeline.display")
    scene = bpy.context.scene
    seen: dict[int, dict] = {}
    for i, f in enumerate((1, 2, 3, 8, 2, 7, 3, 3, 1, 8, 5, 4, 5)):
        scene.frame_set(f)
        got = mesh_attributes(obj.data)
        assert runtime.HIDDEN_ATTR in got and "material_index" in got and "position" in got
        # a fresh write of the same frame: nothing remembered, nothing kept, the frame aged again
        orun = runtime.peek(name)
        display.forget_written(obj.data)
        orun.aged_cache.clear()
        orun.aged_cache_bytes = 0
        assert handlers.show_frame(scene, obj, force=True)
        fresh = mesh_attributes(obj.data)
        assert sorted(got) == sorted(fresh), f
        for k in fresh:
            assert np.array_equal(got[k], fresh[k]), f"frame {f}: {k}"
        if i in (3, 6):  # a frame that cannot be shown hides every face: showing the frame again writes them back
            handlers.show_failure(scene, obj, RuntimeError("test"))
            assert handlers.show_frame(scene, obj, force=True)
            again = mesh_attributes(obj.data)
            for k in fresh:
                assert np.array_equal(again[k], fresh[k]), f"frame {f} after a failed frame: {k}"
        if f in seen:
            for k in fresh:
                assert np.array_equal(seen[f][k], fresh[k]), f"frame {f} again: {k}"
        seen[f] = fresh
        # and the next visit goes on from an object whose cache was emptied: refill it with a frame next door
        scene.frame_set(f % 8 + 1)


def test_a_revisit_reads_no_cache_file_and_writes_what_the_first_visit_wrote(blender, building_with_grid):
    """A kept aged frame keeps its state: a revisit reads nothing from the cache and ages nothing, and writes exactly
    what the first visit wrote, on the grid and on the building."""
    import bpy

    obj = building_with_grid(frames=4)
    name = obj.name
    runtime = blender.mod("procage_addon.timeline.runtime")
    scene = bpy.context.scene
    first = {}
    for f in (1, 2, 3, 4):
        scene.frame_set(f)
        obj = bpy.data.objects[name]
        first[f] = (mesh_attributes(obj.data), mesh_attributes(runtime.grid_object(obj).data))
    cache = runtime.peek(name).run.cache
    reads = []
    real = cache.read
    cache.read = lambda frame, *a, **k: reads.append(frame) or real(frame, *a, **k)
    try:
        for f in (2, 4, 1, 3):
            scene.frame_set(f)
            obj = bpy.data.objects[name]
            again = (mesh_attributes(obj.data), mesh_attributes(runtime.grid_object(obj).data))
            for want, got in zip(first[f], again):
                assert sorted(want) == sorted(got)
                for k in want:
                    assert np.array_equal(want[k], got[k]), f"frame {f}: {k}"
    finally:
        cache.read = real
    assert reads == []
