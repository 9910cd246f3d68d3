#!/bin/sh
# status.sh — talk to pitmilld with nothing but socat: print the hello and
# the status, then (with -w) follow events until interrupted.
#
#   examples/status.sh [-w] [SOCKET]
#
# Each request is one line of JSON (docs/protocol.md).
follow=
[ "${1:-}" = -w ] && { follow=1; shift; }
sock=${1:-${PITMILL_SOCKET:-/run/pitmill/pitmill.sock}}
if [ -n "$follow" ]; then
	{ echo '{"id":1,"cmd":"watch"}'; cat; } | socat - UNIX-CONNECT:"$sock"
else
	echo '{"id":1,"cmd":"status"}' | socat -t 2 - UNIX-CONNECT:"$sock"
fi
