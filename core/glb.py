"""Binary glTF 2.0 (``.glb``) of core meshes, written and read with numpy and the standard library only.

A file holds one node per named mesh (a building: ``name`` its id), each with a mesh whose primitives are its
faces of one symbol (triangulated, :meth:`core.mesh.Mesh.triangulate`) and carry the material of that symbol
(materials named by symbol, shared by every mesh of the file). The primitives of a mesh share one ``POSITION``
accessor (float32, every point of the mesh) and each has its own ``indices`` accessor (uint32 triangles); no
normals are written, so a viewer draws the faces flat, as the spec asks when normals are absent.

glTF is Y up: a core point ``(x, y, z)`` (Z up, metres) is stored as ``(x, z, -y)`` and read back as it was.
The layout follows the spec: little-endian, a 12-byte header (magic ``glTF``, version 2, total length), a JSON
chunk padded with spaces and a BIN chunk padded with zeros to 4 bytes, every buffer view 4-byte aligned, and the
``min``/``max`` of every ``POSITION`` accessor (of the float32 values stored).
"""

from __future__ import annotations

import hashlib
import json
import struct
from collections.abc import Sequence

import numpy as np

from .atomic import write_atomic
from .errors import Problem, ProblemList
from .mesh import Mesh

MAGIC = 0x46546C67  # b"glTF" read as a little-endian uint32
VERSION = 2
CHUNK_JSON = 0x4E4F534A  # b"JSON"
CHUNK_BIN = 0x004E4942  # b"BIN\0"
FLOAT, UNSIGNED_INT = 5126, 5125
TRIANGLES = 4
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
GENERATOR = "ProcAge core.glb"


def _pad(data: bytes, fill: bytes) -> bytes:
    return data + fill * (-len(data) % 4)


def symbol_colour(name: str) -> list[float]:
    """A stable muted RGBA base colour (4,) for the material of symbol ``name`` (from its sha1)."""
    h = hashlib.sha1(name.encode("utf-8")).digest()
    return [round(0.35 + 0.5 * h[i] / 255.0, 4) for i in range(3)] + [1.0]


def to_y_up(points: np.ndarray) -> np.ndarray:
    """(P, 3) Z-up points → (P, 3) float32 glTF Y-up points ``(x, z, -y)``."""
    p = np.asarray(points, np.float64)
    return np.stack([p[:, 0], p[:, 2], -p[:, 1]], axis=1).astype("<f4")


def from_y_up(points: np.ndarray) -> np.ndarray:
    """(P, 3) glTF Y-up points → (P, 3) float64 Z-up points (inverse of :func:`to_y_up`)."""
    p = np.asarray(points, np.float64)
    return np.stack([p[:, 0], -p[:, 2], p[:, 1]], axis=1)


def glb_bytes(meshes: Sequence[tuple[str, Mesh]]) -> bytes:
    """The ``.glb`` file of ``meshes`` (pairs of node name and mesh) as bytes (module docstring).

    A mesh without faces becomes a node without a mesh (glTF meshes need a primitive). Raises ProblemList for
    points that are not finite (glTF has no place for them)."""
    doc: dict = {"asset": {"version": "2.0", "generator": GENERATOR}, "scene": 0, "scenes": [{"nodes": []}],
                 "nodes": [], "meshes": [], "materials": [], "accessors": [], "bufferViews": [], "buffers": []}
    blobs: list[bytes] = []
    offset = 0
    materials: dict[str, int] = {}

    def view(data: bytes, target: int) -> int:
        nonlocal offset
        doc["bufferViews"].append({"buffer": 0, "byteOffset": offset, "byteLength": len(data), "target": target})
        blobs.append(_pad(data, b"\0"))
        offset += len(blobs[-1])
        return len(doc["bufferViews"]) - 1

    for name, mesh in meshes:
        node: dict = {"name": str(name)}
        doc["scenes"][0]["nodes"].append(len(doc["nodes"]))
        doc["nodes"].append(node)
        if mesh.n_faces == 0 or mesh.n_points == 0:
            continue
        if not np.isfinite(mesh.points).all():
            raise ProblemList([Problem(str(name), "points", "not finite", "finite coordinates for glTF")])
        tris, tri_face = mesh.triangulate()
        if len(tris) == 0:
            continue
        pos = to_y_up(mesh.points)
        acc_pos = len(doc["accessors"])
        doc["accessors"].append({"bufferView": view(pos.tobytes(), ARRAY_BUFFER), "componentType": FLOAT,
                                 "count": len(pos), "type": "VEC3", "min": [float(v) for v in pos.min(axis=0)],
                                 "max": [float(v) for v in pos.max(axis=0)]})
        sym = mesh.symbol[tri_face]
        order = np.argsort(sym, kind="stable")
        used, starts, counts = np.unique(sym[order], return_index=True, return_counts=True)
        idx_view = view(np.ascontiguousarray(tris[order], dtype="<u4").tobytes(), ELEMENT_ARRAY_BUFFER)
        prims = []
        for s, start, count in zip(used.tolist(), starts.tolist(), counts.tolist()):
            sname = mesh.symbols[s]
            if sname not in materials:
                materials[sname] = len(doc["materials"])
                doc["materials"].append({"name": sname, "pbrMetallicRoughness": {
                    "baseColorFactor": symbol_colour(sname), "metallicFactor": 0.0, "roughnessFactor": 0.9}})
            doc["accessors"].append({"bufferView": idx_view, "byteOffset": 12 * start, "componentType": UNSIGNED_INT,
                                     "count": 3 * count, "type": "SCALAR"})
            prims.append({"attributes": {"POSITION": acc_pos}, "indices": len(doc["accessors"]) - 1,
                          "material": materials[sname], "mode": TRIANGLES, "extras": {"symbol": sname}})
        node["mesh"] = len(doc["meshes"])
        doc["meshes"].append({"name": str(name), "primitives": prims})
    for key in ("meshes", "materials", "accessors", "bufferViews"):
        if not doc[key]:
            del doc[key]
    binary = b"".join(blobs)
    if binary:
        doc["buffers"] = [{"byteLength": len(binary)}]
    else:
        del doc["buffers"]
    text = _pad(json.dumps(doc, separators=(",", ":"), ensure_ascii=False).encode("utf-8"), b" ")
    chunks = struct.pack("<II", len(text), CHUNK_JSON) + text
    if binary:
        chunks += struct.pack("<II", len(binary), CHUNK_BIN) + binary
    return struct.pack("<III", MAGIC, VERSION, 12 + len(chunks)) + chunks


