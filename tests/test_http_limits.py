#!/usr/bin/env python3
"""test_http_limits.py: the HTTP API's connection limits (HTTP_API.md,
CONFIG.md) against a real converged on loopback, with its default limits.

One address (127.0.0.2) opens 1000 connections that each send half a
request header and wait; meanwhile a client on 127.0.0.1 makes 50 GETs and
each must be answered within 2 s (a bound for a loaded machine, not a
benchmark: the latencies are printed). The per-address limit keeps the
flood to its share, so the other client never waits behind it; the header
deadline closes the half-sent connections once it passes, also one that
keeps trickling a byte at a time (a deadline, not an inactivity timeout)
and a kept-alive connection that sends no next request. The same limits
from the command line (2 an address, 1 s) are kept. Then the limits'
checks at start: a config asking for more connections than the process
may open files, and a per-address limit above the global one, are refused
naming the keys, and a soft RLIMIT_NOFILE below what the limits need is
raised. Every daemon must stop cleanly (no sanitizer report)."""
import http.client
import os
import re
import resource
import select
import socket
import statistics
import subprocess
import sys
import tempfile
import time

from process_util import stop_process

BUILD = os.environ.get("CV_BUILD_DIR") or os.path.join(os.path.dirname(__file__), "..", "build")
CONVERGED = os.path.join(BUILD, "daemon", "converged")

# The documented defaults (CONFIG.md): the test runs the daemon with them.
PER_IP = 32
HEADER_S = 5.0
FLOOD = 1000
GETS = 50
GET_BOUND_S = 2.0
HALF_HEADER = b"GET /api/jobs HTTP/1.1\r\nHost: 127.0.0.1\r\nUser-Agent: half"

failures = []


def check(ok, what):
    if not ok:
        failures.append(what)
        print("FAIL: " + what, flush=True)


def raise_own_fd_limit(need):
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft >= need:
        return
    if hard != resource.RLIM_INFINITY and hard < need:
        print(f"SKIP: the test needs {need} file descriptors, RLIMIT_NOFILE hard is {hard}")
        sys.exit(77)
    resource.setrlimit(resource.RLIMIT_NOFILE, (need, hard))


class Daemon:
    """converged on loopback with a fresh state folder; args are extra flags."""

    def __init__(self, work, name, args=(), limits=None):
        self.log_path = os.path.join(work, name + ".log")
        self.log = open(self.log_path, "w")
        pre = (lambda: resource.setrlimit(resource.RLIMIT_NOFILE, limits)) if limits else None
        self.proc = subprocess.Popen(
            [CONVERGED, "--state", os.path.join(work, name), "--workers-listen", "127.0.0.1:0",
             "--http", "127.0.0.1:0", *args],
            stderr=self.log, stdin=subprocess.DEVNULL, preexec_fn=pre)
        self.port = None

    def wait_port(self):
        for _ in range(200):
            m = re.search(r"\(http port (\d+)\)", self.text())
            if m:
                self.port = int(m.group(1))
                return True
            if self.proc.poll() is not None:
                return False
            time.sleep(0.05)
        return False

    def text(self):
        with open(self.log_path) as f:
            return f.read()

    def stop(self):
        """SIGTERM; returns the exit status (non-zero on a sanitizer's report)."""
        return stop_process(self.proc, self.log)

    def stop_cleanly(self, what):
        code = self.stop()
        check(code == 0 and "runtime error" not in self.text(),
              f"{what}: the daemon did not stop cleanly ({code}): {self.text()[-2000:]}")


def connect_from(source, port):
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind((source, 0))
    s.settimeout(2.0)
    s.connect(("127.0.0.1", port))
    return s


def open_flood(port):
    """FLOOD connections from 127.0.0.2, each with half a header sent.
    Returns (open sockets with their start times, how many failed at once)."""
    held, refused = [], 0
    for _ in range(FLOOD):
        s = None
        try:
            s = connect_from("127.0.0.2", port)
            s.sendall(HALF_HEADER)
            held.append((s, time.monotonic()))
        except OSError:
            refused += 1
            if s:
                s.close()
    return held, refused


def closed_by_server(s):
    """1 if the server closed s (EOF or reset), without blocking."""
    p = select.poll()  # not select(): the flood's descriptors go past FD_SETSIZE
    p.register(s, select.POLLIN)
    if not p.poll(0):
        return False
    try:
        return s.recv(4096) == b""  # bytes would be a response: still open
    except OSError:
        return True


def timed_get(port):
    t = time.monotonic()
    try:
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=GET_BOUND_S)
        c.request("GET", "/api/jobs")
        r = c.getresponse()
        r.read()
        c.close()
        return r.status, time.monotonic() - t
    except OSError as e:
        return repr(e), time.monotonic() - t


