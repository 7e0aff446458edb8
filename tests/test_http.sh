#!/usr/bin/env bash
# test_http.sh: the coordinator's HTTP API (HTTP_API.md) on loopback, with a
# real converged, a real worker and curl: jobs and workers as JSON, the
# Prometheus metrics, cancelling a job (Bearer token required), and bad
# requests answered with the right 4xx and a JSON message while the daemon
# goes on serving.
set -euo pipefail
build=${CV_BUILD_DIR:-$(cd "$(dirname "$0")/../build" && pwd)}
# The project's own scenes (tests/meson.build sets CV_SCENES to them).
scenes=${CV_SCENES:-$(cd "$(dirname "$0")/../scenes" && pwd)}
data=${CV_TEST_DATA:-$(cd "$(dirname "$0")/data" && pwd)}
work=$(mktemp -d)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT
fail() { echo "FAIL: $*"; tail -n 20 "$work"/*.log; exit 1; }

# start_daemon LOG ARGS...: converged in the background, its worker port on
# loopback; sets cpid, wport and, with --http among ARGS, hport and api.
start_daemon() {
  local log=$1; shift
  local want='(port'
  [[ " $* " == *" --http "* ]] && want='(http port'
  "$build/daemon/converged" --workers-listen 127.0.0.1:0 "$@" 2>"$log" &
  cpid=$!
  pids+=("$cpid")
  for _ in $(seq 100); do grep -q "$want" "$log" && break; sleep 0.05; done
  wport=$(sed -n 's/.*(port \([0-9]*\)).*/\1/p' "$log" | head -1)
  hport=$(sed -n 's/.*(http port \([0-9]*\)).*/\1/p' "$log" | head -1)
  [ -n "$wport" ] || fail "the coordinator did not start: $(cat "$log")"
  api=http://127.0.0.1:$hport
}

# start_worker LOG PORT STATE CACHE [ARGS...]: a converge-worker with one
# render thread and the secret of the daemon on STATE.
start_worker() {
  local log=$1 port=$2 state=$3 cache=$4; shift 4
  "$build/worker/converge-worker" --coordinator "127.0.0.1:$port" --secret-file \
    "$state/worker-secret" --threads 1 --cache "$cache" "$@" 2>"$log" &
  pids+=("$!")
}

start_daemon "$work/coord.log" --state "$work/state" --http 127.0.0.1:0 --run-job cornell-box \
  --spp 1000000 --width 64 --height 64 --tile 16 --unit-spp 4 --pass-spp 64 -o "$work/out.exr"
start_worker "$work/worker.log" "$wport" "$work/state" "$work/cache" --name http-test --once
wpid=${pids[-1]}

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
for _ in $(seq 200); do
  done_spp=$(request GET /api/jobs/1 200 | sed -n 's/.*"spp_done":\([0-9]*\).*/\1/p')
  [ "${done_spp:-0}" -gt 0 ] && break
  sleep 0.05
done
[ "${done_spp:-0}" -gt 0 ] || fail "the job made no progress"
request GET /api/jobs 200 | grep -q '"state":"running"' || fail "no running job listed"
request GET /metrics 200 | grep -q '^converged_workers 1$' || fail "metrics: workers"
request GET /metrics 200 | grep -q '^converged_units_merged_total [1-9]' || fail "metrics: units"
# The Cornell box has no non-finite sample: the counts are there, and 0
# (test_rejected.c checks non-zero ones through the farm).
request GET /metrics 200 | grep -q '^converged_rejected_samples_total 0$' ||
  fail "metrics: rejected samples"
