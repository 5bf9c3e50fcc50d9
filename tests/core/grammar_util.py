"""Shared helpers of the grammar and mesh tests (imported by the test modules beside this file)."""

import numpy as np

from core.grammar import build
from core.presets import parse_nodes
from core.schema import Pipeline


def run(*nodes, seed=0):
    """Build a procedural model from node tables (as in a preset's [[nodes]]); fails on any problem."""
    parsed, problems = parse_nodes(list(nodes), "test")
    assert not problems, problems
    return build(Pipeline(tuple(parsed), "test", seed))


def signed_volume(mesh):
    """Signed volume (m³) of a closed mesh: positive when every face normal points outward."""
    tris, _ = mesh.triangulate()
    p = mesh.points[tris]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)
