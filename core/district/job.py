"""One building of a district aged into its own folder: the job a Dask task runs (numpy and stdlib only).

A job is a plain dict (a :func:`spec`), so it pickles anywhere and reads the same on every worker. It opens
the scenario on the building ``FILE#ID`` with only its planned neighbours as occluders (the same reading and
the same :class:`~core.run.Run` as ``python -m core simulate --building FILE#ID``, which takes every other
building), steps or loads every frame through the building's frame cache, and writes its statistics. A
frame is a function of the parameters, the seed and the frame number only, so a job gives the same bytes in
any process, after any restart, and when it is run again after its worker was killed (the frame files are
written atomically; a dead writer's lock is broken by the next one).

Folder of a building (``DIR/buildings/<folder>/``): ``cache/`` (the frame cache), ``stats.json`` (the
``simulate`` stats document plus ``building``, ``key``, ``param_hash`` and ``shift``, written last: its
presence with the run's key marks the building complete) and ``aged_<frame>.ply`` / ``aged_<frame>.glb`` with
``--aged`` (:data:`AGED_FORMATS`).
"""

from __future__ import annotations

import hashlib
import os
import time
import traceback
from collections.abc import Callable

import numpy as np

from ..atomic import write_json_atomic
from ..errors import FrameError, ProcAgeError
from ..grammar.model import ProceduralModel
from ..importers.building import ImportedBuilding
from ..importers.cityjson import load_document, read_cityjson
from ..run import Run, frame_stats

STATS = "stats.json"
AGED_FORMATS = ("ply", "glb")
"""The file formats of the aged output: PLY (per-face ``symbol``, core.meshio) and binary glTF (core.glb)."""
CACHE = "cache"
_DOCS: dict[tuple, dict] = {}  # this process' parsed city file (one), keyed by path, size and mtime


def spec(scenario: str, city: str, building_id: str, neighbours: list[str], frames: int, out: str, key: str,
         seed: int | None = None, cell_size: float | None = None, aged_frames: list[int] | None = None,
         district_shift=None, weight: float = 1.0, aged_formats: tuple[str, ...] = ("ply",)) -> dict:
    """The job of one building as a plain dict (paths made absolute: workers may run elsewhere)."""
    return {"scenario": os.path.abspath(scenario), "city": os.path.abspath(city), "id": building_id,
            "neighbours": list(neighbours), "frames": int(frames), "out": os.path.abspath(out), "key": key,
            "seed": seed, "cell_size": cell_size, "aged_frames": list(aged_frames or []),
            "district_shift": [float(v) for v in (district_shift if district_shift is not None else (0, 0, 0))],
            "weight": float(weight), "aged_formats": list(aged_formats)}


def aged_file(out: str, frame: int, fmt: str = "ply") -> str:
    """Path of a building's aged model of ``frame`` inside its folder ``out`` in format ``fmt`` (ply, glb)."""
    return os.path.join(out, f"aged_{frame:04d}.{fmt}")


def _document(path: str) -> dict:
    """The parsed CityJSON document of ``path``, read once per process while the file stays the same."""
    st = os.stat(path)
    key = (os.path.abspath(path), st.st_size, st.st_mtime_ns)
    if key not in _DOCS:
        _DOCS.clear()
        _DOCS[key] = load_document(path)
    return _DOCS[key]


def neighbours_digest(neighbours: list[str]) -> str:
    """sha256 hex of the ordered neighbour ids (what the occluders of a building are, given the file)."""
    return hashlib.sha256("\n".join(neighbours).encode("utf-8")).hexdigest()


def open_building(job: dict, cache_dir: str | None = None) -> tuple[Run, np.ndarray]:
    """The :class:`Run` of ``job``'s building with its planned neighbours as occluders (``cache_dir`` its frame
    cache, or None for frames in memory) and the shift (3,) its coordinates were moved by."""
    from ..scenario import open_scenario

    path, bid = job["city"], job["id"]
    city = read_cityjson(path, object_id=bid, others=job["neighbours"], doc=_document(path))
    occ = city.occluders if city.occluders.n_faces else None
    imported = ImportedBuilding(ProceduralModel(city.mesh), occ, path, city.shift)
    run = open_scenario(job["scenario"], job["seed"], cache_dir, building=f"{path}#{bid}",
                        cell_size=job["cell_size"], imported=imported,
                        cache_extra={"neighbours": neighbours_digest(job["neighbours"])})
    return run, city.shift


