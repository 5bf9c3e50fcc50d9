"""Weathering marks beyond the thesis (issue 10): streaks and stains, moss and lichen, rough hole outlines and
rubble that keeps its source's material — each where the physics puts it and nowhere else."""

import numpy as np
import pytest

from core.aging import age_model
from core.geom.noise import value_noise
from core.grammar.model import ProceduralModel
from core.grid import GridModel
from core.mesh import Mesh, merge
from core.schema import Node, get_node_type
from core.simulation import Simulator, State, make_node
from tests.scenes import box_lattice, quad_lattice

CELLS = (0.05, 0.1, 0.2)
WALL = 3.0  # m: the south wall is WALL × WALL, facing -y
WINDOW = ((1.2, 1.8), (1.4, 2.2))  # x and z range of the window (on every lattice of CELLS)


def node(t, enabled=True, **kw):
    return Node(t, get_node_type(t).schema.make(**kw), enabled)


def window_wall(cell: float) -> Mesh:
    """A south-facing wall (normal -y) of WALL × WALL m cut into ``cell`` quads, the WINDOW quads "window"."""
    n = int(round(WALL / cell))
    m = quad_lattice([0, 0, 0], [cell, 0, 0], [0, 0, cell], n, n, "wall")
    c = m.points[m.face_points].reshape(-1, 4, 3).mean(axis=1)
    (x0, x1), (z0, z1) = WINDOW
    win = (c[:, 0] > x0) & (c[:, 0] < x1) & (c[:, 2] > z0) & (c[:, 2] < z1)
    m.symbols = ["wall", "window"]
    m.symbol = win.astype(np.int32)
    return m


def wall_state(grid: GridModel) -> State:
    """Plaster (shield 0.9) with a glass window (shield 1)."""
    s = State.initial(grid.n, shield=0.9)
    s.shield[grid.select(["window"])] = 1.0
    return s


def stain_run(cell: float, frames: int = 30, seed: int = 1, **stain) -> tuple[GridModel, State]:
    grid = GridModel.from_mesh(window_wall(cell), cell)
    nodes = [make_node("rain_cast", direction=(0.0, 0.4, -1.0)), make_node("cascade"),
             make_node("stain", input=["wall"], **stain)]
    sim = Simulator(grid, nodes, seed)
    return grid, sim.run(sim.initialize(wall_state(grid)), frames)


def _region(p, x, z):
    return (p[:, 0] > x[0]) & (p[:, 0] < x[1]) & (p[:, 2] > z[0]) & (p[:, 2] < z[1])


# ---------------------------------------------------------------------------------------------- stain
def test_stain_streaks_below_the_sill_not_beside_it_nor_above():
    grid, s = stain_run(0.1)
    p = grid.points
    (x0, x1), (z0, z1) = WINDOW
    below = _region(p, (x0 + 0.01, x1 - 0.01), (z0 - 0.55, z0 - 0.01))
    beside = _region(p, (0.3, 0.9), (z0 - 0.55, z0 - 0.01))
    above = _region(p, (x0 + 0.01, x1 - 0.01), (z1 + 0.05, z1 + 0.6))
    assert below.sum() >= 15 and beside.sum() >= 15 and above.sum() >= 15
    sb, ss, sa = s.stain[below].mean(), s.stain[beside].mean(), s.stain[above].mean()
    assert sb > 3.0 * ss, (sb, ss)  # the glass sheds its dirt onto the first porous rows under the sill
    assert sa < 1.5 * ss + 1e-3, (sa, ss)  # nothing special above the window
    # the streak fades downward: the rows right under the sill are the darkest
    near = _region(p, (x0 + 0.01, x1 - 0.01), (z0 - 0.25, z0 - 0.01))
    far = _region(p, (x0 + 0.01, x1 - 0.01), (0.15, 0.6))
    assert s.stain[near].mean() > s.stain[far].mean()
    assert np.all((s.stain >= 0) & (s.stain <= 1)) and s.stain.dtype == np.float32


