"""Scenario runner: building → grid → semantics → frames (with the on-disk cache) → statistics.

This is the headless pipeline behind ``python -m core simulate`` (core/cli/simulate.py) and the Blender
frame handler: both get frame N as ``Run.state(N)``, which loads it from the cache when a valid file
exists and otherwise steps from the last good frame, so frame N is the same whether reached by
stepping, by jumping or after a restart.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from .errors import ProcAgeError
from .grammar import build
from .grammar.model import ProceduralModel
from .grid import GridModel, subdivide_grid
from .mesh import Mesh, merge
from .schema import Pipeline
from .semantics import initial_state
from .simulation import Simulator
from .state import LAYERS, State

STATS_LAYERS = ("composite", "rain", "shield", "support") + LAYERS[4:]
"""Layers whose per-group means the stats carry (design §6: the thesis' four first, new layers join them)."""

FRAME0 = 0


class Run:
    """A scenario ready to simulate.

    Parameters
    ----------
    pipeline : the scenario pipeline (building nodes, then grid, semantics, simulation, aging nodes)
    seed : simulation and grammar seed
    cache_dir : frame cache folder, or None to keep frames in memory only
    occluders : extra meshes that block rain (neighbouring buildings, a protective wall)
    model : an already built procedural model (skips the grammar), e.g. a mesh made ageable in Blender
    cache_extra : what else the cached frames depend on (JSON-able: a building file's digest …)
    """

    def __init__(self, pipeline: Pipeline, seed: int | None = None, cache_dir: str | None = None,
                 occluders: Mesh | None = None, model: ProceduralModel | None = None,
                 cache_extra: object = None) -> None:
        self.pipeline = pipeline
        self.seed = int(pipeline.seed if seed is None else seed)
        self.model = model if model is not None else build(pipeline, self.seed)
        grid_nodes = pipeline.stage("grid")
        if not grid_nodes:
            raise ProcAgeError(f"scenario {pipeline.name!r} has no subdivide_grid node")
        gparams = grid_nodes[-1].params
        mesh = self.model.mesh
        gridded = mesh.select(gparams.input)
        if not gridded.any():
            raise ProcAgeError(f"scenario {pipeline.name!r}: subdivide_grid input {list(gparams.input)!r} "
                               f"selects no face (symbols: {', '.join(mesh.symbols)})")
        self.grid: GridModel = subdivide_grid(mesh, gparams)
        # faces left out of the grid still block rain (a protective wall, a neighbour); insert slots do
        # not: their instances (tiles, beams) sit on gridded surfaces
        rest = mesh.subset(~gridded & ~self.model.slot_mask())
        occ = [m for m in (rest, occluders) if m is not None and m.n_faces]
        self.occluders = merge(occ) if occ else None
        self.simulator = Simulator(self.grid, pipeline.stage("simulation"), self.seed, self.occluders)
        self._memory: dict[int, State] = {}
        self.cache = None
        self.notice = ""
        self.fitted: list[str] = []  # how a scenario was fitted to an imported building (core.scenario)
        if cache_dir is not None:
            from .cache import FrameCache, pipeline_hash

            self.cache = FrameCache(cache_dir, pipeline_hash(pipeline, self.seed, cache_extra), self.grid.n)
            if self.cache.outdated:
                # frames of other parameters are never served: they move aside as a generation, and the
                # current parameters' own earlier frames come back when they were kept
                reason = self.cache.status()["reason"]
                moved = self.cache.switch_generation()
                self.notice = f"cache {cache_dir} was made with other parameters ({reason}); " + (
                    moved or "starting anew")

    # ------------------------------------------------------------------ frames
    def initial(self) -> State:
        """Frame 0: the fresh state with semantics applied and the steps' init hooks (weak points)."""
        from .semantics.cover import forget

        try:
            state = initial_state(self.grid, self.model.mesh, self.pipeline.stage("semantics"))
            return self.simulator.initialize(state)
        finally:
            forget(self.grid)  # the grid's quarters (semantics and weak spots) are not needed after frame 0

    def _load(self, frame: int) -> State | None:
        if frame in self._memory:
            return self._memory[frame]
        if self.cache is not None:
            return self.cache.read(frame)
        return None

    def _store(self, frame: int, state: State) -> None:
        if self.cache is not None:
            self.cache.write(frame, state)
            self._memory = {frame: state}  # keep only the newest in memory when a disk cache exists
        else:
            self._memory[frame] = state

    def state(self, frame: int, progress: Callable[[int, float], None] | None = None) -> State:
        """The state of ``frame`` (>= 0): loaded when cached, else simulated from the last good frame.

        ``progress(frame, seconds)`` is called after each simulated frame.
        """
        if frame < FRAME0:
            raise ProcAgeError(f"frame {frame} is before the first frame {FRAME0}")
        got = self._load(frame)
        if got is not None:
            return got
        start, state = self._resume_point(frame)
        if state is None:
            state = self.initial()
            self._store(FRAME0, state)
            start = FRAME0
        for f in range(start + 1, frame + 1):
            t0 = time.perf_counter()
            state = self.simulator.step(state, f)
            self._store(f, state)
            if progress is not None:
                progress(f, time.perf_counter() - t0)
        return state

    def _resume_point(self, frame: int) -> tuple[int, State | None]:
        best = max((f for f in self._memory if f <= frame), default=None)
        if self.cache is not None:
            got = self.cache.load_last_good(frame)
            if got is not None and (best is None or got[0] > best):
                return got
        if best is not None:
            return best, self._memory[best]
        return FRAME0, None


def frame_stats(grid: GridModel, state: State) -> dict:
    """Per-group statistics of one frame (docs/DEVELOPING.md, "The pipeline"): for each grid symbol and "all":
    points, destroyed (fraction with composite >= 1) and the mean of every layer of :data:`STATS_LAYERS`."""
    sym = grid.symbol
    k = len(grid.symbols)
    counts = np.bincount(sym, minlength=k)
    destroyed = np.bincount(sym, weights=(state.composite >= 1.0).astype(np.float64), minlength=k)
    means = {name: np.bincount(sym, weights=getattr(state, name).astype(np.float64), minlength=k)
             for name in STATS_LAYERS}
    groups = {}
    for i, name in enumerate(grid.symbols):
        c = int(counts[i])
        if c == 0:
            continue
        groups[name] = {"points": c, "destroyed": float(destroyed[i] / c),
                        **{m: float(v[i] / c) for m, v in means.items()}}
    n = max(grid.n, 1)
    all_ = {"points": int(grid.n), "destroyed": float(destroyed.sum() / n),
            **{m: float(v.sum() / n) for m, v in means.items()}}
    return {"groups": groups, "all": all_}