def peak_rss_bytes() -> int | None:
    """Peak resident memory of this process in bytes (None where the platform does not say)."""
    try:
        import resource
    except ImportError:
        return None
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak) * (1 if os.uname().sysname == "Darwin" else 1024)


def _write_aged(run: Run, frame: int, out: str, formats: list[str], name: str, delta: np.ndarray) -> None:
    """The aged building of ``frame`` (debris included) moved by ``delta`` into the district's coordinates, in
    each of ``formats`` (the glb's node named ``name``)."""
    from ..aging.apply import age_model
    from ..glb import write_glb
    from ..mesh import merge
    from ..meshio import write_ply

    aged = age_model(run.model, run.grid, run.state(frame), list(run.pipeline.nodes), frame=frame, seed=run.seed)
    mesh = merge([aged.mesh] + ([aged.debris] if aged.debris.n_faces else []))
    mesh.points = mesh.points + delta
    for fmt in formats:
        path = aged_file(out, frame, fmt)
        if fmt == "glb":
            write_glb(path, [(name, mesh)])
        else:  # written beside, then renamed over: a reader never sees half a file
            tmp = os.path.join(out, f".{os.path.basename(path)}.{os.getpid()}.tmp")
            write_ply(tmp, mesh)
            os.replace(tmp, path)


def age_building(job: dict, progress: Callable[[dict], None] | None = None) -> dict:
    """Age ``job``'s building for ``job["frames"]`` frames into ``job["out"]``; never raises.

    ``progress(event)`` gets ``{"id", "frame", "frames", "simulated", "pid"}`` after each frame. Returns
    ``{"id", "ok", "points", "simulated", "loaded", "seconds", "cpu_seconds" (this thread's), "peak_rss", "pid",
    "stats"}`` on success (``stats``
    the building's stats document), ``{"id", "ok": False, "error", "user_error", "pid", …}`` on failure.
    """
    t0, c0 = time.perf_counter(), time.thread_time()
    base = {"id": job["id"], "pid": os.getpid()}
    run = None
    try:
        os.makedirs(job["out"], exist_ok=True)
        run, shift = open_building(job, os.path.join(job["out"], CACHE))
        simulated = [0]
        n = job["frames"]
        if job["aged_frames"]:
            from ..aging.budget import check_aging_budget

            check_aging_budget(run.model, run.grid, list(run.pipeline.nodes))
        frames = []
        for f in range(1, n + 1):
            try:
                st = run.state(f, progress=lambda *_: simulated.__setitem__(0, simulated[0] + 1))
                frames.append({"frame": f, **frame_stats(run.grid, st)})
            except (FrameError, KeyboardInterrupt):
                raise
            except Exception as exc:  # noqa: BLE001 - any failure is reported with its frame
                raise FrameError(f, exc) from exc
            if progress is not None:
                progress({**base, "frame": f, "frames": n, "simulated": simulated[0]})
        delta = np.asarray(shift, np.float64) - np.asarray(job["district_shift"], np.float64)
        for f in job["aged_frames"]:
            _write_aged(run, f, job["out"], job.get("aged_formats") or ["ply"], job["id"], delta)
        stats = {"scenario": run.pipeline.name, "seed": run.seed, "cell_size": run.grid.cell_size,
                 "points": run.grid.n, "building": job["id"], "key": job["key"],
                 "param_hash": run.cache.param_hash if run.cache is not None else None,
                 "shift": [float(v) for v in shift], "aged_frames": job["aged_frames"], "frames": frames}
        write_json_atomic(os.path.join(job["out"], STATS), stats)
        return {**base, "ok": True, "points": run.grid.n, "simulated": simulated[0], "loaded": n - simulated[0],
                "seconds": time.perf_counter() - t0, "cpu_seconds": time.thread_time() - c0,
                "peak_rss": peak_rss_bytes(), "stats": stats,
                "notes": run.fitted + ([run.notice] if run.notice else [])}
    except FrameError as exc:
        return {**base, "ok": False, "error": str(exc), "user_error": exc.user_error,
                "seconds": time.perf_counter() - t0}
    except ProcAgeError as exc:
        return {**base, "ok": False, "error": str(exc), "user_error": True, "seconds": time.perf_counter() - t0}
    except Exception as exc:  # noqa: BLE001 - a job reports every failure of its building, by id
        return {**base, "ok": False, "error": f"{type(exc).__name__}: {exc}", "user_error": False,
                "traceback": traceback.format_exc(), "seconds": time.perf_counter() - t0}
    finally:
        if run is not None and run.cache is not None:
            run.cache.close()
