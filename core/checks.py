"""Checks of a scenario against the building it runs on, before anything is simulated: symbols that name
nothing on the building, an empty model, and faces turned inward."""

from __future__ import annotations

import numpy as np

from .errors import Problem, ProblemList
from .fit import SYMBOL_PARAMS
from .grammar.model import ProceduralModel
from .schema import Pipeline
from .stacks import AGING_STAGES


def model_names(model: ProceduralModel) -> set[str]:
    """The symbols a scenario node may name on ``model``: its faces' symbols, its instances' symbols and
    their asset names."""
    names = set(model.mesh.symbol_counts())
    ins = model.inserts
    if ins.n:
        names |= {model.mesh.symbols[i] for i in np.unique(ins.symbol)} | set(ins.names)
    return names


def check_names(pipeline: Pipeline, model: ProceduralModel, where: str) -> None:
    """Raise ProblemList for every symbol of a grid, semantics, simulation or aging node that names nothing on
    ``model`` (as ``build`` refuses the same mistake in a building)."""
    have = model_names(model)
    problems = []
    for node in pipeline.nodes:
        if node.schema.stage not in AGING_STAGES:
            continue
        for name in SYMBOL_PARAMS:
            values = tuple(getattr(node.params, name, ()) or ())
            if not any(p.name == name for p in node.schema.params):
                continue
            missing = [v for v in values if v != "*" and v not in have]
            if missing:
                problems.append(Problem(where, f"{node.type}.{name}", missing[0] if len(missing) == 1 else missing,
                                        f"symbols of the building: {', '.join(sorted(have))}"))
    if problems:
        raise ProblemList(problems)


def check_model(model: ProceduralModel, where: str) -> list[str]:
    """Raise ProblemList for a model without faces; return warnings (faces turned inward, with the count).

    A closed surface whose faces point outward encloses a positive volume; the faces of a part (a solid of
    the grammar, an object of an import) whose volume is negative are counted as turned inward (a flipped
    import: rain would fall on the inside). Faces of no part (``part`` -1) are not counted."""
    mesh = model.mesh
    if mesh.n_faces == 0:
        raise ProblemList([Problem(where, "building", 0, "a building with at least one face")])
    tris, tri_face = mesh.triangulate()
    p = mesh.points
    vol = np.einsum("ij,ij->i", p[tris[:, 0]], np.cross(p[tris[:, 1]], p[tris[:, 2]])) / 6.0
    part = mesh.attrs.get("part", mesh.attrs.get("object"))
    if part is None:
        part = np.zeros(mesh.n_faces, np.int64)
    part = np.asarray(part, np.int64)
    solid = part[tri_face] >= 0  # faces of no solid (part -1: copies, an underside) enclose nothing
    per_part = np.bincount(part[tri_face][solid], weights=vol[solid], minlength=int(part.max(initial=-1)) + 1)
    inward = int(np.isin(part, np.flatnonzero(per_part < 0)).sum())
    if inward:
        return [f"{inward} of {mesh.n_faces} faces enclose a negative volume: they face inward (flip the normals "
                f"of the imported mesh, or rain falls on the inside)"]
    return []
