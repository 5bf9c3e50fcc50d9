"""The grammar tools as operators on the SELECTED FACES of any mesh (thesis 5.2 by hand):
``procage.subdivide_scope``, ``procage.subdivide_facade``, ``procage.repeat``, ``procage.insert``.

Each operator's properties are generated from its node schema (the same as the pipeline stack's), and
its redo panel draws them with :func:`schema_props.draw_params`. The selected faces get a temporary
symbol that becomes the node's ``input``; after the node ran, faces still carrying it get their own
symbol back, and the pieces made from the selection (plus any inserted detail) are selected, so tools
can be chained. Coordinates are the object's local ones.

Edit Mode (the one approach): the operator leaves Edit Mode (which writes the edit mesh, selection
included, into the mesh data), runs on the mesh data through the bridge, and enters Edit Mode again;
in Object Mode it uses the mesh's face selection flags directly. A failing node reports an ERROR naming
the parameter and value, returns CANCELLED and leaves the mesh as it was.
"""

from __future__ import annotations

import dataclasses

import bpy
import numpy as np

from ...core.errors import GeometryError, Problem, ProblemList, ProcAgeError
from ...core.grammar.build import GrammarContext
from ...core.grammar.common import ensure_attrs
from ...core.grammar.model import ProceduralModel
from ...core.mesh import Mesh
from ...core.schema import get_node_type
from .. import bridge
from ..ui import poll, schema_props
from .generated import NodeOperator, register_operators, unregister_operators

TOOLS = ("subdivide_scope", "subdivide_facade", "repeat", "insert")
SELECTED = "\x00selected"  # temporary symbol of the selection (cannot clash with a user's symbol)
_ORIG = "__procage_symbol"
_FROM_SEL = "__procage_from_selection"
_classes: list[type] = []


def _compact_symbols(mesh: Mesh) -> Mesh:
    """Drop unused entries (and the temporary one) from the symbol table, renumbering ``symbol``."""
    used = np.zeros(len(mesh.symbols), bool)
    used[mesh.symbol] = True
    remap = np.cumsum(used) - 1
    mesh.symbols = [s for s, u in zip(mesh.symbols, used) if u] or [""]
    mesh.symbol = remap[mesh.symbol].astype(np.int32) if mesh.n_faces else mesh.symbol
    return mesh


def run_on_selection(me: bpy.types.Mesh, node_type: str, params, seed: int = 0) -> tuple[int, int]:
    """Run the grammar node ``node_type`` on the selected faces of ``me`` and write the result back in place.

    Returns ``(faces before, faces after)``. Raises ProcAgeError (ProblemList naming ``<type>.<param>``)
    before touching the mesh when the node cannot run.
    """
    schema = get_node_type(node_type).schema
    mesh = bridge.read_mesh(me, ("material_index",))
    kept_attrs = set(mesh.attrs)
    sel = bridge.face_selection(me)
    if not sel.any():
        raise GeometryError(f"{me.name}: no face selected (select the faces to work on)")
    mesh.attrs[_ORIG] = mesh.symbol.astype(np.int64)
    mesh.attrs[_FROM_SEL] = sel.astype(np.int8)
    mesh.symbol = mesh.symbol.copy()
    mesh.symbol[sel] = mesh.symbol_id(SELECTED)
    if "input" in {p.name for p in schema.params}:
        params = dataclasses.replace(params, input=(SELECTED,))
    ensure_attrs(mesh)  # part/floor/slot: merge would fill missing ones with -1 (slot -1 reads as consumed)
    ctx = GrammarContext(int(seed))
    ctx.begin(0)
    try:
        out = get_node_type(node_type).run(ProceduralModel(mesh), params, ctx)
    except ProblemList:
        raise
    except ProcAgeError as exc:
        key = getattr(exc, "key", None)
        if key is not None:
            raise ProblemList([Problem(me.name, f"{node_type}.{key}", exc.value, exc.expected)]) from None
        raise
    result = out.realize()
    n = result.n_faces
    temp = result.symbols.index(SELECTED) if SELECTED in result.symbols else -1
    orig = result.attrs.pop(_ORIG, None)
    from_sel = result.attrs.pop(_FROM_SEL, None)
    symbol = result.symbol.copy()
    inst = result.attrs.get("instance")
    if temp >= 0 and orig is not None:
        orig = orig.copy()
        if inst is not None and (inst >= 0).any():  # instances that kept their slot's symbol
            own = inst >= 0
            orig[own] = out.mesh.attrs[_ORIG][out.inserts.slot[inst[own]]]
        back = symbol == temp
        symbol[back] = orig[back].astype(np.int32)
    result.symbol = symbol
    new_sel = np.zeros(n, bool) if from_sel is None else from_sel.astype(bool)
    if inst is not None:
        new_sel |= inst >= 0
    result.attrs = {k: v for k, v in result.attrs.items() if k in kept_attrs}
    _compact_symbols(result)
    bridge.write_mesh(me, result)
    bridge.set_face_selection(me, new_sel)
    return len(sel), n


