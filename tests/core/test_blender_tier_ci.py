"""Under ``CI=true`` the Blender tier fails when bpy cannot be imported instead of skipping every test.

The tier is run in a subprocess whose ``import bpy`` fails as a missing module does (ModuleNotFoundError, from a
``bpy.py`` first on PYTHONPATH), on
one module that skips at import (``pytest.importorskip`` at module level) and one whose tests skip in the
session fixture that installs the extension.
"""

import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PROBES = ("tests/blender/test_bridge.py", "tests/blender/test_bake.py")


def run_blender_tier_without_bpy(tmp_path, ci: bool) -> subprocess.CompletedProcess:
    hide = tmp_path / "hide_bpy"
    hide.mkdir(exist_ok=True)
    (hide / "bpy.py").write_text('raise ModuleNotFoundError("bpy hidden by test_blender_tier_ci", name="bpy")\n')
    env = {k: v for k, v in os.environ.items() if k not in ("CI", "PYTEST_ADDOPTS")}
    env["PYTHONPATH"] = os.pathsep.join([str(hide), *filter(None, [os.environ.get("PYTHONPATH")])])
    if ci:
        env["CI"] = "true"
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-rsfE", "-p", "no:cacheprovider",
                           "--continue-on-collection-errors", *PROBES],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)


def test_without_ci_a_missing_bpy_skips_the_blender_tier(tmp_path):
    res = run_blender_tier_without_bpy(tmp_path, ci=False)
    out = res.stdout + res.stderr
    assert res.returncode == 0, out
    assert "skipped" in out and "bpy hidden by test_blender_tier_ci" in out, out
    assert "passed" not in out and "failed" not in out and "error" not in out, out


def test_under_ci_a_missing_bpy_fails_the_blender_tier(tmp_path):
    res = run_blender_tier_without_bpy(tmp_path, ci=True)
    out = res.stdout + res.stderr
    assert res.returncode != 0, out
    assert "skipped" not in out, out
    assert "CI=true" in out and "bpy hidden by test_blender_tier_ci" in out, out
    # both ways of skipping fail: the module skipped at import and the tests skipped by the session fixture
    assert "test_bridge.py" in out and "test_bake.py::" in out, out
