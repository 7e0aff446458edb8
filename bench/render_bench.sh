#!/usr/bin/env bash
# render_bench.sh: races converge's renderer against Embree's `pathtracer`
# tutorial and Blender Cycles (CPU) on one scene, in the same run, and checks
# that the three images agree. A benchmark, not a test: it prints figures
# (per-run and median Msamples/s, ratios, per-patch image ratios) and exits 0
# unless something failed to run.
#
#   bench/render_bench.sh [--converge PATH] [--rounds N] [--out DIR]
#   ninja -C build bench-render            (the same, with build/'s converge)
#
# Scene: Embree's cornell_box.obj (Lambertian, no light geometry) lit by a
# point light at (213,300,227) of radiant intensity 1e5 per channel; camera at
# (278,273,-800) looking at (278,273,0), up +Y, vertical fov 39.3 degrees;
# 512x512, 64 spp, paths of at most 8 vertices (camera hit = 1, next-event
# estimation at each), 2 threads.
#
# What "render seconds" means for each (samples/s = 512*512*64 / that):
#   ours    the "render Y s" of converge's summary line: path tracing alone,
#           after the scene is loaded and its BVH built.
#   embree  one 64-spp frame timed by the tutorial itself: `--benchmark 0 1
#           --legacy` renders 0 skipped (warm-up) frames and 1 timed frame,
#           after scene load and BVH build, and prints its fps. (Plain `-o`
#           also renders exactly one frame but prints no time.) The timed runs
#           write no image; one extra untimed run writes the image, with the
#           light dimmed 4x so its 8-bit clamped PPM does not clip (the
#           comparison scales it back; the scene is linear in the light).
#   cycles  Cycles' own render_time from the EXR metadata (path tracing;
#           synchronization_time, scene export + BVH, is printed apart).
# "process" is the wall time of the whole process (start-up, load, render,
# write) for each, printed beside it.
#
# Runs are interleaved (ours, embree, cycles, ours, ...) because this machine
# has slow and fast phases lasting minutes; medians are over the rounds.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$here")
converge=${BENCH_CONVERGE:-}
rounds=${BENCH_ROUNDS:-3}
out=${BENCH_OUT:-}
buildtype=""

usage() {
  sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//'
  echo "env: BENCH_CONVERGE, BENCH_ROUNDS (default 3), BENCH_OUT (default: a new /tmp dir)"
}
while [ $# -gt 0 ]; do
  case $1 in
    --converge) converge=$2; shift 2 ;;
    --rounds) rounds=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --buildtype) buildtype=$2; shift 2 ;;  # passed by the meson run_target
    -h|--help) usage; exit 0 ;;
    *) echo "render_bench.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
case $rounds in ''|*[!0-9]*|0) echo "render_bench.sh: --rounds must be a positive integer" >&2; exit 2 ;; esac

"$root/scripts/install-deps.sh" bench

if [ -z "$converge" ]; then
  # Standalone: build the release binary in build/ (scripts/build.sh does the
  # same configure-once-then-ninja).
  if [ ! -f "$root/build/build.ninja" ]; then
    meson setup "$root/build" --buildtype=release >/dev/null
  fi
  ninja -C "$root/build" cli/converge >/dev/null
  converge=$root/build/cli/converge
  buildtype=$(meson introspect --buildoptions "$root/build" 2>/dev/null |
    python3 -c 'import json,sys; print(next(o["value"] for o in json.load(sys.stdin) if o["name"]=="buildtype"))' \
    2>/dev/null || true)
fi
[ -x "$converge" ] || { echo "render_bench.sh: no converge binary at $converge" >&2; exit 1; }
for tool in pathtracer blender oiiotool python3; do
  command -v "$tool" >/dev/null || { echo "render_bench.sh: $tool not found" >&2; exit 1; }
done

scene_dir=${CV_SCENES:-$root/scenes}/embree-cornell-box
obj=$scene_dir/cornell_box.obj
[ -f "$obj" ] && obj=$(realpath "$obj")
[ -f "$obj" ] || { echo "render_bench.sh: scene not found: $obj" >&2; exit 1; }
if [ -z "$out" ]; then out=$(mktemp -d /tmp/converge-bench.XXXXXX); fi
mkdir -p "$out"

