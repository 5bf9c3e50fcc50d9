"""Imports every module that registers node types, so that the registry is complete."""

import importlib

NODE_MODULES = (
    "core.grammar",
    "core.grid",
    "core.semantics",
    "core.simulation",
    "core.aging",
)


def _load() -> None:
    pkg = __name__.rsplit(".", 1)[0]
    for name in NODE_MODULES:
        rel = name.split(".", 1)[1]
        try:
            importlib.import_module(f"{pkg}.{rel}")
        except ModuleNotFoundError as exc:  # a stage not written yet
            if not exc.name or not exc.name.endswith(rel.split(".")[-1]):
                raise


_load()
