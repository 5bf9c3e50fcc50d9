"""The grid model: subdivide_grid (thesis 5.3.1), welding, T-junction repair, the point budget."""

import re

import numpy as np
import pytest

from core.clip import split_faces
from core.errors import BudgetError, GeometryError, ProblemList
from core.grid import (
    GRID_SCHEMA,
    GridModel,
    cut_families,
    estimate_points,
    fitting_cell_size,
    subdivide_grid,
)
from core.grid.convex import split_convex
from core.mesh import Mesh
from core.schema import get_node_type

# ---------------------------------------------------------------------------------------------- fixtures


def named(points, faces, names):
    """A mesh whose faces carry the given symbol names and one facade id each."""
    m = Mesh.from_faces(np.asarray(points, float), faces)
    m.symbols = list(dict.fromkeys(names))
    m.symbol = np.array([m.symbols.index(s) for s in names], np.int32)
    m.facade = np.arange(len(faces), dtype=np.int64)
    return m


def box(lo=(0, 0, 0), hi=(10, 10, 10)):
    """A closed box, outward faces: bottom, top, front (-y), right (+x), back (+y), left (-x)."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    p = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0), (x0, y0, z1), (x1, y0, z1), (x1, y1, z1),
         (x0, y1, z1)]
    faces = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
    return named(p, faces, ["floor", "roof", "wall", "wall", "wall", "wall"])


def gable_house(w=10.0, d=10.0, h=10.0, r=5.0, origin=(0.0, 0.0, 0.0)):
    """A closed box with a gable roof (ridge along Y), built directly: floor, 4 walls, 2 gables, 2 roofs."""
    p = np.array([(0, 0, 0), (w, 0, 0), (w, d, 0), (0, d, 0), (0, 0, h), (w, 0, h), (w, d, h), (0, d, h),
                  (w / 2, 0, h + r), (w / 2, d, h + r)], float) + np.asarray(origin, float)
    faces = [[0, 3, 2, 1], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7], [4, 5, 8], [6, 7, 9],
             [5, 6, 9, 8], [7, 4, 8, 9]]
    return named(p, faces, ["floor", "wall", "wall", "wall", "wall", "gable", "gable", "roof", "roof"])


def rotated(m, deg, about=(0.0, 0.0, 0.0)):
    a = np.radians(deg)
    rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    out = m.copy()
    out.points = (m.points - about) @ rot.T + about
    return out


def grid_of(mesh, cell, **kw):
    return subdivide_grid(mesh, GRID_SCHEMA.make(cell_size=cell, **kw))


# ---------------------------------------------------------------------------------------------- checks


def components(g):
    """Number of connected components of the grid graph (label propagation over the CSR arrays)."""
    lab = np.arange(g.n)
    src = np.repeat(np.arange(g.n), np.diff(g.indptr))
    while True:
        new = lab.copy()
        np.minimum.at(new, src, lab[g.indices])
        new = new[new]
        if np.array_equal(new, lab):
            return len(np.unique(lab))
        lab = new


def edge_uses(mesh):
    """How many faces use each undirected edge of ``mesh``."""
    a = mesh.face_points
    b = a[mesh.next_corner()]
    _, cnt = np.unique(np.minimum(a, b) * mesh.n_points + np.maximum(a, b), return_counts=True)
    return cnt


def point_triangle_distance(p, a, b, c):
    """Distance from each point (P, 3) to each triangle (T, 3) → (P, T); closest point by regions."""
    p = p[:, None, :]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    bp = p - b
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    cp = p - c
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v = vb / denom
        w = vc / denom
        q = a + v[..., None] * ab + w[..., None] * ac  # interior
        # edges and vertices
        t_ab = np.clip(d1 / (d1 - d3), 0, 1)
        t_ac = np.clip(d2 / (d2 - d6), 0, 1)
        t_bc = np.clip((d4 - d3) / ((d4 - d3) + (d5 - d6)), 0, 1)
    cand = [q, a + np.nan_to_num(t_ab)[..., None] * ab, a + np.nan_to_num(t_ac)[..., None] * ac,
            b + np.nan_to_num(t_bc)[..., None] * (c - b)]
    inside = (va >= 0) & (vb >= 0) & (vc >= 0) & (denom > 0)
    dist = [np.where(inside, np.linalg.norm(p - cand[0], axis=-1), np.inf)]
    dist += [np.linalg.norm(p - q_, axis=-1) for q_ in cand[1:]]
    return np.min(dist, axis=0)


def distance_to_mesh(points, mesh):
    tris, _ = mesh.triangulate()
    p = mesh.points
    return point_triangle_distance(points, p[tris[:, 0]], p[tris[:, 1]], p[tris[:, 2]]).min(axis=1)


def on_lattice(v, cell, tol=1e-7):
    return np.abs(v / cell - np.round(v / cell)) < tol


CASES = {
    "box": (lambda: box(), 0.5),
    "box_offset": (lambda: box((0.013, -0.021, 0.007), (3.33, 2.71, 2.05)), 0.1),
    "gable_45": (lambda: gable_house(), 0.5),
    "gable_offset": (lambda: gable_house(7.3, 5.1, 3.05, 2.2, origin=(0.031, 0.052, 0.0)), 0.1),
    "gable_rotated": (lambda: rotated(gable_house(7.3, 5.1, 3.05, 2.2), 23.0, (1.0, 2.0, 0.0)), 0.1),
}


# ---------------------------------------------------------------------------------------------- tests


@pytest.mark.parametrize("case", sorted(CASES))
def test_points_lie_on_the_source_surface(case):
    make, cell = CASES[case]
    m = make()
    g = grid_of(m, cell)
    assert distance_to_mesh(g.points, m).max() < 1e-9
    # and the cells cover the surface exactly: same total area
    assert g.mesh.areas().sum() == pytest.approx(m.areas().sum(), rel=1e-12)


@pytest.mark.parametrize("case", sorted(CASES))
def test_closed_building_is_one_conforming_component(case):
    make, cell = CASES[case]
    g = grid_of(make(), cell)
    assert components(g) == 1
    # closed and conforming: every edge of the grid mesh is shared by exactly two cells (no T-junction)
    assert set(edge_uses(g.mesh).tolist()) == {2}
    assert len(g.indptr) == g.n + 1 and g.indptr[-1] == len(g.indices)
    # the graph is symmetric and has no self loops
    src = np.repeat(np.arange(g.n), np.diff(g.indptr))
    assert not np.any(src == g.indices)
    fwd = set(zip(src.tolist(), g.indices.tolist()))
    assert all((b, a) in fwd for a, b in fwd)


def test_gable_rake_gets_the_wall_cuts_without_t_junctions():
    # a non-45° roof: the gable's Z cuts meet its rake edge where the roof (not Z-cut) has no corner
    m = gable_house(6.0, 4.0, 3.0, 1.7)
    g = grid_of(m, 0.1)
    assert set(edge_uses(g.mesh).tolist()) == {2}
    rake = (np.abs(g.points[:, 1]) < 1e-9) & (g.points[:, 2] > 3.0 + 1e-9)
    rake &= np.isclose(g.points[:, 2], 3.0 + 1.7 * (1 - np.abs(g.points[:, 0] - 3.0) / 3.0), atol=1e-9)
    z_cuts = rake & on_lattice(g.points[:, 2], 0.1) & ~on_lattice(g.points[:, 0], 0.1)
    assert z_cuts.sum() > 10
    roof = g.symbols.index("roof")
    cells_of_roof = g.mesh.symbol == roof
    used_by_roof = np.zeros(g.n, bool)
    used_by_roof[g.mesh.face_points[np.repeat(cells_of_roof, g.mesh.face_sizes())]] = True
    assert used_by_roof[z_cuts].all()  # the roof cells along the rake include the wall's cut points


def test_cells_lie_in_one_lattice_cell_and_edges_are_short():
    cell = 0.1
    m = box((0.013, -0.021, 0.007), (3.33, 2.71, 2.05))
    g = grid_of(m, cell)
    cf = g.mesh.corner_face()
    pts = g.mesh.points[g.mesh.face_points]
    lo = np.full((g.mesh.n_faces, 3), np.inf)
    hi = np.full((g.mesh.n_faces, 3), -np.inf)
    np.minimum.at(lo, cf, pts)
    np.maximum.at(hi, cf, pts)
    eps = 1e-9
    assert np.array_equal(np.floor((lo + eps) / cell), np.floor((hi - eps) / cell))
    src = np.repeat(np.arange(g.n), np.diff(g.indptr))
    length = np.linalg.norm(g.points[src] - g.points[g.indices], axis=1)
    assert length.max() <= cell + 1e-9  # axis-aligned walls: every edge runs along a lattice line
    d = np.abs(g.points[src] - g.points[g.indices])
    assert np.all((d < 1e-9).sum(axis=1) >= 2)  # ... and is parallel to one axis


def test_spacing_on_sloped_and_oblique_faces():
    cell = 0.1
    m = rotated(gable_house(7.3, 5.1, 3.05, 2.2), 23.0, (1.0, 2.0, 0.0))
    g = grid_of(m, cell)
    src = np.repeat(np.arange(g.n), np.diff(g.indptr))
    length = np.linalg.norm(g.points[src] - g.points[g.indices], axis=1)
    gm = g.mesh
    a = gm.points[gm.face_points]
    b = gm.points[gm.face_points[gm.next_corner()]]
    wall_edge = np.repeat(gm.symbol == gm.symbols.index("wall"), gm.face_sizes())
    # an oblique wall is cut by the family most nearly across it: strips at most cell / cos(45°) wide
    assert np.linalg.norm(a - b, axis=1)[wall_edge].max() <= cell * np.sqrt(2) + 1e-9
    # a roof of slope s: cells c × c in plan, so at most c * sqrt(2 + tan²) along the grid edges
    slope = np.arctan2(2.2, 7.3 / 2)
    assert length.max() <= cell * np.sqrt(1 + 1 / np.cos(slope) ** 2) + 1e-9


def test_point_count_matches_area_on_flat_walls():
    cell = 0.1
    for m in (box(), box((0.013, -0.021, 0.007), (10.03, 8.07, 6.04))):
        g = grid_of(m, cell)
        expected = m.areas().sum() / cell ** 2
        assert abs(g.n - expected) <= 0.05 * expected
    wall = named([(0.03, 0, 0.05), (12.03, 0, 0.05), (12.03, 0, 8.05), (0.03, 0, 8.05)], [[0, 1, 2, 3]], ["wall"])
    g = grid_of(wall, 0.05)
    assert abs(g.n - 96.0 / 0.05 ** 2) <= 0.05 * 96.0 / 0.05 ** 2
    # a lattice-aligned wall is exactly its lattice nodes
    aligned = named([(0, 0, 0), (3, 0, 0), (3, 0, 2), (0, 0, 2)], [[0, 1, 2, 3]], ["wall"])
    assert grid_of(aligned, 0.1).n == 31 * 21


def test_vertical_cuts_only_on_vertical_faces():
    cell = 0.1
    m = gable_house(6.0, 4.0, 3.0, 1.7, origin=(0.03, 0.04, 0.0))
    g = grid_of(m, cell)
    gm = g.mesh
    roof_cell = np.isin(gm.symbol, [gm.symbols.index("roof"), gm.symbols.index("floor")])
    roof_corner = np.repeat(roof_cell, gm.face_sizes())
    only_flat = np.ones(g.n, bool)  # points whose cells are all roof or floor cells
    only_flat[gm.face_points[~roof_corner]] = False
    on_source_edge = np.zeros(g.n, bool)
    a = m.points[m.face_points]
    b = m.points[m.face_points[m.next_corner()]]
    for p, q in zip(a, b):  # a handful of source edges
        d = q - p
        t = np.clip((g.points - p) @ d / (d @ d), 0, 1)
        on_source_edge |= np.linalg.norm(g.points - (p + t[:, None] * d), axis=1) < 1e-9
    inner = only_flat & ~on_source_edge
    assert inner.sum() > 1000
    # inside a roof or floor every point is a crossing of an X and a Y lattice line: no Z cut there
    assert on_lattice(g.points[inner, 0], cell).all() and on_lattice(g.points[inner, 1], cell).all()
    # while inside the walls there are points on the Z lattice off the X lattice... (the Z cuts)
    wall_pts = np.zeros(g.n, bool)
    wall_pts[gm.face_points[np.repeat(gm.symbol == gm.symbols.index("wall"), gm.face_sizes())]] = True
    assert on_lattice(g.points[wall_pts & ~on_source_edge, 2], cell).all()
    assert cut_families(np.array([[0.0, -1.0, 0.0], [0.6, 0.0, 0.8], [0.0, 0.0, 1.0]])).tolist() == [
        [True, False, True], [True, True, False], [True, True, False]]


def test_facades_are_welded_into_one_row_at_a_corner():
    cell = 0.1
    m = box((0.0, 0.0, 0.0), (2.0, 3.0, 2.55))
    # unweld the input: every face gets its own copies of its corners, slightly perturbed
    rng = np.random.default_rng(5)
    sep = Mesh(m.points[m.face_points] + rng.normal(scale=1e-12, size=(len(m.face_points), 3)), m.face_offsets,
               np.arange(len(m.face_points)), m.symbol, m.symbols, m.facade)
    for mesh in (m, sep):
        g = grid_of(mesh, cell)
        corner = (np.abs(g.points[:, 0]) < 1e-6) & (np.abs(g.points[:, 1]) < 1e-6)
        z = np.sort(g.points[corner, 2])
        # one point per lattice height plus the top corner: 0, 0.1, ..., 2.5, 2.55
        assert np.allclose(z, np.r_[np.arange(26) * 0.1, 2.55], atol=1e-9)
        assert components(g) == 1
        assert set(edge_uses(g.mesh).tolist()) == {2}
        # each corner point has neighbours on both walls
        i = np.flatnonzero(corner & (np.abs(g.points[:, 2] - 1.0) < 1e-9))[0]
        nb = g.points[g.indices[g.indptr[i]:g.indptr[i + 1]]]
        assert (nb[:, 0] > 1e-6).any() and (nb[:, 1] > 1e-6).any()


def test_cut_points_of_a_shared_edge_are_bit_identical():
    rng = np.random.default_rng(2)
    for _ in range(200):
        p = rng.random((4, 3)) * 10
        m = Mesh.from_faces(p, [[0, 1, 2], [1, 0, 3]])  # the edge 0-1 walked both ways
        c = min(p[0, 0], p[1, 0]) + abs(p[1, 0] - p[0, 0]) * rng.random()
        pieces, _, _ = split_faces(m, np.array([0, 1]), np.array([1.0, 0, 0]), np.array([0, 1, 2]), np.array([c, c]))
        d = p[1] - p[0]
        off = np.linalg.norm(np.cross(pieces.points - p[0], d), axis=1) / np.linalg.norm(d)
        on = pieces.points[(off < 1e-9) & (np.abs(pieces.points[:, 0] - c) < 1e-9)]
        assert len(on) == 4 and len(np.unique(on, axis=0)) == 1  # two pieces per face, one point


def test_oblique_wall_and_l_shaped_ngon():
    cell = 0.1
    # a free-standing wall at 30° to the X axis (open mesh)
    wall = rotated(named([(0, 0, 0), (5, 0, 0), (5, 0, 3), (0, 0, 3)], [[0, 1, 2, 3]], ["wall"]), 30.0)
    g = grid_of(wall, cell)
    assert distance_to_mesh(g.points, wall).max() < 1e-9
    assert components(g) == 1
    assert g.mesh.areas().sum() == pytest.approx(15.0)
    assert np.allclose(np.abs(g.normals @ np.array([-0.5, np.sqrt(3) / 2, 0])), 1.0, atol=1e-6)
    assert abs(g.n - 15.0 * np.cos(np.radians(30)) / cell ** 2) < 0.1 * 1500
    # L-shaped n-gons (non-convex), lying flat and standing up
    ell = np.array([(0, 0, 0), (4, 0, 0), (4, 1.5, 0), (1.5, 1.5, 0), (1.5, 3, 0), (0, 3, 0)]) + 0.013
    for pts in (ell, ell[:, [0, 2, 1]][::-1]):
        m = named(pts, [[0, 1, 2, 3, 4, 5]], ["floor"])
        g = grid_of(m, cell)
        assert distance_to_mesh(g.points, m).max() < 1e-9
        assert g.mesh.areas().sum() == pytest.approx(8.25)
        assert components(g) == 1
        src = np.repeat(np.arange(g.n), np.diff(g.indptr))
        assert np.linalg.norm(g.points[src] - g.points[g.indices], axis=1).max() <= cell + 1e-9
        assert g.n < 1.25 * 8.25 / cell ** 2  # no lines of points along triangulation diagonals


def many_concave_faces(k, seed=0):
    """``k`` disjoint non-convex faces (L- and U-shaped footprints and walls, random scale and height); one
    facade id per face."""
    rng = np.random.default_rng(seed)
    ell = np.array([(0, 0, 0), (4, 0, 0), (4, 1.5, 0), (1.5, 1.5, 0), (1.5, 3, 0), (0, 3, 0)], float)
    u = np.array([(0, 0, 0), (3, 0, 0), (3, 3, 0), (2, 3, 0), (2, 1, 0), (1, 1, 0), (1, 3, 0), (0, 3, 0)], float)
    pts, faces, n = [], [], 0
    for i in range(k):
        q = (ell if i % 2 == 0 else u) * rng.uniform(0.5, 1.5) + (i % 50 * 6.0, i // 50 * 6.0, rng.uniform(0, 3))
        if i % 3 == 0:
            q = q[:, [0, 2, 1]][::-1]  # standing up
        pts.append(q)
        faces.append(list(range(n, n + len(q))))
        n += len(q)
    return named(np.concatenate(pts), faces, ["floor"] * k)


def test_many_concave_faces_split_as_one_by_one():
    m = many_concave_faces(2000)
    out = split_convex(m)
    assert not out._concave_faces().any()
    ell = np.arange(2000) % 2 == 0
    # an L splits into 2 pieces with 1 new point, a U into 3 pieces with 2 new points
    assert out.n_faces == 2 * ell.sum() + 3 * (~ell).sum()
    assert out.n_points == m.n_points + ell.sum() + 2 * (~ell).sum()
    assert np.allclose(np.bincount(out.facade, out.areas(), minlength=2000), m.areas(), rtol=1e-12)
    for f in range(0, 2000, 97):  # each face split alone gives the same pieces
        one = split_convex(m.subset(np.arange(2000) == f))
        mine = out.subset(out.facade == f)
        assert mine.n_faces == one.n_faces
        assert np.array_equal(np.sort(mine.points, axis=0), np.sort(one.points, axis=0))
        assert np.allclose(np.sort(mine.areas()), np.sort(one.areas()))
    # the flat L (face 2) is cut along the extension of its edge into the reflex corner: new point (0, 1.5)
    two = out.subset(out.facade == 2)
    lo = m.points[m.face_points[m.face_offsets[2]]]
    scale = (m.points[m.face_points[m.face_offsets[2] + 1]] - lo)[0] / 4
    new = two.points[~(two.points[:, None] == m.points[None]).all(axis=2).any(axis=1)]
    assert np.allclose(new, lo + scale * np.array([0, 1.5, 0]))
    g = grid_of(m, 0.5)
    assert g.mesh.areas().sum() == pytest.approx(m.areas().sum(), rel=1e-9)


def test_window_points_carry_the_window_symbol():
    # a 3 × 3 m wall made of a window panel and the four wall panels around it
    p = [(x, 0, z) for z in (0, 1, 2, 3) for x in (0, 1, 2, 3)]
    i = lambda x, z: 4 * z + x  # noqa: E731
    faces, names = [], []
    for z in range(3):
        for x in range(3):
            faces.append([i(x, z), i(x + 1, z), i(x + 1, z + 1), i(x, z + 1)])
            names.append("window" if (x, z) == (1, 1) else "wall")
    m = named(p, faces, names)
    g = grid_of(m, 0.1)
    inside = (g.points[:, 0] > 1 + 1e-9) & (g.points[:, 0] < 2 - 1e-9) & (g.points[:, 2] > 1 + 1e-9)
    inside &= g.points[:, 2] < 2 - 1e-9
    assert inside.sum() == 81
    assert (g.symbol[inside] == g.symbols.index("window")).all()
    outside = (g.points[:, 0] < 1 - 1e-9) | (g.points[:, 0] > 2 + 1e-9)
    assert (g.symbol[outside] == g.symbols.index("wall")).all()
    # facade ids come from the source faces
    assert set(np.unique(g.facade[inside]).tolist()) == {4}
    # the grid mesh keeps the source face of each cell
    assert set(np.unique(g.mesh.attrs["source_face"][g.mesh.symbol == g.mesh.symbols.index("window")])) == {4}


def test_input_symbols_select_faces():
    m = gable_house(6.0, 4.0, 3.0, 2.0)
    g = grid_of(m, 0.25, input=["roof"])
    assert g.symbols[g.symbol[0]] == "roof" and set(g.symbol.tolist()) == {g.symbols.index("roof")}
    assert g.mesh.areas().sum() == pytest.approx(m.areas()[m.select("roof")].sum())
    with pytest.raises(GeometryError, match="chimney"):
        grid_of(m, 0.25, input=["chimney"])
    flat = named([(0, 0, 0), (1, 0, 0), (2, 0, 0)], [[0, 1, 2]], ["wall"])
    with pytest.raises(GeometryError, match="no area"):
        grid_of(flat, 0.1)
    with pytest.raises(ProblemList, match="cell_size"):
        GRID_SCHEMA.make(cell_size=0.0)
    assert get_node_type("subdivide_grid").run is subdivide_grid
    assert get_node_type("subdivide_grid").schema.stage == "grid"


def test_estimate_is_close_and_the_budget_refuses_with_a_fitting_cell_size():
    for make, cell in CASES.values():
        m = make()
        est = estimate_points(m, cell)
        real = grid_of(m, cell).n
        assert 0.97 * real <= est <= 1.15 * real
    m = gable_house()
    est = estimate_points(m, 0.05)
    with pytest.raises(BudgetError) as info:
        grid_of(m, 0.05, max_points=20_000)
    msg = str(info.value)
    assert f"{est:,}" in msg and "0.05" in msg and "20,000" in msg
    fit = float(re.search(r"cell_size of ([0-9.e+-]+) m or more would fit", msg).group(1))
    assert fit == fitting_cell_size(m, 20_000)
    assert estimate_points(m, fit) <= 20_000 < estimate_points(m, fit * 0.99)
    g = grid_of(m, fit, max_points=20_000)
    assert g.n <= 20_000


def test_from_mesh_welds_and_builds_the_graph():
    # two unit squares sharing an edge, given with duplicated points
    p = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (1, 0, 1e-9), (2, 0, 0), (2, 1, 0), (1, 1, 0)]
    m = Mesh.from_faces(np.array(p, float), [[0, 1, 2, 3], [4, 5, 6, 7]])
    g = GridModel.from_mesh(m, 1.0)
    assert g.n == 6
    assert sorted(g.degree().tolist()) == [2, 2, 2, 2, 3, 3]
    assert np.allclose(g.normals, [0, 0, 1])


# ---------------------------------------------------------------------------------------------- slice_lattice


def convex_polygon(rng, n):
    """n points on a random ellipse in a random plane, counter-clockwise about the plane normal."""
    normal = rng.normal(size=3)
    a = np.cross(normal, [0.3, 0.5, 0.8])
    a /= np.linalg.norm(a)
    b = np.cross(normal / np.linalg.norm(normal), a)
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    r1, r2 = rng.uniform(0.2, 1.5, 2)
    return rng.uniform(-2, 2, 3) + np.outer(r1 * np.cos(ang), a) + np.outer(r2 * np.sin(ang), b)


def test_slice_lattice_matches_split_faces_on_randomsplit_convex():
    from core.clip import slice_lattice

    rng = np.random.default_rng(11)
    for _ in range(150):
        n = int(rng.integers(3, 9))
        poly = convex_polygon(rng, n)
        axis = int(rng.integers(0, 3))
        cell = 0.25
        if rng.random() < 0.4:  # a corner exactly on a lattice plane: move the face there
            i = int(rng.integers(0, n))
            k = np.round(poly[i, axis] / cell) * cell
            poly[:, axis] += k - poly[i, axis]
            poly[i, axis] = k
        m = Mesh.from_faces(poly, [list(range(n))])
        if m._concave_faces()[0] or m.areas()[0] < 1e-6:
            continue
        k0 = np.array([int(np.floor(poly[:, axis].min() / cell)) - int(rng.integers(0, 2))])
        k1 = np.array([int(np.ceil(poly[:, axis].max() / cell)) + int(rng.integers(-2, 2))])
        out, parent, section = slice_lattice(m, np.array([0]), axis, cell, k0, k1)
        direction = np.eye(3)[axis]
        cuts = np.arange(k0[0], k1[0] + 1) * cell
        ref, rparent, rsection = split_faces(m, np.array([0]), direction, np.array([0, len(cuts)]), cuts)
        assert section.tolist() == rsection.tolist() and parent.tolist() == rparent.tolist()
        np.testing.assert_allclose(out.areas(), ref.areas(), rtol=1e-12, atol=1e-15)
        assert out.areas().sum() == pytest.approx(m.areas()[0], rel=1e-12)
        assert (out.normals() @ m.normals()[0] > 0.999).all()
        # the same corners in the same cyclic order, up to rounding
        for q in range(out.n_faces):
            a = out.points[out.face_points[out.face_offsets[q]:out.face_offsets[q + 1]]]
            b = ref.points[ref.face_points[ref.face_offsets[q]:ref.face_offsets[q + 1]]]
            assert len(a) == len(b)
            shift = int(np.argmin(np.linalg.norm(b - a[0], axis=1)))
            np.testing.assert_allclose(np.roll(b, -shift, axis=0), a, atol=1e-12)
        # new points lie exactly on their plane
        new = out.points[m.n_points:]
        assert np.array_equal(new[:, axis], np.round(new[:, axis] / cell) * cell)


def test_slice_lattice_shares_crossings_between_pieces_and_faces():
    from core.clip import slice_lattice

    # three quads in a row along X (shared edges at x = 1 and x = 2); the middle one is not cut
    p = [(x, y, 0.0) for y in (0.0, 1.0) for x in (0.0, 1.0, 2.0, 3.0)]
    m = Mesh.from_faces(np.array(p), [[0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6]])
    m.facade = np.array([7, 8, 9])
    out, parent, section = slice_lattice(m, np.array([0, 2]), 1, 0.25, np.array([1, 1]), np.array([3, 3]))
    assert out.n_faces == 1 + 8 and parent.tolist() == [0] * 4 + [1] * 4 and section.tolist() == [0, 1, 2, 3] * 2
    assert out.facade.tolist() == [8] + [7] * 4 + [9] * 4
    assert np.array_equal(out.points[:m.n_points], m.points)
    assert out.face_points[:4].tolist() == [1, 2, 6, 5]  # the uncut face is untouched
    # 4 edges along Y are crossed 3 times each: 12 new points, each used by two pieces
    assert out.n_points == m.n_points + 12
    assert np.array_equal(np.bincount(out.face_points[4:], minlength=out.n_points)[m.n_points:], np.full(12, 2))
    assert out.areas().sum() == pytest.approx(3.0)
    assert set(edge_uses(out.subset(np.arange(out.n_faces) > 0)).tolist()) == {1, 2}


def test_slice_lattice_planes_through_corners_and_faces_in_a_plane():
    from core.clip import slice_lattice

    # a diamond with corners on the planes x = 0, 1, 2: those planes cross no edge
    m = Mesh.from_faces(np.array([(0, 0, 0), (1, -1, 0), (2, 0, 0), (1, 1, 0)], float), [[0, 1, 2, 3]])
    out, _, section = slice_lattice(m, np.array([0]), 0, 1.0, np.array([0]), np.array([2]))
    assert section.tolist() == [1, 2] and out.n_points == 4  # the planes through the tips add nothing
    assert out.face_points.tolist() == [0, 1, 3, 1, 2, 3]
    out, _, section = slice_lattice(m, np.array([0]), 0, 0.5, np.array([0]), np.array([4]))
    assert section.tolist() == [1, 2, 3, 4] and out.n_points == 8  # each edge crossed once
    # a wall lying in the plane x = 1 goes to the slab below only; k1 < k0 keeps a face whole
    wall = Mesh.from_faces(np.array([[1, 0, 0], [1, 1, 0], [1, 1, 1], [1, 0, 1]], float), [[0, 1, 2, 3]])
    out, _, section = slice_lattice(wall, np.array([0]), 0, 1.0, np.array([1]), np.array([2]))
    assert out.n_faces == 1 and section.tolist() == [0] and out.areas()[0] == pytest.approx(1.0)
    out, _, section = slice_lattice(wall, np.array([0]), 1, 1.0, np.array([1]), np.array([0]))
    assert out.n_faces == 1 and section.tolist() == [0] and out.face_points.tolist() == [0, 1, 2, 3]
    # a corner a few ulps above the plane x = 1: the sliver above it has no area (as in split_faces)
    tri = Mesh.from_faces(np.array([(0, 0, 0), (np.nextafter(np.nextafter(1.0, 2), 2), 0.5, 0), (0, 1, 0)]),
                          [[0, 1, 2]])
    out, _, section = slice_lattice(tri, np.array([0]), 0, 1.0, np.array([1]), np.array([1]))
    ref, _, rsection = split_faces(tri, np.array([0]), np.array([1.0, 0, 0]), np.array([0, 1]), np.array([1.0]))
    assert section.tolist() == rsection.tolist() == [0]
    assert out.areas().sum() == pytest.approx(0.5)


def test_dominant_face_shortcut_gives_the_symbol_and_facade_of_the_largest_face():
    import core.grid.model as grid_module

    rng = np.random.default_rng(4)
    n, n_f = 300, 400
    sizes = rng.integers(3, 6, n_f)
    face = np.repeat(np.arange(n_f), sizes)
    point = rng.integers(0, n, len(face))
    area = rng.choice([0.5, 1.0, 2.0], n_f)  # many ties: the lowest face index wins
    symbol = rng.integers(0, 3, n_f)
    facade = rng.integers(-1, 2, n_f)
    symbol[:200] = 0  # the first faces agree: many points see a single (symbol, facade)
    facade[:200] = 1
    expected = np.full(n, -1)
    for p in range(n):
        fs = face[point == p]
        if len(fs):
            expected[p] = min(fs, key=lambda f: (-area[f], f))
    used = expected >= 0
    full = grid_module._dominant_face(point, face, area, n)
    assert np.array_equal(full[used], expected[used])
    same = (facade + 1) * 3 + symbol
    short = grid_module._dominant_face(point, face, area, n, same)
    assert np.array_equal(same[short[used]], same[expected[used]])


def test_t_junction_repair_returns_the_edges_of_the_repaired_mesh():
    import core.grid.lattice as grid_module
    from core.grid import WELD_REL, weld_mesh
    from core.grid.model import _edge_codes

    cell = 0.1
    tol = cell * WELD_REL
    m = gable_house(6.0, 4.0, 3.0, 1.7, origin=(0.03, 0.04, 0.0))
    cut = grid_module._lattice_cells(weld_mesh(m, tol), cell)
    welded = weld_mesh(cut, tol)
    assert not set(edge_uses(welded).tolist()) == {2}  # the rakes have T-junctions before the repair
    repaired, edges = grid_module._repair_t_junctions(welded, tol, cell)
    assert repaired.n_faces == welded.n_faces and repaired.n_points == welded.n_points
    assert len(repaired.face_points) > len(welded.face_points)
    assert set(edge_uses(repaired).tolist()) == {2}
    assert np.array_equal(edges, np.unique(_edge_codes(repaired)))
    assert repaired.areas().sum() == pytest.approx(m.areas().sum(), rel=1e-12)
    # a mesh without T-junctions comes back as it is
    same, edges2 = grid_module._repair_t_junctions(repaired, tol, cell)
    assert same is repaired and np.array_equal(edges2, edges)


def test_slice_lattice_blocks_give_the_same_pieces(monkeypatch):
    import core.clip as clip_module

    m = box((0.013, -0.021, 0.007), (1.33, 0.71, 1.05))
    faces = np.arange(m.n_faces)
    args = (m, faces, 0, 0.1, np.full(m.n_faces, 1), np.full(m.n_faces, 13))
    whole = clip_module.slice_lattice(*args)
    monkeypatch.setattr(clip_module, "_BLOCK", 5)  # one or two faces per block
    blocked = clip_module.slice_lattice(*args)
    assert np.array_equal(whole[1], blocked[1]) and np.array_equal(whole[2], blocked[2])
    assert np.array_equal(whole[0].face_offsets, blocked[0].face_offsets)
    assert np.array_equal(whole[0].face_points, blocked[0].face_points)
    assert np.array_equal(whole[0].points, blocked[0].points)
    assert whole[0].n_faces > 2 * m.n_faces