W=512 H=512 SPP=64 DEPTH=8 THREADS=2
samples=$((W * H * SPP))
light=(213 300 227)
I=100000
cam_pos=(278 273 -800) cam_target=(278 273 0) cam_up=(0 1 0) fov=39.3

now() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.3f", b - a }'; }
msps() { awk -v s="$samples" -v t="$1" 'BEGIN { printf "%.3f", s / t / 1e6 }'; }
# "MM:SS.cc" or "HH:MM:SS.cc" (Blender's time stamps) -> seconds.
hms() { awk -v t="$1" 'BEGIN { n = split(t, p, ":"); s = 0; for (i = 1; i <= n; i++) s = s * 60 + p[i]; printf "%.3f", s }'; }

run_ours() { # round
  local log=$out/ours.log t0 t1 secs
  rm -f "$out/ours.exr"
  t0=$(now)
  "$converge" render --spp $SPP --width $W --height $H --max-depth $DEPTH --threads $THREADS \
    --camera-pos "$(IFS=,; echo "${cam_pos[*]}")" --camera-target "$(IFS=,; echo "${cam_target[*]}")" \
    --camera-up "$(IFS=,; echo "${cam_up[*]}")" --fov $fov -o "$out/ours.exr" "$obj" >"$log" 2>&1 ||
    { cat "$log" >&2; echo "render_bench.sh: converge render failed" >&2; exit 1; }
  t1=$(now)
  secs=$(sed -n 's/.*, render \([0-9.]*\) s (.*/\1/p' "$log" | tail -1)
  [ -n "$secs" ] || { cat "$log" >&2; echo "render_bench.sh: no render time in converge's output" >&2; exit 1; }
  record ours "$1" "$secs" "$(elapsed "$t0" "$t1")" ""
}

embree_args=(-i "$obj" --vp "${cam_pos[@]}" --vi "${cam_target[@]}" --vu "${cam_up[@]}" --fov "$fov"
  --size "$W" "$H" --spp "$SPP" --max-path-length "$DEPTH" --threads "$THREADS")

run_embree() { # round
  local log=$out/embree.log t0 t1 fps secs
  t0=$(now)
  pathtracer "${embree_args[@]}" --pointlight "${light[@]}" $I $I $I --benchmark 0 1 --legacy \
    >"$log" 2>&1 || { cat "$log" >&2; echo "render_bench.sh: pathtracer failed" >&2; exit 1; }
  t1=$(now)
  fps=$(sed -n 's/^BENCHMARK_RENDER_AVG \([0-9.]*\)$/\1/p' "$log")
  [ -n "$fps" ] || { cat "$log" >&2; echo "render_bench.sh: no BENCHMARK_RENDER_AVG from pathtracer" >&2; exit 1; }
  secs=$(awk -v f="$fps" 'BEGIN { printf "%.4f", 1 / f }')
  record embree "$1" "$secs" "$(elapsed "$t0" "$t1")" ""
}

run_cycles() { # round
  local log=$out/cycles.log t0 t1 info rt st
  rm -f "$out/cycles.exr"
  t0=$(now)
  blender -b --factory-startup -noaudio --python-exit-code 1 -P "$here/cycles_cornell.py" -- \
    --obj "$obj" --out "$out/cycles.exr" --spp $SPP --width $W --height $H \
    --max-bounces $((DEPTH - 1)) --threads $THREADS --light-pos "${light[@]}" \
    --light-intensity $I $I $I --camera-pos "${cam_pos[@]}" --camera-target "${cam_target[@]}" \
    --camera-up "${cam_up[@]}" --fov $fov >"$log" 2>&1 ||
    { tail -30 "$log" >&2; echo "render_bench.sh: blender failed" >&2; exit 1; }
  t1=$(now)
  info=$(oiiotool --info -v "$out/cycles.exr")
  rt=$(printf '%s\n' "$info" | sed -n 's/.*cycles\.[^ ]*\.render_time: "\([0-9:.]*\)".*/\1/p' | head -1)
  st=$(printf '%s\n' "$info" | sed -n 's/.*cycles\.[^ ]*\.synchronization_time: "\([0-9:.]*\)".*/\1/p' | head -1)
  [ -n "$rt" ] || { echo "render_bench.sh: no cycles render_time in $out/cycles.exr" >&2; exit 1; }
  record cycles "$1" "$(hms "$rt")" "$(elapsed "$t0" "$t1")" "sync $(hms "${st:-0}") s"
}

