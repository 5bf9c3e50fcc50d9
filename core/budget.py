"""Memory budgets: what a step is estimated to need, in bytes, checked before it allocates anything.

Every estimate is a count the step can make cheaply (grid points, split pieces, realized faces, refined
aging pieces) times a peak number of bytes per item measured on the shipped presets; a step whose
estimate exceeds its node's ``max_memory`` (GiB; 0 = :data:`DEFAULT_FRACTION` of the machine's memory)
is refused with the estimate and a size that fits, before any array of that size exists.
"""

from __future__ import annotations

import os

from .schema import Param

GRID_BYTES_PER_POINT = 512
"""Peak bytes per grid point while a grid is built (measured about 410 at 0.2–1.4 million points)."""
SPLIT_BYTES_PER_PIECE = 2560
"""Peak bytes per piece while a grammar split or repeat cuts faces (measured 2.1–2.3 KB at 10⁴–2×10⁵ pieces)."""
REALIZED_BYTES_PER_FACE = 320
"""Peak bytes per face of a realized model (instances placed; measured about 280 at 1.4×10⁶ faces)."""
AGED_BYTES_PER_FACE = 1024
"""Peak bytes per realized face of an aged model with its plan and shell, before refinement (measured about
1 KB on the mudbrick house: 3×10⁴ faces, 31 MB)."""
DEEPENING_BYTES_PER_PIECE = 1024
"""Peak bytes per piece deepening's ``resolution`` cuts (measured about 630 with the shell at 7×10⁴ pieces)."""
PEELING_BYTES_PER_PIECE = 4096
"""Peak bytes per piece peeling's ``resolution`` cuts, its four potential side walls included (measured about
3.2 KB with the shell at 7×10⁴ pieces)."""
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


def max_memory_param(what: str) -> Param:
    """The ``max_memory`` parameter (GiB, 0 = the default budget) of a node whose ``what`` is estimated."""
    return Param("max_memory", "float", 0.0, f"Refuse {what} estimated to need more memory than this, in GiB "
                 f"(0 = half of this machine's memory)", min=0.0, max=1e6)


def gib(n_bytes: float) -> str:
    """``n_bytes`` as a short text in TiB, GiB or MiB."""
    if n_bytes >= 1 << 40:
        return f"{n_bytes / (1 << 40):.1f} TiB"
    return f"{n_bytes / (1 << 30):.1f} GiB" if n_bytes >= 1 << 30 else f"{n_bytes / (1 << 20):.0f} MiB"
