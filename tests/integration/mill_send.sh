#!/usr/bin/env bash
# mill_send.sh — `pitmill send` against a real pitmill-sim process on a pty:
# a clean run, a check-mode rejection, Ctrl-C as a safe stop, a hung controller,
# a port already in use, bad options.
set -u
B=${PITMILL_BUILD:-build}
dir=$(mktemp -d /tmp/pitmill-send-XXXXXX)
pass=0 fail=0 sim=
cleanup() { [ -n "$sim" ] && kill "$sim" 2>/dev/null && wait "$sim" 2>/dev/null; rm -rf "$dir"; }
trap cleanup EXIT
ok() { echo "ok $1"; pass=$((pass + 1)); }
bad() { echo "FAIL $1: $2"; fail=$((fail + 1)); }

start_sim() {  # start_sim SPEED [ARGS...]: sets $sim, waits for the link
	local speed=$1; shift
	[ -n "$sim" ] && kill "$sim" 2>/dev/null && wait "$sim" 2>/dev/null
	"$B/pitmill-sim" --speed "$speed" --link "$dir/tty" --pit-log "$dir/pits" --stats "$dir/stats" "$@" >/dev/null 2>"$dir/sim.err" &
	sim=$!
	for _ in $(seq 50); do [ -e "$dir/tty" ] && return 0; sleep 0.1; done
	return 1
}
stop_sim() { kill "$sim" 2>/dev/null; wait "$sim" 2>/dev/null; sim=; }

program() {  # program N: N pits on a row
	echo "G21 G90 G94"; echo "M3 S10000"; echo "G0 Z1"
	for i in $(seq "$1"); do printf 'G0 X%d.5 Y2\nG1 Z-0.2 F300\nG0 Z1\n' "$i"; done
	echo "M5"; echo "M2"
}

program 40 >"$dir/ok.nc"
start_sim 100
out=$("$B/pitmill" send "$dir/ok.nc" --device "$dir/tty" --check 2>"$dir/err"); rc=$?
stop_sim
if [ $rc -eq 0 ] && grep -q "125 of 125 lines executed, 0 errors, 0 alarms" <<<"$out" && [ "$(wc -l <"$dir/pits")" -eq 40 ]; then
	ok send_streams_a_program
else
	bad send_streams_a_program "rc=$rc out=$out pits=$(wc -l <"$dir/pits") $(cat "$dir/err")"
fi

{ program 5; echo "G83 X1 Y1 Z-1 R1 Q0.5 F100"; } >"$dir/bad.nc"
start_sim 100
out=$("$B/pitmill" send "$dir/bad.nc" --device "$dir/tty" --check 2>"$dir/err"); rc=$?
stop_sim
if [ $rc -eq 1 ] && grep -q "line 21 'G83.*error:20" "$dir/err" && grep -q "nothing was cut" "$dir/err" && [ ! -s "$dir/pits" ]; then
	ok send_check_rejects_canned_cycle
else
	bad send_check_rejects_canned_cycle "rc=$rc $(cat "$dir/err")"
fi

program 300 >"$dir/long.nc"
start_sim 5
"$B/pitmill" send "$dir/long.nc" --device "$dir/tty" >"$dir/out" 2>"$dir/err" &
send=$!
sleep 1.5
kill -INT $send
wait $send; rc=$?
n=$(wc -l <"$dir/pits")
stop_sim
if [ $rc -eq 6 ] && grep -q "cancelled: machine idle, position kept" "$dir/err" && [ "$n" -lt 300 ] && grep -q "^alarms 0" "$dir/stats"; then
	ok send_ctrl_c_stops_safely
else
	bad send_ctrl_c_stops_safely "rc=$rc pits=$n $(cat "$dir/err")"
fi

# the controller hangs mid-job: the stall stops the run, and the cancel, which
# nothing answers, ends it too (no wait for ever)
start_sim 100 --stall-at 30 --stall-for 120
timeout 60 "$B/pitmill" send "$dir/ok.nc" --device "$dir/tty" >"$dir/out" 2>"$dir/err"; rc=$?
stop_sim
if [ $rc -eq 1 ] && grep -q "stopping safely" "$dir/err" && grep -q "controller is not answering" "$dir/err"; then
	ok send_ends_when_the_controller_hangs
else
	bad send_ends_when_the_controller_hangs "rc=$rc $(cat "$dir/err")"
fi

# one program per port: a second send (or any program holding a lock on the
# port) is refused with the holder named, and the running job goes on
program 120 >"$dir/mid.nc"
start_sim 20
"$B/pitmill" send "$dir/mid.nc" --device "$dir/tty" >"$dir/out1" 2>"$dir/err1" &
first=$!
sleep 1
"$B/pitmill" send "$dir/ok.nc" --device "$dir/tty" >"$dir/out" 2>"$dir/err"; rc=$?
wait $first; rc1=$?
stop_sim
if [ $rc -eq 1 ] && grep -q "in use by process $first (pitmill)" "$dir/err" && [ $rc1 -eq 0 ] && grep -q "^resets 0" "$dir/stats"; then
	ok send_refuses_a_port_in_use_and_the_job_goes_on
else
	bad send_refuses_a_port_in_use_and_the_job_goes_on "rc=$rc rc1=$rc1 $(cat "$dir/err" "$dir/err1")"
fi
start_sim 100
python3 -c 'import fcntl, os, sys, time
fd = os.open(sys.argv[1], os.O_RDWR | os.O_NOCTTY)
fcntl.flock(fd, fcntl.LOCK_EX)
open(sys.argv[2], "w").close()
time.sleep(30)' "$dir/tty" "$dir/locked" &
holder=$!
for _ in $(seq 100); do [ -e "$dir/locked" ] && break; sleep 0.1; done  # the lock is held (python starts slowly)
"$B/pitmill" send "$dir/ok.nc" --device "$dir/tty" >"$dir/out" 2>"$dir/err"; rc=$?
kill $holder; wait $holder 2>/dev/null
stop_sim
if [ $rc -eq 1 ] && grep -q "in use by process $holder (python3)" "$dir/err"; then
	ok send_names_another_program_locking_the_port
else
	bad send_names_another_program_locking_the_port "rc=$rc $(cat "$dir/err")"
fi

"$B/pitmill" send "$dir/ok.nc" --device "$dir/tty" --protocol fast 2>"$dir/err"; rc=$?
if [ $rc -eq 2 ] && grep -q "protocol = 'fast'" "$dir/err"; then ok send_rejects_bad_protocol; else bad send_rejects_bad_protocol "rc=$rc $(cat "$dir/err")"; fi
"$B/pitmill" send "$dir/ok.nc" 2>"$dir/err"; rc=$?
if [ $rc -eq 2 ] && grep -q -- "--device" "$dir/err"; then ok send_requires_device; else bad send_requires_device "rc=$rc"; fi
"$B/pitmill" send "$dir/missing.nc" --device /dev/null 2>"$dir/err"; rc=$?
if [ $rc -eq 1 ] && grep -q "cannot read" "$dir/err"; then ok send_reports_missing_program; else bad send_reports_missing_program "rc=$rc"; fi

echo "RESULT $pass $fail 0"
[ $fail -eq 0 ]
