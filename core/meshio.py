"""Mesh files: PLY (read and write, with the per-face ``symbol``) and Wavefront OBJ (read).

PLY files written here are binary little-endian: vertices ``x y z`` (double), faces
``vertex_indices`` (list int int) plus int ``symbol`` and int ``facade``; the symbol names are
stored as header comments ``comment symbol <id> <name>``. The reader accepts ASCII and binary PLY
with any property types (extra properties are skipped) and reads variable-length face lists without a
Python loop over faces (list starts are found by pointer jumping).
"""

from __future__ import annotations

import os
import re

import numpy as np

from .errors import Problem, ProblemList
from .geom.csr import local_index
from .mesh import Mesh

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2", "ushort": "u2",
    "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4",
    "double": "f8", "float64": "f8",
}


def _bad(path: str, what: str, value: object = "") -> ProblemList:
    return ProblemList([Problem(str(path), "", value if value != "" else os.path.basename(str(path)), what)])


# ---------------------------------------------------------------------------------------------- PLY write
def escape_name(name: str) -> str:
    r"""A symbol name fit for one header line: backslashes and every character that is not printable (line
    breaks of any kind, control characters) escaped as ``\\``, ``\xNN``, ``\uNNNN`` or ``\UNNNNNNNN``;
    :func:`unescape_name` reverses it."""
    out = []
    for ch in name:
        code = ord(ch)
        if ch == "\\":
            out.append("\\\\")
        elif ch == " " or ch.isprintable():
            out.append(ch)
        else:
            out.append(f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}")
    return "".join(out)


def unescape_name(text: str) -> str:
    """The symbol name written by :func:`escape_name`."""
    return re.sub(r"\\(\\|x[0-9a-f]{2}|u[0-9a-f]{4}|U[0-9a-f]{8})",
                  lambda m: "\\" if m.group(1) == "\\" else chr(int(m.group(1)[1:], 16)), text)


def write_ply(path: str, mesh: Mesh) -> None:
    """Write ``mesh`` as binary little-endian PLY with per-face ``symbol`` and ``facade``.

    Symbol names go into header comments (``comment symbol <id> <name>``, line breaks and backslashes
    escaped), so :func:`read_ply` gives the same symbol table back. Raises ProblemList when the file cannot be written.
    """
    nf = mesh.n_faces
    sizes = mesh.face_sizes()
    header = ["ply", "format binary_little_endian 1.0", "comment ProcAge procedural model"]
    header += [f"comment symbol {i} {escape_name(name)}" for i, name in enumerate(mesh.symbols)]
    header += [f"element vertex {mesh.n_points}", "property double x", "property double y", "property double z",
               f"element face {nf}", "property list int int vertex_indices", "property int symbol",
               "property int facade", "end_header"]
    # one int32 record per face: count, indices..., symbol, facade
    rec = sizes + 3
    offs = np.zeros(nf + 1, np.int64)
    np.cumsum(rec, out=offs[1:])
    data = np.zeros(int(offs[-1]), np.int32)
    data[offs[:-1]] = sizes
    corner_pos = np.repeat(offs[:-1] + 1, sizes) + local_index(sizes)
    data[corner_pos] = mesh.face_points
    data[offs[1:] - 2] = mesh.symbol
    data[offs[1:] - 1] = mesh.facade
    try:
        with open(path, "wb") as fh:
            fh.write(("\n".join(header) + "\n").encode("utf-8"))
            fh.write(np.ascontiguousarray(mesh.points, dtype="<f8").tobytes())
            fh.write(data.astype("<i4").tobytes())
    except OSError as exc:
        raise _bad(path, f"a writable file ({exc.strerror})", str(path)) from None


