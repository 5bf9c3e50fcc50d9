"""Cascade: water runs down, holes stop it, it is conserved, and the level propagation equals the loop."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.grid import GridModel
from core.mesh import merge
from core.simulation import Simulator, State, make_node
from core.simulation.cascade import (
    absorbed_fraction,
    build_levels,
    cascade_flow,
    height_eps,
    levels_for,
    live_weights,
)
from core.simulation.surface import REFERENCE_AREA, surface_of
from tests.oracles import cascade_reference
from tests.scenes import box_lattice, quad_lattice, shed_roof

CELL = 0.1


def _flow(grid, water, absorb, destroyed=None):
    alive = np.ones(grid.n, bool) if destroyed is None else ~destroyed
    lv = build_levels(grid.points[:, 2], grid.indptr, grid.indices, height_eps(grid))
    return cascade_flow(lv, live_weights(lv, alive), water, absorb)


def test_water_falling_on_top_of_an_object_flows_down_its_sides():
    grid = GridModel.from_mesh(box_lattice([0, 0, 0], [0.6, 0.5, 0.4], CELL, "box"), CELL)
    p = grid.points
    top = np.abs(p[:, 2] - 0.4) < 1e-9
    bottom_row = np.abs(p[:, 2]) < 1e-9
    side = ~top & ~bottom_row
    water = np.where(top, 1.0, 0.0)
    flow = _flow(grid, water, np.zeros(grid.n))
    rim = top & ((p[:, 0] < 1e-9) | (p[:, 0] > 0.6 - 1e-9) | (p[:, 1] < 1e-9) | (p[:, 1] > 0.5 - 1e-9))
    wall = side | (bottom_row & (grid.normals[:, 2] > -0.99))
    # every point of the walls below the rim carries water; the flat top's inside keeps its own
    assert (flow.through[side] > 0).all()
    assert (flow.outflow[rim] > 0).all()
    inner_top = top & ~rim
    np.testing.assert_allclose(flow.kept[inner_top], 1.0)
    # fully shielded walls hold nothing: all of it arrives at the foot of the walls (and stays on the top)
    assert (flow.held[side] == 0).all()
    foot = bottom_row & wall
    np.testing.assert_allclose(flow.held[foot].sum() + flow.held[inner_top].sum(), water.sum())
    # a wall column carries exactly what its rim point sent down
    col = side & (np.abs(p[:, 0] - 0.3) < 1e-9) & (p[:, 1] < 1e-9)
    np.testing.assert_allclose(flow.through[col], 1.0)


def test_walls_absorb_part_of_the_passing_water():
    grid = GridModel.from_mesh(box_lattice([0, 0, 0], [0.6, 0.5, 0.4], CELL, "box"), CELL)
    p = grid.points
    top = np.abs(p[:, 2] - 0.4) < 1e-9
    absorb = np.where(top, 0.0, absorbed_fraction(grid, 0.3))  # a top that soaks nothing up
    flow = _flow(grid, np.where(top, 1.0, 0.0), absorb)
    col = (np.abs(p[:, 0] - 0.3) < 1e-9) & (p[:, 1] < 1e-9) & ~top
    z = p[col, 2]
    held = flow.held[col][np.argsort(-z)]
    # down the column: 0.3, 0.7 * 0.3, 0.49 * 0.3, and the foot keeps the rest
    np.testing.assert_allclose(held[:-1], 0.3 * 0.7 ** np.arange(len(held) - 1))
    np.testing.assert_allclose(held[-1], 0.7 ** (len(held) - 1))


def test_a_hole_interrupts_the_flow():
    grid = GridModel.from_mesh(shed_roof(1.5, 1.0, 1.0, 0.6, CELL), CELL)
    p = grid.points
    zmax = p[:, 2].max()
    top_row = p[:, 2] > zmax - 1e-6
    water = np.where(top_row, 1.0, 0.0)
    intact = _flow(grid, water, np.zeros(grid.n))
    xs = np.unique(np.round(p[:, 0], 6))
    mid = xs[len(xs) // 2]
    # a hole across three columns halfway down
    hole = (np.abs(p[:, 0] - mid) < 1e-6) & (np.abs(p[:, 1] - 0.5) < 0.11)
    holed = _flow(grid, water, np.zeros(grid.n), destroyed=hole)
    cols = np.abs(p[:, 1] - 0.5) < 0.11
    below = cols & (p[:, 0] > mid + 1e-6)
    above = cols & (p[:, 0] < mid - 1e-6) & ~top_row
    assert (intact.through[below] > 0).all()
    assert (holed.through[below] == 0).all()  # nothing gets past the hole
    np.testing.assert_allclose(holed.through[above], intact.through[above])
    assert (holed.through[hole] == 0).all() and (holed.held[hole] == 0).all()
    # the water stopped above the hole stays there (those points now have no lower neighbour)
    stopped = cols & (np.abs(p[:, 0] - (mid - xs[1] + xs[0])) < 1e-6)
    np.testing.assert_allclose(holed.kept[stopped], 1.0)
    # rain falling on a hole stays in the hole
    wet_hole = _flow(grid, np.where(hole, 0.5, 0.0), np.zeros(grid.n), destroyed=hole)
    np.testing.assert_allclose(wet_hole.held, np.where(hole, 0.5, 0.0))


def _random_scene(seed):
    rng = np.random.default_rng(seed)
    mesh = merge([shed_roof(1.2, 0.8, 0.8, 0.5, CELL), box_lattice([0.1, 0.1, 0.0], [0.9, 0.6, 0.7], CELL, "box")])
    grid = GridModel.from_mesh(mesh, CELL)
    z = grid.points[:, 2].copy()
    if seed % 2:  # rough: random heights, many directions of flow
        z = z + rng.normal(0.0, 0.05, grid.n)
    else:  # terraced: many neighbours at exactly the same height
        z = np.round(z * 5) / 5
    alive = rng.random(grid.n) > 0.1
    water = rng.random(grid.n) * (rng.random(grid.n) < 0.7)
    absorb = rng.random(grid.n) * (rng.random(grid.n) < 0.5)
    return grid, z, alive, water, absorb


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_level_propagation_equals_the_reference_loop(seed):
    grid, z, alive, water, absorb = _random_scene(seed)
    eps = height_eps(grid)
    lv = build_levels(z, grid.indptr, grid.indices, eps)
    fast = cascade_flow(lv, live_weights(lv, alive), water, absorb)
    ref = cascade_reference(z, grid.indptr, grid.indices, alive, water, absorb, eps)
    for k in ("through", "absorbed", "kept", "outflow"):
        np.testing.assert_allclose(getattr(fast, k), getattr(ref, k), rtol=1e-12, atol=1e-12, err_msg=k)


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_water_is_conserved_up_to_absorption(seed):
    grid, z, alive, water, absorb = _random_scene(seed)
    lv = build_levels(z, grid.indptr, grid.indices, height_eps(grid))
    live = live_weights(lv, alive)
    flow = cascade_flow(lv, live, water, absorb)
    a = alive
    # per point: what came in (own + inflow) leaves, is absorbed or is kept
    np.testing.assert_allclose((flow.outflow + flow.absorbed + flow.kept)[a], flow.through[a], rtol=1e-12)
    # all inflow is someone's outflow
    inflow = flow.through[a] - water[a]
    np.testing.assert_allclose(inflow.sum(), flow.outflow.sum(), rtol=1e-10)
    # in total: what lands = absorbed + what stays at the bottoms (+ what fell into holes)
    np.testing.assert_allclose(flow.absorbed.sum() + flow.kept.sum(), water.sum(), rtol=1e-12)
    assert (flow.held >= 0).all()
    bottoms = a & ~live.has_out
    np.testing.assert_allclose(flow.kept[bottoms].sum() + flow.kept[~a].sum() + flow.absorbed.sum(), water.sum())
    assert (flow.kept[a & live.has_out] == 0).all()


def test_absorption_per_metre_does_not_depend_on_the_cell_size():
    out = []
    for cell in (0.1, 0.05):
        grid = GridModel.from_mesh(quad_lattice([0, 0, 1.0], [cell, 0, -cell], [0, cell, 0], round(1 / cell),
                                                2, "slope"), cell)
        p = grid.points
        top = p[:, 2] > 1.0 - 1e-9
        foot = p[:, 2] < 1e-9
        flow = _flow(grid, np.where(top, 1.0, 0.0), absorbed_fraction(grid, 0.4))
        out.append(flow.held[foot].sum() / top.sum())
    np.testing.assert_allclose(out[0], out[1], rtol=1e-9)
    np.testing.assert_allclose(out[0], 0.6 ** 10, rtol=1e-9)


def test_cascade_step_soaks_the_landed_water_and_caches_its_levels():
    grid = GridModel.from_mesh(merge([shed_roof(1.2, 0.8, 0.8, 0.5, CELL),
                                      box_lattice([0.1, 0.1, 0.0], [0.9, 0.6, 0.7], CELL, "box")]), CELL)
    sim = Simulator(grid, [make_node("cascade", absorption=0.5, capacity=1.0, pond=0.5)], 0)
    rng = np.random.default_rng(0)
    s = State.initial(grid.n)
    s.runoff[:] = rng.random(grid.n).astype(np.float32)  # the water that landed
    s.rain[:] = (rng.random(grid.n) * 0.8).astype(np.float32)  # moisture already held
    s.composite[rng.random(grid.n) < 0.05] = 1.0
    out = sim.step(s, 1)
    share = surface_of(grid).area / REFERENCE_AREA
    room = np.maximum(1.0 * share - s.rain, 0.0)
    dead = s.composite >= 1
    flow = _flow_room(grid, s.runoff.astype(np.float64), absorbed_fraction(grid, 0.5), room, 0.5, dead)
    gain = out.rain.astype(np.float64) - s.rain
    soaked = flow.absorbed
    # the material soaked what the flow says, never more than its room; ponds hold at most `pond` more
    assert (gain >= soaked - 1e-6).all() and (soaked <= room + 1e-9).all()
    assert (out.rain <= np.maximum(s.rain, (1.0 + 0.5) * share) + 1e-5).all()
    ledger = sim.caches[0]["ledger"]
    assert ledger["landed"] == pytest.approx(s.runoff.sum(dtype=np.float64), rel=1e-12)
    assert ledger["landed"] == pytest.approx(ledger["soaked"] + ledger["ponded"] + ledger["left"], rel=1e-12)
    assert gain.sum() == pytest.approx(ledger["soaked"] + ledger["ponded"], rel=1e-5)
    np.testing.assert_array_equal(out.runoff[dead], s.runoff[dead])  # what landed on holes fell through
    np.testing.assert_allclose(out.runoff[~dead], flow.through[~dead], rtol=1e-6)
    cache = sim.caches[0]
    lv, live = cache["levels"], cache["live"]
    sim.step(out, 2)
    assert cache["levels"] is lv and cache["live"] is live  # same holes: nothing recomputed
    top = np.argmax(grid.points[:, 2])
    out.composite[top] = 1.0
    sim.step(out, 3)
    assert cache["levels"] is lv and cache["live"] is not live and not cache["live"].alive[top]
    fresh = {}
    _, live2 = levels_for(fresh, grid, out.composite >= 1)
    np.testing.assert_array_equal(live2.frac, cache["live"].frac)


def _flow_room(grid, water, absorb, room, absorb_own, destroyed):
    lv = build_levels(grid.points[:, 2], grid.indptr, grid.indices, height_eps(grid))
    return cascade_flow(lv, live_weights(lv, ~destroyed), water, absorb, room, absorb_own)


@pytest.mark.parametrize("seed", [0, 1])
def test_capped_level_propagation_equals_the_reference_loop(seed):
    grid, z, alive, water, absorb = _random_scene(seed)
    rng = np.random.default_rng(seed + 10)
    room = rng.random(grid.n) * 0.3
    lv = build_levels(z, grid.indptr, grid.indices, height_eps(grid))
    fast = cascade_flow(lv, live_weights(lv, alive), water, absorb, room, 0.4)
    ref = cascade_reference(z, grid.indptr, grid.indices, alive, water, absorb, height_eps(grid), room, 0.4)
    np.testing.assert_allclose(fast.through, ref.through, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fast.absorbed, ref.absorbed, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fast.kept, ref.kept, rtol=1e-9, atol=1e-12)


def test_live_weights_updated_around_changes_equal_the_full_computation():
    grid, z, _, _, _ = _random_scene(3)
    lv = build_levels(z, grid.indptr, grid.indices, height_eps(grid))
    rng = np.random.default_rng(1)
    alive = np.ones(grid.n, bool)
    live = live_weights(lv, alive)
    for k in range(6):
        flip = rng.random(grid.n) < 0.03
        alive = alive & ~flip if k % 3 != 2 else alive | flip  # holes open, some are repaired
        live = live_weights(lv, alive, live)
        full = live_weights(lv, alive)
        np.testing.assert_array_equal(live.frac, full.frac)
        np.testing.assert_array_equal(live.has_out, full.has_out)
        np.testing.assert_array_equal(live.alive, alive)