request GET /api/jobs/1 200 | grep -q '"rejected_samples":0,' || fail "job: rejected samples"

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
# The worker, busy with units when the job was cancelled, is told to drop
# them and BYE, and exits cleanly: not a broken pipe from a coordinator
# that closed before it had read them.
wait "$wpid" || fail "the worker did not exit cleanly: $(tail -n 5 "$work/worker.log")"
grep -q 'the coordinator said BYE' "$work/worker.log" || fail "the worker was not told BYE"
# --- jobs submitted over HTTP (no --run-job): refused until valid, then run
# by a worker and fetched; the file equals the --run-job render of the same job.
start_daemon "$work/coord2.log" --state "$work/state2" --http 127.0.0.1:0
token=$(cat "$work/state2/token")
auth=(-H "Authorization: Bearer $token" -H 'Content-Type: application/json')
# A second coordinator on the same state folder refuses to start (it would
# resume the same jobs and overwrite their files); the first one goes on.
if "$build/daemon/converged" --state "$work/state2" --workers-listen 127.0.0.1:0 \
  --http 127.0.0.1:0 2>"$work/second.log"; then
  fail "a second converged started on a state folder in use"
fi
grep -q "in use by another converged (pid $cpid)" "$work/second.log" ||
  fail "the second converged did not say why: $(cat "$work/second.log")"
request GET /api/jobs 200 >/dev/null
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
request POST /api/jobs 400 "${auth[@]}" --data '{"scene":"cornell-box"}' |
  grep -q "'spp' or 'goal' is required" || fail "no spp"
request POST /api/jobs 400 "${auth[@]}" --data '{"scene":"cornell-box","goal":"relmse=-1"}' |
  grep -q 'goal' || fail "negative goal"
request POST /api/jobs 400 "${auth[@]}" --data '{"scene":"cornell-box","goal":{"metric":"rmse","max":1}}' |
  grep -q 'metric.* must be' || fail "unknown goal metric"
request POST /api/jobs 400 "${auth[@]}" --data '{"scene":"cornell-box","spp":4,"max_seconds":5}' |
  grep -q "'max_seconds' needs a 'goal'" || fail "time cap without a goal"
request POST /api/jobs 400 "${auth[@]}" --data '{"scene":"cornell-box","spp":4,"camera":{"position":[0,1,2]}}' |
  grep -q "both 'position' and 'target'" || fail "half a camera"
request POST /api/jobs 400 "${auth[@]}" --data '{"scene":"cornell-box","spp":4,"camera":{"position":[0,1,"x"],"target":[0,0,0]}}' |
  grep -q "camera.position" || fail "bad camera position"
request POST /api/jobs 400 "${auth[@]}" --data '{"scene":"cornell-box","spp":4,"camera":{"fov":200}}' |
  grep -q "camera.fov" || fail "bad field of view"
request POST /api/jobs 404 "${auth[@]}" --data '{"scene":"teapot","spp":4}' |
  grep -q 'no built-in scene' || fail "unknown built-in"
request POST /api/jobs 404 "${auth[@]}" --data "{\"scene\":\"$(printf 'ab%.0s' $(seq 32))\",\"spp\":4}" |
  grep -q 'no scene of that hash' || fail "unknown hash"
head -c 70000 /dev/zero | tr '\0' ' ' >"$work/big.json"
request POST /api/jobs 413 "${auth[@]}" --data-binary @"$work/big.json" | grep -q 'over the limit' ||
  fail "oversized body"
# A frame over the pixels a job may have (max_job_pixels, 16 Mpixel by
# default) is refused as such (422, the limit named), never an attempted
# allocation that fails (it was a 500 "no memory" and a failed job).
request POST /api/jobs 422 "${auth[@]}" --data '{"scene":"cornell-box","spp":8,"width":16384,"height":16384}' |
  grep -q "16384x16384 frame is 268435456 pixels, over this daemon's limit of 16777216 pixels per job (max_job_pixels)" ||
  fail "a frame over the pixel limit: $(cat "$work/body")"
request GET /api/jobs 200 | grep -q '"jobs":\[\]' || fail "a refused job was stored"
request POST /api/jobs 201 "${auth[@]}" --data "$job" | grep -q '"id":1' || fail "submit"
request GET /api/jobs/1/result.exr 409 | grep -q 'when it is done' || fail "result before done"
request GET /api/jobs/1/preview.png 409 | grep -q 'first analysed pass' || fail "preview before a pass"
start_worker "$work/worker2.log" "$wport" "$work/state2" "$work/cache2" --name w2
for _ in $(seq 400); do
  request GET /api/jobs/1 200 | grep -q '"state":"done"' && break
  sleep 0.05
