"""Semantics transfer (thesis 5.3.1 "Transfer Support"), material presets and the initial state."""

import numpy as np
import pytest

import core.semantics.cover as sem_cover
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
    transfer_cover,
    transfer_support,
    transfer_weights,
)
from core.simulation.state import LAYERS, State
from core.simulation.surface import point_areas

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


def cell_share(points, x0, x1, z0, z1, c):
    """(N,) share of the square cell c × c around each point of a front wall (y = 0) inside [x0, x1] × [z0, z1]:
    what a face covers of the points of a lattice of c-squares away from the wall's border."""
    x, z = points[:, 0], points[:, 2]
    ox = np.clip(np.minimum(x + c / 2, x1) - np.maximum(x - c / 2, x0), 0.0, None)
    oz = np.clip(np.minimum(z + c / 2, z1) - np.maximum(z - c / 2, z0), 0.0, None)
    return ox * oz / (c * c)


def expected_weights(points, x0, x1, z0, z1, c, fraction):
    """(N,) float32 weight of a window [x0, x1] × [z0, z1] on a lattice of c-squares: the share of each cell
    inside it, plus ``fraction`` of the share inside the ring one cell wide around it."""
    share = cell_share(points, x0, x1, z0, z1, c)
    reached = cell_share(points, x0 - c, x1 + c, z0 - c, z1 + c, c)
    return np.minimum(share + fraction * (reached - share), 1.0).astype(np.float32)


def window_cover(g, m):
    """``(share (N,), ring (N,))`` float64 of the window faces of ``m`` on every grid point."""
    pts, share, ring = transfer_cover(g, m, np.flatnonzero(m.select(["window"])))
    a, b = np.zeros(g.n), np.zeros(g.n)
    a[pts], b[pts] = share, ring
    return a, b


@pytest.mark.parametrize("window", [(1.5, 2.5, 1.0, 2.0), (1.53, 2.47, 1.07, 1.91)], ids=["aligned", "offset"])
def test_transfer_support_weighs_each_point_by_the_share_of_its_cell(window):
    c = 0.1
    x0, x1, z0, z1 = window
    m = panel_wall(*window)
    g = grid_of(m, c)
    st = state_of(g.n)
    params = TRANSFER_SCHEMA.make(input=["window"], layer="shield", value=0.9, fraction=0.5, mode="set")
    transfer_support(g, st, m, params)
    share, ring = window_cover(g, m)
    area = point_areas(g)
    # the shares add up to the window's area, the ring's to the band one cell wide around it
    assert abs((share * area).sum() - (x1 - x0) * (z1 - z0)) < 1e-9
    assert abs((ring * area).sum() - ((x1 - x0 + 2 * c) * (z1 - z0 + 2 * c) - (x1 - x0) * (z1 - z0))) < 1e-9
    w = np.minimum(share + 0.5 * ring, 1.0).astype(np.float32)
    touched = (share + ring) > 0
    np.testing.assert_array_equal(st.shield[touched], w[touched] * np.float32(0.9))
    x, z = g.points[:, 0], g.points[:, 2]
    inner = (x >= x0 + c / 2) & (x <= x1 - c / 2) & (z >= z0 + c / 2) & (z <= z1 - c / 2)  # cells inside
    outer = (x < x0 - 1.5 * c) | (x > x1 + 1.5 * c) | (z < z0 - 1.5 * c) | (z > z1 + 1.5 * c)  # beyond the ring
    assert inner.sum() > 50 and np.all(st.shield[inner] == np.float32(0.9))
    assert np.all(st.shield[outer] == np.float32(0.2)) and not touched[outer].any()
    assert (touched & ~inner).sum() > 30
    # the other layers are untouched
    assert np.all(st.support == np.float32(0.1)) and np.all(st.rain == 0) and np.all(st.composite == 0)
    if window[0] == 1.5:  # on the lattice: the outline takes half (a corner a quarter), the first row out a half ring
        np.testing.assert_array_equal(st.shield, np.where(touched, expected_weights(g.points, *window, c, 0.5)
                                                          * np.float32(0.9), np.float32(0.2)))
        on_edge = (np.abs(x - x0) < 1e-9) & (z > z0 + 1e-9) & (z < z1 - 1e-9)
        row = (np.abs(x - (x0 - c)) < 1e-9) & (z > z0 + 1e-9) & (z < z1 - 1e-9)
        assert on_edge.sum() == 9 and np.all(st.shield[on_edge] == np.float32(0.75) * np.float32(0.9))
        assert row.sum() == 9 and np.all(st.shield[row] == np.float32(0.25) * np.float32(0.9))


