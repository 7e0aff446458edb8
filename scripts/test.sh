#!/usr/bin/env bash
# Installs what the tests need, builds release and sanitizer builds, runs
# every test suite but estimator-accuracy in both (accuracy-ci, its CI-sized
# form, in the release build only) and the fuzzers for a bounded time, and
# ends with the line "N passed, N failed, N skipped".
set -uo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh test || { echo "0 passed, 1 failed"; exit 1; }
if ! scripts/build.sh --asan; then
  echo "build failed"
  echo "0 passed, 1 failed"
  exit 1
fi
status=0
# estimator-accuracy: the error estimator's full accuracy and stopping suites
# (issue 4's criteria, not all met yet; about 12 minutes), which
# scripts/test-estimator-accuracy.sh runs. Their CI-sized forms, suite
# accuracy-ci (issue 14: four scenes, fewer seeds, bounds that hold with
# margin), run here in the release build only, alone after the other
# suites: their renders take every core for 3-5 minutes, and beside
# the timing-bound tests (test_http_limits) they would slow both.
meson test -C build --print-errorlogs --num-processes 2 --no-suite estimator-accuracy \
  --no-suite accuracy-ci || status=1
meson test -C build --print-errorlogs --num-processes 1 --suite accuracy-ci \
  --logbase accuracy-ci || status=1
# The sanitizer build is slower: give its tests more time. Neither accuracy
# suite runs there (hundreds of renders; they would only report a skip).
meson test -C build-asan --print-errorlogs --num-processes 2 --timeout-multiplier 4 \
  --no-suite estimator-accuracy --no-suite accuracy-ci || status=1
# The fuzzers, about a minute each on a copy of their kept corpus.
meson test -C build-fuzz --print-errorlogs --no-rebuild --suite fuzz || status=1
python3 - build/meson-logs/testlog.json build/meson-logs/accuracy-ci.json \
  build-asan/meson-logs/testlog.json build-fuzz/meson-logs/testlog.json <<'PY'
import json, sys
counts = {"passed": 0, "failed": 0, "skipped": 0}
for path in sys.argv[1:]:
    with open(path) as f:
        for line in f:
            r = json.loads(line)
            res = r.get("result")
            if res in ("OK", "EXPECTEDFAIL"):
                counts["passed"] += 1
            elif res == "SKIP":
                counts["skipped"] += 1
                print(f"skipped: {r['name']} ({path.split('/')[0]})")
            else:
                counts["failed"] += 1
                print(f"failed: {r['name']} ({path.split('/')[0]}): {res}")
print(f"{counts['passed']} passed, {counts['failed']} failed, {counts['skipped']} skipped")
PY
[ $? -eq 0 ] || status=1
exit $status
