"""The shipped aging materials, built by node code.

Every material reads the point attributes the frame handler writes (``wetness``, ``composite``, ``stain`` and
``growth``,
docs/DEVELOPING.md) through Attribute nodes, so a Cycles render of any frame shows that frame's aging:

- wet darkening: the base colour darkens and the surface turns glossier with ``wetness`` (``rain``
  scaled to the reference cell of 0.1 m: ``rain`` is a water volume per grid point and grows with the
  cell size, the wetness does not);
- grime: a dirty, darker tint grows with ``composite`` from its first traces;
- exposed inner layer: past a composite threshold the inner layer (brick under plaster, mudbrick
  under its render, wood under paint) shows through, with a noise-broken edge;
- dirt streaks: the colour darkens toward :data:`STAIN` with ``stain`` (core/simulation/stain.py);
- moss and lichen: a green, rough cover with a noise-broken edge grows with ``growth``
  (core/simulation/growth.py).

Materials are named ``ProcAge <name>`` and rebuilt in place when asked again, so users may keep
them on their own objects. Mesh objects without the attributes render with the plain base colour.
"""

from __future__ import annotations

import zlib

import bpy
import numpy as np

from . import bridge

PREFIX = "ProcAge "
DISPLAY_ATTRIBUTE = "procage_color"  # bridge.COLOR_ATTR: the chosen layer as FLOAT_COLOR
WETNESS_ATTRIBUTE = "wetness"  # timeline/display.WETNESS_ATTR: rain per reference cell, what wet darkening reads
DISPLAY_MATERIAL = "ProcAge Layer View"

# linear-ish RGB base colours and the inner layer that shows when the surface is eroded
PALETTE: dict[str, tuple[tuple[float, float, float], tuple[float, float, float], float]] = {
    # name: (base colour, exposed colour, roughness)
    "plaster": ((0.50, 0.43, 0.33), (0.36, 0.16, 0.09), 0.85),
    "mudbrick": ((0.46, 0.33, 0.21), (0.30, 0.20, 0.12), 0.92),
    "brick": ((0.36, 0.16, 0.09), (0.22, 0.18, 0.14), 0.88),
    "stone": ((0.42, 0.41, 0.38), (0.28, 0.27, 0.25), 0.8),
    "roof_tile": ((0.42, 0.13, 0.06), (0.20, 0.10, 0.06), 0.7),
    "timber": ((0.20, 0.11, 0.05), (0.12, 0.08, 0.05), 0.75),
    "window": ((0.05, 0.07, 0.08), (0.20, 0.11, 0.05), 0.15),
    "door": ((0.23, 0.13, 0.06), (0.13, 0.08, 0.05), 0.7),
    "flat_roof": ((0.12, 0.12, 0.12), (0.30, 0.29, 0.27), 0.9),  # bitumen over a concrete deck
    "concrete": ((0.40, 0.40, 0.38), (0.27, 0.26, 0.24), 0.9),
    "metal_roof": ((0.30, 0.32, 0.33), (0.28, 0.14, 0.07), 0.45),  # rust under the coating
}

# symbol keywords → palette entry (first match wins)
KEYWORDS = (
    ("window", "window"), ("glass", "window"), ("door", "door"), ("flat", "flat_roof"), ("metal", "metal_roof"),
    ("tile", "roof_tile"), ("roof", "roof_tile"), ("concrete", "concrete"), ("floor", "concrete"),
    ("ceiling", "concrete"),
    ("beam", "timber"), ("timber", "timber"), ("wood", "timber"), ("stone", "stone"), ("brick", "brick"),
    ("mud", "mudbrick"), ("plaster", "plaster"), ("wall", "plaster"), ("ground", "stone"),
)

GRIME = (0.13, 0.115, 0.095)
STAIN = (0.035, 0.03, 0.025)  # the dark dirt running water leaves behind
MOSS = (0.07, 0.13, 0.025)  # moss and lichen


def palette_key(name: str) -> str:
    """The palette entry for a symbol, layer or material preset name (keyword match; default plaster)."""
    low = name.lower().replace(" ", "_")
    if low in PALETTE:
        return low
    for word, key in KEYWORDS:
        if word in low:
            return key
    return "plaster"


