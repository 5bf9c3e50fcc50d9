"""The straight skeleton where several events coincide (symmetric T and dumbbell lots): a needle slides to its
nearer neighbour and a front of no length is dropped, so hip roofs and deep setbacks on such lots are right."""

import numpy as np
import pytest
from grammar_util import run

from core.grammar.skeleton import straight_skeleton

T_LOT = [0, 0, 12, 0, 12, 3, 8, 3, 8, 9, 4, 9, 4, 3, 0, 3]  # a 12 × 3 bar and a 4 × 6 stem
DUMBBELL = [0, 0, 6, 0, 6, 2, 10, 2, 10, 0, 16, 0, 16, 6, 10, 6, 10, 4, 6, 4, 6, 6, 0, 6]  # a 2 m corridor


def area(ring):
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


@pytest.mark.parametrize("fp, inner", [
    # the bar closes at 1.5 m (its ends and both inner corners at once); the stem's ridge starts at (6, 2)
    (T_LOT, {(10.5, 1.5, 1.5), (6.5, 1.5, 1.5), (1.5, 1.5, 1.5), (5.5, 1.5, 1.5), (6.0, 2.0, 2.0), (6.0, 7.0, 2.0)}),
    # the corridor closes at 1 m at both mouths; each square then closes at its centre
    (DUMBBELL, {(5.0, 3.0, 1.0), (11.0, 3.0, 1.0), (3.0, 3.0, 3.0), (13.0, 3.0, 3.0)}),
])
def test_coinciding_events(fp, inner):
    p = np.array(fp, float).reshape(-1, 2)
    nodes, faces = straight_skeleton(p)
    assert {tuple(np.round(q, 9) + 0.0) for q in nodes[len(p):]} == inner
    # every face lies at its edge's distance, and the faces tile the lot
    d = np.roll(p, -1, axis=0) - p
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    m = np.c_[-d[:, 1], d[:, 0]]
    for i, f in enumerate(faces):
        np.testing.assert_allclose(nodes[f, :2] @ m[i] - m[i] @ p[i], nodes[f, 2], atol=1e-9)
    assert sum(area(nodes[f, :2]) for f in faces) == pytest.approx(area(p), rel=1e-12)
    assert all(area(nodes[f, :2]) > 0 for f in faces)


def test_a_hip_roof_on_the_symmetric_t():
    m = run({"type": "extrude", "footprint": T_LOT, "height": 3, "symbol": "m"},
            {"type": "roof", "input": "m", "kind": "hip", "pitch": 45}).mesh
    pts = m.points[np.unique(m.face_points)]
    high = {tuple(np.round(q, 9) + 0.0) for q in pts[pts[:, 2] > 3 + 1e-9]}
    assert high == {(10.5, 1.5, 4.5), (6.5, 1.5, 4.5), (1.5, 1.5, 4.5), (5.5, 1.5, 4.5), (6.0, 2.0, 5.0),
                    (6.0, 7.0, 5.0)}


def setback_sites(fp, d):
    lot = [{"type": "extrude", "footprint": fp, "height": 3, "symbol": "b"},
           {"type": "group_normal", "input": "b", "direction": [0, 0, 1], "angle": 1, "symbol": "lot"}]
    m = run(*lot, {"type": "setback", "input": "lot", "distance": d, "edges": ["all"], "remainder": "site"}).mesh
    a = m.areas()
    return sorted(np.round(a[m.select("site")], 5).tolist()), float(a[m.select("setback")].sum())


def test_deep_setbacks_of_the_t_and_the_dumbbell():
    # the stem's 0.8 × 5.8 m inset; at the bar's closing time exactly, the stem's 1 × 6 m
    assert setback_sites(T_LOT, 1.6) == ([4.64], pytest.approx(60 - 4.64, rel=1e-9))
    sites, bands = setback_sites(T_LOT, 1.5)
    assert sites == [6.0] and bands == pytest.approx(54.0, abs=1e-4)
    # the dumbbell falls into its two squares' 3 × 3 m insets
    assert setback_sites(DUMBBELL, 1.5) == ([9.0, 9.0], pytest.approx(62.0, rel=1e-9))


def skyline(rng):
    """A random skyline lot: bars of whole-metre heights on a 12 m base (many coinciding events)."""
    k = int(rng.integers(2, 5))
    xs = [0] + sorted(rng.choice(np.arange(1, 12), size=k, replace=False).tolist()) + [12]
    hs = rng.integers(1, 8, size=k + 1).tolist()
    poly = [(0, 0), (12, 0)]
    for j in range(k, -1, -1):
        poly += [(xs[j + 1], hs[j]), (xs[j], hs[j])]
    out = []
    for i in range(len(poly)):  # without repeated and collinear corners
        a, b, c = (np.array(poly[(i + s) % len(poly)], float) for s in (-1, 0, 1))
        if not np.array_equal(a, b) and abs((b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])) > 0:
            out.append(b)
    return np.array(out)


@pytest.mark.parametrize("seed", range(4))
def test_skyline_lots(seed):
    # 15 skylines per seed: before coinciding events were resolved about half of such lots failed or gave
    # faces of negative area
    rng = np.random.default_rng(seed)
    for _ in range(15):
        p = skyline(rng)
        nodes, faces = straight_skeleton(p)
        d = np.roll(p, -1, axis=0) - p
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        m = np.c_[-d[:, 1], d[:, 0]]
        for i, f in enumerate(faces):
            np.testing.assert_allclose(nodes[f, :2] @ m[i] - m[i] @ p[i], nodes[f, 2], atol=1e-9)
            assert area(nodes[f, :2]) > 0
        assert sum(area(nodes[f, :2]) for f in faces) == pytest.approx(area(p), rel=1e-12)


@pytest.mark.parametrize("seed", range(2))
def test_hip_roofs_on_skyline_lots_are_closed_and_volume_exact(seed):
    from grammar_util import signed_volume

    rng = np.random.default_rng(10 + seed)
    for _ in range(8):
        p = skyline(rng)
        m = run({"type": "extrude", "footprint": p.reshape(-1).tolist(), "height": 3, "symbol": "m"},
                {"type": "roof", "input": "m", "kind": "hip", "pitch": 45}).mesh
        w = m.weld(1e-9)
        edges = set(zip(w.face_points.tolist(), w.face_points[w.next_corner()].tolist()))
        assert all((b, a) in edges for a, b in edges)  # closed: every edge is met the other way round
        nodes, faces = straight_skeleton(p)
        roof = 0.0  # the roof over the eaves at 45°: the integral of the skeleton's time over the lot
        for f in faces:
            q = nodes[f]
            for j in range(1, len(f) - 1):  # signed fan triangles: exact for any simple face
                tri = q[[0, j, j + 1]]
                roof += area(tri[:, :2]) * tri[:, 2].mean()
        assert signed_volume(m) == pytest.approx(3 * area(p) + roof, rel=1e-9)
