"""A tiny Cycles render on the CPU shows the aging: frame 1 and frame 60 differ where the house aged."""

from __future__ import annotations

import numpy as np


def _setup_scene(render, scene, objects, width: int = 640, height: int = 480, samples: int = 32,
                 ground: bool = True, **camera) -> None:
    """Cycles settings, sun and sky, an optional ground plane and the camera framed on ``objects``, through the
    installed ``headless/render.py``."""
    render.configure_cycles(scene, width, height, samples)
    render.setup_lighting(scene)
    if ground:
        render.add_ground(scene, objects)
    render.frame_camera(scene, objects, **camera)


def _read_png(path: str) -> np.ndarray:
    """The pixels of a PNG as (H, W, 4) float32 in [0, 1], bottom row first (Blender's order)."""
    import bpy

    img = bpy.data.images.load(path, check_existing=False)
    try:
        w, h = img.size
        px = np.empty(w * h * 4, dtype=np.float32)
        img.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(img)
    return px.reshape(h, w, 4)


def test_tiny_cycles_render_differs_between_frame_1_and_60(blender, tmp_path, building_with_grid):
    import bpy

    render = blender.mod("procage_addon.headless.render")
    obj = building_with_grid(frames=60)
    scene = bpy.context.scene
    scene.frame_set(1)
    _setup_scene(render, scene, [obj], width=64, height=48, samples=4)
    assert scene.render.engine == "CYCLES" and scene.cycles.device == "CPU"
    assert scene.camera is not None and bpy.data.objects.get(render.SUN) is not None
    grid = blender.mod("procage_addon.timeline.runtime").grid_object(obj)
    assert grid.hide_render and not obj.hide_render
    a = _read_png(render.render_png(scene, str(tmp_path / "f001.png")))
    scene.frame_set(60)
    b = _read_png(render.render_png(scene, str(tmp_path / "f060.png")))
    assert a.shape == b.shape == (48, 64, 4)
    # the building covers a good part of the frame, and aging changed a visible share of its pixels
    diff = np.abs(a[..., :3] - b[..., :3]).max(axis=2)
    assert (diff > 0.02).mean() > 0.02, f"only {(diff > 0.02).mean():.3%} of the pixels changed"
    # same frame twice renders the same picture (fixed seed): the difference above is the aging
    scene.frame_set(1)
    c = _read_png(render.render_png(scene, str(tmp_path / "f001b.png")))
    np.testing.assert_allclose(c, a, atol=1.5 / 255)


def test_camera_frames_the_objects(blender):
    import bpy

    render = blender.mod("procage_addon.headless.render")
    scene = bpy.context.scene
    bpy.ops.mesh.primitive_cube_add(size=2.0, location=(3.0, 1.0, 1.0))
    cube = bpy.context.active_object
    scene.render.resolution_x, scene.render.resolution_y = 64, 48
    cam = render.frame_camera(scene, [cube])
    # every corner of the cube projects inside the view
    from bpy_extras.object_utils import world_to_camera_view
    from mathutils import Vector

    bpy.context.view_layer.update()
    for c in cube.bound_box:
        p = world_to_camera_view(scene, cam, cube.matrix_world @ Vector(c))
        assert 0.0 <= p.x <= 1.0 and 0.0 <= p.y <= 1.0 and p.z > 0.0
    lo, hi = render.world_bounds([cube])
    np.testing.assert_allclose(lo, [2, 0, 0], atol=1e-6)
    np.testing.assert_allclose(hi, [4, 2, 2], atol=1e-6)
    # calling again re-frames instead of adding another camera
    render.frame_camera(scene, [cube])
    assert [o.name for o in bpy.data.objects if o.type == "CAMERA"] == [render.CAMERA]


def test_aging_material_reads_the_attributes(blender):
    import bpy

    shading = blender.mod("procage_addon.shading")
    mat = shading.aging_material("wall")
    names = {n.attribute_name for n in mat.node_tree.nodes if n.type == "ATTRIBUTE"}
    assert {"wetness", "composite"} <= names and "rain" not in names  # rain grows with the cell size
    assert any(n.type == "BSDF_PRINCIPLED" for n in mat.node_tree.nodes)
    again = shading.aging_material("wall")
    assert again == mat and len([m for m in bpy.data.materials if m.name.startswith("ProcAge wall")]) == 1
    assert shading.palette_key("roof tile") == "roof_tile" and shading.palette_key("window_frame") == "window"


def _roof_means(blender, name: str) -> tuple[float, float]:
    """(mean rain, mean wetness) over the roof points of building ``name``'s grid object."""
    import bpy

    bridge = blender.mod("procage_addon.bridge")
    runtime = blender.mod("procage_addon.timeline.runtime")
    obj = bpy.data.objects[name]
    grid = runtime.peek(name).run.grid
    roof = np.isin(grid.symbol, [grid.symbols.index("tile")])  # the roof tiles
    assert roof.sum() > 50
    me = runtime.grid_object(obj).data
    rain, wet = bridge.read_point_float(me, "rain"), bridge.read_point_float(me, "wetness")
    assert rain is not None and wet is not None and len(wet) == grid.n
    area = blender.mod("core.simulation.surface").surface_of(grid).area  # the surface each point stands for
    np.testing.assert_allclose(wet, np.maximum(rain, 0.0) * (0.01 / area), rtol=1e-5)
    # the building's aged mesh carries the wetness of its points' grid points, as rain and composite
    aged = bridge.read_point_float(obj.data, "wetness")
    np.testing.assert_array_equal(aged, wet[runtime.peek(name).aged_map])
    return float(rain[roof].mean()), float(wet[roof].mean())


def test_wetness_does_not_depend_on_the_cell_size(blender, building_with_grid):
    import bpy

    bpy.context.scene.frame_set(4)
    fine = _roof_means(blender, building_with_grid(cell_size=0.1).name)
    coarse = _roof_means(blender, building_with_grid(cell_size=0.2, save=None).name)
    assert fine[1] > 0.05
    # rain: a water volume per point, growing with the surface a point stands for (on a sloped roof a 0.2 m
    # lattice point stands for less than 4 times a 0.1 m one: the lattice planes of all three axes cut it)
    assert coarse[0] / fine[0] > 1.2, (fine, coarse)
    assert 1 / 1.5 < coarse[1] / fine[1] < 1.5, (fine, coarse)
