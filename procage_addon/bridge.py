"""The one module that moves data between numpy (the core) and Blender meshes.

Everything goes through ``foreach_set``/``foreach_get`` with contiguous arrays of the exact dtype
Blender stores (float32 for positions and FLOAT attributes, int32 for indices and INT attributes):
a float64 array costs ~100× more, a Python loop over mesh elements far more (docs/DEVELOPING.md).

Conventions on a Blender mesh written from a core :class:`Mesh`:

- face attribute ``symbol`` (INT, FACE): index into the symbol table, which is stored on the mesh as
  the custom property ``procage_symbols`` (list of str);
- face attribute ``facade`` (INT, FACE): the facade id;
- every entry of ``Mesh.attrs`` as a FACE attribute of a matching type; the original numpy dtypes are
  kept in the custom property ``procage_face_attrs`` ({name: dtype string}) so that a round trip gives
  back exactly the arrays that went in (float64 values pass through float32, so they are exact only
  when float32-representable, as are the points).

Blender meshes must not be in Edit Mode while read or written here (their data arrays are stale or
empty then): call ``obj.update_from_editmode()`` first.
"""

from __future__ import annotations

import bpy
import numpy as np

from ..core.errors import GeometryError
from ..core.mesh import Mesh

SYMBOL_ATTR = "symbol"
FACADE_ATTR = "facade"
SYMBOLS_PROP = "procage_symbols"
FACE_ATTRS_PROP = "procage_face_attrs"
COLOR_ATTR = "procage_color"

# Blender attribute type for a numpy dtype kind/size, and the foreach key of its data items
_VALUE_KEY = {"FLOAT": "value", "INT": "value", "INT8": "value", "BOOLEAN": "value",
              "FLOAT_VECTOR": "vector", "FLOAT_COLOR": "color"}
_NP_OF = {"FLOAT": np.float32, "INT": np.int32, "INT8": np.int8, "BOOLEAN": np.bool_,
          "FLOAT_VECTOR": np.float32, "FLOAT_COLOR": np.float32}
_WIDTH = {"FLOAT_VECTOR": 3, "FLOAT_COLOR": 4}
_INT32 = np.iinfo(np.int32)


def blender_type(dtype: np.dtype) -> str:
    """The Blender attribute type (``"BOOLEAN"``, ``"FLOAT"``, ``"INT8"`` or ``"INT"``) that stores values of
    numpy ``dtype``; GeometryError for a dtype Blender cannot store (complex, strings, objects)."""
    dtype = np.dtype(dtype)
    if dtype.kind == "b":
        return "BOOLEAN"
    if dtype.kind == "f":
        return "FLOAT"
    if dtype.kind in "iu":
        return "INT8" if dtype == np.int8 else "INT"
    raise GeometryError(f"face attribute of dtype {dtype} cannot be stored on a Blender mesh")


def _domain_size(me: bpy.types.Mesh, domain: str) -> int:
    return {"POINT": len(me.vertices), "FACE": len(me.polygons), "CORNER": len(me.loops),
            "EDGE": len(me.edges)}[domain]


# ---------------------------------------------------------------------------------------- attributes
def ensure_attribute(me: bpy.types.Mesh, name: str, data_type: str, domain: str) -> bpy.types.Attribute:
    """The attribute ``name`` with the given type and domain, created only when missing.

    ``attributes.new`` with a taken name silently creates ``name.001``: look it up first, and replace
    it only when its type or domain differ.
    """
    attr = me.attributes.get(name)
    if attr is not None and (attr.data_type != data_type or attr.domain != domain):
        me.attributes.remove(attr)
        attr = None
    if attr is None:
        attr = me.attributes.new(name, data_type, domain)
    return attr


def write_attribute(me: bpy.types.Mesh, name: str, values: np.ndarray, data_type: str, domain: str) -> None:
    """Write ``values`` ((N,) or (N, k) for vectors/colours, N = size of the domain) into an attribute."""
    kept = _KEPT.get(me.as_pointer())
    if kept is not None:
        kept[1].pop(name, None)
    _write(me, name, values, data_type, domain)


_KEPT: dict[int, tuple[int, dict[str, np.ndarray]]] = {}
"""Per mesh (pointer): its ``session_uid`` and the arrays :func:`write_changed` wrote last, by attribute name. Any
other write of the name through this module, :func:`write_mesh` and :func:`forget_kept` drop them."""


