"""The extension zip holds only what runs in Blender: no test oracle, test fixture or benchmark, and nothing of
the repository's tests/, docs/ or .ci/ folders."""

from __future__ import annotations

import re
import zipfile

FIXTURE_AND_BENCHMARK_FILES = {"scenes.py", "benchmark.py"}
REPOSITORY_ONLY_FOLDERS = {"tests", "docs", ".ci"}
ORACLE_DEFINITION = re.compile(r"^\s*def\s+(cascade_reference|brute_force_shadowed)\b", re.MULTILINE)


def test_zip_holds_no_test_oracle_fixture_or_benchmark(extension):
    with zipfile.ZipFile(extension.zip_path) as zf:
        names = zf.namelist()
        sources = {n: zf.read(n).decode("utf-8", "replace") for n in names if n.endswith(".py")}
    assert "core/simulation/cascade.py" in names and "core/simulation/shadow.py" in names, names
    fixtures = [n for n in names if n.rsplit("/", 1)[-1] in FIXTURE_AND_BENCHMARK_FILES]
    assert not fixtures, f"test fixtures or benchmarks in the zip: {fixtures}"
    oracles = sorted(n for n, text in sources.items() if ORACLE_DEFINITION.search(text))
    assert not oracles, f"files defining a test oracle in the zip: {oracles}"
    repository_only = [n for n in names if REPOSITORY_ONLY_FOLDERS & set(n.split("/")[:-1])]
    assert not repository_only, f"files of tests/, docs/ or .ci/ in the zip: {repository_only}"
