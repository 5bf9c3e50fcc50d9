"""Semantics transfer (thesis 5.3.1 "Transfer Support"), material presets and the initial state."""

import numpy as np
import pytest

import core.semantics.nodes as sem
from core.errors import ProblemList
from core.grid import GRID_SCHEMA, subdivide_grid
from core.mesh import Mesh, merge
from core.schema import Node, get_node_type
from core.semantics import (
    LAYER_NAMES,
    MATERIAL_SCHEMA,
    TECHNIQUES,
    TRANSFER_SCHEMA,
    initial_state,
    list_materials,
    load_material,
    parse_material,
    transfer_support,
    transfer_weights,
)
from core.simulation.state import LAYERS, State

MATERIALS = ("plaster", "mudbrick", "stone", "roof_tile", "timber_beam", "window", "door")


def quad(x0, x1, z0, z1, symbol, y=0.0):
    """A rectangle in the plane y = const facing -y (a front wall panel)."""
    return Mesh.from_faces(np.array([(x0, y, z0), (x1, y, z0), (x1, y, z1), (x0, y, z1)], float), [[0, 1, 2, 3]],
                           symbol)


def panel_wall(wx0, wx1, wz0, wz1, w=4.0, h=3.0):
    """A front wall w × h with a window panel [wx0, wx1] × [wz0, wz1] and four wall panels around it."""
    parts = [quad(0, w, 0, wz0, "wall"), quad(0, w, wz1, h, "wall"), quad(0, wx0, wz0, wz1, "wall"),
             quad(wx1, w, wz0, wz1, "wall"), quad(wx0, wx1, wz0, wz1, "window")]
    m = merge(parts)
    m.facade = np.zeros(m.n_faces, np.int64)
    return m


def grid_of(mesh, cell):
    return subdivide_grid(mesh, GRID_SCHEMA.make(cell_size=cell))


def state_of(n, shield=0.2):
    return State.initial(n, shield=shield, support=0.1)


def boxes_expected(points, x0, x1, z0, z1, c, tol=1e-9):
    """(sbox, box) masks of a front-facing window [x0, x1] × [z0, z1] on y = 0, by direct comparison."""
    x, y, z = points.T
    sbox = (x >= x0 - tol) & (x <= x1 + tol) & (z >= z0 - tol) & (z <= z1 + tol) & (np.abs(y) <= tol)
    box = (x >= x0 - c - tol) & (x <= x1 + c + tol) & (z >= z0 - c - tol) & (z <= z1 + c + tol) & (np.abs(y) <= c)
    return sbox, box


@pytest.mark.parametrize("window", [(1.5, 2.5, 1.0, 2.0), (1.53, 2.47, 1.07, 1.91)], ids=["aligned", "offset"])
def test_transfer_support_box_and_sbox_values_are_exact(window):
    c = 0.1
    m = panel_wall(*window)
    g = grid_of(m, c)
    st = state_of(g.n)
    params = TRANSFER_SCHEMA.make(input=["window"], layer="shield", value=0.9, fraction=0.5, mode="set")
    transfer_support(g, st, m, params)
    sbox, box = boxes_expected(g.points, *window, c)
    ring = box & ~sbox
    assert sbox.sum() > 50 and ring.sum() > 30
    assert np.all(st.shield[sbox] == np.float32(0.9))
    assert np.all(st.shield[ring] == np.float32(0.9) * np.float32(0.5))
    assert np.all(st.shield[~box] == np.float32(0.2))
    # the other layers are untouched
    assert np.all(st.support == np.float32(0.1)) and np.all(st.rain == 0) and np.all(st.composite == 0)
    # the ring is exactly the first row of grid points around the window
    xs = np.unique(np.round(g.points[ring, 0], 9))
    assert xs.min() >= window[0] - c - 1e-9 and xs.max() <= window[1] + c + 1e-9


def test_transfer_modes_combine_once_per_point():
    c = 0.1
    win = (1.5, 2.5, 1.0, 2.0)
    m = panel_wall(*win)
    doubled = merge([m, quad(*win, "window")])  # the window face twice: still one contribution per point
    g = grid_of(m, c)
    sbox, box = boxes_expected(g.points, *win, c)
    ring = box & ~sbox
    f32 = np.float32
    expected = {"max": (0.6, 0.3), "min": (0.2, 0.2), "add": (f32(0.2) + f32(0.6), f32(0.2) + f32(0.3))}
    for mode, (inner_v, ring_v) in expected.items():
        st = state_of(g.n)
        transfer_support(g, st, doubled, TRANSFER_SCHEMA.make(input="window", layer="shield", value=0.6, mode=mode))
        assert np.allclose(st.shield[sbox], inner_v, atol=1e-7), mode
        assert np.allclose(st.shield[ring], ring_v, atol=1e-7), mode
        assert np.all(st.shield[~box] == np.float32(0.2))
    # layers stay in range: shield is capped at 1, rain is not
    st = state_of(g.n)
    transfer_support(g, st, m, TRANSFER_SCHEMA.make(input="window", layer="shield", value=0.95, mode="add"))
    assert st.shield.max() == np.float32(1.0)
    transfer_support(g, st, m, TRANSFER_SCHEMA.make(input="window", layer="rain", value=3.0, fraction=0.0))
    assert st.rain[sbox].min() == np.float32(3.0) and np.all(st.rain[ring] == 0) and st.rain.max() == 3.0


