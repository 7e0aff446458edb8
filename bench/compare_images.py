#!/usr/bin/env python3
"""compare_images.py: do renders of the same scene agree? Mean radiance on a
few wall patches, per image, and the ratios between the images.

  compare_images.py --image NAME=FILE [--image NAME=FILE ...] [--patch ...]

FILE is an OpenEXR (its R, G, B channels, linear) or a binary PPM (P6) as
Embree's tutorials write it. Those tutorials store 255 * clamp(mean, 0, 1)
truncated to an integer, linear (no gamma), so a PPM value v > 0 is decoded
as (v + 0.5) / 255 (the centre of the truncation bin; pixel noise spreads the
true means over the bin), 0 as 0, and a pixel with any channel at 255 is clipped:
it is left out of the patch in every image, so all images average the same
pixels (which still biases the clipped image low: the pixels left out are its
bright noise). Clipping is best avoided altogether: the scene is linear in the
light, so the tutorial can render it with the light dimmed by a factor k and
--scale NAME=k brings the image back. EXRs are read through `oiiotool --dumpdata` (openimageio-tools), so
this needs nothing beyond the Python standard library.

For each patch it prints the mean of (R+G+B)/3 per image, and for each pair
of images the later one's ratio to the earlier one, with the standard error of that ratio
computed from the per-pixel differences (the scene's own variation across the
patch cancels in a difference; what remains is the renderers' noise).
Exit status: 0, or 1 if a ratio is off by more than --tolerance (a fraction)
and more than 3 standard errors; the benchmark only reports, so by default
the tolerance is infinite.
"""
import argparse
import math
import os
import re
import subprocess
import sys
import tempfile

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


PIXEL_RE = re.compile(r"^\s*Pixel \((\d+), (\d+)\):\s*(\S+)\s+(\S+)\s+(\S+)\s*$")


def read_exr(path):
    with tempfile.TemporaryDirectory() as tmp:
        rgb = os.path.join(tmp, "rgb.exr")
        subprocess.run(["oiiotool", path, "--ch", "R,G,B", "-d", "float", "-o", rgb],
                       check=True, stdout=subprocess.DEVNULL)
        info = subprocess.run(["oiiotool", "--info", rgb], check=True,
                              capture_output=True, text=True).stdout
        m = re.search(r"(\d+)\s*x\s*(\d+)", info)
        w, h = int(m.group(1)), int(m.group(2))
        dump = subprocess.run(["oiiotool", "--dumpdata", rgb], check=True,
                              capture_output=True, text=True).stdout
    pix = [(0.0, 0.0, 0.0)] * (w * h)
    n = 0
    for line in dump.splitlines():
        m = PIXEL_RE.match(line)
        if m:
            x, y = int(m.group(1)), int(m.group(2))
            pix[y * w + x] = (float(m.group(3)), float(m.group(4)), float(m.group(5)))
            n += 1
    if n != w * h:
        sys.exit("compare_images.py: %s: read %d of %d pixels" % (path, n, w * h))
    return w, h, pix, [False] * (w * h)


def read_image(path):
    with open(path, "rb") as f:
        magic = f.read(4)
    if magic[:2] == b"P6":
        return read_ppm(path)
    if magic == b"\x76\x2f\x31\x01":
        return read_exr(path)
    sys.exit("compare_images.py: %s: neither an OpenEXR nor a binary PPM" % path)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--image", action="append", required=True, metavar="NAME=FILE",
                   help="an image; ratios are of later images to earlier ones")
    p.add_argument("--scale", action="append", default=[], metavar="NAME=FACTOR",
                   help="multiply image NAME by FACTOR (e.g. one rendered with a dimmer light)")
    p.add_argument("--patch", action="append", metavar="NAME,X,Y,W,H",
                   help="a patch (default: five wall/floor/ceiling patches)")
    p.add_argument("--tolerance", type=float, default=math.inf,
                   help="fail if a ratio is off by more than this fraction and 3 sigma")
    a = p.parse_args()

    images = []
    for spec in a.image:
        name, _, path = spec.partition("=")
        if not path:
            sys.exit("compare_images.py: --image wants NAME=FILE, got '%s'" % spec)
        images.append((name, path) + read_image(path))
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