done
request GET /api/jobs/1 200 | grep -q '"state":"done"' || fail "the submitted job did not finish"
curl -s -f -o "$work/fetched.exr" "$api/api/jobs/1/result.exr" || fail "fetch"
# The same job by --run-job, on a daemon of its own beside the HTTP one.
"$build/daemon/converged" --state "$work/state3" --workers-listen 127.0.0.1:0 --run-job cornell-box \
  --spp 32 --width 64 --height 48 --tile 16 --unit-spp 8 --pass-spp 16 --seed 3 \
  -o "$work/direct.exr" 2>"$work/coord3.log" &
c3=$!
pids+=("$c3")
for _ in $(seq 100); do grep -q '(port' "$work/coord3.log" && break; sleep 0.05; done
p3=$(sed -n 's/.*(port \([0-9]*\)).*/\1/p' "$work/coord3.log" | head -1)
start_worker /dev/null "$p3" "$work/state3" "$work/cache3" --once
wait "$c3" || fail "the --run-job render failed"
cmp "$work/fetched.exr" "$work/direct.exr" || fail "the fetched EXR differs from the --run-job one"
curl -s -f -o "$work/preview.png" "$api/api/jobs/1/preview.png" || fail "preview"
python3 - "$work/preview.png" <<'PY' || fail "the preview is not a 64x48 PNG"
import struct, sys
data = open(sys.argv[1], 'rb').read()
assert data[:8] == b'\x89PNG\r\n\x1a\n', 'signature'
w, h = struct.unpack('>II', data[16:24])
assert (w, h) == (64, 48), (w, h)
PY

# --- a job to an error goal: passes until the estimate meets it, the
# history and the estimate in the job, the result's attributes say why it
# stopped ---
goal_job='{"scene":"cornell-box","goal":"relmse=0.002","spp":2048,"width":64,"height":48,"tile":16,"unit_spp":8,"pass_spp":32,"seed":5}'
request POST /api/jobs 201 "${auth[@]}" --data "$goal_job" | grep -q '"goal":"relmse<=0.002, max 2048 spp"' ||
  fail "goal job"
for _ in $(seq 600); do
  request GET /api/jobs/2 200 | grep -q '"state":"done"' && break
  sleep 0.05
done
request GET /api/jobs/2 200 >"$work/goal.json"
python3 - "$work/goal.json" <<'PY' || fail "goal job: $(cat "$work/goal.json")"
import json, sys
j = json.load(open(sys.argv[1]))
assert j['state'] == 'done' and j['stop_reason'] == 'goal met', j['state']
e = j['estimate']
assert e['goal_value'] + 2 * e['goal_se'] <= 0.002, e
assert len(j['passes']) >= 1 and j['passes'][-1]['spp'] == j['spp_done']
assert j['outputs']['result'] == '/api/jobs/2/result.exr'
assert j['rejected_samples'] == 0, j
PY
grep -q '"rejected_samples": *0' "$work/state2/jobs/2/report.json" ||
  fail "report.json has no rejected-samples count"
curl -s -f -o "$work/goal.exr" "$api/api/jobs/2/result.exr" || fail "fetch the goal job"
if command -v exrheader >/dev/null; then
  exrheader "$work/goal.exr" | grep -q 'goal met' || fail "the result does not say why it stopped"
  exrheader "$work/goal.exr" | grep -q 'error.Y' || fail "the result has no error map"
fi

