#!/usr/bin/env bash
# daemon_memory.sh: the coordinator's resident memory (VmRSS) after each of
# five jobs run one after another (Cornell box, 512x512, 16 spp, one worker
# with two render threads), to show that an ended job leaves its frames
# behind: each job's merged frame, film and analysis are about 230 MB at
# this size. Usage: bench/daemon_memory.sh [BUILD_DIR] (default build).
set -euo pipefail
build=${1:-$(cd "$(dirname "$0")/../build" && pwd)}
work=$(mktemp -d)
trap 'kill $(jobs -p) 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$work"' EXIT
"$build/daemon/converged" --state "$work/state" --workers-listen 127.0.0.1:0 \
  --http 127.0.0.1:0 2>"$work/coord.log" &
cpid=$!
for _ in $(seq 100); do grep -q 'http port' "$work/coord.log" && break; sleep 0.05; done
wport=$(sed -n 's/.*(port \([0-9]*\)).*/\1/p' "$work/coord.log" | head -1)
hport=$(sed -n 's/.*(http port \([0-9]*\)).*/\1/p' "$work/coord.log" | head -1)
api=http://127.0.0.1:$hport
"$build/worker/converge-worker" --coordinator "127.0.0.1:$wport" --secret-file \
  "$work/state/worker-secret" --threads 2 --cache "$work/cache" 2>/dev/null &
token=$(cat "$work/state/token")
rss() { awk '/VmRSS/ {printf "%.0f MB", $2 / 1024}' "/proc/$cpid/status"; }
echo "load: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "started:     $(rss)"
for seed in 1 2 3 4 5; do
  id=$(curl -s -X POST -H "Authorization: Bearer $token" -H 'Content-Type: application/json' \
    --data "{\"scene\":\"cornell-box\",\"spp\":16,\"width\":512,\"height\":512,\"seed\":$seed}" \
    "$api/api/jobs" | sed -n 's/^{"id":\([0-9]*\).*/\1/p')
  for _ in $(seq 1200); do
    curl -s "$api/api/jobs/$id" | grep -q '"state":"done"' && break
    sleep 0.1
  done
  curl -s "$api/api/jobs/$id" | grep -q '"state":"done"' || { echo "job $id did not finish"; exit 1; }
  echo "after job $id: $(rss)"
done
