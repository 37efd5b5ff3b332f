"""A PartNet-Mobility object photographed as a user would: run inside Blender.

Wraps the shared Blender renderer (tools/blender/render_partnet.py, passed
as RENDERER in the environment) with two changes that make its renders look
like a real capture instead of a lab rig:

* a textured room around the object (an emissive sphere of noise and
  Voronoi cells, seen only by camera rays, so the object is lit as before):
  structure from motion needs texture around the object, as in real photos;
* 16 cameras on a partial hemisphere in front of the object (4 elevations
  from 15 to 60 degrees times 4 azimuths within 60 degrees of the front),
  the paper's real-world rig, instead of the 48-camera full rig.

Every other option is the shared renderer's (see its --help). The planar
depth it writes (depths/) separates object from room: the room is at least
3 units from any camera, the object within 2.

    blender -b --factory-startup --python-exit-code 1 \
        --python benches/real_capture/render_capture.py -- \
        --object-dir OBJECT --out OUT --res 640x480 --no-eval ...
"""

import importlib.util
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


def add_room(sc):
    """An emissive textured sphere around the scene, visible to the camera only."""
    bpy.ops.mesh.primitive_uv_sphere_add(segments=64, ring_count=32, radius=ROOM_RADIUS)
    room = bpy.context.active_object
    room.name = "Room"
    bpy.ops.object.shade_smooth()
    room.visible_shadow = False
    room.visible_diffuse = room.visible_glossy = room.visible_transmission = False
    mat = bpy.data.materials.new("RoomMaterial")
    mat.use_nodes = True
    nt = mat.node_tree
    for n in list(nt.nodes):
        nt.nodes.remove(n)
    coord = nt.nodes.new("ShaderNodeTexCoord")
    noise = nt.nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = 6.0
    noise.inputs["Detail"].default_value = 12.0
    cells = nt.nodes.new("ShaderNodeTexVoronoi")
    cells.inputs["Scale"].default_value = 9.0
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    ramp.color_ramp.elements[0].color = (0.05, 0.04, 0.03, 1.0)
    ramp.color_ramp.elements[1].color = (0.9, 0.75, 0.55, 1.0)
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
    room.data.materials.append(mat)


original_setup = rp.setup_scene


def setup_with_room(args, W, H):
    sc, cam, fo = original_setup(args, W, H)
    add_room(sc)
    return sc, cam, fo


rp.camera_rig = partial_rig
rp.setup_scene = setup_with_room
# The room is in view from every camera, so the renderer's ray-cast check of
# object masks against alpha no longer applies.
if "--check-views" not in sys.argv:
    sys.argv += ["--check-views"]
rp.main()
