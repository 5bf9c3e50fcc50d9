"""ProcAge Blender extension entry point.

Blender loads this file beside ``blender_manifest.toml``. It imports nothing from Blender at module
level so that pytest (which imports the root package) and the pure-numpy ``core`` stay independent.
"""


def register():
    """Register the add-on (imports the Blender side lazily)."""
    from . import procage_addon

    procage_addon.register()


def unregister():
    """Unregister the add-on."""
    from . import procage_addon

    procage_addon.unregister()
