"""Writes blender_scene.glb with Blender's own glTF exporter: a pool floor, a rock, a water
plane (transmission 1, IOR 1.33), a sun, a spot, a point light and a tilted camera, with
the values the loader's tests expect (Blender is Z-up; the exporter writes glTF's +Y up).
Run: blender -b --factory-startup --python-exit-code 1 -P make_blender_scene.py
"""
import math
import os
import bpy

bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.resolution_x, scene.render.resolution_y = 960, 540


def material(name, colour, transmission=0.0, ior=1.45):
    m = bpy.data.materials.new(name)
    m.use_nodes = True
    bsdf = m.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
    bsdf.inputs["Transmission"].default_value = transmission
    bsdf.inputs["IOR"].default_value = ior
    return m


bpy.ops.mesh.primitive_plane_add(size=6, location=(0, 0, -2))
floor = bpy.context.object
floor.name = "floor"
floor.data.materials.append(material("sand", (0.8, 0.7, 0.5)))

bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=1, radius=0.5, location=(0.5, 0.3, -1.5))
rock = bpy.context.object
rock.name = "rock"
rock.data.materials.append(material("slate", (0.2, 0.3, 0.4)))

bpy.ops.mesh.primitive_plane_add(size=6, location=(0, 0, 0))
water = bpy.context.object
water.name = "water"
water.data.materials.append(material("water", (1.0, 1.0, 1.0), transmission=1.0, ior=1.33))

sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
sun.data.energy = 3.0
sun.data.color = (1.0, 0.9, 0.8)
sun.rotation_euler = (math.radians(40), 0, math.radians(30))
scene.collection.objects.link(sun)

spot = bpy.data.objects.new("spot", bpy.data.lights.new("spot", "SPOT"))
spot.data.energy = 100.0
spot.data.spot_size = math.radians(60)
spot.data.spot_blend = 0.15
spot.location = (1, -2, 3)
spot.rotation_euler = (math.radians(20), 0, 0)
scene.collection.objects.link(spot)

lamp = bpy.data.objects.new("lamp", bpy.data.lights.new("lamp", "POINT"))
lamp.location = (-2, 0, 1)
scene.collection.objects.link(lamp)

camera = bpy.data.objects.new("view", bpy.data.cameras.new("view"))
camera.data.sensor_fit = "VERTICAL"
camera.data.angle = math.radians(45)
camera.location = (0, -6, 2.5)
camera.rotation_euler = (math.radians(75), 0, 0)
scene.collection.objects.link(camera)

out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "blender_scene.glb")
bpy.ops.export_scene.gltf(
    filepath=out,
    export_format="GLB",
    export_cameras=True,
    export_lights=True,
    export_apply=True,
)
