#!/usr/bin/env python3
"""test_bench_time_vs_error.py: a smoke run of bench/time_vs_error (issue
13): the built-in cornell-box at 32x32, fixed spp 16-64, one goal-driven
seed per goal (its --quick mode), then checks that the CSV has the
documented columns, the rows each part of the benchmark writes, and finite
numbers where a measurement must have one; and that the plots are SVG.
A few seconds in release; the reference (1024 spp at 32x32) is rendered
once into the build's tests/bench-smoke-cache."""
import csv
import math
import os
import subprocess
import sys
import tempfile

COLUMNS = (
    "kind,scene,size,goal,goal_value,seed,pass,spp,seconds,render_seconds,denoise_seconds,"
    "estimate_seconds,true_noisy_relmse,true_noisy_p95,true_relmse,true_p95,true_p95_raw,"
    "est_noisy_relmse,est_relmse,est_relmse_se,est_p95,est_p95_se,met,stop,oracle_spp,"
    "oracle_seconds,spp_ratio,seconds_ratio,tile_rank").split(",")
# Measured in every fixed run (and every pass of a goal run).
MEASURED = ["seconds", "render_seconds", "denoise_seconds", "estimate_seconds",
            "true_noisy_relmse", "true_noisy_p95", "true_relmse", "true_p95", "true_p95_raw",
            "est_noisy_relmse", "est_relmse", "est_relmse_se", "est_p95", "est_p95_se"]


def fail(msg):
    print("FAIL: " + msg)
    sys.exit(1)


def finite(row, names, where):
    for n in names:
        try:
            v = float(row[n])
        except ValueError:
            fail("%s: %s is %r, not a number" % (where, n, row[n]))
        if not math.isfinite(v):
            fail("%s: %s = %r is not finite" % (where, n, row[n]))


def main():
    build = os.environ.get("CV_BUILD_DIR")
    if not build:
        fail("CV_BUILD_DIR is not set (run through meson test)")
    exe = os.path.join(build, "bench", "time_vs_error")
    if not os.access(exe, os.X_OK):
        fail("no benchmark binary at " + exe)
    cache = os.path.join(build, "tests", "bench-smoke-cache")
    with tempfile.TemporaryDirectory() as out:
        cmd = [exe, "--quick", "--scene", "cornell-box", "--size", "32", "--max-spp", "64",
               "--seeds", "1", "--out", out, "--cache", cache]
        run = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             timeout=300)
        print(run.stdout)
        if run.returncode != 0:
            fail("%s exited %d" % (" ".join(cmd), run.returncode))
        with open(os.path.join(out, "time_vs_error.csv"), newline="") as f:
            reader = csv.DictReader(f)
            if reader.fieldnames != COLUMNS:
                fail("columns %s, expected %s" % (reader.fieldnames, COLUMNS))
            rows = list(reader)
        fixed = [r for r in rows if r["kind"] == "fixed"]
        if [int(r["spp"]) for r in fixed] != [16, 32, 64]:
            fail("fixed rows at %s spp, expected 16, 32, 64" % [r["spp"] for r in fixed])
        for r in fixed:
            finite(r, MEASURED + ["tile_rank"], "fixed %s spp" % r["spp"])
            if not -1.0 <= float(r["tile_rank"]) <= 1.0:
                fail("fixed %s spp: tile_rank %s is not a correlation" % (r["spp"], r["tile_rank"]))
        for r in (r for r in rows if r["kind"] == "pass"):
            finite(r, MEASURED + ["goal_value"], "pass %s of %s" % (r["pass"], r["goal"]))
        oracles = [r for r in rows if r["kind"] == "oracle"]
        stops = [r for r in rows if r["kind"] == "stop"]
        if sorted(r["goal"] for r in oracles) != ["p95", "relmse"]:
            fail("oracle rows for %s, expected relmse and p95" % [r["goal"] for r in oracles])
        for r in oracles:
            finite(r, ["goal_value", "oracle_spp", "oracle_seconds", "true_relmse", "true_p95"],
                   "oracle " + r["goal"])
            if r["met"] not in ("0", "1"):
                fail("oracle %s: met is %r" % (r["goal"], r["met"]))
        if sorted(r["goal"] for r in stops) != ["p95", "relmse"]:
            fail("stop rows for %s, expected one per goal" % [r["goal"] for r in stops])
        for r in stops:
            finite(r, MEASURED + ["spp_ratio", "seconds_ratio", "oracle_spp"], "stop " + r["goal"])
            if not r["stop"]:
                fail("stop %s: no stop reason" % r["goal"])
        with open(os.path.join(out, "curves.csv"), newline="") as f:
            curve = list(csv.DictReader(f))
        if len(curve) != 41:
            fail("curves.csv has %d points, expected 41" % len(curve))
        for name in ("error_vs_seconds", "estimated_vs_true", "percentiles"):
            with open(os.path.join(out, name + ".svg")) as f:
                text = f.read()
            if not text.startswith("<svg") or not text.rstrip().endswith("</svg>"):
                fail(name + ".svg is not a whole SVG")
        # --replot reads the CSV back and writes the same plots.
        run = subprocess.run([exe, "--replot", "--out", out], stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True, timeout=60)
        if run.returncode != 0:
            fail("--replot exited %d: %s" % (run.returncode, run.stdout))
        # A file from before the tile_rank column still replots.
        with open(os.path.join(out, "time_vs_error.csv")) as f:
            lines = f.read().splitlines()
        with open(os.path.join(out, "time_vs_error.csv"), "w") as f:
            f.write("\n".join(line.rsplit(",", 1)[0] for line in lines) + "\n")
        run = subprocess.run([exe, "--replot", "--out", out], stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True, timeout=60)
        if run.returncode != 0:
            fail("--replot of a 28-column file exited %d: %s" % (run.returncode, run.stdout))
    print("1 passed, 0 failed")


if __name__ == "__main__":
    main()
