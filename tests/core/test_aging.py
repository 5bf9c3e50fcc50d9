"""Aging application: deepening, peeling, no_insert, debris and age_model (core.aging)."""

import numpy as np
import pytest

from core.aging import age_model
from core.aging.debris import hash_uniform
from core.aging.peeling import parse_layers
from core.errors import ProblemList
from core.grammar.model import Inserts, ProceduralModel
from core.grid import GridModel
from core.mesh import Mesh, merge
from core.schema import Node, get_node_type
from core.simulation.state import State

# ---------------------------------------------------------------------------------------------- fixtures


def node(t, enabled=True, **kw):
    return Node(t, get_node_type(t).schema.make(**kw), enabled)


def quad_grid(nx, ny, origin, ex, ey, symbol, facade=0):
    """nx × ny quads on the parallelogram origin + i·ex + j·ey (normal ex × ey), points welded."""
    origin, ex, ey = (np.asarray(v, float) for v in (origin, ex, ey))
    i, j = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), indexing="ij")
    pts = origin + i.ravel()[:, None] * ex + j.ravel()[:, None] * ey
    idx = lambda a, b: a * (ny + 1) + b  # noqa: E731
    faces = [[idx(a, b), idx(a + 1, b), idx(a + 1, b + 1), idx(a, b + 1)] for a in range(nx) for b in range(ny)]
    return Mesh.from_faces(pts, faces, symbol, facade)


def roof(n=4, h=1.0, z=0.0, symbol="roof"):
    return quad_grid(n, n, (0, 0, z), (h, 0, 0), (0, h, 0), symbol)


def state_from(grid, fn):
    """A State whose composite is fn(points) (N,) at the grid points."""
    s = State.initial(grid.n)
    s.composite = np.asarray(fn(grid.points), np.float32)
    return s


def at(points, *xyz):
    """Mask of points equal to any of the given coordinates."""
    m = np.zeros(len(points), bool)
    for p in xyz:
        m |= np.all(np.abs(points - np.asarray(p, float)) < 1e-9, axis=1)
    return m


def unit_box(symbol="tile"):
    """A unit-box asset (6 quads, outward normals)."""
    c = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], float)
    faces = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [1, 3, 7, 5], [3, 2, 6, 7], [2, 0, 4, 6]]
    return Mesh.from_faces(c, faces, symbol)


def slot_transforms(mesh, faces, depth):
    """(K, 4, 4) unit box → slot of each face: x along its first edge, y along its last, z along the normal."""
    out = []
    n = mesh.normals()
    for f in faces:
        c = mesh.points[mesh.face_points[mesh.face_offsets[f]:mesh.face_offsets[f + 1]]]
        t = np.eye(4)
        t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = c[1] - c[0], c[3] - c[0], n[f] * depth, c[0]
        out.append(t)
    return np.array(out)


def with_inserts(mesh, faces, asset, symbol, depth=0.05):
    """The model with ``faces`` turned into slots, one ``asset`` instance each (symbol ``symbol``)."""
    mesh = mesh.copy()
    slot = np.zeros(mesh.n_faces, np.int8)
    slot[faces] = 1
    mesh.attrs["slot"] = slot
    sym = mesh.symbol_id(symbol)
    faces = np.asarray(faces, np.int64)
    ins = Inserts(np.zeros(len(faces), np.int32), [asset], slot_transforms(mesh, faces, depth), faces,
                  np.full(len(faces), sym, np.int32))
    return ProceduralModel(mesh, ins, {asset: unit_box(asset)})


def corners_of(mesh):
    """(F, 4, 3) corner positions of an all-quad mesh."""
    return mesh.points[mesh.face_points].reshape(-1, 4, 3)


# ---------------------------------------------------------------------------------------------- deepening


