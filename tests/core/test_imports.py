"""`core` imports numpy and the standard library only, and each stage imports only earlier stages."""

import ast
import pathlib
import sys

import pytest

CORE = pathlib.Path(__file__).resolve().parents[2] / "core"
BANNED = {"bpy", "bmesh", "mathutils", "gpu", "gpu_extras", "bl_math", "bl_ui", "bpy_extras", "aud", "blf",
          "idprop", "imbuf", "freestyle", "addon_utils", "bgl", "procage_addon"}
THIRD_PARTY_OK = {"numpy"}
# optional extras a module may import without a try/except ImportError: the district's Dask runner, which only
# the district command imports (test_core_and_its_commands_work_without_dask)
EXTRAS_OK = {("district", "cluster.py"): {"dask", "distributed"}}
# data flows one way: grammar -> grid -> semantics -> simulation -> aging
STAGE_ORDER = ["grammar", "grid", "semantics", "simulation", "aging"]
# stage-neutral modules and packages: any stage may import them, and they import no stage
STAGE_NEUTRAL = ["geom", "mesh", "clip", "state", "errors"]


def _modules():
    return sorted(p for p in CORE.rglob("*.py"))


def _optional_lines(tree):
    """Lines of imports guarded by ``try: … except ImportError`` (optional extras such as matplotlib)."""
    lines = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Try):
            names = {getattr(h.type, "id", None) for h in node.handlers}
            if names & {"ImportError", "ModuleNotFoundError"}:
                for sub in node.body:
                    for inner in ast.walk(sub):
                        if isinstance(inner, ast.Import | ast.ImportFrom):
                            lines.add(inner.lineno)
    return lines


def _imports(path, include_optional=True):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    optional = set() if include_optional else _optional_lines(tree)
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in optional:
            continue
        if isinstance(node, ast.Import):
            for a in node.names:
                yield 0, a.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            yield node.level, node.module or "", node.lineno


def _stage_of(rel_parts):
    head = rel_parts[0].removesuffix(".py")
    return head if head in STAGE_ORDER else None


def _resolve(path, level, module):
    """Dotted name inside core of a relative import, or None for absolute imports."""
    if level == 0:
        return None
    rel = path.relative_to(CORE).with_suffix("").parts
    pkg = list(rel[:-1]) if path.name != "__init__.py" else list(rel[:-1])
    base = pkg[: len(pkg) - (level - 1)] if level > 1 else pkg
    return ".".join(base + ([module] if module else []))


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(CORE)))
def test_core_never_imports_blender(path):
    for level, module, line in _imports(path):
        if not level:
            assert module.split(".")[0] not in BANNED, f"{path.name}:{line} imports {module}"


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(CORE)))
def test_core_imports_only_numpy_and_stdlib(path):
    stdlib = set(sys.stdlib_module_names)
    extras = EXTRAS_OK.get(path.relative_to(CORE).parts, set())
    for level, module, line in _imports(path, include_optional=False):
        if level:
            continue
        top = module.split(".")[0]
        assert top in stdlib or top in THIRD_PARTY_OK or top in extras or top == "core", \
            f"{path.name}:{line} imports {module}"


def test_only_the_district_runner_imports_dask():
    for path in _modules():
        for level, module, line in _imports(path):
            if not level and module.split(".")[0] in {"dask", "distributed"}:
                assert path.relative_to(CORE).parts in EXTRAS_OK, f"{path.name}:{line} imports {module}"


NO_DASK = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("dask", "distributed"):
            raise ImportError("blocked: " + name)
sys.meta_path.insert(0, Block())
import core, core.__main__, core.scenario, core.run, core.cli.district, core.district.runner, core.district.job
from core.__main__ import main
assert main(["build", "presets/buildings/cga_example.toml", "-o", sys.argv[1]]) == 0
code = main(["district", "x.json", "--scenario", "s.toml", "--frames", "2", "--out", sys.argv[2], "--workers", "0"])
assert code == 2, code
assert not any(m.split(".")[0] in ("dask", "distributed") for m in sys.modules), "dask was imported"
try:
    import core.district.cluster as c
    c.run_jobs([{"key": "k", "id": "a"}])
