#!/usr/bin/env python3
"""Writes gap-room.gltf: a closed room lit only by the sun through a small
opening in its ceiling (issue 13's "room lit through a gap").

Why this scene: the sun's light enters through a 0.35 m square hole and
makes one bright patch on the floor; everything else the camera sees is lit
only by light bounced off that patch. A path from a wall finds the light
only when a bounce lands on the patch (about 1 in 100 to 1 in 300 here), so
at 64 spp many pixels have seen no light at all: their samples are all 0,
their variance is 0, and their true value is not. The estimator must not
take such a zero variance for an exact pixel.

Standard library only; the output is deterministic (run it again and diff).
Usage: make_gap_room.py [OUT]   (default: gap-room.gltf beside this file)
"""
import base64
import json
import math
import os
import struct
import sys

ROOM = (-2.0, 2.0, 0.0, 3.0, -2.5, 2.5)  # x0, x1, y0, y1, z0, z1 (metres)
HOLE = (-0.175, 0.175, -1.55, -1.2)      # the ceiling opening: x0, x1, z0, z1
SUN_DIRECTION = (0.3, -1.0, 0.25)        # the way the sunlight travels
SUN_LUX = 100.0                          # irradiance on a surface facing the sun
BLOCK = (-1.3, -0.5, 0.0, 0.8, -0.9, -0.1)  # a box on the floor (casts indirect shadows)
CAMERA_POS = (0.0, 1.5, 2.4)
CAMERA_TARGET = (0.0, 0.9, -1.0)
CAMERA_YFOV = math.radians(62.0)


def norm(v):
    n = math.sqrt(sum(c * c for c in v))
    return tuple(c / n for c in v)


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def basis_matrix(z_axis, translation):
    """Column-major 4x4 whose local +Z is z_axis (so local -Z points at -z_axis)."""
    z = norm(z_axis)
    up = (0.0, 1.0, 0.0) if abs(z[1]) < 0.9 else (1.0, 0.0, 0.0)
    x = norm(cross(up, z))
    y = cross(z, x)
    t = translation
    return [x[0], x[1], x[2], 0, y[0], y[1], y[2], 0, z[0], z[1], z[2], 0, t[0], t[1], t[2], 1]


class Mesh:
    """Quads (two triangles each) with flat normals, one material per mesh."""

    def __init__(self):
        self.positions, self.normals, self.indices = [], [], []

    def quad(self, a, b, c, d, normal):
        base = len(self.positions)
        self.positions += [a, b, c, d]
        self.normals += [normal] * 4
        self.indices += [base, base + 1, base + 2, base, base + 2, base + 3]


def room_meshes():
    x0, x1, y0, y1, z0, z1 = ROOM
    hx0, hx1, hz0, hz1 = HOLE
    floor, ceiling, walls, left, right = Mesh(), Mesh(), Mesh(), Mesh(), Mesh()
    # Every face points into the room; corners counter-clockwise seen from inside.
    floor.quad((x0, y0, z1), (x1, y0, z1), (x1, y0, z0), (x0, y0, z0), (0, 1, 0))
    # The ceiling: four panels around the hole.
    for (ax0, ax1, az0, az1) in ((x0, x1, z0, hz0), (x0, x1, hz1, z1), (x0, hx0, hz0, hz1),
                                 (hx1, x1, hz0, hz1)):
        ceiling.quad((ax0, y1, az0), (ax1, y1, az0), (ax1, y1, az1), (ax0, y1, az1), (0, -1, 0))
    walls.quad((x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0), (0, 0, 1))   # back
    walls.quad((x1, y0, z1), (x0, y0, z1), (x0, y1, z1), (x1, y1, z1), (0, 0, -1))  # front
    left.quad((x0, y0, z1), (x0, y0, z0), (x0, y1, z0), (x0, y1, z1), (1, 0, 0))
    right.quad((x1, y0, z0), (x1, y0, z1), (x1, y1, z1), (x1, y1, z0), (-1, 0, 0))
    block = Mesh()
    bx0, bx1, by0, by1, bz0, bz1 = BLOCK
    block.quad((bx0, by1, bz1), (bx1, by1, bz1), (bx1, by1, bz0), (bx0, by1, bz0), (0, 1, 0))
    block.quad((bx0, by0, bz1), (bx1, by0, bz1), (bx1, by1, bz1), (bx0, by1, bz1), (0, 0, 1))
    block.quad((bx1, by0, bz0), (bx0, by0, bz0), (bx0, by1, bz0), (bx1, by1, bz0), (0, 0, -1))
    block.quad((bx0, by0, bz0), (bx0, by0, bz1), (bx0, by1, bz1), (bx0, by1, bz0), (-1, 0, 0))
    block.quad((bx1, by0, bz1), (bx1, by0, bz0), (bx1, by1, bz0), (bx1, by1, bz1), (1, 0, 0))
    return [("floor", floor, (0.6, 0.55, 0.5)), ("ceiling", ceiling, (0.8, 0.8, 0.8)),
            ("walls", walls, (0.75, 0.75, 0.7)), ("left-wall", left, (0.7, 0.3, 0.25)),
            ("right-wall", right, (0.25, 0.45, 0.7)), ("block", block, (0.7, 0.7, 0.7))]


