"""Selection by symbol name: a mask of the items (faces, grid points, instances) whose symbol is wanted.

Items carry an int symbol id into a table of names; ``"*"`` among the names selects every item, and names
not in the table select nothing.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np


def name_list(names: str | Iterable[str]) -> list[str]:
    """``names`` as a list (one string is one name)."""
    return [names] if isinstance(names, str) else list(names)


def name_table(table: Sequence[str], names: str | Iterable[str]) -> np.ndarray:
    """(len(table),) bool: which entries of the name ``table`` are among ``names`` (``"*"`` matches all)."""
    wanted = set(name_list(names))
    if "*" in wanted:
        return np.ones(len(table), dtype=bool)
    return np.array([s in wanted for s in table], dtype=bool)


def symbol_mask(ids: np.ndarray, table: Sequence[str], names: str | Iterable[str]) -> np.ndarray:
    """(K,) bool: items whose symbol id ``ids`` (K,) int indexes a name of ``table`` among ``names``.

    ``"*"`` selects every item; ids outside the table select nothing."""
    names = name_list(names)
    if "*" in names:
        return np.ones(len(ids), dtype=bool)
    return table_mask(ids, name_table(table, names))


def table_mask(ids: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """(K,) bool ``wanted[ids]`` for the ids (K,) int inside the (T,) bool table, False for the others."""
    out = np.zeros(len(ids), dtype=bool)
    if len(wanted) == 0:
        return out
    valid = (ids >= 0) & (ids < len(wanted))
    if valid.all():
        return wanted[ids]
    out[valid] = wanted[ids[valid]]
    return out


def encode_names(names: Sequence[str]) -> tuple[np.ndarray, list[str]]:
    """``(ids (K,) int32, table)``: per-item names as ids into their sorted distinct ``table``."""
    table = sorted(set(names))
    if not table:
        return np.zeros(0, np.int32), [""]
    ids = np.searchsorted(np.array(table, dtype=object), np.asarray(names, dtype=object))
    return ids.astype(np.int32), table
