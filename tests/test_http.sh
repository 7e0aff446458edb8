#!/usr/bin/env bash
# test_http.sh: the coordinator's HTTP API (HTTP_API.md) on loopback, with a
# real converged, a real worker and curl: jobs and workers as JSON, the
# Prometheus metrics, cancelling a job (Bearer token required), and bad
# requests answered with the right 4xx and a JSON message while the daemon
# goes on serving.
set -euo pipefail
build=${CV_BUILD_DIR:-$(cd "$(dirname "$0")/../build" && pwd)}
work=$(mktemp -d)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT
fail() { echo "FAIL: $*"; tail -n 20 "$work"/*.log; exit 1; }

"$build/daemon/converged" --state "$work/state" --workers-listen 127.0.0.1:0 --http 127.0.0.1:0 \
  --run-job cornell-box --spp 1000000 --width 64 --height 64 --tile 16 --unit-spp 4 \
  --pass-spp 64 -o "$work/out.exr" 2>"$work/coord.log" &
cpid=$!
pids+=("$cpid")
for _ in $(seq 100); do
  grep -q 'http port' "$work/coord.log" && break
  sleep 0.05
done
wport=$(sed -n 's/.*(port \([0-9]*\)).*/\1/p' "$work/coord.log" | head -1)
hport=$(sed -n 's/.*(http port \([0-9]*\)).*/\1/p' "$work/coord.log" | head -1)
[ -n "$wport" ] && [ -n "$hport" ] || fail "the coordinator did not start"
api=http://127.0.0.1:$hport
"$build/worker/converge-worker" --coordinator "127.0.0.1:$wport" --secret-file \
  "$work/state/worker-secret" --threads 1 --cache "$work/cache" --name http-test --once \
  2>"$work/worker.log" &
pids+=("$!")

# request METHOD PATH EXPECTED_CODE [curl args...]: prints the body.
request() {
  local method=$1 path=$2 expect=$3
  shift 3
  local code
  code=$(curl -s -o "$work/body" -w '%{http_code}' -X "$method" "$@" "$api$path") || true
  [ "$code" = "$expect" ] || fail "$method $path: HTTP $code, expected $expect: $(cat "$work/body")"
  cat "$work/body"
}

for _ in $(seq 100); do
  request GET /api/workers 200 | grep -q '"name":"http-test"' && break
  sleep 0.05
done
request GET /api/workers 200 | grep -q '"cores":1' || fail "the worker is not listed"
request GET /api/jobs 200 | grep -q '"state":"running"' || fail "no running job listed"
for _ in $(seq 200); do
  done_spp=$(request GET /api/jobs/1 200 | sed -n 's/.*"spp_done":\([0-9]*\).*/\1/p')
  [ "${done_spp:-0}" -gt 0 ] && break
  sleep 0.05
done
[ "${done_spp:-0}" -gt 0 ] || fail "the job made no progress"
request GET /metrics 200 | grep -q '^converged_workers 1$' || fail "metrics: workers"
request GET /metrics 200 | grep -q '^converged_units_merged_total [1-9]' || fail "metrics: units"

# Bad requests: the right code and a JSON message each.
request GET /api/jobs/2 404 | grep -q '"error":"no job 2"' || fail "unknown job"
request GET /api/jobs/abc 400 | grep -q 'positive whole number' || fail "bad job id"
request GET /api/jobs/0 400 >/dev/null
request GET /api/jobs/99999999999999999999999 400 >/dev/null
request GET /nowhere 404 | grep -q 'no such endpoint: GET /nowhere' || fail "unknown path"
request DELETE /api/jobs 405 | grep -q 'use GET' || fail "wrong method"
request GET /api/jobs/1/cancel 405 >/dev/null
request POST /api/jobs/1/cancel 401 | grep -q 'Bearer' || fail "cancel without a token"
request POST /api/jobs/1/cancel 401 -H 'Authorization: Bearer not-the-token' >/dev/null
request POST /api/jobs/1/cancel 401 -H 'Authorization: Basic abc' >/dev/null
request POST /api/workers 405 --data 'x=1' >/dev/null
# Still serving after all that.
request GET /api/jobs/1 200 | grep -q '"state":"running"' || fail "the job is not running"

token=$(cat "$work/state/token")
request POST /api/jobs/1/cancel 200 -H "Authorization: Bearer $token" |
  grep -q '"state":"cancelled"' || fail "cancel"
for _ in $(seq 100); do kill -0 "$cpid" 2>/dev/null || break; sleep 0.05; done
wait "$cpid" || fail "the coordinator exited with an error after the cancel"
grep -q 'job 1 cancelled' "$work/coord.log" || fail "no log of the cancel"
# --- jobs submitted over HTTP (no --run-job): refused until valid, then run
# by a worker and fetched; the file equals the --run-job render of the same job.
"$build/daemon/converged" --state "$work/state2" --workers-listen 127.0.0.1:0 --http 127.0.0.1:0 \
  2>"$work/coord2.log" &
cpid=$!
pids+=("$cpid")
for _ in $(seq 100); do grep -q 'http port' "$work/coord2.log" && break; sleep 0.05; done
wport=$(sed -n 's/.*(port \([0-9]*\)).*/\1/p' "$work/coord2.log" | head -1)
hport=$(sed -n 's/.*(http port \([0-9]*\)).*/\1/p' "$work/coord2.log" | head -1)
api=http://127.0.0.1:$hport
token=$(cat "$work/state2/token")
auth=(-H "Authorization: Bearer $token" -H 'Content-Type: application/json')
job='{"scene":"cornell-box","spp":32,"width":64,"height":48,"tile":16,"unit_spp":8,"pass_spp":16,"seed":3}'
request POST /api/jobs 401 --data "$job" >/dev/null
request POST /api/jobs 400 "${auth[@]}" --data '{"scene":' | grep -q 'not valid JSON' || fail "bad JSON"
request POST /api/jobs 400 "${auth[@]}" --data '[1,2]' | grep -q 'JSON object' || fail "not an object"
request POST /api/jobs 400 "${auth[@]}" --data '{"scene":"cornell-box","spp":4,"colour":1}' |
  grep -q "unknown field 'colour'" || fail "unknown field"
request POST /api/jobs 400 "${auth[@]}" --data '{"scene":"cornell-box","spp":4,"width":-5}' |
  grep -q "'width' must be a whole number from 1 to 16384" || fail "negative width"
request POST /api/jobs 400 "${auth[@]}" --data '{"scene":"cornell-box","spp":99999999999}' |
  grep -q "'spp' must be" || fail "huge spp"
request POST /api/jobs 400 "${auth[@]}" --data '{"spp":4}' | grep -q "'scene'" || fail "no scene"
request POST /api/jobs 400 "${auth[@]}" --data '{"scene":"cornell-box"}' | grep -q "'spp' is required" ||
  fail "no spp"
request POST /api/jobs 400 "${auth[@]}" --data '{"scene":"cornell-box","goal":{"metric":"relmse","max":0.01}}' |
  grep -q 'goals are not served' || fail "goal"
request POST /api/jobs 404 "${auth[@]}" --data '{"scene":"teapot","spp":4}' |
  grep -q 'no built-in scene' || fail "unknown built-in"
request POST /api/jobs 404 "${auth[@]}" --data "{\"scene\":\"$(printf 'ab%.0s' $(seq 32))\",\"spp\":4}" |
  grep -q 'no scene of that hash' || fail "unknown hash"
head -c 70000 /dev/zero | tr '\0' ' ' >"$work/big.json"
request POST /api/jobs 413 "${auth[@]}" --data-binary @"$work/big.json" | grep -q '64 KiB' || fail "oversized body"
request GET /api/jobs 200 | grep -q '"jobs":\[\]' || fail "a refused job was stored"
request POST /api/jobs 201 "${auth[@]}" --data "$job" | grep -q '"id":1' || fail "submit"
request GET /api/jobs/1/result.exr 409 | grep -q 'not done' || fail "result before done"
"$build/worker/converge-worker" --coordinator "127.0.0.1:$wport" --secret-file \
  "$work/state2/worker-secret" --threads 1 --cache "$work/cache2" --name w2 2>"$work/worker2.log" &
pids+=("$!")
for _ in $(seq 400); do
  request GET /api/jobs/1 200 | grep -q '"state":"done"' && break
  sleep 0.05
done
request GET /api/jobs/1 200 | grep -q '"state":"done"' || fail "the submitted job did not finish"
curl -s -f -o "$work/fetched.exr" "$api/api/jobs/1/result.exr" || fail "fetch"
"$build/daemon/converged" --state "$work/state3" --workers-listen 127.0.0.1:0 --run-job cornell-box \
  --spp 32 --width 64 --height 48 --tile 16 --unit-spp 8 --pass-spp 16 --seed 3 \
  -o "$work/direct.exr" 2>"$work/coord3.log" &
c3=$!
pids+=("$c3")
for _ in $(seq 100); do grep -q '(port' "$work/coord3.log" && break; sleep 0.05; done
p3=$(sed -n 's/.*(port \([0-9]*\)).*/\1/p' "$work/coord3.log" | head -1)
"$build/worker/converge-worker" --coordinator "127.0.0.1:$p3" --secret-file \
  "$work/state3/worker-secret" --threads 1 --cache "$work/cache3" --once 2>/dev/null &
pids+=("$!")
wait "$c3" || fail "the --run-job render failed"
cmp "$work/fetched.exr" "$work/direct.exr" || fail "the fetched EXR differs from the --run-job one"

# --- the converge client: submit, status, wait, fetch, cancel ---
cli=$build/cli/converge
export CONVERGE_SERVER=$api
"$cli" submit --spp 16 2>"$work/cli.err" && fail "submit without a token succeeded"
grep -q 'needs the API token' "$work/cli.err" || fail "submit without a token: no reason given"
"$cli" --token-file "$work/state2/token" submit teapot --spp 4 2>"$work/cli.err" &&
  fail "a job of an unknown scene was submitted"
grep -q 'HTTP 404: no built-in scene' "$work/cli.err" || fail "unknown scene: no reason given"
set +e
"$cli" --token-file "$work/state2/token" submit --spp 0 2>/dev/null
[ $? -eq 2 ] || fail "submit --spp 0 is not a usage error"
set -e
id=$(CONVERGE_TOKEN_FILE="$work/state2/token" "$cli" submit cornell-box --spp 32 --width 64 \
  --height 48 --seed 3)
[ "$id" = 2 ] || fail "submit printed '$id', expected 2"
"$cli" wait "$id" >"$work/wait.out" 2>/dev/null || fail "wait"
grep -q "job 2: done, 32 of 32 spp" "$work/wait.out" || fail "wait: $(cat "$work/wait.out")"
"$cli" status | grep -c '^job ' | grep -q '^2$' || fail "status lists both jobs"
"$cli" fetch "$id" -o "$work/cli.exr" 2>/dev/null || fail "fetch"
command -v exrheader >/dev/null && { exrheader "$work/cli.exr" >/dev/null || fail "exrheader"; }
"$cli" status 99 2>"$work/cli.err" && fail "status of an unknown job succeeded"
grep -q 'HTTP 404: no job 99' "$work/cli.err" || fail "status 99: no reason given"
"$cli" --token-file "$work/state2/token" cancel "$id" 2>"$work/cli.err" && fail "cancelled a done job"
grep -q 'HTTP 409' "$work/cli.err" || fail "cancel of a done job: no reason given"
echo "test_http: all passed"
