"""The footprint self-intersection check tests only candidate edge pairs: the same answers as the test of
every pair, and a footprint of 50 000 corners is checked with little memory."""

import tracemalloc

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from core.grammar.mass import _self_intersects
from core.grammar.model import ProceduralModel
from core.mesh import Mesh
from core.schema import get_node_type


def _brute(p: np.ndarray) -> bool:
    n = len(p)
    a, b = p, np.roll(p, -1, axis=0)

    def orient(o, u, w):
        return (u[0] - o[0]) * (w[1] - o[1]) - (u[1] - o[1]) * (w[0] - o[0])

    def on(o, u, w, d):
        return abs(d) <= 1e-12 * max(1.0, float(np.abs(p).max())) ** 2 and min(o[0], u[0]) - 1e-12 <= w[0] <= \
            max(o[0], u[0]) + 1e-12 and min(o[1], u[1]) - 1e-12 <= w[1] <= max(o[1], u[1]) + 1e-12

    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            d1, d2 = orient(a[i], b[i], a[j]), orient(a[i], b[i], b[j])
            d3, d4 = orient(a[j], b[j], a[i]), orient(a[j], b[j], b[i])
            if (d1 * d2 < 0 and d3 * d4 < 0) or on(a[i], b[i], a[j], d1) or on(a[i], b[i], b[j], d2) or \
                    on(a[j], b[j], a[i], d3) or on(a[j], b[j], b[i], d4):
                return True
    return False


@settings(deadline=None, max_examples=150)
@given(st.integers(4, 40), st.integers(0, 2**31), st.booleans())
def test_candidate_pairs_give_the_same_answer_as_every_pair(n, seed, star):
    rng = np.random.default_rng(seed)
    if star:  # simple: corners by angle; sometimes one corner pulled across to make it cross
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        r = rng.uniform(1, 5, n)
        p = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
        if rng.random() < 0.5:
            p[rng.integers(n)] *= -1.5
    else:  # random corners: mostly self-intersecting
        p = rng.uniform(-5, 5, (n, 2))
    p = np.round(p, 1 if rng.random() < 0.3 else 9)  # rounded corners make touching cases
    assert _self_intersects(p) == _brute(p)


def test_a_footprint_of_50000_corners_extrudes_with_little_memory():
    n = 50_000
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = 20 + np.sin(ang * 37)
    p = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
    tracemalloc.start()
    assert not _self_intersects(p)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 200e6  # every pair would be 1.25 × 10⁹ of them
    schema = get_node_type("extrude").schema
    params = schema.make(footprint=p.reshape(-1).tolist(), height=3.0)
    model = get_node_type("extrude").run(ProceduralModel(Mesh.empty()), params, None)
    assert model.mesh.n_faces == n + 2


def test_a_dense_zigzag_footprint_is_checked_in_blocks_of_bounded_memory():
    n = 20_000  # spokes 0.5 m long, 6 mm apart: each edge's box overlaps some 160 others
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = 10 + 0.5 * (np.arange(n) % 2)
    p = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
    tracemalloc.start()
    assert not _self_intersects(p)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 150e6  # the candidate pairs at once were 1.4 GB at 50 000 corners
    q = p.copy()
    q[n // 2] = q[n // 2 + 2] * 1.001  # a spoke pulled across its neighbour
    assert _self_intersects(q)
