#!/usr/bin/env python3
"""compare_images.py: do renders of the same scene agree? Mean radiance on a
few wall patches, per image, and the ratios between the images.

  compare_images.py --image NAME=FILE [--image NAME=FILE ...] [--channels NAME=C1,C2,C3]
                    [--scale NAME=FACTOR] [--patch NAME,X,Y,W,H] [--tolerance F]

FILE is an OpenEXR (its R, G, B channels, linear, or the three that
--channels NAME=C1,C2,C3 names) or a binary PPM (P6) as Embree's tutorials
write it. Those tutorials store 255 * clamp(mean, 0, 1)
truncated to an integer, linear (no gamma), so a PPM value v > 0 is decoded
as (v + 0.5) / 255 (the centre of the truncation bin; pixel noise spreads the
true means over the bin), 0 as 0, and a pixel with any channel at 255 is clipped:
it is left out of the patch in every image, so all images average the same
pixels (which still biases the clipped image low: the pixels left out are its
bright noise). Clipping is best avoided altogether: the scene is linear in the
light, so the tutorial can render it with the light dimmed by a factor k and
--scale NAME=k brings the image back. EXRs are read by the small reader
below (standard library only): single-part scanline files, uncompressed or
ZIP/ZIPS/RLE, UINT/HALF/FLOAT channels, any line order, which covers what
converge (FLOAT, ZIP) and Blender (bench/cycles_cornell.py: FLOAT, ZIP)
write; any other file is refused with its name and the feature it uses.

For each patch it prints the mean of (R+G+B)/3 per image, and for each pair
of images the later one's ratio to the earlier one, with the standard error of that ratio
computed from the per-pixel differences (the scene's own variation across the
patch cancels in a difference; what remains is the renderers' noise).
Exit status: 0, or 1 if a ratio is off by more than --tolerance (a fraction)
and more than 3 standard errors; the benchmark only reports, so by default
the tolerance is infinite.
"""
import argparse
import array
import itertools
import math
import struct
import sys
import zlib

# Patches on the Embree Cornell box from the standard camera (278,273,-800),
# vertical fov 39.3 degrees, at 512x512: name, x, y, w, h (pixels, y down).
# Each lies inside one flat surface, away from edges and shadow boundaries.
DEFAULT_PATCHES = [
    ("back_wall", 300, 100, 32, 32),
    ("left_wall_red", 24, 240, 32, 32),
    ("right_wall_green", 448, 180, 32, 32),
    ("floor", 180, 460, 32, 32),
    ("ceiling", 240, 20, 32, 32),
]


def read_ppm(path):
    with open(path, "rb") as f:
        data = f.read()
    # Header: magic, width, height, maxval, each separated by whitespace,
    # comments from '#' to end of line, then one whitespace byte.
    fields, i = [], 0
    while len(fields) < 4:
        while data[i:i + 1].isspace():
            i += 1
        if data[i:i + 1] == b"#":
            while data[i:i + 1] not in (b"\n", b""):
                i += 1
            continue
        j = i
        while not data[j:j + 1].isspace():
            j += 1
        fields.append(data[i:j])
        i = j
    i += 1
    if fields[0] != b"P6" or int(fields[3]) != 255:
        sys.exit("compare_images.py: %s: only 8-bit binary PPM (P6, maxval 255) is read" % path)
    w, h = int(fields[1]), int(fields[2])
    raw = data[i:i + w * h * 3]
    if len(raw) != w * h * 3:
        sys.exit("compare_images.py: %s: truncated pixel data" % path)
    # 0 stays 0: a channel that is exactly zero (G and B on the red wall) has
    # no noise to spread it over the bin.
    dec = [0.0] + [(v + 0.5) / 255.0 for v in range(1, 256)]
    pix = [(dec[raw[k]], dec[raw[k + 1]], dec[raw[k + 2]]) for k in range(0, len(raw), 3)]
    clipped = [max(raw[k], raw[k + 1], raw[k + 2]) == 255 for k in range(0, len(raw), 3)]
    return w, h, pix, clipped


# ---- OpenEXR ----------------------------------------------------------------
# A small reader for what converge and the benchmark's Cycles script write:
# one scanline part, uncompressed or ZIP/ZIPS/RLE-compressed, UINT, HALF or
# FLOAT channels sampled 1x1, chunks in any line order. Anything else
# (tiled, deep, multi-part, PIZ/PXR24/B44/DWA, subsampled channels, a data
# window other than the display window) is refused with the file and the
# feature named.