# ---------------------------------------------------------------------------------------------- PLY read
def _parse_header(raw: bytes, path: str):
    found = re.search(rb"(?m)^end_header[ \t]*\r?$", raw[:1 << 24])  # the line, not a comment naming it
    end = found.start() if found else -1
    if not raw.startswith(b"ply") or end < 0:
        raise _bad(path, "a PLY file (starting with 'ply' and with an 'end_header' line)")
    nl = raw.find(b"\n", end)
    body_start = len(raw) if nl < 0 else nl + 1
    lines = raw[:end].decode("utf-8", errors="replace").splitlines()
    fmt = None
    elements: list[dict] = []
    symbols: dict[int, str] = {}
    for line in lines[1:]:
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "format":
            fmt = parts[1] if len(parts) > 1 else None
        elif parts[0] == "comment":
            m = re.match(r"\s*comment\s+symbol\s+(\d+)\s?(.*)$", line)
            if m:
                symbols[int(m.group(1))] = unescape_name(m.group(2))
        elif parts[0] == "element" and len(parts) == 3:
            elements.append({"name": parts[1], "count": int(parts[2]), "props": []})
        elif parts[0] == "property" and elements:
            if parts[1] == "list" and len(parts) == 5:
                elements[-1]["props"].append((parts[4], "list", _PLY_TYPES.get(parts[2]), _PLY_TYPES.get(parts[3])))
            elif len(parts) == 3:
                elements[-1]["props"].append((parts[2], "scalar", _PLY_TYPES.get(parts[1]), None))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise _bad(path, "a PLY format ascii, binary_little_endian or binary_big_endian", fmt)
    for el in elements:
        for p in el["props"]:
            if p[2] is None or (p[1] == "list" and p[3] is None):
                raise _bad(path, "PLY property types such as float, int, uchar", p[0])
    return fmt, elements, symbols, body_start


def _chain_starts(length: int, jump: np.ndarray, count: int) -> np.ndarray:
    """Positions 0, jump[0], jump[jump[0]], … (``count`` of them) by pointer doubling (no Python loop
    over records). ``jump`` (length,) int64 maps a record start to the next one (≥ length: past the end)."""
    sink = length
    j = np.minimum(np.append(jump, sink), sink).astype(np.int64)
    on = np.zeros(length + 1, bool)
    on[0] = True
    reached = 1
    while reached < count:  # log2(count) rounds
        nxt = j[np.flatnonzero(on)]
        on[nxt] = True
        j = j[j]
        reached *= 2
    on[sink] = False
    starts = np.flatnonzero(on)
    return starts[:count]


def check_finite(points: np.ndarray, path: str) -> None:
    """Raise ProblemList naming the file and the first vertex whose coordinates are not finite."""
    bad = np.flatnonzero(~np.isfinite(points).all(axis=1))
    if len(bad):
        raise ProblemList([Problem(str(path), f"vertex {int(bad[0]) + 1}", points[bad[0]].tolist(),
                                   f"finite coordinates ({len(bad)} vertices are not)")])


def read_ply(path: str) -> Mesh:
    """Read a PLY file (ASCII or binary) into a Mesh; per-face ``symbol`` and ``facade`` when present.

    Raises ProblemList naming the file when it is missing or not a PLY file this reader understands.
    """
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise _bad(path, f"a readable file ({exc.strerror})", str(path)) from None
    fmt, elements, symbols, pos = _parse_header(raw, path)
    verts = None
    faces_csr = None
    face_scalars: dict[str, np.ndarray] = {}
    try:
        if fmt == "ascii":
            tokens = np.array(raw[pos:].split(), dtype=np.float64)
            tpos = 0
            for el in elements:
                tpos, vals, lists = _read_element_tokens(tokens, tpos, el)
                if el["name"] == "vertex":
                    verts = vals
                elif el["name"] == "face":
                    faces_csr, face_scalars = lists, vals
        else:
            endian = "<" if fmt == "binary_little_endian" else ">"
            buf = np.frombuffer(raw, dtype=np.uint8, offset=pos)
            bpos = 0
            for el in elements:
                bpos, vals, lists = _read_element_binary(buf, bpos, el, endian)
                if el["name"] == "vertex":
                    verts = vals
                elif el["name"] == "face":
                    faces_csr, face_scalars = lists, vals
    except (IndexError, ValueError) as exc:
        raise _bad(path, f"a complete PLY file ({exc})") from None
    if verts is None or not all(k in verts for k in "xyz"):
        raise _bad(path, "a PLY file with a vertex element holding x, y, z")
    points = np.stack([verts["x"], verts["y"], verts["z"]], axis=1).astype(np.float64)
    check_finite(points, path)
    if faces_csr is None:
        offsets, fp = np.zeros(1, np.int64), np.zeros(0, np.int64)
    else:
        offsets, fp = faces_csr
    if len(fp) and (fp.min() < 0 or fp.max() >= len(points)):
        raise _bad(path, "face indices within the vertex list")
    nf = len(offsets) - 1
    names = [symbols[i] for i in sorted(symbols)] if symbols else [""]
    sym = face_scalars.get("symbol")
    sym = np.zeros(nf, np.int32) if sym is None else sym.astype(np.int32)
    if nf and (sym.min() < 0 or sym.max() >= len(names)):
        names = names + [str(i) for i in range(len(names), int(sym.max()) + 1)]
        sym = np.maximum(sym, 0)
    fac = face_scalars.get("facade")
    fac = np.full(nf, -1, np.int64) if fac is None else fac.astype(np.int64)
    return Mesh(points, offsets.astype(np.int64), fp.astype(np.int64), sym, names, fac, {})


