#!/usr/bin/env bash
# test_hostile.sh: scenes that used to kill the renderer, and a renderer that
# dies anyway.
#
# 1. tests/data/hostile holds mutated copies of the project's scenes (see its
#    README): five of them aborted the renderer in Embree's ray.valid()
#    assertion before the loaders checked coordinates. Each must now be
#    refused by `converge render` with exit 1 and one line naming the
#    element, never a signal.
# 2. A renderer that crashes anyway (its process killed with SIGABRT mid
#    unit) costs the unit, not the worker: the worker stays up, reports the
#    unit failed with the signal, starts a new renderer process, and the job
#    ends byte-identical to a run without the crash.
# 3. Crashes of CV_FARM_CRASH_WORKERS (2) different workers on one job fail
#    the job with that reason instead of handing its units to the next
#    worker; the workers live on.
set -euo pipefail
build=${CV_BUILD_DIR:-$(cd "$(dirname "$0")/../build" && pwd)}
data=${CV_TEST_DATA:-$(cd "$(dirname "$0")/data" && pwd)}
cli=${CV_CONVERGE:-$build/cli/converge}
converged=$build/daemon/converged
worker=$build/worker/converge-worker
hostile=$data/hostile
work=$(mktemp -d)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT
fail() {
  echo "FAIL: $*"
  for f in "$work"/*.log; do [ -f "$f" ] && { echo "--- $f"; tail -n 15 "$f"; }; done
  exit 1
}

# --- 1: every hostile file refused, naming what is wrong ---
expect_refused() { # file, fragment of the message
  local file=$hostile/$1 rc=0
  [ -f "$file" ] || fail "test file not found: $file"
  "$cli" render "$file" --spp 1 --width 16 --height 16 --threads 1 -o "$work/out.exr" \
    >/dev/null 2>"$work/err.txt" || rc=$?
  [ "$rc" -eq 1 ] || fail "$1: exit $rc (want 1: a refused load, not a crash): $(cat "$work/err.txt")"
  [ "$(wc -l <"$work/err.txt")" -eq 1 ] || fail "$1: not one line: $(cat "$work/err.txt")"
  grep -q -- "$2" "$work/err.txt" || fail "$1: '$(cat "$work/err.txt")' does not say '$2'"
  [ -e "$work/out.exr" ] && fail "$1: an output was written"
  return 0
}
expect_refused vertex-2e18.glb 'meshes\[0\].primitives\[0\]: POSITION 2 is at .*beyond +-1e+12'
expect_refused vertex-5e26.glb 'POSITION 1 is at (5e+26'
expect_refused node-scale-1e19.glb 'meshes\[1\].primitives\[0\]: POSITION 0 .*after the node transform'
expect_refused camera-3e18.glb 'cameras\[0\]: its node places it at (3e+18'
expect_refused light-4e18.glb 'KHR_lights_punctual.lights\[0\]: its node places it'
expect_refused obj-vertex-2e18/CornellBox-Original.obj "mesh 0 (material 'floor'): vertex 0 at (2e+18"

# --- 2 and 3: real coordinator and workers ---
# Units of 64x64 pixels x 256 samples: most of a second each on one
# thread, so a unit is in the renderer when its process is killed.
job_args=(--run-job cornell-box --width 128 --height 128 --tile 64 --unit-spp 256
          --pass-spp 1024 --seed 5 --heartbeat-ms 200 --lease-ms 3000)

start_coordinator() { # name, spp
  "$converged" --state "$work/state-$1" --workers-listen 127.0.0.1:0 "${job_args[@]}" --spp "$2" \
    -o "$work/$1.exr" 2>"$work/coord-$1.log" &
  cpid=$!
  pids+=("$cpid")
  port=""
  for _ in $(seq 100); do
    port=$(sed -n 's/.*(port \([0-9]*\)).*/\1/p' "$work/coord-$1.log" | head -1)
    [ -n "$port" ] && break
    sleep 0.05
  done
  [ -n "$port" ] || fail "$1: the coordinator did not start"
}

start_worker() { # name, index
  "$worker" --coordinator "127.0.0.1:$port" --secret-file "$work/state-$1/worker-secret" \
    --threads 1 --cache "$work/cache-$1-$2" --name "w$2" --once 2>"$work/worker-$1-$2.log" &
  wpid=$!
  pids+=("$wpid")
}

# The worker's renderer process, once it is rendering a unit.
renderer_of() { # worker pid, worker log
  local child=""
  for _ in $(seq 200); do
    child=$(pgrep -P "$1" -f -- '--render-process' | head -1 || true)
    [ -n "$child" ] && grep -q 'loaded' "$2" && break
    sleep 0.05
  done
  [ -n "$child" ] || fail "no renderer process under worker $1"
  sleep 0.2 # into the unit
  echo "$child"
}

wait_exit() { # pid, seconds; sets status
  local deadline=$((SECONDS + $2))
  while kill -0 "$1" 2>/dev/null; do
    [ $SECONDS -lt $deadline ] || fail "process $1 still running after $2 s"
    sleep 0.1
  done
  status=0
  wait "$1" || status=$?
}

# The reference: the same job, nothing killed.
start_coordinator plain 512
start_worker plain 1
wait_exit "$cpid" 120
[ "$status" -eq 0 ] || fail "plain: the coordinator exited $status"

# 2: one worker, its renderer aborted mid-unit: same bytes, worker alive.
start_coordinator crash 512
start_worker crash 1
w1=$wpid
child=$(renderer_of "$w1" "$work/worker-crash-1.log")
kill -ABRT "$child"
for _ in $(seq 100); do grep -q 'renderer process died' "$work/worker-crash-1.log" && break; sleep 0.05; done
grep -q 'renderer process died rendering it (signal 6' "$work/worker-crash-1.log" ||
  fail "the worker did not report its renderer's death with the signal"
kill -0 "$w1" 2>/dev/null || fail "the worker died with its renderer"
wait_exit "$cpid" 120
[ "$status" -eq 0 ] || fail "crash: the coordinator exited $status after one renderer crash"
cmp -s "$work/plain.exr" "$work/crash.exr" || fail "a renderer crash changed the result"
grep -q 'renderer process started again' "$work/worker-crash-1.log" ||
  fail "the worker did not start a new renderer process"
wait_exit "$w1" 30
[ "$status" -lt 128 ] || fail "the worker was killed by a signal (status $status)"

# 3: two workers whose renderers both die on the job: it fails, naming it.
start_coordinator twice 4096
start_worker twice 1
w1=$wpid
start_worker twice 2
w2=$wpid
kill -ABRT "$(renderer_of "$w1" "$work/worker-twice-1.log")"
kill -ABRT "$(renderer_of "$w2" "$work/worker-twice-2.log")"
wait_exit "$cpid" 120
[ "$status" -ne 0 ] || fail "twice: the job did not fail"
grep -q 'crashed on units of this job on 2 workers' "$work/coord-twice.log" ||
  fail "twice: the coordinator did not give the reason"
[ -e "$work/twice.exr" ] && fail "twice: a failed job wrote a result"
for w in "$w1" "$w2"; do
  wait_exit "$w" 30
  [ "$status" -lt 128 ] || fail "a worker was killed by a signal (status $status)"
done
echo "test_hostile: all passed"
