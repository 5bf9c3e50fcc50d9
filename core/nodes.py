"""Imports every stage package so that each registers its node types with :mod:`core.schema`."""

import importlib

STAGE_PACKAGES = ("grammar", "grid", "semantics", "simulation", "aging")


def _load() -> None:
    pkg = __name__.rsplit(".", 1)[0]
    for name in STAGE_PACKAGES:
        importlib.import_module(f"{pkg}.{name}")


_load()
