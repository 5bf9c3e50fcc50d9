"""Small, fast, headless renders: camera framing, sun and sky light, Cycles on the CPU, PNG output.

Everything here creates or reuses objects by fixed names (``ProcAge Camera``, ``ProcAge Sun``,
``ProcAge Ground``, world ``ProcAge Sky``), so calling it again re-frames instead of piling up
objects. Never call it from a frame handler (it may add objects).
"""

from __future__ import annotations

import math
import os

import bpy
import numpy as np

CAMERA = "ProcAge Camera"
SUN = "ProcAge Sun"
GROUND = "ProcAge Ground"
WORLD = "ProcAge Sky"
GROUND_MATERIAL = "ProcAge Ground"

_SKY_TYPES = ("MULTIPLE_SCATTERING", "NISHITA", "HOSEK_WILKIE", "PREETHAM")


def world_bounds(objects) -> tuple[np.ndarray, np.ndarray]:
    """World-space axis-aligned bounds (lo, hi), each (3,) float64, of the objects' bounding boxes.

    Raises ValueError when no object has geometry."""
    corners = []
    for ob in objects:
        if ob is None or ob.type not in {"MESH", "CURVE", "SURFACE", "META", "FONT"}:
            continue
        if ob.type == "MESH" and not ob.data.vertices:
            continue
        m = np.array(ob.matrix_world, dtype=np.float64)
        bb = np.array([tuple(c) for c in ob.bound_box], dtype=np.float64)
        corners.append(bb @ m[:3, :3].T + m[:3, 3])
    if not corners:
        raise ValueError("nothing to frame: the objects have no geometry")
    pts = np.concatenate(corners)
    return pts.min(axis=0), pts.max(axis=0)


def _link(scene, ob) -> None:
    if scene.collection.objects.get(ob.name) is None and ob.name not in {o.name for o in scene.objects}:
        scene.collection.objects.link(ob)


def _get_object(scene, name: str, data):
    ob = bpy.data.objects.get(name)
    if ob is None:
        ob = bpy.data.objects.new(name, data)
    _link(scene, ob)
    return ob


def _look_at(ob, target: np.ndarray) -> None:
    from mathutils import Vector

    d = Vector(tuple(target)) - ob.location
    ob.rotation_euler = d.to_track_quat("-Z", "Y").to_euler()


def frame_camera(scene, objects, azimuth_deg: float = -35.0, elevation_deg: float = 22.0,
                 lens_mm: float = 40.0, margin: float = 1.08):
    """Place (creating if needed) the ``ProcAge Camera`` so that ``objects`` fill the frame.

    The camera looks at the bounds' centre from ``azimuth_deg`` (0 = from -Y, positive toward +X) and
    ``elevation_deg`` above the horizon, at the distance where the bounding sphere fits the narrower
    field of view times ``margin``. Returns the camera object (also made ``scene.camera``)."""
    lo, hi = world_bounds(objects)
    centre = (lo + hi) / 2.0
    radius = max(float(np.linalg.norm(hi - lo)) / 2.0, 1e-3)
    cam_data = bpy.data.cameras.get(CAMERA) or bpy.data.cameras.new(CAMERA)
    cam_data.lens = lens_mm
    cam_data.sensor_fit = "AUTO"
    cam = _get_object(scene, CAMERA, cam_data)
    aspect = scene.render.resolution_x * scene.render.pixel_aspect_x / max(
        scene.render.resolution_y * scene.render.pixel_aspect_y, 1e-9)
    fov_wide = 2.0 * math.atan(cam_data.sensor_width / (2.0 * lens_mm))
    # AUTO sensor fit: the sensor width spans the longer image side
    ratio = aspect if aspect >= 1.0 else 1.0 / aspect
    fov_narrow = 2.0 * math.atan(math.tan(fov_wide / 2.0) / ratio)
    dist = radius * margin / math.sin(fov_narrow / 2.0)
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    direction = np.array([math.sin(az) * math.cos(el), -math.cos(az) * math.cos(el), math.sin(el)])
    cam.location = tuple(centre + direction * dist)
    _look_at(cam, centre)
    cam_data.clip_start = max(dist - radius * 2.0, 0.01) * 0.5
    cam_data.clip_end = dist + radius * 4.0
    scene.camera = cam
    return cam


def _sky_type(node) -> str:
    items = {i.identifier for i in node.bl_rna.properties["sky_type"].enum_items}
    return next(t for t in _SKY_TYPES if t in items)


