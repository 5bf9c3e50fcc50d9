"""What a frame cache is keyed by: the parameter hash of a pipeline (its nodes' tables, the files they read, the seed,
the cache format and core versions) and the content digest of a file."""

from __future__ import annotations

import hashlib
import json
import os
from typing import Any

from . import __version__
from .node_files import FILE_PARAMS
from .schema import Pipeline

CACHE_VERSION = 2
"""The frame file format (core.cache): part of every parameter hash, so a cache of another format is outdated."""


def file_digest(path: str) -> str:
    """sha256 hex of the bytes of the file ``path``."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _read_files(node) -> dict | None:
    """``{"file", "sha256"}`` of the file a node reads (``core.schema.FILE_PARAMS``), or None."""
    entry = FILE_PARAMS.get(node.type)
    if entry is None:
        return None
    name, resolve = entry
    path = resolve(getattr(node.params, name))
    if path is None or not os.path.isfile(path):
        return None
    return {"file": os.path.abspath(path), "sha256": file_digest(path)}


def pipeline_hash(pipeline: Pipeline, seed: int, extra: Any = None) -> str:
    """A stable hash (sha256 hex) of everything a cached state depends on.

    Covers the enabled nodes of every stage except "aging" (aging is recomputed from the cached state,
    so changing it keeps the cache valid) as their parameter tables (``NodeSchema.to_table``), in
    order, with the content of every file a node reads (a material preset, a detail model), plus
    ``seed``, the cache format and core versions and ``extra`` (any JSON-able value: occluders, a
    source file's hash …). Canonical JSON: sorted keys, no whitespace.
    """
    nodes = []
    for node in pipeline.nodes:
        if not node.enabled:
            continue
        schema = node.schema
        if schema.stage == "aging":
            continue
        table = schema.to_table(node.params)
        read = _read_files(node)
        if read is not None:
            table["_reads"] = read
        nodes.append(table)
    doc = {"cache_version": CACHE_VERSION, "core_version": __version__, "seed": int(seed), "nodes": nodes,
           "extra": extra}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=True, default=repr)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