def test_deepening_moves_points_by_composite_times_depth_along_minus_normal():
    # a sloped roof (normal not axis-aligned) so that the direction is really the normal
    m = quad_grid(5, 4, (0, 0, 0), (1, 0, 0), (0, np.cos(0.5), np.sin(0.5)), "roof")
    g = GridModel.from_mesh(m, 1.0)
    rng = np.random.default_rng(3)
    s = State.initial(g.n)
    s.composite = rng.uniform(0.0, 0.95, g.n).astype(np.float32)
    out = age_model(ProceduralModel(m), g, s, [node("deepening", input="roof", depth=0.3, antialias_iterations=0)])
    assert out.mesh.n_faces == m.n_faces and out.stats["faces_removed"] == 0
    normal = m.normals()[0]
    c = dict(zip(map(tuple, np.round(g.points, 9)), s.composite.astype(np.float64)))
    before = corners_of(m).reshape(-1, 3)
    expect = before - normal * (0.3 * np.array([c[tuple(p)] for p in np.round(before, 9)]))[:, None]
    np.testing.assert_allclose(corners_of(out.mesh).reshape(-1, 3), expect, rtol=0, atol=1e-12)


def test_a_quad_with_all_points_destroyed_is_removed_one_alive_point_keeps_it():
    m = roof(4)
    g = GridModel.from_mesh(m, 1.0)
    # quad (1,1)-(2,2): all four corners destroyed; quad (3,0)-(4,1): three of four
    dead = at(g.points, (1, 1, 0), (2, 1, 0), (1, 2, 0), (2, 2, 0), (3, 0, 0), (4, 0, 0), (4, 1, 0))
    s = state_from(g, lambda p: np.where(dead, 1.0, 0.2))
    for it in (2, 0):
        out = age_model(ProceduralModel(m), g, s, [node("deepening", input="roof", depth=0.1,
                                                        antialias_iterations=it)])
        assert out.mesh.n_faces == m.n_faces - 1
        assert out.stats["faces_removed"] == 1 and out.stats["collapsed_area"] == pytest.approx(1.0)
    quads = {tuple(sorted(map(tuple, np.round(q[:, :2])))) for q in corners_of(out.mesh)}
    assert ((1, 1), (1, 2), (2, 1), (2, 2)) not in quads  # the fully destroyed quad
    assert ((3, 0), (3, 1), (4, 0), (4, 1)) in quads  # its alive corner keeps it
    assert len(quads) == 15


def test_hole_threshold_below_one_counts_points_as_destroyed_earlier():
    m = roof(2)
    g = GridModel.from_mesh(m, 1.0)
    s = state_from(g, lambda p: np.full(len(p), 0.8))
    keep = age_model(ProceduralModel(m), g, s, [node("deepening", input="roof", hole_threshold=0.9)])
    gone = age_model(ProceduralModel(m), g, s, [node("deepening", input="roof", hole_threshold=0.75)])
    assert keep.mesh.n_faces == 4 and gone.mesh.n_faces == 0 and gone.stats["faces_removed"] == 4


def test_antialiasing_moves_points_away_from_the_hole_only_next_to_a_destroyed_point():
    m = roof(6)
    g = GridModel.from_mesh(m, 1.0)
    hole = np.array([3.0, 3.0, 0.0])
    s = state_from(g, lambda p: at(p, hole).astype(float))
    plain = age_model(ProceduralModel(m), g, s, [node("deepening", input="roof", depth=0.2, antialias_iterations=0)])
    eased = age_model(ProceduralModel(m), g, s, [node("deepening", input="roof", depth=0.2, antialias_strength=0.5,
                                                      antialias_iterations=1)])
    a, b = corners_of(plain.mesh).reshape(-1, 3), corners_of(eased.mesh).reshape(-1, 3)
    orig = corners_of(m).reshape(-1, 3)
    move = b - a
    edge_nbr = np.isclose(np.abs(orig - hole).sum(axis=1), 1.0) & np.isclose(orig[:, 2], 0)
    others = ~edge_nbr & ~at(orig, hole)
    np.testing.assert_array_equal(move[others], 0.0)  # no destroyed neighbour: no move at all
    assert edge_nbr.sum() == 4 * 4  # the 4 edge neighbours of the hole, each a corner of 4 faces
    toward = np.einsum("ij,ij->i", move[edge_nbr], hole - orig[edge_nbr])
    assert np.all(toward < 0)  # thesis 5.3.2: the rest move away from the hole
    # exact: one destroyed neighbour, sunk by the depth → strength × (p − h) = 0.5 × (p − hole + [0, 0, 0.2]),
    # longer than the depth, so clamped to 0.2 along it
    away = orig[edge_nbr] - hole + [0.0, 0.0, 0.2]
    np.testing.assert_allclose(move[edge_nbr], 0.2 * away / np.linalg.norm(away, axis=1)[:, None], atol=1e-12)
    # the destroyed point has no destroyed neighbour: it only sinks
    sunk = b[at(orig, hole)]
    np.testing.assert_allclose(sunk, np.broadcast_to(hole - [0, 0, 0.2], sunk.shape), atol=1e-12)


