"""ruin_shield, corrode and collapse: exact per-point behaviour on small synthetic grids."""

import numpy as np
import pytest

from core.grid import GridModel
from core.mesh import merge
from core.simulation import Simulator, State, make_node
from core.simulation.collapse import circular_bfs
from core.simulation.surface import REFERENCE_AREA, surface_of
from tests.scenes import quad_lattice, shed_roof

CELL = 0.1


def _plane(n=21, cell=CELL, symbol="flat", z=0.0):
    return quad_lattice([0, 0, z], [cell, 0, 0], [0, cell, 0], n - 1, n - 1, symbol)


@pytest.fixture(scope="module")
def plane():
    return GridModel.from_mesh(_plane(), CELL)


@pytest.fixture(scope="module")
def roof_plane():
    """The plane as a flat roof 3 m up, with a patch of ground far off (so the roof is not the ground)."""
    ground = quad_lattice([10.0, 0, 0], [CELL, 0, 0], [0, CELL, 0], 2, 2, "ground")
    return GridModel.from_mesh(merge([_plane(z=3.0), ground]), CELL)


def _one(grid, node_type, state, frame=1, seed=0, **values):
    sim = Simulator(grid, [make_node(node_type, **values)], seed)
    return sim.step(state, frame)


# ---------------------------------------------------------------- ruin_shield
def test_ruin_shield_strikes_with_probability_p_and_clips_at_zero(plane):
    s = State.initial(plane.n)
    assert np.array_equal(_one(plane, "ruin_shield", s, p=0.0).shield, s.shield)
    hit = _one(plane, "ruin_shield", s, p=1.0, damage=0.3)
    np.testing.assert_array_equal(hit.shield, np.float32(1.0) - np.float32(0.3))
    s.shield[:] = 0.1
    assert (_one(plane, "ruin_shield", s, p=1.0, damage=0.3).shield == 0).all()
    big = GridModel.from_mesh(_plane(101), CELL)
    struck = _one(big, "ruin_shield", State.initial(big.n), p=0.2, damage=0.5).shield < 1
    n = big.n
    assert abs(struck.sum() - 0.2 * n) < 5 * np.sqrt(n * 0.2 * 0.8)


def test_ruin_shield_only_touches_the_selected_symbols():
    grid = GridModel.from_mesh(merge([_plane(11, symbol="wall"), _plane(11, symbol="roof", z=1.0)]), CELL)
    out = _one(grid, "ruin_shield", State.initial(grid.n), p=1.0, damage=0.5, input=("roof",))
    roof = grid.select("roof")
    assert roof.sum() == 121
    assert (out.shield[roof] == 0.5).all() and (out.shield[~roof] == 1.0).all()


def test_weak_points_start_damaged(plane):
    sim = Simulator(plane, [make_node("ruin_shield", weak_points=(
        {"position": [1.0, 1.0, 0.0], "radius": 0.25, "damage": 0.7},
        {"position": [0.2, 1.8, 0.0], "radius": 0.15})), ], 0)
    s = State.initial(plane.n)
    out = sim.initialize(s)
    p = plane.points
    ra = np.linalg.norm(p - [1.0, 1.0, 0.0], axis=1)
    rb = np.linalg.norm(p - [0.2, 1.8, 0.0], axis=1)
    half = CELL / np.sqrt(2.0)  # a cell's reach from its point
    a, b = ra <= 0.25 - half, rb <= 0.15 - half  # cells inside the discs
    assert a.sum() == 9 and b.sum() == 1
    np.testing.assert_array_equal(out.composite[a], np.float32(0.7))
    np.testing.assert_array_equal(out.composite[b], 1.0)  # damage defaults to 1
    assert (out.shield[a | b] == 0).all()
    # the rim of a disc is weak by the share of its cell inside: composite damage × share, shield 1 − share
    rim = ~(a | b) & (out.composite > 0)
    assert rim.sum() >= 12 and np.all((ra[rim] <= 0.25 + half) | (rb[rim] <= 0.15 + half))
    share = np.where(ra <= 0.25 + half, out.composite / np.float32(0.7), out.composite)
    np.testing.assert_allclose(out.shield[rim], 1.0 - share[rim], atol=1e-6)
    far = (ra > 0.25 + half) & (rb > 0.15 + half)
    assert (out.shield[far] == 1).all() and (out.composite[far] == 0).all()
    # the weak surface is the discs' (area per point CELL²)
    area = share.sum() * CELL ** 2
    assert abs(area - np.pi * (0.25 ** 2 + 0.15 ** 2)) < 0.03 * np.pi * (0.25 ** 2 + 0.15 ** 2), area
    assert (s.composite == 0).all()  # the input is left alone


