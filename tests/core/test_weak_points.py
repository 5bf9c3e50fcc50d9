"""Weak points that fit any building: spots relative to the bounding box and random spots per m²."""

import numpy as np
import pytest

from core.errors import ParameterError, ProblemList
from core.grid import GridModel
from core.mesh import merge
from core.simulation import Simulator, State, make_node
from core.simulation.ruin_shield import near_any
from core.simulation.surface import point_areas
from tests.scenes import quad_lattice

CELL = 0.1


@pytest.fixture(scope="module")
def two_planes():
    """A 4 m × 2 m 'wall' plane at z = 0 and a 2 m × 2 m 'roof' plane at z = 3 (points every 0.1 m)."""
    wall = quad_lattice([0, 0, 0], [CELL, 0, 0], [0, CELL, 0], 40, 20, "wall")
    roof = quad_lattice([0, 0, 3], [CELL, 0, 0], [0, CELL, 0], 20, 20, "roof")
    return GridModel.from_mesh(merge([wall, roof]), CELL)


def _init(grid, seed=0, **values):
    sim = Simulator(grid, [make_node("ruin_shield", p=0.0, **values)], seed)
    return sim.initialize(State.initial(grid.n))


def test_near_any_matches_brute_force():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-2, 5, (5000, 3))
    centres = rng.uniform(-2, 5, (40, 3))
    for r in (0.05, 0.4, 2.0):
        d2 = ((pts[:, None, :] - centres[None]) ** 2).sum(axis=2)
        np.testing.assert_array_equal(near_any(pts, centres, r), (d2 <= r * r).any(axis=1))
    assert not near_any(pts, centres[:0], 0.3).any()


def test_relative_spot_lands_in_the_bounding_box(two_planes):
    g = two_planes
    st = _init(g, weak_points=({"relative": [1.0, 0.0, 0.0], "radius": 0.25},))
    lo, hi = g.points.min(axis=0), g.points.max(axis=0)
    corner = np.array([hi[0], lo[1], lo[2]])  # x at its largest, y and z at their smallest
    d = np.linalg.norm(g.points - corner, axis=1)
    # a point is weakened by the share of its cell inside the disc: whole cells inside are destroyed, cells
    # beyond it untouched, and the weakened surface is the disc's (a quarter of it, at the wall's corner)
    half = CELL / np.sqrt(2.0)
    assert np.all(st.composite[d <= 0.25 - half] == 1.0) and (d <= 0.25 - half).sum() == 4
    assert np.all(st.composite[d > 0.25 + half] == 0.0)
    partial = (st.composite > 0) & (st.composite < 1)
    assert partial.sum() >= 3 and np.all(np.abs(d[partial] - 0.25) <= half)
    assert abs((st.composite * point_areas(g)).sum() - np.pi * 0.25 ** 2 / 4) < 0.02 * np.pi * 0.25 ** 2 / 4
    np.testing.assert_allclose(st.shield, 1.0 - st.composite, atol=1e-7)  # the weak share loses its shield


def test_density_is_per_square_metre_of_the_chosen_symbols(two_planes):
    g = two_planes
    st = _init(g, weak_density=2.0, weak_input=("wall",), weak_radius=0.05)  # 8 m² → 16 spots
    hit = st.composite > 0
    assert not hit[g.select(["roof"])].any()
    # a 0.05 m spot on a 0.1 m lattice lies in its centre's cell: it weakens π/4 of it
    assert hit.sum() == 16 and np.all(np.abs(st.composite[hit] - np.pi / 4) < 0.03)
    again = _init(g, weak_density=2.0, weak_input=("wall",), weak_radius=0.05)
    np.testing.assert_array_equal(st.composite, again.composite)  # seeded: the same spots every time
    other = _init(g, seed=5, weak_density=2.0, weak_input=("wall",), weak_radius=0.05)
    assert not np.array_equal(hit, other.composite > 0)


def test_density_does_not_depend_on_the_cell_size():
    counts, areas = [], []
    for cell in (0.05, 0.1, 0.2):
        n = int(round(4 / cell))
        g = GridModel.from_mesh(quad_lattice([0, 0, 0], [cell, 0, 0], [0, cell, 0], n, n, "wall"), cell)
        st = _init(g, weak_density=1.5, weak_radius=0.01)
        counts.append(int((st.composite > 0).sum()))
        st = _init(g, weak_density=1.5, weak_radius=0.3)
        areas.append(float((st.composite * point_areas(g)).sum()))
    assert counts == [24, 24, 24]  # 16 m² × 1.5 spots per m², each in one point's cell
    # spots of 0.3 m (1.5 cells of 0.2 m) weaken the same surface on every lattice
    assert max(areas) - min(areas) < 0.02 * areas[1] and areas[1] > 4.0, areas


@pytest.mark.parametrize("table, key", [
    ({"position": [0, 0, 0], "relative": [0, 0, 0], "radius": 1}, "weak_points[0]"),
    ({"radius": 1}, "weak_points[0]"),
    ({"relative": [0.5, 1.5, 0], "radius": 1}, "weak_points[0].relative"),
    ({"relative": [0.5, 0.5], "radius": 1}, "weak_points[0].relative"),
])
def test_bad_spots_name_the_key(two_planes, table, key):
    with pytest.raises((ParameterError, ProblemList), match=key.replace("[", r"\[").replace("]", r"\]")):
        _init(two_planes, weak_points=(table,))


def test_a_spot_far_outside_the_building_is_an_error(two_planes):
    with pytest.raises(ParameterError, match=r"weak_points\[0\].position.*outside its bounds"):
        _init(two_planes, weak_points=({"position": [1e6, 0, 0], "radius": 0.5},))
    _init(two_planes, weak_points=({"position": [4.3, 0, 0], "radius": 0.5},))  # within its radius: fine


def test_painted_positions_damage_exactly_the_points_listed(two_planes):
    g = two_planes
    chosen = np.flatnonzero((g.points[:, 0] < 0.55) & (g.points[:, 2] == 0.0) & (g.points[:, 1] < 0.35))
    table = {"positions": g.points[chosen].tolist(), "radius": 0.4 * CELL, "damage": 0.6}
    st = _init(g, weak_points=(table,))
    damaged = np.flatnonzero(st.composite > 0)
    np.testing.assert_array_equal(damaged, chosen)
    np.testing.assert_allclose(st.composite[chosen], 0.6)
    assert (st.shield[chosen] == 0).all() and (np.delete(st.shield, chosen) == 1).all()


@pytest.mark.parametrize("bad, key", [([], "positions"), ([[0, 0]], "positions"), ([[0, 0, float("nan")]],
                                                                                        "positions")])
def test_bad_painted_positions_are_named(two_planes, bad, key):
    with pytest.raises((ParameterError, ProblemList), match=key):
        _init(two_planes, weak_points=({"positions": bad, "radius": 0.1},))
    with pytest.raises((ParameterError, ProblemList), match="exactly one of"):
        _init(two_planes, weak_points=({"positions": [[0, 0, 0]], "position": [0, 0, 0], "radius": 0.1},))