def fixed(a: np.ndarray) -> bool:
    """True for a read-only array that owns its data: its values cannot change (a layer the frame cache shares between
    frames, a display array kept as it was made)."""
    return not a.flags.writeable and a.base is None


def write_changed(me: bpy.types.Mesh, name: str, values: np.ndarray, data_type: str, domain: str) -> bool:
    """:func:`write_attribute` unless the attribute holds these values already: ``values`` is the very array this
    function wrote to it last and cannot have changed since (:func:`fixed`), nothing else wrote the name since through
    this module, and the attribute still exists. Returns True when written.

    No values are compared: the frame cache gives the layers a frame leaves as they were as the same read-only arrays
    (core.cache), so this costs nothing and saves the copy Blender makes of a layer shared with the evaluated mesh
    before it is written (~0.3 ms at 2×10⁵ points) for each of them."""
    arr = np.ascontiguousarray(values, dtype=_NP_OF[data_type])
    ptr, uid = me.as_pointer(), me.session_uid
    kept = _KEPT.get(ptr)
    if kept is None or kept[0] != uid:
        kept = _KEPT[ptr] = (uid, {})
    if (kept[1].get(name) is arr and fixed(arr) and arr.size == _domain_size(me, domain) * _WIDTH.get(data_type, 1)
            and me.attributes.find(name) >= 0):
        return False
    kept[1].pop(name, None)
    _write(me, name, arr, data_type, domain)
    kept[1][name] = arr
    return True


def forget_kept(me: bpy.types.Mesh | None = None) -> None:
    """Forget what :func:`write_changed` wrote on ``me`` (on every mesh when None): after undo, a file load, or writes
    made around this module."""
    if me is None:
        _KEPT.clear()
    else:
        _KEPT.pop(me.as_pointer(), None)


def _write(me: bpy.types.Mesh, name: str, values: np.ndarray, data_type: str, domain: str) -> None:
    n = _domain_size(me, domain)
    arr = np.ascontiguousarray(values, dtype=_NP_OF[data_type]).reshape(-1)
    width = _WIDTH.get(data_type, 1)
    if arr.size != n * width:
        raise GeometryError(f"attribute {name!r}: {arr.size // max(width, 1)} values for {n} {domain.lower()} "
                            "elements")
    attr = ensure_attribute(me, name, data_type, domain)
    attr.data.foreach_set(_VALUE_KEY[data_type], arr)


def read_attribute(me: bpy.types.Mesh, name: str, domain: str | None = None) -> np.ndarray | None:
    """The values of attribute ``name`` ((N,) or (N, k)) in Blender's dtype, or None when it is missing
    (or lives on another domain than ``domain``)."""
    attr = me.attributes.get(name)
    if attr is None or (domain is not None and attr.domain != domain) or attr.data_type not in _VALUE_KEY:
        return None
    width = _WIDTH.get(attr.data_type, 1)
    out = np.empty(_domain_size(me, attr.domain) * width, dtype=_NP_OF[attr.data_type])
    attr.data.foreach_get(_VALUE_KEY[attr.data_type], out)
    return out.reshape(-1, width) if width > 1 else out


def write_point_float(me: bpy.types.Mesh, name: str, values: np.ndarray) -> None:
    """Write a FLOAT attribute on the POINT domain; ``values`` is (P,) and is sent as float32."""
    write_attribute(me, name, values, "FLOAT", "POINT")


def read_point_float(me: bpy.types.Mesh, name: str) -> np.ndarray | None:
    """(P,) float32 values of a FLOAT POINT attribute, or None when missing."""
    attr = me.attributes.get(name)
    if attr is None or attr.domain != "POINT" or attr.data_type != "FLOAT":
        return None
    return read_attribute(me, name)


def write_point_layers(me: bpy.types.Mesh, layers: dict[str, np.ndarray]) -> None:
    """Write several (P,) float32 POINT layers at once (e.g. ``rain``, ``shield``, ``support``, ``composite``)."""
    for name, values in layers.items():
        write_point_float(me, name, values)


DEFAULT_RAMP = np.array([[0.05, 0.10, 0.40, 1.0], [0.95, 0.95, 0.95, 1.0], [0.70, 0.05, 0.05, 1.0]], np.float32)


