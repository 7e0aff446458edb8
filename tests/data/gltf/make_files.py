#!/usr/bin/env python3
"""Writes the hand-made glTF test files in valid/ and invalid/.

The files are committed; this script documents how each was built (every
number the C test asserts is chosen here) and regenerates them:
    python3 tests/data/gltf/make_files.py
Only the standard library is used (the PNGs are written with zlib)."""
import base64
import json
import math
import os
import struct
import zlib

HERE = os.path.dirname(os.path.abspath(__file__))
VALID = os.path.join(HERE, "valid")
INVALID = os.path.join(HERE, "invalid")

FLOAT, UBYTE, USHORT, UINT, SHORT, BYTE = 5126, 5121, 5123, 5125, 5122, 5120


def png(width, height, rgba_rows):
    """A tiny RGBA8 PNG from rows of (r, g, b, a) tuples."""
    raw = b"".join(b"\0" + b"".join(bytes(px) for px in row) for row in rgba_rows)

    def chunk(kind, data):
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) +
            chunk(b"IEND", b""))


PNG_2X2 = png(2, 2, [[(255, 0, 0, 255), (0, 255, 0, 255)], [(0, 0, 255, 255), (255, 255, 255, 255)]])


class Buf:
    """Builds one buffer with aligned views and accessors for a document."""

    def __init__(self, doc):
        self.doc = doc
        self.data = bytearray()
        doc.setdefault("bufferViews", [])
        doc.setdefault("accessors", [])

    def view(self, payload, stride=None):
        while len(self.data) % 4:
            self.data.append(0)
        v = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(payload)}
        if stride:
            v["byteStride"] = stride
        self.data += payload
        self.doc["bufferViews"].append(v)
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, fmt, values, comp, type_, ncomp, **extra):
        payload = b"".join(struct.pack("<" + fmt, v) for v in values)
        a = {"bufferView": self.view(payload), "componentType": comp,
             "count": len(values) // ncomp, "type": type_}
        a.update(extra)
        self.doc["accessors"].append(a)
        return len(self.doc["accessors"]) - 1

    def floats(self, values, type_, ncomp):
        return self.accessor("f", values, FLOAT, type_, ncomp)

    def embed(self, uri=None):
        b = {"byteLength": len(self.data)}
        if uri is None:
            b["uri"] = "data:application/octet-stream;base64," + base64.b64encode(bytes(self.data)).decode()
        elif uri:
            b["uri"] = uri
        self.doc["buffers"] = [b]


def doc():
    return {"asset": {"version": "2.0", "generator": "converge tests/data/gltf/make_files.py"}}


def write_json(path, d):
    with open(path, "w") as f:
        json.dump(d, f, indent=1)
        f.write("\n")


def glb(d, bin_data, magic=b"glTF", version=2, length=None, json_len=None):
    j = json.dumps(d).encode()
    j += b" " * (-len(j) % 4)
    b = bytes(bin_data) + b"\0" * (-len(bin_data) % 4)
    body = struct.pack("<I", json_len if json_len is not None else len(j)) + b"JSON" + j
    if bin_data:
        body += struct.pack("<I", len(b)) + b"BIN\0" + b
    total = 12 + len(body)
    return magic + struct.pack("<II", version, length if length is not None else total) + body


QUAD_POS = [0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0]
QUAD_NRM = [0, 0, 1] * 4
QUAD_UV = [0, 1, 1, 1, 1, 0, 0, 0]
QUAD_IDX = [0, 1, 2, 0, 2, 3]


def quad_mesh(d, b, material=None, uv=True):
    attrs = {"POSITION": b.floats(QUAD_POS, "VEC3", 3), "NORMAL": b.floats(QUAD_NRM, "VEC3", 3)}
    if uv:
        attrs["TEXCOORD_0"] = b.floats(QUAD_UV, "VEC2", 2)
    prim = {"attributes": attrs, "indices": b.accessor("H", QUAD_IDX, USHORT, "SCALAR", 1)}
    if material is not None:
        prim["material"] = material
    return prim


# --- valid files ---------------------------------------------------------


def embedded_quad():
    """Embedded base64 buffer; a material with every supported extension, a
    thin transmissive one, and a primitive with no material (glTF default)."""
    d = doc()
    b = Buf(d)
    p0 = quad_mesh(d, b, material=0)
    p1 = quad_mesh(d, b, material=1)
    p2 = quad_mesh(d, b)
    d["meshes"] = [{"name": "quad", "primitives": [p0, p1, p2]}]
    d["nodes"] = [{"mesh": 0}]
    d["scenes"] = [{"nodes": [0]}]
    d["scene"] = 0
    d["extensionsUsed"] = ["KHR_materials_emissive_strength", "KHR_materials_transmission",
                           "KHR_materials_ior", "KHR_materials_volume", "KHR_materials_specular"]
    d["materials"] = [
        {"name": "everything",
         "pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.25, 0.125, 1.0], "metallicFactor": 0.3,
                                  "roughnessFactor": 0.7},
         "emissiveFactor": [1.0, 0.5, 0.0],
         "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 4.0},
                        "KHR_materials_transmission": {"transmissionFactor": 0.6},
                        "KHR_materials_ior": {"ior": 1.33},
                        "KHR_materials_volume": {"thicknessFactor": 0.5},
                        "KHR_materials_specular": {"specularFactor": 0.25}}},
        {"name": "thin glass",
         "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 0.0},
         "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1.0}}},
    ]
    b.embed()
    write_json(os.path.join(VALID, "embedded_quad.gltf"), d)


