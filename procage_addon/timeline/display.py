"""What the timeline writes into Blender: a frame's layers on the grid object and its aged mesh on the building.

The grid object gets the four layers of a state as FLOAT point attributes, their :data:`WETNESS_ATTR` and the
FLOAT_COLOR display colour of the chosen layer (:func:`write_grid_state`). The building gets the aged frame,
either as a plain mesh (:func:`write_aged_mesh`) or as a shell (:func:`write_aged_shell`: a topology shared by
the frames, with the faces a frame does not show flagged ``procage_hidden`` for the hide modifier), with
``rain``, ``composite``, the weathering marks (``stain``, ``growth``), the wetness and the display colour carried
over from each point's grid point. The
building's mesh is rebuilt only when the topology changes; otherwise points and face flags are written.
"""

from __future__ import annotations

import numpy as np

from ...core.stacks import peeling_layers
from ...core.state import LAYERS
from .. import bridge
from . import runtime


def _write_color_rows(me, rows: np.ndarray, changed: bool = False) -> None:
    """Write (P, 4) float32 colours (``bridge.layer_colors`` of a layer) as the display colour attribute (``changed``:
    only when they differ from the colours written last, bridge.write_changed)."""
    (bridge.write_changed if changed else bridge.write_attribute)(me, bridge.COLOR_ATTR, rows, "FLOAT_COLOR", "POINT")
    colors = me.color_attributes
    if colors.active_color_name != bridge.COLOR_ATTR:
        colors.active_color_name = bridge.COLOR_ATTR


def _display_max(state, layer: str) -> float:
    return max(float(state.rain.max(initial=0.0)), 1.0) if layer == "rain" else 1.0


MARK_LAYERS = ("stain", "growth")
"""State layers carried to the aged mesh as FLOAT point attributes besides rain and composite: the shipped
material shows them (dirt streaks, moss)."""

WETNESS_ATTR = "wetness"
"""FLOAT point attribute the shipped material darkens with: :func:`wetness` of ``rain``."""


def wetness(rain: np.ndarray, scale: np.ndarray | float | None) -> np.ndarray:
    """(N,) float32 wetness of (N,) ``rain``: ``rain`` is a water volume per grid point, growing with the
    surface a point stands for (core.simulation.surface), so it is scaled back to water per 0.1 m cell —
    ``max(rain, 0) · scale`` with ``scale`` the grid's (N,) factor (core.simulation.corrode.grid_factor, what
    corrosion uses) — and looks the same at any cell size. ``scale`` None: ``max(rain, 0)``."""
    out = np.maximum(np.asarray(rain, np.float32), np.float32(0.0))
    if scale is not None:
        out *= np.asarray(scale, np.float32)
    return out


def wetness_scale(grid) -> np.ndarray:
    """(N,) float32 the factor of :func:`wetness` for a core GridModel (kept on the grid by the core)."""
    from ...core.simulation.corrode import grid_factor

    return grid_factor(grid)


def write_grid_state(grid_obj, state, layer: str = "composite", scale: np.ndarray | None = None,
                     colors: bool = True) -> np.ndarray | None:
    """Write the layers of ``state`` ((N,) float32 each), their :data:`WETNESS_ATTR` (with the grid's
    ``scale``, see :func:`wetness`) and the colour of ``layer`` onto the grid object's mesh (N points);
    returns the (N, 4) float32 colours (the aged mesh shows the same ones). ``colors`` False: the grid is not
    drawn (the aged look hides it), so its colours are neither made nor written and None is returned (the frame
    handler draws the frame again when the grid is shown)."""
    me = grid_obj.data
    for name in LAYERS:  # a layer the frame left as it was is not written again (bridge.write_changed)
        bridge.write_changed(me, name, state.layer(name), "FLOAT", "POINT")
    bridge.write_changed(me, WETNESS_ATTR, wetness(state.rain, scale), "FLOAT", "POINT")
    rows = None
    if colors:
        rows = bridge.layer_colors(state.layer(layer), 0.0, _display_max(state, layer))
        _write_color_rows(me, rows, changed=True)
    me.update()
    return rows


