"""The simulator: runs the user's simulation steps, in the user's order, from one frame to the next.

``Simulator(grid, nodes, seed, occluders)`` takes the enabled nodes of stage ``"simulation"`` from
``nodes`` (others are ignored), checks once that each is a registered step whose schema declares only
existing layers and whose parameters are valid, and then

- ``initialize(state)`` runs the frame-0 hooks (weak points start damaged);
- ``step(state, frame)`` computes frame ``frame`` from frame ``frame - 1``: a copy of ``state`` is
  handed to each step in turn (in place), the input is left untouched.

The result is a function of ``(state, seed, frame)`` and the parameters only: step ``k`` draws its
random numbers from ``SeedSequence([seed, frame, k])`` and its cache holds only data derived from the
geometry and the set of destroyed points, so a frame reached by stepping, by resuming or after a
restart is bit-identical. The order is not changed; the recommended one is
ruin_shield → rain_cast → cascade → corrode → collapse (:data:`RECOMMENDED_ORDER`).

With ``check=True`` (the default) every step runs on a guarded view of the state: a layer outside the
step's declared reads and writes cannot be read, a layer outside its writes cannot be written, and
written layers must stay (N,) float32. The guard adds a few array views per step, nothing per point.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import GeometryError, NonFiniteError, ParameterError
from ..grid import GridModel
from ..mesh import Mesh
from ..schema import Node, NodeSchema, enabled_nodes, get_node_type
from .state import LAYERS, State
from .step import CHECK_HOOKS, INIT_HOOKS, StepContext, StepDeclarationError, check_params, check_schema

RECOMMENDED_ORDER = ("ruin_shield", "rain_cast", "cascade", "corrode", "collapse")


def make_node(node_type: str, enabled: bool = True, **values: Any) -> Node:
    """A :class:`~core.schema.Node` of ``node_type`` with ``values`` checked by its schema (ProblemList)."""
    return Node(node_type, get_node_type(node_type).schema.make(**values), enabled)


def default_nodes(**overrides: dict[str, Any]) -> list[Node]:
    """The five steps in the recommended order with default parameters; ``overrides`` maps a step type
    to parameter values, e.g. ``default_nodes(rain_cast={"amount": 0.5})``."""
    return [make_node(t, **overrides.get(t, {})) for t in RECOMMENDED_ORDER]


def _finite(state: State) -> bool:
    """True when every layer of ``state`` is finite (about 2 % of a frame's time at 10⁶ points)."""
    return all(np.isfinite(getattr(state, name)).all() for name in LAYERS)


def _brief(table: dict) -> str:
    text = ", ".join(f"{k} = {v!r}" for k, v in table.items() if k != "type")
    return text if len(text) <= 120 else text[:117] + "…"


class GuardedState(State):
    """A view of a :class:`State` that enforces one step's declared reads and writes.

    Reading a layer outside ``reads | writes`` raises :class:`StepDeclarationError`; layers outside
    ``writes`` are handed out as read-only views (an in-place write raises) and cannot be reassigned.
    """

    def __init__(self, inner: State, node_type: str, reads: tuple[str, ...], writes: tuple[str, ...]) -> None:
        object.__setattr__(self, "_inner", inner)
        object.__setattr__(self, "_node_type", node_type)
        object.__setattr__(self, "_reads", frozenset(reads) | frozenset(writes))
        object.__setattr__(self, "_writes", frozenset(writes))

    def __getattribute__(self, key: str) -> Any:
        if key in LAYERS:
            allowed = object.__getattribute__(self, "_reads")
            name = object.__getattribute__(self, "_node_type")
            if key not in allowed:
                raise StepDeclarationError(f"step {name!r} reads layer {key!r} but its schema declares "
                                           f"reads={sorted(allowed)}")
            arr = getattr(object.__getattribute__(self, "_inner"), key)
            if key not in object.__getattribute__(self, "_writes"):
                arr = arr.view()
                arr.flags.writeable = False
            return arr
        return object.__getattribute__(self, key)

    def __setattr__(self, key: str, value: Any) -> None:
        if key in LAYERS:
            if key not in object.__getattribute__(self, "_writes"):
                name = object.__getattribute__(self, "_node_type")
                raise StepDeclarationError(f"step {name!r} assigns layer {key!r} but its schema declares "
                                           f"writes={sorted(object.__getattribute__(self, '_writes'))}")
            setattr(object.__getattribute__(self, "_inner"), key, value)
            return
        object.__setattr__(self, key, value)

    @property
    def n(self) -> int:
        """Number of points N (needs no layer access)."""
        return object.__getattribute__(self, "_inner").n


class Simulator:
    """Runs a list of simulation nodes on a grid, frame after frame (see the module docstring).

    Parameters
    ----------
    grid : GridModel
    nodes : list[Node]
        The pipeline's nodes; the enabled ones of stage "simulation" are the steps, in this order.
    seed : int
    occluders : Mesh or None
        Static extra geometry that blocks rain.
    check : bool
        Run steps on a :class:`GuardedState` (declared reads/writes enforced).
    """

    def __init__(self, grid: GridModel, nodes: list[Node], seed: int, occluders: Mesh | None = None,
                 check: bool = True) -> None:
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ParameterError(f"seed = {seed!r}: expected a whole number >= 0")
        if occluders is not None and not isinstance(occluders, Mesh):
            raise GeometryError(f"occluders = {type(occluders).__name__}: expected a Mesh or None")
        self.grid = grid
        self.seed = int(seed)
        self.occluders = occluders
        self.check = check
        self.steps: list[tuple[Node, NodeSchema, Any]] = []
        for node, nt in enabled_nodes(nodes, "simulation"):
            check_schema(nt.schema)
            check_params(nt.schema, node.params)
            hook = CHECK_HOOKS.get(node.type)
            if hook is not None:
                hook(grid, node.params)
            self.steps.append((node, nt.schema, nt.run))
        self.caches: list[dict[str, Any]] = [{} for _ in self.steps]

    @property
    def order(self) -> list[str]:
        """The step types in the order they run."""
        return [node.type for node, _, _ in self.steps]

    def _check_state(self, state: State, what: str) -> None:
        for k in LAYERS:
            a = getattr(state, k)
            if not isinstance(a, np.ndarray) or a.shape != (self.grid.n,) or a.dtype != np.float32:
                desc = f"{a.dtype}{a.shape}" if isinstance(a, np.ndarray) else type(a).__name__
                raise GeometryError(f"{what}.{k} is {desc}: expected ({self.grid.n},) float32 for this grid")

    def _run(self, fn: Any, schema: NodeSchema, node: Node, k: int, state: State, frame: int) -> None:
        ctx = StepContext.make(self.seed, frame, k, self.occluders, self.caches[k], node.type)
        if not self.check:
            fn(ctx, self.grid, state, node.params)
            return
        guarded = GuardedState(state, node.type, schema.reads, schema.writes)
        try:
            fn(ctx, self.grid, guarded, node.params)
        except ValueError as exc:
            if "read-only" in str(exc):
                raise StepDeclarationError(f"step {node.type!r} writes a layer outside its declared "
                                           f"writes={list(schema.writes)}") from exc
            raise
        self._check_state(state, f"after step {node.type!r}, state")

    def initialize(self, state: State) -> State:
        """Frame 0: a copy of ``state`` with every step's init hook applied (in order)."""
        self._check_state(state, "state")
        out = state.copy()
        for k, (node, schema, _) in enumerate(self.steps):
            hook = INIT_HOOKS.get(node.type)
            if hook is not None:
                self._run(hook, schema, node, k, out, 0)
        return out

    def step(self, state: State, frame: int) -> State:
        """Frame ``frame`` (>= 1) computed from ``state`` (frame ``frame - 1``); ``state`` is not modified."""
        if isinstance(frame, bool) or not isinstance(frame, int | np.integer) or frame < 1:
            raise ParameterError(f"frame = {frame!r}: expected a whole number >= 1")
        self._check_state(state, "state")
        out = state.copy()
        for k, (node, schema, fn) in enumerate(self.steps):
            self._run(fn, schema, node, k, out, int(frame))
        if not _finite(out):
            self._name_non_finite(state, int(frame))
        return out

    def _name_non_finite(self, state: State, frame: int) -> None:
        """Re-run ``frame`` from ``state`` step by step (the same numbers: steps are deterministic) and raise
        NonFiniteError naming the first step whose output is not finite."""
        out = state.copy()
        for k, (node, schema, fn) in enumerate(self.steps):
            self._run(fn, schema, node, k, out, frame)
            bad = [name for name in schema.writes if not np.isfinite(getattr(out, name)).all()]
            if bad:
                n = int((~np.isfinite(getattr(out, bad[0]))).sum())
                raise NonFiniteError(f"frame {frame}: step {node.type!r} (node {k + 1} of the simulation) made "
                                     f"{n} values of {bad[0]!r} non-finite (NaN or infinite): check its "
                                     f"parameters ({_brief(node.schema.to_table(node.params))})")
        raise NonFiniteError(f"frame {frame}: the state is not finite")

    def run(self, state: State, frames: int, start: int = 1) -> State:
        """Step from ``start`` to ``start + frames - 1``; returns the last state."""
        for f in range(start, start + frames):
            state = self.step(state, f)
        return state