_LUT_STEPS = 512  # table entries per ramp segment: stops land exactly on entries


def ramp_table(ramp: np.ndarray) -> np.ndarray:
    """((K-1)·512 + 1, 4) float32 lookup table of the colour ramp ``ramp`` ((K, 4) float32 evenly spaced RGBA
    stops), interpolated linearly; every stop lands exactly on an entry. (1, 4) for a single stop."""
    ramp = np.asarray(ramp, np.float32).reshape(-1, 4)
    k = len(ramp)
    if k == 1:
        return ramp.copy()
    x = np.linspace(0.0, k - 1.0, (k - 1) * _LUT_STEPS + 1)
    return np.stack([np.interp(x, np.arange(k), ramp[:, c]) for c in range(4)], axis=1).astype(np.float32)


_TABLES: dict[bytes, tuple[int, np.ndarray]] = {}  # ramp bytes -> (entries, table rows as 16-byte items)


def _table_items(ramp: np.ndarray) -> tuple[int, np.ndarray]:
    """(entries, (T,) complex128) :func:`ramp_table` of ``ramp`` with each RGBA row one 16-byte item: a 1-D
    take of items is several times faster than taking rows of the (T, 4) table, with the same bytes."""
    key = ramp.tobytes()
    hit = _TABLES.get(key)
    if hit is None:
        table = np.ascontiguousarray(ramp_table(ramp), dtype=np.float32)
        hit = (len(table), table.view(np.complex128).reshape(-1))
        if len(_TABLES) >= 16:
            _TABLES.clear()
        _TABLES[key] = hit
    return hit


def layer_colors(values: np.ndarray, lo: float = 0.0, hi: float = 1.0, ramp: np.ndarray | None = None) -> np.ndarray:
    """(N, 4) float32 RGBA of (N,) values mapped from [lo, hi] onto ``ramp`` ((K, 4) evenly spaced stops),
    through a lookup table of 512 entries per segment (values between entries round to the nearest)."""
    ramp = DEFAULT_RAMP if ramp is None else np.ascontiguousarray(ramp, np.float32).reshape(-1, 4)
    n_entries, items = _table_items(ramp)
    span = hi - lo if hi > lo else 1.0
    scale = np.float32((n_entries - 1) / span)
    t = (np.asarray(values, np.float32) - np.float32(lo)) * scale
    np.clip(t, 0.0, n_entries - 1, out=t)
    np.rint(t, out=t)
    return items[t.astype(np.intp).reshape(-1)].view(np.float32).reshape(-1, 4)


def write_layer_color(me: bpy.types.Mesh, values: np.ndarray, lo: float = 0.0, hi: float = 1.0,
                      ramp: np.ndarray | None = None, name: str = COLOR_ATTR) -> None:
    """Show one (P,) layer as a FLOAT_COLOR POINT attribute and make it the active colour attribute."""
    write_attribute(me, name, layer_colors(values, lo, hi, ramp), "FLOAT_COLOR", "POINT")
    colors = me.color_attributes
    if colors.active_color_name != name:
        colors.active_color_name = name