def write_failed_grid(grid_obj, color: tuple[float, float, float, float]) -> None:
    """Mark the grid object's frame as failed: its four layers and :data:`WETNESS_ATTR` NaN (no value for this
    frame) and every point in the display ``color``."""
    me = grid_obj.data
    n = len(me.vertices)
    nan = np.full(n, np.nan, np.float32)
    bridge.write_point_layers(me, {**{name: nan for name in LAYERS}, WETNESS_ATTR: nan})
    _write_color_rows(me, np.tile(np.asarray(color, np.float32), (n, 1)))
    me.update()


def _same_topology(orun, me, mesh, key) -> bool:
    """True when ``me`` still holds what was last written for ``orun`` and ``mesh`` has the same faces and
    corners: the same shell ``key``, or (``key`` None) the same corner array."""
    last = orun.aged_topology
    if last is None:
        return False
    pointer, last_key, n_points, n_faces, n_corners, face_points = last
    if not (pointer == me.as_pointer() and last_key == key and n_points == mesh.n_points == len(me.vertices)
            and n_faces == mesh.n_faces == len(me.polygons) and n_corners == len(mesh.face_points) == len(me.loops)):
        return False
    return key is not None or np.array_equal(face_points, mesh.face_points)


_NOT_WRITTEN = ("uid", "record")  # working ids of the aging (int64, beyond Blender's 32-bit INT attributes)


def material_index(mesh, layers: list[str]) -> np.ndarray:
    """(F,) int32 material slot of every face of an aged ``mesh`` for the slots of
    ``shading.assign_aged_materials`` (one per symbol, then one per peeling layer): a face whose ``layer``
    attr is a layer shows that layer's material, the others their symbol's."""
    idx = np.ascontiguousarray(mesh.symbol, dtype=np.int32).copy()
    lay = mesh.attrs.get("layer")
    if lay is not None and len(layers):
        lay = np.asarray(lay)
        peeled = (lay >= 0) & (lay < len(layers))
        idx[peeled] = len(mesh.symbols) + lay[peeled].astype(np.int32)
    return idx


SHARP_ATTR = "sharp_face"
"""Blender's BOOLEAN face attribute for flat shading: set on every face of a shell, whose faces share points where
they use the same aged point (a wall and the side walls it joins; smooth shading would bend the normals there)."""


def _blender_mesh(mesh, layers: list[str], hidden: np.ndarray | None = None):
    """``mesh`` as written to Blender: without the working ids, with ``material_index`` as a face attribute
    (one attribute write instead of a per-polygon property loop) and, for a shell, its ``hidden`` flags and
    every face flat (:data:`SHARP_ATTR`)."""
    from ...core.mesh import Mesh

    attrs = {k: v for k, v in mesh.attrs.items() if k not in _NOT_WRITTEN}
    attrs["material_index"] = material_index(mesh, layers)
    if hidden is not None:
        attrs[runtime.HIDDEN_ATTR] = np.asarray(hidden, bool)
        attrs[SHARP_ATTR] = np.ones(mesh.n_faces, bool)
    return Mesh(mesh.points, mesh.face_offsets, mesh.face_points, mesh.symbol, mesh.symbols, mesh.facade, attrs)


_WRITTEN: dict[int, tuple] = {}
"""Per building mesh (pointer): ``(topology, {name: face array})`` — the shell's face flags last written on it while
it held ``topology`` (the ``orun.aged_topology`` tuple, by identity), so an unchanged flag is not written again."""


def forget_written(me) -> None:
    """Forget the face flags written on ``me`` (on every mesh when None; call after writing any of them outside
    :func:`write_aged_shell`)."""
    if me is None:
        _WRITTEN.clear()
    else:
        _WRITTEN.pop(me.as_pointer(), None)


def _written(orun, me) -> dict:
    entry = _WRITTEN.get(me.as_pointer())
    if entry is None or entry[0] is not orun.aged_topology:
        entry = (orun.aged_topology, {})
        _WRITTEN[me.as_pointer()] = entry
    return entry[1]


