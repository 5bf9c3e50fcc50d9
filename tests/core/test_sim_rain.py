"""Rain casting: the rain shadow map against brute-force ray casting and against plain geometry."""

import numpy as np
import pytest

from core.grid import GridModel
from core.mesh import Mesh, merge
from core.simulation import Simulator, State, make_node
from core.simulation.rain_cast import destroyed_faces, triangle_corners
from core.simulation.shadow import ShadowMap
from core.simulation.surface import REFERENCE_AREA, surface_of
from tests.oracles import brute_force_shadowed
from tests.scenes import box_lattice, quad_lattice, shed_roof

CELL = 0.1
Z_CANOPY = 1.0
CANOPY = (-0.5, 0.5, -1.0, 1.0)  # x0, x1, y0, y1


def _ground_canopy_wall():
    ground = quad_lattice([-2, -2, 0], [CELL, 0, 0], [0, CELL, 0], 35, 40, "ground")
    x0, x1, y0, y1 = CANOPY
    canopy = quad_lattice([x0, y0, Z_CANOPY], [CELL, 0, 0], [0, CELL, 0], round((x1 - x0) / CELL),
                          round((y1 - y0) / CELL), "canopy")
    wall = box_lattice([-1.73, -1.5, 0.0], [-1.57, 1.5, 1.5], CELL, "wall")  # upwind for +x rain
    return GridModel.from_mesh(merge([ground, canopy, wall]), CELL)


@pytest.fixture(scope="module")
def scene():
    return _ground_canopy_wall()


@pytest.fixture(scope="module")
def occluder():
    """A static neighbour: a box not part of the grid."""
    return box_lattice([1.03, -1.9, 0.0], [1.37, -0.45, 2.0], 0.5, "neighbour")


def _lit(grid, direction, occluders=None, destroyed=None, pixels=(CELL / 2,)):
    """The shadow map's lit points for each pixel size, and the brute-force reference."""
    corners, tri_face = triangle_corners(grid.mesh)
    dead = np.zeros(grid.n, bool) if destroyed is None else destroyed
    alive = ~destroyed_faces(grid.mesh, dead)[tri_face]
    occ = None if occluders is None else triangle_corners(occluders)[0]
    lits = [ShadowMap.build(direction, grid.points, corners, occ, px).lit(alive) for px in pixels]
    every = corners[alive] if occ is None else np.concatenate([corners[alive], occ])
    ref = ~brute_force_shadowed(grid.points, every, direction)
    return (lits if len(pixels) > 1 else lits[0]), ref


@pytest.mark.parametrize("direction", [(0.3, 0.0, -1.0), (0.37, 0.11, -1.0), (-0.8, 0.3, -1.0), (0.0, 0.0, -1.0)])
def test_overhang_wall_and_occluder_shadows_agree_with_brute_force(scene, occluder, direction):
    lits, ref = _lit(scene, direction, occluder, pixels=(CELL / 2, CELL, CELL / 4))
    assert 0.2 < ref.mean() < 0.9  # both lit and shadowed points exist
    for lit in lits:
        agreement = (lit == ref).mean()
        assert agreement >= 0.999, agreement


def test_holes_agree_with_brute_force(scene, occluder):
    p = scene.points
    dead = (np.abs(p[:, 0] - 0.05) < 0.21) & (np.abs(p[:, 1] - 0.2) < 0.31) & (p[:, 2] > 0.9)
    lit, ref = _lit(scene, (0.37, 0.11, -1.0), occluder, destroyed=dead)
    assert (lit == ref).mean() >= 0.999


def test_non_axis_aligned_geometry_agrees_with_brute_force():
    ground = quad_lattice([-2.5, -1.5, 0], [CELL, 0, 0], [0, CELL, 0], 40, 35, "ground")
    c, s = np.cos(0.5), np.sin(0.5)
    wall = quad_lattice([0.2, -1.0, 0.0], [c * CELL, s * CELL, 0.0], [0.0, 0.0, CELL], 15, 12, "wall")
    roof = shed_roof(1.6, 1.2, 1.3, 0.5, CELL)
    roof.points = roof.points + [-2.0, 0.5, 0.0]
    grid = GridModel.from_mesh(merge([ground, wall, wall.flipped(), roof]), CELL)
    for d in [(0.45, -0.2, -1.0), (-0.6, 0.5, -1.0)]:
        lit, ref = _lit(grid, d)
        assert (lit == ref).mean() >= 0.999