# ---------------------------------------------------------------------------------------- geometry
def write_mesh(me: bpy.types.Mesh, mesh: Mesh) -> None:
    """Replace the geometry of the Blender mesh ``me`` by ``mesh`` in place.

    The datablock (its name, materials, users and the objects using it) is kept; its geometry and
    attributes are replaced. Writes positions, faces, the ``symbol`` and ``facade`` FACE attributes,
    the symbol table and every ``mesh.attrs`` entry. Raises GeometryError for a malformed mesh (before
    anything is changed).
    """
    sizes = mesh.face_sizes()
    if mesh.n_faces and int(sizes.min()) < 3:
        raise GeometryError(f"mesh has a face with {int(sizes.min())} corners (at least 3 needed)")
    if len(mesh.face_points) and (int(mesh.face_points.min()) < 0 or int(mesh.face_points.max()) >= mesh.n_points):
        raise GeometryError("mesh has a face corner pointing past its points")
    if mesh.n_points > _INT32.max or len(mesh.face_points) > _INT32.max:
        raise GeometryError(f"mesh too large for Blender: {mesh.n_points} points")
    attrs = {k: np.asarray(v) for k, v in mesh.attrs.items()}
    for k, v in attrs.items():
        if len(v) != mesh.n_faces:
            raise GeometryError(f"face attribute {k!r} has {len(v)} values for {mesh.n_faces} faces")
        kind = blender_type(v.dtype)
        if kind == "INT" and len(v) and (int(v.min()) < _INT32.min or int(v.max()) > _INT32.max):
            raise GeometryError(f"face attribute {k!r} does not fit in 32-bit integers")

    forget_kept(me)
    me.clear_geometry()
    me.vertices.add(mesh.n_points)
    me.loops.add(len(mesh.face_points))
    me.polygons.add(mesh.n_faces)
    me.attributes["position"].data.foreach_set(
        "vector", np.ascontiguousarray(mesh.points, dtype=np.float32).reshape(-1))
    me.polygons.foreach_set("loop_start", np.ascontiguousarray(mesh.face_offsets[:-1], dtype=np.int32))
    _set_corner_verts(me, mesh.face_points)
    me.update(calc_edges=True)
    _fix_edge_selection(me)

    write_attribute(me, SYMBOL_ATTR, mesh.symbol, "INT", "FACE")
    write_attribute(me, FACADE_ATTR, mesh.facade, "INT", "FACE")
    me[SYMBOLS_PROP] = [str(s) for s in mesh.symbols]
    for k, v in attrs.items():
        write_attribute(me, k, v, blender_type(v.dtype), "FACE")
    me[FACE_ATTRS_PROP] = {k: v.dtype.str for k, v in attrs.items()}


def _set_corner_verts(me: bpy.types.Mesh, corners: np.ndarray) -> None:
    arr = np.ascontiguousarray(corners, dtype=np.int32)
    attr = me.attributes.get(".corner_vert")
    if attr is not None and attr.data_type == "INT":  # ~150x faster than loops.foreach_set("vertex_index")
        attr.data.foreach_set("value", arr)
    else:
        me.loops.foreach_set("vertex_index", arr)


def _corner_verts(me: bpy.types.Mesh) -> np.ndarray:
    out = np.empty(len(me.loops), dtype=np.int32)
    attr = me.attributes.get(".corner_vert")
    if attr is not None and attr.data_type == "INT":
        attr.data.foreach_get("value", out)
    else:
        me.loops.foreach_get("vertex_index", out)
    return out


def _fix_edge_selection(me: bpy.types.Mesh) -> None:
    """Edge calculation after ``vertices/loops/polygons.add`` leaves ``.select_edge`` typed INT32_2D (bpy 5.0.1):
    writing edge selection into it then crashes Blender, so drop it (it is recreated as BOOLEAN on demand)."""
    attr = me.attributes.get(".select_edge")
    if attr is not None and attr.data_type != "BOOLEAN":
        me.attributes.remove(attr)


def symbols_of(me: bpy.types.Mesh) -> list[str]:
    """The symbol table stored on a mesh ([""] when it has none)."""
    table = me.get(SYMBOLS_PROP)
    return [str(s) for s in table] if table is not None and len(table) else [""]


def read_mesh(me: bpy.types.Mesh, extra_face_attrs: tuple[str, ...] = ()) -> Mesh:
    """The core :class:`Mesh` of a Blender mesh (not in Edit Mode).

    points (P, 3) float64, faces in Blender's order, ``symbol`` from the ``symbol`` attribute (0 and the
    table [""] when absent), ``facade`` from the ``facade`` attribute (-1 when absent), ``attrs`` from
    the attributes :func:`write_mesh` recorded (with their original dtypes) plus ``extra_face_attrs``
    (FACE attributes read in Blender's dtype, e.g. ``"material_index"``; missing ones are skipped).
    """
    n_c, n_f = len(me.loops), len(me.polygons)
    pts = read_points(me)
    starts = np.empty(n_f, dtype=np.int32)
    me.polygons.foreach_get("loop_start", starts)
    corners = _corner_verts(me)
    offsets = np.empty(n_f + 1, dtype=np.int64)
    offsets[:-1] = starts
    offsets[-1] = n_c

    symbols = symbols_of(me)
    sym = read_attribute(me, SYMBOL_ATTR, "FACE")
    symbol = (np.zeros(n_f, np.int32) if sym is None else sym.astype(np.int32, copy=False))
    if n_f and (int(symbol.min()) < 0 or int(symbol.max()) >= len(symbols)):
        symbols = symbols + [f"symbol_{i}" for i in range(len(symbols), int(symbol.max()) + 1)]
        symbol = np.maximum(symbol, 0)
    fac = read_attribute(me, FACADE_ATTR, "FACE")
    facade = np.full(n_f, -1, np.int64) if fac is None else fac.astype(np.int64)

    attrs: dict[str, np.ndarray] = {}
    recorded = me.get(FACE_ATTRS_PROP)
    for name, dt in (recorded.items() if recorded is not None else ()):
        vals = read_attribute(me, name, "FACE")
        if vals is not None:
            attrs[name] = vals.astype(np.dtype(str(dt)))
    for name in extra_face_attrs:
        if name not in attrs:
            vals = read_attribute(me, name, "FACE")
            if vals is not None:
                attrs[name] = vals
    return Mesh(pts.astype(np.float64), offsets, corners.astype(np.int64), symbol, symbols, facade,
                attrs)


