#!/usr/bin/env bash
# Runs the error estimator's full accuracy suite (release build): synthetic
# Gaussian noise and real renders against committed references. Not part
# of scripts/test.sh until the estimator meets the criteria (issue 4);
# scripts/test.sh runs its CI-sized form, suite accuracy-ci (issue 14).
set -uo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh test || exit 1
scripts/build.sh || exit 1
meson test -C build --print-errorlogs --suite estimator-accuracy
