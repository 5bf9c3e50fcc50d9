"""The Blender tier: real ``bpy``, with the extension built by Blender's own tool, validated and installed once.

``BLENDER_USER_RESOURCES`` points at a throw-away folder before anything imports bpy, so the install
never touches a real user profile. The session fixture ``extension`` builds the zip with
``blender_ext.py build``, runs ``validate``, installs it with ``package_install_files`` and checks with
``addon_utils.check`` that it is enabled (the operator reports FINISHED even when it fails). Tests get
the installed modules through it (``extension.mod("procage_addon.bridge")``) — the extension's own copy of
``core`` (``extension.mod("core.mesh")``), never the repository's top-level ``core`` (two copies of
every class otherwise).

Use the ``blender`` fixture in tests: it is ``extension`` after ``read_homefile(use_empty=True)`` (never
``read_factory_settings``, which disables extensions).
"""

from __future__ import annotations

import glob
import importlib
import os
import subprocess
import sys
import tempfile
import tomllib
from dataclasses import dataclass, field

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
USER_RESOURCES = tempfile.mkdtemp(prefix="procage-blender-user-")
os.environ["BLENDER_USER_RESOURCES"] = USER_RESOURCES  # must precede the first `import bpy`
REPO = "user_default"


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