results=$out/results.txt
: >"$results"
start=$(now)
record() { # renderer round render_s process_s note
  local rate
  rate=$(msps "$3")
  echo "$1 $2 $3 $4 $rate" >>"$results"
  # The 1-minute load average after the run: about 2 is this benchmark alone
  # on the 2 cores; more means something else was running too.
  printf '%-7s round %d  render %8.3f s  %7.3f Msamples/s  process %8.3f s  %sat +%.0f s, load %s\n' \
    "$1" "$2" "$3" "$rate" "$4" "${5:+$5, }" "$(elapsed "$start" "$(now)")" "$(cut -d' ' -f1 /proc/loadavg)"
}

echo "converge renderer benchmark, $(date -u '+%Y-%m-%d %H:%M UTC'), $(nproc) cores"
echo "scene: $obj, point light (${light[*]}) I=$I; camera (${cam_pos[*]}) -> (${cam_target[*]}), fov $fov"
echo "       ${W}x${H}, $SPP spp, max path length $DEPTH (Cycles: max_bounces $((DEPTH - 1))), $THREADS threads"
echo "ours:   $converge${buildtype:+ (buildtype $buildtype)}"
echo "embree: $(command -v pathtracer) ($(dpkg-query -W -f='embree-tools ${Version}' embree-tools 2>/dev/null || echo '?'))"
echo "cycles: $(command -v blender) ($(blender --version 2>/dev/null | head -1))"
case $buildtype in
  ''|release|debugoptimized) ;;
  *) echo "WARNING: converge is a '$buildtype' build; its figures are not meaningful" ;;
esac
echo "output: $out"
echo

for r in $(seq 1 "$rounds"); do
  run_ours "$r"
  run_embree "$r"
  run_cycles "$r"
done

# The image run for Embree (untimed): light dimmed 4x against 8-bit clipping.
pathtracer "${embree_args[@]}" --pointlight "${light[@]}" $((I / 4)) $((I / 4)) $((I / 4)) \
  -o "$out/embree.ppm" >"$out/embree-image.log" 2>&1 ||
  { cat "$out/embree-image.log" >&2; echo "render_bench.sh: pathtracer (image run) failed" >&2; exit 1; }

echo
echo "median over $rounds rounds (samples = ${W}x${H}x${SPP} = $samples):"
median() { # renderer column
  awk -v r="$1" -v c="$2" '$1 == r { print $c }' "$results" | sort -g |
    awk '{ v[NR] = $1 } END { if (NR % 2) printf "%.3f", v[(NR + 1) / 2]; else printf "%.3f", (v[NR / 2] + v[NR / 2 + 1]) / 2 }'
}
for rnd in ours embree cycles; do
  printf '  %-7s %7.3f Msamples/s  (render %7.3f s, process %7.3f s)\n' "$rnd" \
    "$(median "$rnd" 5)" "$(median "$rnd" 3)" "$(median "$rnd" 4)"
done
ratio() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.3f", a / b }'; }
echo "  ours/embree $(ratio "$(median ours 5)" "$(median embree 5)")   ours/cycles $(ratio "$(median ours 5)" "$(median cycles 5)")   (ratios of median Msamples/s)"

echo
echo "image agreement: mean (R+G+B)/3 on 32x32 patches, ratio +- its standard error"
echo "(embree: the 4x-dimmed image scaled back by 4; ours (noisy.R/G/B) and cycles: the last round's images)"
# converge's R,G,B are its denoised colour; the path tracer's own estimate,
# which is what the others produce, is noisy.R/G/B, read straight from the
# EXR converge wrote.
python3 "$here/compare_images.py" --image "embree=$out/embree.ppm" --scale embree=4 \
  --image "cycles=$out/cycles.exr" --image "ours=$out/ours.exr" --channels ours=noisy.R,noisy.G,noisy.B
