#!/usr/bin/env python3
"""test_worker_nonfinite.py: NaN and Inf samples from a real converge-worker
(issue 13) are rejected, counted and never merged, through a real converged
and its HTTP API on loopback.

A worker started with the test hook CONVERGE_WORKER_INJECT_NONFINITE=N
(worker/fault_inject.h) puts N NaN, N +Inf and N -Inf samples in every unit
it renders, in place of rendered ones, through the renderer's own
cv_pixel_add_sample. The Cornell box itself has no non-finite sample, so
for a job of U units: the job's "rejected_samples", its report.json, the
result's converge:rejected_samples and converged_rejected_samples_total
are exactly 3 N U; the result's channels are all finite; its spp.Y adds up
to the frame's samples less 3 N U. The same job then on a worker without
the hook reports 0, has every sample, and equals the first one in every
pixel the hook did not touch (noisy colour, variance, features: bit for
bit), while the metric stays at 3 N U. Bad values of the variable stop the
worker at start with exit status 2, naming it. Every process must stop
cleanly (no sanitizer report)."""
import http.client
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "bench"))
from compare_images import decode_exr, exr_attr, exr_channels, read_exr_header  # noqa: E402
from process_util import stop_process  # noqa: E402

BUILD = os.environ.get("CV_BUILD_DIR") or os.path.join(HERE, "..", "build")
CONVERGED = os.path.join(BUILD, "daemon", "converged")
WORKER = os.path.join(BUILD, "worker", "converge-worker")
HOOK = "CONVERGE_WORKER_INJECT_NONFINITE"

N = 3
W, H, TILE, SPP, UNIT_SPP = 64, 48, 16, 32, 8
JOB = {"scene": "cornell-box", "spp": SPP, "width": W, "height": H, "tile": TILE,
       "unit_spp": UNIT_SPP, "pass_spp": 16, "seed": 3}