EXR_MAGIC = b"\x76\x2f\x31\x01"
EXR_COMPRESSIONS = ["NONE", "RLE", "ZIPS", "ZIP", "PIZ", "PXR24", "B44", "B44A", "DWAA", "DWAB"]
# Scanlines per chunk for the ones read here.
EXR_LINES = {"NONE": 1, "RLE": 1, "ZIPS": 1, "ZIP": 16}
EXR_PIXEL_TYPES = {0: ("UINT", 4), 1: ("HALF", 2), 2: ("FLOAT", 4)}
# byte v -> (v - 128) mod 256: the predictor's differences, summed in
# exr_unpredict_interleave.
_MINUS_128 = bytes((v - 128) & 0xFF for v in range(256))


class ExrError(Exception):
    pass


def exr_unpredict_interleave(t):
    """Undoes the predictor and the byte split of EXR's ZIP and RLE codecs.
    Encoding split the bytes into even and odd halves, then stored
    differences + 128 of successive bytes; so decoding takes running sums of
    (d - 128) mod 256 and re-interleaves the two halves."""
    if not t:
        return b""
    shifted = bytearray(t.translate(_MINUS_128))
    shifted[0] = t[0]
    # The low byte of each running sum is the decoded byte: array('q') keeps
    # the sums as little-endian 64-bit integers, [::8] takes their low bytes.
    sums = array.array("q", itertools.accumulate(shifted))
    if sys.byteorder != "little":
        sums.byteswap()
    raw = sums.tobytes()[::8]
    out = bytearray(len(raw))
    half = (len(raw) + 1) // 2
    out[0::2] = raw[:half]
    out[1::2] = raw[half:]
    return bytes(out)


def exr_rle_decode(data, expected):
    out = bytearray()
    i = 0
    while i < len(data) and len(out) < expected:
        n = data[i] - 256 if data[i] > 127 else data[i]
        i += 1
        if n < 0:
            out += data[i:i - n]
            i -= n
        else:
            if i >= len(data):
                break
            out += data[i:i + 1] * (n + 1)
            i += 1
    return bytes(out)


def read_exr_header(data):
    """Returns (attributes {name: (type, bytes)}, offset just past the header)."""
    if len(data) < 8 or data[:4] != EXR_MAGIC:
        raise ExrError("not an OpenEXR file")
    version = struct.unpack_from("<I", data, 4)[0]
    if version & 0xFF != 2:
        raise ExrError("OpenEXR format version %d (only 2 is read)" % (version & 0xFF))
    if version & 0x1000:
        raise ExrError("multi-part file (only single-part files are read)")
    if version & 0x800:
        raise ExrError("deep data (only flat scanline images are read)")
    if version & 0x200:
        raise ExrError("tiled image (only scanline images are read)")
    attrs, i = {}, 8

    def cstring(i):
        j = data.find(b"\0", i)
        if j < 0:
            raise ExrError("header truncated")
        return data[i:j].decode("latin-1"), j + 1

    while True:
        if i >= len(data):
            raise ExrError("header truncated")
        if data[i] == 0:
            return attrs, i + 1
        name, i = cstring(i)
        typ, i = cstring(i)
        if i + 4 > len(data):
            raise ExrError("header truncated")
        size = struct.unpack_from("<i", data, i)[0]
        i += 4
        if size < 0 or i + size > len(data):
            raise ExrError("attribute %s has a bad size %d" % (name, size))
        attrs[name] = (typ, data[i:i + size])
        i += size


def exr_attr(attrs, name, typ):
    if name not in attrs:
        raise ExrError("required attribute %s is missing" % name)
    t, v = attrs[name]
    if t != typ:
        raise ExrError("attribute %s has type %s, not %s" % (name, t, typ))
    return v


def exr_channels(v):
    """The chlist attribute: [(name, pixel type, x sampling, y sampling)]."""
    chans, i = [], 0
    while i < len(v) and v[i] != 0:
        j = v.find(b"\0", i)
        if j < 0 or j + 17 > len(v):
            raise ExrError("channel list truncated")
        name = v[i:j].decode("utf-8", "replace")
        ptype, _plinear, xs, ys = struct.unpack_from("<iB3xii", v, j + 1)
        chans.append((name, ptype, xs, ys))
        i = j + 17
    return chans


def read_exr(path, want=("R", "G", "B")):
    try:
        with open(path, "rb") as f:
            data = f.read()
        return decode_exr(data, want)
    except ExrError as e:
        sys.exit("compare_images.py: %s: %s" % (path, e))
    except (struct.error, UnicodeError, ValueError) as e:
        sys.exit("compare_images.py: %s: malformed OpenEXR file (%s)" % (path, e))
    except OSError as e:
        sys.exit("compare_images.py: %s: %s" % (path, e.strerror or e))


