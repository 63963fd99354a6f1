# Renders a glTF scene with Blender's Cycles, imported by Blender's own glTF importer, as
# bench/cycles_bench.sh asks: fixed samples (no adaptive sampling, no denoising, no clamping, no
# glossy filter), the given bounce depth, threads, size and seed, a black world; writes a linear
# 32-bit EXR and prints "CYCLES_SECONDS <s>", the wall time of the render call.
# Run: blender -b --factory-startup --python bench/cycles_render.py -- SCENE OUT.exr WIDTH HEIGHT
#      SPP SEED THREADS MAX_DEPTH
import sys
import time

import bpy
import numpy

# Debian 12's Blender 3.4 glTF importer still uses numpy.bool, which its numpy 1.24 removed.
if "bool" not in numpy.__dict__:
    numpy.bool = bool

args = sys.argv[sys.argv.index("--") + 1:]
scene_path, out_path = args[0], args[1]
width, height, spp, seed, threads, depth = (int(a) for a in args[2:8])

bpy.ops.wm.read_factory_settings(use_empty=True)
# COMPAT: glTF's candela and lux as Blender's W/sr and W/m^2 numbers, as yafrid reads them.
bpy.ops.import_scene.gltf(filepath=scene_path, convert_lighting_mode="COMPAT")
scene = bpy.context.scene
for light in bpy.data.lights:
    light.shadow_soft_size = 0.0  # glTF lights are points

# The same BRDF on both sides: Blender 3.4's importer does not read KHR_materials_specular, so
# the examples' Lambertian surfaces (specular 0 in the file: not metallic, not transmissive,
# roughness 1) would get Principled's 0.5 specular and Disney diffuse. They become a Diffuse BSDF
# (Lambert) with the same colour, plus their emission.
for material in bpy.data.materials:
    tree = material.node_tree
    if tree is None:
        continue
    for node in list(tree.nodes):
        if node.type != "BSDF_PRINCIPLED":
            continue
        i = node.inputs
        if (i["Metallic"].default_value != 0 or i["Transmission"].default_value != 0
                or i["Roughness"].default_value != 1 or i["Metallic"].is_linked):
            continue
        out = [link.to_socket for link in node.outputs["BSDF"].links]
        diffuse = tree.nodes.new("ShaderNodeBsdfDiffuse")
        diffuse.inputs["Roughness"].default_value = 0.0
        diffuse.inputs["Color"].default_value = i["Base Color"].default_value
        for link in i["Base Color"].links:
            tree.links.new(link.from_socket, diffuse.inputs["Color"])
        emission = tree.nodes.new("ShaderNodeEmission")
        emission.inputs["Color"].default_value = i["Emission"].default_value
        emission.inputs["Strength"].default_value = i["Emission Strength"].default_value
        for link in i["Emission"].links:
            tree.links.new(link.from_socket, emission.inputs["Color"])
        add = tree.nodes.new("ShaderNodeAddShader")
        tree.links.new(diffuse.outputs["BSDF"], add.inputs[0])
        tree.links.new(emission.outputs["Emission"], add.inputs[1])
        for socket in out:
            tree.links.new(add.outputs["Shader"], socket)
        tree.nodes.remove(node)

cameras = [o for o in scene.objects if o.type == "CAMERA"]
if not cameras:
    sys.exit(f"{scene_path}: no camera")
scene.camera = cameras[0]

world = bpy.data.worlds.new("black")
world.use_nodes = True
world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
scene.world = world

scene.render.engine = "CYCLES"
cycles = scene.cycles
cycles.device = "CPU"
cycles.samples = spp
cycles.use_adaptive_sampling = False
cycles.use_denoising = False
cycles.seed = seed
cycles.max_bounces = depth
cycles.diffuse_bounces = depth
cycles.glossy_bounces = depth
cycles.transmission_bounces = depth
cycles.transparent_max_bounces = depth
cycles.volume_bounces = 0
cycles.sample_clamp_direct = 0.0
cycles.sample_clamp_indirect = 0.0
cycles.blur_glossy = 0.0
cycles.caustics_reflective = True
cycles.caustics_refractive = True
scene.render.threads_mode = "FIXED"
scene.render.threads = threads
scene.render.resolution_x = width
scene.render.resolution_y = height
scene.render.resolution_percentage = 100
scene.render.use_persistent_data = False
scene.view_settings.view_transform = "Standard"
scene.render.image_settings.file_format = "OPEN_EXR"
scene.render.image_settings.color_depth = "32"
scene.render.image_settings.exr_codec = "NONE"
scene.render.filepath = out_path

start = time.monotonic()
bpy.ops.render.render(write_still=True)
print(f"CYCLES_SECONDS {time.monotonic() - start:.3f}")
