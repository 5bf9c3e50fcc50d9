"""Change listeners of the generated properties: who is told when a parameter changes, and bulk edits that tell
no one.

Every generated property (``ui/schema_props.py``, the section rows of ``ui/sections.py``) has :func:`changed`
as its update callback; it calls the listeners (``ui/props.py`` turns that into the change hooks of an
object) unless a :func:`suspended` block is running.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

_listeners: list[Callable[[Any, Any], None]] = []
_suspend = 0


def add_listener(fn: Callable[[Any, Any], None]) -> None:
    """Call ``fn(changed_struct, context)`` after any generated property changes (not while suspended)."""
    if fn not in _listeners:
        _listeners.append(fn)


def remove_listener(fn: Callable[[Any, Any], None]) -> None:
    """Stop calling ``fn``."""
    if fn in _listeners:
        _listeners.remove(fn)


@contextlib.contextmanager
def suspended() -> Iterator[None]:
    """No listener is called inside this block (bulk edits such as loading a preset)."""
    global _suspend
    _suspend += 1
    try:
        yield
    finally:
        _suspend -= 1


def is_suspended() -> bool:
    """True inside :func:`suspended`."""
    return _suspend > 0


def changed(self: Any, context: Any) -> None:
    """The update callback of every generated property: call the listeners (not while suspended)."""
    if _suspend:
        return
    for fn in list(_listeners):
        fn(self, context)
