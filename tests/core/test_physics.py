"""The physics of the water and of the load: a closed water budget, water that leaves the building, moisture
that stays put, projected-area collection, shield acting once, and collapse under gravity."""

import numpy as np
import pytest

from core.grid import GRID_SCHEMA, GridModel, subdivide_grid
from core.mesh import Mesh, merge
from core.simulation import Simulator, State, default_nodes, make_node
from core.simulation.surface import REFERENCE_AREA, surface_of
from tests.scenes import box_lattice, quad_lattice, shed_roof

CELL = 0.1


def _house(cell=CELL):
    """A closed box house (3 m × 2.5 m × 2 m, floor included) under a shed roof falling toward +x."""
    return GridModel.from_mesh(merge([box_lattice([0, 0, 0], [3.0, 2.5, 2.0], cell, "wall"),
                                      shed_roof(3.0, 2.5, 2.0, 0.5, cell)]), cell)


def _share(grid):
    return surface_of(grid).area / REFERENCE_AREA


def test_rain_in_equals_held_plus_evaporated_plus_left_every_frame():
    """Closed scene, holes opening: per frame, the rain that landed = Δ held + evaporated + what left."""
    grid = _house()
    nodes = default_nodes(ruin_shield={"p": 0.05, "damage": 0.5}, rain_cast={"direction": (0.4, 0.2, -1.0)},
                          corrode={"rate": 0.4})
    sim = Simulator(grid, nodes, 3)
    rc, cc = sim.order.index("rain_cast"), sim.order.index("cascade")
    st = sim.initialize(State.initial(grid.n))
    holes = 0
    for f in range(1, 31):
        before = st.rain.sum(dtype=np.float64)
        st = sim.step(st, f)
        after = st.rain.sum(dtype=np.float64)
        rain, casc = sim.caches[rc]["ledger"], sim.caches[cc]["ledger"]
        assert casc["landed"] == pytest.approx(rain["landed"], rel=1e-12)
        assert rain["landed"] > 0 and casc["left"] > 0
        assert rain["landed"] == pytest.approx(after - before + rain["evaporated"] + casc["left"], rel=1e-6)
        holes = int((st.composite >= 1).sum())
    assert holes > 50  # the budget held while holes opened and rain fell through them


def test_moisture_the_material_soaked_up_does_not_drain_again():
    """A soaked, unshielded slope: in dry frames (no rain, no evaporation) every point keeps what it holds."""
    grid = GridModel.from_mesh(shed_roof(2.0, 1.0, 1.0, 1.0, CELL), CELL)
    wet = Simulator(grid, [make_node("rain_cast", direction=(0.0, 0.0, -1.0)), make_node("cascade")], 0)
    st = State.initial(grid.n, shield=0.0)
    for f in range(1, 11):
        st = wet.step(st, f)
    soaked = st.rain.copy()
    assert soaked.min() > 0
    dry = Simulator(grid, [make_node("rain_cast", direction=(0.0, 0.0, -1.0), amount=0.0, evaporation=0.0),
                           make_node("cascade")], 0)
    for f in range(11, 41):
        st = dry.step(st, f)
    np.testing.assert_array_equal(st.rain, soaked)
    # and the slope's foot holds no more than its capacity: nothing piles up where the water leaves
    cap = make_node("cascade").params.capacity
    assert (soaked <= cap * _share(grid) + 1e-6).all()


def test_a_flat_roof_ponds_up_to_its_limit_and_spills_the_rest():
    grid = GridModel.from_mesh(box_lattice([0, 0, 0], [2.0, 2.0, 1.0], CELL, "box", bottom=False), CELL)
    params = {"capacity": 1.0, "pond": 0.5}
    sim = Simulator(grid, [make_node("rain_cast", direction=(0.0, 0.0, -1.0), evaporation=0.0, amount=0.3),
                           make_node("cascade", **params)], 0)
    st = State.initial(grid.n)
    x, y, z = grid.points.T
    top = (z > 1.0 - 1e-9) & (np.minimum(x, y) > 1e-9) & (np.maximum(x, y) < 2.0 - 1e-9)  # off the rim
    for f in range(1, 31):
        st = sim.step(st, f)
    share = _share(grid)
    np.testing.assert_allclose(st.rain[top], 1.5 * share[top], rtol=1e-5)  # soaked + ponded: full
    rim = (z > 1.0 - 1e-9) & ~top  # the rim drains down the walls: it holds its capacity only
    np.testing.assert_allclose(st.rain[rim], 1.0 * share[rim], rtol=1e-5)
    led = sim.caches[1]["ledger"]
    assert led["ponded"] < 1e-9 * led["landed"]  # full: the roof's new rain spills over
    assert led["left"] > 0.8 * led["landed"]  # (what runs down the walls still soaks into them)


def test_water_leaves_at_the_ground_and_at_drip_edges_not_in_a_pile():
    """A house under steady rain: the wettest point holds at most the material's capacity plus a pond."""
    grid = _house()
    p = make_node("cascade").params
    sim = Simulator(grid, default_nodes(ruin_shield={"p": 0.0}, rain_cast={"direction": (0.4, 0.0, -1.0)},
                                        corrode={"rate": 0.0}), 0)
    st = sim.initialize(State.initial(grid.n))
    for f in range(1, 41):
        st = sim.step(st, f)
    per_cell = st.rain / _share(grid)
    amount = make_node("rain_cast").params.amount
    assert per_cell.max() <= p.capacity + p.pond + 1e-5
    assert per_cell.max() < 40 * amount  # was ~170 frames' rainfall at a wall foot


