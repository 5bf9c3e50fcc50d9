"""Every shipped material preset loads, names a technique and gives a valid aging node of it."""

import pytest

from core.aging.peeling import parse_layers
from core.semantics import list_materials, load_material

REAL_BUILDINGS = ("flat_roof", "concrete", "brick", "glass", "metal_roof")


def test_real_building_materials_ship():
    assert set(REAL_BUILDINGS) <= set(list_materials())


@pytest.mark.parametrize("name", list_materials())
def test_preset_is_complete_and_its_technique_is_valid(name):
    mat = load_material(name)
    assert mat.name == name and mat.description and len(mat.description) <= 80
    assert set(mat.layers) == {"shield", "support", "composite"}
    assert all(0.0 <= v <= 1.0 for v in mat.layers.values()) and 0.0 <= mat.fraction <= 1.0
    node = mat.aging_node(("wall",))
    assert node.type == mat.technique and tuple(node.params.input) == ("wall",)
    if mat.technique == "peeling":
        names, lo, hi, _ = parse_layers(node.params.layers)
        assert len(names) >= 2 and lo[0] == 0.0 and hi[-1] == 1.0


def test_materials_differ_where_real_materials_do():
    glass, concrete, flat = (load_material(n) for n in ("glass", "concrete", "flat_roof"))
    assert glass.technique == "no_insert" and glass.layers["shield"] == 1.0
    assert concrete.layers["support"] > load_material("mudbrick").layers["support"]
    tile = load_material("roof_tile")
    assert flat.technique == "deepening" and flat.technique_params["depth"] < tile.technique_params["depth"]