def test_no_face_selected_changes_nothing():
    m = panel_wall(1.5, 2.5, 1.0, 2.0)
    g = grid_of(m, 0.25)
    st = state_of(g.n)
    before = st.copy()
    transfer_support(g, st, m, TRANSFER_SCHEMA.make(input=["chimney"], layer="support", value=1.0))
    assert all(np.array_equal(getattr(st, k), getattr(before, k)) for k in LAYER_NAMES)


def gable(w=6.0, d=4.0, h=3.0, r=1.7):
    p = np.array([(0, 0, 0), (w, 0, 0), (w, d, 0), (0, d, 0), (0, 0, h), (w, 0, h), (w, d, h), (0, d, h),
                  (w / 2, 0, h + r), (w / 2, d, h + r)], float)
    faces = [[0, 3, 2, 1], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7], [4, 5, 8], [6, 7, 9],
             [5, 6, 9, 8], [7, 4, 8, 9]]
    names = ["floor", "wall", "wall", "wall", "wall", "gable", "gable", "roof", "roof"]
    m = Mesh.from_faces(p, faces)
    m.symbols = ["floor", "wall", "gable", "roof"]
    m.symbol = np.array([m.symbols.index(s) for s in names], np.int32)
    m.facade = np.arange(len(faces), dtype=np.int64)
    return m


def test_sloped_face_boxes_follow_the_face():
    c = 0.1
    m = gable()
    g = grid_of(m, c)
    st = state_of(g.n, shield=0.0)
    transfer_support(g, st, m, TRANSFER_SCHEMA.make(input="roof", layer="shield", value=1.0, fraction=0.25))
    roof_pts = g.symbol == g.symbols.index("roof")
    assert np.all(st.shield[roof_pts] == 1.0)
    # gable points are below the roof planes; those farther than a cell from both get nothing
    n = m.normals()
    dist = np.min([np.abs((g.points - m.points[m.face_points[m.face_offsets[f]]]) @ n[f]) for f in (7, 8)], axis=0)
    gab = g.symbol == g.symbols.index("gable")
    assert np.all(st.shield[gab & (dist > c + 1e-6)] == 0.0)
    assert np.all(np.isin(st.shield[gab & (dist > 1e-6) & (dist <= c - 1e-6)], [np.float32(0.25), 1.0]))
    assert (st.shield[gab] == np.float32(0.25)).sum() > 20


def brute_weights(g, mesh, faces, fraction):
    """Reference: one face at a time, every grid point, the same boxes as the module docstring states."""
    c = g.cell_size
    tol = sem.SBOX_REL * c
    x, y, n = mesh.frames()
    best = np.full(g.n, -1.0)
    for f in faces:
        idx = mesh.face_points[mesh.face_offsets[f]:mesh.face_offsets[f + 1]]
        o = mesh.points[idx[0]]
        ax = np.stack([x[f], y[f], n[f]])
        loc = (mesh.points[idx] - o) @ ax.T
        d = (g.points - o) @ ax.T
        lo, hi = loc.min(axis=0), loc.max(axis=0)
        ins = np.all((d[:, :2] >= lo[:2] - tol) & (d[:, :2] <= hi[:2] + tol), axis=1) & (np.abs(d[:, 2]) <= tol)
        inb = np.all((d[:, :2] >= lo[:2] - c - tol) & (d[:, :2] <= hi[:2] + c + tol), axis=1)
        inb &= np.abs(d[:, 2]) <= c + tol
        best = np.maximum(best, np.where(ins, 1.0, np.where(inb, fraction, -1.0)))
    pts = np.flatnonzero(best >= 0)
    return pts, best[pts]