def hierarchy_trs():
    """One triangle in the plane x + y = 1 (normal (1,1,0)/sqrt 2), instanced
    under a TRS hierarchy, mirrored, and by a matrix. The C test holds the
    expected world coordinates."""
    d = doc()
    b = Buf(d)
    s = math.sqrt(0.5)
    pos = [1, 0, 0, 0, 1, 0, 0, 1, 1]
    nrm = [s, s, 0] * 3
    d["meshes"] = [{"primitives": [{"attributes": {"POSITION": b.floats(pos, "VEC3", 3),
                                                   "NORMAL": b.floats(nrm, "VEC3", 3)},
                                    "indices": b.accessor("I", [0, 1, 2], UINT, "SCALAR", 1)}]}]
    d["nodes"] = [
        {"name": "parent", "translation": [1, 2, 3], "rotation": [0, 0, s, s], "children": [1]},
        {"name": "child", "scale": [2, 1, 1], "mesh": 0},
        {"name": "mirror", "scale": [-1, 1, 1], "mesh": 0},
        {"name": "matrix", "matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 10, 0, 0, 1], "mesh": 0},
        {"name": "not in the scene", "mesh": 0},
    ]
    d["scenes"] = [{"nodes": [3]}, {"nodes": [0, 2, 3]}]
    d["scene"] = 1
    b.embed()
    write_json(os.path.join(VALID, "hierarchy_trs.gltf"), d)


def texture_transform():
    """A data: URI PNG used as base colour (sRGB, KHR_texture_transform),
    emission (sRGB, same texture) and normal map (linear)."""
    d = doc()
    b = Buf(d)
    d["meshes"] = [{"primitives": [quad_mesh(d, b, material=0)]}]
    d["nodes"] = [{"mesh": 0}]
    d["scenes"] = [{"nodes": [0]}]
    d["extensionsUsed"] = ["KHR_texture_transform"]
    d["images"] = [{"uri": "data:image/png;base64," + base64.b64encode(PNG_2X2).decode()}]
    d["samplers"] = [{}]
    d["textures"] = [{"source": 0, "sampler": 0}]
    d["materials"] = [{
        "pbrMetallicRoughness": {"baseColorTexture": {"index": 0, "extensions": {
            "KHR_texture_transform": {"offset": [0.5, 0.25], "rotation": math.pi / 2,
                                      "scale": [2.0, 3.0]}}}},
        "emissiveTexture": {"index": 0},
        "emissiveFactor": [1, 1, 1],
        "normalTexture": {"index": 0, "scale": 0.8},
    }]
    b.embed()
    write_json(os.path.join(VALID, "texture_transform.gltf"), d)


def camera_spot():
    """Two cameras (the first in traversal order is the scene's) and a spot,
    a point and a directional light over a floor quad."""
    d = doc()
    b = Buf(d)
    s = math.sqrt(0.5)
    d["meshes"] = [{"primitives": [quad_mesh(d, b)]}]
    d["cameras"] = [{"type": "perspective", "perspective": {"yfov": 0.5, "znear": 0.01}},
                    {"type": "perspective", "perspective": {"yfov": 1.0, "znear": 0.01}},
                    {"type": "orthographic", "orthographic": {"xmag": 1, "ymag": 1, "znear": 0, "zfar": 1}}]
    d["extensionsUsed"] = ["KHR_lights_punctual"]
    d["extensions"] = {"KHR_lights_punctual": {"lights": [
        {"type": "spot", "color": [1.0, 0.5, 0.25], "intensity": 10.0,
         "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.6}},
        {"type": "point", "intensity": 3.0},
        {"type": "directional", "color": [0.5, 0.5, 0.5], "intensity": 2.0},
    ]}}
    d["nodes"] = [
        {"name": "floor", "mesh": 0},
        {"name": "camera 0", "camera": 0, "translation": [0, 1, 5], "rotation": [0, s, 0, s]},
        {"name": "rig", "translation": [0, 0, 2], "children": [3]},
        {"name": "camera 1", "camera": 1},
        {"name": "spot", "translation": [0, 3, 0], "rotation": [-s, 0, 0, s],
         "extensions": {"KHR_lights_punctual": {"light": 0}}},
        {"name": "point", "translation": [1, 2, 3], "extensions": {"KHR_lights_punctual": {"light": 1}}},
        {"name": "sun", "extensions": {"KHR_lights_punctual": {"light": 2}}},
        {"name": "ortho", "camera": 2},
    ]
    d["scenes"] = [{"nodes": [0, 1, 2, 4, 5, 6, 7]}]
    b.embed()
    write_json(os.path.join(VALID, "camera_spot.gltf"), d)


def binary_glb():
    """A .glb: interleaved vertex buffer (byteStride 20: position + normalized
    ushort uv + padding), a strip and a fan with byte indices, a sparse
    accessor that moves one vertex, and a PNG stored in a buffer view."""
    d = doc()
    b = Buf(d)
    verts = [(0, 0, 0, 0, 0), (1, 0, 0, 65535, 0), (0, 1, 0, 0, 65535), (1, 1, 0, 65535, 65535)]
    inter = b"".join(struct.pack("<fffHHI", x, y, z, u, v, 0) for x, y, z, u, v in verts)
    view = b.view(inter, stride=20)
    d["accessors"] += [
        {"bufferView": view, "byteOffset": 0, "componentType": FLOAT, "count": 4, "type": "VEC3",
         "min": [0, 0, 0], "max": [1, 1, 0]},
        {"bufferView": view, "byteOffset": 12, "componentType": USHORT, "normalized": True,
         "count": 4, "type": "VEC2"},
    ]
    strip = b.accessor("B", [0, 1, 2, 3], UBYTE, "SCALAR", 1)
    fan = b.accessor("B", [0, 1, 3, 2], UBYTE, "SCALAR", 1)
    # Sparse: a copy of the positions with vertex 3 moved to (2, 2, 0).
    sp_idx = b.view(struct.pack("<H", 3))
    sp_val = b.view(struct.pack("<fff", 2, 2, 0))
    d["accessors"].append({"bufferView": view, "componentType": FLOAT, "count": 4, "type": "VEC3",
                           "sparse": {"count": 1,
                                      "indices": {"bufferView": sp_idx, "componentType": USHORT},
                                      "values": {"bufferView": sp_val}}})
    sparse_pos = len(d["accessors"]) - 1
    img_view = b.view(PNG_2X2)
    d["images"] = [{"bufferView": img_view, "mimeType": "image/png"}]
    d["textures"] = [{"source": 0}]
    d["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    d["meshes"] = [{"primitives": [
        {"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": strip, "mode": 5, "material": 0},
        {"attributes": {"POSITION": 0}, "indices": fan, "mode": 6},
        {"attributes": {"POSITION": sparse_pos}, "indices": strip, "mode": 5},
    ]}]
    d["nodes"] = [{"mesh": 0}]
    d["scenes"] = [{"nodes": [0]}]
    b.embed(uri="")
    with open(os.path.join(VALID, "binary.glb"), "wb") as f:
        f.write(glb(d, b.data))


