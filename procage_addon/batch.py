"""The headless batch as a script: age every ProcAge building of a .blend, render, export.

Inside Blender::

    blender -b scene.blend -P procage_addon/batch.py -- [--frames A-B] [--render DIR] [--export FILE]
    blender -b --factory-startup -P procage_addon/batch.py -- --building city.json#ID --frames 1-60 --render DIR

Through the ``bpy`` module::

    python procage_addon/batch.py --blend scene.blend [--frames A-B] [--render DIR] [--export FILE]
    python procage_addon/batch.py --demo out

The options are described in ``headless/batch.py``, the implementation. Run as a script, this file finds
the extension itself: the enabled ``bl_ext.<repo>.procage`` module when there is one, else the repository
folder (the parent of ``procage_addon/``) loaded as the package ``procage``; it registers the add-on when
that is not done yet and runs ``headless.batch.main`` of that package. It imports nothing relatively, so it
runs the same way from Blender's ``-P`` and from a plain interpreter.

Exit codes (docs/DEVELOPING.md, "Contracts"): 0 success; 2 a user error (a bad option or file, a frame that
failed because of its input), 1 an internal error (a frame that failed otherwise); a failed frame is named on
stderr with its cause.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys


def find_package():
    """The ProcAge root package: the enabled extension module, else the repository loaded as ``procage``."""
    for name, mod in list(sys.modules.items()):
        if name.startswith("bl_ext.") and name.count(".") == 2 and name.endswith(".procage") and mod is not None:
            return mod
    mod = sys.modules.get("procage")
    if mod is not None:
        return mod
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("procage", os.path.join(root, "__init__.py"),
                                                  submodule_search_locations=[root])
    mod = importlib.util.module_from_spec(spec)
    sys.modules["procage"] = mod
    spec.loader.exec_module(mod)
    return mod


def _argv(argv: list[str] | None) -> list[str]:
    if argv is not None:
        return list(argv)
    args = sys.argv
    if "--" in args:
        return args[args.index("--") + 1:]
    if args and os.path.basename(args[0]).lower().startswith("blender"):
        return []  # blender -b -P batch.py without "--": no options
    return args[1:]


def _ensure_registered(root_pkg) -> None:
    import bpy

    if not hasattr(bpy.types.Object, "procage"):
        root_pkg.register()


def _script_main() -> int:
    root = find_package()
    _ensure_registered(root)
    mod = importlib.import_module(f"{root.__name__}.procage_addon.headless.batch")
    errors = importlib.import_module(f"{root.__name__}.core.errors")
    try:
        return mod.main(_argv(None))
    except SystemExit as exc:  # argparse's usage errors (2) and --help (0): through the same exit below
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except (errors.ProcAgeError, errors.FrameError, RuntimeError, ValueError) as exc:  # like a command-line tool
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return mod.exit_code(exc)
    except Exception as exc:  # noqa: BLE001 - an internal error: the traceback, then exit code 1
        import traceback

        traceback.print_exc()
        print(f"error: internal error: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        return 1


if __name__ == "__main__":
    code = _script_main()
    if os.path.abspath(sys.argv[0]) == os.path.abspath(__file__):
        # through the bpy module: leave without the interpreter teardown, which crashes bpy 4.2 after a
        # package registered its own PropertyGroups (everything is written and flushed by now)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    if code:
        sys.exit(code)
