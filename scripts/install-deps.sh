#!/usr/bin/env bash
# Installs the Debian packages converge builds, tests and benchmarks with.
# Idempotent and non-interactive: packages already present are skipped, so a
# second run costs one dpkg query.
set -euo pipefail

build_packages=(
  build-essential meson ninja-build pkg-config clang libclang-rt-14-dev
  libembree-dev libopenexr-dev libmicrohttpd-dev libjansson-dev
  libsqlite3-dev libpng-dev libjpeg-dev libsodium-dev
)
# External readers the tests check our EXR files with.
# pgrep (procps): test_hostile.sh finds a worker's renderer process.
test_packages=(openexr openimageio-tools curl procps)
# Reference renderers the benchmark races against.
bench_packages=(embree-tools blender bc)

wanted=("${build_packages[@]}")
case "${1:-build}" in
  build) ;;
  test) wanted+=("${test_packages[@]}") ;;
  bench) wanted+=("${test_packages[@]}" "${bench_packages[@]}") ;;
  *) echo "usage: $0 [build|test|bench]" >&2; exit 2 ;;
esac

missing=()
for pkg in "${wanted[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q 'install ok installed'; then
    missing+=("$pkg")
  fi
done
[ ${#missing[@]} -eq 0 ] && exit 0

sudo_cmd=()
[ "$(id -u)" -ne 0 ] && sudo_cmd=(sudo)
echo "installing: ${missing[*]}" >&2
"${sudo_cmd[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update -qq
"${sudo_cmd[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >&2
