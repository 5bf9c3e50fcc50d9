"""Panel hooks: what other modules draw at the end of a ProcAge panel.

Every panel of ``ui/panels.py`` calls, after its own content, the hook ``fn(layout, context, obj)`` of its
name — one of :data:`PANELS` — where ``obj`` is the building object (the active object, or the building a
grid object belongs to). A module offers a hook explicitly, in its ``register()``, with
:func:`provide` (and takes it back in ``unregister()`` with :func:`withdraw`); e.g. ``ops/sim.py`` provides
the grid, semantics, simulation and aging hooks and ``timeline/bake.py`` the cache hook. A script or a test
may put its own function in front of a provided one with :func:`set_hook` (kept in :data:`HOOKS`).
"""

from __future__ import annotations

import traceback
from collections.abc import Callable
from typing import Any

Hook = Callable[[Any, Any, Any], None]

PANELS = ("building", "grid", "semantics", "simulation", "cache", "aging", "display")
"""The panels that call a hook, by hook name."""

HOOKS: dict[str, Hook] = {}
"""Hooks set with :func:`set_hook`: they take the place of the provided ones."""

_PROVIDED: dict[str, Hook] = {}


def _check(panel: str) -> None:
    if panel not in PANELS:
        raise KeyError(f"no panel hook {panel!r}; panels are {', '.join(PANELS)}")


def provide(panel: str, fn: Hook) -> None:
    """Offer ``fn`` as the hook of ``panel`` (from a module's ``register()``)."""
    _check(panel)
    _PROVIDED[panel] = fn


def withdraw(panel: str, fn: Hook) -> None:
    """Take back the hook :func:`provide` offered (when it is still ``fn``)."""
    if _PROVIDED.get(panel) is fn:
        del _PROVIDED[panel]


def set_hook(panel: str, fn: Hook | None) -> None:
    """Set (or with None remove) a hook of a panel ("simulation", "cache", …) in front of the provided one."""
    _check(panel)
    if fn is None:
        HOOKS.pop(panel, None)
    else:
        HOOKS[panel] = fn


def hook(panel: str) -> Hook | None:
    """The hook of ``panel``: the one set with :func:`set_hook`, else the provided one, else None."""
    return HOOKS.get(panel) or _PROVIDED.get(panel)


def call(panel: str, layout: Any, context: Any, obj: Any) -> bool:
    """Draw the hook of ``panel`` (a failing hook draws an error label instead of hiding the rest of the panel);
    False when the panel has no hook."""
    fn = hook(panel)
    if fn is None:
        return False
    try:
        fn(layout, context, obj)
    except Exception as exc:  # a failing hook must not hide the rest of the panel
        traceback.print_exc()
        layout.label(text=f"{panel}: {type(exc).__name__}: {exc}"[:120], icon="ERROR")
    return True