def test_shadows_fall_exactly_where_the_geometry_says(scene):
    d = np.array([0.37, 0.11, -1.0])
    lit, _ = _lit(scene, d)
    p = scene.points
    ground = np.abs(p[:, 2]) < 1e-9
    # where the ray from a ground point meets the canopy's height, and the wall's
    hx = p[:, 0] - d[0] / -d[2] * Z_CANOPY
    hy = p[:, 1] - d[1] / -d[2] * Z_CANOPY
    x0, x1, y0, y1 = CANOPY
    under_canopy = (hx > x0) & (hx < x1) & (hy > y0) & (hy < y1)
    near = ((np.abs(hx - x0) < 1e-6) | (np.abs(hx - x1) < 1e-6) | (np.abs(hy - y0) < 1e-6)
            | (np.abs(hy - y1) < 1e-6))
    # the wall (x in [-1.73, -1.57], y in [-1.5, 1.5], 1.5 m high) shadows the ground points whose ray
    # reaches x = -1.57 below 1.5 m; away from the wall's ends (|y| < 1.2) that is all of them
    wx = p[:, 0] - d[0] / -d[2] * 1.5
    band = np.abs(p[:, 1]) < 1.2
    behind_wall = (p[:, 0] > -1.57) & (wx < -1.57)
    in_wall = (p[:, 0] >= -1.73) & (p[:, 0] <= -1.57)
    open_ground = ground & band & ~near & ~behind_wall & ~in_wall
    np.testing.assert_array_equal(lit[open_ground], ~under_canopy[open_ground])
    assert under_canopy[open_ground].sum() > 100
    assert (ground & band & behind_wall).sum() > 100
    assert not lit[ground & band & behind_wall].any()


def _share(grid):
    """(N,) float64 the surface each point stands for, in 0.1 m cells."""
    return surface_of(grid).area / REFERENCE_AREA


def _rain_sim(grid, occluders=None, **params):
    values = {"evaporation": 0.0, "amount": 1.0, **params}
    return Simulator(grid, [make_node("rain_cast", **values)], 0, occluders=occluders)


def test_faces_turned_away_get_no_rain_and_the_rest_follows_the_slope():
    grid = GridModel.from_mesh(box_lattice([0, 0, 0], [1.0, 0.8, 0.6], CELL, "box"), CELL)
    d = np.array([0.4, -0.2, -1.0])
    st = _rain_sim(grid, direction=tuple(d)).step(State.initial(grid.n), 1)
    dn = d / np.linalg.norm(d)
    facing = grid.normals.astype(np.float64) @ dn
    assert (st.runoff[facing >= 0] == 0).all()  # bottom, leeward walls: none
    bottom = grid.normals[:, 2] < -0.99
    assert bottom.sum() > 40 and (st.runoff[bottom] == 0).all()
    top = grid.normals[:, 2] > 0.99
    share = _share(grid)  # a point's surface per 0.1 m cell
    np.testing.assert_allclose(st.runoff[top], -dn[2] * share[top], rtol=1e-6)  # amount · a · (−n·d)
    wet = st.runoff > 0
    np.testing.assert_allclose(st.runoff[wet], -facing[wet] * share[wet], rtol=1e-6)


def test_a_hole_lets_rain_in_below_it():
    ground = quad_lattice([-1, -1, 0], [CELL, 0, 0], [0, CELL, 0], 20, 20, "ground")
    roof = quad_lattice([-1, -1, 1.0], [CELL, 0, 0], [0, CELL, 0], 20, 20, "roof")
    grid = GridModel.from_mesh(merge([ground, roof]), CELL)
    p = grid.points
    sim = _rain_sim(grid, direction=(0.0, 0.0, -1.0))
    st = State.initial(grid.n)
    intact = sim.step(st, 1)
    ground_pts = p[:, 2] < 0.5
    assert (intact.runoff[ground_pts] == 0).all()
    hole = (p[:, 2] > 0.5) & (np.abs(p[:, 0] - 0.0) < 0.25) & (np.abs(p[:, 1] - 0.0) < 0.25)
    st.composite[hole] = 1.0
    holed = sim.step(st, 1)
    below = ground_pts & (np.abs(p[:, 0]) < 0.15) & (np.abs(p[:, 1]) < 0.15)
    assert below.sum() >= 9 and np.allclose(holed.runoff[below], _share(grid)[below], rtol=1e-6)
    far = ground_pts & ((np.abs(p[:, 0]) > 0.35) | (np.abs(p[:, 1]) > 0.35))
    assert (holed.runoff[far] == 0).all()
    # a single destroyed point opens no face: nothing changes
    st2 = State.initial(grid.n)
    st2.composite[np.flatnonzero(hole)[0]] = 1.0
    np.testing.assert_array_equal(sim.step(st2, 1).runoff, intact.runoff)


