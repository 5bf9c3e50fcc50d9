"""Geometry selection by symbol lists (thesis 4.3, 5.3.2 "Select Geometry": the type A/B/C split).

Every aging node names what it ages by symbols: facade faces by their symbol, inserted instances by
their symbol or their asset name ("tile", "window", "beam"). ``"*"`` selects everything.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from ..grammar.model import Inserts
from ..mesh import Mesh


def _names(names: str | Iterable[str]) -> list[str]:
    return [names] if isinstance(names, str) else list(names)


def select_faces(mesh: Mesh, names: str | Iterable[str]) -> np.ndarray:
    """(F,) bool faces of ``mesh`` whose symbol is one of ``names`` ("*" = all)."""
    names = _names(names)
    if "*" in names:
        return np.ones(mesh.n_faces, dtype=bool)
    wanted = set(names)
    table = np.array([s in wanted for s in mesh.symbols], dtype=bool)  # per symbol: one gather per face
    return table[mesh.symbol] if len(table) else np.zeros(mesh.n_faces, dtype=bool)


def select_instances(inserts: Inserts, symbols: list[str], names: str | Iterable[str]) -> np.ndarray:
    """(I,) bool instances whose symbol (in the table ``symbols``) or asset name is one of ``names``."""
    names = _names(names)
    if inserts.n == 0:
        return np.zeros(0, dtype=bool)
    if "*" in names:
        return np.ones(inserts.n, dtype=bool)
    wanted = set(names)
    sym_ok = np.array([s in wanted for s in symbols], dtype=bool)
    asset_ok = np.array([a in wanted for a in inserts.names], dtype=bool)
    sel = np.zeros(inserts.n, dtype=bool)
    if len(sym_ok):
        valid = (inserts.symbol >= 0) & (inserts.symbol < len(sym_ok))
        sel[valid] |= sym_ok[inserts.symbol[valid]]
    if len(asset_ok):
        valid = (inserts.asset >= 0) & (inserts.asset < len(asset_ok))
        sel[valid] |= asset_ok[inserts.asset[valid]]
    return sel
