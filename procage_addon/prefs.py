"""The add-on preferences (*Edit › Preferences › Add-ons › ProcAge*): the cache root, the memory kept aged frames
may take per building, and the cell size new grid nodes start with.

The preferences are read where they apply: :func:`apply` sets the frame cache root (``timeline.runtime.CACHE_ROOT``,
used when an object has no cache folder of its own) and the kept-frame budget (``timeline.aged.AGED_CACHE_BYTES``)
on register and on every change; :func:`default_cell_size` is read by *Add Node* and *Subdivide Grid* when the
building has no grid node yet. Without the add-on's preferences (the batch under the bpy module) the defaults hold.
"""

from __future__ import annotations

import bpy

DEFAULT_CACHE_ROOT = "//procage_cache"
DEFAULT_KEPT_MB = 512
DEFAULT_CELL_SIZE = 0.1
ADDON = __package__.rsplit(".", 1)[0]
"""The add-on's module name (the extension's root package): the preferences' ``bl_idname``."""


def get():
    """The add-on's preferences, or None when it is not enabled as an add-on (scripts, the batch)."""
    addon = bpy.context.preferences.addons.get(ADDON)
    return getattr(addon, "preferences", None) if addon is not None else None


def cache_root() -> str:
    """The frame cache root for objects without a folder of their own (a Blender path)."""
    p = get()
    return (p.cache_root if p is not None else "") or DEFAULT_CACHE_ROOT


def kept_frames_bytes() -> int:
    """Bytes of aged frames kept in memory per building for scrubbing back and forth."""
    p = get()
    return int((p.kept_frames_mb if p is not None else DEFAULT_KEPT_MB) * 2**20)


def default_cell_size() -> float:
    """The cell size a new grid node starts with."""
    p = get()
    return float(p.default_cell_size) if p is not None else DEFAULT_CELL_SIZE


def apply(self=None, context=None) -> None:
    """Put the preferences where the timeline reads them (an update callback of every preference)."""
    from .timeline import aged, runtime

    runtime.CACHE_ROOT = cache_root()
    aged.AGED_CACHE_BYTES = kept_frames_bytes()


class PROCAGE_AP_preferences(bpy.types.AddonPreferences):
    """ProcAge preferences: cache root, memory for kept frames, default cell size"""

    bl_idname = ADDON

    cache_root: bpy.props.StringProperty(
        name="Cache Root", subtype="DIR_PATH", default="", update=apply,
        description="Folder holding every building's frame cache (<root>/<object name>/) unless the building "
                    "sets its own (empty: procage_cache beside the .blend file)")
    kept_frames_mb: bpy.props.IntProperty(
        name="Memory for Kept Frames", default=DEFAULT_KEPT_MB, min=0, soft_max=8192, subtype="NONE", update=apply,
        description="Megabytes of aged frames kept in memory per building, so scrubbing back shows them at once "
                    "(0: keep none)")
    default_cell_size: bpy.props.FloatProperty(
        name="Default Cell Size", default=DEFAULT_CELL_SIZE, min=0.001, soft_max=2.0, subtype="DISTANCE",
        unit="LENGTH", precision=3, description="Grid cell size a new grid node starts with")

    def draw(self, context):
        col = self.layout.column()
        col.use_property_split = True
        col.prop(self, "cache_root")
        col.prop(self, "kept_frames_mb", text="Kept Frames (MB)")
        col.prop(self, "default_cell_size")


def register() -> None:
    """Register the preferences and apply them."""
    bpy.utils.register_class(PROCAGE_AP_preferences)
    apply()


def unregister() -> None:
    """Unregister the preferences; the timeline's defaults come back."""
    from .timeline import aged, runtime

    bpy.utils.unregister_class(PROCAGE_AP_preferences)
    runtime.CACHE_ROOT = DEFAULT_CACHE_ROOT
    aged.AGED_CACHE_BYTES = DEFAULT_KEPT_MB * 2**20