def test_weak_symbols_start_damaged():
    grid = GridModel.from_mesh(merge([_plane(11, symbol="wall"), _plane(11, symbol="beam", z=1.0)]), CELL)
    sim = Simulator(grid, [make_node("ruin_shield", weak_symbols=("beam",), weak_damage=0.4)], 0)
    out = sim.initialize(State.initial(grid.n))
    beam = grid.select("beam")
    assert (out.composite[beam] == np.float32(0.4)).all() and (out.composite[~beam] == 0).all()


# ---------------------------------------------------------------- corrode
def test_corrode_follows_its_formula(plane):
    rng = np.random.default_rng(3)
    s = State.initial(plane.n)
    s.rain[:] = rng.random(plane.n) * 3
    s.shield[:] = rng.random(plane.n)
    s.support[:] = rng.random(plane.n)
    s.composite[:] = rng.random(plane.n) * 0.9
    s.composite[:5] = 1.0
    v = {"rate": 0.2, "saturation": 1.5, "shield_resistance": 0.9, "support_resistance": 0.6}
    out = _one(plane, "corrode", s, **v)
    r, sh, su = (x.astype(np.float64) for x in (s.rain, s.shield, s.support))
    r = r * REFERENCE_AREA / surface_of(plane).area  # moisture per 0.1 m cell of surface
    want = np.minimum(1.0, s.composite + 0.2 * r / (r + 1.5) * (1 - 0.9 * sh) * (1 - 0.6 * su))
    np.testing.assert_allclose(out.composite, want, rtol=1e-5)
    assert (out.composite[:5] == 1.0).all()
    for k in ("rain", "shield", "support"):
        np.testing.assert_array_equal(getattr(out, k), getattr(s, k))


def test_shield_and_support_slow_corrosion(plane):
    s = State.initial(plane.n, shield=0.0)
    s.rain[:] = 1.0
    bare = _one(plane, "corrode", s).composite[0]
    s.shield[:] = 1.0
    shielded = _one(plane, "corrode", s).composite[0]
    s.shield[:] = 0.0
    s.support[:] = 1.0
    supported = _one(plane, "corrode", s).composite[0]
    assert 0 < shielded < bare and 0 < supported < bare
    s.rain[:] = 0.0
    assert (_one(plane, "corrode", s).composite == 0).all()


def test_corrosion_rate_does_not_depend_on_the_cell_size():
    """The same weather on the same surface: rain volume per point scales with its surface, the grid factor
    undoes it. A flat plane holds the rain that falls inside it (it ponds); compare away from its edges."""
    out = []
    for cell in (0.1, 0.2, 0.05):
        grid = GridModel.from_mesh(quad_lattice([0, 0, 0], [cell, 0, 0], [0, cell, 0], round(1 / cell),
                                                round(1 / cell), "flat"), cell)
        nodes = [make_node("rain_cast", direction=(0.0, 0.0, -1.0), amount=0.3), make_node("cascade"),
                 make_node("corrode")]
        st = State.initial(grid.n, shield=0.2)
        sim = Simulator(grid, nodes, 0)
        for f in range(1, 6):
            st = sim.step(st, f)
        inner = ~surface_of(grid).edge
        out.append(st.composite[inner])
    for c in out:
        np.testing.assert_allclose(c, out[0][0], rtol=1e-5)
    assert 0.05 < out[0][0] < 1


# ---------------------------------------------------------------- collapse
def test_circular_bfs_reaches_exactly_the_disc(plane):
    seed = int(np.argmin(np.linalg.norm(plane.points - [1.0, 1.0, 0.0], axis=1)))
    dist, src, _ = circular_bfs(plane.points, plane.indptr, plane.indices, np.array([seed]), np.ones(plane.n, bool),
                             0.45, 10)
    true = np.linalg.norm(plane.points - plane.points[seed], axis=1)
    disc = true <= 0.45
    np.testing.assert_array_equal(np.isfinite(dist), disc)
    np.testing.assert_allclose(dist[disc], true[disc])
    assert (src[disc] == seed).all() and (src[~disc] == -1).all()


