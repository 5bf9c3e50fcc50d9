"""The simulation step framework: how a step is declared, what it receives, how its parameters are checked.

A step is one module. It declares a :class:`~core.schema.NodeSchema` of stage ``"simulation"`` whose
``reads``/``writes`` name the state layers it uses, and registers its function with :func:`step`::

    SCHEMA = NodeSchema("my_step", "simulation", "My step", "…", (Param(…),),
                        reads=("rain",), writes=("composite",))

    @step(SCHEMA)
    def my_step(ctx: StepContext, grid: GridModel, state: State, params) -> None:
        ...  # in place on state's declared layers

Optional hooks registered alongside: :func:`on_init` (frame 0, e.g. weak points start damaged) and
:func:`on_check` (parameter checks beyond the schema's kinds and bounds, run once when a
:class:`~core.simulation.simulator.Simulator` is built). The package ``__init__`` imports the module.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ParameterError, ProcAgeError
from ..mesh import Mesh
from ..schema import VALIDATORS, NodeSchema, register
from .state import LAYERS

REFERENCE_CELL = 0.1
"""Cell size (m) at which grid-size factors are 1: rates given at this resolution hold at any other."""

INIT_HOOKS: dict[str, Callable[..., None]] = {}
"""Frame-0 hooks by node type: ``fn(ctx, grid, state, params) -> None`` (in place)."""

CHECK_HOOKS: dict[str, Callable[..., None]] = {}
"""Parameter checks by node type: ``fn(grid, params) -> None``, raising :class:`ParameterError`."""


class StepDeclarationError(ProcAgeError):
    """A step touched a state layer its schema does not declare (or declared a layer that does not exist)."""


@dataclass
class StepContext:
    """What a step receives besides the grid, the state and its parameters.

    Attributes
    ----------
    seed, frame, step_index : int
        The run seed, the frame being computed (0 for init hooks) and the step's position among the
        simulator's steps.
    rng : numpy.random.Generator
        Seeded from ``SeedSequence([seed, frame, step_index])``: the only source of randomness.
    occluders : Mesh or None
        Extra geometry that blocks rain (a protective wall, neighbouring buildings), static.
    cache : dict
        Private to this step of this simulator, kept across frames: for data that only depends on
        geometry and on the set of destroyed points (rain shadow maps, cascade levels, scratch
        buffers). A step must give the same result with an empty cache (a restart).
    node_type : str
    """

    seed: int
    frame: int
    step_index: int
    rng: np.random.Generator
    occluders: Mesh | None = None
    cache: dict[str, Any] = field(default_factory=dict)
    node_type: str = ""

    @classmethod
    def make(cls, seed: int, frame: int, step_index: int, occluders: Mesh | None = None,
             cache: dict[str, Any] | None = None, node_type: str = "") -> StepContext:
        """A context with its generator seeded from ``(seed, frame, step_index)``."""
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(frame), int(step_index)]))
        return cls(int(seed), int(frame), int(step_index), rng, occluders, {} if cache is None else cache, node_type)


def check_schema(schema: NodeSchema) -> None:
    """Raise :class:`StepDeclarationError` unless ``schema`` is a simulation step with valid layer names."""
    if schema.stage != "simulation":
        raise StepDeclarationError(f"step {schema.type!r}: stage is {schema.stage!r}, expected 'simulation'")
    for what, names in (("reads", schema.reads), ("writes", schema.writes)):
        bad = [n for n in names if n not in LAYERS]
        if bad:
            raise StepDeclarationError(f"step {schema.type!r}: {what} names unknown layer(s) {bad}; "
                                       f"layers are {', '.join(LAYERS)}")


def step(schema: NodeSchema) -> Callable[[Callable[..., None]], Callable[..., None]]:
    """Decorator: register ``fn(ctx, grid, state, params) -> None`` as the simulation step of ``schema``."""
    check_schema(schema)
    return register(schema)


def on_init(schema: NodeSchema) -> Callable[[Callable[..., None]], Callable[..., None]]:
    """Decorator: register the frame-0 hook ``fn(ctx, grid, state, params) -> None`` of ``schema``'s step.

    The hook may touch only the layers the schema declares, like the step itself.
    """

    def deco(fn: Callable[..., None]) -> Callable[..., None]:
        INIT_HOOKS[schema.type] = fn
        return fn

    return deco


def on_check(schema: NodeSchema) -> Callable[[Callable[..., None]], Callable[..., None]]:
    """Decorator: register ``fn(grid, params) -> None`` that raises :class:`ParameterError` for bad values.

    It runs when a simulator is built and, with ``grid=None``, when a preset is loaded (so a check that
    needs the grid must accept None and skip that part)."""

    def deco(fn: Callable[..., None]) -> Callable[..., None]:
        CHECK_HOOKS[schema.type] = fn
        VALIDATORS[schema.type] = lambda params: fn(None, params)  # the checks need no grid: presets run them
        return fn

    return deco


def unit_direction(node_type: str, name: str, value: Any, up: bool) -> np.ndarray:
    """``value`` (3 numbers) as a unit vector (3,) float64; raises ParameterError naming ``node_type.name``
    unless it points up (``up``: z > 0, toward the sky) or down (z < 0, as rain falls)."""
    d = np.asarray(value, dtype=np.float64)
    norm = float(np.linalg.norm(d))
    z = d[2] if up else -d[2]
    if not norm > 0 or z <= 1e-9 * norm:
        raise bad_param(node_type, name, tuple(value), "a direction toward the sky (a vector with z > 0)" if up
                        else "a direction pointing down (a vector with z < 0)")
    return d / norm


def bad_param(node_type: str, name: str, value: Any, expected: str) -> ParameterError:
    """The error for parameter ``name`` of ``node_type`` holding ``value``: names both and what was expected."""
    return ParameterError(f"{node_type}.{name} = {value!r}: expected {expected}")


def check_params(schema: NodeSchema, params: Any) -> None:
    """Check every parameter value against its :class:`~core.schema.Param` (kind, bounds, choices).

    Parameter instances built directly (not through a preset) skip the schema's coercion; this catches
    them. Raises :class:`ParameterError` naming the first bad parameter and its value.
    """
    if not isinstance(params, schema.params_class):
        raise ParameterError(f"{schema.type}: parameters are a {type(params).__name__}, expected "
                             f"{schema.params_class.__name__}")
    for p in schema.params:
        value = getattr(params, p.name)
        try:
            p.coerce(_plain(value))
        except ValueError as exc:
            raise bad_param(schema.type, p.name, _plain(value), str(exc)) from None


def _plain(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    return v
