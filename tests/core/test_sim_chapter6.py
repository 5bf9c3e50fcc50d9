"""Thesis chapter 6 as numbers, on synthetic scenes: weak points spread, a wall upwind slows a stripped roof,
beams slow a roof hole. All five steps with their default parameters, in the recommended order."""

import numpy as np
import pytest

from core.grid import GridModel
from core.mesh import merge
from core.simulation import Simulator, State, default_nodes
from tests.scenes import box_lattice, shed_roof

CELL = 0.1
RAIN = (-0.6, 0.0, -1.0)  # from the right (+x), falling toward -x
FRAMES = 40


@pytest.fixture(scope="module")
def roof():
    """A 4 m x 4 m single-slope roof falling toward the rain, its tiles stripped on a 1 m square."""
    grid = GridModel.from_mesh(shed_roof(4.0, 4.0, 3.0, 1.5, CELL), CELL)
    x, y = grid.points[:, 0], grid.points[:, 1]
    stripped = (np.abs(x - 1.5) < 0.5) & (np.abs(y - 2.0) < 0.5)
    beams = np.abs((x % 1.0) - 0.5) < 0.11  # a beam under the roof every metre, across the slope
    return grid, stripped, beams


def _wall(height):
    return box_lattice([4.6, -1.0, 0.0], [4.9, 5.0, height], 1.0, "wall")


def _run(grid, stripped, seed=1, occluders=None, support=None, frames=FRAMES, rain=RAIN):
    sim = Simulator(grid, default_nodes(rain_cast={"direction": rain}), seed, occluders=occluders)
    st = State.initial(grid.n)
    st.shield[stripped] = 0.0
    if support is not None:
        st.support[support] = 1.0
    st = sim.initialize(st)
    destroyed, rain = [], []
    for f in range(1, frames + 1):
        st = sim.step(st, f)
        destroyed.append(float((st.composite >= 1).mean()))
        rain.append(float(st.rain.mean()))
    return np.array(destroyed), np.array(rain)


def _first(destroyed, level=0.2):
    hit = np.flatnonzero(destroyed >= level)
    return int(hit[0]) + 1 if len(hit) else None


@pytest.mark.parametrize("seed", [1, 2])
def test_an_unprotected_roof_collapses_much_faster_than_one_behind_a_tall_wall(roof, seed):
    grid, stripped, _ = roof
    open_d, open_r = _run(grid, stripped, seed)
    wall_d, wall_r = _run(grid, stripped, seed, occluders=_wall(12.0))
    t_open, t_wall = _first(open_d), _first(wall_d)
    assert t_open is not None and t_open <= FRAMES
    assert t_wall is None or t_open <= t_wall / 2
    assert wall_r.mean() < 0.2 * open_r.mean()
    # once holes open the unprotected roof goes fast: from 2 % to 20 % destroyed in a few frames
    assert t_open - _first(open_d, 0.02) <= 15


def test_a_lower_wall_lets_some_rain_through_and_the_roof_degrades_slower(roof):
    grid, stripped, _ = roof
    open_d, open_r = _run(grid, stripped)
    wall_d, wall_r = _run(grid, stripped, occluders=_wall(10.0))
    assert 0.1 * open_r.mean() < wall_r.mean() < 0.5 * open_r.mean()
    assert wall_d[-1] < 0.9 * open_d[-1]
    assert (wall_d <= open_d + 0.01).all()


@pytest.mark.parametrize("seed", [1, 3])
def test_beams_slow_the_growth_of_a_roof_hole(roof, seed):
    grid, stripped, beams = roof
    # 50 frames: the stripped patch soaks up to its capacity first, and the hole opens at about frame 25
    bare, _ = _run(grid, stripped, seed, frames=50)
    held, _ = _run(grid, stripped, seed, support=beams, frames=50)
    assert bare[-1] > 0.5
    assert held[-1] <= 0.6 * bare[-1]
    assert _first(held) is None or _first(held) > _first(bare)