def test_an_upwind_occluder_keeps_a_roof_dry():
    grid = GridModel.from_mesh(shed_roof(2.0, 2.0, 2.0, 0.6, CELL), CELL)
    wall = box_lattice([2.3, -1.0, 0.0], [2.5, 3.0, 6.0], 1.0, "wall")
    d = (-0.5, 0.0, -1.0)
    open_ = _rain_sim(grid, direction=d).step(State.initial(grid.n), 1)
    walled = _rain_sim(grid, wall, direction=d).step(State.initial(grid.n), 1)
    assert (open_.runoff > 0).all()
    # the wall top at 6 m shadows every roof point with 6 - z > (2.3 - x) / 0.5
    p = grid.points
    shadowed = (6.0 - p[:, 2]) * 0.5 > 2.3 - p[:, 0] + 1e-6
    assert shadowed.mean() > 0.5
    assert (walled.runoff[shadowed] == 0).all() and (walled.runoff[~shadowed] > 0).all()


def test_evaporation_and_accumulation():
    grid = GridModel.from_mesh(quad_lattice([0, 0, 0], [CELL, 0, 0], [0, CELL, 0], 5, 5, "flat"), CELL)
    sim = _rain_sim(grid, direction=(0.0, 0.0, -1.0), amount=0.4, evaporation=0.25)
    st = State.initial(grid.n)
    st.rain[:] = 2.0
    out = sim.step(st, 1)
    np.testing.assert_allclose(out.rain, 2.0 * 0.75, rtol=1e-6)  # the held moisture evaporates
    np.testing.assert_allclose(out.runoff, 0.4 * _share(grid), rtol=1e-6)  # new rain lands as running water
    assert sim.caches[0]["ledger"]["evaporated"] == pytest.approx(0.5 * grid.n, rel=1e-6)
    # the amount per point follows the surface it stands for: the total over a surface does not depend on
    # the cell (a 0.6 m × 0.6 m plane: 36 cells of 0.1 m)
    coarse = GridModel.from_mesh(quad_lattice([0, 0, 0], [0.2, 0, 0], [0, 0.2, 0], 3, 3, "flat"), 0.2)
    r2 = _rain_sim(coarse, direction=(0.0, 0.0, -1.0), amount=0.4).step(State.initial(coarse.n), 1).runoff
    fine = GridModel.from_mesh(quad_lattice([0, 0, 0], [CELL, 0, 0], [0, CELL, 0], 6, 6, "flat"), CELL)
    r1 = _rain_sim(fine, direction=(0.0, 0.0, -1.0), amount=0.4).step(State.initial(fine.n), 1).runoff
    assert r2.sum() == pytest.approx(0.4 * 36, rel=1e-6) and r1.sum() == pytest.approx(0.4 * 36, rel=1e-6)


def test_the_shadow_map_is_cached_and_rebuilt_only_when_faces_die(scene, occluder):
    sim = _rain_sim(scene, occluder, direction=(0.3, 0.0, -1.0))
    st = State.initial(scene.n)
    a = sim.step(st, 1)
    cache = sim.caches[0]
    smap, lit0, answer = cache["map"], cache["lit"].copy(), cache["map"].state
    b = sim.step(a, 2)
    assert cache["map"] is smap and smap.state is answer and len(cache["lit_changed"]) == 0
    np.testing.assert_array_equal(b.runoff, a.runoff)  # the same rain again
    # one dead point kills no face: the occlusion is reused
    b.composite[np.argmax(scene.points[:, 2])] = 1.0
    sim.step(b, 3)
    assert smap.state is answer and len(cache["lit_changed"]) == 0
    np.testing.assert_array_equal(cache["lit"], lit0)
    # a dead canopy patch changes it, and a fresh simulator (a restart) gets the same result
    p = scene.points
    b.composite[(p[:, 2] > 0.9) & (np.abs(p[:, 0]) < 0.3) & (np.abs(p[:, 1]) < 0.3)] = 1.0
    c = sim.step(b, 4)
    assert cache["map"] is smap and smap.state is not answer and len(cache["lit_changed"]) > 0
    assert (cache["lit"] & ~lit0).any()
    fresh = _rain_sim(scene, occluder, direction=(0.3, 0.0, -1.0)).step(b, 4)
    np.testing.assert_array_equal(c.runoff, fresh.runoff)
    assert ((c.runoff - b.runoff) > 0).sum() > 0  # the ground below the hole is wet now


