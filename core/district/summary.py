"""What a district run already has and what it adds up to: the key of a building's job, which buildings are
complete (skipped by a second run), and the district's statistics (per building, and totals per symbol per
frame).

The key of a job is the cache hash of the scenario as written (its nodes' parameters with the cell size
override, the files they read, the seed, the core version) plus the city file's digest, the building's id
and its neighbours: everything the building's frames are a function of (the scenario fitted to the building
is a function of these too). A building is complete when its ``stats.json`` carries the key and at least
the frames asked for, its frame cache (same parameter hash) lists every one of them, and the aged files
asked for exist.
"""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np

from ..cache import pipeline_hash, read_manifest
from ..presets import load_scenario
from ..run import STATS_LAYERS
from .job import CACHE, STATS, aged_file, neighbours_digest


def scenario_key(scenario: str, seed: int | None, cell_size: float | None) -> tuple[str, int, object]:
    """``(hash, seed, pipeline)`` of the scenario file as the district runs it (before it is fitted)."""
    from ..scenario import with_cell_size

    pipeline = load_scenario(scenario)
    if cell_size is not None:
        pipeline = with_cell_size(pipeline, cell_size)
    s = int(pipeline.seed if seed is None else seed)
    return pipeline_hash(pipeline, s), s, pipeline


def job_key(scenario_hash: str, city_digest: str, building_id: str, neighbours: list[str]) -> str:
    """The key of one building's job (module docstring)."""
    return canonical_hash({"scenario": scenario_hash, "city": city_digest, "id": building_id,
                               "neighbours": neighbours_digest(neighbours)})


def canonical_hash(doc: dict) -> str:
    """sha256 hex of ``doc`` as canonical JSON."""
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def complete_stats(out: str, key: str, frames: int, aged_frames: list[int], aged_formats=("ply",)) -> dict | None:
    """The building's stats document (its first ``frames`` frames) when the building in folder ``out`` is
    complete for ``key`` (module docstring), else None."""
    try:
        with open(os.path.join(out, STATS), encoding="utf-8") as fh:
            doc = json.load(fh)
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("key") != key or len(doc.get("frames") or []) < frames:
        return None
    man = read_manifest(os.path.join(out, CACHE))
    if man is None or man.get("param_hash") != doc.get("param_hash"):
        return None
    listed = set((man.get("frames") or {}).keys())
    if any(str(f) not in listed for f in range(1, frames + 1)):
        return None
    if any(not os.path.isfile(aged_file(out, f, fmt)) for f in aged_frames for fmt in aged_formats):
        return None
    return {**doc, "frames": doc["frames"][:frames]}


def totals(stats: list[dict], frames: int) -> list[dict]:
    """Per frame, the figures of every symbol (and ``all``) over the buildings' ``stats`` documents: points
    summed, ``destroyed`` and the layer means weighted by the points."""
    out = []
    keys = ("destroyed",) + STATS_LAYERS
    for f in range(frames):
        groups: dict[str, np.ndarray] = {}
        for doc in stats:
            fr = doc["frames"][f]
            for name, g in list(fr["groups"].items()) + [("\0all", fr["all"])]:
                row = np.array([g["points"]] + [g.get(k, 0.0) * g["points"] for k in keys], np.float64)
                groups[name] = groups.get(name, 0.0) + row
        figures = {}
        for name, row in groups.items():
            p = row[0]
            figures[name] = {"points": int(p), **{k: float(row[i + 1] / p) if p else 0.0 for i, k in enumerate(keys)}}
        all_ = figures.pop("\0all", {"points": 0, **{k: 0.0 for k in keys}})
        out.append({"frame": f + 1, "groups": dict(sorted(figures.items())), "all": all_})
    return out
