"""Split sizes and sections (CGA): what a ``size`` or ``sections`` parameter of :mod:`core.schema` holds.

A size is a number of metres, a floating weight ``"~x"`` (the thesis' ``"xr"``) or a fraction of the scope
``"'x"``; a section is one successor of a split (its size and symbol), or CGA's repeat group ``{…}*``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

_SNUM = r"([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)"
_REL_RE = re.compile(rf"^\s*(?:~\s*{_SNUM}?|{_SNUM}\s*r)\s*$")
_FRAC_RE = re.compile(rf"^\s*'\s*{_SNUM}\s*$")
_SIZE_TEXT = "a size is a number of metres, a floating weight such as '~1' (or '1r') or a fraction such as \"'0.5\""


@dataclass(frozen=True)
class Size:
    """A split size (CGA): ``value`` metres when absolute, a floating weight when ``relative`` (``~x``, the
    thesis' ``xr``), a fraction of the scope's length when ``fraction`` (``'x``)."""

    value: float
    relative: bool = False
    fraction: bool = False

    def __str__(self) -> str:
        if self.fraction:
            return f"'{self.value:g}"
        return f"{self.value:g}r" if self.relative else f"{self.value:g}"


def parse_size(value: Any, positive: bool = True) -> Size:
    """Read a size from a number (metres) or a string such as ``"~1"``, ``"2.5r"``, ``"'0.5"`` or ``"0.8"``.

    ``positive`` False also accepts sizes of zero or less (split sections: CGA does not generate them).
    Raises ValueError with a short reason when the value is not a finite size (or not positive).
    """
    if isinstance(value, Size):
        size = value
    elif isinstance(value, bool):
        raise ValueError(_SIZE_TEXT)
    elif isinstance(value, int | float):
        size = Size(float(value))
    elif isinstance(value, str):
        m = _REL_RE.match(value)
        f = _FRAC_RE.match(value)
        if m:
            w = m.group(1) if m.group(1) is not None else m.group(2)
            size = Size(float(w) if w is not None else 1.0, True)
        elif f:
            size = Size(float(f.group(1)), fraction=True)
        else:
            try:
                size = Size(float(value))
            except ValueError:
                raise ValueError(_SIZE_TEXT) from None
    else:
        raise ValueError(_SIZE_TEXT)
    if not math.isfinite(size.value):
        raise ValueError("sizes must be finite")
    if positive and size.value <= 0.0:
        raise ValueError("sizes must be positive and finite")
    return size


@dataclass(frozen=True)
class Section:
    """One successor of a split: its size and the symbol it gets ("" keeps the predecessor's).

    ``repeat`` non-empty makes the item CGA's repeat group ``{…}*`` of those sections (``size`` and
    ``symbol`` are then unused): it is repeated along the room the other sections leave."""

    size: Size
    symbol: str = ""
    repeat: tuple[Section, ...] = ()
