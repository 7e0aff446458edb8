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
echo "test_http: all passed"