def _read_element_tokens(tokens: np.ndarray, tpos: int, el: dict):
    """One ASCII element from the token stream; returns (new position, scalars dict, list CSR or None)."""
    props = el["props"]
    count = el["count"]
    lists = [p for p in props if p[1] == "list"]
    if not lists:
        width = len(props)
        block = tokens[tpos:tpos + width * count].reshape(count, width)
        return tpos + width * count, {p[0]: block[:, i] for i, p in enumerate(props)}, None
    # record length depends on the list counts: find record starts by pointer jumping
    li = [i for i, p in enumerate(props) if p[1] == "list"][0]
    if len(lists) > 1:
        raise ValueError("more than one list property in an element")
    before, after = li, len(props) - li - 1
    seg = tokens[tpos:]
    cnt_at = np.zeros(len(seg), np.int64)
    if len(seg) > before:
        cnt_at[:len(seg) - before] = seg[before:].astype(np.int64)
    jump = np.arange(len(seg)) + before + 1 + cnt_at + after
    starts = _chain_starts(len(seg), jump, count)
    if len(starts) < count:
        raise ValueError("fewer records than declared")
    n = seg[starts + before].astype(np.int64)
    # a record is: scalars before the list, the count n, n indices, scalars after the list
    vals = {p[0]: seg[starts + i] if i < li else seg[starts + i + n] for i, p in enumerate(props) if i != li}
    offsets = np.zeros(count + 1, np.int64)
    np.cumsum(n, out=offsets[1:])
    idx = np.repeat(starts + before + 1, n) + (np.arange(int(offsets[-1])) - np.repeat(offsets[:-1], n))
    fp = seg[idx].astype(np.int64)
    end = int(starts[-1] + before + 1 + n[-1] + after) if count else 0
    return tpos + end, vals, (offsets, fp)


