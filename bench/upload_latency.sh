#!/usr/bin/env bash
# upload_latency.sh: how long the coordinator's HTTP API keeps answering
# while a scene upload is checked (the scene loaded by the renderer, on the
# upload thread): uploads the toy car (glTF, 100k triangles) and the
# Stanford bunny (OBJ) as tars to a fresh converged on loopback while a
# client GETs /api/jobs back to back, and prints each upload's time next to
# the GET latencies measured during it (and, first, with nothing else
# going on). Usage: bench/upload_latency.sh [BUILD_DIR] (default build).
set -euo pipefail
build=${1:-$(cd "$(dirname "$0")/../build" && pwd)}
scenes=$(cd "$(dirname "$0")/../scenes" && pwd)
work=$(mktemp -d)
trap 'kill $(jobs -p) 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$work"' EXIT
"$build/daemon/converged" --state "$work/state" --workers-listen 127.0.0.1:0 \
  --http 127.0.0.1:0 2>"$work/coord.log" &
for _ in $(seq 100); do grep -q 'http port' "$work/coord.log" && break; sleep 0.05; done
port=$(sed -n 's/.*(http port \([0-9]*\)).*/\1/p' "$work/coord.log" | head -1)
api=http://127.0.0.1:$port
token=$(cat "$work/state/token")
(cd "$scenes/toy-car/glTF" && tar --format=ustar -cf "$work/car.tar" -- *)
(cd "$scenes/stanford-bunny" && tar --format=ustar -cf "$work/bunny.tar" stanford-bunny.obj)

# GETs back to back until $work/stop exists; one latency (ms) a line.
poll() { # out
  while [ ! -e "$work/stop" ]; do
    curl -s -o /dev/null -w '%{time_total}\n' "$api/api/jobs" | awk '{print $1 * 1000}' >>"$1"
  done
}
summary() { # file
  sort -n "$1" | awk '{v[NR]=$1} END {if (NR == 0) {print "no GETs"; exit}
    printf "%d GETs, p50 %.1f ms, max %.1f ms", NR, v[int((NR + 1) / 2)], v[NR]}'
}
echo "load: $(cut -d' ' -f1-3 /proc/loadavg)"
rm -f "$work/stop"
poll "$work/idle.ms" &
sleep 2
touch "$work/stop"
wait $!
echo "idle:            $(summary "$work/idle.ms")"
for scene in car bunny; do
  rm -f "$work/stop"
  poll "$work/$scene.ms" &
  sleep 0.3
  t=$(curl -s -o "$work/$scene.json" -w '%{http_code} %{time_total}' -X POST \
    -H "Authorization: Bearer $token" -H 'Content-Type: application/x-tar' \
    --data-binary @"$work/$scene.tar" "$api/api/scenes")
  touch "$work/stop"
  wait $!
  tris=$(sed -n 's/.*"triangles":\([0-9]*\).*/\1/p' "$work/$scene.json")
  printf '%-6s upload: HTTP %s in %.2f s (%s triangles); meanwhile %s\n' "$scene" "${t% *}" \
    "${t#* }" "${tris:-?}" "$(summary "$work/$scene.ms")"
done
