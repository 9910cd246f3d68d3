"""web_test — helpers for the tests of pitmill-web (the browser console):
a pitmill-web in front of a scratch pitmilld (pitmilld_test.Daemon), a
pitmill-sim for it to drive, an HTTP client that keeps the session cookie
and CSRF token like the page does, and a users file with yescrypt hashes
made by pitmill-web --hash-password.

Not executable itself: the web_* scripts beside it import it.
"""
import http.cookiejar
import json
import os
import socket
import subprocess
import time
import urllib.error
import urllib.parse
import urllib.request

from pitmilld_test import BUILD, SIM

# PITMILL_WEB_PROGRAM: another build of it (an ASan one, say) against this build's daemon
WEB = os.environ.get("PITMILL_WEB_PROGRAM") or os.path.join(BUILD, "pitmill-web")


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def hash_password(password):
    return subprocess.run([WEB, "--hash-password"], input=password + "\n", capture_output=True, text=True,
                          check=True).stdout.strip()


def write_users(path, users):
    """users: {name: (role, password)}"""
    with open(path, "w") as f:
        f.write("# pitmill-web accounts: NAME:ROLE:HASH\n")
        for name, (role, password) in users.items():
            f.write("%s:%s:%s\n" % (name, role, hash_password(password)))


class Web:
    """pitmill-web on a free loopback port (or `listen`), logging to a file."""

    def __init__(self, daemon, *args, listen=None):
        self.port = free_port()
        self.listen = listen or "127.0.0.1:%d" % self.port
        self.host = self.listen.rsplit(":", 1)[0].strip("[]")
        if self.host in ("0.0.0.0", "::", ""):
            self.host = "127.0.0.1"
        self.url = "http://%s:%d" % (self.host, self.port)
        self.log = os.path.join(daemon.tmp, "pitmill-web-%d.log" % self.port)
        self.args = ["--socket", daemon.socket, "--spool", daemon.spool, "--listen", self.listen] + list(args)
        self.proc = None

    def start(self):
        logf = open(self.log, "ab")
        self.proc = subprocess.Popen([WEB] + self.args, stdout=logf, stderr=logf, stdin=subprocess.DEVNULL)
        logf.close()
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError("pitmill-web exited with %d: %s" % (self.proc.returncode, self.log_text()))
            try:
                socket.create_connection((self.host, self.port), timeout=1).close()
                return self
            except OSError:
                time.sleep(0.05)
        raise RuntimeError("pitmill-web did not listen: " + self.log_text())

    def stop(self):
        if self.proc and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        rc = self.proc.returncode if self.proc else None
        self.proc = None
        return rc

    def rss_kib(self):
        with open("/proc/%d/status" % self.proc.pid) as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
        return None

    def log_text(self):
        try:
            with open(self.log, errors="replace") as f:
                return f.read()[-4000:]
        except OSError:
            return ""


class Browserless:
    """An HTTP client that behaves like the page: a cookie jar, and the
    session's CSRF token on every POST (unless told not to)."""

    def __init__(self, base):
        self.base = base
        self.jar = http.cookiejar.CookieJar()
        self.opener = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(self.jar))
        self.csrf = None

    def request(self, method, path, body=None, headers=None, csrf=True):
        """(HTTP status, decoded JSON body or raw bytes)"""
        h = dict(headers or {})
        if method != "GET" and csrf and self.csrf:
            h["X-CSRF-Token"] = self.csrf
        if isinstance(body, (dict, list)):
            body = json.dumps(body).encode()
            h.setdefault("Content-Type", "application/json")
        req = urllib.request.Request(self.base + path, data=body, method=method, headers=h)
        try:
            with self.opener.open(req, timeout=30) as r:
                status, data, ctype = r.status, r.read(), r.headers.get("Content-Type", "")
        except urllib.error.HTTPError as e:
            status, data, ctype = e.code, e.read(), e.headers.get("Content-Type", "")
        return status, json.loads(data) if ctype.startswith("application/json") else data

    def session(self):
        status, s = self.request("GET", "/api/session")
        if status == 200:
            self.csrf = s["csrf"]
        return s

    def login(self, user, password):
        self.session()
        status, r = self.request("POST", "/api/login", {"user": user, "password": password})
        if status == 200:
            self.csrf = r["csrf"]
        return status, r

    def submit(self, png, **params):
        q = urllib.parse.urlencode({"params": json.dumps(params)})
        return self.request("POST", "/api/submit?" + q, png, {"Content-Type": "image/png"})


def start_sim(tmp, speed=40, extra=()):
    """pitmill-sim on a pty linked at tmp/ttySIM; returns (process, tty,
    pit log, real-time byte log)."""
    tty = os.path.join(tmp, "ttySIM")
    pit_log = os.path.join(tmp, "sim-pits.log")
    rt_log = os.path.join(tmp, "sim-rt.log")
    sim = subprocess.Popen([SIM, "--speed", str(speed), "--pit-log", pit_log, "--rt-log", rt_log, "--link", tty]
                           + list(extra), stdout=subprocess.DEVNULL, stderr=open(os.path.join(tmp, "sim.log"), "wb"))
    for _ in range(200):
        if os.path.exists(tty):
            break
        time.sleep(0.02)
    return sim, tty, pit_log, rt_log
