"""The simulation step framework: declarations, the guard, ordering, seeding, parameters, determinism."""

import numpy as np
import pytest

from core.errors import GeometryError, ParameterError, ProcAgeError
from core.grid import GridModel
from core.mesh import merge
from core.schema import REGISTRY, Node, NodeSchema, node_types
from core.simulation import (
    LAYERS,
    RECOMMENDED_ORDER,
    Simulator,
    State,
    StepDeclarationError,
    default_nodes,
    make_node,
    step,
)
from tests.scenes import box_lattice, shed_roof

CELL = 0.1


@pytest.fixture(scope="module")
def scene():
    """A shed roof over a box, and a wall occluder upwind."""
    mesh = merge([shed_roof(2.0, 1.5, 2.0, 0.8, CELL), box_lattice([0.3, 0.2, 0.0], [1.5, 1.2, 1.0], CELL, "house")])
    grid = GridModel.from_mesh(mesh, CELL)
    wall = box_lattice([2.4, -0.5, 0.0], [2.6, 2.0, 3.0], 0.5, "wall")
    return grid, wall


@pytest.fixture
def temp_steps():
    """Register throw-away step types; removed from the registry afterwards."""
    made = []

    def make(name, fn, reads=(), writes=(), params=()):
        schema = NodeSchema(name, "simulation", name, "test step", params, reads=reads, writes=writes)
        step(schema)(fn)
        made.append(name)
        return Node(name, schema.defaults())

    yield make
    for name in made:
        REGISTRY.pop(name, None)


def test_the_five_steps_are_registered_with_their_layers():
    steps = {t.schema.type: t.schema for t in node_types("simulation")}
    assert set(RECOMMENDED_ORDER) <= set(steps)
    expect = {"ruin_shield": ({"shield", "composite"}, {"shield", "composite"}),
              "rain_cast": ({"rain", "composite"}, {"rain", "runoff"}),
              "cascade": ({"rain", "runoff", "composite"}, {"rain", "runoff"}),
              "corrode": ({"rain", "shield", "support", "composite"}, {"composite"}),
              "collapse": ({"support", "composite"}, {"composite"})}
    for name, (reads, writes) in expect.items():
        assert set(steps[name].reads) == reads and set(steps[name].writes) == writes
        assert set(steps[name].reads) <= set(LAYERS)


def test_simulator_keeps_the_users_order_and_skips_disabled_and_other_stages(scene, temp_steps):
    grid, _ = scene
    order = ["collapse", "rain_cast", "ruin_shield"]
    nodes = [make_node(t) for t in order] + [make_node("cascade", enabled=False)]
    other = NodeSchema("test_sim_aging_node", "aging", "x", "x", ())
    REGISTRY[other.type] = type(REGISTRY["cascade"])(other, lambda *a: None)
    try:
        nodes.append(Node(other.type, other.defaults()))
        sim = Simulator(grid, nodes, 0)
    finally:
        REGISTRY.pop(other.type)
    assert sim.order == order


def test_undeclared_read_is_refused(scene, temp_steps):
    grid, _ = scene

    def sneaky(ctx, grid, state, params):
        state.composite += state.rain  # rain is not declared

    node = temp_steps("test_sim_sneaky_read", sneaky, reads=("composite",), writes=("composite",))
    sim = Simulator(grid, [node], 0)
    with pytest.raises(StepDeclarationError, match="reads layer 'rain'"):
        sim.step(State.initial(grid.n), 1)


def test_undeclared_in_place_write_is_refused(scene, temp_steps):
    grid, _ = scene

    def sneaky(ctx, grid, state, params):
        np.multiply(state.shield, 0.5, out=state.shield)  # shield is only read

    node = temp_steps("test_sim_sneaky_write", sneaky, reads=("shield",), writes=("rain",))
    sim = Simulator(grid, [node], 0)
    with pytest.raises(StepDeclarationError, match="outside its declared writes"):
        sim.step(State.initial(grid.n), 1)


