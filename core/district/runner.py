"""A district run from start to end: plan the buildings, skip the complete ones, run the others (on Dask, or
in this process with ``workers=0``), follow their progress, and write the district's statistics and aged
output.

``DIR/district.json``::

    {"city", "scenario", "seed", "cell_size", "frames", "radius", "points",
     "buildings": {id: {"status": "aged" | "complete" | "failed", "points", "neighbours", "simulated",
                        "folder", "error"?, "frames": [{"frame", "groups", "all"}]}},
     "totals": [{"frame", "groups": {symbol: figures}, "all": figures}],
     "failed": {id: error}}

``frames`` of a building is its ``simulate`` stats (design §6); ``totals`` adds every aged building up per
symbol (points summed, the other figures weighted by points). With ``aged_frames`` each building writes its
aged model of those frames (``DIR/buildings/<folder>/aged_<frame>.ply``, or ``.glb`` with ``aged_formats``) in
the district's coordinates (the file's metres minus ``shift`` in ``district.json``), and ``DIR/aged_<frame>.ply``
(``.glb``: one node per building, named by its id) holds them all.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable, Sequence

from ..atomic import write_json_atomic
from ..errors import Problem, ProblemList
from .job import AGED_FORMATS, age_building, aged_file, spec
from .plan import DEFAULT_RADIUS, plan_district
from .summary import complete_stats, job_key, scenario_key, totals

BUILDINGS = "buildings"
REPORT = "district.json"


class Progress:
    """Buildings and frames done with an ETA, as one console line (rewritten in place on a terminal).

    The work of a building is its surface area times its frames; the rate is measured over the work done in
    this run from its first frame on (complete buildings count as done and do not speed the rate up; the
    cluster's start does not slow it down)."""

    def __init__(self, weights: dict[str, float], frames: int, skipped: int, write: Callable[[str], None] | None,
                 tty: bool = False, every: float = 1.0, failed: int = 0):
        self.weights, self.frames, self.write, self.tty, self.every = weights, frames, write, tty, every
        self.done_frames: dict[str, int] = {}
        self.finished = skipped + failed
        self.failed = failed
        self.total = len(weights) + skipped + failed
        self.start = time.perf_counter()
        self.t0: float | None = None  # the first frame's time
        self._last = -1e9

    def event(self, ev: dict) -> None:
        """A frame done (``{"id", "frame"}``)."""
        if self.t0 is None:
            self.t0 = time.perf_counter()
        bid = ev.get("id")
        if bid in self.weights:
            self.done_frames[bid] = max(self.done_frames.get(bid, 0), int(ev.get("frame", 0)))
        self.show()

    def result(self, res: dict) -> None:
        """A building done (ok or failed)."""
        self.finished += 1
        if res.get("ok"):
            self.done_frames[res["id"]] = self.frames
        else:
            self.failed += 1
        self.show(force=self.tty or self.finished == self.total)

    def line(self) -> str:
        """The progress line."""
        work = sum(self.weights.values()) or 1.0
        done = sum(self.weights[b] * f / self.frames for b, f in self.done_frames.items() if b in self.weights)
        frac = min(done / work, 1.0)
        now = time.perf_counter()
        el = now - (self.t0 if self.t0 is not None else now)
        eta = f"{(el / frac) * (1 - frac):.0f} s" if frac > 0 and el > 0 else "?"
        bar = "#" * int(round(frac * 20))
        fail = f", {self.failed} failed" if self.failed else ""
        frames = sum(self.done_frames.values())
        return (f"[{bar:<20s}] buildings {self.finished}/{self.total}{fail}, frames {frames}/"
                f"{len(self.weights) * self.frames}, {now - self.start:.0f} s, ETA {eta}")

    def show(self, force: bool = False) -> None:
        """Write the line (at most every ``every`` seconds unless ``force``)."""
        now = time.perf_counter()
        if self.write is None or (not force and now - self._last < self.every):
            return
        self._last = now
        if self.tty:
            self.write("\r" + self.line())
        else:
            self.write(self.line() + "\n")


def _merge_aged(out: str, folders: list[str], frame: int, fmt: str = "ply") -> str:
    """Write ``DIR/aged_<frame>.<fmt>``: every building's aged model of ``frame`` in one file (PLY: one mesh;
    glb: the buildings' nodes, in the order of ``folders``)."""
    from ..glb import read_glb, write_glb
    from ..mesh import merge
    from ..meshio import read_ply, write_ply

    files = [aged_file(f, frame, fmt) for f in folders if os.path.isfile(aged_file(f, frame, fmt))]
    path = aged_file(out, frame, fmt)
    if fmt == "glb":
        write_glb(path, [node for f in files for node in read_glb(f)])
    else:
        tmp = os.path.join(out, f".{os.path.basename(path)}.{os.getpid()}.tmp")
        write_ply(tmp, merge([read_ply(f) for f in files]))
        os.replace(tmp, path)
    return path


PROGRESS_INTERVAL = 0.25
"""Seconds between the progress events a Dask worker sends for a building (its first and last frame always): one per
frame was a message through the scheduler per building-frame, ~15 % of a district's wall time at 0.2 m cells."""


def run_district(city: str, scenario: str, frames: int, out: str, workers: int | None = None,
                 scheduler: str | None = None, cell_size: float | None = None, seed: int | None = None,
                 radius: float = DEFAULT_RADIUS, only: Sequence[str] | None = None,
                 aged_frames: Sequence[int] | None = None, aged_formats: Sequence[str] = ("ply",),
                 dashboard: str | None = ":8787",
                 say: Callable[[str], None] | None = None, write: Callable[[str], None] | None = None,
                 tty: bool = False, on_event: Callable[[dict], None] | None = None,
                 progress_interval: float = PROGRESS_INTERVAL) -> dict:
    """Age every building of the CityJSON file ``city`` (or the ids ``only``) and return the district report
    (module docstring; also written to ``DIR/district.json``).

    ``workers``: the LocalCluster's worker processes (default: the machine's cores; 0 runs the jobs one after
    the other in this process, without Dask); ``scheduler`` an existing Dask scheduler's address instead.
    ``aged_formats``: the files of each aged frame (:data:`~core.district.job.AGED_FORMATS`, ply and/or glb).
    ``say`` gets notes (the dashboard address), ``write`` the progress line, ``on_event`` each frame's event (on
    Dask a worker sends a building's first and last frame and the others at most every ``progress_interval``
    seconds: every event is a message through the scheduler).
    """
    if frames < 1:
        raise ProblemList([Problem("--frames", "", frames, "a whole number >= 1")])
    aged = sorted(set(int(f) for f in aged_frames or []))
    if any(not 1 <= f <= frames for f in aged):
        raise ProblemList([Problem("--aged-frames", "", aged, f"frames within 1..{frames}")])
    formats = list(dict.fromkeys(aged_formats or ("ply",)))
    if not formats or any(f not in AGED_FORMATS for f in formats):
        raise ProblemList([Problem("--aged-format", "", ",".join(aged_formats), " or ".join(AGED_FORMATS))])
    if workers is not None and workers < 0:
        raise ProblemList([Problem("--workers", "", workers, "a whole number >= 0 (0: no Dask)")])
    plan = plan_district(city, radius, only)
    s_hash, s_seed, pipeline = scenario_key(scenario, seed, cell_size)
    os.makedirs(out, exist_ok=True)
    jobs, report, skipped = [], {}, 0
    for b in plan.buildings:
        folder = os.path.join(out, BUILDINGS, b.folder)
        entry = {"folder": os.path.join(BUILDINGS, b.folder), "neighbours": len(b.neighbours)}
        if b.error is not None:
            report[b.id] = {**entry, "status": "failed", "error": f"{city}: CityObjects.{b.id}: {b.error}"}
            continue
        key = job_key(s_hash, plan.digest, b.id, b.neighbours)
        got = complete_stats(folder, key, frames, aged, formats)
        if got is not None:
            report[b.id] = {**entry, "status": "complete", "points": got["points"], "simulated": 0,
                            "cell_size": got["cell_size"],
                            "frames": got["frames"]}
            skipped += 1
            continue
        jobs.append(spec(scenario, city, b.id, b.neighbours, frames, folder, key, seed, cell_size, aged,
                         plan.shift, weight=max(b.area, 1e-6), aged_formats=tuple(formats)))
    if say is not None and skipped:
        say(f"{skipped} of {len(plan.buildings)} buildings are complete in {out}: skipped")
    unreadable = sum(1 for e in report.values() if e["status"] == "failed")
    prog = Progress({j["id"]: j["weight"] for j in jobs}, frames, skipped, write, tty, failed=unreadable)

    def event(ev: dict) -> None:
        prog.event(ev)
        if on_event is not None:
            on_event(ev)

    t0 = time.perf_counter()
    results = []
    if jobs and workers == 0:
        for j in jobs:
            res = age_building(j, event)
            prog.result(res)
            results.append(res)
    elif jobs:
        from .cluster import run_jobs

        def started(info: dict) -> None:
            if say is not None:
                where = info["scheduler"] + (f", dashboard {info['dashboard']}" if info["dashboard"] else "")
                say(f"Dask: {info['workers']} workers at {where}")

        for job in jobs:
            job["progress_interval"] = float(progress_interval)
        results = run_jobs(jobs, workers or os.cpu_count() or 1, scheduler, dashboard, started, event, prog.result)
    if write is not None and tty:
        write("\n")
    for res in results:
        entry = report.setdefault(res["id"], {})
        if res.get("ok"):
            entry.update(status="aged", points=res["points"], cell_size=res["stats"]["cell_size"],
                         simulated=res["simulated"], seconds=res["seconds"], cpu_seconds=res.get("cpu_seconds"),
                         peak_rss=res.get("peak_rss"), pid=res.get("pid"), frames=res["stats"]["frames"])
        else:
            entry.update(status="failed", error=res["error"], user_error=res.get("user_error", False),
                         seconds=res.get("seconds"))
    for j in jobs:
        report[j["id"]].update(folder=os.path.relpath(j["out"], os.path.abspath(out)), neighbours=len(j["neighbours"]))
    good = [e for e in report.values() if e["status"] != "failed"]
    cells = [e["cell_size"] for e in report.values() if e.get("cell_size") is not None]
    doc = {"city": os.path.abspath(city), "scenario": pipeline.name, "seed": s_seed,
           "cell_size": cell_size if cell_size is not None else (cells[0] if cells else None), "frames": frames,
           "radius": plan.radius if math.isfinite(plan.radius) else None, "shift": [float(v) for v in plan.shift],
           "points": sum(e["points"] for e in good), "seconds": time.perf_counter() - t0,
           "buildings": {b.id: report[b.id] for b in plan.buildings},
           "totals": totals(good, frames),
           "failed": {bid: e["error"] for bid, e in report.items() if e["status"] == "failed"}}
    if aged and good:
        folders = [os.path.join(out, e["folder"]) for e in good]
        doc["aged"] = [os.path.relpath(_merge_aged(out, folders, f, fmt), out) for f in aged for fmt in formats]
    write_json_atomic(os.path.join(out, REPORT), doc)
    return doc


def exit_code(doc: dict) -> int:
    """0 when every building is aged, 2 when the failed ones all failed for their input (bad geometry), else 1."""
    failed = [e for e in doc["buildings"].values() if e["status"] == "failed"]
    if not failed:
        return 0
    return 2 if all(e.get("user_error", True) for e in failed) else 1


def stdout_is_tty() -> bool:
    """True when standard output is a terminal (the progress line is then rewritten in place)."""
    try:
        return sys.stdout.isatty()
    except (AttributeError, ValueError):
        return False