def test_circular_bfs_takes_the_nearest_of_several_seeds_and_respects_walls(plane):
    p = plane.points
    seeds = np.array([int(np.argmin(np.linalg.norm(p - q, axis=1))) for q in ([0.5, 1.0, 0], [1.5, 1.0, 0])])
    dist, src, _ = circular_bfs(p, plane.indptr, plane.indices, seeds, np.ones(plane.n, bool), 0.45, 10)
    reached = np.isfinite(dist)
    nearest = seeds[np.argmin(np.linalg.norm(p[:, None] - p[seeds][None], axis=2), axis=1)]
    assert (src[reached] == nearest[reached]).all()
    blocked = np.abs(p[:, 0] - 0.7) < 1e-9  # an impassable line x = 0.7
    dist, _, _ = circular_bfs(p, plane.indptr, plane.indices, seeds[:1], ~blocked, 0.45, 10)
    assert not np.isfinite(dist[p[:, 0] > 0.75]).any()


def test_collapse_pull_falls_with_distance_and_support_resists_it(roof_plane):
    p = roof_plane.points
    s = State.initial(roof_plane.n)
    centre = int(np.argmin(np.linalg.norm(p - [1.0, 1.0, 3.0], axis=1)))
    s.composite[centre] = 1.0
    s.support[p[:, 0] > 1.05] = 1.0
    out = _one(roof_plane, "collapse", s, radius=0.35, strength=0.4, support_resistance=0.75)
    r = np.linalg.norm(p - p[centre], axis=1)
    e = np.maximum(r - 0.5 * CELL, 0.0)  # from the hole's edge, half a cell beyond its point
    want = np.where(e <= 0.35, 0.4 * (1 - e / 0.35), 0.0) * np.where(p[:, 0] > 1.05, 0.25, 1.0)
    want[centre] = 1.0
    np.testing.assert_allclose(out.composite, want, rtol=1e-6, atol=1e-7)
    assert _one(roof_plane, "collapse", State.initial(roof_plane.n)).composite.max() == 0  # no hole, no pull


def test_lower_roof_tiles_fall_when_the_upper_ones_go():
    for cell in (0.1, 0.05):
        grid = GridModel.from_mesh(shed_roof(1.0, 0.5, 1.0, 0.5, cell), cell)
        p = grid.points
        xs = np.unique(np.round(p[:, 0], 9))
        s = State.initial(grid.n)
        gone = np.abs(p[:, 0] - xs[4]) < 1e-9  # one whole row across the slope
        s.composite[gone] = 1.0
        out = _one(grid, "collapse", s, strength=0.0, slope_pull=0.3)
        below = np.abs(p[:, 0] - xs[5]) < 1e-9
        np.testing.assert_allclose(out.composite[below], min(1.0, 0.3 * 0.1 / cell), rtol=1e-6)
        assert (out.composite[~(gone | below)] == 0).all()  # the row above keeps hanging on


def test_a_beam_line_holds_the_points_behind_it(roof_plane):
    p = roof_plane.points
    s = State.initial(roof_plane.n)
    centre = int(np.argmin(np.linalg.norm(p - [1.0, 1.0, 3.0], axis=1)))
    s.composite[centre] = 1.0
    line = np.abs(p[:, 0] - 1.2) < 1e-9
    s.support[line] = 1.0
    out = _one(roof_plane, "collapse", s, radius=0.45, strength=0.4, support_resistance=0.75, slope_pull=0.0)
    r = np.linalg.norm(p - p[centre], axis=1)
    e = np.maximum(r - 0.5 * CELL, 0.0)
    behind = (p[:, 0] > 1.25) & (e <= 0.45)
    assert behind.sum() >= 3
    np.testing.assert_allclose(out.composite[behind], 0.25 * 0.4 * (1 - e[behind] / 0.45), rtol=1e-6)
    front = (p[:, 0] < 1.15) & (e <= 0.45) & (r > 0)
    np.testing.assert_allclose(out.composite[front], 0.4 * (1 - e[front] / 0.45), rtol=1e-6)
