#!/bin/sh
# Writes the tar fixtures of tests/test_tar.c and tests/test_scene_upload.c
# with GNU tar (Debian bookworm: tar 1.34), the way users make scene
# archives: plain `tar cf` (GNU format, with a GNU long name), `tar
# --format=posix` (pax headers), and `tar -C DIR .` ("./" paths). Run from
# anywhere; rewrites the .tar files next to this script.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
data=$here/..
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
opts="--sort=name --owner=0 --group=0 --numeric-owner --mtime=2024-01-01T00:00:00Z"

# An OBJ folder: box.obj lit and framed by its Embree .ecs, and a texture
# whose path is over 100 bytes (a GNU 'L' long-name header).
mkdir -p "$work/obj/box/textures"
cp "$data/obj/valid/ecs/box.obj" "$data/obj/valid/ecs/box.ecs" "$work/obj/box/"
long=a-texture-name-long-enough-that-its-path-does-not-fit-the-hundred-bytes-of-a-ustar-name-field.png
cp "$data/obj/valid/tex/checker.png" "$work/obj/box/textures/$long"
(cd "$work/obj" && tar --format=gnu $opts -cf "$here/obj_gnu.tar" box)

# A glTF folder: one triangle in an external .bin.
mkdir -p "$work/gltf/tri"
printf '\0\0\0\0\0\0\0\0\0\0\0\0\0\0\200\77\0\0\0\0\0\0\0\0\0\0\0\0\0\0\200\77\0\0\0\0' \
  >"$work/gltf/tri/tri.bin"
cat >"$work/gltf/tri/tri.gltf" <<'JSON'
{"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
 "nodes": [{"mesh": 0}], "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
 "buffers": [{"uri": "tri.bin", "byteLength": 36}],
 "bufferViews": [{"buffer": 0, "byteLength": 36}],
 "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                "min": [0, 0, 0], "max": [1, 1, 0]}]}
JSON
(cd "$work/gltf" && tar --format=posix --pax-option=atime:=0,ctime:=0 $opts -b 1 \
  -cf "$here/gltf_posix.tar" tri)

# The same glTF without its .bin: an archive that is fine but a scene that
# does not load. Made with -C DIR . so every path starts with "./".
mkdir -p "$work/broken/tri"
cp "$work/gltf/tri/tri.gltf" "$work/broken/tri/"
tar --format=gnu $opts -b 1 -C "$work/broken" -cf "$here/gltf_missing_bin.tar" .
