"""Geometry selection by symbol lists (thesis 4.3, 5.3.2 "Select Geometry": the type A/B/C split).

Every aging node names what it ages by symbols: facade faces by their symbol, inserted instances by
their symbol or their asset name ("tile", "window", "beam"). ``"*"`` selects everything.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from ..geom.select import name_list, name_table, symbol_mask, table_mask
from ..grammar.model import Inserts
from ..mesh import Mesh


def select_faces(mesh: Mesh, names: str | Iterable[str]) -> np.ndarray:
    """(F,) bool faces of ``mesh`` whose symbol is one of ``names`` ("*" = all)."""
    return symbol_mask(mesh.symbol, mesh.symbols, names)


def select_instances(inserts: Inserts, symbols: list[str], names: str | Iterable[str]) -> np.ndarray:
    """(I,) bool instances whose symbol (in the table ``symbols``) or asset name is one of ``names``."""
    names = name_list(names)
    if inserts.n == 0:
        return np.zeros(0, dtype=bool)
    if "*" in names:
        return np.ones(inserts.n, dtype=bool)
    return (table_mask(inserts.symbol, name_table(symbols, names))
            | table_mask(inserts.asset, name_table(inserts.names, names)))