def test_empty_occluder_mesh_and_tiny_scene():
    grid = GridModel.from_mesh(quad_lattice([0, 0, 0], [CELL, 0, 0], [0, CELL, 0], 1, 1, "flat"), CELL)
    out = _rain_sim(grid, Mesh.empty(), direction=(0.0, 0.0, -1.0)).step(State.initial(grid.n), 1)
    np.testing.assert_allclose(out.runoff, 0.25)  # each corner of one 0.1 m cell stands for a quarter of it


def _fresh_plane(smap, alive):
    """The combined front buffer of ``smap`` recomputed from scratch for ``alive``."""
    buf = smap._front(alive)
    return buf.plane if smap.occ is None else buf.merge(smap.occ).plane


def test_updating_the_map_as_faces_die_and_come_back_equals_a_fresh_map(scene, occluder):
    corners, tri_face = triangle_corners(scene.mesh)
    occ = triangle_corners(occluder)[0]
    d = (0.37, 0.11, -1.0)
    kept = ShadowMap.build(d, scene.points, corners, occ, CELL / 2)
    rng = np.random.default_rng(5)
    p = scene.points
    dead = np.zeros(scene.n, bool)
    updated = 0
    for k in range(8):
        centre = p[rng.integers(scene.n)]
        blob = np.linalg.norm(p - centre, axis=1) < rng.uniform(0.1, 0.35)
        dead = dead | blob if k % 3 != 2 else dead & ~blob  # holes grow, sometimes one is repaired
        alive = ~destroyed_faces(scene.mesh, dead)[tri_face]
        before = None if kept.state is None else kept.state["alive"]
        lit = kept.lit(alive)
        if before is not None and 0 < (before != alive).sum() <= 0.05 * len(alive):
            updated += 1
        fresh = ShadowMap.build(d, scene.points, corners, occ, CELL / 2).lit(alive)
        np.testing.assert_array_equal(lit, fresh)
        np.testing.assert_array_equal(kept.buf.plane, _fresh_plane(kept, alive))  # the kept buffer itself
    assert updated >= 4  # the incremental path was taken


def _rotated(mesh: Mesh, angle: float) -> Mesh:
    c, s = np.cos(angle), np.sin(angle)
    out = merge([mesh])
    out.points = mesh.points @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    return out


@pytest.mark.parametrize("angle", [0.0, 0.4])
def test_creases_and_corners_of_a_convex_solid_never_shadow_its_own_points(angle):
    """Every rain-facing point of a convex surface sees the sky (the ray leaves the solid and never comes
    back), however the pixel centres around a ridge, an eave or a corner fall on the neighbouring face."""
    box = box_lattice([0.0, 0.0, 0.0], [1.3, 0.9, 0.7], CELL, "box")
    grid = GridModel.from_mesh(_rotated(box, angle), CELL)
    corners, _ = triangle_corners(grid.mesh)
    for d in [(0.3, 0.0, -1.0), (0.37, 0.11, -1.0), (-0.8, 0.45, -1.0), (0.0, 0.0, -1.0), (2.5, -0.3, -1.0)]:
        facing = (grid.normals.astype(np.float64) @ np.asarray(d)) < 0
        assert not brute_force_shadowed(grid.points[facing], corners, d).any()
        for px in (CELL / 2, CELL, CELL / 4, 0.037):
            lit = ShadowMap.build(d, grid.points, corners, None, px).lit(np.ones(len(corners), bool))
            assert lit[facing].all(), (d, px, np.flatnonzero(facing & ~lit)[:5])