UNITS = math.ceil(W / TILE) * math.ceil(H / TILE) * (SPP // UNIT_SPP)
INJECTED = 3 * N * UNITS
DONE_S = 90.0

failures = []


def check(ok, what):
    if not ok:
        failures.append(what)
        print("FAIL: " + what, flush=True)
    return ok


class Process:
    """A process with its stderr in LOG."""

    def __init__(self, work, name, argv, env=None):
        self.name = name
        self.log_path = os.path.join(work, name + ".log")
        self.log = open(self.log_path, "w")
        self.proc = subprocess.Popen(argv, stderr=self.log, stdin=subprocess.DEVNULL, env=env)

    def text(self):
        with open(self.log_path) as f:
            return f.read()

    def wait_log(self, pattern, seconds=20.0):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            m = re.search(pattern, self.text())
            if m or self.proc.poll() is not None:
                return m
            time.sleep(0.05)
        return None

    def stop_cleanly(self):
        stop_process(self.proc, self.log)
        text = self.text()
        check(self.proc.returncode == 0 and "runtime error" not in text and
              "Sanitizer" not in text,
              f"{self.name} did not stop cleanly ({self.proc.returncode}): {text[-2000:]}")


def worker_env(inject):
    env = dict(os.environ)
    env.pop(HOOK, None)
    if inject is not None:
        env[HOOK] = inject
    return env


def request(port, method, path, body=None, token=None):
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    headers = {"Authorization": "Bearer " + token} if token else {}
    if body is not None:
        headers["Content-Type"] = "application/json"
    c.request(method, path, body=body, headers=headers)
    r = c.getresponse()
    data = r.read()
    c.close()
    return r.status, data


def run_job(port, token, state):
    """Submits JOB and waits for it; returns (job JSON, report.json, EXR bytes)."""
    status, body = request(port, "POST", "/api/jobs", json.dumps(JOB), token)
    if not check(status == 201, f"submit: HTTP {status}: {body[:300]}"):
        return None
    jid = json.loads(body)["id"]
    deadline = time.monotonic() + DONE_S
    job = None
    while time.monotonic() < deadline:
        job = json.loads(request(port, "GET", f"/api/jobs/{jid}")[1])
        if job["state"] not in ("queued", "running", "analysing"):
            break
        time.sleep(0.1)
    if not check(job and job["state"] == "done", f"job {jid} did not finish: {job}"):
        return None
    with open(os.path.join(state, "jobs", str(jid), "report.json")) as f:
        report = json.load(f)
    status, exr = request(port, "GET", f"/api/jobs/{jid}/result.exr")
    check(status == 200, f"job {jid}: result.exr: HTTP {status}")
    return job, report, exr


def read_result(data):
    """(channel names, {name: values}, converge:rejected_samples) of an EXR."""
    attrs, _ = read_exr_header(data)
    names = [c[0] for c in exr_channels(exr_attr(attrs, "channels", "chlist"))]
    w, h, pix, _ = decode_exr(data, names)
    assert (w, h) == (W, H), (w, h)
    planes = {n: [p[i] for p in pix] for i, n in enumerate(names)}
    rejected = exr_attr(attrs, "converge:rejected_samples", "string").rstrip(b"\0").decode()
    return names, planes, int(rejected)


def metric(port, name):
    text = request(port, "GET", "/metrics")[1].decode()
    m = re.search(r"^%s (\d+)$" % name, text, re.M)
    return int(m.group(1)) if m else None


def check_job(what, result, expect_rejected):
    job, report, exr = result
    check(job["units_merged"] == UNITS, f"{what}: {job['units_merged']} units merged, not {UNITS}")
    check(job["rejected_samples"] == expect_rejected,
          f"{what}: job rejected_samples {job['rejected_samples']}, not {expect_rejected}")
    check(report.get("rejected_samples") == expect_rejected,
          f"{what}: report.json rejected_samples {report.get('rejected_samples')}, "
          f"not {expect_rejected}")
    names, planes, attr = read_result(exr)
    check(attr == expect_rejected,
          f"{what}: converge:rejected_samples {attr}, not {expect_rejected}")
    bad = [n for n in names if not all(math.isfinite(v) for v in planes[n])]
    check(not bad, f"{what}: non-finite values in channels {bad}")
    total = sum(planes["spp.Y"])
    check(total == W * H * SPP - expect_rejected,
          f"{what}: spp.Y adds up to {total}, not {W * H * SPP} - {expect_rejected}")
    return planes


def bad_values(work):
    """Bad values of the hook stop the worker at start, naming it."""
    for value in ("", "x", "-1", "1001", "3 ", "99999999999999999999"):
        p = subprocess.run([WORKER, "--coordinator", "127.0.0.1:1", "--secret-file",
                            os.path.join(work, "none")], env=worker_env(value),
                           stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=30)
        check(p.returncode == 2 and HOOK in p.stderr and "[0, 1000]" in p.stderr,
              f"{HOOK}={value!r}: exit {p.returncode}, {p.stderr.strip()!r}")


def main():
    for exe in (CONVERGED, WORKER):
        if not os.access(exe, os.X_OK):
            print(f"missing {exe}")
            return 1
    work = tempfile.mkdtemp(prefix="cv-nonfinite-")
    bad_values(work)
    state = os.path.join(work, "state")
    daemon = Process(work, "converged", [CONVERGED, "--state", state, "--workers-listen",
                                         "127.0.0.1:0", "--http", "127.0.0.1:0"])
    procs = [daemon]
    try:
        wport = daemon.wait_log(r"\(port (\d+)\)")
        hport = daemon.wait_log(r"\(http port (\d+)\)")
        if not check(wport and hport, f"converged did not start: {daemon.text()}"):
            return 1
        wport, hport = int(wport.group(1)), int(hport.group(1))
        with open(os.path.join(state, "token")) as f:
            token = f.read().strip()

        def start_worker(name, inject):
            w = Process(work, name, [WORKER, "--coordinator", f"127.0.0.1:{wport}",
                                     "--secret-file", os.path.join(state, "worker-secret"),
                                     "--threads", "1", "--cache", os.path.join(work, "cache"),
                                     "--name", name], env=worker_env(inject))
            procs.append(w)
            check(w.wait_log(r"connected to"), f"{name} did not connect: {w.text()}")
            return w

        # --- the hook on: every unit brings 3 N non-finite samples ---
        injecting = start_worker("injecting", str(N))
        check(f"TEST HOOK {HOOK}={N}" in injecting.text(), "the hook is not logged at start")
        first = run_job(hport, token, state)
        if first:
            planes1 = check_job("with the hook", first, INJECTED)
            got = metric(hport, "converged_rejected_samples_total")
            check(got == INJECTED, f"metrics: rejected samples {got}, not {INJECTED}")
        injecting.stop_cleanly()

        # --- the hook off: the same job, nothing rejected, the same pixels
        # wherever the hook put nothing ---
        clean = start_worker("clean", None)
        check("TEST HOOK" not in clean.text(), "the hook is logged although off")
        second = run_job(hport, token, state)
        if second:
            planes2 = check_job("without the hook", second, 0)
            got = metric(hport, "converged_rejected_samples_total")
            check(got == INJECTED, f"metrics after the clean job: {got}, not {INJECTED}")
        if first and second:
            touched = [i for i in range(W * H) if planes1["spp.Y"][i] != planes2["spp.Y"][i]]
            deficit = sum(planes2["spp.Y"][i] - planes1["spp.Y"][i] for i in touched)
            check(deficit == INJECTED, f"the hook took {deficit} samples, not {INJECTED}")
            same = [n for n in planes1 if n.startswith(("noisy.", "variance.", "albedo", "normal",
                                                        "depth"))]
            touched_set = set(touched)
            differ = [n for n in same
                      if any(planes1[n][i] != planes2[n][i]
                             for i in range(W * H) if i not in touched_set)]
            check(not differ and len(same) >= 8,
                  f"untouched pixels differ between the jobs in {differ} (of {same})")
        clean.stop_cleanly()
    finally:
        for p in reversed(procs):
            if p.proc.poll() is None:
                p.stop_cleanly()
    if failures:
        print(f"{len(failures)} failure(s); logs in {work}")
        return 1
    shutil.rmtree(work)
    print(f"{INJECTED} non-finite samples injected over {UNITS} units: counted exactly, never "
          "merged; 0 without the hook")
    return 0


if __name__ == "__main__":
    sys.exit(main())