def _write_face_flag(me, written: dict, name: str, values: np.ndarray, data_type: str) -> None:
    """Write the FACE attribute ``name`` unless ``written`` says ``me`` holds these values already (the same array,
    or equal values: the shell's flags of neighbouring frames are mostly the same)."""
    last = written.get(name)
    if last is not None and (last is values or (last.shape == values.shape and np.array_equal(last, values))):
        return
    bridge.write_attribute(me, name, values, data_type, "FACE")
    written[name] = values


def _write_topology(orun, aged_obj, mesh, layers: list[str], key, hidden=None) -> None:
    me = aged_obj.data
    forget_written(me)
    bridge.write_mesh(me, _blender_mesh(mesh, layers, hidden))
    mkey = (me.as_pointer(), tuple(mesh.symbols), tuple(layers))
    if orun.material_key != mkey or len(me.materials) != len(mesh.symbols) + len(layers):
        from .. import shading

        shading.assign_aged_materials(aged_obj, list(mesh.symbols), mesh.symbol, mesh.attrs.get("layer"), layers)
        orun.material_key = mkey
    orun.aged_topology = (me.as_pointer(), key, mesh.n_points, mesh.n_faces, len(mesh.face_points),
                          None if key is not None else mesh.face_points)


def _write_face_attrs(me, out) -> None:
    """Rewrite the face attributes of ``out`` (a :func:`_blender_mesh`) on ``me`` (same faces)."""
    bridge.write_attribute(me, bridge.SYMBOL_ATTR, out.symbol, "INT", "FACE")
    bridge.write_attribute(me, bridge.FACADE_ATTR, out.facade, "INT", "FACE")
    for k, v in out.attrs.items():
        bridge.write_attribute(me, k, v, bridge.blender_type(np.asarray(v).dtype), "FACE")