def _tint(name: str, colour: tuple[float, float, float]) -> tuple[float, float, float]:
    """A small deterministic brightness variation so that distinct unknown symbols stay distinguishable."""
    low = name.lower().replace(" ", "_")
    if low in PALETTE or any(w in low for w, _ in KEYWORDS):
        return colour
    f = 0.85 + 0.3 * (zlib.crc32(name.encode()) % 1000) / 1000.0
    return tuple(min(1.0, c * f) for c in colour)  # type: ignore[return-value]


def _new_nodes(mat):
    if mat.node_tree is None:  # Blender 4.x: new materials have no node tree until use_nodes is set
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    return nt


def _attr(nt, name: str, x: float, y: float):
    node = nt.nodes.new("ShaderNodeAttribute")
    node.attribute_type = "GEOMETRY"
    node.attribute_name = name
    node.location = (x, y)
    return node


def _noise(nt, vector, scale: float, x: float, y: float, detail: float = 6.0):
    node = nt.nodes.new("ShaderNodeTexNoise")
    node.location = (x, y)
    node.inputs["Scale"].default_value = scale
    node.inputs["Detail"].default_value = detail
    nt.links.new(vector, node.inputs["Vector"])
    return node


def _map_range(nt, src, lo: float, hi: float, to_lo: float, to_hi: float, x: float, y: float):
    node = nt.nodes.new("ShaderNodeMapRange")
    node.clamp = True
    node.inputs["From Min"].default_value = lo
    node.inputs["From Max"].default_value = hi
    node.inputs["To Min"].default_value = to_lo
    node.inputs["To Max"].default_value = to_hi
    node.location = (x, y)
    nt.links.new(src, node.inputs["Value"])
    return node


def _math(nt, op: str, a, b, x: float, y: float, clamp: bool = False):
    node = nt.nodes.new("ShaderNodeMath")
    node.operation = op
    node.use_clamp = clamp
    node.location = (x, y)
    for sock, v in zip(node.inputs, (a, b)):
        if isinstance(v, int | float):
            sock.default_value = float(v)
        else:
            nt.links.new(v, sock)
    return node


def _mix(nt, a, b, fac, x: float, y: float, blend: str = "MIX"):
    node = nt.nodes.new("ShaderNodeMix")
    node.data_type = "RGBA"
    node.blend_type = blend
    node.location = (x, y)
    ins = [s for s in node.inputs if s.type == "RGBA"]
    fac_in = node.inputs[0]
    for sock, v in ((fac_in, fac), (ins[0], a), (ins[1], b)):
        if isinstance(v, int | float):
            sock.default_value = float(v)
        elif isinstance(v, tuple):
            sock.default_value = (*v, 1.0)
        else:
            nt.links.new(v, sock)
    out = next(s for s in node.outputs if s.type == "RGBA")
    return node, out