@pytest.mark.parametrize("cell", [0.05, 0.1])
def test_stain_streaks_below_the_sill_corners(cell):
    """The water leaving the glass gathers along the sill and runs off its ends: the wall below a sill's
    corners is stained more than below its middle, and far more than beside the window."""
    grid, s = stain_run(cell)
    p = grid.points
    (x0, x1), (z0, _) = WINDOW
    band = (p[:, 2] > z0 - 0.55) & (p[:, 2] < z0 - 0.01)
    corner = band & (((p[:, 0] > x0 - 0.01) & (p[:, 0] < x0 + 0.11)) | ((p[:, 0] > x1 - 0.11) & (p[:, 0] < x1 + 0.01)))
    middle = band & (np.abs(p[:, 0] - 0.5 * (x0 + x1)) < 0.06)
    beside = band & (p[:, 0] > 0.3) & (p[:, 0] < 0.9)
    assert corner.sum() >= 10 and middle.sum() >= 5 and beside.sum() >= 15
    sc, sm, sb = s.stain[corner].mean(), s.stain[middle].mean(), s.stain[beside].mean()
    assert sc > 1.3 * sm and sm > 3.0 * sb, (sc, sm, sb)
    # without the run along the sill the band under the window is even: the middle as dark as the corners
    grid, flat = stain_run(cell, sill_run=0.0)
    assert flat.stain[middle].mean() > flat.stain[corner].mean()
    # the dirt is moved, not made: the wall holds about as much stain either way
    assert abs(s.stain.sum() - flat.stain.sum()) < 0.05 * flat.stain.sum()


def test_sills_are_the_lowest_rows_of_the_glass_and_pour_all_they_take_onto_their_streaks():
    from core.simulation.flow import downhill
    from core.simulation.sill import find_sills, pour, smooth_region

    grid = GridModel.from_mesh(window_wall(0.1), 0.1)
    d = downhill(grid, {})
    sills = find_sills(grid, smooth_region(grid, ["window"]), d, 0.2)
    (x0, x1), (z0, _) = WINDOW
    p = grid.points
    np.testing.assert_allclose(p[sills.points, 2], z0)  # the sill: the glass's bottom row, outline included
    np.testing.assert_allclose(np.sort(p[sills.points, 0]), np.arange(x0, x1 + 1e-9, 0.1))
    assert sills.ends == 2 and sorted(np.bincount(sills.end).tolist()) == [3, 4]  # each point to the nearer end
    # each end pours onto the 0.2 m of the row under it inward from the corner: half a cell, a cell, half a cell
    for e in (0, 1):
        drop = sills.drop[sills.drop_end == e]
        np.testing.assert_allclose(p[drop, 2], z0 - 0.1)
        np.testing.assert_allclose(np.sort(sills.share[sills.drop_end == e]), [0.25, 0.25, 0.5])
    rng = np.random.default_rng(0)
    load, keep = rng.uniform(0, 1, grid.n), rng.uniform(0, 1, grid.n)
    source, kept = pour(sills, load, keep, 0.5)
    leaving = (load * keep)[sills.points]
    assert abs(source.sum() - 0.5 * leaving.sum()) < 1e-12
    np.testing.assert_allclose(kept[sills.points], 0.5 * keep[sills.points])
    others = np.setdiff1d(np.arange(grid.n), sills.points)
    assert np.array_equal(kept[others], keep[others]) and np.all(source[np.setdiff1d(others, sills.drop)] == 0)


def test_stain_collects_where_the_flow_stops_and_washes_where_it_runs_fast():
    grid, s = stain_run(0.1)
    p = grid.points
    foot = p[:, 2] < 0.05  # the wall foot: every column's water stops there
    mid = _region(p, (0.3, 0.9), (0.6, 1.2))
    assert s.stain[foot].mean() > 2.0 * s.stain[mid].mean()
    # a flow far above wash_flux scrubs a stained surface clean
    grid2 = GridModel.from_mesh(window_wall(0.1), 0.1)
    st = wall_state(grid2)
    st.stain[:] = 0.8
    st.runoff[:] = 50.0
    sim = Simulator(grid2, [make_node("stain", input=["wall"], deposition=0.0, washing=0.2)], 0)
    out = sim.step(st, 1)
    wall = grid2.select(["wall"])
    assert np.all(out.stain[wall] < 0.8) and np.all(out.stain[~wall] == 0.8)