def test_damage_spreads_from_weak_points_to_their_neighbours():
    mesh = merge([box_lattice([0, 0, 0], [3.0, 2.5, 2.0], CELL, "wall", bottom=False),
                  shed_roof(3.0, 2.5, 2.0, 0.5, CELL)])
    grid = GridModel.from_mesh(mesh, CELL)
    spot = np.array([0.0, 1.2, 1.0])  # on the -x wall, which faces the rain
    nodes = default_nodes(ruin_shield={"p": 0.0, "weak_points": ({"position": list(spot), "radius": 0.2},)},
                          rain_cast={"direction": (0.5, 0.0, -1.0)})
    sim = Simulator(grid, nodes, 4)
    st = sim.initialize(State.initial(grid.n))
    r = np.linalg.norm(grid.points - spot, axis=1)
    weak = st.composite >= 1
    # the spot weakens the share of each cell inside its disc: whole cells are gone, the rim is part weak
    half = CELL / np.sqrt(2.0)
    assert np.array_equal(weak, r <= 0.2 - half + 1e-9) and weak.sum() == 5
    assert (st.composite[r > 0.2 + half] == 0).all() and ((st.composite > 0) & ~weak).sum() >= 8
    assert abs(float(st.composite.sum()) * CELL ** 2 - np.pi * 0.2 ** 2) < 0.03 * np.pi * 0.2 ** 2
    # beside and below the spot: under gravity a wall's hole grows sideways and down, not up
    ring = (r > 0.25) & (r < 0.6) & (grid.points[:, 2] <= spot[2] + 0.05)
    above = (r > 0.25) & (r < 0.6) & (grid.points[:, 2] > spot[2] + 0.25)
    far = r > 1.5
    ring_mean, destroyed = [0.0], [int(weak.sum())]
    for f in range(1, 25):  # a wall feels half the pull of a span: its hole opens in about ten frames
        st = sim.step(st, f)
        if f in (10, 17, 24):
            ring_mean.append(float(st.composite[ring].mean()))
            destroyed.append(int((st.composite >= 1).sum()))
    assert all(b > a for a, b in zip(ring_mean, ring_mean[1:]))  # the neighbours degrade, frame after frame
    assert all(b > a for a, b in zip(destroyed, destroyed[1:]))  # and the hole grows
    assert (st.composite[weak] == 1).all()
    assert ring_mean[-1] > 0.5 and st.composite[far].mean() < 0.05 * ring_mean[-1]
    assert st.composite[above].mean() < 0.5 * ring_mean[-1]  # and the wall above holds better


# ---------------------------------------------------------------- the same results on variants of the scenes
@pytest.fixture(scope="module")
def mirrored():
    """The roof of :func:`roof` turned around: falling toward −x, so rain from −x meets it."""
    mesh = shed_roof(4.0, 4.0, 3.0, 1.5, CELL)
    mesh.points[:, 0] = 4.0 - mesh.points[:, 0]
    mesh.face_points = mesh.face_points.reshape(-1, 4)[:, ::-1].reshape(-1).copy()  # keep the normals up
    grid = GridModel.from_mesh(mesh, CELL)
    assert (grid.normals[:, 2] > 0.8).all() and (grid.normals[:, 0] < -0.2).all()  # up and toward −x
    x, y = grid.points[:, 0], grid.points[:, 1]
    return grid, (np.abs(x - 2.5) < 0.5) & (np.abs(y - 2.0) < 0.5)


@pytest.mark.parametrize("seed", [2, 5])
def test_rain_from_the_other_side_with_the_wall_moved_there(mirrored, seed):
    grid, stripped = mirrored
    rain = (0.6, 0.0, -1.0)
    wall = box_lattice([-0.9, -1.0, 0.0], [-0.6, 5.0, 12.0], 1.0, "wall")  # upwind, on the −x side now
    open_d, open_r = _run(grid, stripped, seed, rain=rain)
    wall_d, wall_r = _run(grid, stripped, seed, occluders=wall, rain=rain)
    t_open, t_wall = _first(open_d), _first(wall_d)
    assert t_open is not None and (t_wall is None or t_open <= t_wall / 2)
    assert wall_r.mean() < 0.2 * open_r.mean()
    # a wall on the wrong side (downwind) shelters nothing
    behind_d, _ = _run(grid, stripped, seed, occluders=_wall(12.0), rain=rain)
    assert _first(behind_d) == t_open


def test_the_higher_the_wall_the_drier_and_the_slower_the_roof(roof):
    grid, stripped, _ = roof
    runs = [_run(grid, stripped, 4, occluders=None if h == 0 else _wall(h)) for h in (0.0, 6.0, 10.0, 14.0)]
    rain = [r.mean() for _, r in runs]
    last = [d[-1] for d, _ in runs]
    assert all(b < a for a, b in zip(rain, rain[1:]))  # strictly drier with each metre of wall
    assert all(b <= a + 0.01 for a, b in zip(last, last[1:]))


def test_denser_beams_hold_at_least_as_well(roof):
    grid, stripped, _ = roof
    x = grid.points[:, 0]
    out = []
    for spacing in (2.0, 1.0, 0.5):
        beams = np.abs((x % spacing) - spacing / 2) < 0.11
        d, _ = _run(grid, stripped, 1, support=beams, frames=50)
        out.append(d[-1])
    bare, _ = _run(grid, stripped, 1, frames=50)
    assert bare[-1] > out[0] >= out[1] >= out[2]
