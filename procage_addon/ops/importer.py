"""File › Import › CityJSON (ProcAge): the buildings of a city model as ageable objects.

The file is read by :func:`core.importers.cityjson.read_cityjson` (one level of detail, the semantic surfaces
mapped to symbols, LoD1 walls / roofs / flat roofs / ground told apart by their normals) before anything is
created, so a bad file creates nothing and its error names the file, the key and the value. Each building
(or, merged, every building at once) becomes a mesh object with

- the core's mesh: coordinates recentred by the file's ``shift`` (kept in :data:`SHIFT_PROP`, so a second import
  of the same file — another building, another LoD — reuses it and lines up with the first), the per-face
  ``symbol``/``facade``/``object`` attributes (bridge conventions);
- one aging material per symbol (``shading.assign_symbol_materials``) and the symbol table of a mesh made
  ageable (``ProcAge wall`` → ``wall`` …, :func:`ageable.set_map`);
- the aging stack of the chosen scenario fitted to its symbols (:func:`ageable.make_ageable`, i.e.
  :func:`core.fit.fit_to_symbols`): roofs get the roof material and technique, flat roofs ``flat_roof``,
  walls the scenario's wall preset.

The file's other buildings (those not picked by ``object_id``) are not imported: the add-on's runs take no
rain occluders besides the building's own ungridded faces.
"""

from __future__ import annotations

import os
from typing import Any

import bpy
import numpy as np
from bpy_extras.io_utils import ImportHelper

from ...core.errors import Problem, ProblemList, ProcAgeError
from ...core.geom.select import encode_names
from ...core.importers.cityjson import read_cityjson
from ...core.mesh import Mesh
from .. import bridge, shading
from ..ui import hooks
from . import ageable, models

FILE_PROP = "procage_cityjson_file"
"""Custom property of an imported object: the absolute path of its CityJSON file."""
IDS_PROP = "procage_cityjson_ids"
"""Custom property: the ids of the CityJSON Buildings the object holds."""
SHIFT_PROP = "procage_cityjson_shift"
"""Custom property: the (3,) metres subtracted from the file's coordinates (the same for every import of a file)."""
LOD_PROP = "procage_cityjson_lod"
"""Custom property: the level of detail read."""


def parse_semantics(text: str) -> dict[str, str | None]:
    """A semantic table override from ``"RoofSurface=roof, ClosureSurface="`` (an empty symbol drops the
    surfaces of that type). Raises ProblemList naming the bad item."""
    out: dict[str, str | None] = {}
    problems = []
    for item in (t.strip() for t in text.replace(";", ",").split(",")):
        if not item:
            continue
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            problems.append(Problem("semantics", item, item, "CityJSON surface type = symbol (empty: drop it), "
                                                             "e.g. RoofSurface=roof, ClosureSurface="))
            continue
        out[key.strip()] = value.strip() or None
    if problems:
        raise ProblemList(problems)
    return out


def file_shift(path: str) -> np.ndarray | None:
    """The shift of an earlier import of ``path`` in this file (an object's :data:`SHIFT_PROP`), or None."""
    real = os.path.realpath(path)
    for ob in bpy.data.objects:
        if ob.get(FILE_PROP) and ob.get(SHIFT_PROP) is not None and os.path.realpath(ob[FILE_PROP]) == real:
            shift = np.asarray(ob[SHIFT_PROP], np.float64)
            if shift.shape == (3,) and np.isfinite(shift).all():
                return shift
    return None


def _new_object(context: Any, name: str, mesh: Mesh, coll: Any) -> bpy.types.Object:
    me = bpy.data.meshes.new(name)
    obj = bpy.data.objects.new(name, me)
    coll.objects.link(obj)
    bridge.write_mesh(me, mesh)
    shading.assign_symbol_materials(obj, list(mesh.symbols), mesh.symbol)
    return obj


def _remove(objects: list[bpy.types.Object]) -> None:
    for obj in objects:
        me, src = obj.data, obj.procage.source_mesh
        models.forget(obj.name)
        bpy.data.objects.remove(obj)
        for m in (me, bpy.data.meshes.get(src) if src else None):
            if m is not None and m.users <= (1 if m.use_fake_user else 0):
                bpy.data.meshes.remove(m)


