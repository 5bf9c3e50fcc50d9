"""Headless command line: ``python -m core build …``, ``simulate …`` and ``district …`` (see README)."""

from __future__ import annotations

import argparse
import sys

from .errors import FrameError, ProcAgeError
from .presets import MAX_FRAMES


def _frame_count(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number of frames") from None
    if not 1 <= n <= MAX_FRAMES:
        raise argparse.ArgumentTypeError(f"{text}: expected 1 to {MAX_FRAMES} frames")
    return n


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m core", description="ProcAge: procedural buildings and their aging")
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build a procedural model from a building preset")
    b.add_argument("building", help="building preset (.toml) or CGA rule file (.cga)")
    b.add_argument("--attr", action="append", default=[], metavar="NAME=VALUE",
                   help="override an attr of a rule file (repeatable)")
    b.add_argument("-o", "--output", required=True, help="output PLY file (per-face 'symbol')")
    b.add_argument("--json", dest="summary", help="write a summary JSON (faces, symbols, inserts)")
    b.add_argument("--seed", type=int, default=None, help="seed of the stochastic choices (default: preset's)")
    b.add_argument("--lot", default=None, metavar="FILE[#ID]",
                   help="the lot: a GeoJSON polygon (#index of a feature) or a CityJSON building's footprint "
                        "(FILE.json#ID; the file's other buildings occlude), recentred")
    b.add_argument("--occluders", default=None, metavar="FILE[#ID]",
                   help="a mesh file (CityJSON, OBJ, PLY) of other buildings the inserts' occlusion tests check")
    s = sub.add_parser("simulate", help="run an aging scenario headless")
    s.add_argument("scenario", help="scenario preset (.toml)")
    s.add_argument("--frames", type=_frame_count, default=None,
                   help=f"number of frames, 1 to {MAX_FRAMES} (default: scenario's)")
    s.add_argument("--seed", type=int, default=None, help="simulation seed (default: scenario's)")
    s.add_argument("--cache", default=None, help="frame cache folder (resumes from it when valid)")
    s.add_argument("--stats", default=None, help="write per-frame statistics JSON")
    s.add_argument("--plot", default=None, help="write destroyed/composite curves PNG (needs matplotlib)")
    s.add_argument("--quiet", action="store_true", help="no progress lines")
    s.add_argument("--building", default=None, metavar="FILE[#ID]",
                   help="age this building instead of the scenario's: a preset (.toml), CityJSON (.json; #ID "
                        "one CityObject, the others occlude), OBJ or PLY file")
    s.add_argument("--cell-size", type=float, default=None, help="override the grid's cell size (metres)")
    s.add_argument("--occluders", default=None, metavar="FILE", help="a mesh file whose faces only block rain")
    s.add_argument("--aged", default=None, metavar="PATTERN",
                   help="write the aged building as PLY with per-face 'symbol'; {frame} is the frame number")
    s.add_argument("--aged-frames", default=None, metavar="LIST",
                   help="frames to write with --aged, e.g. 10,30-32 (default: the last)")
    from .cli.district import add_parser  # Dask is imported only when the district command runs

    add_parser(sub, _frame_count)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the process exit code (2 for a user error, with the message on stderr)."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "build":
            from .cli.build import build_main

            return build_main(args)
        if args.command == "district":
            from .cli.district import district_main

            return district_main(args)
        from .cli.simulate import simulate_main

        return simulate_main(args)
    except ProcAgeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except FrameError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2 if exc.user_error else 1


if __name__ == "__main__":
    sys.exit(main())