def test_tiles_in_a_hole_are_not_placed_and_tiles_at_its_border_lean_in():
    m = roof(4, symbol="roof")
    model = with_inserts(m, np.arange(m.n_faces), "tile", "tile")
    g = GridModel.from_mesh(m, 1.0)
    dead = at(g.points, (1, 1, 0), (2, 1, 0), (1, 2, 0), (2, 2, 0))
    s = state_from(g, lambda p: dead.astype(float))
    out = age_model(model, g, s, [node("deepening", input="tile", depth=0.2, antialias_iterations=0)])
    hole_slot = int(np.flatnonzero(at(m.centroids(), (1.5, 1.5, 0)))[0])
    assert not out.kept[hole_slot] and out.kept.sum() == m.n_faces - 1
    inst = out.mesh.attrs["instance"]
    assert hole_slot not in set(inst.tolist())
    assert set(inst[inst >= 0].tolist()) == set(np.flatnonzero(out.kept).tolist())
    assert out.stats["instances_dropped"] == 1
    # the tile on slot (0,0)-(1,1) has its corner (1,1) destroyed: that corner sank by depth, (0,0) not
    t0 = int(np.flatnonzero(at(m.centroids(), (0.5, 0.5, 0)))[0])
    p = out.mesh.points[out.mesh.face_points[np.repeat(inst == t0, out.mesh.face_sizes())]]
    low = p[np.argmin(p[:, 2])]
    assert np.allclose(low[:2], (1, 1)) and low[2] == pytest.approx(-0.2)
    assert np.isclose(p[np.all(np.isclose(p[:, :2], (0, 0)), axis=1), 2].min(), 0.0)  # the far corner stays
    # its top face is tilted toward the hole: the tile leans in
    top = p[p[:, 2] > p[:, 2].min() + 0.01]
    assert top[:, 2].max() - top[:, 2].min() > 0.1


def test_unselected_faces_pass_through_unchanged():
    r = roof(3)
    w = quad_grid(3, 2, (0, 0, -2), (1, 0, 0), (0, 0, 1), "wall", facade=1)
    m = merge([r, w])
    g = GridModel.from_mesh(m, 1.0)
    s = state_from(g, lambda p: np.full(len(p), 0.7))
    out = age_model(ProceduralModel(m), g, s, [node("deepening", input="roof", depth=0.5)])
    walls = out.mesh.select("wall")
    np.testing.assert_array_equal(corners_of(out.mesh.subset(walls)), corners_of(w))
    assert not np.allclose(corners_of(out.mesh.subset(~walls)), corners_of(r))


# ---------------------------------------------------------------------------------------------- peeling

LAYERS = [{"name": "plaster", "min": 0.0, "max": 0.3, "depth": 0.0},
          {"name": "brick", "min": 0.3, "max": 0.7, "depth": 0.03},
          {"name": "brick2", "min": 0.7, "max": 1.0, "depth": 0.12}]


def peeled_wall(line_c, thickness=0.3, layers=LAYERS):
    """A wall in the plane y = 0 facing −y, 6 × 2 quads; the composite is line_c[i] on the x = i line."""
    w = quad_grid(6, 2, (0, 0, 0), (1, 0, 0), (0, 0, 1), "wall")
    assert np.allclose(w.normals(), [0, -1, 0])
    g = GridModel.from_mesh(w, 1.0)
    s = state_from(g, lambda p: np.asarray(line_c)[np.round(p[:, 0]).astype(int)])
    out = age_model(ProceduralModel(w), g, s, [node("peeling", input="wall", layers=layers, thickness=thickness)])
    return w, out