def decode_exr(data, want):
    attrs, pos = read_exr_header(data)
    if "type" in attrs and attrs["type"][1].rstrip(b"\0") != b"scanlineimage":
        raise ExrError("part type %s (only scanlineimage is read)"
                       % attrs["type"][1].rstrip(b"\0").decode("latin-1"))
    comp = exr_attr(attrs, "compression", "compression")[0]
    cname = EXR_COMPRESSIONS[comp] if comp < len(EXR_COMPRESSIONS) else "code %d" % comp
    if cname not in EXR_LINES:
        raise ExrError("%s compression is not supported (NONE, RLE, ZIPS and ZIP are)" % cname)
    lines = EXR_LINES[cname]
    x0, y0, x1, y1 = struct.unpack("<4i", exr_attr(attrs, "dataWindow", "box2i"))
    disp = struct.unpack("<4i", exr_attr(attrs, "displayWindow", "box2i"))
    if (x0, y0, x1, y1) != disp:
        raise ExrError("data window (%d,%d)-(%d,%d) differs from the display window "
                       "(%d,%d)-(%d,%d); only full-frame images are compared"
                       % ((x0, y0, x1, y1) + disp))
    w, h = x1 - x0 + 1, y1 - y0 + 1
    if w <= 0 or h <= 0:
        raise ExrError("empty data window")
    lo = exr_attr(attrs, "lineOrder", "lineOrder")[0]
    if lo not in (0, 1, 2):  # increasing, decreasing, random: chunks say their y
        raise ExrError("line order %d is not defined by OpenEXR" % lo)
    chans = exr_channels(exr_attr(attrs, "channels", "chlist"))
    names = [c[0] for c in chans]
    for name, ptype, xs, ys in chans:
        if ptype not in EXR_PIXEL_TYPES:
            raise ExrError("channel %s has pixel type %d (UINT, HALF and FLOAT are read)"
                           % (name, ptype))
        if (xs, ys) != (1, 1):
            raise ExrError("channel %s is subsampled (%d x %d); not supported" % (name, xs, ys))
    missing = [c for c in want if c not in names]
    if missing:
        raise ExrError("no channel %s (it has %s)" % (", ".join(missing), ", ".join(names)))

    nchunks = (h + lines - 1) // lines
    if pos + 8 * nchunks > len(data):
        raise ExrError("chunk offset table truncated")
    offsets = struct.unpack_from("<%dQ" % nchunks, data, pos)
    # Per channel, the byte offset of its row within a decoded scanline.
    row_bytes, col = 0, {}
    for name, ptype, _, _ in chans:
        col[name] = (row_bytes, ptype)
        row_bytes += w * EXR_PIXEL_TYPES[ptype][1]
    planes = {c: [0.0] * (w * h) for c in want}
    seen = [False] * nchunks
    for k, off in enumerate(offsets):
        if off == 0 or off + 8 > len(data):
            raise ExrError("chunk %d: offset %d lies outside the %d-byte file (incomplete file?)"
                           % (k, off, len(data)))
        y, size = struct.unpack_from("<ii", data, off)
        idx, rem = divmod(y - y0, lines)
        if rem or not 0 <= idx < nchunks or seen[idx]:
            raise ExrError("chunk %d starts at line %d, not a chunk of the data window" % (k, y))
        seen[idx] = True
        n = min(lines, y1 - y + 1)
        expected = n * row_bytes
        packed = data[off + 8:off + 8 + size]
        if size < 0 or len(packed) != size:
            raise ExrError("chunk at line %d is truncated (the file ends at byte %d)" % (y, len(data)))
        if size == expected:  # the writer stored it raw: compression did not help
            raw = packed
        elif cname == "NONE" or size > expected:
            raise ExrError("chunk at line %d has %d bytes, not %d" % (y, size, expected))
        elif cname == "RLE":
            raw = exr_unpredict_interleave(exr_rle_decode(packed, expected))
        else:
            try:
                raw = exr_unpredict_interleave(zlib.decompress(packed))
            except zlib.error as e:
                raise ExrError("chunk at line %d: corrupt ZIP data (%s)" % (y, e))
        if len(raw) != expected:
            raise ExrError("chunk at line %d decodes to %d bytes, not %d" % (y, len(raw), expected))
        for r in range(n):
            base = (y - y0 + r) * w
            for c in want:
                start, ptype = col[c]
                start += r * row_bytes
                fmt = {0: "<%dI", 1: "<%de", 2: "<%df"}[ptype] % w
                planes[c][base:base + w] = struct.unpack_from(fmt, raw, start)
    ch = [planes[c] for c in want]
    pix = list(zip(*ch))
    return w, h, pix, [False] * (w * h)


