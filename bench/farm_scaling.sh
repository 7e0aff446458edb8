#!/usr/bin/env bash
# farm_scaling.sh: the same job on 1 and on 2 real converge-worker processes
# (one render thread each) against one converged on loopback; prints the
# wall time of each, their ratio, and checks the two EXR files are
# byte-identical. Usage: bench/farm_scaling.sh [BUILD_DIR] (default build).
set -euo pipefail
build=${1:-$(cd "$(dirname "$0")/../build" && pwd)}
work=$(mktemp -d)
trap 'kill -9 $(jobs -p) 2>/dev/null || true; rm -rf "$work"' EXIT
args=(--run-job cornell-box --spp 256 --width 320 --height 240 --tile 32 --unit-spp 16
      --pass-spp 64 --seed 5)
run() { # workers
  local n=$1 state=$work/state-$1
  local t0; t0=$(date +%s.%N)
  "$build/daemon/converged" --state "$state" --workers-listen 127.0.0.1:0 "${args[@]}" \
    -o "$work/$n.exr" 2>"$work/coord-$n.log" &
  local cpid=$! port=""
  for _ in $(seq 100); do
    port=$(sed -n 's/.*(port \([0-9]*\)).*/\1/p' "$work/coord-$n.log" | head -1)
    [ -n "$port" ] && break
    sleep 0.05
  done
  for i in $(seq "$n"); do
    "$build/worker/converge-worker" --coordinator "127.0.0.1:$port" --secret-file \
      "$state/worker-secret" --threads 1 --cache "$work/cache-$n-$i" --once 2>/dev/null &
  done
  wait "$cpid"
  local t1; t1=$(date +%s.%N)
  echo "$t1 - $t0" | bc
}
echo "job: cornell-box 320x240, 256 spp (19.7 Msamples), 32x32 tiles, 16 spp a unit"
echo "load: $(cut -d' ' -f1-3 /proc/loadavg)"
t1=$(run 1)
t2=$(run 2)
printf '1 worker:  %6.2f s\n2 workers: %6.2f s\nspeed-up:  %6.2fx (2 cores on this machine)\n' \
  "$t1" "$t2" "$(echo "$t1 / $t2" | bc -l)"
cmp "$work/1.exr" "$work/2.exr" && echo "the two EXR files are byte-identical"
