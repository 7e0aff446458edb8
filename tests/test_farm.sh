#!/usr/bin/env bash
# test_farm.sh: a real coordinator (converged --run-job) and real worker
# processes (converge-worker) on loopback. The same job rendered by 1 worker
# and by 3 gives byte-identical EXR files; a worker killed with SIGKILL in
# the middle of a job changes nothing either (its units are handed out
# again); a worker with the wrong secret is refused (and logged) while the
# coordinator goes on serving the others; garbage bytes and a truncated frame
# on the worker port close only that connection; a coordinator killed with
# SIGKILL mid-job resumes from its last pass checkpoint when started again,
# for a fixed sample count and for an error goal.
set -euo pipefail
build=${CV_BUILD_DIR:-$(cd "$(dirname "$0")/../build" && pwd)}
converged=$build/daemon/converged
worker=$build/worker/converge-worker
[ -x "$converged" ] && [ -x "$worker" ] || { echo "missing $converged or $worker"; exit 1; }
work=$(mktemp -d)
pids=()
victims=()
cleanup() {
  for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT
fail() { echo "FAIL: $*"; for f in "$work"/coord*.log; do echo "--- $f"; tail -n 20 "$f"; done; exit 1; }

job_args=(--run-job cornell-box --spp 256 --width 128 --height 96 --tile 16 --unit-spp 8
          --pass-spp 32 --seed 3 --heartbeat-ms 200 --lease-ms 1500)

# Starts converged for one job; sets port and cpid. $1: name, then extra args.
start_coordinator() {
  local name=$1; shift
  "$converged" --state "$work/state-$name" --workers-listen 127.0.0.1:0 "${job_args[@]}" \
    -o "$work/$name.exr" "$@" 2>"$work/coord-$name.log" &
  cpid=$!
  pids+=("$cpid")
  port=""
  for _ in $(seq 100); do
    port=$(sed -n 's/.*(port \([0-9]*\)).*/\1/p' "$work/coord-$name.log" | head -1)
    [ -n "$port" ] && break
    sleep 0.05
  done
  [ -n "$port" ] || fail "$name: the coordinator did not start"
}

# A free loopback port: a restarted coordinator listens where the
# (reconnecting) workers look for it.
free_port() {
  python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

# start_listening LOG ARGS...: converged with ARGS (a fixed --workers-listen
# among them), waiting until it listens; sets cpid.
start_listening() {
  local log=$1; shift
  "$converged" "$@" 2>"$log" &
  cpid=$!
  pids+=("$cpid")
  for _ in $(seq 100); do grep -q '(port' "$log" && break; sleep 0.05; done
}

start_worker() { # name, index, [secret file]
  local secret=${3:-$work/state-$1/worker-secret}
  "$worker" --coordinator "127.0.0.1:$port" --secret-file "$secret" --threads 1 \
    --cache "$work/cache-$1-$2" --name "w$2" --once 2>"$work/worker-$1-$2.log" &
  pids+=("$!")
  last_worker=$!
}

wait_coordinator() { # name
  local deadline=$((SECONDS + 120))
  while kill -0 "$cpid" 2>/dev/null; do
    [ $SECONDS -lt $deadline ] || fail "$1: the job did not finish in 120 s"
    sleep 0.1
  done
  wait "$cpid" || fail "$1: the coordinator exited with an error"
  [ -s "$work/$1.exr" ] || fail "$1: no output"
}

# --- one worker ---
start_coordinator one
start_worker one 1
wait_coordinator one
echo "one worker: $(grep 'done' "$work/coord-one.log" | tail -1)"

# --- three workers, plus a wrong secret and garbage on the port ---
start_coordinator three
printf 'wrong-secret-wrong-secret\n' >"$work/bad-secret"
chmod 600 "$work/bad-secret"
start_worker three 9 "$work/bad-secret"
bad=$last_worker
# Garbage, then a valid header announcing more than it sends.
exec 3<>"/dev/tcp/127.0.0.1/$port"
printf 'GET / HTTP/1.0\r\n\r\n' >&3
exec 3>&-
exec 3<>"/dev/tcp/127.0.0.1/$port"
printf 'CVRG\002\000\001\000\144\000\000\000\000\000\000\000abc' >&3
exec 3>&-
for i in 1 2 3; do start_worker three "$i"; done
wait_coordinator three
if wait "$bad"; then fail "the worker with the wrong secret did not fail"; fi
grep -q 'refused: wrong secret' "$work/coord-three.log" || fail "no log of the refused worker"
grep -q 'wrong secret' "$work/worker-three-9.log" || fail "the refused worker did not say why"
grep -q 'bad frame: not a converge frame' "$work/coord-three.log" || fail "garbage not reported"
echo "three workers: $(grep 'done' "$work/coord-three.log" | tail -1)"
cmp "$work/one.exr" "$work/three.exr" || fail "1 and 3 workers gave different files"

# --- workers killed mid-job, twice, at random points: their units go to
# the others ---
start_coordinator killed
for i in 1 2 3; do start_worker killed "$i"; victims+=("$last_worker"); done
for _ in $(seq 200); do
  grep -q 'connected' "$work/coord-killed.log" && break
  sleep 0.02
done
# The first dies a random moment after the first checkpoint, the second
# after the second: mid-job whatever the machine's speed. The job has 8
# passes, so a test process the machine starves for a few passes (load 8:
# 128 spp in 4 passes once ended before the second kill) still kills mid-job.
for v in 0 1; do
  for _ in $(seq 1000); do
    grep -q "pass $((v + 1)) ([0-9]* spp) checkpointed" "$work/coord-killed.log" && break
    sleep 0.01
  done
  sleep "0.0$((RANDOM % 10))"
  grep -q 'pass 8 (256 spp) checkpointed' "$work/coord-killed.log" && fail "the job ended before kill $v"
  kill -9 "${victims[$v]}" 2>/dev/null || true
done
wait_coordinator killed
cmp "$work/one.exr" "$work/killed.exr" || fail "a killed worker changed the result"
grep -q 'done: .* [1-9][0-9]* reassigned' "$work/coord-killed.log" || fail "no unit was handed out again"
echo "killed worker: $(grep 'done' "$work/coord-killed.log" | tail -1)"

# --- the coordinator killed mid-job and started again: it resumes from its
# last pass checkpoint, renders no completed pass again, and the file is the
# same. A fixed port, so the (reconnecting) worker finds the new process. ---
fixed=$(free_port)
restart_args=(--state "$work/state-restart" --workers-listen "127.0.0.1:$fixed" "${job_args[@]}"
              -o "$work/restart.exr")
start_listening "$work/coord-restart-1.log" "${restart_args[@]}"
"$worker" --coordinator "127.0.0.1:$fixed" --secret-file "$work/state-restart/worker-secret" \
  --threads 1 --cache "$work/cache-restart" --name wr 2>"$work/worker-restart.log" &
pids+=("$!")
for _ in $(seq 600); do grep -q 'pass 1 (32 spp) checkpointed' "$work/coord-restart-1.log" && break; sleep 0.01; done
kill -9 "$cpid"
wait "$cpid" 2>/dev/null || true
grep -q 'pass 8 (256 spp) checkpointed' "$work/coord-restart-1.log" && fail "the job finished before the kill"
"$converged" "${restart_args[@]}" 2>"$work/coord-restart-2.log" &
cpid=$!
pids+=("$cpid")
wait_coordinator restart
resumed=$(sed -n 's/.*resumed from its checkpoint at \([0-9]*\) spp.*/\1/p' "$work/coord-restart-2.log")
[ -n "$resumed" ] && [ "$resumed" -ge 32 ] || fail "the restarted coordinator did not resume"
first=$(sed -n 's/.*pass [0-9]* (\([0-9]*\) spp) checkpointed.*/\1/p' "$work/coord-restart-2.log" | head -1)
[ "$first" -gt "$resumed" ] || fail "a completed pass was rendered again"
cmp "$work/one.exr" "$work/restart.exr" || fail "the resumed job gave a different file"
echo "restarted coordinator: resumed at $resumed spp; $(grep 'done' "$work/coord-restart-2.log" | tail -1)"

# --- the same for a job to an error goal: killed after its first decision,
# in the middle of the next pass, and restarted, it makes the same decisions
# (from the stored passes) and gives the same file. ---
goal_args=(--run-job cornell-box --goal relmse=0.0005 --width 96 --height 64 --tile 16
           --unit-spp 8 --pass-spp 32 --seed 4 --heartbeat-ms 200 --lease-ms 1500)
fixed=$(free_port)
start_listening "$work/coord-goal-a.log" --state "$work/state-goal-a" \
  --workers-listen "127.0.0.1:$fixed" "${goal_args[@]}" -o "$work/goal-a.exr"
"$worker" --coordinator "127.0.0.1:$fixed" --secret-file "$work/state-goal-a/worker-secret" \
  --threads 2 --cache "$work/cache-goal" --name wg --once 2>"$work/worker-goal-a.log" &
pids+=("$!")
wait_coordinator goal-a
passes=$(grep -c 'spp, relMSE' "$work/coord-goal-a.log")
[ "$passes" -ge 2 ] || fail "the goal job decided only $passes time(s): not a test of resuming"
restart_args=(--state "$work/state-goal-b" --workers-listen "127.0.0.1:$fixed" "${goal_args[@]}"
              -o "$work/goal-b.exr")
start_listening "$work/coord-goal-b1.log" "${restart_args[@]}"
"$worker" --coordinator "127.0.0.1:$fixed" --secret-file "$work/state-goal-b/worker-secret" \
  --threads 2 --cache "$work/cache-goal" --name wg 2>"$work/worker-goal-b.log" &
pids+=("$!")
# Killed once the second pass has a checkpoint past the first decision.
for _ in $(seq 1000); do grep -q 'pass 3 (96 spp) checkpointed' "$work/coord-goal-b1.log" && break; sleep 0.01; done
kill -9 "$cpid"
wait "$cpid" 2>/dev/null || true
grep -q 'rendering on' "$work/coord-goal-b1.log" || fail "the goal job was killed before its first decision"
grep -q 'goal met\|sample cap' "$work/coord-goal-b1.log" && fail "the goal job finished before the kill"
"$converged" "${restart_args[@]}" 2>"$work/coord-goal-b2.log" &
cpid=$!
pids+=("$cpid")
wait_coordinator goal-b
grep -q 'resumed from its checkpoint at [0-9]* spp (1 passes analysed)' "$work/coord-goal-b2.log" ||
  fail "the restarted goal job did not resume after its first decision"
cmp "$work/goal-a.exr" "$work/goal-b.exr" || fail "the resumed goal job gave a different file"
echo "goal job: $(grep 'done' "$work/coord-goal-b2.log" | tail -1)"

# The files are real EXRs another tool reads.
if command -v exrheader >/dev/null; then exrheader "$work/one.exr" >/dev/null || fail "exrheader"; fi
echo "test_farm: all passed"