except Exception as exc:
    assert "pip install" in str(exc), exc
    print("ok")
"""


def test_core_and_its_commands_work_without_dask(tmp_path):
    import subprocess

    root = CORE.parent
    got = subprocess.run([sys.executable, "-c", NO_DASK, str(tmp_path / "m.ply"), str(tmp_path / "d")], cwd=root,
                         capture_output=True, text=True, timeout=120)
    assert got.returncode == 0 and got.stdout.strip().endswith("ok"), got.stdout + got.stderr


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(CORE)))
def test_stages_import_only_earlier_stages(path):
    rel = path.relative_to(CORE).parts
    mine = _stage_of(rel)
    if mine is None:
        return
    for level, module, line in _imports(path):
        target = _resolve(path, level, module) if level else (module[5:] if module.startswith("core.") else None)
        if not target:
            continue
        theirs = _stage_of(target.split("."))
        if theirs is None:
            continue
        assert STAGE_ORDER.index(theirs) <= STAGE_ORDER.index(mine), (
            f"{'/'.join(rel)}:{line} ({mine}) imports the later stage {theirs}")


@pytest.mark.parametrize("path", [p for p in _modules() if p.relative_to(CORE).parts[0].removesuffix(".py")
                                  in STAGE_NEUTRAL], ids=lambda p: str(p.relative_to(CORE)))
def test_stage_neutral_modules_import_only_stage_neutral_modules(path):
    rel = path.relative_to(CORE).parts
    for level, module, line in _imports(path):
        target = _resolve(path, level, module) if level else (module[5:] if module.startswith("core.") else None)
        if not target:
            continue
        head = target.split(".")[0]
        assert head in STAGE_NEUTRAL, f"{'/'.join(rel)}:{line} (stage-neutral) imports {target}"


def test_scanner_catches_a_banned_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import os\nfrom bpy import types\ntry:\n    import bmesh\nexcept ImportError:\n    pass\n")
    found = [m for _, m, _ in _imports(bad, include_optional=False)]
    assert "bpy" in found and "bmesh" not in found  # guarded imports are optional extras
    # banned modules stay banned even when guarded
    assert "bmesh" in [m for _, m, _ in _imports(bad)]


def _module_graph(package: pathlib.Path) -> dict[str, set[str]]:
    """Module → the modules of ``package`` it imports, at the top or inside a function (a deferred import
    hides a cycle, it does not end it). Names are dotted paths relative to the package."""
    names = {}
    for path in package.rglob("*.py"):
        rel = path.relative_to(package).with_suffix("").parts
        names[path] = ".".join(rel[:-1] if rel[-1] == "__init__" else rel)
    known = set(names.values())
    graph: dict[str, set[str]] = {}
    for path, name in names.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        pkg = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        deps = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = pkg[: len(pkg) - (node.level - 1)] if node.level > 1 else pkg
                target = ".".join(p for p in base + ([node.module] if node.module else []) if p)
                for alias in node.names:  # `from . import x` may name a submodule
                    sub = f"{target}.{alias.name}" if target else alias.name
                    deps.add(sub if sub in known else target)
        graph[name] = {d for d in deps if d in known and d != name}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str]:
    """One import cycle of ``graph`` as a list of modules, or [] when there is none."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str]:
        state[n] = 1
        stack.append(n)
        for d in sorted(graph.get(n, ())):
            if state.get(d) == 1:
                return stack[stack.index(d):] + [d]
            if d not in state and (found := visit(d)):
                return found
        stack.pop()
        state[n] = 2
        return []

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return []


@pytest.mark.parametrize("package", ["core", "procage_addon"])
def test_no_import_cycles(package):
    graph = _module_graph(CORE.parent / package)
    assert len(graph) > 10
    assert _cycle(graph) == [], f"import cycle in {package}: {' → '.join(_cycle(graph))}"


def test_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) == []
