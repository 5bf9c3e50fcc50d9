"""The extension zip: built and validated by Blender's tool, clean, installed, enabled, operators present,
and disable/re-enable leaves no doubled handlers or missing classes."""

from __future__ import annotations

import importlib
import os
import zipfile

import pytest

bpy = pytest.importorskip("bpy")
import addon_utils  # noqa: E402  (only importable once bpy is)

# docs/DEVELOPING.md, grouped by the module that provides them
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

OPERATORS = {
    "ops.building": ["add_building"],
    "ops.importer": ["import_cityjson"],
    "ops.grammar": ["subdivide_scope", "subdivide_facade", "repeat", "insert"],
    "ops.sim": ["subdivide_grid", "transfer_support", "ruin_shield", "rain_cast", "cascade", "corrode", "collapse",
                "deepening", "peeling", "no_insert"],
    "timeline.bake": ["bake", "free_cache"],
    "ops.export": ["export_aging", "apply_aging"],
    "ops.native_bake": ["bake_native", "show_building"],
    "ops.district": ["district_bake"],
    "ops.weak_points": ["weak_point_add", "weak_point_place", "paint_damage"],
}
OWN_EXTRA = ["make_ageable", "symbol_map_refresh", "rebuild", "node_add", "node_remove", "node_move",
             "section_edit", "technique_add"]


def _names(zip_path):
    with zipfile.ZipFile(zip_path) as zf:
        return zf.namelist()


def test_build_and_validate_succeed(extension):
    assert extension.build.returncode == 0, extension.build.stdout + extension.build.stderr
    assert extension.validate.returncode == 0, extension.validate.stdout + extension.validate.stderr
    assert os.path.getsize(extension.zip_path) > 0


def test_zip_holds_the_extension_and_nothing_else(extension):
    names = _names(extension.zip_path)
    for required in ("blender_manifest.toml", "__init__.py", "core/schema.py", "core/mesh.py",
                     "procage_addon/__init__.py", "procage_addon/bridge.py", "procage_addon/ui/props.py"):
        assert required in names, f"{required} missing from the zip"
    for name in names:
        parts = name.split("/")
        assert parts[0] not in ("tests", ".ci", "out", "dist"), name
        assert not any(p.startswith(".") for p in parts if p), f"dot-file in the zip: {name}"
        assert "__pycache__" not in parts and not name.endswith(".pyc"), name
    assert "Makefile" not in names


def test_installed_outside_the_repository_and_enabled(extension):
    assert addon_utils.check(extension.package) == (True, True)
    assert extension.package in bpy.context.preferences.addons
    mod = importlib.import_module(extension.package)
    assert os.path.realpath(mod.__file__).startswith(os.path.realpath(extension.user_dir))
    # core inside Blender is the extension's own copy, imported relatively
    assert extension.mod("core.schema").__name__ == f"{extension.package}.core.schema"


class _Where:
    """Where the installed extension lives: its module name, its read-only presets and its writable user folder
    (Blender gives each extension one; nothing is written inside the extension folder)."""

    def __init__(self, extension):
        self.extension = extension

    def addon_package(self) -> str:
        """The extension's module name (what ``addon_utils`` keys on): the parent of ``procage_addon``."""
        return self.extension.addon.__name__.rsplit(".", 1)[0]

    def is_enabled(self) -> bool:
        return self.addon_package() in bpy.context.preferences.addons

    def presets_dir(self, kind: str = "") -> str:
        base = self.extension.mod("core.presets").PRESETS_DIR
        return os.path.join(base, kind) if kind else base

    def building_presets(self) -> list[str]:
        return self.extension.mod("core.presets").list_presets("buildings")

    def user_dir(self, *parts: str, create: bool = True) -> str:
        return bpy.utils.extension_path_user(self.addon_package(), path=os.path.join(*parts) if parts else "",
                                             create=create)


def test_addon_package_helper(extension):
    ext = _Where(extension)
    assert ext.addon_package() == extension.package
    assert ext.is_enabled()
    repo_presets = os.path.join(ROOT, "presets", "buildings")
    shipped = os.listdir(repo_presets) if os.path.isdir(repo_presets) else []
    assert ext.building_presets() == sorted(f[:-5] for f in shipped if f.endswith(".toml"))
    assert ext.presets_dir("buildings").startswith(os.path.dirname(importlib.import_module(extension.package).__file__))
    folder = ext.user_dir("cache")
    assert os.path.isdir(folder) and not os.path.realpath(folder).startswith(
        os.path.realpath(os.path.dirname(importlib.import_module(extension.package).__file__)))


@pytest.mark.parametrize("name", [n for names in OPERATORS.values() for n in names] + OWN_EXTRA)
def test_operator_exists(extension, name):
    assert name in dir(bpy.ops.procage), f"bpy.ops.procage.{name} missing"
    assert getattr(bpy.ops.procage, name).idname() == f"PROCAGE_OT_{name}"


@pytest.mark.parametrize("module,names", sorted(OPERATORS.items()))
def test_operators_come_from_their_module(extension, module, names):
    mod = extension.mod(f"procage_addon.{module}")
    for name in names:
        cls = getattr(bpy.types, f"PROCAGE_OT_{name}")
        assert cls.__module__ == mod.__name__, (name, cls.__module__)


def _handler_counts():
    return {k: len(getattr(bpy.app.handlers, k)) for k in dir(bpy.app.handlers)
            if not k.startswith("_") and isinstance(getattr(bpy.app.handlers, k), list)}


def test_disable_and_enable_again(blender):
    pkg = blender.package
    before = _handler_counts()
    errors = []
    addon_utils.disable(pkg, default_set=True, handle_error=errors.append)
    assert not errors, errors
    assert addon_utils.check(pkg) == (False, False)
    assert not hasattr(bpy.types.Object, "procage")
    assert not hasattr(bpy.types, "PROCAGE_OT_add_building")
    addon_utils.enable(pkg, default_set=True, handle_error=errors.append)
    assert not errors, errors
    assert addon_utils.check(pkg) == (True, True)
    assert hasattr(bpy.types.Object, "procage")
    assert "add_building" in dir(bpy.ops.procage)
    assert _handler_counts() == before
    # a second round changes nothing either
    addon_utils.disable(pkg, default_set=True, handle_error=errors.append)
    addon_utils.enable(pkg, default_set=True, handle_error=errors.append)
    assert not errors, errors
    assert _handler_counts() == before