# --- a camera override: the same scene from elsewhere is another image ---
cam_job='{"scene":"cornell-box","spp":8,"width":32,"height":32,"tile":16,"unit_spp":8,"camera":{"position":[0.5,1,2.5],"target":[0,1,0],"fov":50}}'
request POST /api/jobs 201 "${auth[@]}" --data "$cam_job" >/dev/null
plain_job='{"scene":"cornell-box","spp":8,"width":32,"height":32,"tile":16,"unit_spp":8}'
request POST /api/jobs 201 "${auth[@]}" --data "$plain_job" >/dev/null
for id in 3 4; do
  for _ in $(seq 400); do request GET /api/jobs/$id 200 | grep -q '"state":"done"' && break; sleep 0.05; done
  curl -s -f -o "$work/cam-$id.exr" "$api/api/jobs/$id/result.exr" || fail "camera job $id"
done
cmp -s "$work/cam-3.exr" "$work/cam-4.exr" && fail "the camera override changed nothing"

# --- scene uploads: a .glb and a tar of an OBJ folder are stored by hash
# and rendered; a tar climbing out, a broken scene and an oversized upload
# are refused, with nothing stored ---
glb=$scenes/cornell-box-emissive-gltf/CornellBox.glb
[ -f "$glb" ] || fail "scene file not found: $glb"
request POST /api/scenes 401 --data-binary @"$glb" -H 'Content-Type: model/gltf-binary' >/dev/null
request POST /api/scenes 201 -H "Authorization: Bearer $token" -H 'Content-Type: model/gltf-binary' \
  --data-binary @"$glb" >"$work/scene.json"
hash=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["scene"])' "$work/scene.json")
[ "$hash" = "$(sha256sum "$glb" | cut -d' ' -f1)" ] || fail "the scene hash is not the SHA-256 of its bytes"
request POST /api/scenes 200 -H "Authorization: Bearer $token" -H 'Content-Type: model/gltf-binary' \
  --data-binary @"$glb" | grep -q "$hash" || fail "the same upload again"
request POST /api/scenes 415 -H "Authorization: Bearer $token" -H 'Content-Type: text/plain' \
  --data-binary @"$glb" | grep -q 'gltf-binary' || fail "an upload of an unknown type"
obj_dir=$scenes/embree-cornell-box
[ -f "$obj_dir/cornell_box.obj" ] || fail "scene file not found: $obj_dir/cornell_box.obj"
tar -cf "$work/obj.tar" -C "$obj_dir" cornell_box.obj cornell_box.mtl cornell_box.ecs
request POST /api/scenes 201 -H "Authorization: Bearer $token" -H 'Content-Type: application/x-tar' \
  --data-binary @"$work/obj.tar" >"$work/obj.json"
obj_hash=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["scene"])' "$work/obj.json")
python3 - "$work/evil.tar" <<'PY'
import io, sys, tarfile
with tarfile.open(sys.argv[1], 'w', format=tarfile.USTAR_FORMAT) as t:
    for name in ('scene.obj', '../escaped.txt'):
        data = b'v 0 0 0\n'
        info = tarfile.TarInfo(name)
        info.size = len(data)
        t.addfile(info, io.BytesIO(data))
PY
python3 - "$work/absolute.tar" <<'PY'
import io, sys, tarfile
with tarfile.open(sys.argv[1], 'w', format=tarfile.GNU_FORMAT) as t:
    data = b'v 0 0 0\n'
    info = tarfile.TarInfo('/tmp/converge-absolute.obj')
    info.size = len(data)
    t.addfile(info, io.BytesIO(data))
PY
request POST /api/scenes 400 -H "Authorization: Bearer $token" -H 'Content-Type: application/x-tar' \
  --data-binary @"$work/evil.tar" | grep -q '\.\.' || fail "a tar with ../ was not refused"
[ -e "$work/state2/escaped.txt" ] || [ -e "$work/escaped.txt" ] && fail "a tar member landed outside"
request POST /api/scenes 400 -H "Authorization: Bearer $token" -H 'Content-Type: application/x-tar' \
  --data-binary @"$work/absolute.tar" | grep -q 'absolute' || fail "a tar with an absolute path was not refused"
