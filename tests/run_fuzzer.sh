#!/usr/bin/env bash
# Runs a libFuzzer target for a bounded time on a copy of its kept corpus
# (the repository's corpus is never written by a test run), and fails on
# any finding. Usage: run_fuzzer.sh FUZZER CORPUS_DIR SECONDS
set -euo pipefail
fuzzer=$1 corpus=$2 seconds=$3
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/corpus" "$work/artifacts"
cp "$corpus"/* "$work/corpus/"
# The fuzzer's exit status, not the script's end: under set -e a finding
# (libFuzzer exits 77, which meson would count as a skip) must still reach
# the report below and fail the test.
status=0
"$fuzzer" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
  -artifact_prefix="$work/artifacts/" "$work/corpus" 2>&1 | tail -n 25 || status=$?
if [ "$status" -ne 0 ] || [ -n "$(ls -A "$work/artifacts")" ]; then
  echo "fuzzer finding (exit $status); reproducer(s):"
  for f in "$work/artifacts"/*; do [ -e "$f" ] && { echo "$f"; od -A d -t x1 "$f" | head -20; }; done
  exit 1
fi
echo "no findings in ${seconds} s"