def test_a_strip_narrower_than_a_cell_gives_its_area_at_any_lattice_phase():
    """A 0.12 m rafter strip on a 0.2 m lattice: the points it crosses share its area by the part of their
    cells it covers, wherever it falls; a face over the whole wall covers its border points whole."""
    c = 0.2
    wall = quad(0, 4, 0, 3, "wall")
    g = grid_of(wall, c)
    area = point_areas(g)
    for x0 in (1.0, 1.03, 1.07, 1.1, 1.14, 1.19):
        model = merge([wall, quad(x0, x0 + 0.12, 0, 3, "beam")])
        pts, share, ring = transfer_cover(g, model, np.flatnonzero(model.select(["beam"])))
        assert abs((share * area[pts]).sum() - 0.12 * 3.0) < 1e-9, x0
        assert abs((ring * area[pts]).sum() - 2 * c * 3.0) < 1e-9, x0  # the ring: a cell on either side
        assert share.max() < 1.0 and share.max() >= 0.3 - 1e-9
    pts, share, _ = transfer_cover(g, wall, np.array([0]))
    assert len(pts) == g.n and np.all(share == 1.0)  # the wall's border points too


def test_transfer_modes_combine_once_per_point():
    c = 0.1
    win = (1.5, 2.5, 1.0, 2.0)
    m = panel_wall(*win)
    doubled = merge([m, quad(*win, "window")])  # the window face twice: still one contribution per point
    g = grid_of(m, c)
    w = expected_weights(g.points, *win, c, 0.5)
    touched = cell_share(g.points, win[0] - c, win[1] + c, win[2] - c, win[3] + c, c) > 0
    f32 = np.float32
    base = np.full(g.n, f32(0.2))
    expected = {"max": np.maximum(base, w * f32(0.6)), "min": np.minimum(base, w * f32(0.6)),
                "add": base + w * f32(0.6), "set": w * f32(0.6)}
    for mode, want in expected.items():
        st = state_of(g.n)
        transfer_support(g, st, doubled, TRANSFER_SCHEMA.make(input="window", layer="shield", value=0.6, mode=mode))
        np.testing.assert_allclose(st.shield[touched], want[touched], atol=1e-7, err_msg=mode)
        assert np.all(st.shield[~touched] == np.float32(0.2))
    # layers stay in range: shield is capped at 1, rain is not
    st = state_of(g.n)
    transfer_support(g, st, m, TRANSFER_SCHEMA.make(input="window", layer="shield", value=0.95, mode="add"))
    assert st.shield.max() == np.float32(1.0)
    transfer_support(g, st, m, TRANSFER_SCHEMA.make(input="window", layer="rain", value=3.0, fraction=0.0))
    share = cell_share(g.points, *win, c)
    assert np.all(st.rain[share == 1.0] == 3.0) and np.all(st.rain[share == 0] == 0) and st.rain.max() == 3.0
    np.testing.assert_allclose(st.rain, 3.0 * share, atol=1e-6)  # no ring: the outline takes half of it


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
    y, z = g.points[:, 1], g.points[:, 2]
    # the roof's points take it whole, except along the eaves and the gable edges, where part of their cell
    # is wall or gable (that part the ring reaches: a quarter of its value)
    inside = roof_pts & (z > 3.0 + 0.06) & (y > 0.1) & (y < 3.9)
    assert inside.sum() > 1000 and np.all(st.shield[inside] == 1.0)
    rim = roof_pts & ~inside
    assert np.all((st.shield[rim] > 0.25) & (st.shield[rim] <= 1.0))
    # gable points are below the roof planes; those farther than the ring's reach and their cell from both
    # get nothing, the nearer ones a quarter at most
    n = m.normals()
    dist = np.min([np.abs((g.points - m.points[m.face_points[m.face_offsets[f]]]) @ n[f]) for f in (7, 8)], axis=0)
    gab = g.symbol == g.symbols.index("gable")
    assert np.all(st.shield[gab & (dist > c + 0.75 * c)] == 0.0)
    assert np.all(st.shield[gab & (dist > 1e-6)] <= np.float32(0.25))
    assert (gab & (st.shield > 0) & (dist > 1e-6)).sum() > 20


