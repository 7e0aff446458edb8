#!/usr/bin/env bash
# Re-renders the committed references of the accuracy tests
# (tests/data/references/<scene>.exr, see tests/reference_scenes.h) whose key
# no longer matches the renderer's sources, the scene files or the settings,
# and prints what it did. Commit the rewritten files; a test run with a stale
# reference renders its own into the build dir, slowly, every clean build.
#
# usage: scripts/update-references.sh [--force] [SCENE...]
#   --force   re-render even the references that are up to date
#   SCENE     only these (names as in tests/reference_scenes.c)
# environment: BUILD (a release build dir, default build/; configured if
# missing), CV_SCENES (default scenes/ of the project).
# All cores; about 5-10 minutes for the nine real scenes on 2 idle cores, and
# about 10 more for gap-room (16384 spp).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
build=${BUILD:-build}
if [ ! -f "$build/build.ninja" ]; then
  echo "configuring a release build in $build"
  meson setup "$build" --buildtype=release >/dev/null
fi
ninja -C "$build" tests/test_estimate_accuracy >/dev/null
export CV_TEST_DATA="$root/tests/data"
export CV_SCENES="${CV_SCENES:-$root/scenes}"
start=$(date +%s)
"$build/tests/test_estimate_accuracy" --update-references "$@"
echo "done in $(($(date +%s) - start)) s; tests/data/references/:"
ls -l tests/data/references/*.exr | awk '{printf "  %8d  %s\n", $5, $NF}'
if git rev-parse --git-dir >/dev/null 2>&1; then
  changes=$(git status --short -- tests/data/references)
  if [ -n "$changes" ]; then
    echo "changed (commit these):"
    echo "$changes" | sed 's/^/  /'
  else
    echo "no changes to commit"
  fi
fi
