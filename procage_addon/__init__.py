"""The Blender side of ProcAge: properties, operators, panels, frame handler, bake and batch.

- ``ui/``: ``Object.procage`` and the properties generated from the node schemas, the panel hooks, the Add
  Node menus and the sidebar panels;
- ``ops/``: the operators (buildings and their stacks, Make Ageable, File › Import › CityJSON, Bake District, the
  grammar tools, the grid, simulation and aging tools) and the building model cache;
- ``timeline/``: the in-memory runs, the frame handler, what it writes, the aged-frame cache and the bake;
- ``headless/``: the batch (its script entry is ``batch.py`` here) and the render set-up;
- ``bridge.py`` (core meshes and layers ↔ Blender meshes) and ``shading.py`` (materials), used by all.

Each submodule named in ``MODULES`` (dotted, relative to this package) may define ``register()`` and
``unregister()``; they are called in order (and in reverse on unregister). Nothing here runs at import time.
"""

import importlib

MODULES = (
    "translations",
    "prefs",
    "ui.props",
    "ui.pickers",
    "shading",
    "ops.grammar",
    "ops.ageable",
    "ops.building",
    "ops.importer",
    "ops.sim",
    "ops.weak_points",
    "timeline.bake",
    "ops.export",
    "ops.native_bake",
    "timeline.handlers",
    "ui.panels",
    "ops.district",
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