def test_stain_is_independent_of_the_cell_size():
    means = {}
    for c in CELLS:
        grid, s = stain_run(c)
        p = grid.points
        (x0, x1), (z0, _) = WINDOW
        under = _region(p, (x0 + 0.01, x1 - 0.01), (z0 - 0.55, z0 - 0.01))
        means[c] = (float(s.stain.mean()), float(s.stain[under].mean()))
    ref = means[0.1]
    for c in CELLS:
        for k in range(2):
            assert abs(means[c][k] - ref[k]) <= 0.15 * ref[k], (c, means)


# ---------------------------------------------------------------------------------------------- growth
def box_house(cell: float) -> GridModel:
    """A 3 × 3 × 2.4 m box (walls facing ±x, ±y; a flat top), open below: the ground is z = 0."""
    m = box_lattice([0, 0, 0], [3.0, 3.0, 2.4], cell, "wall", bottom=False)
    return GridModel.from_mesh(m, cell)


def growth_run(cell: float, frames: int = 40, seed: int = 2, moisture: float = 0.3, **values
               ) -> tuple[GridModel, State]:
    """Growth alone on :func:`box_house` under a steady ``moisture`` per 0.1 m cell of surface (the water's
    way over the surface is the cascade's business: here every face is equally wet)."""
    grid = box_house(cell)
    params = {"sun_direction": (0.0, -0.6, 0.8), **values}
    sim = Simulator(grid, [make_node("growth", **params)], seed)
    st = State.initial(grid.n, shield=0.8)
    st.rain[:] = moisture * (cell / 0.1) ** 2  # a water volume per point: the same water per area
    return grid, sim.run(sim.initialize(st), frames)


def test_growth_prefers_the_shaded_north_face_and_the_ground():
    grid, s = growth_run(0.1)
    n, p = grid.normals, grid.points
    north, south = n[:, 1] > 0.9, n[:, 1] < -0.9
    gn, gs = s.growth[north].mean(), s.growth[south].mean()
    assert gn > 1.5 * gs, (gn, gs)
    assert gs < 0.5 * gn  # the sunny south face stays mostly bare
    # a drier surface: the damp of the ground rises into the wall feet
    grid, s = growth_run(0.1, moisture=0.02)
    n, p = grid.normals, grid.points
    north = n[:, 1] > 0.9
    low, high = p[:, 2] < 0.4, p[:, 2] > 1.6
    assert s.growth[north & low].mean() > 2.0 * s.growth[north & high].mean()
    assert np.all((s.growth >= 0) & (s.growth <= 1)) and s.growth.dtype == np.float32


def test_growth_spreads_to_neighbours_and_slows_on_fast_draining_surfaces():
    grid = box_house(0.1)
    st = State.initial(grid.n)
    st.rain[:] = 5.0  # soaked everywhere
    north = grid.normals[:, 1] > 0.9
    seedpt = np.flatnonzero(north)[np.argmin(np.linalg.norm(grid.points[north] - [1.5, 3.0, 1.2], axis=1))]
    st.growth[seedpt] = 1.0
    sim = Simulator(grid, [make_node("growth", colonize=0.0, rate=0.0, spread=0.002, ground=0.0)], 0)
    out = sim.step(st, 1)
    nb = grid.indices[grid.indptr[seedpt]:grid.indptr[seedpt + 1]]
    assert np.all(out.growth[nb] > 0) and out.growth[nb].max() < 1.0
    far = np.linalg.norm(grid.points - grid.points[seedpt], axis=1) > 0.5
    assert np.all(out.growth[far] == 0)
    # the same wet surface with a strong sheet of water running over it grows less
    wet = State.initial(grid.n)
    wet.rain[:] = 5.0
    fast = wet.copy()
    fast.runoff[:] = 40.0
    sim = Simulator(grid, [make_node("growth", ground=0.0)], 0)
    assert sim.step(fast, 1).growth[north].mean() < 0.3 * sim.step(wet, 1).growth[north].mean()