def polls_while_flooded(port):
    """GETS requests from 127.0.0.1, each answered 200 within the bound."""
    times, bad = [], []
    for i in range(GETS):
        status, dt = timed_get(port)
        times.append(dt)
        if status != 200 or dt > GET_BOUND_S:
            bad.append(f"GET {i + 1}: {status} after {dt:.2f} s")
            if len(bad) >= 5:  # the old code's failure: no need to wait out all 50
                break
    times.sort()
    print(f"127.0.0.1 GETs during the flood: {len(times)}, min {1e3 * times[0]:.1f} ms, "
          f"median {1e3 * statistics.median(times):.1f} ms, "
          f"p95 {1e3 * times[int(0.95 * (len(times) - 1))]:.1f} ms, max {1e3 * times[-1]:.1f} ms",
          flush=True)
    check(not bad, f"{len(bad)} of {len(times)} GETs from 127.0.0.1 failed or took over "
          f"{GET_BOUND_S} s: {bad}")


def keepalive_after_one_request(port):
    """A connection from 127.0.0.4 that makes one request, reads the answer
    and sends nothing more."""
    s = connect_from("127.0.0.4", port)
    s.sendall(b"GET /api/jobs HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    data = b""
    while b"\r\n\r\n" not in data:
        data += s.recv(4096)
    head, _, body = data.partition(b"\r\n\r\n")
    length = int(re.search(rb"(?i)content-length: *(\d+)", head).group(1))
    while len(body) < length:
        body += s.recv(4096)
    check(head.startswith(b"HTTP/1.1 200"), f"keep-alive request: {head[:40]!r}")
    return s, time.monotonic()


def wait_all_closed(flood, trickle, idle):
    """Until the flood's connections, the trickling one and the idle
    kept-alive one are closed by the server (or a generous bound passes);
    the trickle sends a byte every half second meanwhile. Returns each
    one's seconds from its start to its close (None: still open)."""
    pending = {id(s): (s, t0) for s, t0 in flood + [trickle, idle]}
    closed = {}
    bound = time.monotonic() + HEADER_S + 6.0
    next_byte = time.monotonic()
    while pending and time.monotonic() < bound:
        if id(trickle[0]) in pending and time.monotonic() >= next_byte:
            try:
                trickle[0].send(b"a")
            except OSError:
                pass
            next_byte += 0.5
        p = select.poll()
        by_fd = {}
        for s, _ in pending.values():
            p.register(s, select.POLLIN)
            by_fd[s.fileno()] = s
        for fd, _ in p.poll(100):
            s = by_fd[fd]
            if closed_by_server(s):
                closed[id(s)] = time.monotonic() - pending.pop(id(s))[1]
    return {key: closed.get(key) for key in closed.keys() | pending.keys()}


def flood_scenario(work):
    d = Daemon(work, "flood")
    try:
        if not d.wait_port():
            check(False, "the daemon did not start: " + d.text())
            return
        port = d.port
        status, _ = timed_get(port)
        check(status == 200, f"GET before the flood: {status}")
        trickle = (connect_from("127.0.0.3", port), time.monotonic())
        trickle[0].sendall(b"GET /api/jobs HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
        idle = keepalive_after_one_request(port)
        t0 = time.monotonic()
        flood, refused = open_flood(port)
        print(f"127.0.0.2: {FLOOD} half-sent requests opened in {time.monotonic() - t0:.2f} s "
              f"({refused} failed at once)", flush=True)
        polls_while_flooded(port)
        # The GETs were answered, so every flood connection queued before
        # them was accepted: those still open are the ones the daemon holds.
        still = [(s, t) for s, t in flood if not closed_by_server(s)]
        print(f"127.0.0.2: {len(still)} connections still open after the GETs "
              f"(per-address limit {PER_IP})", flush=True)
        check(0 < len(still) <= PER_IP,
              f"{len(still)} half-sent connections held, expected 1 to {PER_IP}")
        ages = wait_all_closed(still, trickle, idle)
        late = [a for a in ages.values() if a is None]
        check(not late, f"{len(late)} connections still open {HEADER_S + 6:.0f} s after they "
              f"started (header deadline {HEADER_S} s)")
        held_ages = sorted(ages[id(s)] for s, _ in still if ages[id(s)] is not None)
        if held_ages:
            print(f"held half-sent connections closed {held_ages[0]:.2f} to {held_ages[-1]:.2f} s "
                  f"after they started", flush=True)
            check(held_ages[0] >= HEADER_S - 1.0,
                  f"a half-sent connection was closed after {held_ages[0]:.2f} s, before the "
                  f"{HEADER_S} s header deadline")
        t_age, i_age = ages[id(trickle[0])], ages[id(idle[0])]
        check(t_age is not None, "a connection trickling its header a byte at a time was kept")
        check(i_age is not None, "an idle kept-alive connection was kept past the header deadline")
        if t_age is not None and i_age is not None:
            print(f"trickling connection closed after {t_age:.2f} s, idle kept-alive one "
                  f"{i_age:.2f} s after its answer", flush=True)
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=GET_BOUND_S)
        try:
            c.request("GET", "/metrics")
            metrics = c.getresponse().read().decode()
        except OSError as e:
            metrics = repr(e)
        m = re.search(r"^converged_http_header_timeouts_total (\d+)$", metrics, re.M)
        check(m and int(m.group(1)) >= len(still) + 2,
              f"metrics do not count the {len(still) + 2} header timeouts: "
              f"{m.group(0) if m else metrics[-300:]}")
        for s, _ in flood + [trickle, idle]:
            s.close()
        check(d.proc.poll() is None, "the daemon exited during the flood")
    finally:
        d.stop_cleanly("flood")


def flags_honoured(work):
    """The limits from the command line: 2 connections from an address, the
    third closed at once; the deadline at 1 s."""
    d = Daemon(work, "flags", ["--max-http-connections-per-ip", "2",
                               "--http-header-timeout-ms", "1000"])
    try:
        if not d.wait_port():
            check(False, "the daemon with limit flags did not start: " + d.text())
            return
        socks = [connect_from("127.0.0.5", d.port) for _ in range(3)]
        t0 = time.monotonic()
        for s in socks:
            try:
                s.sendall(HALF_HEADER)
            except OSError:
                pass
        ages = {}
        while len(ages) < 3 and time.monotonic() < t0 + 5:
            for i, s in enumerate(socks):
                if i not in ages and closed_by_server(s):
                    ages[i] = time.monotonic() - t0
            time.sleep(0.02)
        found = sorted(ages.values())
        print(f"--max-http-connections-per-ip 2 --http-header-timeout-ms 1000: 3 connections "
              f"closed after {', '.join(f'{a:.2f}' for a in found)} s", flush=True)
        check(len(found) == 3 and found[0] < 0.5 and 0.5 <= found[1] and found[2] < 3.0,
              f"per-address limit 2 and a 1 s deadline from the flags: closes after {found}")
        for s in socks:
            s.close()
    finally:
        d.stop_cleanly("flags")


def start_refused(work, name, args, limits, needles):
    d = Daemon(work, name, args, limits)
    try:
        code = d.proc.wait(10)
    except subprocess.TimeoutExpired:
        code = None
    text = d.text()
    d.stop()
    check(code not in (None, 0), f"{name}: the daemon started ({code}): {text}")
    for n in needles:
        check(n in text, f"{name}: the refusal does not name {n!r}: {text}")


def soft_limit_of(pid):
    with open(f"/proc/{pid}/limits") as f:
        for line in f:
            if line.startswith("Max open files"):
                return int(line.split()[3])
    return -1


def start_checks(work):
    hard = resource.getrlimit(resource.RLIMIT_NOFILE)[1]
    if hard != resource.RLIM_INFINITY and hard < 4096:
        print(f"(fd-limit checks left out: RLIMIT_NOFILE hard {hard} < 4096)")
    else:
        start_refused(work, "fds", ["--max-http-connections", "4000"], (256, 4096),
                      ["max_http_connections", "4096"])
        d = Daemon(work, "raised", (), (256, 4096))
        try:
            check(d.wait_port(), "with a soft fd limit of 256 the daemon did not start: " + d.text())
            soft = soft_limit_of(d.proc.pid)
            print(f"soft RLIMIT_NOFILE 256 raised to {soft} for the default limits", flush=True)
            check(soft >= 2 * 1024 + 1024 + 64, f"the soft fd limit was not raised: {soft}")
        finally:
            d.stop_cleanly("raised")
    start_refused(work, "per-ip", ["--max-http-connections", "16",
                                   "--max-http-connections-per-ip", "32"], None,
                  ["max_http_connections_per_ip", "max_http_connections"])


def main():
    raise_own_fd_limit(FLOOD + 256)
    with tempfile.TemporaryDirectory() as work:
        flood_scenario(work)
        flags_honoured(work)
        start_checks(work)
    if failures:
        print(f"test_http_limits: {len(failures)} failed")
        return 1
    print("test_http_limits: all passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