def write_glb(path: str, meshes: Sequence[tuple[str, Mesh]]) -> None:
    """Write :func:`glb_bytes` of ``meshes`` to ``path`` atomically (ProcAgeError naming the path on failure)."""
    data = glb_bytes(meshes)
    write_atomic(path, lambda fh: fh.write(data))


def parse_glb(data: bytes, where: str = "glb") -> tuple[dict, bytes]:
    """``(JSON document, BIN chunk bytes)`` of a ``.glb`` file's bytes; ProblemList naming ``where`` and the
    bad field (magic, version, length, chunk) otherwise."""
    def bad(key: str, value, want: str) -> ProblemList:
        return ProblemList([Problem(where, key, value, want)])

    if len(data) < 20:
        raise bad("length", len(data), "a glb file of at least 20 bytes")
    magic, version, length = struct.unpack_from("<III", data, 0)
    if magic != MAGIC:
        raise bad("magic", hex(magic), "glTF")
    if version != VERSION:
        raise bad("version", version, "2")
    if length != len(data):
        raise bad("length", length, f"the file's size {len(data)}")
    pos, doc, binary = 12, None, b""
    while pos < length:
        if pos + 8 > length:
            raise bad("chunk", pos, "a whole chunk header")
        size, kind = struct.unpack_from("<II", data, pos)
        if size % 4 or pos + 8 + size > length:
            raise bad("chunk", size, "a 4-byte aligned chunk inside the file")
        body = data[pos + 8:pos + 8 + size]
        if doc is None:
            if kind != CHUNK_JSON:
                raise bad("chunk", hex(kind), "the JSON chunk first")
            try:
                doc = json.loads(body.decode("utf-8"))
            except (UnicodeDecodeError, ValueError) as exc:
                raise bad("JSON", str(exc), "a JSON document") from None
        elif kind == CHUNK_BIN and not binary:
            binary = body
        pos += 8 + size
    if doc is None:
        raise bad("chunk", "none", "a JSON chunk")
    return doc, binary


def accessor(doc: dict, binary: bytes, index: int) -> np.ndarray:
    """The data of accessor ``index`` as an array ((count, 3) float32 for VEC3 floats, (count,) otherwise)."""
    acc = doc["accessors"][index]
    bv = doc["bufferViews"][acc["bufferView"]]
    dtype = {FLOAT: "<f4", UNSIGNED_INT: "<u4"}[acc["componentType"]]
    width = {"SCALAR": 1, "VEC3": 3}[acc["type"]]
    start = bv.get("byteOffset", 0) + acc.get("byteOffset", 0)
    arr = np.frombuffer(binary, dtype, acc["count"] * width, start)
    return arr.reshape(-1, 3) if width == 3 else arr


def read_glb(path: str) -> list[tuple[str, Mesh]]:
    """The meshes of a ``.glb`` file written by :func:`write_glb`: per node ``(name, mesh)``, the mesh's faces
    the triangles, their symbols the primitives' material names (points back in Z up, float64)."""
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise ProblemList([Problem(str(path), "", str(path), f"a readable file ({exc.strerror})")]) from None
    doc, binary = parse_glb(data, str(path))
    mats = [m.get("name", "") for m in doc.get("materials", [])]
    out = []
    for node in doc.get("nodes", []):
        if "mesh" not in node:
            out.append((node.get("name", ""), Mesh.empty()))
            continue
        parts = []
        for prim in doc["meshes"][node["mesh"]]["primitives"]:
            pts = from_y_up(accessor(doc, binary, prim["attributes"]["POSITION"]))
            tris = accessor(doc, binary, prim["indices"]).astype(np.int64).reshape(-1, 3)
            sym = mats[prim["material"]] if "material" in prim else ""
            n = len(tris)
            parts.append((pts, tris, sym, n))
        pts = parts[0][0]
        symbols = list(dict.fromkeys(p[2] for p in parts))
        fp = np.concatenate([p[1].ravel() for p in parts])
        sym = np.concatenate([np.full(p[3], symbols.index(p[2]), np.int32) for p in parts])
        nf = len(sym)
        out.append((node.get("name", ""), Mesh(pts, np.arange(nf + 1, dtype=np.int64) * 3, fp, sym, symbols,
                                               np.full(nf, -1, np.int64), {})))
    return out