def test_growth_is_independent_of_the_cell_size():
    means = {}
    for c in CELLS:
        grid, s = growth_run(c)
        n = grid.normals
        means[c] = (float(s.growth.mean()), float(s.growth[n[:, 1] > 0.9].mean()))
    ref = means[0.1]
    for c in CELLS:
        for k in range(2):
            assert abs(means[c][k] - ref[k]) <= 0.15 * ref[k], (c, means)


def test_growth_sun_direction_must_point_up():
    from core.errors import ParameterError

    grid = box_house(0.2)
    with pytest.raises(ParameterError, match="sun_direction"):
        Simulator(grid, [make_node("growth", sun_direction=(0.0, 0.0, -1.0))], 0)


# ---------------------------------------------------------------------------------------------- determinism
def test_marks_are_deterministic_stepping_or_resuming():
    grid = GridModel.from_mesh(merge([window_wall(0.1), box_lattice([0, 0.5, 0], [3.0, 3.0, 2.4], 0.1, "box")]),
                               0.1)
    nodes = [make_node("ruin_shield", p=0.01, damage=0.5), make_node("rain_cast", direction=(0.0, 0.4, -1.0)),
             make_node("cascade"), make_node("corrode"), make_node("collapse"), make_node("stain"),
             make_node("growth")]
    a = Simulator(grid, nodes, 5)
    s0 = a.initialize(wall_state(grid))
    straight = a.run(s0, 20)
    b = Simulator(grid, nodes, 5)
    half = b.run(b.initialize(wall_state(grid)), 12)
    c = Simulator(grid, nodes, 5)  # a fresh simulator (empty caches) resuming at frame 13, as after a restart
    resumed = c.run(half, 8, start=13)
    for name in ("stain", "growth", "composite", "rain"):
        assert np.array_equal(getattr(straight, name), getattr(resumed, name)), name
    assert straight.stain.max() > 0 and straight.growth.max() > 0


# ---------------------------------------------------------------------------------------------- rough edges
def hole_scene(cell: float = 0.1):
    """A 4 × 4 m wall (normal -y) whose composite is a round hole of radius 1 m falling off over 0.6 m."""
    n = int(round(4.0 / cell))
    m = quad_lattice([0, 0, 0], [cell, 0, 0], [0, 0, cell], n, n, "wall")
    g = GridModel.from_mesh(m, cell)
    r = np.linalg.norm(g.points[:, [0, 2]] - [2.0, 2.0], axis=1)
    s = State.initial(g.n)
    s.composite = np.clip(1.0 - (r - 1.0) / 0.6, 0.0, 1.0).astype(np.float32)
    return m, g, s


def _holes(rough: bool, seed: int = 1, **values):
    m, g, s = hole_scene()
    nodes = [node("rough_edges", **values)] if rough else []
    nodes.append(node("peeling", input="wall", resolution=0.05))
    out = age_model(ProceduralModel(m), g, s, nodes, seed=seed)
    return out, g


def _hole_cells(out, res=0.05) -> set:
    """The 0.05 m cells (i, k) of the wall plane not covered by an outer-facing face of the aged mesh."""
    mesh = out.mesh
    nrm = mesh.normals()
    front = np.flatnonzero(nrm[:, 1] < -0.9)
    c = mesh.points[mesh.face_points].reshape(-1, 4, 3).mean(axis=1) if mesh.face_sizes().min() == 4 else None
    assert c is not None
    cells = {(int(np.floor(x / res)), int(np.floor(z / res))) for x, _, z in c[front]}
    every = {(i, k) for i in range(int(4.0 / res)) for k in range(int(4.0 / res))}
    return every - cells


def _outline(cells: set) -> np.ndarray:
    """(B,) int lattice coordinate (in 0.05 m steps) across each boundary edge of a set of cells: the x index
    of a vertical edge, the z index of a horizontal one."""
    across = []
    for i, k in cells:
        for di, dk, c in ((1, 0, i + 1), (-1, 0, i), (0, 1, k + 1), (0, -1, k)):
            if (i + di, k + dk) not in cells:
                across.append(c)
    return np.array(across)


