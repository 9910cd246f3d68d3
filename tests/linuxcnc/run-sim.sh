#!/bin/bash
# run-sim.sh DIR PORT — starts the headless LinuxCNC of sim.ini in DIR, with
# linuxcncrsh listening on PORT, and stays in the foreground until LinuxCNC
# exits (SIGTERM or SIGINT to this script shuts it down cleanly).
#
# LinuxCNC's user-space realtime (rtapi_app, setuid root) runs POSIX
# non-realtime threads as an ordinary user, but as root it refuses
# ("Refusing to run as root without fallback UID specified"). So as root
# this script runs LinuxCNC as the throwaway system user pitmill-lcnc
# (created with useradd the first time); as anyone else it runs as that
# user. DIR is created, the configuration copied into it and given to that
# user, so LinuxCNC can write its var file, position file and the pit
# samples (pits.samples, see sim.hal) there. Only one LinuxCNC runs per
# machine (its NML shared memory has fixed keys): a second run-sim.sh
# waits for the first on /tmp/pitmill-linuxcnc.lock.
set -eu
dir=$1 port=$2
here=$(cd "$(dirname "$0")" && pwd)
user=pitmill-lcnc

mkdir -p "$dir"
cp "$here/sim.ini" "$here/sim.hal" "$here/sim.tbl" "$here/sample-pits.sh" "$dir/"
sed -i "s/^DISPLAY = linuxcncrsh\$/DISPLAY = linuxcncrsh --port $port/" "$dir/sim.ini"
: >"$dir/sim.var"

run=()
if [ "$(id -u)" -eq 0 ]; then
	if ! id "$user" >/dev/null 2>&1; then
		useradd --system --create-home --home-dir "/var/tmp/$user" --shell /usr/sbin/nologin "$user"
	fi
	chown -R "$user:" "$dir"
	chmod 0755 "$dir"
	home=$(getent passwd "$user" | cut -d: -f6)
	run=(setpriv --reuid="$user" --regid="$user" --init-groups env HOME="$home" USER="$user" LOGNAME="$user")
fi

exec 9>/tmp/pitmill-linuxcnc.lock
flock 9
cd "$dir"
exec "${run[@]}" linuxcnc "$dir/sim.ini"