class GrammarTool(NodeOperator):
    """What the grammar tool operators do (one is generated per tool: :func:`generated.operator_class`)."""

    @classmethod
    def class_text(cls, schema):
        return {"__doc__": schema.description, "bl_description": f"{schema.description} — on the selected faces"}

    @classmethod
    def extra_annotations(cls, schema):
        return {"seed": bpy.props.IntProperty(name="Seed", description="Seed of stochastic choices", default=0,
                                              min=0)}

    @classmethod
    def poll(cls, context):
        if context.mode not in ("OBJECT", "EDIT_MESH"):
            return poll.refuse(cls, "Works in Object Mode or mesh Edit Mode")
        return poll.mesh_object(cls, context)

    def invoke(self, context, event):
        schema = self.node_schema()
        schema_props.fill_defaults(schema, self)
        schema_props.sync_counts(schema, self)
        return self.execute(context)

    def execute(self, context):
        schema = self.node_schema()
        obj = context.active_object
        schema_props.fill_defaults(schema, self)  # only collections left empty
        schema_props.sync_counts(schema, self)
        try:
            params = schema_props.to_params(schema, self, obj.name, self.node_type)
        except ProblemList as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        was_edit = obj.mode == "EDIT"
        if was_edit:
            bpy.ops.object.mode_set(mode="OBJECT")
        try:
            before, after = run_on_selection(obj.data, self.node_type, params, self.seed)
        except ProcAgeError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        finally:
            if was_edit:
                bpy.ops.object.mode_set(mode="EDIT")
        self.report({"INFO"}, f"{schema.label}: {before} → {after} faces")
        return {"FINISHED"}

    def draw(self, context):
        layout = self.layout
        schema_props.draw_params(layout, self.node_schema(), self, skip=("input",))
        layout.prop(self, "seed")


def menu_func(self, context):
    """The tools in the Face menu (Edit Mode); the Object menu shows them in its ProcAge submenu
    (``ui/panels.py``: ``PROCAGE_MT_object``)."""
    layout = self.layout
    layout.separator()
    for cls in _classes:
        layout.operator(cls.bl_idname, text=f"ProcAge {cls.bl_label}")


def tool_operators() -> list[str]:
    """The ``bl_idname`` of every registered grammar tool operator, in tool order."""
    return [cls.bl_idname for cls in _classes]


def register() -> None:
    """Register one operator per grammar tool whose node type exists."""
    _classes[:] = register_operators(GrammarTool, TOOLS)
    bpy.types.VIEW3D_MT_edit_mesh_faces.append(menu_func)


def unregister() -> None:
    """Unregister the tool operators."""
    bpy.types.VIEW3D_MT_edit_mesh_faces.remove(menu_func)
    unregister_operators(_classes)
