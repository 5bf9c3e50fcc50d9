"""A scenario made ready to run: its building (a preset, a CityJSON/OBJ/PLY file or an override), an
optional cell size override and extra occluders, all resolved into one :class:`~core.run.Run`."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence

from .cache import file_digest
from .checks import check_model, check_names
from .errors import FrameError, Problem, ProblemList, ProcAgeError
from .fit import fit_to_symbols
from .grammar import build
from .importers.building import ImportedBuilding, load_mesh_building
from .importers.refs import is_mesh_file, split_reference
from .mesh import Mesh, merge
from .presets import load_building, load_scenario
from .run import Run, frame_stats
from .schema import Node, Pipeline


def with_param(pipeline: Pipeline, node_type: str, name: str, value, option: str) -> Pipeline:
    """``pipeline`` with the parameter ``name`` of its ``node_type`` nodes set to ``value``, checked by the node's
    schema; a bad value raises ProblemList naming ``option`` (the command-line option that gave it)."""
    nodes = []
    for node in pipeline.nodes:
        if node.type == node_type:
            table = {**node.schema.to_table(node.params), name: value}
            table.pop("type")
            try:
                node = Node(node.type, node.schema.make(**table), node.enabled)
            except ProblemList as exc:
                raise ProblemList([Problem(option, p.key, p.value, p.expected) for p in exc.problems]) from None
        nodes.append(node)
    return Pipeline(tuple(nodes), pipeline.name, pipeline.seed, pipeline.settings)


def with_cell_size(pipeline: Pipeline, cell_size: float) -> Pipeline:
    """``pipeline`` with the cell size of its subdivide_grid nodes replaced (checked by the node's schema)."""
    return with_param(pipeline, "subdivide_grid", "cell_size", cell_size, "--cell-size")


def with_lot(pipeline: Pipeline, footprint: list[float]) -> Pipeline:
    """``pipeline`` with the footprint of its ``extrude`` nodes replaced by ``footprint`` (flat x, y list)."""
    if not any(n.type == "extrude" for n in pipeline.nodes):
        raise ProblemList([Problem("--lot", "nodes", pipeline.name, "a preset with an extrude node (its footprint "
                                   "is the lot)")])
    return with_param(pipeline, "extrude", "footprint", footprint, "--lot")


def scenario_nodes(pipeline: Pipeline) -> tuple[Node, ...]:
    """The scenario's own nodes: every node after the building's grammar nodes."""
    grammar = {id(n) for n in pipeline.stage("mass", "component", "facade", "insert")}
    return tuple(n for n in pipeline.nodes if id(n) not in grammar)


def open_scenario(path: str, seed: int | None = None, cache_dir: str | None = None, building: str | None = None,
                  cell_size: float | None = None, occluders: str | None = None,
                  imported: ImportedBuilding | None = None, cache_extra: dict | None = None) -> Run:
    """The :class:`Run` of the scenario file ``path``.

    ``building`` (``FILE`` or ``FILE#ID``: a TOML preset, CityJSON, OBJ or PLY file) replaces the
    scenario's building; ``cell_size`` the grid's cell size; ``occluders`` names a mesh file whose faces
    only block rain (a CityJSON one is moved as the aged CityJSON building was, so neighbours stay
    neighbours). A CityJSON building's other buildings block rain too. The cache hash covers the
    building and occluder files' contents. ``imported`` is ``building`` already read (the district reads
    each building with only its near neighbours as occluders); ``cache_extra`` joins the cache hash.
    """
    pipeline = load_scenario(path)
    if cell_size is not None:
        pipeline = with_cell_size(pipeline, cell_size)
    ref = building if building is not None else pipeline.settings.get("building")
    model, occ, extra, shift, notes = None, [], {}, None, []
    if ref is not None and is_mesh_file(ref):
        imported = load_mesh_building(ref) if imported is None else imported
        model, shift = imported.model, imported.shift
        if imported.occluders is not None:
            occ.append(imported.occluders)
        file, oid = split_reference(ref)
        extra["building"] = {"digest": file_digest(file), "id": oid}
        pipeline = Pipeline(scenario_nodes(pipeline), pipeline.name, pipeline.seed, pipeline.settings)
        pipeline, notes = fit_to_symbols(pipeline, model.mesh.symbol_counts())
    elif building is not None:
        if not os.path.isfile(building):
            raise ProblemList([Problem("--building", "", building, "an existing building file (.toml, .json, "
                                       ".obj or .ply)")])
        nodes = load_building(building).nodes + scenario_nodes(pipeline)
        pipeline = Pipeline(tuple(nodes), pipeline.name, pipeline.seed, pipeline.settings)
    if occluders is not None:
        occ.append(_occluder_mesh(occluders, shift))
        extra["occluders"] = file_digest(split_reference(occluders)[0])
    extra.update(cache_extra or {})
    if model is None:
        model = build(pipeline, int(pipeline.seed if seed is None else seed))
    notes = notes + check_model(model, path)
    check_names(pipeline, model, path)
    run = Run(pipeline, seed, cache_dir, occluders=merge(occ) if occ else None, model=model,
              cache_extra=extra or None)
    run.fitted = notes
    return run


def _occluder_mesh(ref: str, shift) -> Mesh:
    """Every face of the mesh file ``ref`` (a CityJSON file moved by the aged building's ``shift``)."""
    got = load_mesh_building(ref, shift=shift)
    parts = [got.model.mesh] + ([got.occluders] if got.occluders is not None else [])
    return merge(parts)


def aged_path(pattern: str, frame: int) -> str:
    """The output path of ``frame``: ``{frame}`` in ``pattern`` replaced by the frame number (Python's format
    syntax, so ``{frame:04d}`` pads it); a pattern without ``{frame}`` is the path itself."""
    if "{frame" in pattern:
        try:
            return pattern.format(frame=frame)
        except (ValueError, IndexError, KeyError) as exc:
            raise ProblemList([Problem("--aged", "", pattern, f"a path with {{frame}} ({exc})")]) from None
    return pattern


def parse_frames(text: str, last: int) -> list[int]:
    """``"10,20-22,60"`` → ``[10, 20, 21, 22, 60]``, each in ``1..last``; a ProblemList names the bad item."""
    out: list[int] = []
    for item in str(text).split(","):
        a, sep, b = item.strip().partition("-")
        try:
            lo = int(a)
            hi = int(b) if sep else lo
        except ValueError:
            raise ProblemList([Problem("--aged-frames", "", item, "frame numbers or ranges like 10,20-30")]) \
                from None
        if not (1 <= lo <= hi <= last):
            raise ProblemList([Problem("--aged-frames", "", item, f"frames within 1..{last}, ascending ranges")])
        out.extend(range(lo, hi + 1))
    return sorted(set(out))


def write_aged(run: Run, frame: int, path: str) -> dict:
    """Write the aged building of ``frame`` (debris included, symbol ``debris``) as PLY with the per-face
    ``symbol``; return its aging statistics."""
    from .aging.apply import age_model
    from .meshio import write_ply

    state = run.state(frame)
    aged = age_model(run.model, run.grid, state, list(run.pipeline.nodes), frame=frame, seed=run.seed)
    parts = [aged.mesh] + ([aged.debris] if aged.debris.n_faces else [])
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    write_ply(path, merge(parts))
    return aged.stats


def simulate(path: str, frames: int | None = None, seed: int | None = None, cache_dir: str | None = None,
             progress: Callable[[str], None] | None = None, building: str | None = None,
             cell_size: float | None = None, occluders: str | None = None, aged: str | None = None,
             aged_frames: Sequence[int] | str | None = None) -> dict:
    """Run a scenario file for ``frames`` frames and return the stats document (docs/DEVELOPING.md,
    "Contracts"): ``{"scenario", "seed", "cell_size", "points", "frames": [{"frame", "groups", "all"}]}``.

    ``building``, ``cell_size`` and ``occluders`` as in :func:`open_scenario`; ``aged`` (a PLY path pattern
    with ``{frame}``) writes the aged building of ``aged_frames`` (default: the last frame). A frame that
    fails raises :class:`~core.errors.FrameError` naming it.
    """
    run = open_scenario(path, seed, cache_dir, building, cell_size, occluders)
    pipeline = run.pipeline
    n_frames = int(frames if frames is not None else dict(pipeline.settings).get("frames", 30))
    if n_frames < 1:
        raise ProcAgeError(f"--frames {n_frames}: expected a whole number >= 1")
    if isinstance(aged_frames, str):
        aged_frames = parse_frames(aged_frames, n_frames)
    wanted = set(aged_frames or [n_frames]) if aged else set()
    if aged and len(wanted) > 1 and "{frame" not in aged:
        raise ProblemList([Problem("--aged", "", aged, "a path with {frame} when several frames are written")])
    if aged:  # refused before the first frame is simulated, not after the last
        from .aging.budget import check_aging_budget

        check_aging_budget(run.model, run.grid, list(pipeline.nodes))
    if progress is not None:
        for line in run.fitted + ([run.notice] if run.notice else []):
            progress(f"note: {line}")
    stats = {"scenario": pipeline.name, "seed": run.seed, "cell_size": run.grid.cell_size, "points": run.grid.n,
             "frames": []}
    for f in range(1, n_frames + 1):
        t0 = time.perf_counter()
        try:
            st = run.state(f)
            fs = frame_stats(run.grid, st)
            if f in wanted:
                out = aged_path(aged, f)
                write_aged(run, f, out)
                if progress is not None:
                    progress(f"frame {f}: aged building -> {out}")
        except (FrameError, KeyboardInterrupt):
            raise
        except Exception as exc:  # noqa: BLE001 - any failure is reported with its frame
            raise FrameError(f, exc) from exc
        dt = time.perf_counter() - t0
        stats["frames"].append({"frame": f, **fs})
        if progress is not None:
            a = fs["all"]
            progress(f"frame {f}/{n_frames}: {dt * 1000:.0f} ms, destroyed {a['destroyed']:.3f}, "
                     f"composite {a['composite']:.3f}, rain {a['rain']:.3f}")
    return stats