def test_rough_edges_break_the_hole_outline_off_the_cell_lattice():
    smooth, g = _holes(False)
    rough, _ = _holes(True, scale=0.3, amplitude=0.35)
    hs, hr = _hole_cells(smooth), _hole_cells(rough)
    assert len(hs) > 500 and len(hr) > 300
    assert len(hs ^ hr) > 0.1 * len(hs)  # a different outline
    es, er = _outline(hs), _outline(hr)
    # the round hole on the lattice is a staircase within a cell of its circle; the rough outline bulges and
    # retreats at the noise's scale, several cells from the circle
    rs, rr = _rim_radii(hs), _rim_radii(hr)
    assert rs.std() < 0.05 and rr.std() > 2.0 * rs.std() and np.ptp(rr) > 0.4, (rs.std(), rr.std(), np.ptp(rr))
    # and it is more ragged: longer for its area than the lattice staircase of the round hole
    assert len(er) / np.sqrt(len(hr)) > 1.15 * len(es) / np.sqrt(len(hs))


def _rim_radii(cells: set, res=0.05) -> np.ndarray:
    """(R,) distance (m) from the hole's centre of the hole cells that touch a cell outside the hole."""
    rim = [(i, k) for i, k in cells if any(n not in cells for n in ((i + 1, k), (i - 1, k), (i, k + 1), (i, k - 1)))]
    xy = (np.array(rim, float) + 0.5) * res
    r = np.linalg.norm(xy - [2.0, 2.0], axis=1)
    return r[r < 1.9]  # the hole's own rim (not the wall's border)


def test_rough_edges_are_seeded_and_deterministic():
    a, _ = _holes(True, seed=1)
    b, _ = _holes(True, seed=1)
    c, _ = _holes(True, seed=2)
    d, _ = _holes(True, seed=1, seed_offset=7)
    ha = _hole_cells(a)
    assert ha == _hole_cells(b)
    assert np.array_equal(a.mesh.points, b.mesh.points)
    assert ha != _hole_cells(c) and ha != _hole_cells(d)


def test_rough_edges_leave_intact_surface_and_the_state_alone():
    m, g, s = hole_scene()
    before = s.composite.copy()
    nodes = [node("rough_edges", amplitude=1.0), node("peeling", input="wall", resolution=0.05)]
    out = age_model(ProceduralModel(m), g, s, nodes, seed=1)
    assert np.array_equal(s.composite, before)
    # far from the damage (composite 0) every face stays on the outer layer
    mesh = out.mesh
    c = mesh.points[mesh.face_points].reshape(-1, 4, 3).mean(axis=1)
    far = np.linalg.norm(c[:, [0, 2]] - [2.0, 2.0], axis=1) > 1.8
    assert np.all(mesh.attrs["layer"][far & (mesh.normals()[:, 1] < -0.9)] == 0)


def test_value_noise_is_smooth_bounded_and_seeded():
    rng = np.random.default_rng(0)
    p = rng.uniform(-5, 5, (2000, 3))
    n = value_noise(p, 0.5, 3, octaves=2)
    assert n.min() >= -1 and n.max() <= 1 and n.std() > 0.1
    assert np.array_equal(n, value_noise(p, 0.5, 3, octaves=2))
    assert not np.array_equal(n, value_noise(p, 0.5, 4, octaves=2))
    d = value_noise(p + 1e-4, 0.5, 3, octaves=2) - n
    assert np.abs(d).max() < 0.01  # continuous


# ---------------------------------------------------------------------------------------------- rubble
def two_part_roof() -> Mesh:
    """A flat 2 × 1 m roof at z = 2: the west half "roof", the east half "timber"; a floor at z = 0."""
    west = quad_lattice([0, 0, 2], [0.25, 0, 0], [0, 0.25, 0], 4, 4, "roof")
    east = quad_lattice([1, 0, 2], [0.25, 0, 0], [0, 0.25, 0], 4, 4, "timber")
    floor = quad_lattice([0, 0, 0], [0.5, 0, 0], [0, 0.5, 0], 4, 2, "ground")
    return merge([west, east, floor])