def no_scene():
    """No scenes: every parentless node is drawn; a non-indexed triangle list
    and a points primitive (skipped with a warning)."""
    d = doc()
    b = Buf(d)
    pos = b.floats([0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 1, 0, 1, 0, 1, 1], "VEC3", 3)
    d["meshes"] = [{"primitives": [{"attributes": {"POSITION": pos}},
                                   {"attributes": {"POSITION": pos}, "mode": 0}]}]
    d["nodes"] = [{"children": [1]}, {"mesh": 0, "translation": [0, 0, 5]}, {"mesh": 0}]
    b.embed()
    write_json(os.path.join(VALID, "no_scene.gltf"), d)


# --- invalid files -------------------------------------------------------


def simple_triangle(mutate=None, pos=None, idx=None, image=None):  # noqa: C901
    """A one-triangle document, optionally broken by mutate(d)."""
    d = doc()
    b = Buf(d)
    attrs = {"POSITION": b.floats(pos or [0, 0, 0, 1, 0, 0, 0, 1, 0], "VEC3", 3)}
    prim = {"attributes": attrs, "indices": b.accessor("H", idx or [0, 1, 2], USHORT, "SCALAR", 1)}
    if image:
        d["images"] = [{"uri": image}]
        d["textures"] = [{"source": 0}]
        d["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
        prim["material"] = 0
    d["meshes"] = [{"primitives": [prim]}]
    d["nodes"] = [{"mesh": 0}]
    d["scenes"] = [{"nodes": [0]}]
    b.embed()
    if mutate:
        mutate(d)
    return d


def invalid_files():
    w = lambda name, d: write_json(os.path.join(INVALID, name), d)
    good = simple_triangle()
    good_bin = base64.b64decode(good["buffers"][0]["uri"].split(",", 1)[1])
    gd = json.loads(json.dumps(good))
    gd["buffers"] = [{"byteLength": len(good_bin)}]
    whole = glb(gd, good_bin)

    def wb(name, data):
        with open(os.path.join(INVALID, name), "wb") as f:
            f.write(data)

    wb("truncated.glb", whole[: len(whole) // 2])
    wb("bad_magic.glb", b"gLTF" + whole[4:])
    wb("bad_version.glb", glb(gd, good_bin, version=1))
    wb("chunk_past_eof.glb", glb(gd, good_bin, json_len=100000))
    wb("tiny.glb", whole[:7])
    gshort = json.loads(json.dumps(gd))
    gshort["buffers"][0]["byteLength"] = 4096
    wb("bin_chunk_short.glb", glb(gshort, good_bin))

    def m(f):
        return simple_triangle(f)

    w("accessor_past_buffer.gltf", m(lambda d: d["accessors"][0].update(count=1000)))
    w("accessor_offset_past_view.gltf", m(lambda d: d["accessors"][0].update(byteOffset=32)))
    w("view_past_buffer.gltf", m(lambda d: d["bufferViews"][1].update(byteOffset=1 << 20)))
    w("index_out_of_range.gltf", simple_triangle(idx=[0, 1, 7]))
    w("accessor_index_out_of_range.gltf",
      m(lambda d: d["meshes"][0]["primitives"][0]["attributes"].update(POSITION=99)))
    w("material_index_out_of_range.gltf", m(lambda d: d["meshes"][0]["primitives"][0].update(material=3)))
    w("node_mesh_out_of_range.gltf", m(lambda d: d["nodes"][0].update(mesh=5)))
    w("scene_index_out_of_range.gltf", m(lambda d: d.update(scene=2)))
    w("absurd_count.gltf", m(lambda d: d["accessors"][0].update(count=4000000000)))
    w("huge_count.gltf", m(lambda d: d["accessors"][0].update(count=10 ** 15)))
    w("zeros_count_over_limit.gltf",
      m(lambda d: (d["accessors"][0].pop("bufferView"), d["accessors"][0].update(count=100000000))))
    w("nan_position.gltf", simple_triangle(pos=[0, 0, 0, float("nan"), 0, 0, 0, 1, 0]))
    w("inf_position.gltf", simple_triangle(pos=[0, 0, 0, 1, 0, 0, 0, float("inf"), 0]))
    w("missing_bin.gltf", m(lambda d: d["buffers"][0].update(uri="nothere.bin")))
    w("buffer_file_short.gltf", m(lambda d: d["buffers"][0].update(uri="short.bin", byteLength=64)))
    wb("short.bin", b"\0" * 10)
    w("missing_image.gltf", simple_triangle(image="nothere.png"))
    w("unreadable_image.gltf", simple_triangle(image="garbage.png"))
    wb("garbage.png", b"this is not a PNG file at all\n" * 4)
    w("absolute_uri.gltf", m(lambda d: d["buffers"][0].update(uri="/etc/hostname")))
    w("remote_uri.gltf", m(lambda d: d["buffers"][0].update(uri="http://localhost/x.bin")))
    w("bad_base64.gltf", m(lambda d: d["buffers"][0].update(
        uri="data:application/octet-stream;base64,AAAA*AAA")))
    w("stride_too_small.gltf", m(lambda d: d["bufferViews"][0].update(byteStride=4)))
    w("bad_component_type.gltf", m(lambda d: d["accessors"][0].update(componentType=5124)))
    w("wrong_position_type.gltf", m(lambda d: d["accessors"][0].update(type="VEC2", count=4)))
    w("no_position.gltf", m(lambda d: d["meshes"][0]["primitives"][0].update(attributes={})))
    w("required_extension.gltf", m(lambda d: d.update(extensionsRequired=["KHR_draco_mesh_compression"])))
    w("version_1.gltf", m(lambda d: d["asset"].update(version="1.0")))
    w("cyclic_nodes.gltf", m(lambda d: d.update(nodes=[{"children": [1]}, {"mesh": 0, "children": [2]},
                                                       {"children": [0]}])))
    w("self_child.gltf", m(lambda d: d["nodes"][0].update(children=[0])))
    w("deep_nodes.gltf", m(lambda d: d.update(nodes=[{"children": [i + 1]} for i in range(299)] +
                                              [{"mesh": 0}])))
    w("zero_quaternion.gltf", m(lambda d: d["nodes"][0].update(rotation=[0, 0, 0, 0])))
    w("bad_sparse.gltf", m(lambda d: d["accessors"][0].update(sparse={
        "count": 5, "indices": {"bufferView": 1, "componentType": USHORT},
        "values": {"bufferView": 0}})))
    w("sparse_index_out_of_range.gltf", simple_triangle(idx=[0, 9, 2], mutate=lambda d: d["accessors"][0].update(sparse={
        "count": 2, "indices": {"bufferView": 1, "componentType": USHORT},
        "values": {"bufferView": 0}})))
    w("spot_cone_bad.gltf", m(lambda d: (
        d.update(extensions={"KHR_lights_punctual": {"lights": [
            {"type": "spot", "spot": {"innerConeAngle": 0.7, "outerConeAngle": 0.5}}]}}),
        d["nodes"][0].update(extensions={"KHR_lights_punctual": {"light": 0}}))))
    w("light_index_out_of_range.gltf",
      m(lambda d: d["nodes"][0].update(extensions={"KHR_lights_punctual": {"light": 0}})))
    w("camera_bad_yfov.gltf", m(lambda d: (
        d.update(cameras=[{"type": "perspective", "perspective": {"yfov": -1, "znear": 0.1}}]),
        d["nodes"][0].update(camera=0))))
    w("texture_index_out_of_range.gltf", m(lambda d: d.update(materials=[
        {"pbrMetallicRoughness": {"baseColorTexture": {"index": 4}}}])))
    w("sampler_index_out_of_range.gltf", simple_triangle(
        image="garbage.png", mutate=lambda d: d["textures"][0].update(sampler=2)))
    w("image_index_out_of_range.gltf", simple_triangle(
        image="garbage.png", mutate=lambda d: d["textures"][0].update(source=1)))
    w("camera_index_out_of_range.gltf", m(lambda d: d["nodes"][0].update(camera=0)))
    w("buffer_index_out_of_range.gltf", m(lambda d: d["bufferViews"][0].update(buffer=1)))
    w("view_index_out_of_range.gltf", m(lambda d: d["accessors"][0].update(bufferView=9)))
    w("child_index_out_of_range.gltf", m(lambda d: d["nodes"][0].update(children=[4])))
    w("no_meshes.gltf", m(lambda d: d.update(nodes=[{}])))
    with open(os.path.join(INVALID, "json_syntax.gltf"), "w") as f:
        f.write('{\n  "asset": {"version": "2.0"},\n  "nodes": [{"mesh": 0}]\n  "meshes": []\n}\n')
    with open(os.path.join(INVALID, "not_object.gltf"), "w") as f:
        f.write("[1, 2, 3]\n")
    wb("empty.gltf", b"")


def main():
    os.makedirs(VALID, exist_ok=True)
    os.makedirs(INVALID, exist_ok=True)
    embedded_quad()
    hierarchy_trs()
    texture_transform()
    camera_spot()
    binary_glb()
    no_scene()
    invalid_files()


if __name__ == "__main__":
    main()
