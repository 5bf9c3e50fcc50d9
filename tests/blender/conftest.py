"""The Blender tier: real ``bpy``, with the extension built by Blender's own tool, validated and installed once.

``BLENDER_USER_RESOURCES`` points at a throw-away folder before anything imports bpy, so the install
never touches a real user profile. The session fixture ``extension`` builds the zip with
``blender_ext.py build``, runs ``validate``, installs it with ``package_install_files`` and checks with
``addon_utils.check`` that it is enabled (the operator reports FINISHED even when it fails). Tests get
the installed modules through it (``extension.mod("procage_addon.bridge")``) — the extension's own copy of
``core`` (``extension.mod("core.mesh")``), never the repository's top-level ``core`` (two copies of
every class otherwise).

Use the ``blender`` fixture in tests: it is ``extension`` after ``read_homefile(use_empty=True)`` (never
``read_factory_settings``, which disables extensions). Shared set-up for tests: ``m`` (the installed modules
by short name), ``building_with_grid`` (a building with its grid object, saved and baked) and ``grid_layers``
(the state layers its grid object shows).
"""

from __future__ import annotations

import glob
import importlib
import os
import subprocess
import sys
import tempfile
import tomllib
import types
from dataclasses import dataclass, field

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
USER_RESOURCES = tempfile.mkdtemp(prefix="procage-blender-user-")
os.environ["BLENDER_USER_RESOURCES"] = USER_RESOURCES  # must precede the first `import bpy`
REPO = "user_default"
SCENARIO = "general_degradation"  # the aging scenario of the default building
LAYERS = ("rain", "shield", "support", "composite", "runoff", "stain", "growth")  # the layers on a grid object
MODULES = {  # short name in the ``m`` fixture → module inside the extension
    "ageable": "procage_addon.ops.ageable", "bridge": "procage_addon.bridge", "fit": "core.fit",
    "importer": "procage_addon.ops.importer",
    "listeners": "procage_addon.ui.listeners", "models": "procage_addon.ops.models",
    "ops_building": "procage_addon.ops.building", "props": "procage_addon.ui.props",
    "schema_props": "procage_addon.ui.schema_props",
    "assets": "core.grammar.assets", "errors": "core.errors", "grammar": "core.grammar", "grid": "core.grid",
    "presets": "core.presets", "schema": "core.schema", "semantics": "core.semantics", "stacks": "core.stacks"}


def blender_ext_tool(bpy) -> str:
    """Path of Blender's ``blender_ext.py`` for the running bpy (``<bpy>/<major.minor>/scripts/addons_core/
    bl_pkg/cli/blender_ext.py``), found from the bpy version, not hard-coded."""
    rel = os.path.join("addons_core", "bl_pkg", "cli", "blender_ext.py")
    path = bpy.utils.system_resource("SCRIPTS", path=rel)
    if path and os.path.isfile(path):
        return path
    major, minor = bpy.app.version[:2]
    spec = importlib.util.find_spec("bpy")
    base = os.path.dirname(spec.origin) if spec and spec.origin else ""
    hits = glob.glob(os.path.join(base, f"{major}.{minor}", "scripts", rel)) or glob.glob(
        os.path.join(base, "*", "scripts", rel))
    if not hits:
        raise FileNotFoundError(f"blender_ext.py not found for bpy {major}.{minor} under {base}")
    return hits[0]


def _run(args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=300)


@dataclass
class Extension:
    """The installed extension: its package name, the zip and what each step printed."""

    package: str
    zip_path: str
    build: subprocess.CompletedProcess
    validate: subprocess.CompletedProcess
    user_dir: str
    manifest: dict = field(default_factory=dict)

    def mod(self, name: str):
        """An installed module by its name inside the extension: ``"procage_addon.bridge"``, ``"core.mesh"``."""
        return importlib.import_module(f"{self.package}.{name}")

    @property
    def addon(self):
        """``<package>.procage_addon``."""
        return self.mod("procage_addon")


@pytest.fixture(scope="session")
def extension(tmp_path_factory) -> Extension:
    """Build, validate, install and enable the extension once per session (fails when any step fails)."""
    bpy = pytest.importorskip("bpy")
    import addon_utils

    with open(os.path.join(ROOT, "blender_manifest.toml"), "rb") as fh:
        manifest = tomllib.load(fh)
    tool = blender_ext_tool(bpy)
    dist = tmp_path_factory.mktemp("dist")  # the output folder must exist
    build = _run([tool, "build", "--source-dir", ROOT, "--output-dir", str(dist)])
    zip_path = os.path.join(str(dist), f"{manifest['id']}-{manifest['version']}.zip")
    if build.returncode != 0 or not os.path.isfile(zip_path):
        pytest.fail(f"blender_ext build failed ({build.returncode}):\n{build.stdout}\n{build.stderr}")
    validate = _run([tool, "validate", zip_path])
    if validate.returncode != 0:
        pytest.fail(f"blender_ext validate failed ({validate.returncode}):\n{validate.stdout}\n{validate.stderr}")
    package = f"bl_ext.{REPO}.{manifest['id']}"
    bpy.ops.extensions.package_install_files(filepath=zip_path, repo=REPO, enable_on_install=True)
    if addon_utils.check(package) != (True, True):
        pytest.fail(f"{package} is not enabled after package_install_files (check: {addon_utils.check(package)})")
    return Extension(package, zip_path, build, validate, USER_RESOURCES, manifest)