def test_peeling_picks_the_layer_by_the_face_composite_and_sets_it_back_by_its_depth():
    # face columns' composites (mean of their lines): 0.1, 0.3, 0.5, 0.65, 0.9, 1.0
    w, out = peeled_wall([0.1, 0.1, 0.5, 0.5, 0.8, 1.0, 1.0])
    m = out.mesh
    main = np.flatnonzero(np.isclose(np.abs(m.normals()[:, 1]), 1.0))  # faces facing ±y: the layer surfaces
    col = np.floor(m.centroids()[main, 0]).astype(int)
    layer = m.attrs["layer"][main]
    want = {0: 0, 1: 1, 2: 1, 3: 1, 4: 2}
    assert sorted(set(col.tolist())) == [0, 1, 2, 3, 4]  # column 5 (composite 1) is a hole
    for c, k in zip(col, layer):
        assert want[c] == k
    depth = np.array([0.0, 0.03, 0.12])
    np.testing.assert_allclose(m.centroids()[main, 1], depth[layer], atol=1e-12)
    np.testing.assert_allclose(m.normals()[main], [[0, -1, 0]] * len(main), atol=1e-12)
    assert out.stats["nodes"][0]["layers"] == {"plaster": 2, "brick": 6, "brick2": 2}
    assert out.stats["nodes"][0]["holes"] == 2 and out.stats["faces_removed"] == 2


def test_peeling_side_walls_join_layers_and_line_the_hole():
    w, out = peeled_wall([0.1, 0.1, 0.5, 0.5, 0.8, 1.0, 1.0], thickness=0.3)
    m = out.mesh
    side = np.flatnonzero(np.isclose(np.abs(m.normals()[:, 0]), 1.0))  # faces facing ±x: steps between columns
    c = m.centroids()[side]
    y_lo = np.array([m.points[m.face_points[m.face_offsets[f]:m.face_offsets[f + 1]], 1].min() for f in side])
    y_hi = np.array([m.points[m.face_points[m.face_offsets[f]:m.face_offsets[f + 1]], 1].max() for f in side])
    steps = {(round(x, 6), round(lo, 6), round(hi, 6)) for x, lo, hi in zip(c[:, 0], y_lo, y_hi)}
    # plaster|brick at x=1: 0 → 0.03; brick2 at x=4: 0.03 → 0.12; hole at x=5: 0.12 → 0.3; border x=0, x=6
    assert steps == {(1.0, 0.0, 0.03), (4.0, 0.03, 0.12), (5.0, 0.12, 0.3), (6.0, 0.0, 0.3)}
    # each step is one wall per face row (2 rows), facing the deeper side
    assert len(side) == 8
    for f, x in zip(side, c[:, 0]):
        assert m.normals()[f, 0] == pytest.approx(-1.0 if np.isclose(x, 6.0) else 1.0)
    # walls from the wall's unselected border (top/bottom edges) too: faces facing ±z
    top_bottom = np.isclose(np.abs(m.normals()[:, 2]), 1.0)
    assert top_bottom.sum() > 0
    # layer of a side wall: its shallower side's
    lay = dict(zip(np.round(c[:, 0], 6), m.attrs["layer"][side]))
    assert lay[1.0] == 0 and lay[4.0] == 1 and lay[5.0] == 2 and lay[6.0] == 0


def test_peeling_undamaged_wall_stays_in_place_and_all_gone_opens_a_hole_everywhere():
    w, out = peeled_wall([0.0] * 7)
    np.testing.assert_allclose(corners_of(out.mesh), corners_of(w), atol=1e-12)
    assert np.all(out.mesh.attrs["layer"] == 0)
    _, gone = peeled_wall([1.0] * 7)
    assert gone.stats["nodes"][0]["holes"] == 12
    assert not np.any(np.isclose(np.abs(gone.mesh.normals()[:, 1]), 1.0))  # no surface left, only reveals


def test_peeling_layers_are_checked_with_every_problem_reported():
    with pytest.raises(ProblemList) as e:
        parse_layers([{"name": "a", "min": 0.0, "max": 0.5, "depth": 0.1},
                      {"name": "b", "min": 0.4, "max": 0.3, "depth": 0.05, "color": 1}])
    text = str(e.value)
    assert "layers[1].min" in text and "layers[1].max" in text and "layers[1].depth" in text
    assert "layers[1].color" in text
    names, lo, hi, depth = parse_layers(LAYERS)
    assert names == ["plaster", "brick", "brick2"] and list(hi) == [0.3, 0.7, 1.0]


# ---------------------------------------------------------------------------------------------- no_insert


def window_model():
    """A wall (y = 0, facing −y) with three 1 × 1 window slots at x = 0, 2, 4."""
    w = quad_grid(5, 1, (0, 0, 0), (1, 0, 0), (0, 0, 1), "wall")
    return w, with_inserts(w, [0, 2, 4], "window", "window", depth=0.1)


