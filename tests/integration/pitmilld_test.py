"""pitmilld_test — helpers for the integration tests that drive the real
pitmilld over its real socket: a daemon in a scratch directory, protocol
connections, and the ok/FAIL/skip/RESULT lines tests/run adds up.

Not executable itself: tests/run runs only the executable scripts next to
it, which import this module.
"""
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

BUILD = os.environ.get("PITMILL_BUILD", os.path.abspath("build"))
SOURCE = os.environ.get("PITMILL_SOURCE", os.path.abspath("."))
PITMILLD = os.path.join(BUILD, "pitmilld")
PITMILL = os.path.join(BUILD, "pitmill")
SIM = os.path.join(BUILD, "pitmill-sim")


class Results:
    def __init__(self):
        self.passed = self.failed = self.skipped = 0
        self.current = None
        self.problems = []

    def run(self, fn, *args):
        name = fn.__name__
        self.problems = []
        started = time.monotonic()
        try:
            outcome = fn(*args)
        except SkipTest as s:
            print("skip %s: %s" % (name, s), flush=True)
            self.skipped += 1
            return
        except Exception as e:  # a crash in a test is its failure
            import traceback
            self.problems.append("exception: %r\n%s" % (e, traceback.format_exc()))
            outcome = None
        if self.problems:
            print("FAIL %s: %s" % (name, "; ".join(self.problems)), flush=True)
            self.failed += 1
        else:
            print("ok %s  (%.1fs)" % (name, time.monotonic() - started), flush=True)
            self.passed += 1
        return outcome

    def expect(self, cond, what):
        if not cond:
            self.problems.append(what)
        return cond

    def finish(self):
        print("RESULT %d %d %d" % (self.passed, self.failed, self.skipped), flush=True)
        sys.exit(0 if self.failed == 0 else 1)


class SkipTest(Exception):
    pass


