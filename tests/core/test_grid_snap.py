"""The grid's lattice cut snaps vertices near a lattice plane consistently: whatever a triangle's offset from
the planes (down to micrometres and below), no cell of the grid repeats a corner and every cell keeps an
area (a repeated corner later breaks rain casting)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from core.grid import GRID_SCHEMA, WELD_REL, subdivide_grid
from core.mesh import Mesh

CELL = 0.1
OFFSETS = [0.0, 1e-12, 1e-9, 1e-7, -1e-7, 4.7e-6, -4.7e-6, 2e-5, -2e-5, 1e-4]


@settings(deadline=None, max_examples=300)
@given(st.integers(0, 2**31 - 1))
def test_no_cell_repeats_a_corner_at_adversarial_offsets(seed):
    rng = np.random.default_rng(seed)
    p = rng.uniform(0, 1, (3, 3))
    near = rng.random((3, 3)) < 0.7  # most coordinates sit just beside a lattice plane
    p = np.where(near, np.round(p / CELL) * CELL + rng.choice(OFFSETS, (3, 3)), p)
    mesh = Mesh.from_faces(p, [[0, 1, 2]], symbol="wall")
    if mesh.areas()[0] < 1e-6:
        return  # a degenerate triangle is not gridded
    grid = subdivide_grid(mesh, GRID_SCHEMA.make(cell_size=CELL))
    m = grid.mesh
    fp = m.face_points
    nxt = fp[m.next_corner()]
    assert (fp != nxt).all()
    assert (np.linalg.norm(m.points[fp] - m.points[nxt], axis=1) > 1e-9).all()
    assert (m.face_sizes() >= 3).all()
    # the cells cover the triangle, up to the snap of its corners (a weld tolerance along the perimeter)
    perimeter = np.linalg.norm(p - np.roll(p, 1, axis=0), axis=1).sum()
    assert abs(m.areas().sum() - mesh.areas()[0]) <= 2 * WELD_REL * CELL * perimeter + 1e-12
