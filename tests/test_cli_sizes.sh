#!/usr/bin/env bash
# test_cli_sizes.sh: images of degenerate shape through `converge render`,
# `denoise` and `estimate` with every denoiser: 1x1, 1x10000 and 10000x1
# (a denoiser window, a kd-tree split or a scale filter larger than the
# image in one direction) each finish with exit 0, finite pixels in every
# channel (oiiotool --stats) and a finite estimate in the JSON report. And
# the memory limit: a render holds about 1 KB a pixel at its peak (1 GB at
# 1024x1024, README), so 8192x8192 (67 GB) would be killed by the OOM
# killer; it is refused at once, exit 2, with the limit named and no file
# written, unless --max-pixels raises the limit; the daemon refuses such a
# job by its max_job_pixels.
set -u
converge=${CV_CONVERGE:?}
command -v oiiotool >/dev/null || { echo "FAIL: oiiotool not installed (openimageio-tools)"; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }
sanitizer_clean() { ! grep -qE 'AddressSanitizer|runtime error|LeakSanitizer' "$1"; }

# finite_exr FILE: no NaN or Inf in any channel.
finite_exr() {
  oiiotool --stats "$1" >"$tmp/stats" 2>&1 || return 1
  grep -E 'Stats (NanCount|InfCount):' "$tmp/stats" | grep -qE ' [1-9]' && return 1
  grep -q 'Stats NanCount:' "$tmp/stats"
}

# finite_report FILE: the JSON (a render's report or `estimate --json`)
# parses with no NaN/Infinity, its relmse and percentiles finite numbers.
finite_report() {
  python3 - "$1" <<'PY'
import json, math, sys
def refuse(c):
    raise ValueError(f"non-finite {c}")
r = json.load(open(sys.argv[1]), parse_constant=refuse)
e = r.get("estimate", r)  # `estimate --json` prints the estimate alone
values = [e["relmse"], e["relmse_se"]] + [v["value"] for v in e["percentiles"].values()]
assert len(values) >= 5 and all(math.isfinite(v) for v in values), e
PY
}

denoisers=$("$converge" denoise --help | sed -n 's/^denoisers: *//p')
[ -n "$denoisers" ] || { echo "FAIL: \`converge denoise --help\` lists no denoisers"; exit 1; }

# One render a size (with the default denoiser), then denoise and estimate
# with every denoiser.
for size in 1x1 1x10000 10000x1; do
  w=${size%x*} h=${size#*x}
  out="$tmp/r-$size.exr"
  if ! "$converge" render --width "$w" --height "$h" --spp 16 --threads 2 -q -o "$out" \
    2>"$tmp/err"; then
    fail "render $size: $(head -c 300 "$tmp/err")"
    continue
  fi
  sanitizer_clean "$tmp/err" || fail "render $size: sanitizer report"
  finite_exr "$out" || fail "render $size: non-finite pixels: $(grep -E 'Nan|Inf' "$tmp/stats")"
  finite_report "${out%.exr}.json" || fail "render $size: report"
  for d in $denoisers; do
    "$converge" denoise "$out" -o "$tmp/d-$size-$d.exr" --denoiser "$d" 2>"$tmp/err" ||
      fail "denoise $size ($d): $(head -c 300 "$tmp/err")"
    finite_exr "$tmp/d-$size-$d.exr" || fail "denoise $size ($d): non-finite pixels"
    "$converge" estimate "$out" --json --denoiser "$d" >"$tmp/e.json" 2>"$tmp/err" ||
      fail "estimate $size ($d): $(head -c 300 "$tmp/err")"
    sanitizer_clean "$tmp/err" || fail "estimate $size ($d): sanitizer report"
    finite_report "$tmp/e.json" || fail "estimate $size ($d): report"
  done
done

# 8192x8192: refused before the scene loads (well within a second), the
# limit named; nothing written.
start=$(date +%s)
if "$converge" render --width 8192 --height 8192 --spp 1 -o "$tmp/big.exr" 2>"$tmp/err"; then
  fail "an 8192x8192 render ran"
else
  [ $? -eq 2 ] || fail "8192x8192: exit code not 2"
fi
grep -q '8192x8192 image is 67108864 pixels, over the limit of 16777216 (--max-pixels' "$tmp/err" ||
  fail "8192x8192: no clear refusal: $(head -c 300 "$tmp/err")"
[ $(($(date +%s) - start)) -le 5 ] || fail "8192x8192: the refusal took over 5 s"
[ -e "$tmp/big.exr" ] && fail "8192x8192: an output file was written"
# A configured limit is kept both ways: below it refused, at it taken.
"$converge" render --width 40 --height 25 --spp 1 --max-pixels 999 -q -o "$tmp/l.exr" 2>"$tmp/err" &&
  fail "1000 pixels over --max-pixels 999 ran"
grep -q 'over the limit of 999' "$tmp/err" || fail "--max-pixels 999: $(head -c 300 "$tmp/err")"
"$converge" render --width 40 --height 25 --spp 1 --max-pixels 1000 -q -o "$tmp/l.exr" 2>"$tmp/err" ||
  fail "1000 pixels at --max-pixels 1000 refused: $(head -c 300 "$tmp/err")"
# The daemon: an 8192x8192 job is over its default max_job_pixels (16
# Mpixel, CONFIG.md) and refused before anything is allocated (test_http
# checks the HTTP 422 of the same limit).
build=${CV_BUILD_DIR:?}
if "$build/daemon/converged" --state "$tmp/state" --workers-listen 127.0.0.1:0 --run-job cornell-box \
  --spp 1 --width 8192 --height 8192 -o "$tmp/job.exr" 2>"$tmp/err"; then
  fail "converged --run-job of an 8192x8192 frame ran"
fi
grep -q '8192x8192 frame is 67108864 pixels.*max_job_pixels' "$tmp/err" ||
  fail "converged 8192x8192: $(head -c 300 "$tmp/err")"

if [ $failures -ne 0 ]; then
  echo "$failures failure(s)"
  exit 1
fi
echo "test_cli_sizes: all passed"
