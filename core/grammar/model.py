"""The procedural model: the facade mesh plus inserted detail models kept as instances.

An insert is not baked into the mesh: each instance records its asset, the 4×4 transform from the
asset's unit box to the world, and its slot face, so that aging can drop one instance (a window, a
tile, a beam) without touching the others, and re-apply geometry for any frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geom.csr import offsets_of
from ..mesh import Mesh, merge


@dataclass
class Inserts:
    """Inserted instances, struct of arrays.

    asset : (I,) int32 index into ``names``
    names : list[str] asset names ("window", "door", "tile", "beam", or a file's stem)
    transform : (I, 4, 4) float64 maps asset coordinates (unit box: x, y, z in [0, 1]; x across the
        slot, y up the slot, z along the slot's outward normal) to world coordinates
    slot : (I,) int64 index of the slot face in the model mesh
    symbol : (I,) int32 symbol id (in the model mesh's table) the instance's faces get
    trim : (I, K, 4) float64 trim planes ``(a, h)`` per instance, world geometry with ``a·x <= h`` kept
        (rows ``(0, 0, 0, 1)`` keep everything), or None: no instance is trimmed
    """

    asset: np.ndarray
    names: list[str]
    transform: np.ndarray
    slot: np.ndarray
    symbol: np.ndarray
    trim: np.ndarray | None = None

    @classmethod
    def empty(cls) -> Inserts:
        """No instances."""
        return cls(np.zeros(0, np.int32), [], np.zeros((0, 4, 4)), np.zeros(0, np.int64), np.zeros(0, np.int32))

    @property
    def n(self) -> int:
        """Number of instances I."""
        return len(self.asset)

    def counts(self) -> dict[str, int]:
        """Instances per asset name (assets with none left out)."""
        c = np.bincount(self.asset, minlength=len(self.names)) if self.n else np.zeros(len(self.names), int)
        return {name: int(k) for name, k in zip(self.names, c) if k}

    def subset(self, mask: np.ndarray) -> Inserts:
        """The instances where ``mask`` (I,) bool is true."""
        mask = np.asarray(mask, dtype=bool)
        return Inserts(self.asset[mask], list(self.names), self.transform[mask], self.slot[mask], self.symbol[mask],
                       None if self.trim is None else self.trim[mask])

    def trimmed(self) -> np.ndarray:
        """(I,) bool: instances with a trim plane that can cut something."""
        if self.trim is None or self.trim.shape[1] == 0:
            return np.zeros(self.n, bool)
        return (np.abs(self.trim[:, :, :3]) > 0).any(axis=(1, 2))


@dataclass
class ProceduralModel:
    """Output of the grammar.

    mesh : Mesh of the facades; faces consumed by an insert carry ``attrs["slot"] == 1`` and are
        left out of :meth:`realize` (the thesis removes the slot primitive after inserting)
    inserts : Inserts
    assets : dict name → Mesh in asset coordinates (unit box)
    """

    mesh: Mesh
    inserts: Inserts = field(default_factory=Inserts.empty)
    assets: dict[str, Mesh] = field(default_factory=dict)

    def slot_mask(self) -> np.ndarray:
        """(F,) bool faces consumed by an insert."""
        s = self.mesh.attrs.get("slot")
        return np.zeros(self.mesh.n_faces, bool) if s is None else s.astype(bool)

    def realize(self, keep: np.ndarray | None = None, face_keep: np.ndarray | None = None) -> Mesh:
        """The full polygon mesh: non-slot faces (and ``face_keep`` of them when given) plus every
        instance where ``keep`` (I,) bool is true, transformed into place (vectorized per asset).

        Instance faces get the instance's symbol, its slot face's facade id and other attributes
        (``part``, ``floor`` …; ``slot`` 0) and ``attrs["instance"]`` (the instance index; -1 on
        facade faces)."""
        faces = ~self.slot_mask()
        if face_keep is not None:
            faces &= np.asarray(face_keep, bool)
        base = self.mesh.subset(faces)
        base.attrs["instance"] = np.full(base.n_faces, -1, np.int64)
        parts = [base]
        ins = self.inserts
        keep = np.ones(ins.n, bool) if keep is None else np.asarray(keep, bool)
        cut = ins.trimmed()
        for a, name in enumerate(ins.names):
            if name not in self.assets:
                continue
            asset = self.assets[name]
            idx = np.flatnonzero((ins.asset == a) & keep & ~cut)
            if len(idx):
                k = len(idx)
                hom = np.c_[asset.points, np.ones(asset.n_points)]  # (p, 4)
                world = np.einsum("ikl,pl->ipk", ins.transform[idx], hom)[..., :3].reshape(-1, 3)
                fp = (asset.face_points[None, :] + (np.arange(k) * asset.n_points)[:, None]).reshape(-1)
                sizes = np.tile(asset.face_sizes(), k)
                parts.append(self._instance_faces(world, offsets_of(sizes), fp, np.repeat(idx, asset.n_faces)))
            idx = np.flatnonzero((ins.asset == a) & keep & cut)
            if len(idx):
                parts.append(self._trimmed_faces(asset, idx))
        return merge(parts)

    def _instance_faces(self, world: np.ndarray, offsets: np.ndarray, fp: np.ndarray, inst: np.ndarray) -> Mesh:
        """The faces (CSR ``offsets``, ``fp`` into ``world`` points) of instances, face f of instance ``inst[f]``,
        with the instance's symbol and its slot's facade id and attributes."""
        slots = self.inserts.slot[inst]
        attrs = {k: v[slots] for k, v in self.mesh.attrs.items()}
        if "slot" in attrs:
            attrs["slot"] = np.zeros_like(attrs["slot"])
        attrs["instance"] = inst.astype(np.int64)
        return Mesh(world, offsets, fp, self.inserts.symbol[inst].astype(np.int32), list(self.mesh.symbols),
                    self.mesh.facade[slots], attrs)

    def _trimmed_faces(self, asset: Mesh, idx: np.ndarray) -> Mesh:
        """The instances ``idx`` of ``asset`` as triangles cut by their trim planes (vectorized over triangles)."""
        from .trim import clip_triangles

        tris, _ = asset.triangulate()
        hom = np.c_[asset.points, np.ones(asset.n_points)]
        world = np.einsum("ikl,pl->ipk", self.inserts.transform[idx], hom)[..., :3]  # (k, p, 3)
        tri = world[:, tris].reshape(-1, 3, 3)
        inst = np.repeat(idx, len(tris))
        for j in range(self.inserts.trim.shape[1]):  # a few planes per instance
            tri, src = clip_triangles(tri, self.inserts.trim[inst, j])
            inst = inst[src]
        n = len(tri)
        return self._instance_faces(tri.reshape(-1, 3), offsets_of(np.full(n, 3, np.int64)),
                                    np.arange(3 * n, dtype=np.int64), inst)
