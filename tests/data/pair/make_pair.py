#!/usr/bin/env python3
"""Writes one small scene twice: pair.obj + pair.mtl + pair.ecs and pair.gltf.

A 2 x 2 x 2 room open at +Z (white floor, ceiling and back wall, red left
wall, green right wall), a 0.6 x 0.6 emissive quad just under the ceiling
(radiance 5, facing down), a 0.6 box on the floor turned 30 degrees about
+Y, and a camera at (0, 1, 3.4) looking down -Z with a 45 degree vertical
field of view. test_obj_gltf_pair renders both and compares them.

The glTF keeps the box as a unit cube placed by its node's TRS, so the pair
also checks the loader's flattening; the OBJ has the same vertices already
transformed (same float32 values). Materials are Lambertian in both: MTL Kd
with illum 1, glTF metallic 0, roughness 1 and KHR_materials_specular
specularFactor 0 (no GGX layer). Regenerate with
    python3 tests/data/pair/make_pair.py"""
import base64
import json
import math
import os
import struct

HERE = os.path.dirname(os.path.abspath(__file__))

MATERIALS = [  # name, Kd, Ke
    ("white", (0.75, 0.75, 0.75), None),
    ("red", (0.7, 0.08, 0.06), None),
    ("green", (0.1, 0.6, 0.12), None),
    ("light", (0.0, 0.0, 0.0), 5.0),
]


def quad(a, b, c, d):
    """Two counter-clockwise triangles of the quad a b c d."""
    return [a, b, c, d], [(0, 1, 2), (0, 2, 3)]


# Room faces, counter-clockwise seen from inside (normals point inward).
ROOM = [
    ("white", quad((-1, 0, 1), (1, 0, 1), (1, 0, -1), (-1, 0, -1))),      # floor, +Y
    ("white", quad((-1, 2, -1), (1, 2, -1), (1, 2, 1), (-1, 2, 1))),      # ceiling, -Y
    ("white", quad((-1, 0, -1), (1, 0, -1), (1, 2, -1), (-1, 2, -1))),    # back, +Z
    ("red", quad((-1, 0, 1), (-1, 0, -1), (-1, 2, -1), (-1, 2, 1))),      # left, +X
    ("green", quad((1, 0, -1), (1, 0, 1), (1, 2, 1), (1, 2, -1))),        # right, -X
    ("light", quad((-0.3, 1.99, -0.3), (0.3, 1.99, -0.3), (0.3, 1.99, 0.3), (-0.3, 1.99, 0.3))),
]

# Unit cube, outward counter-clockwise faces.
CUBE_V = [(x, y, z) for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]


def cube_faces():
    idx = lambda x, y, z: (x > 0) * 4 + (y > 0) * 2 + (z > 0)
    faces = []
    for axis in range(3):
        for sign in (-1, 1):
            corners = []
            for u, v in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = [0, 0, 0]
                p[axis] = sign * 0.5
                p[(axis + 1) % 3] = u * 0.5
                p[(axis + 2) % 3] = v * 0.5
                corners.append(idx(*p))
            if sign < 0:
                corners.reverse()
            faces += [(corners[0], corners[1], corners[2]), (corners[0], corners[2], corners[3])]
    return faces


BOX_T = (0.3, 0.3, -0.2)
BOX_ANGLE = math.radians(30)
BOX_S = 0.6
BOX_Q = (0.0, math.sin(BOX_ANGLE / 2), 0.0, math.cos(BOX_ANGLE / 2))

CAMERA_POS = (0.0, 1.0, 3.4)
CAMERA_VFOV = 45.0


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


def box_world():
    """The cube's vertices as the glTF loader computes them (T R S, in double)."""
    x, y, z, w = BOX_Q
    r = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    out = []
    for p in CUBE_V:
        out.append(tuple(f32(sum(r[i][j] * BOX_S * p[j] for j in range(3)) + BOX_T[i]) for i in range(3)))
    return out


