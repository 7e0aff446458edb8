#!/usr/bin/env bash
# Configures (once) and builds converge into build/ (release) and, with
# --asan, build-asan/ (address + undefined sanitizers) and build-fuzz/ (the
# libFuzzer targets only, clang with the same sanitizers). Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
configure() { # dir, meson options...
  local dir=$1; shift
  if [ ! -f "$dir/build.ninja" ]; then meson setup "$dir" "$@" >/dev/null; fi
}
configure build --buildtype=release
ninja -C build >/dev/null
if [ "${1:-}" = "--asan" ]; then
  configure build-asan --buildtype=debugoptimized -Db_sanitize=address,undefined -Db_lundef=false -Db_lto=false
  ninja -C build-asan >/dev/null
  CC=clang configure build-fuzz -Dfuzzers=true --buildtype=debugoptimized \
    -Db_sanitize=address,undefined -Db_lundef=false -Db_lto=false
  ninja -C build-fuzz fuzzers >/dev/null
fi
