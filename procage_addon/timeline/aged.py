"""The aged-frame cache: each run's state-independent aging work, done once, and the aged frames shown last.

A frame's aged model is a function of its cached state and the parameters only, so the frames shown last are
kept in memory (up to :data:`AGED_CACHE_BYTES` per building) for scrubbing back and forth, as shells (see
``core.aging.shell``) in the types Blender takes them, with the state they were aged from: a revisit reads and ages
nothing. The display arrays made of the state (the layers gathered to the shell's points, wetness, colours) are made
again on a revisit (~2 ms at 2×10⁵ points): kept, they were 6 MB a frame of fresh memory for every first visit.
"""

from __future__ import annotations

import numpy as np

from ...core.stacks import peeling_layers
from ...core.state import LAYERS
from .display import material_index

AGED_CACHE_BYTES = 512 * 2**20
"""Aged frames kept in memory per building, for scrubbing back and forth, with their states: about 8 MB a frame at
2.2×10⁵ grid points (a real LoD1 building at 0.1 m, 1.6×10⁵ shell points; less where neighbouring frames share
arrays), so some 60 frames."""


def _frame_bytes(shown) -> int:
    if hasattr(shown, "hidden"):  # a shell: its faces are shared by the frames, count what is its own
        extra = getattr(shown, "material_index", None)
        state = getattr(shown, "state", None)
        kept = 0
        if state is not None:  # the state it was aged from
            kept = sum(state.layer(k).nbytes for k in LAYERS)
        return int(shown.mesh.points.nbytes + shown.hidden.nbytes + shown.grid_index.nbytes
                   + shown.mesh.attrs["layer"].nbytes + (extra.nbytes if extra is not None else 0) + kept)
    mesh, grid_index = shown
    return int(mesh.points.nbytes + mesh.face_points.nbytes + mesh.face_offsets.nbytes + mesh.symbol.nbytes
               + mesh.facade.nbytes + sum(a.nbytes for a in mesh.attrs.values()) + grid_index.nbytes)


def aging_plan(orun):
    """The run's :class:`core.aging.AgingPlan` (made on first use): the aging work that does not depend
    on the frame — done once, so that every frame, seen or not, ages in a few milliseconds."""
    from ...core.aging import AgingPlan, grid_hash

    run = orun.run
    if orun.plan is None or orun.plan.model is not run.model or orun.plan.grid is not run.grid:
        if orun.lookup is None:
            orun.lookup = grid_hash(run.grid)
        orun.plan = AgingPlan(run.model, run.grid, orun.lookup)
    return orun.plan


def kept_state(orun, frame: int):
    """The state of ``frame`` kept with its aged frame (None when it is not kept): a revisit needs no cache read."""
    hit = orun.aged_cache.get(frame)
    return getattr(hit, "state", None)


def aged_frame(orun, state, frame: int):
    """``orun``'s model aged by ``state`` at ``frame`` as a shell (core.aging.age_model with the run's plan;
    the debris that fell included). The frames shown last are kept (up to :data:`AGED_CACHE_BYTES`),
    since a frame's aged model is a function of its cached state and the parameters only."""
    from ...core.aging import age_model

    cache = orun.aged_cache
    hit = cache.get(frame)
    shown = orun.aged_topology[1] if orun.aged_topology else None  # the shell key the building holds
    boxes = shown[-1] if shown else 0
    # a kept frame on the shell shown but with fewer debris boxes would flip the topology back and forth
    if hit is not None and not (shown and hit.key[:-1] == shown[:-1] and hit.boxes < boxes):
        cache.move_to_end(frame)
        return hit
    if hit is not None:
        orun.aged_cache_bytes -= _frame_bytes(cache.pop(frame))
    run = orun.run
    aged = age_model(run.model, run.grid, state, run.pipeline.stage("aging"), frame=frame, seed=run.seed,
                     plan=aging_plan(orun), shell=boxes)
    orun.aged_stats = aged.stats
    out = aged.shell
    # kept as Blender takes them: float32 points, int32 grid points (half the memory: more frames kept), the
    # material slot of every face (display.material_index, not made again on every revisit)
    out.mesh.points = np.ascontiguousarray(out.mesh.points, dtype=np.float32)
    out.grid_index = out.grid_index.astype(np.int32)
    _share(out, next(reversed(cache.values()), None), peeling_layers(run.pipeline))
    out.state = state  # a revisit reads nothing and ages nothing
    size = _frame_bytes(out)
    if size <= AGED_CACHE_BYTES:
        cache[frame] = out
        orun.aged_cache_bytes += size
        while orun.aged_cache_bytes > AGED_CACHE_BYTES and len(cache) > 1:
            _, old = cache.popitem(last=False)
            orun.aged_cache_bytes -= _frame_bytes(old)
    else:
        out.state = None
    return out


def _share(out, prev, layers: list[str]) -> None:
    """Set ``out.material_index`` (display.material_index for ``layers``) and let shell ``out`` take the arrays of
    the frame kept last (``prev``) that hold the same values: neighbouring frames mostly have the same grid points,
    hidden faces, layers and material slots, so the kept frames share them (less memory) and the display sees the
    array it wrote last and skips the write."""
    if prev is None or not hasattr(prev, "hidden") or prev.key != out.key:
        out.material_index = material_index(out.mesh, layers)
        return
    if _same(out.grid_index, prev.grid_index):
        out.grid_index = prev.grid_index
    if _same(out.hidden, prev.hidden):
        out.hidden = prev.hidden
    if _same(out.mesh.attrs["layer"], prev.mesh.attrs["layer"]):
        out.mesh.attrs["layer"] = prev.mesh.attrs["layer"]
        if out.mesh.symbol is prev.mesh.symbol:  # the same faces and layers: the same slots
            out.material_index = prev.material_index
            return
    out.material_index = material_index(out.mesh, layers)
    if _same(out.material_index, prev.material_index):
        out.material_index = prev.material_index


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a is b or (a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b))


def aged_mesh(orun, state, frame: int):
    """The aged mesh of ``orun``'s model at ``frame`` with its debris merged in (core.aging.age_model with
    the run's plan)."""
    from ...core.aging import age_model
    from ...core.mesh import merge

    run = orun.run
    aged = age_model(run.model, run.grid, state, run.pipeline.stage("aging"), frame=frame, seed=run.seed,
                     plan=aging_plan(orun))
    return merge([aged.mesh, aged.debris]) if aged.debris.n_faces else aged.mesh