def gather_rows(rows: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``rows[idx]`` of (N, 4) float32 ``rows`` as a 1-D take of 16-byte items (several times faster than a
    row gather: docs/DEVELOPING.md, "Blender facts"); the same bytes."""
    rows = np.ascontiguousarray(rows, np.float32)
    return rows.view(np.complex128).reshape(-1).take(idx).view(np.float32).reshape(-1, 4)


_INTP: list = [None, None]  # the grid index converted last and its np.intp copy (kept frames share grid indices)


def _intp(grid_index: np.ndarray) -> np.ndarray:
    """``grid_index`` as np.intp (the index type numpy's take converts to), converted once per array."""
    if grid_index.dtype == np.intp:
        return grid_index
    if _INTP[0] is not grid_index:
        _INTP[:] = [grid_index, grid_index.astype(np.intp)]
    return _INTP[1]


_CARRIED: dict[int, dict[str, tuple]] = {}
"""Per building mesh (pointer): ``{name: (grid index, source layer, carried values)}`` of the layers carried last, so
that a layer the frame left as it was (the same read-only array from the frame cache: the marks of a scenario without
them; the wetness scale) is not gathered again and its write is skipped (bridge.write_changed sees the same array)."""


def _take(me, name: str, source: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``source.take(idx)`` (read-only), the array carried last under ``name`` on ``me`` when ``idx`` and ``source``
    are the same arrays and ``source`` cannot have changed (bridge.fixed)."""
    memo = _CARRIED.setdefault(me.as_pointer(), {})
    last = memo.get(name)
    if last is not None and last[0] is idx and last[1] is source and bridge.fixed(source):
        return last[2]
    out = source.take(idx)
    out.flags.writeable = False
    memo[name] = (idx, source, out)
    return out


def _marks(me, state, idx: np.ndarray) -> dict:
    """The weathering marks the shipped material shows (``stain``, ``growth``) at the grid points ``idx``."""
    return {name: _take(me, name, getattr(state, name), idx) for name in MARK_LAYERS
            if getattr(state, name, None) is not None}


def _carry_layers(me, state, grid_index: np.ndarray, layer: str, colors: np.ndarray | None = None,
                  scale: np.ndarray | None = None) -> None:
    """``rain``, ``composite``, the weathering marks (``stain``, ``growth``), the wetness (with the grid's
    ``scale``) and the display colour of ``layer`` of each point's grid point; ``colors``: the grid's (N, 4)
    colours of ``layer`` when already made (gathered instead of made again)."""
    if colors is not None and len(colors) != state.n:
        colors = None
    idx = _intp(grid_index)
    rain = state.rain.take(idx)
    wet = wetness(rain, None if scale is None else _take(me, "wetness scale", scale, idx))
    out = {"rain": rain, "composite": state.composite.take(idx), WETNESS_ATTR: wet, **_marks(me, state, idx)}
    if colors is not None:  # the grid's colours, gathered
        rows = gather_rows(colors, idx)
    else:  # the same colours made from the layer's values at the points (colours are per value)
        rows = bridge.layer_colors(state.layer(layer).take(idx), 0.0, _display_max(state, layer))
    for name, values in out.items():
        bridge.write_changed(me, name, values, "FLOAT", "POINT")
    _write_color_rows(me, rows, changed=True)
    me.update()


def write_aged_mesh(orun, aged_obj, mesh, state, layer: str = "composite", grid_index: np.ndarray | None = None
                    ) -> None:
    """Replace the building's geometry by the aged ``mesh`` (positions only when the topology is
    unchanged) and carry ``rain``, ``composite`` and the display colour of ``layer`` over from the grid.

    grid_index : (P,) int grid point each mesh point shows (``AgedModel.grid_index``); the nearest grid
    point of each mesh point when None."""
    me = aged_obj.data
    layers = peeling_layers(orun.run.pipeline)
    if grid_index is None:
        from ...core.aging import grid_hash, nearest_grid_points

        if orun.lookup is None:
            orun.lookup = grid_hash(orun.run.grid)
        grid_index = nearest_grid_points(orun.lookup, mesh.points) if mesh.n_points else np.zeros(0, np.int64)
    out = _blender_mesh(mesh, layers)
    if not _same_topology(orun, me, mesh, None):
        _write_topology(orun, aged_obj, mesh, layers, None)
    else:  # same corners: move the points and rewrite the face attributes (other instances or layers)
        bridge.write_points(me, mesh.points)
        _write_face_attrs(me, out)
    orun.aged_map = np.asarray(grid_index, np.int64)
    _carry_layers(me, state, orun.aged_map, layer, scale=wetness_scale(orun.run.grid))


def write_aged_shell(orun, aged_obj, shell, state, layer: str = "composite", colors: np.ndarray | None = None
                     ) -> None:
    """Show an aged frame given as a shell (``AgedModel.shell``): while the building holds the shell's
    topology only the points, the ``hidden`` and ``layer`` face flags and the material slots are written;
    the faces the frame does not show are removed by the :data:`runtime.HIDE_MODIFIER` Geometry Nodes modifier
    (which the building must already have: :func:`runtime.hide_ready`).
    ``rain``, ``composite`` and the display colour are carried over from the grid as for a mesh
    (``colors``: the grid's colours of ``layer`` when :func:`write_grid_state` just made them)."""
    me = aged_obj.data
    mesh = shell.mesh
    layers = peeling_layers(orun.run.pipeline)
    if not _same_topology(orun, me, mesh, shell.key):
        _write_topology(orun, aged_obj, mesh, layers, shell.key, shell.hidden)
    else:
        bridge.write_points(me, mesh.points)
        written = _written(orun, me)
        _write_face_flag(me, written, runtime.HIDDEN_ATTR, np.asarray(shell.hidden, bool), "BOOLEAN")
        slots = getattr(shell, "material_index", None)
        _write_face_flag(me, written, "material_index", material_index(mesh, layers) if slots is None else slots, "INT")
        if "layer" in mesh.attrs:
            _write_face_flag(me, written, "layer", mesh.attrs["layer"], "INT")
    orun.aged_map = shell.grid_index
    _carry_layers(me, state, orun.aged_map, layer, colors, wetness_scale(orun.run.grid))
