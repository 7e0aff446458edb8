#!/usr/bin/env bash
# test_cli_denoise.sh: `converge denoise` end to end, for every denoiser
# `converge denoise --help` lists: a tiny render denoised, the output holds
# every input channel unchanged (but error.Y, which described the render's
# own denoised colour), noisy.R/G/B = the input's noisy colour (a render
# writes it to noisy.*), R,G,B the denoised colour (finite, not the noisy
# input), the converge:denoiser attribute;
# denoising the output again starts from noisy.*; thread counts agree to
# the bit. Then bad input and bad usage: exit 1 / 2 with a message naming
# the culprit, no crash, no output file left behind. Reads files with
# OpenImageIO's oiiotool and OpenEXR's exrheader.
set -u
converge=${CV_CONVERGE:?}
for tool in oiiotool exrheader; do
  command -v $tool >/dev/null || { echo "FAIL: $tool not installed (openimageio-tools, openexr)"; exit 1; }
done
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }
sanitizer_clean() { ! grep -qE 'AddressSanitizer|runtime error|LeakSanitizer' "$1"; }

# same A CHANS_A B CHANS_B: the listed channels of A and B are bit-identical.
same() {
  oiiotool "$1" --ch "$2" "$3" --ch "$4" --chnames "$2" --fail 0 --diff >"$tmp/diff" 2>&1
}

# channels FILE: the channel names, one per line, sorted.
channels() {
  exrheader "$1" | awk '/^channels/ {on = 1; next} on && /^    / {sub(/^ +/, ""); sub(/,.*/, ""); print; next} {on = 0}' | sort
}

"$converge" render --spp 8 --width 32 --height 24 -q -o "$tmp/x.exr" 2>"$tmp/err" ||
  { echo "FAIL: the input render failed: $(head -c 300 "$tmp/err")"; exit 1; }
input_channels=$(channels "$tmp/x.exr")
echo "$input_channels" | grep -qx noisy.R || fail "the render has no noisy.R/G/B"
expected_channels=$(echo "$input_channels" | grep -vx error.Y)
others=$(echo "$input_channels" | grep -vxE 'R|G|B|noisy\.[RGB]|error\.Y' | paste -sd, -)
noisy=noisy.R,noisy.G,noisy.B
[ -n "$others" ] || fail "the render has no channels besides R,G,B"

denoisers=$("$converge" denoise --help | sed -n 's/^denoisers: *//p')
[ -n "$denoisers" ] || { echo "FAIL: \`converge denoise --help\` lists no denoisers"; exit 1; }
echo "denoisers: $denoisers"

for d in $denoisers; do
  out="$tmp/$d.exr"
  if ! "$converge" denoise "$tmp/x.exr" -o "$out" --denoiser "$d" -q 2>"$tmp/err"; then
    fail "[$d] denoise exited non-zero: $(head -c 300 "$tmp/err")"
    continue
  fi
  sanitizer_clean "$tmp/err" || fail "[$d] sanitizer report: $(head -c 300 "$tmp/err")"
  got=$(channels "$out")
  [ "$got" = "$expected_channels" ] ||
    fail "[$d] output channels are [$(echo $got)], expected [$(echo $expected_channels)]"
  exrheader "$out" | grep -qF "converge:denoiser (type string): \"$d\"" ||
    fail "[$d] no converge:denoiser = \"$d\" attribute"
  exrheader "$out" | grep -qF 'converge:scene (type string): "cornell-box"' ||
    fail "[$d] the input's converge:scene attribute was dropped"
  same "$tmp/x.exr" $noisy "$out" $noisy ||
    fail "[$d] noisy.R/G/B differ from the input's: $(tail -n 4 "$tmp/diff")"
  same "$tmp/x.exr" "$others" "$out" "$others" ||
    fail "[$d] channels $others changed: $(tail -n 4 "$tmp/diff")"
  same "$tmp/x.exr" $noisy "$out" R,G,B && fail "[$d] R,G,B are the noisy input unchanged"
  stats=$(oiiotool "$out" --ch R,G,B --printstats 2>&1)
  echo "$stats" | grep -qE 'FiniteCount: 768 768 768' ||
    fail "[$d] R,G,B are not all finite: $(echo "$stats" | grep -E 'NanCount|InfCount')"

  # Denoising the output again starts from noisy.*: same noisy, same result.
  if "$converge" denoise "$out" -o "$tmp/$d-again.exr" --denoiser "$d" -q 2>"$tmp/err"; then
    same "$tmp/x.exr" $noisy "$tmp/$d-again.exr" $noisy ||
      fail "[$d] denoising a denoised file lost the noisy colour"
    same "$out" R,G,B "$tmp/$d-again.exr" R,G,B ||
      fail "[$d] denoising a denoised file did not start from noisy.*: $(tail -n 4 "$tmp/diff")"
  else
    fail "[$d] denoising its own output failed: $(head -c 300 "$tmp/err")"
  fi
  # One thread and three threads: the same bits.
  if "$converge" denoise "$tmp/x.exr" -o "$tmp/$d-t1.exr" --denoiser "$d" --threads 1 -q 2>"$tmp/err" &&
    "$converge" denoise "$tmp/x.exr" -o "$tmp/$d-t3.exr" --denoiser "$d" --threads 3 -q 2>>"$tmp/err"; then
    same "$tmp/$d-t1.exr" R,G,B "$tmp/$d-t3.exr" R,G,B ||
      fail "[$d] --threads 1 and --threads 3 differ: $(tail -n 4 "$tmp/diff")"
  else
    fail "[$d] denoise with --threads failed: $(head -c 300 "$tmp/err")"
  fi