def test_hashed_chunked_transfer_equals_brute_force(monkeypatch):
    c = 0.1
    m = gable(8.0, 6.0, 4.0, 2.3)
    g = grid_of(m, c)
    # 120 small random "window" faces on the four walls plus the two roof faces
    rng = np.random.default_rng(3)
    x, y, n = m.frames()
    parts = []
    for f in rng.choice([1, 2, 3, 4], size=120):
        o = m.points[m.face_points[m.face_offsets[f]]]
        u0, v0 = rng.uniform(0.0, 3.0), rng.uniform(0.2, 2.5)
        du, dv = rng.uniform(0.05, 1.5, size=2)
        corners = [o + (u0 + a) * x[f] + (v0 + b) * y[f] for a, b in ((0, 0), (du, 0), (du, dv), (0, dv))]
        parts.append(Mesh.from_faces(np.array(corners), [[0, 1, 2, 3]], "window"))
    model = merge([m] + parts)
    faces = np.flatnonzero(model.select(["window", "roof"]))
    monkeypatch.setattr(sem, "_MAX_PAIRS", 5000)  # force many chunks
    pts, w = transfer_weights(g, model, faces, 0.375)
    ref_pts, ref_w = brute_weights(g, model, faces, 0.375)
    assert np.array_equal(pts, ref_pts)
    assert np.array_equal(w, ref_w.astype(np.float32))


def test_initial_state_applies_semantics_nodes_in_order():
    c = 0.1
    m = panel_wall(1.5, 2.5, 1.0, 2.0)
    g = grid_of(m, c)
    nodes = [
        Node("transfer_support", TRANSFER_SCHEMA.make(input="*", layer="support", value=0.3)),
        Node("transfer_support", TRANSFER_SCHEMA.make(input="window", layer="support", value=0.8, fraction=1.0)),
        Node("transfer_support", TRANSFER_SCHEMA.make(input="*", layer="support", value=0.0), enabled=False),
        Node("subdivide_grid", GRID_SCHEMA.make(cell_size=c)),  # not a semantics node: skipped
    ]
    st = initial_state(g, m, nodes)
    assert isinstance(st, State) and st.n == g.n
    assert all(getattr(st, k).dtype == np.float32 and getattr(st, k).shape == (g.n,) for k in LAYERS)
    _, box = boxes_expected(g.points, 1.5, 2.5, 1.0, 2.0, c)
    assert np.all(st.support[box] == np.float32(0.8)) and np.all(st.support[~box] == np.float32(0.3))
    assert np.all(st.shield == 1.0) and np.all(st.rain == 0) and np.all(st.composite == 0)
    fresh = initial_state(g, m, [])
    assert np.all(fresh.shield == 1.0) and np.all(fresh.support == 0.0)


def test_material_presets_load_and_apply(tmp_path):
    assert set(MATERIALS) <= set(list_materials())
    for name in MATERIALS:
        mat = load_material(name)
        assert mat.name == name and mat.technique in TECHNIQUES
        assert set(mat.layers) >= {"shield", "support", "composite"}
        assert all(0.0 <= v <= 1.0 for v in mat.layers.values()) and 0.0 <= mat.fraction <= 1.0
        assert isinstance(mat.technique_params, dict) and mat.description
    assert load_material("timber_beam").technique_params["mode"] == "any"
    for name in MATERIALS:  # the suggested aging step is a valid node of that technique
        mat = load_material(name)
        node = mat.aging_node(("wall",))
        assert node.type == mat.technique and tuple(node.params.input) == ("wall",)
        if mat.technique == "peeling":
            from core.aging.peeling import parse_layers

            names, _, _, _ = parse_layers(node.params.layers)
            assert names[0] == "plaster"
    assert load_material("window").technique_params["mode"] == "all"
    c = 0.1
    m = panel_wall(1.5, 2.5, 1.0, 2.0)
    g = grid_of(m, c)
    nodes = [Node("material", MATERIAL_SCHEMA.make(input="wall", preset="mudbrick")),
             Node("material", MATERIAL_SCHEMA.make(input="window", preset="window"))]
    st = initial_state(g, m, nodes)
    mud, win = load_material("mudbrick"), load_material("window")
    sbox, box = boxes_expected(g.points, 1.5, 2.5, 1.0, 2.0, c)
    x, z = g.points[:, 0], g.points[:, 2]
    edge = sbox & ((np.abs(x - 1.5) < 1e-9) | (np.abs(x - 2.5) < 1e-9) | (np.abs(z - 1.0) < 1e-9)
                   | (np.abs(z - 2.0) < 1e-9))  # on the window's outline: the wall's faces claim it too
    inner = sbox & (x > 1.6 + 1e-9) & (x < 2.4 - 1e-9) & (z > 1.1 + 1e-9) & (z < 1.9 - 1e-9)  # beyond the wall's ring
    window_rim = sbox & ~edge & ~inner  # in the wall's ring
    for layer in ("shield", "support", "composite"):
        arr = getattr(st, layer)
        m, w = np.float32(mud.layers[layer]), np.float32(win.layers[layer])
        weaker = min if layer in ("shield", "support") else max
        assert inner.sum() > 20 and np.all(arr[inner] == w)
        assert edge.sum() > 20 and np.all(arr[edge] == weaker(m, w))
        np.testing.assert_allclose(arr[window_rim], w + np.float32(mud.fraction) * (weaker(m, w) - w), rtol=1e-6)
        # the wall around the window blends toward the weaker of the two by the window's fraction
        np.testing.assert_allclose(arr[box & ~sbox], m + np.float32(win.fraction) * (weaker(m, w) - m), rtol=1e-6)
        assert np.all(arr[~box] == m)
    assert get_node_type("material").schema.stage == "semantics"
    assert get_node_type("transfer_support").run is transfer_support
    # a material file given by path
    path = tmp_path / "lime.toml"
    path.write_text('[material]\nname = "lime"\n[layers]\nshield = 0.4\nsupport = 0.0\ncomposite = 0.1\n'
                    '[aging]\ntechnique = "deepening"\n[aging.params]\ndepth = 0.02\n')
    assert load_material(str(path)).layers["composite"] == 0.1