@pytest.mark.parametrize("mode, dropped", [("all", [0]), ("any", [0, 1])])
def test_no_insert_any_and_all(mode, dropped):
    w, model = window_model()
    g = GridModel.from_mesh(w, 1.0)
    # window 0 (x 0..1): every point destroyed; window 1 (x 2..3): only the x = 2 line; window 2: none
    s = state_from(g, lambda p: np.where((p[:, 0] <= 1.0) | np.isclose(p[:, 0], 2.0), 1.0, 0.3))
    out = age_model(model, g, s, [node("no_insert", input="window", mode=mode)])
    assert list(np.flatnonzero(~out.kept)) == dropped
    inst = out.mesh.attrs["instance"]
    assert set(inst[inst >= 0].tolist()) == set(np.flatnonzero(out.kept).tolist())
    # no displacement: the wall faces and the kept windows are where they were
    full = model.realize(keep=out.kept)
    np.testing.assert_array_equal(np.sort(out.mesh.points, axis=0), np.sort(full.points, axis=0))


def test_dropped_windows_fall_as_debris_of_their_own():
    w, model = window_model()
    g = GridModel.from_mesh(w, 1.0)
    s = state_from(g, lambda p: (p[:, 0] <= 1.0).astype(float))
    out = age_model(model, g, s, [node("no_insert", input="window", mode="all"), node("debris", density=40.0)])
    assert list(np.flatnonzero(~out.kept)) == [0]
    assert set(out.debris.attrs["record"].tolist()) == {-1}  # instance 0 → record -1 - 0
    assert out.stats["collapsed_area"] == pytest.approx(1.0)
    # walls fall on either side of the wall plane, onto the ground (the model's lowest point, z = 0)
    boxes = out.debris.points.reshape(-1, 8, 3)
    np.testing.assert_allclose(boxes[:, :, 2].min(axis=1), 0.0, atol=1e-9)
    y = boxes[:, :, 1].mean(axis=1)
    assert (y > 0).any() and (y < 0).any()


def test_no_insert_selects_by_asset_name_or_symbol_only():
    w, model = window_model()
    g = GridModel.from_mesh(w, 1.0)
    s = state_from(g, lambda p: np.ones(len(p)))
    assert age_model(model, g, s, [node("no_insert", input="beam")]).kept.all()
    assert not age_model(model, g, s, [node("no_insert", input="window")]).kept.any()


# ---------------------------------------------------------------------------------------------- debris


def house(z_roof=3.0, slab_z=1.0):
    """A 4 × 4 box: floor at z = 0 (facing down), walls, a flat 4 × 4-quad roof, and an inner slab at
    z = slab_z over x in [0, 2] (facing up)."""
    floor = quad_grid(4, 4, (0, 0, 0), (0, 1, 0), (1, 0, 0), "floor")
    walls = [quad_grid(4, 3, (0, 0, 0), (1, 0, 0), (0, 0, 1), "wall"),
             quad_grid(4, 3, (4, 0, 0), (0, 1, 0), (0, 0, 1), "wall"),
             quad_grid(4, 3, (4, 4, 0), (-1, 0, 0), (0, 0, 1), "wall"),
             quad_grid(4, 3, (0, 4, 0), (0, -1, 0), (0, 0, 1), "wall")]
    slab = quad_grid(2, 4, (0, 0, slab_z), (1, 0, 0), (0, 1, 0), "slab")
    top = quad_grid(4, 4, (0, 0, z_roof), (1, 0, 0), (0, 1, 0), "roof")
    return merge([floor, *walls, slab, top])