done

# The default denoiser is the first listed, and the summary line says so.
first=${denoisers%% *}
if "$converge" denoise "$tmp/x.exr" -o "$tmp/default.exr" 2>"$tmp/err"; then
  exrheader "$tmp/default.exr" | grep -qF "converge:denoiser (type string): \"$first\"" ||
    fail "the default denoiser is not '$first'"
  grep -qF "with $first" "$tmp/err" || fail "no summary line naming '$first': $(head -c 300 "$tmp/err")"
else
  fail "denoise with the default denoiser failed: $(head -c 300 "$tmp/err")"
fi

# expect_error CODE NEEDLE ARGS...: exit status CODE, stderr mentions NEEDLE,
# no sanitizer report, no output file.
expect_error() {
  local code=$1 needle=$2; shift 2
  rm -f "$tmp/bad.exr"
  "$converge" denoise "$@" >"$tmp/out" 2>"$tmp/err"
  local rc=$?
  if [ $rc -ne "$code" ]; then fail "denoise $* exited $rc, expected $code: $(head -c 300 "$tmp/err")"; return; fi
  grep -qF -- "$needle" "$tmp/err" || fail "denoise $*: stderr does not mention '$needle': $(head -c 300 "$tmp/err")"
  sanitizer_clean "$tmp/err" || fail "denoise $*: sanitizer report"
  [ ! -e "$tmp/bad.exr" ] || fail "denoise $*: left an output file"
}

# Bad input: exit 1, the message names the file and what is missing.
expect_error 1 "$tmp/no-such.exr" "$tmp/no-such.exr" -o "$tmp/bad.exr"
oiiotool "$tmp/x.exr" --ch R,G,B,variance.R,variance.G,variance.B,normal.X,normal.Y,normal.Z,depth.Z \
  -o "$tmp/no-albedo.exr"
expect_error 1 "albedo.R" "$tmp/no-albedo.exr" -o "$tmp/bad.exr"
expect_error 1 "no-albedo.exr" "$tmp/no-albedo.exr" -o "$tmp/bad.exr"
oiiotool "$tmp/x.exr" --ch R,G,B,variance.R,variance.G,variance.B,albedo.R,albedo.G,albedo.B,normal.X,normal.Y,normal.Z \
  -o "$tmp/no-depth.exr"
expect_error 1 "depth.Z" "$tmp/no-depth.exr" -o "$tmp/bad.exr"
# noisy.R alone (no noisy.G/B): neither colour can be trusted.
oiiotool "$tmp/x.exr" --ch R,G,B,R,variance.R,variance.G,variance.B,albedo.R,albedo.G,albedo.B,normal.X,normal.Y,normal.Z,depth.Z \
  --chnames R,G,B,noisy.R -o "$tmp/half-noisy.exr"
expect_error 1 "noisy.G" "$tmp/half-noisy.exr" -o "$tmp/bad.exr"
echo "not an EXR" >"$tmp/text.exr"
expect_error 1 "text.exr" "$tmp/text.exr" -o "$tmp/bad.exr"
expect_error 1 "$tmp/missing-dir/y.exr" "$tmp/x.exr" -o "$tmp/missing-dir/y.exr"

# Bad usage: exit 2.
expect_error 2 "no-such-denoiser" "$tmp/x.exr" -o "$tmp/bad.exr" --denoiser no-such-denoiser
expect_error 2 "--param" "$tmp/x.exr" -o "$tmp/bad.exr" --param strength
expect_error 2 "--param" "$tmp/x.exr" -o "$tmp/bad.exr" --param =1
expect_error 2 "no-such-param" "$tmp/x.exr" -o "$tmp/bad.exr" --param no-such-param=1
expect_error 2 "abc" "$tmp/x.exr" -o "$tmp/bad.exr" --param "${first}x=abc"
expect_error 2 "1e999" "$tmp/x.exr" -o "$tmp/bad.exr" --param "a=1e999"
expect_error 2 "--threads" "$tmp/x.exr" -o "$tmp/bad.exr" --threads -1
expect_error 2 "--threads" "$tmp/x.exr" -o "$tmp/bad.exr" --threads 2x
expect_error 2 "-o" "$tmp/x.exr"
expect_error 2 "input" -o "$tmp/bad.exr"
expect_error 2 "unexpected argument" "$tmp/x.exr" "$tmp/x.exr" -o "$tmp/bad.exr"
expect_error 2 "unknown" "$tmp/x.exr" -o "$tmp/bad.exr" --frobnicate

echo "checked denoisers: $denoisers; $failures failures"
[ $failures -eq 0 ]