def read_points(me: bpy.types.Mesh) -> np.ndarray:
    """(P, 3) float32 point positions."""
    pts = np.empty(len(me.vertices) * 3, dtype=np.float32)
    if len(pts):
        me.attributes["position"].data.foreach_get("vector", pts)
    return pts.reshape(-1, 3)


def write_points(me: bpy.types.Mesh, points: np.ndarray) -> None:
    """Move the points of ``me`` ((P, 3), same count) without touching topology."""
    arr = np.ascontiguousarray(points, dtype=np.float32).reshape(-1)
    if arr.size != len(me.vertices) * 3:
        raise GeometryError(f"{arr.size // 3} positions for a mesh of {len(me.vertices)} points")
    me.attributes["position"].data.foreach_set("vector", arr)
    me.update()


# ---------------------------------------------------------------------------------------- selection
_SELECT = {"POINT": ".select_vert", "EDGE": ".select_edge", "FACE": ".select_poly"}


def _get_select(me: bpy.types.Mesh, domain: str) -> np.ndarray:
    out = np.zeros(_domain_size(me, domain), dtype=bool)
    attr = me.attributes.get(_SELECT[domain])
    if attr is not None and attr.data_type == "BOOLEAN" and attr.domain == domain:
        attr.data.foreach_get("value", out)  # ~100x faster than polygons.foreach_get("select")
    return out


def _set_select(me: bpy.types.Mesh, domain: str, mask: np.ndarray) -> None:
    attr = me.attributes.get(_SELECT[domain])
    if attr is not None and (attr.data_type != "BOOLEAN" or attr.domain != domain):
        me.attributes.remove(attr)  # see _fix_edge_selection
        attr = None
    if attr is None:
        attr = me.attributes.new(_SELECT[domain], "BOOLEAN", domain)
    attr.data.foreach_set("value", np.ascontiguousarray(mask, dtype=bool))


def face_selection(me: bpy.types.Mesh) -> np.ndarray:
    """(F,) bool face selection flags (Object Mode data; sync Edit Mode first)."""
    return _get_select(me, "FACE")


def set_face_selection(me: bpy.types.Mesh, mask: np.ndarray) -> None:
    """Select exactly the faces in ``mask`` (F,) bool, and the points and edges they use."""
    mask = np.ascontiguousarray(mask, dtype=bool)
    if len(mask) != len(me.polygons):
        raise GeometryError(f"{len(mask)} selection flags for {len(me.polygons)} faces")
    _set_select(me, "FACE", mask)
    corners = _corner_verts(me)
    starts = np.empty(len(me.polygons), dtype=np.int32)
    me.polygons.foreach_get("loop_start", starts)
    sizes = np.diff(np.append(starts, len(corners)))
    vsel = np.zeros(len(me.vertices), dtype=bool)
    vsel[corners[np.repeat(mask, sizes)]] = True
    _set_select(me, "POINT", vsel)
    ev = np.empty(len(me.edges) * 2, dtype=np.int32)
    attr = me.attributes.get(".edge_verts")
    if attr is not None and attr.data_type == "INT32_2D":
        attr.data.foreach_get("value", ev)
    else:
        me.edges.foreach_get("vertices", ev)
    _set_select(me, "EDGE", vsel[ev].reshape(-1, 2).all(axis=1))
    me.update()