def test_shield_acts_once_a_shielded_surface_is_wet_under_rain():
    grid = GridModel.from_mesh(shed_roof(2.0, 1.0, 1.0, 1.0, CELL), CELL)
    out = []
    for shield in (1.0, 0.0):
        sim = Simulator(grid, [make_node("rain_cast", direction=(0.0, 0.0, -1.0)), make_node("cascade")], 0)
        st = State.initial(grid.n, shield=shield)
        for f in range(1, 4):
            st = sim.step(st, f)
        out.append(st.rain)
    np.testing.assert_array_equal(out[0], out[1])  # the moisture does not depend on the shield …
    assert out[0].min() > 0  # … and fully shielded points under direct rain are wet
    assert "shield" not in make_node("cascade").schema.reads  # it acts in corrode only


@pytest.mark.parametrize("slope_deg", [30.0, 60.0])
def test_a_roof_collects_rain_by_its_projected_area_at_any_slope_and_cell(slope_deg):
    width, depth = 2.0, 1.5
    rise = width * np.tan(np.radians(slope_deg))
    roof = Mesh.from_faces(np.array([[0, 0, rise], [width, 0, 0.0], [width, depth, 0.0], [0, depth, rise]]),
                           [[0, 1, 2, 3]], ["roof"])
    for cell in (0.05, 0.1, 0.2):
        grid = subdivide_grid(roof, GRID_SCHEMA.make(cell_size=cell))
        sim = Simulator(grid, [make_node("rain_cast", direction=(0.0, 0.0, -1.0), amount=0.2)], 0)
        st = sim.step(State.initial(grid.n), 1)
        # vertical rain on a plane: amount per 0.1 m cell of horizontal projection
        assert st.runoff.sum(dtype=np.float64) == pytest.approx(0.2 * width * depth / REFERENCE_AREA, rel=1e-5)


def _wall_with_ground(cell=CELL):
    """A wall 3 m wide, 3 m high (facing −y) standing on a ground plane."""
    wall = quad_lattice([0, 0, 0], [cell, 0, 0], [0, 0, cell], round(3 / cell), round(3 / cell), "wall")
    ground = quad_lattice([0, -1.0, 0], [cell, 0, 0], [0, cell, 0], round(3 / cell), round(1 / cell), "ground")
    return GridModel.from_mesh(merge([wall, ground]), cell)


def test_collapse_does_not_climb_walls_and_the_ground_holds():
    grid = _wall_with_ground()
    p = grid.points
    wall = np.abs(p[:, 1]) < 1e-9
    st = State.initial(grid.n)
    hole = wall & (np.abs(p[:, 0] - 1.5) < 0.15) & (np.abs(p[:, 2] - 1.5) < 0.15)
    foot = wall & (np.abs(p[:, 0] - 1.0) < 0.25) & (p[:, 2] < 0.05)
    st.composite[hole | foot] = 1.0
    sim = Simulator(grid, [make_node("collapse", radius=0.5, strength=0.25, slope_pull=0.0)], 0)
    out = sim.step(st, 1)
    pulled = (out.composite > 0) & ~(hole | foot)
    top_of_hole = p[hole, 2].max()
    above = wall & (p[:, 2] > top_of_hole + 0.5 * CELL + 1e-9)
    assert not pulled[above].any()  # nothing above a hole is pulled up the wall
    beside = wall & (np.abs(p[:, 2] - 1.5) < 0.05) & (np.abs(p[:, 0] - 1.5) < 0.5) & ~hole
    below = wall & (np.abs(p[:, 0] - 1.5) < 0.05) & (p[:, 2] < 1.3) & (p[:, 2] > 1.0)
    assert pulled[beside].all() and pulled[below].all()  # beside and below it is
    ground = p[:, 1] < -1e-9
    assert not pulled[ground].any()  # the ground next to a destroyed wall foot holds


def test_each_points_largest_face_tells_wall_from_roof():
    """surface.nz: the normal z of each point's largest adjacent face (ties: the lower face), against a loop."""
    grid = _house(0.25)
    mesh = grid.mesh
    areas, normals = mesh.areas(), mesh.normals()
    best = {}
    for f in range(mesh.n_faces):
        for p in mesh.face_points[mesh.face_offsets[f]:mesh.face_offsets[f + 1]]:
            if p not in best or areas[f] > areas[best[p]]:
                best[int(p)] = f
    want = grid.normals[:, 2].astype(np.float64)
    for p, f in best.items():
        want[p] = normals[f, 2]
    np.testing.assert_array_equal(surface_of(grid).nz, want)
    # where the roof meets a wall the averaged normal is tilted, the largest face is not
    tilted = (np.abs(grid.normals[:, 2]) > 0.2) & (np.abs(grid.normals[:, 2]) < 0.8)
    assert tilted.any() and np.isin(np.round(surface_of(grid).nz[tilted], 6),
                                    np.round(np.unique(normals[:, 2]), 6)).all()