def test_a_grazing_slope_does_not_shadow_itself():
    """The depth is compared with the front plane evaluated at the point (a slope-scaled bias): a surface
    the rain meets at a grazing angle stays lit everywhere, even where a pixel centre lies a cell away."""
    for rise in (0.02, 0.2, 0.8):
        roof = shed_roof(2.0, 1.5, 1.0, 2.0 * rise, CELL)  # falls toward +x
        grid = GridModel.from_mesh(roof, CELL)
        corners, _ = triangle_corners(grid.mesh)
        d = np.array([1.0, 0.0, -rise - 0.015])  # just steeper than the slope: it still faces the rain
        facing = (grid.normals.astype(np.float64) @ d) < 0
        assert facing.all()
        for px in (CELL / 2, CELL, CELL / 4):
            smap = ShadowMap.build(d, grid.points, corners, None, px)
            assert smap.lit(np.ones(len(corners), bool)).all(), (rise, px)
            # decided from the four centres alone: the plane through the point is never in front of it
            assert not smap._classify(np.arange(grid.n))[1].any()


def test_a_concave_crease_agrees_exactly_with_brute_force():
    """A low block against a tall one: the inner crease, the low roof in the tall one's shadow and the
    tall wall above it, decided point by point as a ray cast decides them."""
    tall = box_lattice([0.0, 0.0, 0.0], [1.0, 1.2, 1.0], CELL, "tall")
    low = box_lattice([1.0, 0.0, 0.0], [2.0, 1.2, 0.5], CELL, "low")
    grid = GridModel.from_mesh(merge([tall, low]), CELL)
    corners, _ = triangle_corners(grid.mesh)
    p = grid.points
    crease = (np.abs(p[:, 0] - 1.0) < 1e-9) & (np.abs(p[:, 2] - 0.5) < 1e-9)
    for d in [(0.3, 0.0, -1.0), (0.25, 0.2, -1.0), (-0.5, 0.1, -1.0), (1.2, 0.0, -1.0)]:
        facing = (grid.normals.astype(np.float64) @ np.asarray(d)) < 0
        ref = ~brute_force_shadowed(p, corners, d)
        assert ref[facing].any() and not ref[facing].all()
        for px in (CELL / 2, CELL, CELL / 4):
            lit = ShadowMap.build(d, p, corners, None, px).lit(np.ones(len(corners), bool))
            np.testing.assert_array_equal(lit[facing], ref[facing])
            np.testing.assert_array_equal(lit[crease], ref[crease])


def test_the_front_buffer_does_not_depend_on_the_order_of_fragments():
    from core.simulation.raster import Buffer

    rng = np.random.default_rng(2)
    n, m = 50, 2000
    loc = rng.integers(n, size=m)
    depth = rng.integers(0, 6, size=m).astype(np.float64)  # many equal depths: the triangle index decides
    tri = rng.integers(0, 300, size=m)
    pa, pb = tri * 0.5, tri * -0.25  # a fragment's plane belongs to its triangle
    ref = None
    for k in range(5):
        order = rng.permutation(m)
        buf = Buffer(n)
        slot = np.empty(n, np.int32)
        for part in np.array_split(order, k + 1):  # in one batch or several
            buf.reduce(slot, loc[part], depth[part], tri[part], pa[part], pb[part])
        ref = buf.plane if ref is None else ref
        np.testing.assert_array_equal(buf.plane, ref)
    best = np.lexsort((-tri, depth))  # smallest depth, then highest triangle
    want = np.full(n, -1)
    for i in best[::-1]:
        want[loc[i]] = tri[i]
    np.testing.assert_array_equal(buf.ids, want)
    assert (buf.ids[np.setdiff1d(np.arange(n), loc)] == -1).all()


