"""Test configuration: `core` is imported as the top-level package `core` from the repository root.

Under ``CI=true`` the Blender tier (tests/blender) may not skip for want of bpy: a skip whose reason is that
bpy cannot be imported (``pytest.importorskip("bpy")`` in a module or in the session fixture) is reported as
a failure, so a CI job without bpy fails instead of passing with every Blender test skipped.
"""

import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)
BLENDER_TIER = os.path.join(ROOT, "tests", "blender")
NO_BPY = "could not import 'bpy'"  # pytest.importorskip's skip reason


def _fail_a_skip_for_want_of_bpy(report, path) -> None:
    """Turn ``report`` (a collect or test report of a file under tests/blender) into a failure when CI=true and
    it was skipped because bpy cannot be imported."""
    if os.environ.get("CI") != "true" or not report.skipped:
        return
    if not os.path.abspath(str(path)).startswith(BLENDER_TIER + os.sep):
        return
    reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
    if NO_BPY not in reason:
        return
    report.outcome = "failed"
    report.longrepr = (f"CI=true: the Blender tier needs bpy and may not skip without it ({reason}). "
                       f"Run it with the bpy virtualenv (make venv; .venv/bin/python -m pytest tests/blender).")


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    outcome = yield
    _fail_a_skip_for_want_of_bpy(outcome.get_result(), collector.path)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    _fail_a_skip_for_want_of_bpy(outcome.get_result(), item.path)