@pytest.fixture
def blender(extension) -> Extension:
    """The installed extension in a fresh empty file."""
    import bpy

    bpy.ops.wm.read_homefile(use_empty=True)
    return extension


@pytest.fixture
def m(blender) -> types.SimpleNamespace:
    """The installed modules tests use, by the short names of :data:`MODULES` (``m.bridge``, ``m.schema``)."""
    return types.SimpleNamespace(**{short: blender.mod(name) for short, name in MODULES.items()})


@pytest.fixture
def building_with_grid(blender, tmp_path):
    """A function making a building with its grid object in the current file and returning the building:
    ``building_with_grid(frames=0, *, save="scene.blend", preset=None, scenario=None, cell_size=None)``.

    The file is first saved as ``tmp_path/<save>`` (``save=None``: left unsaved, the cache goes to a temporary
    folder). Without ``preset`` the building is the default one of ``scenario`` (:data:`SCENARIO`), made by
    ``batch.make_default_building``; with it, Add Building makes it from that building preset (and ``scenario``
    when given). Subdivide Grid then makes the grid object (at ``cell_size`` when given) and, for ``frames`` > 0,
    Bake simulates and caches frames 1..``frames``; each operator must report FINISHED."""
    import bpy

    def make(frames: int = 0, *, save: str | None = "scene.blend", preset: str | None = None,
             scenario: str | None = None, cell_size: float | None = None):
        if save is not None:
            bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / save))
        grid_args = {}
        if preset is None:
            batch = blender.mod("procage_addon.headless.batch")
            obj = batch.make_default_building(bpy.context, scenario or SCENARIO, cell_size=cell_size)
        else:
            add_args = {"scenario": scenario} if scenario is not None else {}
            assert bpy.ops.procage.add_building(preset=preset, **add_args) == {"FINISHED"}
            obj = bpy.context.active_object
            grid_args = {"cell_size": cell_size} if cell_size is not None else {}
        name = obj.name
        assert bpy.ops.procage.subdivide_grid(**grid_args) == {"FINISHED"}
        if frames > 0:
            assert bpy.ops.procage.bake(frame_start=1, frame_end=frames) == {"FINISHED"}
        return bpy.data.objects[name]

    return make


class GridLayers:
    """The state layers (:data:`LAYERS`) on the grid object of a building, read through the installed bridge."""

    def __init__(self, blender):
        self.bridge = blender.mod("procage_addon.bridge")
        self.runtime = blender.mod("procage_addon.timeline.runtime")

    def __call__(self, building, frame: int | None = None) -> dict:
        """``{layer: (N,) float32}`` of the grid object of ``building`` (after ``scene.frame_set(frame)`` when a
        frame is given); fails when the grid object lacks a layer."""
        import bpy

        if frame is not None:
            bpy.context.scene.frame_set(frame)
        grid = self.runtime.grid_object(building)
        out = {k: self.bridge.read_point_float(grid.data, k) for k in LAYERS}
        assert all(v is not None for v in out.values()), f"{grid.name} lacks a layer attribute"
        return out

    def revisit(self, building, frame: int, other: int) -> tuple[dict, dict]:
        """The layers at ``frame``, at ``other`` and at ``frame`` again: asserts the second visit shows float32
        layers identical to the first and that ``other`` shows different ones; returns (``frame``'s, ``other``'s)."""
        import numpy as np

        first = self(building, frame)
        second = self(building, other)
        again = self(building, frame)
        for k in LAYERS:
            assert again[k].dtype == np.float32
            np.testing.assert_array_equal(again[k], first[k], err_msg=k)
        assert any(not np.array_equal(second[k], first[k]) for k in LAYERS), \
            f"frames {other} and {frame} show the same layers"
        return first, second


@pytest.fixture
def grid_layers(blender) -> GridLayers:
    """:class:`GridLayers` of the installed extension: ``grid_layers(obj, 10)``, ``grid_layers.revisit(obj, 10, 5)``."""
    return GridLayers(blender)
