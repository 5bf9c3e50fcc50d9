"""The presets as an asset library: every chosen building and scenario preset an object asset in its catalogue,
with a rendered thumbnail (an aged one for a scenario), and nothing else of ProcAge's working data in the file."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")


def test_the_library_holds_the_presets_as_assets_with_thumbnails(blender, tmp_path):
    assets = blender.mod("procage_addon.headless.assets")
    lines = []
    path = assets.build_library(str(tmp_path / "lib"), size=32, samples=2, only=("shed_house", "roof_beams"),
                                frames=3, say=lines.append)
    assert lines[-1].startswith("2 assets in")
    cats = (tmp_path / "lib" / assets.CATALOGUE_FILE).read_text().splitlines()
    assert "VERSION 1" in cats
    ids = {line.split(":")[1]: line.split(":")[0] for line in cats if line.count(":") == 2}
    assert ids == {assets.BUILDINGS: assets.catalogue_id(assets.BUILDINGS),
                   assets.SCENARIOS: assets.catalogue_id(assets.SCENARIOS)}
    bpy.ops.wm.open_mainfile(filepath=path)
    marked = {ob.name: ob for ob in bpy.data.objects if ob.asset_data is not None}
    assert set(marked) == {"shed_house", "roof_beams"}
    assert marked["shed_house"].asset_data.catalog_id == ids[assets.BUILDINGS]
    assert marked["roof_beams"].asset_data.catalog_id == ids[assets.SCENARIOS]
    assert "Thesis 6.4" in marked["roof_beams"].asset_data.description
    for ob in marked.values():
        assert ob.procage.role == "BUILDING" and not ob.procage.grid  # no grid object comes with it
        assert not ob.modifiers and not ob.hide_render
        assert any(n.type == "subdivide_grid" for n in ob.procage.nodes)  # ready to be aged once dropped
        pv = ob.preview
        assert pv is not None and tuple(pv.image_size) == (32, 32)
        px = np.empty(32 * 32 * 4, np.float32)
        pv.image_pixels_float.foreach_get(px)
        assert px.reshape(-1, 4)[:, :3].std() > 0.02  # a picture, not a flat colour
    assert not [ob.name for ob in bpy.data.objects if ob.asset_data is None and ob.type == "MESH"]
    assert "roof_beams thumbnail" not in bpy.data.objects


def test_an_appended_asset_is_a_building_ready_to_age(blender, tmp_path):
    assets = blender.mod("procage_addon.headless.assets")
    path = assets.build_library(str(tmp_path / "lib"), size=16, samples=1, only=("shed_house",), say=lambda s: None)
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    with bpy.data.libraries.load(path, link=False, assets_only=True) as (src, dst):
        dst.objects = ["shed_house"]
    obj = dst.objects[0]
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.procage.subdivide_grid() == {"FINISHED"}
    assert bpy.ops.procage.bake(frame_start=1, frame_end=2) == {"FINISHED"}
    grid = bpy.data.objects[obj.procage.grid]
    assert len(grid.data.vertices) > 100