def build_aging_material(mat, base, exposed, roughness: float = 0.85, wet_full: float = 1.0,
                         grime_range: tuple[float, float] = (0.03, 0.45),
                         exposed_range: tuple[float, float] = (0.4, 0.7)):
    """(Re)build ``mat``'s node tree: Principled BSDF whose colour and roughness follow ``wetness``,
    ``composite``, ``stain`` and ``growth``.

    base, exposed : RGB triples (linear) of the surface and of the inner layer
    wet_full : wetness at which the surface is fully wet (rain at the 0.1 m reference cell)
    grime_range, exposed_range : composite intervals over which grime and the inner layer fade in
    """
    nt = _new_nodes(mat)
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    out.location = (900, 0)
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.location = (600, 0)
    nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])

    rain = _attr(nt, WETNESS_ATTRIBUTE, -900, 200)
    comp = _attr(nt, "composite", -900, -100)
    coord = nt.nodes.new("ShaderNodeTexCoord")
    coord.location = (-1100, -350)
    noise = nt.nodes.new("ShaderNodeTexNoise")
    noise.location = (-900, -350)
    noise.inputs["Scale"].default_value = 3.0
    noise.inputs["Detail"].default_value = 6.0
    nt.links.new(coord.outputs["Object"], noise.inputs["Vector"])
    # blotchy composite: c + 0.25 (noise - 0.5)
    jitter = _math(nt, "MULTIPLY_ADD", noise.outputs["Fac"], 0.25, -700, -300)
    jitter.inputs[2].default_value = -0.125
    blotch = _math(nt, "ADD", comp.outputs["Fac"], jitter.outputs[0], -500, -200)

    wet = _map_range(nt, rain.outputs["Fac"], 0.0, wet_full, 0.0, 1.0, -500, 250)
    grime = _map_range(nt, blotch.outputs[0], grime_range[0], grime_range[1], 0.0, 0.75, -300, -50)
    expo = _map_range(nt, blotch.outputs[0], exposed_range[0], exposed_range[1], 0.0, 1.0, -300, -250)

    _, c1 = _mix(nt, tuple(base), GRIME, grime.outputs["Result"], -100, 0)
    _, c2 = _mix(nt, c1, tuple(exposed), expo.outputs["Result"], 100, 0)
    # wet: darken toward half brightness
    # weathering marks: dirt streaks darken (a noise stretched along z draws the streaks down the wall), moss
    # covers (its edge broken by a finer noise)
    stain = _attr(nt, "stain", -900, -600)
    moss = _attr(nt, "growth", -900, -800)
    stretch = nt.nodes.new("ShaderNodeMapping")
    stretch.location = (-900, -1000)
    stretch.inputs["Scale"].default_value = (1.0, 1.0, 0.08)
    nt.links.new(coord.outputs["Object"], stretch.inputs["Vector"])
    streaks = _noise(nt, stretch.outputs["Vector"], 14.0, -700, -1000)
    streaky = _math(nt, "MULTIPLY_ADD", streaks.outputs["Fac"], 1.2, -500, -950)
    streaky.inputs[2].default_value = -0.1
    dirty = _math(nt, "MULTIPLY", stain.outputs["Fac"], streaky.outputs[0], -400, -600)
    dirt = _map_range(nt, dirty.outputs[0], 0.03, 0.45, 0.0, 0.95, -300, -500)
    _, c2 = _mix(nt, c2, STAIN, dirt.outputs["Result"], 100, -450, "MULTIPLY")
    fine = _noise(nt, coord.outputs["Object"], 9.0, -700, -1200)
    moss_jitter = _math(nt, "MULTIPLY_ADD", fine.outputs["Fac"], 0.4, -500, -1150)
    moss_jitter.inputs[2].default_value = -0.2
    patchy = _math(nt, "ADD", moss.outputs["Fac"], moss_jitter.outputs[0], -500, -750)
    cover = _map_range(nt, patchy.outputs[0], 0.25, 0.55, 0.0, 1.0, -300, -750)
    _, c2 = _mix(nt, c2, MOSS, cover.outputs["Result"], 100, -650)
    wet_fac = _math(nt, "MULTIPLY", wet.outputs["Result"], 0.5, 100, 250)
    _, c3 = _mix(nt, c2, (0.0, 0.0, 0.0), wet_fac.outputs[0], 300, 100)
    nt.links.new(c3, bsdf.inputs["Base Color"])
    rough = _map_range(nt, wet.outputs["Result"], 0.0, 1.0, roughness, min(roughness, 0.6), 300, -200)
    mossy = _map_range(nt, cover.outputs["Result"], 0.0, 1.0, 0.0, 1.0, 300, -400)
    rough_total = _math(nt, "MAXIMUM", rough.outputs["Result"], mossy.outputs["Result"], 450, -300)
    nt.links.new(rough_total.outputs[0], bsdf.inputs["Roughness"])
    spec = bsdf.inputs.get("Specular IOR Level") or bsdf.inputs.get("Specular")
    if spec is not None:
        spec.default_value = 0.5 if roughness < 0.3 else 0.25  # masonry: a faint sheen, even when wet
    mat.diffuse_color = (*base, 1.0)
    mat.roughness = roughness
    mat["procage_material"] = True
    return mat