def brute_cover(g, mesh, faces, reach, off):
    """Reference: one face at a time over every quarter of the grid mesh (no hash, no chunks), by the rule of
    :func:`core.semantics.cover.face_cover`."""
    from core.semantics.cover import PARALLEL, quarters

    q = quarters(g)
    tol = sem_cover.SBOX_REL * g.cell_size
    x, y, n = mesh.frames()
    share, reached = np.zeros(len(q.point)), np.zeros(len(q.point))
    centre = q.verts.mean(axis=1)
    for f in faces:
        idx = mesh.face_points[mesh.face_offsets[f]:mesh.face_offsets[f + 1]]
        o = mesh.points[idx[0]]
        ax = np.stack([x[f], y[f], n[f]])
        loc = (mesh.points[idx] - o) @ ax.T
        b0, b1 = loc.min(axis=0)[:2], loc.max(axis=0)[:2]
        near_face = np.all(np.abs(centre - mesh.points[idx].mean(axis=0)) <= np.ptp(mesh.points[idx], axis=0) / 2
                           + reach + g.cell_size, axis=1)  # a plain AABB test keeps it quick
        k = np.flatnonzero(near_face)
        d = (q.verts[k] - o) @ ax.T  # (K, 4, 3)
        lo, hi = d.min(axis=1), d.max(axis=1)
        par = np.abs(q.normal[k] @ n[f]) > PARALLEL

        def part(a0, a1, l0, l1, tol=tol):
            ext = a1 - a0
            span = np.minimum(a1, l1 + tol) - np.maximum(a0, l0 - tol)
            return np.where(ext > tol, np.clip(span / np.maximum(ext, tol), 0, 1), (a0 >= l0 - tol) & (a1 <= l1 + tol))

        def flat(grow, lo=lo, hi=hi, b0=b0, b1=b1):
            ou = np.clip(np.minimum(hi[:, 0], b1[0] + grow) - np.maximum(lo[:, 0], b0[0] - grow), 0, None)
            ov = np.clip(np.minimum(hi[:, 1], b1[1] + grow) - np.maximum(lo[:, 1], b0[1] - grow), 0, None)
            return np.clip(ou * ov / np.maximum((hi[:, 0] - lo[:, 0]) * (hi[:, 1] - lo[:, 1]), 1e-300), 0, 1)

        on = par & (np.abs(d[:, :, 2]).max(axis=1) <= tol)
        share[k] += np.where(on, flat(0.0), 0.0)
        box = (part(lo[:, 0], hi[:, 0], b0[0] - reach, b1[0] + reach)
               * part(lo[:, 1], hi[:, 1], b0[1] - reach, b1[1] + reach) * part(lo[:, 2], hi[:, 2], -off, off))
        near = np.abs(d[:, :, 2].mean(axis=1)) <= off + tol
        reached[k] = np.maximum(reached[k], np.where(par, np.where(near, flat(reach), 0.0), box))
    share = np.minimum(share, 1.0)
    reached = np.maximum(reached, share)
    tot = np.bincount(q.point, weights=q.area, minlength=g.n)
    s = np.bincount(q.point, weights=share * q.area, minlength=g.n) / tot
    r = np.bincount(q.point, weights=reached * q.area, minlength=g.n) / tot
    return s, np.maximum(r - s, 0.0)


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
    monkeypatch.setattr(sem_cover, "_MAX_PAIRS", 5000)  # force many chunks
    pts, w = transfer_weights(g, model, faces, 0.375)
    share, ring = brute_cover(g, model, faces, c, sem.RING_REACH)
    ref = share + 0.375 * ring
    assert np.array_equal(pts, np.flatnonzero(ref > 1e-12))
    np.testing.assert_allclose(w, np.minimum(ref[pts], 1.0), atol=1e-6)
    assert (w == 1.0).sum() > 1000 and ((w > 0) & (w < 1)).sum() > 1000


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
    # the second node sets 0.8 times the share of each cell its box (fraction 1) reaches
    reached = cell_share(g.points, 1.4, 2.6, 0.9, 2.1, c)
    want = np.where(reached > 0, reached.astype(np.float32) * np.float32(0.8), np.float32(0.3))
    np.testing.assert_allclose(st.support, want, atol=1e-7)
    full, half = np.isclose(reached, 1.0), np.isclose(reached, 0.5)
    assert np.all(st.support[full] == np.float32(0.8)) and full.sum() > 100 and half.sum() > 20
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
    x, z = g.points[:, 0], g.points[:, 2]
    s_w = cell_share(g.points, 1.5, 2.5, 1.0, 2.0, c)  # the window's share of each cell, the wall has the rest
    s_m = 1.0 - s_w
    ring_w = cell_share(g.points, 1.4, 2.6, 0.9, 2.1, c) - s_w
    ring_m = s_w - cell_share(g.points, 1.6, 2.4, 1.1, 1.9, c)  # the wall's ring: the window's outer 0.1 m
    on_edge = (np.abs(x - 1.5) < 1e-9) & (z > 1.0 + 1e-9) & (z < 2.0 - 1e-9)  # the outline, half window, half wall
    inner = (x > 1.6 + 1e-9) & (x < 2.4 - 1e-9) & (z > 1.1 + 1e-9) & (z < 1.9 - 1e-9)  # beyond the wall's ring
    far = (x < 1.35) | (x > 2.65) | (z < 0.85) | (z > 2.15)  # beyond the window's ring
    for layer in ("shield", "support", "composite"):
        arr = getattr(st, layer)
        m, w = float(mud.layers[layer]), float(win.layers[layer])
        weaker = np.minimum if layer in ("shield", "support") else np.maximum
        v = np.where(s_w >= 1.0, w, np.where(s_m >= 1.0, m, s_w * w + s_m * m))  # a cell in part: the mean
        want = weaker(weaker(v, v + win.fraction * ring_w * (weaker(v, w) - v)),
                      v + mud.fraction * ring_m * (weaker(v, m) - v))
        np.testing.assert_allclose(arr, want, rtol=1e-6, atol=1e-7, err_msg=layer)
        assert inner.sum() > 20 and np.all(arr[inner] == np.float32(w))
        assert far.sum() > 500 and np.all(arr[far] == np.float32(m))
    # on the outline: shield (0.5 + 1.0) / 2 = 0.75, then the mudbrick's ring (half the cell, fraction 0.5)
    # takes it a quarter of the way to 0.5
    assert on_edge.sum() == 9 and np.allclose(st.shield[on_edge], 0.6875, atol=1e-6)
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
    x, z = g.points[:, 0], g.points[:, 2]
    ring = (np.abs(x - 1.4) < 1e-9) & (z > 1.0 + 1e-9) & (z < 2.0 - 1e-9)  # the first row out: half its cell in
    corner = (np.abs(x - 1.4) < 1e-9) & (np.abs(z - 0.9) < 1e-9)  # the ring's corner: a quarter
    wall = Node("material", MATERIAL_SCHEMA.make(input="wall", preset="plaster"))
    window = Node("material", MATERIAL_SCHEMA.make(input="window", preset="window"))
    a = initial_state(g, m, [wall, window])
    b = initial_state(g, m, [window, wall])
    for layer in LAYER_NAMES:
        np.testing.assert_array_equal(getattr(a, layer), getattr(b, layer))
    assert ring.sum() == 9 and np.all(a.shield[ring] == np.float32(0.9))  # not weakened by a stronger window
    assert np.all(a.support[ring] == 0.0)
    path = tmp_path / "weak.toml"
    path.write_text('[material]\nname = "weak"\nfraction = 0.5\n[layers]\nshield = 0.3\nsupport = 0.0\n'
                    'composite = 0.0\n[aging]\ntechnique = "deepening"\n')
    weak = Node("material", MATERIAL_SCHEMA.make(input="window", preset=str(path)))
    c1 = initial_state(g, m, [wall, weak])
    np.testing.assert_allclose(c1.shield[ring], 0.9 + 0.5 * 0.5 * (0.3 - 0.9), rtol=1e-6)
    np.testing.assert_allclose(c1.shield[corner], 0.9 + 0.5 * 0.25 * (0.3 - 0.9), rtol=1e-6)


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
