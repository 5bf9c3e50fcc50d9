"""Where the extension lives: its module name, its read-only data and its writable user folder.

Inside Blender ProcAge is the extension ``bl_ext.<repo>.procage``; this package is
``bl_ext.<repo>.procage.procage_addon``. The extension folder is read-only for us (presets ship there);
anything written goes to the user folder Blender gives each extension.
"""

from __future__ import annotations

import os

import bpy

from ..core import presets as _presets

ADDON_ID = "procage"


def addon_package() -> str:
    """The extension's module name, e.g. ``"bl_ext.user_default.procage"`` (what ``addon_utils`` and
    ``context.preferences.addons`` key on)."""
    return __package__.rsplit(".", 1)[0]


def addon_module(name: str) -> str:
    """Full module name of one of our submodules: ``addon_module("bridge")`` →
    ``"bl_ext.<repo>.procage.procage_addon.bridge"``."""
    return f"{__package__}.{name}"


def is_enabled() -> bool:
    """True when the extension is enabled in the preferences."""
    return addon_package() in bpy.context.preferences.addons


def presets_dir(kind: str = "") -> str:
    """Folder of the shipped presets (read-only), or of one kind: "buildings", "scenarios", "materials"."""
    return os.path.join(_presets.PRESETS_DIR, kind) if kind else _presets.PRESETS_DIR


def building_presets() -> list[str]:
    """Names (without .toml) of every file in ``presets/buildings``, sorted."""
    return _presets.list_presets("buildings")


def user_dir(*parts: str, create: bool = True) -> str:
    """A writable folder for the extension (Blender's per-extension user folder), e.g. for a frame cache
    of an unsaved file. Never inside the extension folder itself."""
    path = bpy.utils.extension_path_user(addon_package(), path=os.path.join(*parts) if parts else "",
                                         create=create)
    return path