[ -e /tmp/converge-absolute.obj ] && fail "an absolute tar member was written"
head -c 3000 /dev/urandom >"$work/broken.glb"
request POST /api/scenes 400 -H "Authorization: Bearer $token" -H 'Content-Type: model/gltf-binary' \
  --data-binary @"$work/broken.glb" >/dev/null
# A scene that loads but whose geometry would abort the renderer (a vertex
# at 2e18; tests/data/hostile): refused at the upload, naming the vertex.
hostile=$data/hostile/vertex-2e18.glb
[ -f "$hostile" ] || fail "test file not found: $hostile"
request POST /api/scenes 400 -H "Authorization: Bearer $token" -H 'Content-Type: model/gltf-binary' \
  --data-binary @"$hostile" | grep -q 'POSITION 2 is at .*beyond' ||
  fail "a scene with a vertex at 2e18 was not refused with the vertex named"
[ "$(ls "$work/state2/scenes" | grep -c '^[0-9a-f]\{64\}$')" = 2 ] || fail "a refused upload was stored"
ls -a "$work/state2/scenes" | grep -q '^\.upload' && fail "an upload left a temporary folder"
for s in "$hash" "$obj_hash"; do
  request POST /api/jobs 201 "${auth[@]}" --data "{\"scene\":\"$s\",\"spp\":8,\"width\":32,\"height\":32,\"tile\":16,\"unit_spp\":8}" >/dev/null
done
for id in 5 6; do
  for _ in $(seq 600); do request GET /api/jobs/$id 200 | grep -q '"state":"done"' && break; sleep 0.05; done
  request GET /api/jobs/$id 200 | grep -q '"state":"done"' || fail "the job of uploaded scene $id: $(cat "$work/body")"
done

# --- a restart keeps every job (sqlite): listed, their files served; a
# smaller upload limit (9500 bytes: the folder below fits, the 10 KB glb
# does not) refuses the same scene with 413 ---
kill "$cpid"
wait "$cpid" || fail "the coordinator did not stop cleanly on SIGTERM"
start_daemon "$work/coord2b.log" --state "$work/state2" --http 127.0.0.1:0 --max-upload-bytes 9500
start_worker "$work/worker3.log" "$wport" "$work/state2" "$work/cache2" --name w3
[ "$(request GET /api/jobs 200 | grep -o '"state":"done"' | wc -l)" = 6 ] ||
  fail "the restarted daemon does not list the 6 done jobs: $(cat "$work/body")"
curl -s -f -o "$work/refetched.exr" "$api/api/jobs/1/result.exr" || fail "fetch after a restart"
cmp "$work/fetched.exr" "$work/refetched.exr" || fail "the result changed over a restart"
request POST /api/scenes 413 -H "Authorization: Bearer $token" -H 'Content-Type: model/gltf-binary' \
  --data-binary @"$glb" | grep -q 'over the limit' || fail "an oversized upload"
request POST /api/jobs 201 "${auth[@]}" --data "{\"scene\":\"$hash\",\"spp\":8,\"width\":16,\"height\":16,\"tile\":16}" |
  grep -q '"id":7' || fail "a job of a stored scene after the restart (ids go on)"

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
[ "$id" = 8 ] || fail "submit printed '$id', expected 8"
"$cli" wait "$id" >"$work/wait.out" 2>/dev/null || fail "wait"
grep -q "job 8: done, 32 of 32 spp" "$work/wait.out" || fail "wait: $(cat "$work/wait.out")"
"$cli" status | grep -c '^job ' | grep -q '^8$' || fail "status lists all 8 jobs"
"$cli" fetch "$id" -o "$work/cli.exr" 2>/dev/null || fail "fetch"
command -v exrheader >/dev/null && { exrheader "$work/cli.exr" >/dev/null || fail "exrheader"; }
"$cli" status 99 2>"$work/cli.err" && fail "status of an unknown job succeeded"
grep -q 'HTTP 404: no job 99' "$work/cli.err" || fail "status 99: no reason given"
"$cli" --token-file "$work/state2/token" cancel "$id" 2>"$work/cli.err" && fail "cancelled a done job"
grep -q 'HTTP 409' "$work/cli.err" || fail "cancel of a done job: no reason given"
# Uploads and goals from the client: a folder is tarred (the same bytes
# each time, so the same hash: "stored already" the second time), a .glb is
# sent as itself; a goal job waits to "goal met"; the preview is fetched.
export CONVERGE_TOKEN_FILE="$work/state2/token"
id=$("$cli" submit "$scenes/embree-cornell-box" --spp 8 --width 32 --height 32 2>"$work/up1.err") ||
  fail "submit of a folder: $(cat "$work/up1.err")"