def build():
    blob = bytearray()
    views, accessors, meshes, materials, nodes = [], [], [], [], []

    def add_view(data, target):
        while len(blob) % 4:
            blob.append(0)
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data),
                      "target": target})
        blob.extend(data)
        return len(views) - 1

    for name, mesh, albedo in room_meshes():
        pos = b"".join(struct.pack("<3f", *p) for p in mesh.positions)
        nrm = b"".join(struct.pack("<3f", *n) for n in mesh.normals)
        idx = b"".join(struct.pack("<H", i) for i in mesh.indices)
        lo = [min(p[k] for p in mesh.positions) for k in range(3)]
        hi = [max(p[k] for p in mesh.positions) for k in range(3)]
        accessors.append({"bufferView": add_view(pos, 34962), "componentType": 5126,
                          "count": len(mesh.positions), "type": "VEC3", "min": lo, "max": hi})
        accessors.append({"bufferView": add_view(nrm, 34962), "componentType": 5126,
                          "count": len(mesh.normals), "type": "VEC3"})
        accessors.append({"bufferView": add_view(idx, 34963), "componentType": 5123,
                          "count": len(mesh.indices), "type": "SCALAR"})
        materials.append({"name": name, "doubleSided": True,
                          "pbrMetallicRoughness": {"baseColorFactor": list(albedo) + [1.0],
                                                   "metallicFactor": 0.0,
                                                   "roughnessFactor": 1.0}})
        meshes.append({"name": name, "primitives": [{
            "attributes": {"POSITION": len(accessors) - 3, "NORMAL": len(accessors) - 2},
            "indices": len(accessors) - 1, "material": len(materials) - 1}]})
        nodes.append({"name": name, "mesh": len(meshes) - 1})

    sun_dir = norm(SUN_DIRECTION)
    nodes.append({"name": "sun", "matrix": basis_matrix(tuple(-c for c in sun_dir), (0, 6, 0)),
                  "extensions": {"KHR_lights_punctual": {"light": 0}}})
    forward = norm(tuple(t - p for t, p in zip(CAMERA_TARGET, CAMERA_POS)))
    nodes.append({"name": "camera", "camera": 0,
                  "matrix": basis_matrix(tuple(-c for c in forward), CAMERA_POS)})
    return {
        "asset": {"version": "2.0", "generator": "converge scenes/gap-room/make_gap_room.py"},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"name": "sun", "type": "directional", "color": [1.0, 0.95, 0.85],
             "intensity": SUN_LUX}]}},
        "scene": 0,
        "scenes": [{"nodes": list(range(len(nodes)))}],
        "nodes": nodes,
        "cameras": [{"type": "perspective",
                     "perspective": {"yfov": CAMERA_YFOV, "aspectRatio": 1.0, "znear": 0.01}}],
        "meshes": meshes,
        "materials": materials,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64," +
                     base64.b64encode(bytes(blob)).decode("ascii")}],
    }


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(here, "gap-room.gltf")
    with open(out, "w") as f:
        json.dump(build(), f, indent=1, sort_keys=True)
        f.write("\n")


if __name__ == "__main__":
    main()
