"""A PartNet-Mobility object photographed as a user would: run inside Blender.

Wraps the shared Blender renderer (tools/blender/render_partnet.py, passed
as RENDERER in the environment) with two changes that make its renders look
like a real capture instead of a lab rig:

* a textured room around the object (an emissive sphere of noise and
  Voronoi cells, seen only by camera rays, so the object is lit as before)
  and, with --floor-z Z, a textured floor under it (a 3x3 square of
  finer noise and cells at height Z): structure from motion needs texture
  around the object, as in real photos, and near it to pose the cameras
  well (with the room alone COLMAP's camera centres were 8 to 50 mm off);
* 16 cameras on a partial hemisphere in front of the object (4 elevations
  from 15 to 60 degrees times 4 azimuths within 60 degrees of the front),
  the paper's real-world rig, instead of the 48-camera full rig.

Every other option is the shared renderer's (see its --help). It writes
OUT/room.json (the room's radius, the floor's height) beside the render:
make_capture.py takes the object's mask as the pixels whose depth is
nearer than the room's and the floor's along the pixel's ray.

    blender -b --factory-startup --python-exit-code 1 \
        --python benches/real_capture/render_capture.py -- \
        --object-dir OBJECT --out OUT --res 640x480 --no-eval ...
"""

import importlib.util
import json
import math
import os
import sys

import numpy as np

RENDERER = os.environ.get("RENDERER")
if not RENDERER or not os.path.isfile(RENDERER):
    sys.exit("set RENDERER to the path of tools/blender/render_partnet.py")
spec = importlib.util.spec_from_file_location("render_partnet", RENDERER)
rp = importlib.util.module_from_spec(spec)
spec.loader.exec_module(rp)

import bpy  # noqa: E402  (Blender's module, present once the renderer loaded)

ROOM_RADIUS = 4.0
FLOOR_SIZE = 3.0
ELEVATIONS_DEG = (15.0, 30.0, 45.0, 60.0)
AZIMUTH_OFFSETS_DEG = (-60.0, -20.0, 20.0, 60.0)
# The shared rig's pose at azimuth a has its camera at azimuth a + 180 degrees;
# the front of a PartNet-Mobility object faces the camera at azimuth 180.
FRONT_RIG_AZIMUTH_DEG = 0.0


def partial_rig(radius, center=(0.0, 0.0, 0.0), **_):
    """OpenCV camera-to-world poses looking at `center`, built as the shared
    rig builds its own, on the partial hemisphere in front of the object."""
    poses = []
    for elev in ELEVATIONS_DEG:
        phi = math.radians(elev)
        sp, cp = math.sin(phi), math.cos(phi)
        base = np.array([
            [0.0, -sp, cp, -radius * cp],
            [-1.0, 0.0, 0.0, 0.0],
            [0.0, -cp, -sp, radius * sp],
            [0.0, 0.0, 0.0, 1.0]])
        for off in AZIMUTH_OFFSETS_DEG:
            az = math.radians(FRONT_RIG_AZIMUTH_DEG + off)
            P = rp.make_T(rp.rot_axis_angle([0, 0, 1], az)) @ base
            P[:3, 3] += np.asarray(center, float)
            poses.append(P)
    return poses


def camera_only(ob):
    ob.visible_shadow = False
    ob.visible_diffuse = ob.visible_glossy = ob.visible_transmission = False


def textured(ob, name, noise_scale, cell_scale, dark, light):
    """An emissive material of noise times Voronoi cells on `ob`."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nt = mat.node_tree
    for n in list(nt.nodes):
        nt.nodes.remove(n)
    coord = nt.nodes.new("ShaderNodeTexCoord")
    noise = nt.nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = noise_scale
    noise.inputs["Detail"].default_value = 12.0
    cells = nt.nodes.new("ShaderNodeTexVoronoi")
    cells.inputs["Scale"].default_value = cell_scale
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    ramp.color_ramp.elements[0].color = dark
    ramp.color_ramp.elements[1].color = light
    mix = nt.nodes.new("ShaderNodeMixRGB")
    mix.blend_type = "MULTIPLY"
    mix.inputs["Fac"].default_value = 0.8
    emit = nt.nodes.new("ShaderNodeEmission")
    emit.inputs["Strength"].default_value = 1.0
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(coord.outputs["Object"], noise.inputs["Vector"])
    nt.links.new(coord.outputs["Object"], cells.inputs["Vector"])
    nt.links.new(noise.outputs["Fac"], ramp.inputs["Fac"])
    nt.links.new(ramp.outputs["Color"], mix.inputs["Color1"])
    nt.links.new(cells.outputs["Color"], mix.inputs["Color2"])
    nt.links.new(mix.outputs["Color"], emit.inputs["Color"])
    nt.links.new(emit.outputs["Emission"], out.inputs["Surface"])
    ob.data.materials.append(mat)


def add_room(floor_z):
    """The room sphere and, where asked, the floor, visible to the camera only."""
    bpy.ops.mesh.primitive_uv_sphere_add(segments=64, ring_count=32, radius=ROOM_RADIUS)
    room = bpy.context.active_object
    room.name = "Room"
    bpy.ops.object.shade_smooth()
    camera_only(room)
    textured(room, "RoomMaterial", 6.0, 9.0, (0.05, 0.04, 0.03, 1.0), (0.9, 0.75, 0.55, 1.0))
    if floor_z is not None:
        bpy.ops.mesh.primitive_plane_add(size=FLOOR_SIZE, location=(0.0, 0.0, floor_z))
        floor = bpy.context.active_object
        floor.name = "Floor"
        camera_only(floor)
        textured(floor, "FloorMaterial", 40.0, 70.0, (0.02, 0.03, 0.05, 1.0), (0.95, 0.9, 0.8, 1.0))


original_setup = rp.setup_scene


def take_option(name):
    """Removes `name VALUE` from the arguments the shared renderer parses."""
    if name not in sys.argv:
        return None
    i = sys.argv.index(name)
    value = sys.argv[i + 1]
    del sys.argv[i:i + 2]
    return value


FLOOR_Z = take_option("--floor-z")
FLOOR_Z = None if FLOOR_Z is None else float(FLOOR_Z)


def setup_with_room(args, W, H):
    sc, cam, fo = original_setup(args, W, H)
    add_room(FLOOR_Z)
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "room.json"), "w") as f:
        json.dump({"room_radius": ROOM_RADIUS, "floor_z": FLOOR_Z, "floor_size": FLOOR_SIZE}, f)
    return sc, cam, fo


rp.camera_rig = partial_rig
rp.setup_scene = setup_with_room
# The room is in view from every camera, so the renderer's ray-cast check of
# object masks against alpha no longer applies.
if "--check-views" not in sys.argv:
    sys.argv += ["--check-views"]
rp.main()