def setup_lighting(scene, sun_azimuth_deg: float = -60.0, sun_elevation_deg: float = 35.0,
                   sun_strength: float = 3.0, sky_strength: float = 0.03):
    """A sun lamp ``ProcAge Sun`` and a physical sky world ``ProcAge Sky`` with the sun in the same place.

    The sun shines from ``sun_azimuth_deg`` (0 = from -Y) at ``sun_elevation_deg``. Returns the sun object."""
    sun_data = bpy.data.lights.get(SUN) or bpy.data.lights.new(SUN, "SUN")
    sun_data.energy = sun_strength
    sun_data.angle = math.radians(2.0)
    sun = _get_object(scene, SUN, sun_data)
    az, el = math.radians(sun_azimuth_deg), math.radians(sun_elevation_deg)
    # a sun lamp shines along its local -Z: point -Z from the sky position toward the origin
    sun.rotation_euler = (math.pi / 2.0 - el, 0.0, az)
    sun.location = (0.0, 0.0, 10.0)

    world = bpy.data.worlds.get(WORLD) or bpy.data.worlds.new(WORLD)
    if world.node_tree is None:
        world.use_nodes = True
    nt = world.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputWorld")
    bg = nt.nodes.new("ShaderNodeBackground")
    sky = nt.nodes.new("ShaderNodeTexSky")
    sky.sky_type = _sky_type(sky)
    if hasattr(sky, "sun_disc"):
        sky.sun_disc = False
    if hasattr(sky, "sun_elevation"):
        sky.sun_elevation = el
        sky.sun_rotation = (az + math.pi) % (2.0 * math.pi)
    bg.inputs["Strength"].default_value = sky_strength
    nt.links.new(sky.outputs["Color"], bg.inputs["Color"])
    nt.links.new(bg.outputs["Background"], out.inputs["Surface"])
    scene.world = world
    return sun


def add_ground(scene, objects, size_factor: float = 6.0, colour=(0.32, 0.29, 0.24)):
    """A square ground plane ``ProcAge Ground`` under the objects (at their lowest Z). Returns it."""
    lo, hi = world_bounds(objects)
    half = max(float(np.max(hi[:2] - lo[:2])), 1.0) * size_factor / 2.0
    me = bpy.data.meshes.get(GROUND)
    if me is None:
        me = bpy.data.meshes.new(GROUND)
    me.clear_geometry()
    me.from_pydata([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)], [], [(0, 1, 2, 3)])
    ground = _get_object(scene, GROUND, me)
    c = (lo + hi) / 2.0
    ground.location = (float(c[0]), float(c[1]), float(lo[2]) - 1e-3)
    ground.scale = (half, half, 1.0)
    mat = bpy.data.materials.get(GROUND_MATERIAL)
    if mat is None:
        mat = bpy.data.materials.new(GROUND_MATERIAL)
        if mat.node_tree is None:
            mat.use_nodes = True
    bsdf = next((n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED"), None)
    if bsdf is not None:
        bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
        bsdf.inputs["Roughness"].default_value = 0.95
    if not me.materials:
        me.materials.append(mat)
    return ground


def configure_cycles(scene, width: int = 640, height: int = 480, samples: int = 32, bounces: int = 4,
                     threads: int = 0) -> None:
    """Cycles on the CPU for small fast still renders: ``width``×``height`` PNG, ``samples`` samples,
    fixed noise seed (frames differ only by content), no denoiser (none ships with the bpy module).

    ``threads`` 0 lets Cycles use every core."""
    scene.render.engine = "CYCLES"
    cy = scene.cycles
    cy.device = "CPU"
    cy.samples = int(samples)
    cy.use_adaptive_sampling = True
    cy.use_denoising = False
    cy.seed = 0
    cy.use_animated_seed = False
    cy.max_bounces = bounces
    cy.diffuse_bounces = min(bounces, 2)
    cy.glossy_bounces = min(bounces, 2)
    cy.transmission_bounces = bounces
    cy.transparent_max_bounces = 8
    if hasattr(cy, "use_light_tree"):
        cy.use_light_tree = True
    r = scene.render
    r.resolution_x, r.resolution_y = int(width), int(height)
    r.resolution_percentage = 100
    r.use_motion_blur = False
    r.film_transparent = False
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    if threads > 0:
        r.threads_mode = "FIXED"
        r.threads = int(threads)
    else:
        r.threads_mode = "AUTO"
    settings = r.image_settings
    if hasattr(settings, "media_type"):
        settings.media_type = "IMAGE"
    settings.file_format = "PNG"
    settings.color_mode = "RGB"
    settings.color_depth = "8"


def render_png(scene, path: str) -> str:
    """Render the scene's current frame to ``path`` (a .png; folders are created). Returns the absolute path.

    Raises RuntimeError when Blender wrote no file."""
    path = os.path.abspath(path)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    old = scene.render.filepath
    scene.render.filepath = path
    try:
        with bpy.context.temp_override(scene=scene):
            bpy.ops.render.render(write_still=True, scene=scene.name)
    finally:
        scene.render.filepath = old
    if not os.path.isfile(path):
        raise RuntimeError(f"render of scene {scene.name!r} wrote no file at {path}")
    return path
