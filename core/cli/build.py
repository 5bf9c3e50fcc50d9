"""``python -m core build BUILDING.toml|RULES.cga -o model.ply [--json summary.json] [--seed S] [--attr n=v]
[--lot LOT.geojson[#i]|CITY.json#ID] [--occluders FILE[#ID]]``."""

from __future__ import annotations

import json
import os
import time

from ..errors import Problem, ProblemList
from ..grammar.build import build
from ..grammar.cga_file import attr_items
from ..grammar.lots import read_lot
from ..meshio import write_ply
from ..presets import load_building
from ..scenario import with_lot


def summary(mesh, inserts) -> dict:
    """The build summary: ``{"faces": n, "symbols": {name: faces}, "inserts": {asset: count}}`` of a
    realized mesh and the model's inserts."""
    return {"faces": int(mesh.n_faces), "symbols": mesh.symbol_counts(), "inserts": inserts.counts()}


def build_main(args) -> int:
    """Build the preset ``args.building``, write the realized model as PLY to ``args.output`` and the
    summary JSON to ``args.summary`` (when given). ``args.lot`` replaces the lot (a rule file's footprint or a
    preset's extrude footprints; a CityJSON building's neighbours then occlude its inserts), ``args.occluders``
    adds a mesh file's faces as other buildings (every building of a CityJSON file, or ``FILE#ID`` the one; moved
    as the lot was). Returns 0; user errors
    raise ProcAgeError (exit 2)."""
    t0 = time.perf_counter()
    lot = read_lot(args.lot) if getattr(args, "lot", None) else None
    if args.building.lower().endswith(".cga"):
        from ..grammar.cga_file import load_rules

        pipeline = load_rules(args.building, attr_items(getattr(args, "attr", None) or []),
                              lot.flat() if lot is not None else None)
    else:
        pipeline = load_building(args.building)
        if lot is not None:
            pipeline = with_lot(pipeline, lot.flat())
    occluders = [lot.occluders] if lot is not None and lot.occluders is not None else []
    if getattr(args, "occluders", None):
        from ..importers.building import load_mesh_building

        got = load_mesh_building(args.occluders, shift=None if lot is None else lot.shift)
        occluders.append(got.model.mesh)  # FILE: every building of the file, FILE#ID: that one
    try:
        model = build(pipeline, args.seed, occluders)
    except ProblemList as exc:
        # name the file rather than the pipeline
        raise ProblemList([Problem(args.building if p.where == pipeline.name else p.where, p.key, p.value,
                                   p.expected) for p in exc.problems]) from None
    mesh = model.realize()
    if mesh.n_faces == 0:
        raise ProblemList([Problem(args.building, "nodes", len(pipeline.nodes), "nodes that build at least one face "
                                   "(this pipeline leaves an empty model)")])
    for out in (args.output, args.summary):
        if out:
            try:
                os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
            except OSError as exc:
                raise ProblemList([Problem(out, "", out, f"a path whose folder can be made ({exc.strerror})")]) \
                    from None
    write_ply(args.output, mesh)
    info = summary(mesh, model.inserts)
    if args.summary:
        try:
            with open(args.summary, "w", encoding="utf-8") as fh:
                json.dump(info, fh, indent=2, sort_keys=True)
                fh.write("\n")
        except OSError as exc:
            raise ProblemList([Problem(args.summary, "", args.summary, f"a writable file ({exc.strerror})")]) from None
    dt = time.perf_counter() - t0
    ins = ", ".join(f"{k} {v}" for k, v in sorted(info["inserts"].items())) or "none"
    print(f"{pipeline.name}: {info['faces']} faces, inserts: {ins} ({dt:.2f} s) -> {args.output}")
    return 0