def test_undeclared_reassignment_and_wrong_dtype_are_refused(scene, temp_steps):
    grid, _ = scene

    def reassign(ctx, grid, state, params):
        state.support = np.ones(state.n, np.float32)

    def wrong_dtype(ctx, grid, state, params):
        state.rain = np.ones(state.n)  # float64

    a = temp_steps("test_sim_reassign", reassign, reads=("support",))
    b = temp_steps("test_sim_dtype", wrong_dtype, writes=("rain",))
    with pytest.raises(StepDeclarationError, match="assigns layer 'support'"):
        Simulator(grid, [a], 0).step(State.initial(grid.n), 1)
    with pytest.raises(GeometryError, match="rain"):
        Simulator(grid, [b], 0).step(State.initial(grid.n), 1)


def test_declaring_a_layer_that_does_not_exist_is_refused():
    schema = NodeSchema("test_sim_bad_layer", "simulation", "x", "x", (), reads=("humidity",))
    with pytest.raises(StepDeclarationError, match="humidity"):
        step(schema)(lambda *a: None)
    assert "test_sim_bad_layer" not in REGISTRY
    with pytest.raises(StepDeclarationError, match="stage"):
        step(NodeSchema("test_sim_bad_stage", "aging", "x", "x", ()))(lambda *a: None)


def test_context_rng_is_seeded_from_seed_frame_and_step_index(scene, temp_steps):
    grid, _ = scene
    seen = []

    def record(ctx, grid, state, params):
        seen.append((ctx.seed, ctx.frame, ctx.step_index, ctx.rng.random()))

    nodes = [temp_steps("test_sim_rec_a", record), temp_steps("test_sim_rec_b", record)]
    Simulator(grid, nodes, 11).step(State.initial(grid.n), 4)
    for seed, frame, k, x in seen:
        want = np.random.default_rng(np.random.SeedSequence([seed, frame, k])).random()
        assert x == want
    assert [s[:3] for s in seen] == [(11, 4, 0), (11, 4, 1)]


def test_step_returns_a_new_state_and_leaves_the_input_untouched(scene):
    grid, wall = scene
    sim = Simulator(grid, default_nodes(ruin_shield={"p": 0.5}), 3, occluders=wall)
    st = State.initial(grid.n)
    st.composite[:20] = 1.0
    before = st.stack().copy()
    out = sim.step(st, 1)
    assert out is not st
    np.testing.assert_array_equal(st.stack(), before)
    assert not np.array_equal(out.stack(), before)
    assert all(getattr(out, k).dtype == np.float32 for k in LAYERS)


@pytest.mark.parametrize("node_type, values, name, shown", [
    ("rain_cast", {"direction": (0.0, 0.0, 1.0)}, "rain_cast.direction", "(0.0, 0.0, 1.0)"),
    ("rain_cast", {"direction": (0.0, 0.0, 0.0)}, "rain_cast.direction", "(0.0, 0.0, 0.0)"),
    ("rain_cast", {"amount": -1.0}, "rain_cast.amount", "-1.0"),
    ("rain_cast", {"evaporation": 1.5}, "rain_cast.evaporation", "1.5"),
    ("ruin_shield", {"p": 2.0}, "ruin_shield.p", "2.0"),
    ("ruin_shield", {"weak_points": ({"position": (0, 0, 0), "radius": -1.0},)},
     "ruin_shield.weak_points[0].radius", "-1.0"),
    ("ruin_shield", {"weak_points": ({"position": (0, 0), "radius": 1.0},)},
     "ruin_shield.weak_points[0].position", "(0, 0)"),
    ("ruin_shield", {"weak_points": ({"position": (0, 0, 0), "radius": 1.0, "damage": 3},)},
     "ruin_shield.weak_points[0].damage", "3"),
    ("cascade", {"absorption": -0.1}, "cascade.absorption", "-0.1"),
    ("corrode", {"rate": "fast"}, "corrode.rate", "'fast'"),
    ("collapse", {"slope_min_nz": 0.9, "slope_max_nz": 0.5}, "collapse.slope_min_nz", "0.9"),
    ("collapse", {"radius": -0.5}, "collapse.radius", "-0.5"),
])
def test_bad_parameters_raise_naming_the_parameter_and_value(scene, node_type, values, name, shown):
    grid, _ = scene
    schema = REGISTRY[node_type].schema
    params = schema.params_class(**values)  # built directly: only the simulator checks it
    with pytest.raises(ParameterError) as err:
        Simulator(grid, [Node(node_type, params)], 0)
    assert isinstance(err.value, ProcAgeError)
    assert name in str(err.value) and shown in str(err.value)