def _read_element_binary(buf: np.ndarray, bpos: int, el: dict, endian: str):
    """One binary element; returns (new byte position, scalars dict, list CSR or None)."""
    props = el["props"]
    count = el["count"]
    if not any(p[1] == "list" for p in props):
        dt = np.dtype([(p[0], endian + p[2]) for p in props])
        arr = np.frombuffer(buf[bpos:bpos + dt.itemsize * count].tobytes(), dtype=dt, count=count)
        return bpos + dt.itemsize * count, {p[0]: arr[p[0]].astype(np.float64) for p in props}, None
    li = [i for i, p in enumerate(props) if p[1] == "list"]
    if len(li) > 1:
        raise ValueError("more than one list property in an element")
    li = li[0]
    pre = sum(np.dtype(p[2]).itemsize for p in props[:li])
    post = sum(np.dtype(p[2]).itemsize for p in props[li + 1:])
    cdt = np.dtype(endian + props[li][2])
    idt = np.dtype(endian + props[li][3])
    seg = buf[bpos:]
    m = len(seg)
    cs = cdt.itemsize
    # the list count read at every byte position (as if a record started there)
    padded = np.concatenate([seg, np.zeros(pre + cs, np.uint8)])
    win = np.lib.stride_tricks.sliding_window_view(padded[pre:], cs)[:m]
    cnt = np.ascontiguousarray(win).view(cdt).reshape(-1).astype(np.int64)
    jump = np.arange(m) + pre + cs + np.maximum(cnt, 0) * idt.itemsize + post
    starts = _chain_starts(m, jump, count)
    if len(starts) < count:
        raise ValueError("fewer records than declared")
    n = cnt[starts]
    vals: dict[str, np.ndarray] = {}
    off = 0
    for i, p in enumerate(props):
        if i == li:
            continue
        dt = np.dtype(endian + p[2])
        base = starts + off if i < li else starts + pre + cs + n * idt.itemsize + (off - pre)
        vals[p[0]] = _gather(seg, base, dt)
        off += dt.itemsize
    offsets = np.zeros(count + 1, np.int64)
    np.cumsum(n, out=offsets[1:])
    local = np.arange(int(offsets[-1])) - np.repeat(offsets[:-1], n)
    at = np.repeat(starts + pre + cs, n) + local * idt.itemsize
    fp = _gather(seg, at, idt).astype(np.int64)
    end = int(starts[-1] + pre + cs + n[-1] * idt.itemsize + post) if count else 0
    return bpos + end, vals, (offsets, fp)


def _gather(seg: np.ndarray, at: np.ndarray, dt: np.dtype) -> np.ndarray:
    """Values of type ``dt`` at byte positions ``at`` of the byte array ``seg``."""
    if len(at) == 0:
        return np.zeros(0, dt)
    idx = at[:, None] + np.arange(dt.itemsize)[None, :]
    if idx.max() >= len(seg):
        raise IndexError("record past the end of the file")
    return np.ascontiguousarray(seg[idx]).view(dt).reshape(-1)


# ---------------------------------------------------------------------------------------------- OBJ read
def read_obj(path: str) -> Mesh:
    """Read a Wavefront OBJ file (``v`` and ``f`` lines; ``f`` entries may be ``v/vt/vn``, negative
    indices count from the end). Groups (``g``/``o``) and materials (``usemtl``) become symbols.

    Raises ProblemList naming the file for a missing file or a malformed line. Reading loops over the
    file's lines (an I/O step for detail models, not a hot path).
    """
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            text = fh.read()
    except OSError as exc:
        raise _bad(path, f"a readable file ({exc.strerror})", str(path)) from None
    verts: list[list[float]] = []
    faces: list[list[int]] = []
    face_sym: list[int] = []
    symbols = [""]
    current = 0
    for lineno, line in enumerate(text.splitlines(), 1):
        parts = line.split()
        if not parts or parts[0].startswith("#"):
            continue
        try:
            if parts[0] == "v":
                verts.append([float(parts[1]), float(parts[2]), float(parts[3])])
            elif parts[0] == "f":
                idx = []
                for tok in parts[1:]:
                    i = int(tok.split("/")[0])
                    idx.append(i - 1 if i > 0 else len(verts) + i)
                if len(idx) < 3:
                    raise ValueError("a face needs three corners")
                faces.append(idx)
                face_sym.append(current)
            elif parts[0] in ("g", "o", "usemtl") and len(parts) > 1:
                name = " ".join(parts[1:])
                if name not in symbols:
                    symbols.append(name)
                current = symbols.index(name)
        except (ValueError, IndexError) as exc:
            raise ProblemList([Problem(str(path), f"line {lineno}", line.strip(), f"a valid OBJ line ({exc})")]) \
                from None
    points = np.array(verts, np.float64).reshape(-1, 3)
    check_finite(points, path)
    mesh = Mesh.from_faces(points, faces) if faces else Mesh(points, np.zeros(1, np.int64), np.zeros(0, np.int64),
                                                               np.zeros(0, np.int32), [""], np.zeros(0, np.int64), {})
    if len(mesh.face_points) and (mesh.face_points.min() < 0 or mesh.face_points.max() >= len(points)):
        raise _bad(path, "face indices within the vertex list")
    mesh.symbols = symbols
    mesh.symbol = np.array(face_sym, np.int32)
    return mesh
