"""Real buildings from open city models, aged 60 frames with the general scenario: no frame fails, nothing
swings out (every aged vertex but debris stays within the stack's deepest aging depth of the original
surface and of its bounding box), debris lands on the ground, and the aged shell stays proportional to the
grid (at most SHELL_PER_POINT faces per grid point, plus six per debris box) with its faces on shared points (at
most SHELL_POINTS_PER_CORNER points per corner, debris boxes aside)."""

import json
import os

import numpy as np
import pytest

from core.aging.apply import age_model
from core.aging.plan import AgingPlan
from core.presets import preset_path
from core.scenario import open_scenario

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "data", "cityjson")
CELL = 0.2  # the benchmark ages them at 0.1 m; the checks do not depend on the cell size
FRAMES = 90  # late enough for every shared building to have faces fallen (debris)
SHELL_PER_POINT = 8
SHELL_POINTS_PER_CORNER = 0.4  # 0.32-0.34 on the shared buildings (1 when every face had points of its own)
TOL = 1e-6


def _references():
    if not os.path.isdir(DATA):
        return []
    refs = []
    for name in sorted(os.listdir(DATA)):
        if not name.endswith(".json"):
            continue
        path = os.path.join(DATA, name)
        with open(path, encoding="utf-8") as fh:
            objects = json.load(fh)["CityObjects"]
        ids = [k for k, v in objects.items() if v.get("type") == "Building"]
        if len(ids) > 20:  # a district: three of its buildings, each with the others as occluders
            refs += [f"{path}#{ids[i]}" for i in (0, len(ids) // 2, len(ids) - 1)]
        else:
            refs.append(path)
    return refs


REFS = _references()


def _deepest(nodes) -> float:
    """The deepest aging depth of a stack: deepening depths, peeling layer depths and hole thickness."""
    out = 0.0
    for n in nodes:
        if n.type == "deepening":
            out = max(out, n.params.depth)
        elif n.type == "peeling":
            out = max(out, n.params.thickness, *(t.get("depth", 0.0) for t in n.params.layers))
    return out


def _distance_to_surface(mesh, q: np.ndarray) -> np.ndarray:
    """(Q,) float64 distance of the points ``q`` (Q, 3) to the triangulated surface of ``mesh`` (brute force)."""
    tris, _ = mesh.triangulate()
    a, b, c = (mesh.points[tris[:, k]] for k in range(3))
    out = np.empty(len(q))
    for s in range(0, len(q), 512):
        p = q[s:s + 512, None, :]
        ab, ac, ap = b - a, c - a, p - a
        d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
        bp, cp = p - b, p - c
        d3, d4, d5, d6 = (ab * bp).sum(-1), (ac * bp).sum(-1), (ab * cp).sum(-1), (ac * cp).sum(-1)
        va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
        den = va + vb + vc
        v = np.divide(vb, den, out=np.zeros_like(den), where=den != 0)
        w = np.divide(vc, den, out=np.zeros_like(den), where=den != 0)
        inside = (va >= 0) & (vb >= 0) & (vc >= 0) & (den > 0)
        plane = np.linalg.norm(p - (a + v[..., None] * ab + w[..., None] * ac), axis=-1)
        # outside a triangle the nearest point is on one of its edges
        edge = np.full(plane.shape, np.inf)
        for e0, e1 in ((a, b), (b, c), (c, a)):
            d = e1 - e0
            t = np.clip(((p - e0) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-300), 0, 1)
            edge = np.minimum(edge, np.linalg.norm(p - (e0 + t[..., None] * d), axis=-1))
        out[s:s + 512] = np.where(inside, plane, edge).min(axis=1)
    return out


def _within_bounds(run, points: np.ndarray, deepest: float) -> None:
    """The aged points stay in the original bounding box: exactly where the surface did not move, and within
    the deepest aging depth where a sloped face's rim sank (along −normal, partly outward)."""
    lo, hi = run.model.mesh.bounds()
    out = np.maximum(lo - points, points - hi).max()
    assert out <= deepest + TOL, f"the aged building grows {out:.3f} m past its bounding box"


@pytest.fixture(scope="module", params=REFS or [None], ids=lambda r: os.path.basename(str(r)))
def aged(request):
    if request.param is None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"the shared CityJSON buildings are missing at {DATA}")
        pytest.skip("shared CityJSON data not present")
    run = open_scenario(preset_path("scenarios", "general_degradation"), building=request.param, cell_size=CELL)
    state = run.state(FRAMES)
    plan = AgingPlan(run.model, run.grid)
    out = age_model(run.model, run.grid, state, list(run.pipeline.nodes), frame=FRAMES, seed=run.seed, plan=plan,
                    shell=64)
    return run, state, out


def test_real_building_ages_and_nothing_swings_out(aged):
    run, state, out = aged
    assert (state.composite >= 1).any() and state.composite.mean() > 0.01  # it really aged
    mesh = out.mesh
    used = np.unique(mesh.face_points)
    deepest = _deepest(run.pipeline.nodes)
    assert 0 < deepest < 1
    dist = _distance_to_surface(run.model.mesh, mesh.points[used])
    assert dist.max() <= deepest + TOL, f"a vertex stands {dist.max():.3f} m off the surface (deepest {deepest})"
    _within_bounds(run, mesh.points[used], deepest)


def test_debris_lands_on_the_ground_within_the_footprint(aged):
    run, _, out = aged
    debris = out.debris
    assert debris.n_faces > 0
    lo, hi = run.model.mesh.bounds()
    boxes = debris.points.reshape(-1, 8, 3)
    assert (boxes[:, :, 2].min(axis=1) >= lo[2] - TOL).all()
    centre = boxes.mean(axis=1)
    assert (centre[:, :2] >= lo[:2] - 0.5).all() and (centre[:, :2] <= hi[:2] + 0.5).all()


def test_aged_shell_is_proportional_to_the_grid(aged):
    run, _, out = aged
    shell = out.shell
    assert shell.mesh.n_faces <= SHELL_PER_POINT * run.grid.n + 6 * shell.boxes
    points, corners = shell.mesh.n_points - 8 * shell.boxes, len(shell.mesh.face_points) - 24 * shell.boxes
    assert points <= SHELL_POINTS_PER_CORNER * corners
    assert shell.hidden.any() and not shell.hidden.all()  # frame 60 hides what fell, shows the rest


SCENARIOS = ("general_degradation", "humidity_unprotected", "humidity_wall", "roof_beams", "roof_no_beams")


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_shipped_scenario_runs_on_every_shared_building(scenario):
    if not REFS:
        pytest.skip("shared CityJSON data not present")
    for ref in REFS:
        run = open_scenario(preset_path("scenarios", scenario), building=ref, cell_size=0.5)
        state = run.state(3)
        assert run.grid.n > 0 and np.isfinite(state.stack()).all(), ref
        gridded = set(run.grid.symbols[i] for i in np.unique(run.grid.symbol))
        assert "wall" in gridded and gridded & {"roof", "flat_roof"}, (ref, gridded)


HAND_MADE = """# an L-shaped house: concave flat roof, non-planar quad, sliver, duplicated vertex
v 0 0 0\nv 6 0 0\nv 6 3 0\nv 3 3 0\nv 3 6 0\nv 0 6 0
v 0 0 3\nv 6 0 3\nv 6 3 3.2\nv 3 3 3\nv 3 6 3\nv 0 6 3
v 6 0 3
f 1 6 5 4 3 2
f 7 8 9 10 11 12
f 1 2 8 7
f 2 3 9 13
f 3 4 10 9
f 4 5 11 10
f 5 6 12 11
f 6 1 7 12
f 8 13 9
"""


def test_a_hand_made_mesh_with_messy_faces_ages_without_a_failing_frame(tmp_path):
    path = tmp_path / "messy.obj"
    path.write_text(HAND_MADE)
    run = open_scenario(preset_path("scenarios", "general_degradation"), building=str(path), cell_size=CELL)
    assert {"wall", "flat_roof", "ground"} <= set(run.grid.symbols)
    plan = AgingPlan(run.model, run.grid)
    for frame in (1, 30, 60):
        state = run.state(frame)
        out = age_model(run.model, run.grid, state, list(run.pipeline.nodes), frame=frame, seed=run.seed,
                        plan=plan, shell=64)
        used = np.unique(out.mesh.face_points)
        _within_bounds(run, out.mesh.points[used], _deepest(run.pipeline.nodes))
        dist = _distance_to_surface(run.model.mesh, out.mesh.points[used])
        assert dist.max() <= _deepest(run.pipeline.nodes) + TOL