def test_debris_lands_on_the_surface_below_and_only_where_something_fell():
    m = house()
    g = GridModel.from_mesh(m, 1.0)
    # roof quads over x in [0.., 1] (above the slab) and x in [3, 4] (above the floor) fall
    s = state_from(g, lambda p: ((p[:, 2] > 2.9) & ((p[:, 0] <= 1.0) | (p[:, 0] >= 3.0))).astype(float))
    nodes = [node("deepening", input="roof", depth=0.05, antialias_iterations=0),
             node("debris", density=30.0, chunk_size=0.1)]
    out = age_model(ProceduralModel(m), g, s, nodes)
    assert out.stats["faces_removed"] == 8
    d = out.debris
    assert d.n_faces > 0 and d.n_faces % 6 == 0
    boxes = d.points.reshape(-1, 8, 3)
    bottom = boxes[:, :, 2].min(axis=1)
    cx = boxes[:, :, 0].mean(axis=1)
    over_slab = cx < 1.5
    assert over_slab.any() and (~over_slab).any()
    np.testing.assert_allclose(bottom[over_slab], 1.0, atol=1e-9)  # on the slab
    np.testing.assert_allclose(bottom[~over_slab], 0.0, atol=1e-9)  # on the floor / ground
    # only under what fell: x within the fallen strips (plus a chunk's half diagonal)
    assert np.all((cx < 1.0 + 0.15) | (cx > 3.0 - 0.15))
    # count follows the area: 8 m² × 30 per m², stochastic rounding per face
    assert abs(len(boxes) - 8 * 30) <= 8
    assert set(np.unique(d.attrs["record"])) <= set(np.flatnonzero(m.select("roof")).tolist())


def test_no_collapse_no_debris_and_debris_is_stable_across_frames():
    m = house()
    g = GridModel.from_mesh(m, 1.0)
    nodes = [node("deepening", input="roof"), node("debris")]
    calm = age_model(ProceduralModel(m), g, state_from(g, lambda p: np.full(len(p), 0.5)), nodes)
    assert calm.debris.n_faces == 0 and calm.stats["debris_chunks"] == 0
    s = state_from(g, lambda p: (p[:, 2] > 2.9).astype(float))
    a = age_model(ProceduralModel(m), g, s, nodes, frame=3, seed=7)
    b = age_model(ProceduralModel(m), g, s, nodes, frame=4, seed=7)
    c = age_model(ProceduralModel(m), g, s, nodes, frame=3, seed=8)
    np.testing.assert_array_equal(a.debris.points, b.debris.points)
    assert a.debris.n_points != c.debris.n_points or not np.array_equal(a.debris.points, c.debris.points)


def test_tiles_not_placed_drop_debris_too():
    m = roof(3, z=2.0, symbol="roof")
    model = with_inserts(m, np.arange(m.n_faces), "tile", "tile")
    g = GridModel.from_mesh(m, 1.0)
    s = state_from(g, lambda p: np.ones(len(p)))
    out = age_model(model, g, s, [node("deepening", input="tile"), node("debris", density=10.0)])
    assert not out.kept.any()
    assert out.debris.n_faces > 0
    # nothing below but the ground plane at the model's lowest point (the sunken roof, z = 2 - depth)
    bottom = out.debris.points.reshape(-1, 8, 3)[:, :, 2].min(axis=1)
    lowest = min(m.points[:, 2].min(), out.mesh.points[:, 2].min() if out.mesh.n_points else np.inf)
    np.testing.assert_allclose(bottom, lowest, atol=1e-9)


def test_hash_uniform_is_a_pure_function_in_zero_one():
    a = hash_uniform(1, np.arange(1000), 3)
    assert np.all((a >= 0) & (a < 1)) and 0.4 < a.mean() < 0.6
    np.testing.assert_array_equal(a, hash_uniform(1, np.arange(1000), 3))
    assert not np.array_equal(a, hash_uniform(2, np.arange(1000), 3))


# ---------------------------------------------------------------------------------------------- age_model


def test_age_model_is_deterministic_and_ignores_disabled_nodes():
    m = house()
    model = with_inserts(m, np.flatnonzero(m.select("roof"))[:4], "tile", "tile")
    g = GridModel.from_mesh(m, 1.0)
    rng = np.random.default_rng(5)
    s = State.initial(g.n)
    s.composite = rng.choice([0.0, 0.5, 1.0], g.n).astype(np.float32)
    nodes = [node("deepening", input=["roof", "tile"]), node("peeling", input="wall"),
             node("no_insert", input="tile", mode="any"), node("debris")]
    a = age_model(model, g, s, nodes, seed=2)
    b = age_model(model, g, s, nodes, seed=2)
    for x, y in ((a.mesh, b.mesh), (a.debris, b.debris)):
        np.testing.assert_array_equal(x.points, y.points)
        np.testing.assert_array_equal(x.face_points, y.face_points)
        for k in x.attrs:
            np.testing.assert_array_equal(x.attrs[k], y.attrs[k])
    np.testing.assert_array_equal(a.kept, b.kept)
    assert {"instance", "layer"} <= set(a.mesh.attrs)
    off = age_model(model, g, s, [node("deepening", enabled=False, input="*")])
    full = model.realize()
    np.testing.assert_array_equal(off.mesh.points, full.points)
    assert off.debris.n_faces == 0 and off.kept.all()