def test_bad_frame_seed_and_state_are_refused(scene):
    grid, _ = scene
    sim = Simulator(grid, default_nodes(), 0)
    with pytest.raises(ParameterError, match="frame = 0"):
        sim.step(State.initial(grid.n), 0)
    with pytest.raises(ParameterError, match="seed = -1"):
        Simulator(grid, default_nodes(), -1)
    with pytest.raises(GeometryError, match=f"expected \\({grid.n},\\) float32"):
        sim.step(State.initial(grid.n + 1), 1)


def _run(grid, wall, seed, frames, start_state=None, start=1):
    nodes = default_nodes(ruin_shield={"p": 0.05, "weak_points": ({"position": (1.0, 0.7, 2.3), "radius": 0.3},)},
                          rain_cast={"direction": (-0.5, 0.1, -1.0)})
    sim = Simulator(grid, nodes, seed, occluders=wall)
    st = sim.initialize(State.initial(grid.n)) if start_state is None else start_state
    out = {}
    for f in range(start, start + frames):
        st = sim.step(st, f)
        out[f] = st
    return out


def test_same_seed_twice_is_bit_identical_and_another_seed_differs(scene):
    grid, wall = scene
    a = _run(grid, wall, 5, 12)
    b = _run(grid, wall, 5, 12)
    c = _run(grid, wall, 6, 12)
    for f in a:
        for k in LAYERS:
            np.testing.assert_array_equal(getattr(a[f], k), getattr(b[f], k))
    assert (a[12].composite >= 1).any(), "the scene should get holes (so the caches are exercised)"
    assert not np.array_equal(a[12].shield, c[12].shield)


def test_a_frame_after_a_restart_equals_the_stepped_one(scene):
    grid, wall = scene
    stepped = _run(grid, wall, 9, 12)
    resumed = _run(grid, wall, 9, 8, start_state=stepped[4].copy(), start=5)  # a fresh simulator from frame 4
    for f in (5, 8, 12):
        np.testing.assert_array_equal(stepped[f].stack(), resumed[f].stack())


def test_restart_equals_stepping_when_the_caches_update_incrementally(monkeypatch):
    """A scene large enough that holes change only a few faces per frame: the shadow map and the destroyed
    faces are updated in place, and a fresh simulator (empty caches) still gives the same frames."""
    from core.simulation.shadow import ShadowMap
    from tests.scenes import block_of_boxes

    grid = GridModel.from_mesh(merge([block_of_boxes(2, 1, size=(3.0, 2.5, 3.0), gap=1.0, cell=CELL),
                                      shed_roof(2.0, 2.0, 3.5, 0.5, CELL)]), CELL)
    calls = []
    real = ShadowMap._update
    monkeypatch.setattr(ShadowMap, "_update", lambda self, a, c: calls.append(len(c)) or real(self, a, c))
    nodes = default_nodes(ruin_shield={"p": 0.02, "weak_points": (
        {"position": (1.0, 1.0, 3.75), "radius": 0.3}, {"position": (0.0, 1.2, 1.5), "radius": 0.3})},
        rain_cast={"direction": (0.35, -0.1, -1.0)})
    sim = Simulator(grid, nodes, 2)
    st = sim.initialize(State.initial(grid.n))
    frames = {}
    for f in range(1, 13):
        st = sim.step(st, f)
        frames[f] = st
    assert len(calls) >= 3 and (frames[12].composite >= 1).sum() > (frames[2].composite >= 1).sum()
    again = Simulator(grid, nodes, 2)
    st = frames[6]
    for f in range(7, 13):
        st = again.step(st, f)
        np.testing.assert_array_equal(st.stack(), frames[f].stack())
