"""The simulation state: float32 layers over the grid points (thesis 4.2 "Attributes", and beyond it).

The thesis' four layers come first — ``rain`` (the moisture the material holds), ``shield``, ``support``,
``composite`` — then the layers of the water budget and of the weathering marks: ``runoff`` (the water that
ran over a point in the last frame), ``stain`` (dirt the running water left behind) and ``growth`` (moss and
lichen). The cache, the stats and the Blender attributes carry every layer of :data:`LAYERS`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

LAYERS = ("rain", "shield", "support", "composite", "runoff", "stain", "growth")
"""Every state layer, in storage order (cache payload rows, stats keys, Blender point attributes)."""

THESIS_LAYERS = LAYERS[:4]
"""The layers of thesis 4.2; the others start at 0 when a state is built from these alone."""


@dataclass
class State:
    """Per-point layers, each (N,) float32.

    rain : moisture held by the material, >= 0 (water volume per point: see core/simulation/rain_cast.py);
    shield, support, composite : in [0, 1] (composite 1 = destroyed);
    runoff : water that ran over the point in the last frame, >= 0 (same unit as rain);
    stain, growth : in [0, 1].
    ``State(rain, shield, support, composite)`` leaves the later layers at zeros.
    """

    rain: np.ndarray
    shield: np.ndarray
    support: np.ndarray
    composite: np.ndarray
    runoff: np.ndarray | None = None
    stain: np.ndarray | None = None
    growth: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.rain)
        for f in fields(self)[len(THESIS_LAYERS):]:
            if getattr(self, f.name) is None:
                setattr(self, f.name, np.zeros(n, np.float32))

    @classmethod
    def initial(cls, n: int, shield: float = 1.0, support: float = 0.0) -> State:
        """A fresh state: dry, fully shielded (by default), unsupported, undamaged, clean."""
        return cls(np.zeros(n, np.float32), np.full(n, shield, np.float32), np.full(n, support, np.float32),
                   np.zeros(n, np.float32))

    @property
    def n(self) -> int:
        """Number of points N."""
        return len(self.rain)

    def layer(self, name: str) -> np.ndarray:
        """The (N,) float32 array of layer ``name``."""
        if name not in LAYERS:
            raise KeyError(f"unknown layer {name!r}; layers are {', '.join(LAYERS)}")
        return getattr(self, name)

    def copy(self) -> State:
        """A deep copy."""
        return State(*(getattr(self, k).copy() for k in LAYERS))

    def stack(self) -> np.ndarray:
        """(len(LAYERS), N) float32 array of the layers in LAYERS order."""
        return np.stack([getattr(self, k) for k in LAYERS])

    def destroyed(self) -> np.ndarray:
        """(N,) bool points with composite >= 1."""
        return self.composite >= 1.0