class Conn:
    """One protocol connection: hello, requests, replies, events."""

    def __init__(self, path, timeout=10.0):
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.settimeout(timeout)
        self.sock.connect(path)
        self.buf = b""
        self.next_id = 1
        self.events = []
        self.hello = self.recv()

    def close(self):
        self.sock.close()

    def send_raw(self, data, fds=None):
        if fds:
            socket.send_fds(self.sock, [data], fds)
        else:
            self.sock.sendall(data)

    def recv(self, timeout=None):
        """The next message, or None at end of stream."""
        if timeout is not None:
            self.sock.settimeout(timeout)
        while b"\n" not in self.buf:
            chunk = self.sock.recv(1 << 20)
            if not chunk:
                return None
            self.buf += chunk
        line, self.buf = self.buf.split(b"\n", 1)
        return json.loads(line)

    def call(self, cmd, fds=None, **args):
        rid = self.next_id
        self.next_id += 1
        msg = dict(args, id=rid, cmd=cmd)
        self.send_raw((json.dumps(msg) + "\n").encode(), fds)
        while True:
            m = self.recv()
            if m is None:
                raise ConnectionError("pitmilld closed the connection")
            if m.get("id") == rid:
                return m
            if m.get("class") == "event":
                self.events.append(m)

    def next_event(self, timeout=30.0):
        if self.events:
            return self.events.pop(0)
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            try:
                m = self.recv(timeout=left)
            except socket.timeout:
                return None
            if m is None or m.get("class") == "event":
                return m

    def wait_hold_complete(self, timeout=30.0):
        """Waits until the machine reports a feed hold finished (GRBL Hold:0).
        A hold decelerates along the path first, and pits finished during
        the deceleration are real: count pits only after this."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.call("status")["machine"].get("hold_complete") is True:
                return True
            time.sleep(0.05)
        return False

    def wait_job_state(self, job, states, timeout=60.0):
        """Watches events (after a `watch`) until job reaches one of states.
        Events that arrived before the first reply are older than the state
        it shows (a stop's own events before a resume, say) and are dropped."""
        deadline = time.monotonic() + timeout
        reply = self.call("job", job=job)
        if reply.get("ok") and reply["job"]["state"] in states:
            return reply["job"]
        self.events.clear()
        while time.monotonic() < deadline:
            reply = self.call("job", job=job)
            if reply.get("ok") and reply["job"]["state"] in states:
                return reply["job"]
            ev = self.next_event(timeout=min(2.0, max(0.1, deadline - time.monotonic())))
            if ev and ev.get("event") == "job" and ev["job"]["id"] == job and ev["job"]["state"] in states:
                return ev["job"]
        return None


class Daemon:
    """pitmilld in a scratch directory with its own config, socket and spool."""

    def __init__(self, extra_config="", tmp=None, keep=False):
        self.tmp = tmp or tempfile.mkdtemp(prefix="pitmilld-test-")
        os.chmod(self.tmp, 0o755)
        self.socket = os.path.join(self.tmp, "pitmill.sock")
        self.spool = os.path.join(self.tmp, "spool")
        self.config = os.path.join(self.tmp, "pitmill.conf")
        self.log = os.path.join(self.tmp, "pitmilld.log")
        self.extra = extra_config
        self.proc = None
        self.write_config()

    def write_config(self, extra=None):
        """The test config: its own socket and spool, no groups, and a machine
        profile of GRBL's defaults with a spindle fast enough for wood."""
        if extra is not None:
            self.extra = extra
        profile = os.path.join(self.tmp, "test.machine")
        with open(os.path.join(SOURCE, "etc", "machines", "grbl-default.machine")) as f:
            text = f.read()
        with open(profile, "w") as f:
            f.write(text.replace("spindle_max = 1000", "spindle_max = 24000"))
        with open(self.config, "w") as f:
            f.write("[daemon]\nsocket = %s\nspool = %s\nsubmit_group =\noperator_group =\n" % (self.socket, self.spool))
            # Tests that cut several jobs do not change plates: the plate
            # cycle's own test turns it on.
            f.write("[job]\nplate_cycle = no\n")
            f.write("[machine]\nprofile = %s\n" % profile)
            f.write(self.extra)

    def start(self, wait=True):
        logf = open(self.log, "ab")
        self.proc = subprocess.Popen([PITMILLD, "--config", self.config, "--foreground"], stdout=logf,
                                     stderr=logf, stdin=subprocess.DEVNULL)
        logf.close()
        if wait:
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:
                if self.proc.poll() is not None:
                    raise RuntimeError("pitmilld exited with %d: %s" % (self.proc.returncode, self.log_text(4000)))
                try:
                    Conn(self.socket, timeout=5).close()
                    return self
                except OSError:
                    time.sleep(0.05)
            raise RuntimeError("pitmilld did not start listening: " + self.log_text(4000))
        return self

    def alive(self):
        return self.proc is not None and self.proc.poll() is None

    def connect(self):
        return Conn(self.socket)

    def stop(self, sig=signal.SIGTERM, timeout=20):
        if not self.proc:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        rc = self.proc.returncode
        self.proc = None
        return rc

    def log_text(self, tail=None):
        try:
            with open(self.log, errors="replace") as f:
                text = f.read()
        except OSError:
            return ""
        return text[-tail:] if tail else text

    def cleanup(self):
        self.stop()
        shutil.rmtree(self.tmp, ignore_errors=True)


def make_png(path, width=64, height=64):
    """A small greyscale gradient PNG written with the standard library."""
    import struct
    import zlib
    rows = b"".join(b"\x00" + bytes((x * 255 // max(1, width - 1)) ^ (y * 4 & 0xff) for x in range(width))
                    for y in range(height))

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xffffffff)
    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(png)
    return png


# ---------------------------------------------------------------- pit logs against plans

PIT_TOL = 0.002  # pitmill-sim's pit log prints three decimals


def planned_pits(spool, job):
    """The job's planned pits deep enough to plunge (deeper than a step)."""
    with open(os.path.join(spool, "jobs", str(job), "plan.json")) as f:
        return [p for p in json.load(f)["pits"] if p["depth"] >= 0.0005]


def read_pit_log(path):
    """pitmill-sim's pit log: (x, y, bottom z) per plunge, work coordinates."""
    with open(path) as f:
        return [tuple(map(float, line.split()[:3])) for line in f if line.strip()]


def check_pits_against_plan(T, spool, job, log, what):
    """Every planned pit in the simulator's log at its depth, none deeper,
    no plunge off the plan; prints how many were drilled more than once and
    returns the number of extra plunges."""
    plan = planned_pits(spool, job)
    hits = [[] for _ in plan]
    stray = []
    by_cell = {}
    for i, p in enumerate(plan):
        by_cell.setdefault((round(p["x"]), round(p["y"])), []).append(i)
    for d in log:
        found = None
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for i in by_cell.get((round(d[0]) + dx, round(d[1]) + dy), ()):
                    if abs(plan[i]["x"] - d[0]) < PIT_TOL and abs(plan[i]["y"] - d[1]) < PIT_TOL:
                        found = i
        if found is None:
            stray.append(d)
        else:
            hits[found].append(-d[2])
    missing = [i for i, h in enumerate(hits) if not any(abs(z - plan[i]["depth"]) < PIT_TOL for z in h)]
    deeper = [i for i, h in enumerate(hits) if any(z > plan[i]["depth"] + PIT_TOL for z in h)]
    redrilled = sum(max(0, len(h) - 1) for h in hits)
    print("# %s, %d planned pits, %d plunges: %d pits drilled more than once (%d extra plunges)"
          % (what, len(plan), len(log), sum(len(h) > 1 for h in hits), redrilled), flush=True)
    T.expect(not missing, "every planned pit at its depth: %d missing, first %r"
             % (len(missing), [(plan[i], hits[i]) for i in missing[:3]]))
    T.expect(not deeper, "no pit deeper than planned: %r" % [(plan[i], hits[i]) for i in deeper[:3]])
    T.expect(not stray, "no plunge off the plan: %r" % stray[:3])
    return redrilled