grep -q 'uploading .*embree-cornell-box (4 files' "$work/up1.err" || fail "folder upload: $(cat "$work/up1.err")"
"$cli" submit "$scenes/embree-cornell-box/cornell_box.obj" --spp 8 --width 32 --height 32 \
  2>"$work/up2.err" >/dev/null || fail "submit of an .obj"
grep -q 'stored already' "$work/up2.err" || fail "the same folder uploaded twice is not one scene"
"$cli" wait "$id" >/dev/null 2>&1 || fail "wait for the uploaded folder's job"
gid=$("$cli" submit cornell-box --goal relmse=0.005 --spp 1024 --width 48 --height 48 2>/dev/null) ||
  fail "submit --goal"
"$cli" wait "$gid" >"$work/gwait.out" 2>/dev/null || fail "wait for the goal job"
grep -q "job $gid: done, .* stop: goal met" "$work/gwait.out" || fail "goal job: $(cat "$work/gwait.out")"
"$cli" status "$gid" | grep -q 'predicted' || fail "status ID shows no pass table"
"$cli" fetch "$gid" --preview -o "$work/cli.png" 2>/dev/null || fail "fetch --preview"
head -c 8 "$work/cli.png" | od -An -c | grep -q 'P   N   G' || fail "the fetched preview is not a PNG"
# Without the token, an oversized upload is refused for the token (401), not
# its size: nothing of a write without the token is read into memory.
request POST /api/scenes 401 -H 'Content-Type: model/gltf-binary' --data-binary @"$glb" >/dev/null
# A job its workers cannot render (a camera looking straight down the
# scene's up, with no "up" given: refused by the worker once the scene is
# loaded) ends failed with the worker's reason instead of bouncing forever.
down='{"scene":"cornell-box","spp":8,"width":16,"height":16,"tile":16,"camera":{"position":[0,3,0],"target":[0,0,0]}}'
fid=$(request POST /api/jobs 201 "${auth[@]}" --data "$down" | sed -n 's/^{"id":\([0-9]*\).*/\1/p')
[ -n "$fid" ] || fail "the straight-down camera job was not taken"
for _ in $(seq 400); do request GET /api/jobs/$fid 200 | grep -q '"state":"failed"' && break; sleep 0.05; done
request GET /api/jobs/$fid 200 | grep -q '"state":"failed".*"error":"the workers cannot render it: .*up' ||
  fail "the unrenderable job did not fail with the reason: $(cat "$work/body")"
grep -q '"unit_failures":[3-9].*"workers_excluded":[1-9]' "$work/body" ||
  fail "the failed job does not count its workers' failures: $(cat "$work/body")"
request GET /metrics 200 | grep -q '^converged_unit_failures_total [3-9]' ||
  fail "metrics: unit failures"