def _existing(mat_name: str, rebuild: bool):
    mat = bpy.data.materials.get(mat_name)
    if mat is not None and not rebuild and mat.get("procage_material") and mat.node_tree is not None:
        return mat, True  # already built (and possibly tuned by the user): keep it
    return mat or bpy.data.materials.new(mat_name), False


def aging_material(name: str, rebuild: bool = False):
    """The shipped aging material ``ProcAge <name>`` for a symbol, layer or material preset ``name``:
    built when missing (or when ``rebuild``), else the existing one as it is.

    Its colours come from :data:`PALETTE` through :func:`palette_key`."""
    mat, ok = _existing(PREFIX + name, rebuild)
    if ok:
        return mat
    base, exposed, rough = PALETTE[palette_key(name)]
    return build_aging_material(mat, _tint(name, base), exposed, rough)


def layer_materials(layers: list[str], rebuild: bool = False):
    """Peeling layer materials ``ProcAge layer <name>``, outermost first: each layer's exposed colour is
    the next layer's base."""
    mats = []
    for i, name in enumerate(layers):
        mat, ok = _existing(f"{PREFIX}layer {name}", rebuild)
        if not ok:
            base, _, rough = PALETTE[palette_key(name)]
            inner = PALETTE[palette_key(layers[i + 1])][0] if i + 1 < len(layers) else PALETTE[palette_key(name)][1]
            build_aging_material(mat, base, inner, rough)
        mats.append(mat)
    return mats


def assign_symbol_materials(obj, symbols: list[str], face_symbol: np.ndarray | None = None) -> None:
    """Give ``obj`` one aging material slot per symbol (slot i = symbols[i]).

    face_symbol : (F,) int array of symbol ids per face; when given it becomes the faces'
    material index. Without it the faces keep their material indices (e.g. set by the mesh transfer)."""
    me = obj.data
    mats = [aging_material(s or "surface") for s in symbols]
    if [m.name for m in me.materials] != [m.name for m in mats]:
        me.materials.clear()
        for m in mats:
            me.materials.append(m)
    if face_symbol is not None and len(me.polygons):
        idx = np.ascontiguousarray(face_symbol, dtype=np.int32)
        if len(idx) != len(me.polygons):
            raise ValueError(f"{obj.name}: {len(idx)} face symbols for {len(me.polygons)} faces")
        me.polygons.foreach_set("material_index", idx)
        me.update()


def assign_aged_materials(obj, symbols: list[str], face_symbol: np.ndarray, face_layer: np.ndarray | None,
                          layers: list[str]) -> None:
    """Material slots of an aged mesh: one aging material per symbol, then one per peeling layer; a face
    whose ``layer`` (F,) int is >= 0 shows that layer's material, the others their symbol's."""
    me = obj.data
    mats = [aging_material(s or "surface") for s in symbols] + layer_materials(list(layers))
    if [m.name for m in me.materials] != [m.name for m in mats]:
        me.materials.clear()
        for m in mats:
            me.materials.append(m)
    if not len(me.polygons):
        return
    idx = np.ascontiguousarray(face_symbol, dtype=np.int32).copy()
    if face_layer is not None and len(layers):
        lay = np.asarray(face_layer)
        peeled = (lay >= 0) & (lay < len(layers))
        idx[peeled] = len(symbols) + lay[peeled].astype(np.int32)
    bridge.write_attribute(me, "material_index", idx, "INT", "FACE")  # one attribute write, no polygon loop
    me.update()


def display_material():
    """A flat material showing the ``procage_color`` attribute (the chosen layer), for the grid."""
    mat = bpy.data.materials.get(DISPLAY_MATERIAL) or bpy.data.materials.new(DISPLAY_MATERIAL)
    nt = _new_nodes(mat)
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    out.location = (400, 0)
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.location = (100, 0)
    col = _attr(nt, DISPLAY_ATTRIBUTE, -200, 0)
    nt.links.new(col.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = 0.9
    nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    return mat


def register():
    """Nothing to register: materials are created on demand."""


def unregister():
    """Nothing to unregister."""