def write_obj():
    lines = ["# pair.obj: see make_pair.py (the same scene as pair.gltf)", "mtllib pair.mtl"]
    base = 1
    for name, (verts, tris) in ROOM:
        lines.append(f"o {name}_{base}")
        lines += ["v %.9g %.9g %.9g" % v for v in verts]
        lines.append(f"usemtl {name}")
        lines += ["f %d %d %d" % tuple(base + i for i in t) for t in tris]
        base += len(verts)
    lines.append("o box")
    lines += ["v %.9g %.9g %.9g" % v for v in box_world()]
    lines.append("usemtl white")
    lines += ["f %d %d %d" % tuple(base + i for i in t) for t in cube_faces()]
    with open(os.path.join(HERE, "pair.obj"), "w") as f:
        f.write("\n".join(lines) + "\n")
    mtl = ["# pair.mtl: Lambertian materials (illum 1: diffuse only)"]
    for name, kd, ke in MATERIALS:
        mtl += [f"newmtl {name}", "illum 1", "Kd %.9g %.9g %.9g" % kd]
        if ke:
            mtl.append("Ke %g %g %g" % (ke, ke, ke))
        mtl.append("")
    with open(os.path.join(HERE, "pair.mtl"), "w") as f:
        f.write("\n".join(mtl))
    look = (CAMERA_POS[0], CAMERA_POS[1], CAMERA_POS[2] - 1.0)
    with open(os.path.join(HERE, "pair.ecs"), "w") as f:
        f.write("-vp %g %g %g -vi %g %g %g -vu 0 1 0 -fov %g\n" % (CAMERA_POS + look + (CAMERA_VFOV,)))


def write_gltf():
    data = bytearray()
    views, accessors = [], []

    def add(fmt, values, comp, type_, target):
        while len(data) % 4:
            data.append(0)
        payload = b"".join(struct.pack("<" + fmt, v) for v in values)
        views.append({"buffer": 0, "byteOffset": len(data), "byteLength": len(payload), "target": target})
        data.extend(payload)
        n = {"SCALAR": 1, "VEC3": 3}[type_]
        a = {"bufferView": len(views) - 1, "componentType": comp, "count": len(values) // n, "type": type_}
        if type_ == "VEC3":
            pts = [values[i:i + 3] for i in range(0, len(values), 3)]
            a["min"] = [min(p[k] for p in pts) for k in range(3)]
            a["max"] = [max(p[k] for p in pts) for k in range(3)]
        accessors.append(a)
        return len(accessors) - 1

    mat_index = {name: i for i, (name, _, _) in enumerate(MATERIALS)}
    room_prims = []
    for name, (verts, tris) in ROOM:
        pos = add("f", [c for v in verts for c in v], 5126, "VEC3", 34962)
        idx = add("H", [i for t in tris for i in t], 5123, "SCALAR", 34963)
        room_prims.append({"attributes": {"POSITION": pos}, "indices": idx, "material": mat_index[name]})
    cube_pos = add("f", [c for v in CUBE_V for c in v], 5126, "VEC3", 34962)
    cube_idx = add("H", [i for t in cube_faces() for i in t], 5123, "SCALAR", 34963)
    materials = []
    for name, kd, ke in MATERIALS:
        m = {"name": name,
             "pbrMetallicRoughness": {"baseColorFactor": list(kd) + [1.0], "metallicFactor": 0.0,
                                      "roughnessFactor": 1.0},
             "extensions": {"KHR_materials_specular": {"specularFactor": 0.0}}}
        if ke:
            m["emissiveFactor"] = [1.0, 1.0, 1.0]
            m["extensions"]["KHR_materials_emissive_strength"] = {"emissiveStrength": ke}
        materials.append(m)
    doc = {
        "asset": {"version": "2.0", "generator": "converge tests/data/pair/make_pair.py"},
        "extensionsUsed": ["KHR_materials_specular", "KHR_materials_emissive_strength"],
        "scene": 0,
        "scenes": [{"nodes": [0, 1, 2]}],
        "nodes": [
            {"name": "room", "mesh": 0},
            {"name": "box", "mesh": 1, "translation": list(BOX_T), "rotation": list(BOX_Q),
             "scale": [BOX_S] * 3},
            {"name": "camera", "camera": 0, "translation": list(CAMERA_POS)},
        ],
        "cameras": [{"type": "perspective",
                     "perspective": {"yfov": math.radians(CAMERA_VFOV), "znear": 0.01}}],
        "meshes": [{"name": "room", "primitives": room_prims},
                   {"name": "cube", "primitives": [{"attributes": {"POSITION": cube_pos},
                                                    "indices": cube_idx, "material": 0}]}],
        "materials": materials,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(data),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(bytes(data)).decode()}],
    }
    with open(os.path.join(HERE, "pair.gltf"), "w") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    write_obj()
    write_gltf()
