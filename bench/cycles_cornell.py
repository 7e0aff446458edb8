# cycles_cornell.py: renders Embree's Cornell box (OBJ/MTL + the .ecs point
# light) with Blender Cycles on the CPU, as the reference for bench-render.
#
#   blender -b --factory-startup -noaudio --python-exit-code 1 \
#       -P bench/cycles_cornell.py -- --obj cornell_box.obj --out x.exr [options]
#
# The mesh is built from the OBJ here rather than through Blender's importers:
# the importers convert axes (Y-up to Z-up) and may split or merge faces, while
# the benchmark needs the very triangles the other renderers see (each polygon
# fan-triangulated from its first vertex, as Embree's loader does) in the OBJ's
# own coordinates, so the camera and the light can be given as in the .ecs.
#
# Cycles records its own timings in the EXR's metadata
# (cycles.ViewLayer.synchronization_time: scene export and BVH build;
# cycles.ViewLayer.render_time: path tracing alone), which the benchmark reads.
#
# Defaults: uniform sampling (adaptive off), no denoiser, one RGB EXR.
# bench-cycles-adaptive adds --adaptive-threshold T (Cycles' noise threshold;
# --spp is then the per-pixel maximum) and --sample-count, which writes a
# multilayer EXR instead, with Cycles' per-pixel sample-count pass beside the
# colour, so the mean samples per pixel of an adaptive render can be read.
import argparse
import math
import os
import sys

import bpy
from mathutils import Matrix, Vector


def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    p = argparse.ArgumentParser(prog="cycles_cornell.py")
    p.add_argument("--obj", required=True)
    p.add_argument("--out", required=True, help="output OpenEXR (32-bit float, linear)")
    p.add_argument("--spp", type=int, default=64)
    p.add_argument("--width", type=int, default=512)
    p.add_argument("--height", type=int, default=512)
    p.add_argument("--max-bounces", type=int, default=7,
                   help="Cycles bounces after the camera hit (path vertices - 1)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--adaptive-threshold", type=float, default=0.0,
                   help="adaptive sampling noise threshold; 0 (default) = adaptive off")
    p.add_argument("--adaptive-min-samples", type=int, default=0,
                   help="adaptive sampling's minimum spp; 0 (default) = Cycles' automatic one")
    p.add_argument("--sample-count", action="store_true",
                   help="write a multilayer EXR with the per-pixel sample-count pass")
    p.add_argument("--light-pos", type=float, nargs=3, default=[213.0, 300.0, 227.0])
    p.add_argument("--light-intensity", type=float, nargs=3,
                   default=[1e5, 1e5, 1e5], help="radiant intensity I per channel (W/sr)")
    p.add_argument("--camera-pos", type=float, nargs=3, default=[278.0, 273.0, -800.0])
    p.add_argument("--camera-target", type=float, nargs=3, default=[278.0, 273.0, 0.0])
    p.add_argument("--camera-up", type=float, nargs=3, default=[0.0, 1.0, 0.0])
    p.add_argument("--fov", type=float, default=39.3, help="vertical field of view, degrees")
    return p.parse_args(argv)


def read_mtl(path):
    """Kd of each material in an MTL file."""
    kd, name = {}, None
    with open(path) as f:
        for line in f:
            t = line.split()
            if not t:
                continue
            if t[0] == "newmtl":
                name = t[1]
                kd[name] = (1.0, 1.0, 1.0)
            elif t[0] == "Kd" and name is not None:
                kd[name] = tuple(float(x) for x in t[1:4])
    return kd


def read_obj(path):
    """Vertices, fan-triangulated faces and per-face material names."""
    verts, tris, mats = [], [], []
    mtllib, cur = None, None
    with open(path) as f:
        for line in f:
            t = line.split()
            if not t or t[0].startswith("#"):
                continue
            if t[0] == "v":
                verts.append(tuple(float(x) for x in t[1:4]))
            elif t[0] == "mtllib":
                mtllib = t[1]
            elif t[0] == "usemtl":
                cur = t[1]
            elif t[0] == "f":
                idx = []
                for tok in t[1:]:
                    i = int(tok.split("/")[0])
                    idx.append(i - 1 if i > 0 else len(verts) + i)
                for k in range(1, len(idx) - 1):
                    tris.append((idx[0], idx[k], idx[k + 1]))
                    mats.append(cur)
    return verts, tris, mats, mtllib


def diffuse_material(name, kd):
    m = bpy.data.materials.new(name)
    m.use_nodes = True
    nt = m.node_tree
    nt.nodes.clear()
    bsdf = nt.nodes.new("ShaderNodeBsdfDiffuse")
    bsdf.inputs["Color"].default_value = (kd[0], kd[1], kd[2], 1.0)
    bsdf.inputs["Roughness"].default_value = 0.0  # 0 = Lambertian, not Oren-Nayar
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    return m