def test_material_rings_blend_toward_the_weaker_value_whatever_the_node_order(tmp_path):
    """A window (shield 1.0) in a plastered wall (0.9) leaves the wall around it at 0.9; a weak patch (0.3)
    pulls its surroundings halfway toward it; swapping the nodes changes nothing."""
    c = 0.1
    m = panel_wall(1.5, 2.5, 1.0, 2.0)
    g = grid_of(m, c)
    sbox, box = boxes_expected(g.points, 1.5, 2.5, 1.0, 2.0, c)
    ring = box & ~sbox
    wall = Node("material", MATERIAL_SCHEMA.make(input="wall", preset="plaster"))
    window = Node("material", MATERIAL_SCHEMA.make(input="window", preset="window"))
    a = initial_state(g, m, [wall, window])
    b = initial_state(g, m, [window, wall])
    for layer in LAYER_NAMES:
        np.testing.assert_array_equal(getattr(a, layer), getattr(b, layer))
    assert ring.sum() > 10 and np.all(a.shield[ring] == np.float32(0.9))  # not weakened by a stronger window
    assert np.all(a.support[ring] == 0.0)
    path = tmp_path / "weak.toml"
    path.write_text('[material]\nname = "weak"\nfraction = 0.5\n[layers]\nshield = 0.3\nsupport = 0.0\n'
                    'composite = 0.0\n[aging]\ntechnique = "deepening"\n')
    weak = Node("material", MATERIAL_SCHEMA.make(input="window", preset=str(path)))
    c1 = initial_state(g, m, [wall, weak])
    np.testing.assert_allclose(c1.shield[ring], 0.9 + 0.5 * (0.3 - 0.9), rtol=1e-6)


def test_bad_material_reports_file_key_and_value(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[material]\nname = "bad"\ncolour = "red"\nfraction = 2\n'
                    '[layers]\nshield = 1.5\ncomposite = "none"\n'
                    '[aging]\ntechnique = "melting"\n[extra]\nx = 1\n')
    with pytest.raises(ProblemList) as info:
        load_material(str(path))
    probs = {p.key: p for p in info.value.problems}
    assert set(probs) == {"material.colour", "material.fraction", "layers.shield", "layers.composite",
                          "layers.support", "aging.technique", "extra"}
    assert all(p.where == str(path) for p in info.value.problems)
    assert probs["layers.shield"].value == 1.5 and "[0, 1]" in probs["layers.shield"].expected
    assert probs["aging.technique"].value == "melting" and "'peeling'" in probs["aging.technique"].expected
    assert probs["layers.support"].value == "(missing)"
    text = str(info.value)
    assert str(path) in text and "layers.shield = 1.5" in text and "'melting'" in text
    with pytest.raises(ProblemList, match="plaster"):
        load_material("no_such_material")
    with pytest.raises(ProblemList, match="malformed"):
        (tmp_path / "broken.toml").write_text("[layers\n")
        load_material(str(tmp_path / "broken.toml"))
    with pytest.raises(ProblemList):
        parse_material({"layers": "high"}, "inline")
    # aging parameters are checked by the technique's own schema when the step is built
    odd = tmp_path / "odd.toml"
    odd.write_text('[layers]\nshield = 0.5\nsupport = 0.0\ncomposite = 0.0\n'
                   '[aging]\ntechnique = "deepening"\n[aging.params]\ndepth = -1.0\nspeed = 3\n')
    mat = load_material(str(odd))
    assert mat.name == "odd"
    with pytest.raises(ProblemList) as info:
        mat.aging_node()
    keys = {p.key for p in info.value.problems}
    assert keys == {"aging.params.depth", "aging.params.speed"}
    assert all(p.where == str(odd) for p in info.value.problems)


def test_layer_names_match_the_state():
    assert LAYER_NAMES == LAYERS
    assert TRANSFER_SCHEMA.param("layer").choices == LAYERS
