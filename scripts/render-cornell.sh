#!/usr/bin/env bash
# The main job, from a fresh Debian 12 machine: install what converge needs,
# build it, and render the built-in Cornell box to an error goal (cornell-box.exr
# and its report cornell-box.json).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh build
scripts/build.sh
build/cli/converge render cornell-box --goal relmse=0.0002 --spp 4096 --width 512 --height 512 \
  -o cornell-box.exr "$@"
