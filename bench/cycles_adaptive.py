#!/usr/bin/env python3
"""cycles_adaptive.py: converge's error goal against Blender Cycles' adaptive
sampling, on the bench-render scene (Embree's Cornell box, its point light).

  bench/cycles_adaptive.py [--converge PATH] [--size 128,512] [--rounds N]
                           [--thresholds 0.1,0.01] [--cache DIR] [--out DIR]
                           [--cycles-ref-spp N] [--converge-ref-spp N] [--oracle]
  ninja -C build bench-cycles-adaptive     (the same, with build/'s converge)

For each size and noise threshold T: Cycles with adaptive sampling at T (max
4096 spp, automatic minimum, no denoiser), its true relMSE against a Cycles
reference; then `converge render --goal relmse=X`, X being that true relMSE,
its true relMSE against a converge reference; and the wall-time ratio
Cycles / converge. Each renderer is judged against its own reference, so a
small difference between the two renderers' images (about 1%, see
bench-render) is not counted as error of either.

True relMSE = mean over pixel-channels of (x - r)^2 / (r^2 + 0.01) minus the
reference's own noise, mean of v_ref / (r^2 + 0.01) (as tests/true_error.c).
The converge reference is `converge render --spp N` at another seed: r its
noisy.R/G/B, v_ref its variance.R/G/B. Cycles writes no variance, so its
reference is two uniform renders of N/2 spp at two other seeds: r = (a+b)/2,
v_ref = (a-b)^2/4 (unbiased for the variance of that mean). References are
cached by size, spp, seed and a hash of what makes the image (the converge
binary or cycles_cornell.py and Blender's version, and the scene files).

A benchmark, not a test: it prints the figures it measured and exits 0
unless something failed to run. Each run line ends with the 1-minute load
average; about 2 is this benchmark alone on 2 cores.
"""
import argparse
import hashlib
import json
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)
import compare_images as exr  # noqa: E402  (the standard-library EXR reader)

# The bench-render scene and settings (bench/render_bench.sh).
LIGHT = (213, 300, 227)
INTENSITY = 100000
CAM_POS, CAM_TARGET, CAM_UP, FOV = (278, 273, -800), (278, 273, 0), (0, 1, 0), 39.3
DEPTH, THREADS = 8, 2  # path vertices (Cycles: max_bounces DEPTH - 1), threads
MAX_SPP = 4096  # Cycles' adaptive maximum, converge's sample cap
EPS = 0.01  # relMSE's regulariser, CV_TRUE_REL_EPS
# Seeds: the measured runs use each renderer's default (Cycles 0, converge 1);
# the references others, so that no measured sample is also a reference
# sample (converge's sample s of a pixel is the same at the same seed).
CYCLES_REF_SEEDS = (1, 2)
CONVERGE_REF_SEED = 1001
# Reference spp by size, chosen >= 4-16x the counts measured where that is
# affordable (Cycles at 0.01 takes about 1100 spp on average, 4096 at most;
# converge about 460). At 512 each costs 16x more (Cycles' 4096 took about
# 50 minutes on a loaded 2-core machine), so there converge's is only about
# 4x its stop: its noise is then about the size of the error measured, but
# the subtraction is precise (per-pixel variances of 2048 samples each,
# averaged over 786432 pixel-channels), and the noise is printed.
CYCLES_REF_SPP = {128: 16384, 512: 4096}
CONVERGE_REF_SPP = {128: 16384, 512: 2048}

CYCLES_RGB = ("R", "G", "B")
CYCLES_LAYER = tuple("ViewLayer.Combined." + c for c in "RGB")
CYCLES_COUNT = "ViewLayer.Debug Sample Count.X"


def die(msg):
    sys.exit("cycles_adaptive.py: " + msg)


def load():
    return "%.2f" % os.getloadavg()[0]


def log(msg):
    print(msg, flush=True)


def run(cmd, logfile):
    """Runs cmd with its output in logfile; returns the wall seconds."""
    t0 = time.monotonic()
    with open(logfile, "w") as f:
        rc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT).returncode
    secs = time.monotonic() - t0
    if rc != 0:
        with open(logfile) as f:
            sys.stderr.write("".join(f.readlines()[-30:]))
        die("%s failed (exit %d); log: %s" % (os.path.basename(cmd[0]), rc, logfile))
    return secs