request GET /api/jobs/$fid/result.exr 409 >/dev/null
# A job cancelled after its first analysed pass keeps that pass as its
# result (denoised, with its estimate), saying it was cancelled.
long='{"scene":"cornell-box","goal":"relmse=1e-9","spp":65536,"width":32,"height":32,"tile":16,"unit_spp":8,"pass_spp":16,"seed":9}'
lid=$(request POST /api/jobs 201 "${auth[@]}" --data "$long" | sed -n 's/^{"id":\([0-9]*\).*/\1/p')
for _ in $(seq 400); do request GET /api/jobs/$lid 200 | grep -q '"passes":\[{' && break; sleep 0.05; done
request POST /api/jobs/$lid/cancel 200 "${auth[@]}" >/dev/null
for _ in $(seq 200); do request GET /api/jobs/$lid 200 | grep -q '"state":"cancelled"' && break; sleep 0.05; done
request GET /api/jobs/$lid 200 >"$work/cancelled.json"
python3 - "$work/cancelled.json" "$lid" <<'PY' || fail "cancelled job: $(cat "$work/cancelled.json")"
import json, sys
j = json.load(open(sys.argv[1]))
assert j['state'] == 'cancelled' and j['stop_reason'] == 'cancelled', j['state']
assert len(j['passes']) >= 1, j['passes']
assert j['outputs']['result'] == '/api/jobs/%s/result.exr' % sys.argv[2], j['outputs']
PY
request GET /api/jobs/$lid/result.exr 200 >"$work/cancelled.exr"
if command -v exrheader >/dev/null; then
  exrheader "$work/cancelled.exr" | grep -q 'cancelled' || fail "the cancelled result does not say so"
  exrheader "$work/cancelled.exr" | grep -q 'error.Y' || fail "the cancelled result has no error map"
fi
# --- the limits of a job and of the token's queue, from a config file
# (CONFIG.md): a frame over max_job_pixels is 422 and one at it is taken;
# beyond max_queued_jobs unfinished jobs a submission is 429 until one
# ends; each message names its limit, and nothing refused is stored. No
# worker: the jobs stay queued. ---
printf '{"max_job_pixels": 1024, "max_queued_jobs": 2}\n' >"$work/limits.json"
start_daemon "$work/coord4.log" --state "$work/state4" --http 127.0.0.1:0 --config "$work/limits.json"
auth4=(-H "Authorization: Bearer $(cat "$work/state4/token")" -H 'Content-Type: application/json')
request POST /api/jobs 422 "${auth4[@]}" --data '{"scene":"cornell-box","spp":8,"width":33,"height":32}' |
  grep -q "limit of 1024 pixels per job (max_job_pixels)" || fail "a job over a configured pixel limit"
request GET /api/jobs 200 | grep -q '"jobs":\[\]' || fail "a job over the pixel limit was stored"
request POST /api/jobs 201 "${auth4[@]}" --data '{"scene":"cornell-box","spp":8,"width":32,"height":32}' |
  grep -q '"id":1' || fail "a job at the pixel limit was refused"
request POST /api/jobs 201 "${auth4[@]}" --data '{"scene":"cornell-box","spp":8,"width":1,"height":1024}' >/dev/null
request POST /api/jobs 429 "${auth4[@]}" --data '{"scene":"cornell-box","spp":8,"width":16,"height":16}' |
  grep -q "the limit of queued jobs per token (max_queued_jobs) is 2" || fail "a job over the queue limit"
[ "$(request GET /api/jobs 200 | grep -o '"id":' | wc -l)" = 2 ] || fail "a job over the queue limit was stored"
request POST /api/jobs/1/cancel 200 "${auth4[@]}" >/dev/null
request POST /api/jobs 201 "${auth4[@]}" --data '{"scene":"cornell-box","spp":8,"width":16,"height":16}' |
  grep -q '"id":3' || fail "a job after one of the queue was cancelled"
kill "$cpid"
wait "$cpid" || fail "the limited coordinator did not stop cleanly"
# The batch form keeps the pixel limit too, refusing before it allocates.
if "$build/daemon/converged" --state "$work/state5" --workers-listen 127.0.0.1:0 --run-job cornell-box \
  --spp 1 --width 16384 --height 16384 -o "$work/huge.exr" 2>"$work/huge.log"; then
  fail "--run-job of a 16384x16384 frame ran"
fi
grep -q 'max_job_pixels' "$work/huge.log" || fail "--run-job over the pixel limit: $(cat "$work/huge.log")"
echo "test_http: all passed"
