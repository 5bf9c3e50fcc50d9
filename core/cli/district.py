"""``python -m core district CITY.city.json --scenario SCENARIO.toml --frames N --out DIR [--workers K |
--scheduler tcp://HOST:PORT] [--cell-size C] [--seed S] [--radius R] [--only ID,…]
[--aged [--aged-frames LIST] [--aged-format ply|glb|ply,glb]]``.

Every building of the file aged as its own Dask task (core/district/); Dask is imported only when the
command runs. Exit code 0 when every building is aged, 2 for a user error or when the buildings that failed
all failed for their input, 1 for an internal error.
"""

from __future__ import annotations

import math
import sys


def add_parser(sub, frame_count) -> None:
    """Register the ``district`` subcommand on the ``python -m core`` subparsers ``sub``."""
    from ..district.plan import DEFAULT_RADIUS

    d = sub.add_parser("district", help="age every building of a CityJSON file on Dask")
    d.add_argument("city", help="CityJSON file (.json): every Building with its BuildingParts")
    d.add_argument("--scenario", required=True, help="scenario preset (.toml) run on each building")
    d.add_argument("--frames", type=frame_count, required=True, help="number of frames")
    d.add_argument("--out", required=True, help="output folder: a frame cache per building, district.json")
    g = d.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local Dask cluster (default: the cores; 0: no Dask)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing Dask scheduler, tcp://HOST:PORT")
    d.add_argument("--cell-size", type=float, default=None, help="override the grid's cell size (metres)")
    d.add_argument("--seed", type=int, default=None, help="simulation seed (default: scenario's)")
    d.add_argument("--radius", type=float, default=DEFAULT_RADIUS,
                   help=f"neighbours within this many metres block a building's rain (default {DEFAULT_RADIUS:g}; "
                        "inf: all)")
    d.add_argument("--only", default=None, metavar="ID,…", help="age these buildings only (comma-separated ids)")
    d.add_argument("--aged", action="store_true",
                   help="write the aged buildings of --aged-frames (per building and the district, --aged-format)")
    d.add_argument("--aged-frames", default=None, metavar="LIST", help="frames for --aged, e.g. 10,30 (default: last)")
    d.add_argument("--aged-format", default="ply", metavar="FORMATS",
                   help="files of --aged: ply, glb (binary glTF 2.0, a node per building) or ply,glb (default ply)")
    d.add_argument("--dashboard", default=":8787", metavar="ADDRESS",
                   help="the local cluster's dashboard address (default :8787; 'none' for none)")
    d.add_argument("--quiet", action="store_true", help="no progress line")


def district_main(args) -> int:
    """``python -m core district`` (see core/__main__.py)."""
    from ..district.runner import exit_code, run_district, stdout_is_tty
    from ..errors import Problem, ProblemList
    from ..scenario import parse_frames

    if args.cell_size is not None and not (math.isfinite(args.cell_size) and args.cell_size > 0):
        raise ProblemList([Problem("--cell-size", "", args.cell_size, "metres > 0")])
    aged = None
    if args.aged:
        aged = parse_frames(args.aged_frames, args.frames) if args.aged_frames else [args.frames]
    elif args.aged_frames:
        raise ProblemList([Problem("--aged-frames", "", args.aged_frames, "--aged as well")])
    formats = [f.strip().lower() for f in str(args.aged_format).split(",") if f.strip()]
    only = [s.strip() for s in args.only.split(",") if s.strip()] if args.only else None
    quiet = bool(args.quiet)

    def say(line: str) -> None:
        print(line, flush=True)

    def write(text: str) -> None:
        sys.stdout.write(text)
        sys.stdout.flush()

    doc = run_district(args.city, args.scenario, args.frames, args.out, workers=args.workers,
                       scheduler=args.scheduler, cell_size=args.cell_size, seed=args.seed, radius=args.radius,
                       only=only, aged_frames=aged, aged_formats=formats,
                       dashboard=None if str(args.dashboard).lower() == "none" else args.dashboard,
                       say=None if quiet else say, write=None if quiet else write, tty=stdout_is_tty())
    counts = {}
    for e in doc["buildings"].values():
        counts[e["status"]] = counts.get(e["status"], 0) + 1
    for bid, err in doc["failed"].items():
        print(f"error: building {bid}: {err}", file=sys.stderr)
    if not quiet:
        print(f"{len(doc['buildings'])} buildings: " + ", ".join(f"{n} {s}" for s, n in sorted(counts.items()))
              + f"; {doc['points']} grid points; {doc['seconds']:.1f} s -> {args.out}", flush=True)
    return exit_code(doc)
