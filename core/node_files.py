"""The files a node reads: a material preset, a detail model. Presets resolve relative paths in them against
the preset that names them; the frame cache hashes the files' contents (``core.cache.pipeline_hash``)."""

from __future__ import annotations

from collections.abc import Callable

from .schema import NodeSchema

FILE_PARAMS: dict[str, tuple[str, Callable[[str], str | None]]] = {}
"""Node type → (its parameter that names a file, ``resolve(value) -> path or None``): the files a node reads
(a material preset, a detail model). Presets resolve relative paths in it against the preset that names
them; the frame cache hashes the files' contents."""


def reads_file(schema: NodeSchema, param: str) -> Callable[[Callable[[str], str | None]], Callable[[str], str | None]]:
    """Decorator: ``fn(value) -> path or None`` resolves the file that ``schema``'s parameter ``param`` names
    (None for a built-in name such as a procedural asset)."""
    if not any(p.name == param for p in schema.params):
        raise ValueError(f"{schema.type} has no parameter {param!r}")

    def deco(fn: Callable[[str], str | None]) -> Callable[[str], str | None]:
        FILE_PARAMS[schema.type] = (param, fn)
        return fn

    return deco


def looks_like_path(value: str) -> bool:
    """True when a file-naming parameter's value is a path rather than a preset or built-in name."""
    return "/" in value or "\\" in value or "." in value.rsplit("/", 1)[-1]
