#!/usr/bin/python3
"""submit.py — submit an image to pitmilld and watch the job to its end,
with nothing but Python's standard library.

    examples/submit.py IMAGE [--socket PATH] [--pits N] [--size WxH]

The image travels as an open file descriptor (socket.send_fds, SCM_RIGHTS):
pitmilld never opens a path a client names. The protocol is
docs/protocol.md: one JSON object per line; requests carry an "id" the
reply repeats; events have "class": "event".

It exits as `pitmill submit --wait` does (pitmill(1), EXIT STATUS): 0 only
when the job completed; 5 failed, 7 stopped on a fault (it waits for
`pitmill resume`), 8 cancelled, 9 waiting for a person (approval).
"""
import argparse
import json
import os
import socket
import sys

# The states a wait ends in, and the exit status each gives (client/commands.h).
EXIT_STATUS = {"completed": 0, "failed": 5, "stopped": 7, "cancelled": 8, "awaiting_approval": 9}


class Pitmilld:
    def __init__(self, path):
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.connect(path)
        self.file = self.sock.makefile("rb")
        self.next_id = 1
        self.hello = self.read()

    def read(self):
        line = self.file.readline()
        if not line:
            raise ConnectionError("pitmilld closed the connection")
        return json.loads(line)

    def call(self, cmd, fds=(), **args):
        rid, self.next_id = self.next_id, self.next_id + 1
        data = (json.dumps(dict(args, id=rid, cmd=cmd)) + "\n").encode()
        if fds:
            socket.send_fds(self.sock, [data], list(fds))
        else:
            self.sock.sendall(data)
        while True:
            msg = self.read()
            if msg.get("id") == rid:
                if not msg["ok"]:
                    raise RuntimeError("%s: %s" % (msg["error"]["code"], msg["error"]["message"]))
                return msg
            # events that arrive before the reply are simply printed
            show(msg)


def show(event):
    if event.get("event") == "job":
        job = event["job"]
        print("job %d: %s %s" % (job["id"], job["state"], job["reason"]))
    elif event.get("event") == "progress":
        p = event["progress"]
        if "fraction" in p:
            print("job %d: %s %.0f%%" % (event["job"], p["stage"], 100 * p["fraction"]))
        else:
            print("job %d: %d/%d pits" % (event["job"], p["pits_done"], p["pits_total"]))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("image")
    ap.add_argument("--socket", default=os.environ.get("PITMILL_SOCKET", "/run/pitmill/pitmill.sock"))
    ap.add_argument("--pits", type=int)
    ap.add_argument("--size")
    a = ap.parse_args()
    d = Pitmilld(a.socket)
    d.call("watch")  # subscribe first, so no state change is missed
    params = {k: v for k, v in (("pits", a.pits), ("size", a.size)) if v is not None}
    with open(a.image, "rb") as f:
        job = d.call("submit", fds=[f.fileno()], image_fd=True, name=os.path.basename(a.image), **params)["job"]
    print("submitted job %d" % job)
    status = d.call("status")
    if status["queue"]["paused"] or status["queue"].get("plate_used_by"):
        print("the job waits: %s" % status["next"])
    state = d.call("job", job=job)["job"]["state"]
    while state not in EXIT_STATUS:
        event = d.read()
        show(event)
        if event.get("event") == "job" and event["job"]["id"] == job:
            state = event["job"]["state"]
    return EXIT_STATUS[state]


if __name__ == "__main__":
    sys.exit(main())
