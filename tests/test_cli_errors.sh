#!/usr/bin/env bash
# test_cli_errors.sh: `converge render` on every invalid scene in tests/data
# and on bad usage: a one-line message on stderr that names the input, a
# non-zero exit (1 for bad input, 2 for bad usage), never a crash or a
# sanitizer report, and no output file left behind.
set -u
converge=${CV_CONVERGE:?}
data=${CV_TEST_DATA:?}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }

# expect_error CODE NEEDLE ARGS...: exit status CODE, stderr mentions NEEDLE.
expect_error() {
  local code=$1 needle=$2; shift 2
  "$converge" render "$@" >"$tmp/out" 2>"$tmp/err"
  local rc=$?
  if [ $rc -ne "$code" ]; then fail "render $* exited $rc, expected $code: $(head -c 300 "$tmp/err")"; return; fi
  if ! grep -qF -- "$needle" "$tmp/err"; then fail "render $*: stderr does not mention '$needle': $(head -c 300 "$tmp/err")"; fi
  if grep -qE 'AddressSanitizer|runtime error|LeakSanitizer' "$tmp/err"; then fail "render $*: sanitizer report"; fi
  if [ -e "$tmp/x.exr" ]; then fail "render $*: left an output file"; rm -f "$tmp/x.exr"; fi
}

count=0
for f in "$data"/obj/invalid/*.obj "$data"/gltf/invalid/*.gltf "$data"/gltf/invalid/*.glb; do
  # The message names the file at fault: the scene, or its .mtl/.ecs/.bin of the same stem.
  stem=$(basename "$f"); stem=${stem%.*}
  expect_error 1 "$stem" "$f" --spp 1 --width 8 --height 8 -o "$tmp/x.exr"
  count=$((count + 1))
done
expect_error 1 "no-such-scene.obj" "$tmp/no-such-scene.obj" --spp 1 -o "$tmp/x.exr"
expect_error 1 "built-in" no-such-builtin --spp 1 -o "$tmp/x.exr"
expect_error 1 "unknown scene type" "$data/textures/invalid/garbage.jpg" --spp 1 -o "$tmp/x.exr"

# Bad usage.
expect_error 2 "--spp" --spp 0 -o "$tmp/x.exr"
expect_error 2 "--spp" --spp -5 -o "$tmp/x.exr"
expect_error 2 "--spp" --spp 99999999999 -o "$tmp/x.exr"
expect_error 2 "--width" --spp 1 --width 0 -o "$tmp/x.exr"
expect_error 2 "--height" --spp 1 --height 1e9 -o "$tmp/x.exr"
expect_error 2 "--camera-pos" --spp 1 --camera-pos 1,2 -o "$tmp/x.exr"
expect_error 2 "--fov" --spp 1 --fov 180 -o "$tmp/x.exr"
expect_error 2 "-o" --spp 1
expect_error 2 "unknown" --spp 1 --frobnicate -o "$tmp/x.exr"
expect_error 2 "degenerate camera" --spp 1 --camera-pos 0,0,0 --camera-target 0,0,0 -o "$tmp/x.exr"
expect_error 1 "$tmp/missing-dir/x.exr" --spp 1 --width 4 --height 4 -o "$tmp/missing-dir/x.exr"

# And a good render still works after all that.
if ! "$converge" render --spp 2 --width 8 --height 8 -q -o "$tmp/ok.exr" || [ ! -s "$tmp/ok.exr" ]; then
  fail "a valid render failed"
fi
echo "checked $count invalid scene files; $failures failures"
[ $failures -eq 0 ]