@pytest.mark.parametrize("shell", [None, 0])
def test_rubble_takes_the_material_of_the_part_it_fell_from(shell):
    m = two_part_roof()
    g = GridModel.from_mesh(m, 0.25)
    s = State.initial(g.n)
    s.composite[g.points[:, 2] > 1.0] = 1.0
    nodes = [node("deepening", input=["roof", "timber"], antialias_iterations=0), node("debris", density=40.0)]
    out = age_model(ProceduralModel(m), g, s, nodes, seed=3, shell=shell)
    d = out.debris
    assert d.n_faces > 0
    names = np.array(d.symbols)[d.symbol]
    source = np.array(m.symbols)[m.symbol[d.attrs["record"]]]
    assert np.array_equal(names, source)
    x = d.points[d.face_points].reshape(-1, 4, 3)[:, :, 0].mean(axis=1)
    assert {"roof", "timber"} <= set(names.tolist())
    assert np.all(x[names == "roof"] < 1.2) and np.all(x[names == "timber"] > 0.8)  # each under its part
    if shell is not None:  # the shell's boxes show the same material
        sh = out.shell
        first = len(sh.mesh.symbol) - 6 * sh.boxes
        shown = np.array(sh.mesh.symbols)[sh.mesh.symbol[first:first + d.n_faces]]
        assert np.array_equal(shown, names)


# ---------------------------------------------------------------------------------------------- schemas, scenario
def test_the_marks_declare_their_layers_and_units():
    from core.schema import get_node_type

    stain = get_node_type("stain").schema
    growth = get_node_type("growth").schema
    rough = get_node_type("rough_edges").schema
    assert set(stain.reads) == {"runoff", "shield", "composite", "stain"} and stain.writes == ("stain",)
    assert set(growth.reads) == {"rain", "runoff", "composite", "growth"} and growth.writes == ("growth",)
    assert stain.stage == growth.stage == "simulation" and rough.stage == "aging"
    for schema in (stain, growth, rough):
        for p in schema.params:
            if p.kind in ("float", "int"):
                assert p.min is not None and p.max is not None, (schema.type, p.name)
    assert {p.name: p.unit for p in rough.params}["scale"] == "m"
    assert {p.name: p.unit for p in growth.params}["spread"] == "m²/frame"


def test_the_weathering_scenario_runs_and_shows_every_mark():
    from core.presets import load_scenario, preset_path
    from core.scenario import open_scenario

    path = preset_path("scenarios", "weathering_marks")
    pipe = load_scenario(path)
    types = [n.type for n in pipe.nodes]
    assert {"stain", "growth", "rough_edges", "peeling", "debris"} <= set(types)
    assert types.index("rough_edges") < types.index("peeling")
    run = open_scenario(path)
    s = run.state(30)
    g = run.grid
    n = g.normals
    north, south = n[:, 1] > 0.9, n[:, 1] < -0.9
    assert s.growth[north].mean() > 1.5 * s.growth[south].mean()
    win = g.select(["window"])
    wall = g.select(["wall"])
    p = g.points
    # the wall rows just under each window are stained more than the wall beside the windows at that height
    under = np.zeros(g.n, bool)
    beside = np.zeros(g.n, bool)
    for side in (np.array([0.0, -1.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0])):
        face = (n @ side > 0.99)
        plane = wall & face
        wp = p[win & face]
        lo, hi = wp.min(axis=0), wp.max(axis=0)
        axis = 0 if side[0] == 0 else 1
        inside = (p[:, axis] > lo[axis] + 0.05) & (p[:, axis] < hi[axis] - 0.05)
        band = (p[:, 2] < lo[2] - 0.05) & (p[:, 2] > lo[2] - 0.45)
        under |= plane & inside & band
        beside |= plane & band & (np.abs(p[:, axis] - (lo[axis] + hi[axis]) / 2) > 1.0)
    assert under.sum() > 10 and beside.sum() > 10
    assert s.stain[under].mean() > 2.0 * s.stain[beside].mean()