def build_scene(a):
    # Start from an empty scene: no default cube, lamp or camera.
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj, do_unlink=True)
    scene = bpy.context.scene

    verts, tris, mats, mtllib = read_obj(a.obj)
    kd = read_mtl(os.path.join(os.path.dirname(os.path.abspath(a.obj)), mtllib)) if mtllib else {}
    names = sorted({m or "default" for m in mats})
    mesh = bpy.data.meshes.new("cornell")
    mesh.from_pydata(verts, [], tris)
    for n in names:
        mesh.materials.append(diffuse_material(n, kd.get(n, (1.0, 1.0, 1.0))))
    for poly, m in zip(mesh.polygons, mats):
        poly.material_index = names.index(m or "default")
        poly.use_smooth = False
    mesh.validate()
    mesh.update()
    obj = bpy.data.objects.new("cornell", mesh)
    scene.collection.objects.link(obj)

    # Point light: Blender's power P (W) is radiant intensity times 4 pi; a
    # radius of 0 makes it a true (delta) point light.
    intensity = max(a.light_intensity)
    light = bpy.data.lights.new("point", type="POINT")
    light.energy = 4.0 * math.pi * intensity
    light.color = tuple(c / intensity for c in a.light_intensity)
    light.shadow_soft_size = 0.0
    light.cycles.max_bounces = 1024
    light.cycles.cast_shadow = True
    light.cycles.use_multiple_importance_sampling = True
    lobj = bpy.data.objects.new("point", light)
    lobj.location = Vector(a.light_pos)
    scene.collection.objects.link(lobj)

    # Camera: Blender cameras look down local -Z with local +Y up.
    cam = bpy.data.cameras.new("camera")
    cam.type = "PERSP"
    cam.sensor_fit = "VERTICAL"
    cam.angle_y = math.radians(a.fov)
    cam.clip_start = 0.01
    cam.clip_end = 1e6
    cobj = bpy.data.objects.new("camera", cam)
    pos, target, up = Vector(a.camera_pos), Vector(a.camera_target), Vector(a.camera_up)
    fwd = (target - pos).normalized()
    right = fwd.cross(up).normalized()
    true_up = right.cross(fwd)
    rot = Matrix((right, true_up, -fwd)).transposed()  # columns: camera X, Y, Z
    cobj.matrix_world = Matrix.Translation(pos) @ rot.to_4x4()
    scene.collection.objects.link(cobj)
    scene.camera = cobj

    # Black world: the point light is the only source.
    world = bpy.data.worlds.new("black")
    world.use_nodes = False
    world.color = (0.0, 0.0, 0.0)
    scene.world = world
    return scene


def configure(scene, a):
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.samples = a.spp
    c.use_adaptive_sampling = a.adaptive_threshold > 0
    if c.use_adaptive_sampling:
        c.adaptive_threshold = a.adaptive_threshold
        c.adaptive_min_samples = a.adaptive_min_samples
    c.use_denoising = False
    c.seed = a.seed
    c.max_bounces = a.max_bounces
    c.diffuse_bounces = a.max_bounces
    c.glossy_bounces = a.max_bounces
    c.transmission_bounces = a.max_bounces
    c.volume_bounces = 0
    c.transparent_max_bounces = a.max_bounces
    c.sample_clamp_direct = 0.0  # 0 = no clamping (unbiased)
    c.sample_clamp_indirect = 0.0
    c.light_sampling_threshold = 0.0  # never drop light samples
    c.caustics_reflective = True
    c.caustics_refractive = True
    c.blur_glossy = 0.0
    c.pixel_filter_type = "BOX"  # a 1-pixel box, like the other two renderers
    c.filter_width = 1.0
    c.film_exposure = 1.0  # a factor: 1 leaves radiance as it is
    c.use_auto_tile = False  # the whole 512x512 image is one tile anyway
    c.tile_size = max(a.width, a.height)
    scene.render.film_transparent = False
    scene.render.threads_mode = "FIXED"
    scene.render.threads = a.threads
    scene.render.resolution_x = a.width
    scene.render.resolution_y = a.height
    scene.render.resolution_percentage = 100
    scene.render.pixel_aspect_x = scene.render.pixel_aspect_y = 1.0
    scene.render.use_persistent_data = False
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    scene.sequencer_colorspace_settings.name = "Linear"
    s = scene.render.image_settings
    if a.sample_count:
        # Only a multilayer EXR carries passes beyond the combined colour.
        scene.view_layers[0].cycles.pass_debug_sample_count = True
        s.file_format = "OPEN_EXR_MULTILAYER"
    else:
        s.file_format = "OPEN_EXR"
    s.color_mode = "RGB"
    s.color_depth = "32"
    s.exr_codec = "ZIP"
    scene.render.use_compositing = False
    scene.render.use_sequencer = False
    scene.render.filepath = os.path.abspath(a.out)


def main():
    a = parse_args()
    scene = build_scene(a)
    configure(scene, a)
    bpy.ops.render.render(write_still=True)
    if not os.path.exists(scene.render.filepath):
        print("cycles_cornell.py: Cycles wrote no image", file=sys.stderr)
        sys.exit(1)


main()
