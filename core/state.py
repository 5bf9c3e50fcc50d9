"""The simulation state: four float32 layers over the grid points (thesis 4.2 "Attributes")."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LAYERS = ("rain", "shield", "support", "composite")


@dataclass
class State:
    """Per-point layers, each (N,) float32.

    rain : humidity >= 0; shield, support, composite : in [0, 1] (composite 1 = destroyed).
    """

    rain: np.ndarray
    shield: np.ndarray
    support: np.ndarray
    composite: np.ndarray

    @classmethod
    def initial(cls, n: int, shield: float = 1.0, support: float = 0.0) -> State:
        """A fresh state: dry, fully shielded (by default), unsupported, undamaged."""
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
        """(4, N) float32 array of the layers in LAYERS order."""
        return np.stack([getattr(self, k) for k in LAYERS])

    def destroyed(self) -> np.ndarray:
        """(N,) bool points with composite >= 1."""
        return self.composite >= 1.0
