"""The Blender side of ProcAge: properties, operators, panels, frame handler, bake and batch.

Each submodule named in ``MODULES`` may define ``register()`` and ``unregister()``; they are called in
order (and in reverse on unregister). Nothing here runs at import time.
"""

import importlib

MODULES = (
    "props",
    "shading",
    "ops_grammar",
    "ops_building",
    "ops_sim",
    "bake",
    "handlers",
    "panels",
)


def _modules():
    for name in MODULES:
        try:
            yield importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise


def register():
    """Register every submodule in order."""
    for mod in _modules():
        if hasattr(mod, "register"):
            mod.register()


def unregister():
    """Unregister every submodule in reverse order."""
    for mod in reversed(list(_modules())):
        if hasattr(mod, "unregister"):
            mod.unregister()