def read_image(path, channels):
    try:
        with open(path, "rb") as f:
            magic = f.read(4)
    except OSError as e:
        sys.exit("compare_images.py: %s: %s" % (path, e.strerror or e))
    if magic[:2] == b"P6":
        if channels:
            sys.exit("compare_images.py: %s: --channels applies to EXR images only" % path)
        return read_ppm(path)
    if magic == EXR_MAGIC:
        return read_exr(path, channels or ("R", "G", "B"))
    sys.exit("compare_images.py: %s: neither an OpenEXR nor a binary PPM" % path)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--image", action="append", required=True, metavar="NAME=FILE",
                   help="an image; ratios are of later images to earlier ones")
    p.add_argument("--channels", action="append", default=[], metavar="NAME=C1,C2,C3",
                   help="the three channels of EXR image NAME to read as R,G,B (default R,G,B)")
    p.add_argument("--scale", action="append", default=[], metavar="NAME=FACTOR",
                   help="multiply image NAME by FACTOR (e.g. one rendered with a dimmer light)")
    p.add_argument("--patch", action="append", metavar="NAME,X,Y,W,H",
                   help="a patch (default: five wall/floor/ceiling patches)")
    p.add_argument("--tolerance", type=float, default=math.inf,
                   help="fail if a ratio is off by more than this fraction and 3 sigma")
    a = p.parse_args()

    names = [spec.partition("=")[0] for spec in a.image]
    channels = {}
    for spec in a.channels:
        name, _, chans = spec.partition("=")
        chans = tuple(chans.split(","))
        if name not in names or len(chans) != 3 or not all(chans):
            sys.exit("compare_images.py: --channels wants NAME=C1,C2,C3 for a named image, got '%s'"
                     % spec)
        channels[name] = chans
    images = []
    for spec in a.image:
        name, _, path = spec.partition("=")
        if not path:
            sys.exit("compare_images.py: --image wants NAME=FILE, got '%s'" % spec)
        images.append((name, path) + read_image(path, channels.get(name)))
    for spec in a.scale:
        name, _, factor = spec.partition("=")
        hits = [img for img in images if img[0] == name]
        if not hits or not factor:
            sys.exit("compare_images.py: --scale wants NAME=FACTOR for a named image, got '%s'" % spec)
        f = float(factor)
        hits[0][4][:] = [(r * f, g * f, b * f) for r, g, b in hits[0][4]]
    w, h = images[0][2], images[0][3]
    for img in images[1:]:
        if (img[2], img[3]) != (w, h):
            sys.exit("compare_images.py: %s is %dx%d, %s is %dx%d"
                     % (img[1], img[2], img[3], images[0][1], w, h))

    patches = DEFAULT_PATCHES
    if a.patch:
        patches = []
        for spec in a.patch:
            t = spec.split(",")
            patches.append((t[0],) + tuple(int(v) for v in t[1:5]))

    pairs = [(i, j) for i in range(len(images)) for j in range(i + 1, len(images))]
    head = "%-18s %6s" % ("patch", "used")
    head += "".join(" %10s" % img[0] for img in images)
    head += "".join(" %22s" % ("%s/%s" % (images[j][0], images[i][0])) for i, j in pairs)
    print(head)
    failed = False
    for name, x0, y0, pw, ph in patches:
        if x0 < 0 or y0 < 0 or x0 + pw > w or y0 + ph > h:
            sys.exit("compare_images.py: patch %s lies outside the %dx%d image" % (name, w, h))
        idx = [y * w + x for y in range(y0, y0 + ph) for x in range(x0, x0 + pw)]
        idx = [k for k in idx if not any(img[5][k] for img in images)]
        if not idx:
            print("%-18s %6d  (all pixels clipped)" % (name, 0))
            continue
        vals = [[sum(img[4][k]) / 3.0 for k in idx] for img in images]
        means = [sum(v) / len(v) for v in vals]
        line = "%-18s %6d" % (name, len(idx))
        line += "".join(" %10.5f" % m for m in means)
        for i, j in pairs:
            d = [vj - vi for vi, vj in zip(vals[i], vals[j])]
            dm = sum(d) / len(d)
            var = sum((v - dm) ** 2 for v in d) / max(1, len(d) - 1)
            se = math.sqrt(var / len(d)) / means[i] if means[i] > 0 else math.inf
            ratio = means[j] / means[i] if means[i] > 0 else math.inf
            line += " %12.4f +- %6.4f" % (ratio, se)
            if abs(ratio - 1.0) > a.tolerance and abs(ratio - 1.0) > 3.0 * se:
                failed = True
        print(line)
    if failed:
        print("compare_images.py: some patches differ by more than %.2f%%" % (100 * a.tolerance))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