def import_cityjson(context: Any, path: str, lod: str = "", object_id: str = "", merged: bool = False,
                    flat_slope: float = 10.0, semantics: str = "", scenario: str = ageable.DEFAULT_SCENARIO
                    ) -> tuple[list[bpy.types.Object], Any]:
    """Import the buildings of the CityJSON file ``path`` as ageable objects (see the module docstring).

    lod : level of detail ("" the highest present); object_id : one Building ("" every one); merged : one
    object for all buildings instead of one per Building; flat_slope : degrees below which roofs are flat
    roofs; semantics : a table override (:func:`parse_semantics`); scenario : the shipped scenario fitted.
    Returns (the new objects, the :class:`~core.importers.cityjson.CityBuildings` read). Raises ProcAgeError
    (ProblemList naming file, key and value for a bad file); nothing is left behind then."""
    table = parse_semantics(semantics) if semantics.strip() else None
    if scenario:
        ageable.fitted_stack(scenario, ())  # an unknown scenario fails before anything is read or made
    city = read_cityjson(path, object_id=object_id or None, lod=lod or None, semantics=table,
                         flat_slope=flat_slope, shift=file_shift(path))
    mesh = city.mesh
    owner = np.asarray(mesh.attrs["object"], np.int64)
    if merged:
        parts = [(os.path.splitext(os.path.basename(path))[0].removesuffix(".city"), mesh, list(city.ids))]
    else:
        order = np.argsort(owner, kind="stable")
        bounds = np.searchsorted(owner[order], np.arange(len(city.ids) + 1))
        parts = []
        for i, bid in enumerate(city.ids):
            faces = order[bounds[i]:bounds[i + 1]]
            if len(faces):
                mask = np.zeros(mesh.n_faces, bool)
                mask[faces] = True
                part = mesh.subset(mask)
                part.symbol, part.symbols = encode_names(part.face_symbols().tolist())  # its own symbols only
                parts.append((bid, part, [bid]))
    parent = context.collection if context.collection is not None else context.scene.collection
    coll = parent
    if not merged and len(parts) > 1:
        coll = bpy.data.collections.new(os.path.basename(path))
        parent.children.link(coll)
    made: list[bpy.types.Object] = []
    try:
        for name, part, ids in parts:
            obj = _new_object(context, name, part, coll)
            made.append(obj)
            obj[FILE_PROP] = os.path.abspath(path)
            obj[IDS_PROP] = ids
            obj[SHIFT_PROP] = [float(v) for v in city.shift]
            obj[LOD_PROP] = city.lod
            obj.procage.flat_slope = float(flat_slope)
            rows = {m.name: s for m, s in zip(obj.data.materials, part.symbols) if m is not None}
            ageable.set_map(obj, rows)
            ageable.make_ageable(obj, scenario)
    except BaseException:
        _remove(made)
        if coll is not parent and not coll.objects:
            bpy.data.collections.remove(coll)
        raise
    for other in context.view_layer.objects:
        if other.select_get():
            other.select_set(False)
    for obj in made:
        obj.select_set(True)
    if made:
        context.view_layer.objects.active = made[0]
    return made, city


class PROCAGE_OT_import_cityjson(bpy.types.Operator, ImportHelper):
    """Import the buildings of a CityJSON file as ageable ProcAge objects (symbols, materials, aging stack)"""

    bl_idname = "procage.import_cityjson"
    bl_label = "Import CityJSON"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".json"
    filter_glob: bpy.props.StringProperty(default="*.json", options={"HIDDEN"})
    lod: bpy.props.StringProperty(name="LoD", description="Level of detail to read, e.g. 2 or 1.2 (empty: the "
                                                          "highest present)")
    object_id: bpy.props.StringProperty(name="Building", description="Id of one Building to import (empty: "
                                                                      "every Building of the file)")
    mode: bpy.props.EnumProperty(name="Objects", default="BUILDING", items=[
        ("BUILDING", "One per Building", "A mesh object per Building (its parts merged into it)"),
        ("MERGED", "One Merged", "One mesh object for every building read")])
    flat_slope: bpy.props.FloatProperty(name="Flat Roof Slope", default=10.0, min=0.0, max=89.9, precision=1,
                                        description="Roofs sloping less than this many degrees are flat roofs")
    semantics: bpy.props.StringProperty(
        name="Semantics", description="Override of the surface type → symbol table, e.g. "
                                      "'RoofSurface=roof, ClosureSurface=' (an empty symbol drops the type)")
    scenario: bpy.props.EnumProperty(name="Scenario", items=ageable.scenario_items,
                                     description="Shipped scenario whose aging stack is fitted to each building")

    def execute(self, context):
        path = bpy.path.abspath(self.filepath)
        try:
            made, city = import_cityjson(context, path, self.lod.strip(), self.object_id.strip(),
                                         self.mode == "MERGED", self.flat_slope, self.semantics, self.scenario)
        except ProcAgeError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        dropped = f", {city.dropped} closure surfaces left out" if city.dropped else ""
        self.report({"INFO"}, f"{os.path.basename(path)}: {len(city.ids)} buildings, {city.mesh.n_faces} faces "
                              f"(LoD {city.lod}) in {len(made)} objects{dropped}")
        return {"FINISHED"}


def draw_source(layout: Any, context: Any, obj: Any) -> None:
    """The Building panel hook: where an imported object comes from (file, buildings, LoD, shift)."""
    if obj is None or not obj.get(FILE_PROP):
        return
    box = layout.box()
    box.label(text=os.path.basename(str(obj[FILE_PROP])), icon="WORLD")
    ids = list(obj.get(IDS_PROP, ()))
    which = ids[0] if len(ids) == 1 else f"{len(ids)} buildings"
    box.label(text=f"LoD {obj.get(LOD_PROP, '?')}: {which}")
    shift = obj.get(SHIFT_PROP)
    if shift is not None:
        box.label(text="shift " + ", ".join(f"{float(v):.2f}" for v in shift) + " m")


def menu_func(self: Any, context: Any) -> None:
    """File › Import › CityJSON (ProcAge)."""
    self.layout.operator(PROCAGE_OT_import_cityjson.bl_idname, text="CityJSON (ProcAge) (.json)")


def register() -> None:
    """Register the operator, its File › Import entry and the Building panel hook."""
    bpy.utils.register_class(PROCAGE_OT_import_cityjson)
    bpy.types.TOPBAR_MT_file_import.append(menu_func)
    hooks.provide("building", draw_source)


def unregister() -> None:
    """Undo :func:`register`."""
    hooks.withdraw("building", draw_source)
    bpy.types.TOPBAR_MT_file_import.remove(menu_func)
    bpy.utils.unregister_class(PROCAGE_OT_import_cityjson)
