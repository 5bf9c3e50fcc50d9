"""Building references: ``FILE`` or ``FILE#ID``, and which files are meshes rather than TOML presets."""

from __future__ import annotations

MESH_SUFFIXES = (".json", ".obj", ".ply")


def split_reference(ref: str) -> tuple[str, str | None]:
    """``"city.json#id"`` → ``("city.json", "id")``; a reference without ``#`` → ``(ref, None)``."""
    path, sep, oid = str(ref).partition("#")
    return path, (oid if sep and oid else None)


def is_mesh_file(ref: str) -> bool:
    """True when ``ref`` (``FILE`` or ``FILE#ID``) names a CityJSON, OBJ or PLY file rather than a preset."""
    return split_reference(ref)[0].lower().endswith(MESH_SUFFIXES)
