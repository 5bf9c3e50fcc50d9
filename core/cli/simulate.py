"""``python -m core simulate SCENARIO.toml [--frames N] [--seed S] [--cache DIR] [--stats JSON] [--plot PNG]
[--building FILE[#ID]] [--cell-size C] [--occluders FILE] [--aged PATTERN [--aged-frames LIST]]``."""

from __future__ import annotations

import os
import sys

from ..atomic import write_json_atomic
from ..scenario import simulate
from .plots import plot_stats


def simulate_main(args) -> int:
    """``python -m core simulate`` (see core/__main__.py)."""
    quiet = [bool(args.quiet)]

    def say(line: str) -> None:
        if quiet[0]:
            return
        try:
            print(line, flush=True)
        except BrokenPipeError:  # the reader went away (… | head): run on quietly, the files still get written
            quiet[0] = True
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())

    stats = simulate(args.scenario, args.frames, args.seed, args.cache, progress=say, building=args.building,
                     cell_size=args.cell_size, occluders=args.occluders, aged=args.aged,
                     aged_frames=args.aged_frames)
    if args.stats:
        write_json_atomic(args.stats, stats)
    if args.plot:
        if not plot_stats(stats, args.plot):
            print("note: --plot needs matplotlib (pip install matplotlib); no plot written", file=sys.stderr)
    return 0
