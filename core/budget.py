"""Memory budgets: what a step is estimated to need, in bytes, checked before it allocates anything."""

from __future__ import annotations

import os

GRID_BYTES_PER_POINT = 512
"""Peak bytes per grid point while a grid is built (measured about 410 at 0.2–1.4 million points)."""
DEFAULT_FRACTION = 0.5
"""Share of the machine's memory a step may plan to use when no limit is given."""


def machine_memory() -> int:
    """Bytes of physical memory of this machine (8 GiB when the platform does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8 << 30


def memory_limit(gigabytes: float = 0.0) -> int:
    """The budget in bytes: ``gigabytes`` (GiB) when positive, else :data:`DEFAULT_FRACTION` of the machine."""
    if gigabytes and gigabytes > 0:
        return int(gigabytes * (1 << 30))
    return int(DEFAULT_FRACTION * machine_memory())


def gib(n_bytes: float) -> str:
    """``n_bytes`` as a short text in GiB or MiB."""
    return f"{n_bytes / (1 << 30):.1f} GiB" if n_bytes >= 1 << 30 else f"{n_bytes / (1 << 20):.0f} MiB"
