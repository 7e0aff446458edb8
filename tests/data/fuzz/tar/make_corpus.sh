#!/bin/sh
# Writes the kept corpus of tests/fuzz_tar.c next to this script: small
# scene archives as users make them with GNU tar (Debian bookworm: tar
# 1.34; ustar, pax and GNU formats, 512-byte records) and a few the reader
# must refuse, made with tar -P (which keeps "../" and "/") or written by
# Python's tarfile. Tiny file contents: the fuzzer needs the structure, not
# a scene that loads. (This script is itself one more input to the fuzzer.)
set -eu
here=$(cd "$(dirname "$0")" && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
opts="--sort=name --owner=0 --group=0 --numeric-owner --mtime=2024-01-01T00:00:00Z -b 1"
ustar() { tar --format=ustar $opts "$@"; }

cd "$work"
mkdir -p gltf/tri obj nested/a/b/c long two none glb
printf '{"asset":{"version":"2.0"},"buffers":[{"uri":"tri.bin","byteLength":36}]}\n' \
  >gltf/tri/tri.gltf
printf '\0\0\0\0\0\0\0\0\0\0\0\0\0\0\200\77' >gltf/tri/tri.bin
printf '\211PNG\r\n\32\n' >gltf/tri/base.png
printf 'mtllib box.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1 2 3\n' >obj/box.obj
printf 'newmtl m\nKd 0.8 0.8 0.8\n' >obj/box.mtl
printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' >nested/a/b/c/deep.obj
printf 'notes\n' >nested/a/readme.txt
printf 'Mac\n' >nested/a/._deep.obj
d=long/a-folder-name-long-enough-that-the-path-does-not-fit/the-hundred-bytes-of-a-ustar-name
mkdir -p "$d"
printf 'v 0 0 0\n' >"$d/scene-with-a-long-name-too.obj"
printf 'v 0 0 0\n' >two/a.obj
printf '{}\n' >two/b.gltf
printf 'x\n' >none/texture.png
printf 'glTF\2\0\0\0\24\0\0\0' >glb/scene.glb
ln -s tri.gltf gltf/tri/link.gltf

# Accepted archives.
ustar -cf "$here/01-gltf-folder.tar" --exclude=link.gltf -C gltf tri
ustar -cf "$here/02-obj-mtl.tar" -C obj box.obj box.mtl
ustar -cf "$here/03-nested-dot.tar" -C nested .
tar --format=pax --pax-option=atime:=0,ctime:=0 $opts -cf "$here/04-pax-long-path.tar" long
tar --format=gnu $opts -cf "$here/05-gnu-long-name.tar" long
ustar -cf "$here/06-glb.tar" -C glb scene.glb
# Archives whose scene rule refuses: a tie at the top, no scene file.
ustar -cf "$here/07-two-scenes.tar" -C two a.obj b.gltf
ustar -cf "$here/08-no-scene.tar" -C none texture.png
# Refused by the reader.
ustar -cf "$here/09-symlink.tar" -C gltf tri/tri.gltf tri/link.gltf
(cd obj && ustar -P -cf "$here/10-dotdot.tar" ../obj/box.obj)
ustar -P --transform='s,^,/etc/,' -cf "$here/11-absolute.tar" -C obj box.obj
head -c 800 "$here/02-obj-mtl.tar" >"$here/12-truncated.tar"
python3 - "$here" <<'PY'
import io, sys, tarfile
here = sys.argv[1]

def trimmed(path):
    # tarfile pads to 10 KiB records; two end blocks are enough.
    raw = open(path, "rb").read().rstrip(b"\0")
    raw += b"\0" * (-len(raw) % 512) + b"\0" * 1024
    open(path, "wb").write(raw)

def add(t, name, data=b"", kind=tarfile.REGTYPE, **kw):
    i = tarfile.TarInfo(name)
    i.type, i.size, i.mtime = kind, len(data), 1704067200
    for k, v in kw.items():
        setattr(i, k, v)
    t.addfile(i, io.BytesIO(data) if data else None)

# A hard link (tar's own --hard-dereference would store a copy).
with tarfile.open(f"{here}/13-hardlink.tar", "w", format=tarfile.USTAR_FORMAT) as t:
    add(t, "box.obj", b"v 0 0 0\n")
    add(t, "copy.obj", kind=tarfile.LNKTYPE, linkname="box.obj")
# A global pax header (ignored unless it sets a path or size).
with tarfile.open(f"{here}/14-pax-global.tar", "w", format=tarfile.PAX_FORMAT,
                  pax_headers={"comment": "made by hand"}) as t:
    add(t, "scene/", kind=tarfile.DIRTYPE)
    add(t, "scene/box.obj", b"v 0 0 0\n", pax_headers={"path": "scene/box.obj",
                                                       "SCHILY.xattr.user.x": "1"})
# A pax "size" record overriding the header's, and a folder with a '/'.
with tarfile.open(f"{here}/15-pax-size.tar", "w", format=tarfile.PAX_FORMAT) as t:
    add(t, "dir/", kind=tarfile.DIRTYPE)
    add(t, "dir/x.obj", b"v 1 2 3\n", pax_headers={"size": "8"})
# A path with an empty component, a FIFO, and data after the end blocks.
with tarfile.open(f"{here}/16-empty-component.tar", "w", format=tarfile.USTAR_FORMAT) as t:
    add(t, "a//b.obj", b"v\n")
with tarfile.open(f"{here}/17-fifo.tar", "w", format=tarfile.USTAR_FORMAT) as t:
    add(t, "pipe", kind=tarfile.FIFOTYPE)
for n in ("13-hardlink", "14-pax-global", "15-pax-size", "16-empty-component", "17-fifo"):
    trimmed(f"{here}/{n}.tar")
raw = open(f"{here}/02-obj-mtl.tar", "rb").read()
open(f"{here}/18-trailing-data.tar", "wb").write(raw + b"junk" + b"\0" * 508)
PY