def file_hash(h, path):
    with open(path, "rb") as f:
        h.update(f.read())


def hms(t):
    """Blender's "MM:SS.cc" or "HH:MM:SS.cc" -> seconds."""
    s = 0.0
    for p in t.split(":"):
        s = s * 60 + float(p)
    return s


def exr_strings(path):
    with open(path, "rb") as f:
        attrs, _ = exr.read_exr_header(f.read())
    return {k: v.rstrip(b"\0").decode("latin-1") for k, (t, v) in attrs.items() if t == "string"}


def planes(path, names):
    """The channels of an EXR, each as one flat list (pixel-major, RGB)."""
    _, _, pix, _ = exr.read_exr(path, names)
    return [v for p in pix for v in p]


def rel_error(x, r, vref):
    """(true relMSE with the reference noise subtracted, that noise)."""
    err = noise = 0.0
    for xi, ri, vi in zip(x, r, vref):
        norm = ri * ri + EPS
        err += (xi - ri) ** 2 / norm
        noise += vi / norm
    n = len(r)
    return (err - noise) / n, noise / n


class Bench:
    def __init__(self, a):
        self.a = a
        self.obj = os.path.realpath(os.path.join(ROOT, "scenes", "embree-cornell-box", "cornell_box.obj"))
        if not os.path.isfile(self.obj):
            die("scene not found: " + self.obj)
        scene_files = [self.obj] + [os.path.splitext(self.obj)[0] + e for e in (".mtl", ".ecs")]
        h = hashlib.sha256()
        for p in [a.converge] + scene_files:
            file_hash(h, p)
        self.converge_key = h.hexdigest()[:12]
        h = hashlib.sha256(self.blender_version().encode())
        for p in [os.path.join(HERE, "cycles_cornell.py")] + scene_files:
            file_hash(h, p)
        self.cycles_key = h.hexdigest()[:12]
        os.makedirs(a.cache, exist_ok=True)
        os.makedirs(a.out, exist_ok=True)

    @staticmethod
    def blender_version():
        out = subprocess.run(["blender", "--version"], capture_output=True, text=True).stdout
        return out.splitlines()[0] if out else "?"

    # --- the two renderers ---------------------------------------------------

    def cycles(self, size, out, spp, seed, threshold=0.0):
        """Renders with Cycles; returns (wall s, render s, mean spp or None)."""
        cmd = ["blender", "-b", "--factory-startup", "-noaudio", "--python-exit-code", "1",
               "-P", os.path.join(HERE, "cycles_cornell.py"), "--",
               "--obj", self.obj, "--out", out, "--spp", str(spp), "--seed", str(seed),
               "--width", str(size), "--height", str(size), "--max-bounces", str(DEPTH - 1),
               "--threads", str(THREADS), "--light-pos", *map(str, LIGHT),
               "--light-intensity", *[str(INTENSITY)] * 3, "--camera-pos", *map(str, CAM_POS),
               "--camera-target", *map(str, CAM_TARGET), "--camera-up", *map(str, CAM_UP),
               "--fov", str(FOV)]
        if threshold:
            cmd += ["--adaptive-threshold", str(threshold), "--sample-count"]
        logfile = out + ".log"
        if os.path.exists(out):
            os.remove(out)
        wall = run(cmd, logfile)
        meta = exr_strings(out)
        rt = next((v for k, v in meta.items() if k.startswith("cycles.") and k.endswith(".render_time")), None)
        render = hms(rt) if rt else None
        mean_spp = None
        if threshold:
            # The sample-count pass is a pixel's samples / the samples the
            # render ran (its last "Sample N/M" progress line: adaptive
            # sampling stops early once every pixel has converged).
            with open(logfile) as f:
                ran = [int(m) for m in re.findall(r"\| Sample (\d+)/\d+", f.read())]
            if ran and max(ran) > 0:
                counts = planes(out, (CYCLES_COUNT,))
                mean_spp = statistics.fmean(counts) * max(ran)
        return wall, render, mean_spp

    def converge(self, size, out, goal=None, spp=None, seed=None):
        """Renders with converge; returns (wall s, its JSON report)."""
        cmd = [self.a.converge, "render", "--width", str(size), "--height", str(size),
               "--max-depth", str(DEPTH), "--threads", str(THREADS),
               "--camera-pos", ",".join(map(str, CAM_POS)),
               "--camera-target", ",".join(map(str, CAM_TARGET)),
               "--camera-up", ",".join(map(str, CAM_UP)), "--fov", str(FOV), "-o", out]
        if goal is not None:
            cmd += ["--goal", "relmse=%.3e" % goal, "--spp", str(MAX_SPP)]
        else:
            cmd += ["--spp", str(spp)]
        if seed is not None:
            cmd += ["--seed", str(seed)]
        wall = run(cmd + [self.obj], out + ".log")
        with open(os.path.splitext(out)[0] + ".json") as f:
            return wall, json.load(f)

    # --- references (cached) -------------------------------------------------

    def cycles_reference(self, size):
        """(r, v_ref) of Cycles at this size, from two half-spp renders."""
        spp = self.a.cycles_ref_spp or CYCLES_REF_SPP.get(size, 8192)
        halves = []
        for seed in CYCLES_REF_SEEDS:
            path = os.path.join(self.a.cache, "cycles-%dx%d-%dspp-seed%d-%s.exr"
                                % (size, size, spp // 2, seed, self.cycles_key))
            if not os.path.exists(path):
                log("rendering a Cycles reference half: %dx%d, %d spp, seed %d ..." % (size, size, spp // 2, seed))
                tmp = path + ".part.exr"
                wall, _, _ = self.cycles(size, tmp, spp // 2, seed)
                os.replace(tmp, path)
                log("  took %.1f s (load %s); cached as %s" % (wall, load(), path))
            halves.append(planes(path, CYCLES_RGB))
        a, b = halves
        r = [(x + y) / 2 for x, y in zip(a, b)]
        v = [(x - y) ** 2 / 4 for x, y in zip(a, b)]
        return spp, r, v

    def converge_reference(self, size):
        spp = self.a.converge_ref_spp or CONVERGE_REF_SPP.get(size, 8192)
        path = os.path.join(self.a.cache, "converge-%dx%d-%dspp-seed%d-%s.exr"
                            % (size, size, spp, CONVERGE_REF_SEED, self.converge_key))
        if not os.path.exists(path):
            log("rendering a converge reference: %dx%d, %d spp, seed %d ..." % (size, size, spp, CONVERGE_REF_SEED))
            tmp = path[:-4] + ".part.exr"
            wall, _ = self.converge(size, tmp, spp=spp, seed=CONVERGE_REF_SEED)
            os.replace(tmp, path)
            os.replace(tmp[:-4] + ".json", path[:-4] + ".json")
            log("  took %.1f s (load %s); cached as %s" % (wall, load(), path))
        r = planes(path, ("noisy.R", "noisy.G", "noisy.B"))
        v = planes(path, ("variance.R", "variance.G", "variance.B"))
        return spp, r, v

    def oracle(self, size, t, stop, gr, gv):
        """The smallest uniform spp whose denoised image meets the goal, about:
        predicted on log-log from the goal run's stop (first with error ~
        1/spp, then through the two points), checked by a render at each
        prediction, at most three. Returns (spp, wall s, true relMSE) of the
        smallest checked count that met the goal, else of the last one."""
        _, rep, err, goal = stop
        pts, best = [(rep["spp"], err)], None
        for _ in range(3):
            (n0, e0), (n1, e1) = pts[0], pts[-1]
            slope = -1.0 if len(pts) < 2 or n1 == n0 else math.log(e1 / e0) / math.log(n1 / n0)
            slope = min(slope, -0.25)  # never a flat or rising fit
            n = max(1, math.ceil(n1 * (goal / e1) ** (1.0 / slope)))
            if any(n == p[0] for p in pts[1:]):
                break
            out = os.path.join(self.a.out, "oracle-%d-%g-%d.exr" % (size, t, n))
            wall, _ = self.converge(size, out, spp=n)
            e, _ = rel_error(planes(out, CYCLES_RGB), gr, gv)
            log("oracle   %3d  goal %.3e  %5d spp uniform  wall %7.2f s  true relMSE %.3e (%s)  load %s"
                % (size, goal, n, wall, e, "met" if e <= goal else "not met", load()))
            if e <= goal and (best is None or n < best[0]):
                best = (n, wall, e)
            pts.append((n, e))
            if e <= goal and e > 0.9 * goal:
                break  # close enough below the goal
        return best or (pts[-1][0], wall, pts[-1][1])

    # --- one size ------------------------------------------------------------

    def size(self, size):
        a = self.a
        log("== %dx%d ==" % (size, size))
        cspp, cr, cv = self.cycles_reference(size)
        gspp, gr, gv = self.converge_reference(size)
        _, cnoise = rel_error(cr, cr, cv)
        _, gnoise = rel_error(gr, gr, gv)
        log("references: Cycles %d spp (2 x %d), noise relMSE %.2e; converge %d spp, noise relMSE %.2e"
            % (cspp, cspp // 2, cnoise, gspp, gnoise))
        # The two renderers should agree (bench-render: within 1%); a larger
        # gap would mean different scenes, and the comparison would be moot.
        log("mean radiance converge/Cycles reference: %.4f" % (sum(gr) / sum(cr)))

        rows = {t: {"cycles": [], "converge": []} for t in a.thresholds}
        for rnd in range(1, a.rounds + 1):
            for t in a.thresholds:
                out = os.path.join(a.out, "cycles-%d-%g.exr" % (size, t))
                wall, render, mean_spp = self.cycles(size, out, MAX_SPP, 0, t)
                err, _ = rel_error(planes(out, CYCLES_LAYER), cr, cv)
                rows[t]["cycles"].append((wall, render, mean_spp, err))
                log("cycles   %3d  T=%-5g round %d  wall %7.2f s  render %7.2f s  mean %6.0f spp  true relMSE %.3e  load %s"
                    % (size, t, rnd, wall, render or float("nan"), mean_spp or float("nan"), err, load()))
                goal = float("%.3e" % err)
                out = os.path.join(a.out, "converge-%d-%g.exr" % (size, t))
                wall, rep = self.converge(size, out, goal=goal)
                err2, _ = rel_error(planes(out, CYCLES_RGB), gr, gv)
                rows[t]["converge"].append((wall, rep, err2, goal))
                passes = rep.get("passes", [])
                log("converge %3d  goal %.3e  round %d  wall %7.2f s  %5d spp (%s)  est %.3e  true relMSE %.3e  load %s"
                    % (size, goal, rnd, wall, rep["spp"], rep.get("stop_reason", "?"),
                       rep["estimate"]["relmse"] if "estimate" in rep and "relmse" in rep["estimate"] else float("nan"),
                       err2, load()))
                # Where converge's time goes: per pass, rendering against the
                # denoise + estimate after it, and the process's own overhead.
                rs = sum(p.get("render_seconds", 0) for p in passes)
                ds = sum(p.get("denoise_seconds", 0) + p.get("estimate_seconds", 0) for p in passes)
                log("         passes %s; render %.2f s, denoise+estimate %.2f s, rest of the process %.2f s"
                    % (" ".join(str(p["spp"]) for p in passes), rs, ds, wall - rs - ds))
        oracle = {}
        if a.oracle:
            for t in a.thresholds:
                oracle[t] = self.oracle(size, t, rows[t]["converge"][0], gr, gv)
        return rows, oracle, (cspp, cnoise, gspp, gnoise)


def median(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else float("nan")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--converge", help="converge binary (default: build build/ and use it)")
    p.add_argument("--size", default="128,512", help="square image sizes, comma-separated")
    p.add_argument("--thresholds", default="0.1,0.01", help="Cycles noise thresholds")
    p.add_argument("--rounds", type=int, default=1, help="interleaved repeats (medians)")
    p.add_argument("--cycles-ref-spp", type=int, help="Cycles reference spp (two halves)")
    p.add_argument("--converge-ref-spp", type=int, help="converge reference spp")
    p.add_argument("--oracle", action="store_true", help="also render converge's uniform oracle")
    p.add_argument("--cache", default=os.path.join(ROOT, "build", "bench-cache", "cycles-adaptive"))
    p.add_argument("--out", help="images and logs (default: a new /tmp dir)")
    p.add_argument("--buildtype", default="", help=argparse.SUPPRESS)  # from the meson target
    a = p.parse_args()
    try:
        a.sizes = [int(s) for s in a.size.split(",")]
        a.thresholds = [float(t) for t in a.thresholds.split(",")]
    except ValueError:
        die("--size takes integers and --thresholds numbers, comma-separated")
    if a.rounds < 1 or any(s < 1 for s in a.sizes) or any(not 0 < t < 1 for t in a.thresholds):
        die("--rounds and the sizes must be positive, the thresholds in (0, 1)")

    if a.cycles_ref_spp is not None and (a.cycles_ref_spp < 2 or a.cycles_ref_spp % 2):
        die("--cycles-ref-spp must be even (two halves) and at least 2")
    if a.converge_ref_spp is not None and a.converge_ref_spp < 1:
        die("--converge-ref-spp must be positive")

    def must(cmd, **kw):
        if subprocess.run(cmd, **kw).returncode != 0:
            die("%s failed" % " ".join(cmd))
    must([os.path.join(ROOT, "scripts", "install-deps.sh"), "bench"])
    if not a.converge:
        # Standalone: the release binary in build/, as render_bench.sh does.
        build = os.path.join(ROOT, "build")
        if not os.path.exists(os.path.join(build, "build.ninja")):
            must(["meson", "setup", build, "--buildtype=release"], stdout=subprocess.DEVNULL)
        must(["ninja", "-C", build, "cli/converge"], stdout=subprocess.DEVNULL)
        a.converge = os.path.join(build, "cli", "converge")
    if not os.access(a.converge, os.X_OK):
        die("no converge binary at " + a.converge)
    a.out = a.out or tempfile.mkdtemp(prefix="converge-cycles-adaptive.")

    b = Bench(a)
    log("converge against Cycles adaptive sampling, %s, %d cores"
        % (time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), os.cpu_count()))
    log("scene: %s, point light %s I=%d; camera %s -> %s, fov %g; max depth %d (Cycles max_bounces %d), %d threads"
        % (b.obj, LIGHT, INTENSITY, CAM_POS, CAM_TARGET, FOV, DEPTH, DEPTH - 1, THREADS))
    log("converge: %s%s" % (a.converge, " (buildtype %s)" % a.buildtype if a.buildtype else ""))
    log("cycles: %s, adaptive, max %d spp, automatic minimum, no denoiser" % (b.blender_version(), MAX_SPP))
    log("cache: %s   output: %s\n" % (a.cache, a.out))

    table = []
    for size in a.sizes:
        rows, oracle, refs = b.size(size)
        table.append((size, rows, oracle, refs))
        log("")

    log("median over %d round(s); true relMSE against each renderer's own reference, its noise subtracted"
        % a.rounds)
    log("size  thresh | cycles: wall s  render s  mean spp  true relMSE | converge: goal       wall s    spp  true relMSE | cycles/converge wall")
    for size, rows, oracle, refs in table:
        for t in a.thresholds:
            c, g = rows[t]["cycles"], rows[t]["converge"]
            cw, gw = median([x[0] for x in c]), median([x[0] for x in g])
            log("%4d  %6g | %14.2f %9.2f %9.0f %12.3e | %15.3e %8.2f %6d %12.3e | %6.2fx"
                % (size, t, cw, median([x[1] for x in c]), median([x[2] for x in c]), c[0][3],
                   g[0][3], gw, g[0][1]["spp"], g[0][2], cw / gw))
    for size, rows, oracle, refs in table:
        cspp, cnoise, gspp, gnoise = refs
        log("%d references: Cycles %d spp (noise relMSE %.2e), converge %d spp (noise %.2e)"
            % (size, cspp, cnoise, gspp, gnoise))
        for t, (n, owall, oerr) in oracle.items():
            log("%d oracle for T=%g's goal: %d spp uniform, %.2f s, true relMSE %.3e" % (size, t, n, owall, oerr))


if __name__ == "__main__":
    main()
