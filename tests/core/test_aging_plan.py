"""The aging plan and the shell (core.aging.plan, core.aging.shell): work kept between frames never changes
a result, the per-frame path does no state-independent work twice, and the shell shows exactly the aged
mesh and its debris."""

import numpy as np
import pytest
from test_aging import house, node, quad_grid, state_from, with_inserts

from core.aging import AgingPlan, age_model
from core.aging.apply import _dropper, _placed
from core.aging.context import AgingContext
from core.aging.debris import debris_chunks
from core.errors import GeometryError
from core.grammar.model import ProceduralModel
from core.grid import GridModel
from core.mesh import merge
from core.schema import REGISTRY
from core.simulation.state import State


def tiled_house():
    """The 4 × 4 box house of test_aging with a tile on every roof quad and a window slot on one wall."""
    m = house()
    roof = np.flatnonzero(m.select("roof"))
    model = with_inserts(m, roof, "tile", "tile", depth=0.05)
    return model


def all_nodes(resolution=0.5):
    return [node("deepening", input=["roof", "tile"], depth=0.2, antialias_iterations=2),
            node("peeling", input="wall", resolution=resolution),
            node("no_insert", input="tile", mode="any", threshold=0.95),
            node("debris", density=30.0)]


def random_states(grid, n, seed=0):
    """States with damaged patches on the roof and on the south wall that grow from frame to frame (holes
    open and spread), noise elsewhere."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        s = State.initial(grid.n)
        r = 0.6 + 0.35 * i
        hurt = np.zeros(grid.n, bool)
        for centre in ((1.5, 2.0, 3.0), (2.0, 0.0, 1.5)):
            hurt |= np.linalg.norm(grid.points - centre, axis=1) <= r
        s.composite = np.where(hurt, 1.0, rng.uniform(0.0, 0.8, grid.n)).astype(np.float32)
        out.append(s)
    return out


def same(a, b):
    """Two AgedModels are equal array for array."""
    for x, y in ((a.mesh, b.mesh), (a.debris, b.debris)):
        for k in ("points", "face_offsets", "face_points", "symbol", "facade"):
            np.testing.assert_array_equal(getattr(x, k), getattr(y, k), err_msg=k)
        assert x.symbols == y.symbols and set(x.attrs) == set(y.attrs)
        for k in x.attrs:
            np.testing.assert_array_equal(x.attrs[k], y.attrs[k], err_msg=k)
    np.testing.assert_array_equal(a.kept, b.kept)
    np.testing.assert_array_equal(a.grid_index, b.grid_index)
    np.testing.assert_array_equal(a.debris_grid_index, b.debris_grid_index)
    assert a.stats == b.stats


@pytest.fixture(scope="module")
def scene():
    model = tiled_house()
    grid = GridModel.from_mesh(model.mesh, 0.25)
    return model, grid, random_states(grid, 6)


def test_a_plan_kept_across_frames_in_any_order_gives_what_a_fresh_one_gives(scene):
    model, grid, states = scene
    nodes = all_nodes()
    plan = AgingPlan(model, grid)
    for f in (3, 0, 5, 1, 4, 2, 3):  # out of order, one frame twice
        kept = age_model(model, grid, states[f], nodes, frame=f, seed=4, plan=plan)
        fresh = age_model(model, grid, states[f], nodes, frame=f, seed=4)
        same(kept, fresh)
    assert any(age_model(model, grid, s, nodes, plan=plan).stats["faces_removed"] for s in states)


def test_after_the_first_frame_nothing_state_independent_is_computed_again(scene):
    model, grid, states = scene
    plan = AgingPlan(model, grid)
    age_model(model, grid, states[0], all_nodes(), plan=plan, shell=0)
    misses = plan.misses
    for s in states[1:]:
        age_model(model, grid, s, all_nodes(), plan=plan, shell=8192)
    assert plan.misses == misses + 1  # only the shell with more debris boxes is new
    assert plan.hits > 0


def test_inputs_an_earlier_node_changed_are_recomputed_and_the_result_stays_right(scene):
    model, grid, states = scene
    # deepening "*" after peeling ages the peeled faces and walls: its input depends on the state
    nodes = [node("peeling", input="wall"), node("deepening", input="*", depth=0.1), node("debris")]
    plan = AgingPlan(model, grid)
    before = None
    for f in (1, 4, 2):
        same(age_model(model, grid, states[f], nodes, plan=plan), age_model(model, grid, states[f], nodes))
        if before is not None:
            assert plan.misses > before
        before = plan.misses


def test_a_plan_of_another_model_or_grid_is_refused(scene):
    model, grid, states = scene
    other = GridModel.from_mesh(model.mesh, 0.5)
    plan = AgingPlan(model, other)
    with pytest.raises(GeometryError, match="plan"):
        age_model(model, grid, states[0], all_nodes(), plan=plan)


def test_kept_results_are_read_only(scene):
    model, grid, states = scene
    plan = AgingPlan(model, grid)
    age_model(model, grid, states[2], all_nodes(), plan=plan)
    blocks = plan.asset_blocks()
    assert blocks and not blocks[0].world.flags.writeable
    with pytest.raises(ValueError):
        blocks[0].world[0, 0, 0] = 1.0


@pytest.mark.parametrize("boxes", [0, 3, 64])
def test_the_shell_shows_the_aged_mesh_and_its_debris_face_for_face(scene, boxes):
    model, grid, states = scene
    plan = AgingPlan(model, grid)
    keys = set()
    for f, s in enumerate(states):
        aged = age_model(model, grid, s, all_nodes(), frame=f, seed=2, plan=plan, shell=boxes)
        shell = aged.shell
        chunks = aged.debris.n_faces // 6
        assert shell.boxes >= max(boxes, chunks)
        if chunks > boxes:  # grown to a power of two
            assert shell.boxes & (shell.boxes - 1) == 0
        want = merge([aged.mesh, aged.debris])
        m = shell.mesh
        shown = ~shell.hidden
        assert len(shell.hidden) == m.n_faces and m.n_faces == shown.sum() + (~shown).sum()
        np.testing.assert_array_equal(m.face_sizes()[shown], want.face_sizes())
        corners = np.repeat(shown, m.face_sizes())
        # the same corners; the shell's are not merged, so they may differ by rounding within the weld tolerance
        np.testing.assert_allclose(m.points[m.face_points[corners]], want.points[want.face_points], rtol=0,
                                   atol=1e-9)
        assert [m.symbols[i] for i in m.symbol[shown]] == [want.symbols[i] for i in want.symbol]
        for k in ("instance", "layer", "part", "floor"):
            if k in want.attrs:
                np.testing.assert_array_equal(m.attrs[k][shown], want.attrs[k], err_msg=k)
        grid_of = np.concatenate([aged.grid_index, aged.debris_grid_index])
        np.testing.assert_array_equal(shell.grid_index[m.face_points[corners]], grid_of[want.face_points])
        keys.add((shell.key, m.n_faces, m.n_points))
    most = max(age_model(model, grid, s, all_nodes(), seed=2).debris.n_faces // 6 for s in states)
    if boxes >= most:  # one topology for every frame
        assert len(keys) == 1


def test_the_shell_keeps_its_topology_while_faces_fall(scene):
    model, grid, states = scene
    plan = AgingPlan(model, grid)
    shells = [age_model(model, grid, s, all_nodes(), plan=plan, shell=8192).shell for s in states]
    assert len({s.key for s in shells}) == 1
    assert len({s.mesh.n_points for s in shells}) == 1
    np.testing.assert_array_equal(shells[0].mesh.face_points, shells[-1].mesh.face_points)
    assert (~shells[-1].hidden).sum() != (~shells[0].hidden).sum()  # other faces shown, none added


def test_the_shell_puts_side_walls_on_the_points_of_the_faces_they_join():
    """A peeled wall of 6 x 2 quads: one potential side wall per edge, standing on the corners of the two faces it
    joins (or on the selection's border, on the surface), so the shell has one point per corner and per border point,
    whatever the frame; its faces shown are still the aged mesh's, corner for corner."""
    w = quad_grid(6, 2, (0, 0, 0), (1, 0, 0), (0, 0, 1), "wall")
    g = GridModel.from_mesh(w, 1.0)
    model = ProceduralModel(w)
    nodes = [node("peeling", input="wall")]
    plan = AgingPlan(model, g)
    keys = set()
    for c in ([0.0] * 7, [0.1, 0.1, 0.5, 0.5, 0.8, 1.0, 1.0], [1.0] * 7):
        s = state_from(g, lambda p, c=c: np.asarray(c)[np.round(p[:, 0]).astype(int)])
        aged = age_model(model, g, s, nodes, plan=plan, shell=0)
        m, shown = aged.shell.mesh, ~aged.shell.hidden
        assert m.n_faces == 12 + 16 + 16  # the faces, a wall per inner edge (6 + 5 x 2) and per border edge (16)
        assert m.n_points == 48 + 16  # a point per corner and per point of the border (7 x 3 lattice: 16)
        assert len(np.unique(m.face_points)) == m.n_points
        want = aged.mesh
        np.testing.assert_array_equal(m.face_sizes()[shown], want.face_sizes())
        corners = np.repeat(shown, m.face_sizes())
        np.testing.assert_allclose(m.points[m.face_points[corners]], want.points[want.face_points], rtol=0, atol=1e-12)
        keys.add(aged.shell.key)
    assert len(keys) == 1
    # the wall of an edge is one face whichever side is deeper: it turns to face the deeper side
    step = {}
    for c in ([0.1, 0.1, 0.3, 0.5, 0.5, 0.5, 0.5], [0.5, 0.5, 0.3, 0.1, 0.1, 0.1, 0.1]):  # a step at x = 2
        s = state_from(g, lambda p, c=c: np.asarray(c)[np.round(p[:, 0]).astype(int)])
        shell = age_model(model, g, s, nodes, plan=plan, shell=0).shell
        m = shell.mesh
        x = m.normals()[:, 0]
        at = np.flatnonzero(~shell.hidden & np.isclose(m.centroids()[:, 0], 2.0) & np.isclose(np.abs(x), 1))
        step[c[0]] = (at, x[at])
    np.testing.assert_array_equal(step[0.1][0], step[0.5][0])
    assert len(step[0.1][0]) == 2 and np.allclose(step[0.1][1], 1.0) and np.allclose(step[0.5][1], -1.0)


def test_the_mesh_is_built_when_asked_and_equals_the_eager_one(scene):
    model, grid, states = scene
    lazy = age_model(model, grid, states[4], all_nodes(), plan=AgingPlan(model, grid), shell=0)
    same(lazy, age_model(model, grid, states[4], all_nodes()))


def test_grid_index_is_the_grid_point_of_where_each_point_was_before_aging():
    m = quad_grid(6, 4, (0, 0, 0), (0.5, 0, 0), (0, 0.5, 0.3), "roof")
    g = GridModel.from_mesh(m, 0.5)
    nodes = [node("deepening", input="roof", depth=0.4, antialias_iterations=0)]
    calm = age_model(ProceduralModel(m), g, State.initial(g.n), nodes)
    np.testing.assert_array_equal(calm.grid_index, AgingPlan(ProceduralModel(m), g).nearest(calm.mesh.points))
    sunk = age_model(ProceduralModel(m), g, state_from(g, lambda p: np.full(len(p), 0.9)), nodes)
    assert not np.allclose(sunk.mesh.points, calm.mesh.points)  # moved by 0.36 m along -normal
    np.testing.assert_array_equal(sunk.grid_index, calm.grid_index)


def test_debris_lands_where_a_cast_onto_the_whole_aged_mesh_lands(scene):
    model, grid, states = scene
    nodes = all_nodes()
    for s in states[2:]:
        plan = AgingPlan(model, grid)
        ctx = AgingContext.start(model, grid, s.composite, plan=plan)
        for i, n in enumerate(nodes[:-1]):
            ctx.node_index = i
            REGISTRY[n.type].run(ctx, n.params)
        aged = age_model(model, grid, s, nodes[:-1])  # the same frame, realized
        fallen = ctx.collapsed_mesh()
        assert fallen.n_faces
        lo = min(aged.mesh.points[:, 2].min(), model.mesh.points[:, 2].min())
        params = nodes[-1].params
        drop, lowest = _dropper(ctx, aged.mesh, None, _placed(ctx))
        assert lowest == aged.mesh.points[:, 2].min()
        fast, _ = debris_chunks(fallen, None, lo, params, 7, drop)
        full, _ = debris_chunks(fallen, aged.mesh, lo, params, 7)
        assert fast.n_faces > 0
        np.testing.assert_array_equal(fast.points, full.points)
        landed = full.points.reshape(-1, 8, 3)[:, :, 2].min(axis=1)
        assert (landed > lo + 1e-6).any()  # some chunks land on the surface, not only on the ground


def test_the_plan_leaves_the_model_writable(scene):
    model, grid, states = scene
    age_model(model, grid, states[3], all_nodes(), plan=AgingPlan(model, grid), shell=0)
    assert model.mesh.points.flags.writeable
    assert all(a.points.flags.writeable and a.face_points.flags.writeable for a in model.assets.values())