def test_tile_index_groups_every_item_once_and_fits_sixteen_bits():
    from core.simulation.raster import TILE, Raster, TileIndex

    big = Raster(np.zeros(3), np.zeros(3), np.zeros(3), 0.0, 0.0, 0.05, 9000, 7000)
    side = TileIndex.side_for(big)
    assert side % TILE == 0 and -(-9000 // side) * -(-7000 // side) <= 1 << 16
    assert -(-9000 // (side // 2)) * -(-7000 // (side // 2)) > 1 << 16  # the smallest that fits
    rng = np.random.default_rng(0)
    i, j = rng.integers(9000, size=5000), rng.integers(7000, size=5000)
    index = TileIndex.build(big, side, np.arange(5000), i, j)
    tiles = index.tiles_in(i, j, i, j)
    np.testing.assert_array_equal(np.sort(index.members(tiles)), np.arange(5000))
    one = index.members(index.tiles_in(i[:1], j[:1], i[:1], j[:1]))
    assert 0 in one and ((i[one] // side == i[0] // side) & (j[one] // side == j[0] // side)).all()


def test_changing_triangles_in_place_equals_a_fresh_map(scene, occluder):
    """The incremental interface (few triangles flip, work proportional to them) gives what a fresh map
    gives, reports the points it decided again, and falls back to a full pass when many change."""
    corners, tri_face = triangle_corners(scene.mesh)
    occ = triangle_corners(occluder)[0]
    d = (0.3, 0.12, -1.0)
    kept = ShadowMap.build(d, scene.points, corners, occ, CELL / 2)
    alive = np.ones(len(corners), bool)
    kept.lit(alive)
    rng = np.random.default_rng(9)
    p = scene.points
    dead = np.zeros(scene.n, bool)
    for k in range(6):
        blob = np.linalg.norm(p - p[rng.integers(scene.n)], axis=1) < rng.uniform(0.15, 0.3)
        dead = dead | blob if k != 3 else dead & ~blob
        now = ~destroyed_faces(scene.mesh, dead)[tri_face]
        before = kept.state["lit"].copy()
        flip = np.flatnonzero(now != alive)
        redo = kept.change(flip, now[flip])
        alive = now
        fresh = ShadowMap.build(d, scene.points, corners, occ, CELL / 2).lit(alive)
        np.testing.assert_array_equal(kept.state["lit"], fresh)
        assert redo is not None and len(redo) < scene.n
        moved = np.flatnonzero(before != fresh)
        assert np.isin(moved, redo).all()
    assert kept.change(np.arange(len(corners)), np.zeros(len(corners), bool)) is None  # all die: a full pass
    np.testing.assert_array_equal(kept.state["lit"],
                                  ShadowMap.build(d, scene.points, corners, occ, CELL / 2).lit(~alive & alive))


def test_rain_reaches_only_points_facing_it_and_follows_holes_incrementally(scene, occluder):
    """lit_points: False on points turned away from the rain; after holes open it equals a fresh cache."""
    from core.simulation.rain_cast import _setup, lit_points

    params = make_node("rain_cast", direction=(0.37, 0.11, -1.0)).params
    cache: dict = {}
    _setup(cache, scene, occluder, params)
    lit = lit_points(cache, scene, np.zeros(scene.n, bool)).copy()
    facing = (scene.normals.astype(np.float64) @ np.array([0.37, 0.11, -1.0])) < 0
    assert not lit[~facing].any() and lit[facing].mean() > 0.3
    p = scene.points
    dead = (p[:, 2] > 0.9) & (np.abs(p[:, 0]) < 0.35) & (np.abs(p[:, 1] - 0.3) < 0.25)
    got = lit_points(cache, scene, dead)
    fresh: dict = {}
    _setup(fresh, scene, occluder, params)
    np.testing.assert_array_equal(got, lit_points(fresh, scene, dead))
    assert (got & ~lit).sum() > 10 and len(cache["lit_changed"]) > 0


def test_triangles_of_n_gons_come_face_by_face_and_cover_each_face():
    from core.simulation.rain_cast import mesh_triangles

    pts = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0], [1, 2, 0], [0, 2, 0],  # an L (concave hexagon)
                    [3, 0, 0], [4, 0, 0], [4, 1, 0], [3, 1, 0],  # a quad
                    [5, 0, 0], [6, 0, 0], [6.5, 0.8, 0], [5.5, 1.5, 0], [4.8, 0.7, 0]], float)  # a pentagon
    faces = [[6, 7, 8, 9], [0, 1, 2, 3, 4, 5], [10, 11, 12], [10, 12, 13, 14]]
    mesh = Mesh(pts, np.cumsum([0] + [len(f) for f in faces]), np.concatenate(faces), np.zeros(4, np.int32),
                ["x"], np.zeros(4, np.int64), {})
    tris, tri_face = mesh_triangles(mesh)
    assert (np.diff(tri_face) >= 0).all() and np.bincount(tri_face).tolist() == [2, 4, 1, 2]
    a, b, c = (pts[tris[:, k]] for k in range(3))
    area = 0.5 * np.abs(np.cross(b - a, c - a)[:, 2])
    np.testing.assert_allclose(np.bincount(tri_face, weights=area), mesh.areas())
