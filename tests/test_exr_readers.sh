#!/bin/sh
# test_exr_readers.sh: the users' own EXR readers must read converge's files.
# exrheader (OpenEXR) and oiiotool (OpenImageIO) check, first, a fixture of
# known values in the renderer's channel layout (tests/exr_fixture.c: exact
# min/max/average per channel), then a real `converge render` of the built-in
# Cornell box (channels, types, compression, data window, no NaN/Inf, R > 0).
set -u

fail() {
  echo "FAIL: $*" >&2
  exit 1
}
skip() {
  echo "SKIP: $*" >&2
  exit 77
}

command -v exrheader >/dev/null 2>&1 || skip "exrheader not installed (Debian package openexr)"
command -v oiiotool >/dev/null 2>&1 || skip "oiiotool not installed (Debian package openimageio-tools)"

tmp=$(mktemp -d "${TMPDIR:-/tmp}/cv_exr_readers.XXXXXX") || fail "mktemp"
trap 'rm -rf "$tmp"' EXIT

# The renderer's channels (image/film_image.c, cv_image_from_film).
CHANNELS="R G B variance.R variance.G variance.B albedo.R albedo.G albedo.B normal.X normal.Y normal.Z depth.Z
albedoVariance.R albedoVariance.G albedoVariance.B normalVariance.X normalVariance.Y normalVariance.Z
depthVariance.Z spp.Y"
NCHANNELS=$(echo $CHANNELS | wc -w)

# check_header FILE XMAX YMAX: exrheader lists every channel as 32-bit float,
# ZIP compression and the data window (0 0) - (XMAX YMAX).
check_header() {
  hdr=$(exrheader "$1" 2>&1) || fail "exrheader cannot read $1: $hdr"
  for ch in $CHANNELS; do
    echo "$hdr" | grep -Eq "^ +$(echo "$ch" | sed 's/\./\\./g'), 32-bit floating-point," ||
      fail "exrheader: channel $ch is missing or not 32-bit float in $1:
$hdr"
  done
  n=$(echo "$hdr" | grep -Ec "^ +[^ ]+, [^,]+, sampling")
  [ "$n" -eq "$NCHANNELS" ] || fail "exrheader: $n channels in $1, want $NCHANNELS"
  echo "$hdr" | grep -q "^compression (type compression): zip, multi-scanline blocks" ||
    fail "exrheader: compression is not ZIP in $1"
  echo "$hdr" | grep -q "^dataWindow (type box2i): (0 0) - ($2 $3)" ||
    fail "exrheader: data window is not (0 0) - ($2 $3) in $1"
}

# stats FILE: one line per channel, "name min max avg nan inf", from
# oiiotool --stats (columns in oiiotool's own channel order, named by --info).
stats() {
  st=$(oiiotool --info -v --stats "$1" 2>&1) || fail "oiiotool --stats failed on $1: $st"
  { echo "$st" | sed -n 's/^ *channel list: //p' | tr -d ','; echo "$st"; } | awk '
    NR == 1 { n = split($0, name, " "); next }
    /Stats Min:/ { for (i = 1; i <= n; i++) mn[i] = $(i + 2) }
    /Stats Max:/ { for (i = 1; i <= n; i++) mx[i] = $(i + 2) }
    /Stats Avg:/ { for (i = 1; i <= n; i++) av[i] = $(i + 2) }
    /Stats NanCount:/ { for (i = 1; i <= n; i++) nan[i] = $(i + 2) }
    /Stats InfCount:/ { for (i = 1; i <= n; i++) inf[i] = $(i + 2) }
    END { for (i = 1; i <= n; i++) print name[i], mn[i], mx[i], av[i], nan[i], inf[i] }'
}

# --- 1. The fixture: exact values -------------------------------------------
fixture=${CV_EXR_FIXTURE:-./exr_fixture}
[ -x "$fixture" ] || fail "no fixture writer at $fixture (set CV_EXR_FIXTURE)"
"$fixture" "$tmp/fixture.exr" || fail "exr_fixture could not write $tmp/fixture.exr"
check_header "$tmp/fixture.exr" 3 1

# name min max avg, as tests/exr_fixture.c documents.
expected="R 0 1.75 0.875
G 0.125 1 0.5625
B 0.5 1 0.75
variance.R 0 0.4375 0.21875
variance.G 0 0.21875 0.109375
variance.B 1 1 1
albedo.R 0 0.875 0.4375
albedo.G 0.5 0.5 0.5
albedo.B 0.25 0.25 0.25
normal.X 0 1 0.5
normal.Y 0 0 0
normal.Z -1 0 -0.5
depth.Z 1 8 4.5
albedoVariance.R 0 1.75 0.875
albedoVariance.G 0 0 0
albedoVariance.B 0.5 0.5 0.5
normalVariance.X 0.125 0.125 0.125
normalVariance.Y 0 0 0
normalVariance.Z 0 0.0625 0.03125
depthVariance.Z 0 3.5 1.75
spp.Y 2 9 5.5"
got=$(stats "$tmp/fixture.exr")
[ "$(echo "$got" | wc -l)" -eq "$NCHANNELS" ] ||
  fail "oiiotool sees $(echo "$got" | wc -l) channels in the fixture, want $NCHANNELS:
$got"
echo "$expected" | while read -r name emin emax eavg; do
  line=$(echo "$got" | awk -v n="$name" '$1 == n')
  [ -n "$line" ] || fail "oiiotool: fixture has no channel $name"
  echo "$line" | awk -v a="$emin" -v b="$emax" -v c="$eavg" \
    '{ exit !($2 == a && $3 == b && $4 == c && $5 == 0 && $6 == 0) }' ||
    fail "oiiotool: fixture $name is (min max avg nan inf) $line, want $emin $emax $eavg 0 0"
done || exit 1
echo "fixture: exrheader and oiiotool agree with the known values"

# --- 2. A real render --------------------------------------------------------
# A render adds the noisy colour and the error map to the channels above.
CHANNELS="$CHANNELS noisy.R noisy.G noisy.B error.Y"
NCHANNELS=$(echo $CHANNELS | wc -w)
[ -n "${CV_CONVERGE:-}" ] && [ -x "$CV_CONVERGE" ] ||
  fail "no converge CLI at '${CV_CONVERGE:-}'"
out=$("$CV_CONVERGE" render --spp 4 --width 32 --height 24 -o "$tmp/x.exr" 2>&1)
rc=$?
[ $rc -eq 0 ] || fail "converge render exited $rc: $out"
[ -s "$tmp/x.exr" ] || fail "converge render wrote no $tmp/x.exr"
check_header "$tmp/x.exr" 31 23
got=$(stats "$tmp/x.exr")
[ "$(echo "$got" | wc -l)" -eq "$NCHANNELS" ] ||
  fail "oiiotool sees $(echo "$got" | wc -l) channels in the render, want $NCHANNELS"
echo "$got" | awk '$5 != 0 || $6 != 0 { print; bad = 1 } END { exit bad }' ||
  fail "oiiotool: NaN or Inf in the render:
$got"
echo "$got" | awk '$1 == "R" { found = 1; if (!($4 > 0)) exit 1 } END { exit !found }' ||
  fail "oiiotool: the render's R average is not positive:
$got"
echo "render: exrheader and oiiotool read converge's EXR"
exit 0
