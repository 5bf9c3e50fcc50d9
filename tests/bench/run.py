"""Run the benchmarks and write ``out/bench.json`` (``make bench``).

Each ``bench_*.py`` module beside this file defines ``run() -> dict`` returning ``{key: figures}``
(``bench_core``: the city block; ``bench_scrub``: ``"scrub"``; ``bench_real``: ``"real"``, the shared CityJSON
buildings; ``bench_district``: ``"district"``, delft.json on Dask); the figures of every module are merged
into one JSON document and printed as a table (other modules beside it, such as ``sim_figures.py``, are helpers
and are not run). Benchmarks
compare against a reference measured in the same run (ratios), since the machines are shared.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import time
import traceback

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))


def _load(path: str):
    name = "procage_bench_" + os.path.splitext(os.path.basename(path))[0]
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main(argv=None) -> int:
    """Run every benchmark module (or those named with --only) and write the JSON document."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default=os.path.join(ROOT, "out", "bench.json"))
    ap.add_argument("--only", nargs="*", default=None, help="module names, e.g. bench_core")
    args = ap.parse_args(argv)
    if ROOT not in sys.path:
        sys.path.insert(0, ROOT)
    doc: dict = {}
    if os.path.exists(args.out):
        try:
            with open(args.out, encoding="utf-8") as fh:
                doc = json.load(fh)
        except (OSError, ValueError):
            doc = {}
    failed = []
    for fname in sorted(os.listdir(HERE)):
        if not (fname.startswith("bench_") and fname.endswith(".py")):
            continue
        if args.only and fname[:-3] not in args.only:
            continue
        t0 = time.perf_counter()
        print(f"== {fname}", flush=True)
        try:
            doc.update(_load(os.path.join(HERE, fname)).run())
        except Exception:  # report and go on with the other benchmarks
            traceback.print_exc()
            failed.append(fname)
        print(f"   {time.perf_counter() - t0:.1f} s", flush=True)
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    tmp = args.out + ".tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1)
    os.replace(tmp, args.out)
    for key, figures in doc.items():
        print(f"{key:10s} " + ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                       for k, v in figures.items()))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
