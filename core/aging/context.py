"""The working state shared by the aging nodes of one frame.

The working mesh starts as a copy of the procedural model's mesh (slot faces included) and only grows:
faces are never reordered or deleted while nodes run (a removed face is marked dead in ``alive``), so
instance slot indices stay valid; new faces (peeling's side walls) are appended at the end. Every
working point remembers the grid point whose state it shows (``point_grid``): the nearest grid point
of where it was before aging moved it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..geom.csr import row_gather
from ..geom.spatial import NearestHash
from ..geom.weld import weld_rounded
from ..grammar.model import ProceduralModel
from ..grid import GridModel
from ..mesh import Mesh, merge
from .plan import AgingPlan

WELD_TOL = 1e-5
"""Points of aged faces closer than about this (metres) are one point (shared by neighbouring faces)."""

UNIT_CORNERS = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
"""Corners of an instance's slot in asset coordinates, in the order of ``AgingContext.corner_disp``."""


@dataclass
class AgingContext:
    """Everything an aging node reads and changes.

    model : the procedural model being aged (not modified)
    grid, composite : the grid and its (N,) float32 composite layer for this frame
    lookup : NearestHash over the grid points (built on first use, once per frame)
    mesh : the working Mesh (model faces first, same indices; appended faces after)
    alive : (F_w,) bool faces still present
    kept : (I,) bool instances still placed
    corner_disp : (I, 4, 3) float64 displacement of each instance's slot corners (UNIT_CORNERS order);
        the instance is deformed bilinearly by it when realized (tiles lean into holes)
    collapsed : pieces of surface that fell this frame; each a Mesh with ``attrs["record"]`` (int64 stable
        id: the face's ``uid`` — its model face index unless refined — or ``-1 - i`` for instance ``i``)
        and ``attrs["grid"]`` (int64 grid point its first corner shows), read by debris
    node_index : index of the aging node running; faces_fallen : faces removed as fallen so far
    debris_requests : (params, number of collapsed pieces recorded before the node) of each debris node
    plan : the AgingPlan keeping state-independent results between frames
    point_grid : (P_w,) int64 grid point whose state each working point shows
    welds : (start, count) ranges of working points that are one point where they coincide (within
        WELD_TOL): merged by :meth:`welded` when the mesh is realized, not while nodes run (every node
        reads positions, so a frame shown as a shell never pays for the merge)
    rough : None, or ``fn(composite (M,), points (M, 3), key) -> (M,)`` set by a rough_edges node: the composite
        the following nodes read at their surface points (:meth:`composite_of` with ``points``)
    """

    model: ProceduralModel
    grid: GridModel
    composite: np.ndarray
    lookup: NearestHash | None
    mesh: Mesh
    alive: np.ndarray
    kept: np.ndarray
    corner_disp: np.ndarray
    seed: int = 0
    frame: int = 0
    node_index: int = 0
    faces_fallen: int = 0
    collapsed: list[Mesh] = field(default_factory=list)
    debris_requests: list[tuple] = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    plan: AgingPlan | None = None
    point_grid: np.ndarray | None = None
    welds: list[tuple[int, int]] = field(default_factory=list)
    _rooms: dict = field(default_factory=dict, repr=False)
    rough: Any = None

    @classmethod
    def start(cls, model: ProceduralModel, grid: GridModel, composite: np.ndarray,
              lookup: NearestHash | None = None, seed: int = 0, frame: int = 0,
              plan: AgingPlan | None = None) -> AgingContext:
        """A fresh context: the working mesh is a copy of the model mesh with ``slot``, ``layer`` and ``uid``
        attrs; ``plan`` (made when None) keeps the state-independent work between frames."""
        if plan is None:
            plan = AgingPlan(model, grid, lookup)
        mesh = model.mesh.copy()
        nf = mesh.n_faces
        mesh.attrs["slot"] = (mesh.attrs["slot"].astype(np.int8) if "slot" in mesh.attrs
                              else np.zeros(nf, np.int8))
        mesh.attrs["layer"] = np.full(nf, -1, np.int64)
        mesh.attrs["uid"] = np.arange(nf, dtype=np.int64)  # stable face ids (pieces of refined faces get new ones)
        ni = model.inserts.n
        return cls(model, grid, composite, lookup, mesh, np.ones(nf, bool), np.ones(ni, bool),
                   np.zeros((ni, 4, 3)), seed, frame, plan=plan, point_grid=plan.model_point_grid())

    @property
    def n_model_faces(self) -> int:
        """Number of faces of the model mesh F (working-mesh faces below F are the model's)."""
        return self.model.mesh.n_faces

    def grid_index(self, points: np.ndarray, key: tuple | None = None) -> np.ndarray:
        """(M,) int64 nearest grid point of ``points`` (M, 3); with a ``key`` the answer is kept in the plan
        (and reused while the same points are asked under that key)."""
        plan = self.plan if self.plan is not None else AgingPlan(self.model, self.grid, self.lookup)
        self.plan = plan
        if key is None:
            return plan.nearest(points)
        return plan.memo(("nearest",) + tuple(key), (np.asarray(points),), lambda: plan.nearest(points))

    def corners(self, faces: np.ndarray, tag: str = "corners") -> tuple[np.ndarray, np.ndarray]:
        """``row_gather(mesh.face_offsets, faces)``: the corners of ``faces`` (indices into ``mesh.face_points``) and
        their offsets, kept in the plan for the node running (``node_index``, and ``tag`` for each face set it asks
        about) while faces and offsets are the same."""
        m = self.mesh
        if self.plan is None:
            return row_gather(m.face_offsets, faces)
        return self.plan.memo((self.node_index, tag), (np.asarray(faces), m.face_offsets),
                              lambda: row_gather(m.face_offsets, faces))

    def composite_of(self, grid_points: np.ndarray, points: np.ndarray | None = None) -> np.ndarray:
        """(M,) float64 composite in [0, 1] of grid points ``grid_points`` (M,) int; with ``points`` (M, 3), the
        aged-surface points that show them, as a rough_edges node before this one made it (:attr:`rough`)."""
        comp = np.clip(self.composite[grid_points].astype(np.float64), 0.0, 1.0)
        if points is None or self.rough is None:
            return comp
        return self.rough(comp, points, (self.node_index,))

    def append_points(self, points: np.ndarray | int, grid_points: np.ndarray | None = None) -> int:
        """Append ``points`` (P', 3) float64 to the working mesh (with the grid point each shows, nearest when
        None); returns the index of the first one. ``points`` an int: that many points, which the caller sets
        (``mesh.points[base:base + P']``; ``grid_points`` must be given then)."""
        m = self.mesh
        base = m.n_points
        if not isinstance(points, int):
            points = np.asarray(points, np.float64).reshape(-1, 3)
        if grid_points is None:
            grid_points = self.grid_index(points)
        grid = self._point_grid(base)
        m.points = self.extend("points", m.points, points)
        self.point_grid = self.extend("point_grid", grid, np.asarray(grid_points, np.int64))
        return base

    def extend(self, name: str, current: np.ndarray, new: np.ndarray | int) -> np.ndarray:
        """``np.concatenate([current, new])`` (``current``'s dtype), written into an array with room for as many
        rows as the plan's frames had under ``name``, so that while ``current`` is the front of that array the
        rows before are not copied again (a frame appends to the working mesh several times). ``new`` an int:
        that many rows left for the caller to fill."""
        n, k = len(current), (new if isinstance(new, int) else len(new))
        room = self._rooms.get(name)
        plan = self.plan
        if (room is None or current.base is not room or len(room) < n + k or current.dtype != room.dtype
                or current.shape[1:] != room.shape[1:]
                or current.__array_interface__["data"][0] != room.__array_interface__["data"][0]):
            cap = max(n + k, plan.rooms.get(name, 0) if plan is not None else 0)
            room = np.empty((cap,) + current.shape[1:], current.dtype)
            room[:n] = current
            self._rooms[name] = room
        if not isinstance(new, int):
            room[n:n + k] = new
        if plan is not None:
            plan.rooms[name] = max(plan.rooms.get(name, 0), n + k)
        return room[:n + k]

    def welded(self) -> tuple[Mesh, np.ndarray]:
        """The working mesh with each range of :attr:`welds` merged by position
        (:func:`core.geom.weld.weld_rounded`: the merged points in the order of their sorted keys, at the first
        position of each, in the range's place) and the grid point (P,) int64 of every point. Faces, attrs and
        other points unchanged."""
        m = self.mesh
        grid = self._point_grid(m.n_points)
        if not self.welds:
            return m, grid
        points, fp = m.points, m.face_points
        for start, n in sorted(self.welds, reverse=True):  # the last range first: earlier indices stay put
            first, inverse = weld_rounded(points[start:start + n], WELD_TOL)
            u = len(first)
            remap = np.concatenate([np.arange(start, dtype=np.int64), start + inverse,
                                    np.arange(start + n, len(points), dtype=np.int64) - (n - u)])
            fp = remap[fp]
            points = np.concatenate([points[:start], points[start:start + n][first], points[start + n:]])
            grid = np.concatenate([grid[:start], grid[start:start + n][first], grid[start + n:]])
        return Mesh(points, m.face_offsets, fp, m.symbol, list(m.symbols), m.facade, dict(m.attrs)), grid

    def _point_grid(self, n: int) -> np.ndarray:
        if self.point_grid is None or len(self.point_grid) != n:  # points set from outside: look them up
            self.point_grid = self.grid_index(self.mesh.points[:n])
        return self.point_grid

    def slot_faces(self, instances: np.ndarray) -> np.ndarray:
        """(K,) int64 slot face of each instance index in ``instances``, -1 where the slot is not a face."""
        slot = self.model.inserts.slot[instances]
        return np.where((slot >= 0) & (slot < self.n_model_faces), slot, -1)

    def remove_faces(self, faces: np.ndarray) -> int:
        """Mark ``faces`` (int indices) dead, record them as collapsed and drop the instances placed on
        them; returns the number of instances dropped."""
        faces = np.unique(np.asarray(faces, np.int64))
        faces = faces[self.alive[faces]]
        if len(faces) == 0:
            return 0
        self.alive[faces] = False
        corner, offsets = row_gather(self.mesh.face_offsets, faces)  # the pieces, each with points of its own
        m = self.mesh
        grid = self._point_grid(m.n_points)[m.face_points[corner[offsets[:-1]]]]
        piece = Mesh(m.points[m.face_points[corner]], offsets, np.arange(len(corner), dtype=np.int64),
                     m.symbol[faces], list(m.symbols), m.facade[faces],
                     {"record": m.attrs["uid"][faces], "grid": grid, "layer": m.attrs["layer"][faces]})
        self.collapsed.append(piece)
        self.faces_fallen += len(faces)
        ins = self.model.inserts
        if ins.n == 0:
            return 0
        gone = np.zeros(m.n_faces, bool)
        gone[faces] = True
        on = self.kept & gone[np.clip(ins.slot, 0, m.n_faces - 1)] & (ins.slot >= 0) & (ins.slot < m.n_faces)
        self.kept[on] = False
        return int(on.sum())

    def drop_instances(self, instances: np.ndarray) -> int:
        """Stop placing ``instances`` (int indices); the fallen ones are recorded as collapsed surface
        (their slot polygon, or their unit square when the slot is unknown). Returns how many were dropped."""
        inst = np.unique(np.asarray(instances, np.int64))
        inst = inst[self.kept[inst]]
        if len(inst) == 0:
            return 0
        self.kept[inst] = False
        slots = self.slot_faces(inst)
        pieces = []
        has = slots >= 0
        if has.any():
            mask = np.zeros(self.mesh.n_faces, bool)
            mask[slots[has]] = True
            # one polygon per instance even when several share a slot
            uniq, inv = np.unique(slots[has], return_inverse=True)
            sub = self.mesh.subset(mask)  # faces in increasing index order == uniq order
            piece = _repeat_faces(sub, inv.reshape(-1), -1 - inst[has])
            m = self.mesh
            piece.attrs["grid"] = self._point_grid(m.n_points)[m.face_points[m.face_offsets[slots[has]]]]
            pieces.append(piece)
        if (~has).any():
            tr = self.model.inserts.transform[inst[~has]]
            corners = np.c_[UNIT_CORNERS, np.zeros(4), np.ones(4)]  # (4, 4)
            world = np.einsum("ikl,pl->ipk", tr, corners)[..., :3].reshape(-1, 3)
            k = len(tr)
            offsets = np.arange(k + 1, dtype=np.int64) * 4
            sq = Mesh(world, offsets, np.arange(4 * k, dtype=np.int64), np.zeros(k, np.int32), [""],
                      np.full(k, -1, np.int64), {"record": -1 - inst[~has], "grid": self.grid_index(world[::4])})
            pieces.append(sq)
        self.collapsed.extend(pieces)
        return len(inst)

    def append_faces(self, points: np.ndarray, sizes: np.ndarray, face_points: np.ndarray, parent: np.ndarray,
                     layer: np.ndarray, grid_points: np.ndarray | None = None, key: tuple | None = None,
                     attrs: dict | None = None) -> None:
        """Append faces to the working mesh.

        points : (P', 3) float64 new points (appended to the mesh's points first)
        sizes : (F',) int64 corner counts
        face_points : (sum sizes,) int64 point indices into the mesh's points (after ``points`` are appended)
        parent : (F',) int64 existing face each new face copies symbol, facade and attrs from
        layer : (F',) int64 the new faces' ``layer`` attr
        grid_points : (P',) int64 grid point each new point shows (nearest grid point when None)
        key : when given, the arrays that do not depend on the state (offsets, symbol, facade and the attrs but
            ``layer``) are kept in the plan under this key and reused while their inputs are the same
        attrs : {name: (F',) values} the new faces take instead of their parent's (e.g. ``uid``)
        """
        m = self.mesh
        if len(sizes) == 0:
            return
        if len(points):
            self.append_points(points, grid_points)
        keys = tuple(k for k in m.attrs if k != "layer")
        given = dict(attrs or {})

        def compute() -> dict:
            out = {"offsets": np.concatenate([m.face_offsets, m.face_offsets[-1] + np.cumsum(sizes)]),
                   "symbol": np.concatenate([m.symbol, m.symbol[parent]]),
                   "facade": np.concatenate([m.facade, m.facade[parent]])}
            for k in keys:
                v = m.attrs[k]
                if k in given:
                    new = np.asarray(given[k], v.dtype)
                else:
                    new = v[parent].copy()
                    if k == "slot":
                        new[:] = 0
                out[k] = np.concatenate([v, new])
            return out

        if key is None or self.plan is None:
            kept = compute()
        else:
            names = tuple(sorted(given))
            inputs = ((parent, np.asarray(sizes), m.face_offsets, m.symbol, m.facade, keys, names)
                      + tuple(m.attrs[k] for k in keys) + tuple(np.asarray(given[k]) for k in names))
            kept = self.plan.memo(key, inputs, compute)
        m.face_points = self.extend("face_points", m.face_points, np.asarray(face_points, np.int64))
        m.face_offsets, m.symbol, m.facade = kept["offsets"], kept["symbol"], kept["facade"]
        for k in list(m.attrs):
            m.attrs[k] = self.extend("layer", m.attrs[k], np.asarray(layer)) if k == "layer" else kept[k]
        self.alive = self.extend("alive", self.alive, np.ones(len(sizes), bool))

    def collapsed_mesh(self, upto: int | None = None) -> Mesh:
        """The collapsed pieces recorded so far (the first ``upto``), merged; ``attrs["record"]`` per face."""
        pieces = self.collapsed if upto is None else self.collapsed[:upto]
        if not pieces:
            out = Mesh.empty()
            out.attrs["record"] = np.zeros(0, np.int64)
            out.attrs["grid"] = np.zeros(0, np.int64)
            return out
        return merge(pieces)


def weld_positions(pos: np.ndarray, tol: float = WELD_TOL) -> tuple[np.ndarray, np.ndarray]:
    """Merge positions closer than about ``tol`` (:func:`core.geom.weld.weld_rounded`): ``(unique points (U, 3)
    float64, inverse (C,) int64)``; unique points keep the first occurrence's exact coordinates (their order
    follows the sorted keys)."""
    first, inverse = weld_rounded(pos, tol)
    return np.asarray(pos, np.float64).reshape(-1, 3)[first], inverse


def _repeat_faces(sub: Mesh, which: np.ndarray, record: np.ndarray) -> Mesh:
    """Faces ``which`` (K,) of ``sub`` (repeats allowed) as a new mesh with ``attrs["record"] = record``."""
    corner, offsets = row_gather(sub.face_offsets, which)
    pts = sub.points[sub.face_points[corner]]
    return Mesh(pts, offsets, np.arange(len(corner), dtype=np.int64), sub.symbol[which], list(sub.symbols),
                sub.facade[which], {"record": np.asarray(record, np.int64)})