def test_age_model_rejects_a_state_of_another_grid():
    m = roof(2)
    g = GridModel.from_mesh(m, 1.0)
    with pytest.raises(Exception, match="grid"):
        age_model(ProceduralModel(m), g, State.initial(g.n + 1), [])


# ---------------------------------------------------------------------------------------------- resolution


def test_resolution_cuts_large_faces_so_peeling_and_deepening_resolve_the_grid():
    w = quad_grid(1, 1, (0, 0, 0), (3, 0, 0), (0, 0, 1), "wall")  # one 3 m × 1 m face
    fine = quad_grid(30, 10, (0, 0, 0), (0.1, 0, 0), (0, 0, 0.1), "wall")
    g = GridModel.from_mesh(fine, 0.1)
    s = state_from(g, lambda p: np.clip(p[:, 0] / 2.0, 0, 1))  # composite grows along x, 1 from x = 2
    # resolution 0 is automatic: a face longer than two cells is cut at two cells (0.2 m: 15 × 5 pieces)
    auto = age_model(ProceduralModel(w), g, s, [node("peeling", input="wall")])
    assert auto.stats["nodes"][0]["faces"] == 15 * 5
    small = quad_grid(15, 5, (0, 0, 0), (0.2, 0, 0), (0, 0, 0.2), "wall")  # faces of two cells stay whole
    assert age_model(ProceduralModel(small), g, s, [node("peeling", input="wall")]).stats["nodes"][0]["faces"] == 75
    out = age_model(ProceduralModel(w), g, s, [node("peeling", input="wall", resolution=0.5)])
    st = out.stats["nodes"][0]
    assert st["faces"] == 6 * 2  # 0.5 m cells
    assert st["holes"] == 4 and out.stats["faces_removed"] == 4  # the cells with x >= 2
    assert set(st["layers"].values()) != {0} and sum(st["layers"].values()) == 8
    main = np.isclose(np.abs(out.mesh.normals()[:, 1]), 1.0)
    cx = out.mesh.centroids()[main, 0]
    lay = out.mesh.attrs["layer"][main]
    assert np.all(np.diff(lay[np.argsort(cx)]) >= 0)  # deeper layers further along x
    # deepening likewise: the cut face sinks cell by cell, not as one face
    d = age_model(ProceduralModel(w), g, s, [node("deepening", input="wall", resolution=0.5,
                                                  antialias_iterations=0)])
    assert d.stats["nodes"][0]["faces"] == 12 and d.stats["faces_removed"] == 4
    ys = d.mesh.points[:, 1]
    assert ys.max() > 0.05 and ys.min() >= 0.0  # sinks into the wall (+y), by up to composite × depth


def test_debris_of_refined_faces_is_stable_across_frames():
    w = quad_grid(1, 1, (0, 0, 1), (2, 0, 0), (0, 2, 0), "roof")
    fine = quad_grid(20, 20, (0, 0, 1), (0.1, 0, 0), (0, 0.1, 0), "roof")
    g = GridModel.from_mesh(fine, 0.1)
    nodes = [node("peeling", input="roof", resolution=0.5), node("debris", density=20.0)]
    a = age_model(ProceduralModel(w), g, state_from(g, lambda p: (p[:, 0] <= 1.0).astype(float)), nodes, frame=1)
    more = state_from(g, lambda p: (p[:, 0] <= 1.5).astype(float))
    b = age_model(ProceduralModel(w), g, more, nodes, frame=2)
    assert b.stats["faces_removed"] > a.stats["faces_removed"] > 0
    ra, rb = a.debris.attrs["record"].reshape(-1, 6)[:, 0], b.debris.attrs["record"].reshape(-1, 6)[:, 0]
    for r in np.unique(ra):  # a piece that fell at frame 1 drops the same chunks at frame 2
        np.testing.assert_array_equal(a.debris.points.reshape(-1, 8, 3)[ra == r],
                                      b.debris.points.reshape(-1, 8, 3)[rb == r])
