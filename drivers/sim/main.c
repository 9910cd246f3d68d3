/*
 * main.c — pitmill-sim: a simulated GRBL 1.1 mill on a pseudo-terminal.
 *
 * It opens a pty pair, prints the slave's path on stdout (and links it to
 * --link PATH), and from then on behaves like a GRBL board on the other end
 * of a USB cable: banner, settings, 128-byte receive buffer, 15-block
 * planner, motion in simulated time (--speed K runs K times faster than the
 * real clock). What it models, and what not, is in sim.h's files and in
 * docs/design.md ("pitmill-sim").
 *
 * What it records: a pit log (--pit-log FILE, one line per plunge: X Y
 * bottom-Z simulated-seconds, work coordinates, flushed per line) and
 * counters (--stats FILE, written on SIGUSR1 and at exit, and printed at
 * exit): bytes lost to receive-buffer overflow, and the simulated time the
 * planner sat empty between two blocks — time the host should have used to
 * send the next line.
 *
 * The host side of a pty. The simulator closes its own copy of the slave,
 * so the master reports POLLHUP exactly while no host has the port open; the
 * transition to "open" is how --reset-on-open sees the DTR pulse that resets
 * an Arduino-based board when a port is opened. (A pty has no modem lines,
 * so DTR itself cannot be observed; a host that keeps the port open and
 * toggles DTR with TIOCMBIC is not detected.) While nobody has the port
 * open, the simulator sleeps in 10 ms polls, and its clock follows the real
 * one through them: a board whose host is gone runs on at full speed.
 *
 * The probe input: --probe-z MM puts a touch plate whose top is at machine Z
 * MM under the tool; a G38.2 that reaches it stops there and reports
 * [PRB:...:1], one that does not raises ALARM:5, as GRBL does. Without it no
 * probe ever touches.
 *
 * Faults, counted in G-code lines received (not '$' commands):
 * --drop-after N closes the connection (the master; the simulator exits),
 * --unplug-at N --unplug-for T pulls the cable of a board with its own
 * power supply: the master is closed (the host reads EIO) while the board
 * runs on with its position, and after T real seconds a new port appears
 * under --link (a replugged USB adapter gets a new tty),
 * --alarm-at N raises ALARM:1 (hard limit) at line N, --reset-at N resets
 * the board there (a 0x18 from another program: the port itself is taken
 * exclusively by the driver), --garble-ok-every N
 * turns every Nth `ok` into `oj`, --stall-at N --stall-for T stops the
 * controller (no reading, no answers, no motion) for T real seconds.
 */
#include "drivers/sim/sim.h"

#include "common/log.h"
#include "common/macro.h"

#include <fcntl.h>
#include <getopt.h>
#include <math.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <string.h>
#include <sys/signalfd.h>
#include <termios.h>
#include <time.h>

#define MAX_STEP_SECONDS 0.002
/* While moving, wake at least every 5 ms of machine time (real time / speed,
 * within 50 µs .. 1 ms), so blocks finish and lines are taken from the
 * receive buffer close to when the controller would. */
#define TICK_SIM_SECONDS 0.005

struct options {
	const char *link, *state, *pit_log, *stats, *rt_log;
	double speed, stall_for, unplug_for, probe_z;
	uint64_t drop_after, alarm_at, reset_at, garble_every, stall_at, unplug_at;
	bool reset_on_open, homing;
};

static double now_seconds(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static void usage(FILE *f)
{
	fprintf(f,
		"usage: pitmill-sim [OPTIONS]\n"
		"A simulated GRBL 1.1 mill on a pseudo-terminal; prints the terminal's path.\n\n"
		"  --link PATH            also make PATH a symlink to the terminal\n"
		"  --speed K              run K times faster than real time (default 1)\n"
		"  --state FILE           keep $$ settings and offsets in FILE (like EEPROM)\n"
		"  --homing               homing enabled ($22=1): power up in Alarm until $H or $X\n"
		"  --probe-z MM           a touch plate whose top is at machine Z MM (G38.2 stops on it;\n"
		"                         without one every probe misses: ALARM:5)\n"
		"  --pit-log FILE         one line per plunge: X Y bottom-Z simulated-seconds\n"
		"  --stats FILE           counters, written on SIGUSR1 and at exit\n"
		"  --rt-log FILE          arrival time (CLOCK_MONOTONIC us) of every real-time byte\n"
		"faults (N counts G-code lines received):\n"
		"  --drop-after N         close the connection after N lines\n"
		"  --alarm-at N           raise ALARM:1 (hard limit) at line N\n"
		"  --reset-at N           reset at line N, as a 0x18 from another program would\n"
		"  --garble-ok-every N    garble every Nth 'ok'\n"
		"  --stall-at N --stall-for T   stop answering for T seconds at line N\n"
		"  --unplug-at N --unplug-for T close the port at line N (the board runs on),\n"
		"                         a new one appears under --link T seconds later\n"
		"  --reset-on-open        reset (like DTR on an Arduino) whenever the port is opened\n");
}

static int parse_count(const char *opt, const char *v, uint64_t *ret)
{
	char *end;
	errno = 0;
	unsigned long long n = strtoull(v, &end, 10);
	if (errno || end == v || *end || v[0] == '-' || n == 0) {
		log_error(-EINVAL, "%s '%s': expected a whole number of at least 1", opt, v);
		return -EINVAL;
	}
	*ret = n;
	return 0;
}

static int parse_positive(const char *opt, const char *v, double lo, double hi, double *ret)
{
	char *end;
	errno = 0;
	double x = strtod(v, &end);
	if (errno || end == v || *end || !isfinite(x) || x < lo || x > hi) {
		log_error(-EINVAL, "%s '%s': expected a number from %g to %g", opt, v, lo, hi);
		return -EINVAL;
	}
	*ret = x;
	return 0;
}

static int parse_options(int argc, char **argv, struct options *o)
{
	enum { O_LINK = 256, O_SPEED, O_STATE, O_PITLOG, O_STATS, O_RTLOG, O_DROP, O_ALARM, O_RESET_AT, O_GARBLE,
	       O_STALL_AT, O_STALL_FOR, O_UNPLUG_AT, O_UNPLUG_FOR, O_RESET_OPEN, O_HOMING, O_PROBE_Z, O_HELP };
	static const struct option longopts[] = {
		{ "link", required_argument, NULL, O_LINK }, { "speed", required_argument, NULL, O_SPEED },
		{ "state", required_argument, NULL, O_STATE }, { "pit-log", required_argument, NULL, O_PITLOG },
		{ "stats", required_argument, NULL, O_STATS }, { "rt-log", required_argument, NULL, O_RTLOG },
		{ "drop-after", required_argument, NULL, O_DROP }, { "alarm-at", required_argument, NULL, O_ALARM },
		{ "reset-at", required_argument, NULL, O_RESET_AT },
		{ "garble-ok-every", required_argument, NULL, O_GARBLE },
		{ "stall-at", required_argument, NULL, O_STALL_AT }, { "stall-for", required_argument, NULL, O_STALL_FOR },
		{ "unplug-at", required_argument, NULL, O_UNPLUG_AT },
		{ "unplug-for", required_argument, NULL, O_UNPLUG_FOR },
		{ "reset-on-open", no_argument, NULL, O_RESET_OPEN }, { "homing", no_argument, NULL, O_HOMING },
		{ "probe-z", required_argument, NULL, O_PROBE_Z },
		{ "help", no_argument, NULL, O_HELP }, { 0 },
	};
	*o = (struct options){ .speed = 1, .probe_z = NAN };
	int c, r = 0;
	while ((c = getopt_long(argc, argv, "", longopts, NULL)) != -1 && r >= 0) {
		switch (c) {
		case O_LINK: o->link = optarg; break;
		case O_SPEED: r = parse_positive("--speed", optarg, 0.01, 1e6, &o->speed); break;
		case O_STATE: o->state = optarg; break;
		case O_PITLOG: o->pit_log = optarg; break;
		case O_STATS: o->stats = optarg; break;
		case O_RTLOG: o->rt_log = optarg; break;
		case O_DROP: r = parse_count("--drop-after", optarg, &o->drop_after); break;
		case O_ALARM: r = parse_count("--alarm-at", optarg, &o->alarm_at); break;
		case O_RESET_AT: r = parse_count("--reset-at", optarg, &o->reset_at); break;
		case O_GARBLE: r = parse_count("--garble-ok-every", optarg, &o->garble_every); break;
		case O_STALL_AT: r = parse_count("--stall-at", optarg, &o->stall_at); break;
		case O_STALL_FOR: r = parse_positive("--stall-for", optarg, 0.001, 3600, &o->stall_for); break;
		case O_UNPLUG_AT: r = parse_count("--unplug-at", optarg, &o->unplug_at); break;
		case O_UNPLUG_FOR: r = parse_positive("--unplug-for", optarg, 0.001, 3600, &o->unplug_for); break;
		case O_RESET_OPEN: o->reset_on_open = true; break;
		case O_HOMING: o->homing = true; break;
		case O_PROBE_Z: r = parse_positive("--probe-z", optarg, -1e4, 1e4, &o->probe_z); break;
		case O_HELP: usage(stdout); exit(0);
		default: usage(stderr); return -EINVAL;
		}
	}
	if (r < 0)
		return r;
	if (optind < argc) {
		log_error(-EINVAL, "unexpected argument '%s'", argv[optind]);
		return -EINVAL;
	}
	if (!!o->stall_at != (o->stall_for > 0)) {
		log_error(-EINVAL, "--stall-at and --stall-for go together");
		return -EINVAL;
	}
	if (!!o->unplug_at != (o->unplug_for > 0) || (o->unplug_at && !o->link)) {
		log_error(-EINVAL, "--unplug-at and --unplug-for go together, with --link (where the new port appears)");
		return -EINVAL;
	}
	return 0;
}

static void write_stats(const sim_t *sim, FILE *f)
{
	fprintf(f, "overflow_bytes %llu\nstarved_seconds %.4f\neeprom_writes_with_input %llu\ngcode_lines %llu\n"
		   "oks %llu\nerrors %llu\nalarms %llu\nresets %llu\nboots %llu\npits %llu\nsim_seconds %.3f\n",
		(unsigned long long)sim->overflow_bytes, sim->starved, (unsigned long long)sim->eeprom_writes_with_input,
		(unsigned long long)sim->gcode_lines,
		(unsigned long long)sim->oks, (unsigned long long)sim->errors, (unsigned long long)sim->alarms,
		(unsigned long long)sim->resets, (unsigned long long)sim->boots, (unsigned long long)sim->pits, sim->time);
}

static void save_stats(const sim_t *sim, const char *path)
{
	if (!path)
		return;
	char tmp[4096];
	snprintf(tmp, sizeof tmp, "%s.tmp", path);
	_cleanup_fclose_ FILE *f = fopen(tmp, "we");
	if (!f) {
		log_warning(-errno, "cannot write the stats file %s: %m", tmp);
		return;
	}
	write_stats(sim, f);
	if (fflush(f) == 0 && rename(tmp, path) < 0)
		log_warning(-errno, "cannot rename %s to %s: %m", tmp, path);
}

static int open_pty(int *ret_master, char *name, size_t namesz)
{
	int master, slave;
	char path[256];
	if (openpty(&master, &slave, path, NULL, NULL) < 0)
		return log_error(negative_errno(), "openpty: %m");
	/* raw from the start: no echo of what the host writes, no CR/LF games */
	struct termios t;
	tcgetattr(slave, &t);
	cfmakeraw(&t);
	tcsetattr(slave, TCSANOW, &t);
	close(slave);
	fcntl(master, F_SETFL, fcntl(master, F_GETFL) | O_NONBLOCK);
	fcntl(master, F_SETFD, FD_CLOEXEC);
	snprintf(name, namesz, "%s", path);
	*ret_master = master;
	return 0;
}

static int link_port(const char *link, const char *name)
{
	unlink(link);
	if (symlink(name, link) < 0)
		return log_error(-errno, "cannot link %s to %s: %m", link, name);
	return 0;
}

static bool host_present(int master)
{
	struct pollfd p = { .fd = master, .events = POLLIN };
	return poll(&p, 1, 0) >= 0 && !(p.revents & POLLHUP);
}

static void flush_output(sim_t *sim, int master)
{
	while (sim->out_len) {
		ssize_t n = write(master, sim->out, sim->out_len);
		if (n <= 0)
			return;
		memmove(sim->out, sim->out + n, sim->out_len - (size_t)n);
		sim->out_len -= (size_t)n;
	}
}

static void read_input(sim_t *sim, int master, FILE *rt_log)
{
	unsigned char buf[4096];
	for (;;) {
		ssize_t n = read(master, buf, sizeof buf);
		if (n <= 0)
			return;
		if (rt_log) {
			struct timespec ts;
			clock_gettime(CLOCK_MONOTONIC, &ts);
			unsigned long long us = (unsigned long long)ts.tv_sec * 1000000ull + (unsigned long long)ts.tv_nsec / 1000;
			for (ssize_t i = 0; i < n; i++)
				if (buf[i] == '!' || buf[i] == '~' || buf[i] == 0x18)
					fprintf(rt_log, "%llu %02x\n", us, buf[i]);
		}
		sim_receive(sim, buf, (size_t)n);
		sim_process_input(sim);
	}
}

static bool busy(const sim_t *sim)
{
	return sim->count || sim->answer_after_dwell || sim->state == SIM_HOME;
}

int main(int argc, char **argv)
{
	log_set_ident("pitmill-sim");
	struct options o;
	if (parse_options(argc, argv, &o) < 0)
		return 2;

	static sim_t sim;
	char err[512];
	sim_settings_defaults(&sim);
	if (o.state && sim_settings_load(&sim, o.state, err, sizeof err) < 0) {
		log_error(-EINVAL, "%s", err);
		return 1;
	}
	if (o.homing)
		sim.setting[22] = 1;
	sim.alarm_at = o.alarm_at;
	sim.reset_at = o.reset_at;
	sim.garble_every = o.garble_every;
	sim.stall_at = o.stall_at;
	sim.drop_after = o.drop_after;
	sim.unplug_at = o.unplug_at;
	sim.probe_z = o.probe_z;
	sim.empty_since = -1;
	_cleanup_fclose_ FILE *pit_log = NULL, *rt_log = NULL;
	if (o.pit_log && !(pit_log = fopen(o.pit_log, "we"))) {
		log_error(-errno, "cannot create the pit log %s: %m", o.pit_log);
		return 1;
	}
	if (o.rt_log && !(rt_log = fopen(o.rt_log, "we"))) {
		log_error(-errno, "cannot create the real-time log %s: %m", o.rt_log);
		return 1;
	}
	sim.pit_log = pit_log;

	sigset_t mask;
	sigemptyset(&mask);
	sigaddset(&mask, SIGTERM);
	sigaddset(&mask, SIGINT);
	sigaddset(&mask, SIGUSR1);
	sigprocmask(SIG_BLOCK, &mask, NULL);
	signal(SIGPIPE, SIG_IGN);
	_cleanup_close_ int sfd = signalfd(-1, &mask, SFD_CLOEXEC | SFD_NONBLOCK);
	if (sfd < 0)
		return log_error(negative_errno(), "signalfd: %m"), 1;

	_cleanup_close_ int master = -1;
	char name[256];
	if (open_pty(&master, name, sizeof name) < 0)
		return 1;
	if (o.link && link_port(o.link, name) < 0)
		return 1;
	printf("%s\n", name);
	fflush(stdout);

	if (!o.reset_on_open)
		sim_power_on(&sim);
	bool host = false, running = true;
	double last = now_seconds(), stall_until = 0, unplugged_until = 0, slept = 0;
	while (running) {
		double now = now_seconds();
		if (sim.stall_due && stall_until == 0)
			stall_until = now + o.stall_for;
		bool stalled = stall_until > 0 && now < stall_until;
		if (stall_until > 0 && !stalled) {
			stall_until = 0;
			sim.stall_due = false;
			sim.stall_at = 0;
			last = now;  /* a hung controller's clock stood still */
		}
		if (!stalled) {
			/* If the simulator itself was not scheduled for a while, its
			 * clock slows down rather than jumping: a real controller never
			 * pauses, and a jump would empty the planner in one step. The
			 * sleep it asked for is no such pause: while no host holds the
			 * port it polls every 10 ms, and the board runs on meanwhile. */
			sim_advance(&sim, MIN(now - last, slept + MAX_STEP_SECONDS) * o.speed);
			last = now;
		}

		if (sim.unplug_due) {
			sim.unplug_due = false;
			log_info("unplugging the port for %g s after %llu lines (--unplug-at)", o.unplug_for,
				 (unsigned long long)sim.gcode_lines);
			close(master);
			master = -1;
			unlink(o.link);
			unplugged_until = now + o.unplug_for;
		}
		if (master < 0 && now >= unplugged_until) {
			if (open_pty(&master, name, sizeof name) < 0 || link_port(o.link, name) < 0)
				return 1;
			log_info("plugged in again as %s", name);
		}
		bool present = master >= 0 && host_present(master);
		if (present && !host && o.reset_on_open)
			sim_power_on(&sim);  /* the DTR pulse of an opening port reboots the board */
		if (!present && host)
			sim.out_len = 0;     /* nobody listens: what the UART sends is lost */
		host = present;
		if (host && !stalled) {
			read_input(&sim, master, rt_log);
			flush_output(&sim, master);
		}
		if (sim.drop_due) {
			log_info("dropping the connection after %llu lines (--drop-after)", (unsigned long long)sim.gcode_lines);
			break;
		}

		struct pollfd p[2] = { { .fd = sfd, .events = POLLIN },
				       { .fd = master, .events = (short)(POLLIN | (sim.out_len ? POLLOUT : 0)) } };
		double timeout = -1;
		if (stalled)
			timeout = stall_until - now;
		else if (!host)
			timeout = 0.010;  /* also while unplugged: the board's clock runs on */
		else if (busy(&sim) || sim.hold)
			timeout = CLAMP(TICK_SIM_SECONDS / o.speed, 50e-6, 1e-3);
		slept = MAX(timeout, 0.0);  /* unbounded (-1) only while nothing moves */
		struct timespec ts = { (time_t)timeout, (long)((timeout - floor(timeout)) * 1e9) };
		int n = ppoll(p, host && !stalled ? 2 : 1, timeout < 0 ? NULL : &ts, NULL);
		if (n < 0 && errno != EINTR)
			return log_error(negative_errno(), "poll: %m"), 1;
		if (p[0].revents & POLLIN) {
			struct signalfd_siginfo si;
			while (read(sfd, &si, sizeof si) == sizeof si) {
				if (si.ssi_signo == SIGUSR1)
					save_stats(&sim, o.stats);
				else
					running = false;
			}
		}
	}
	save_stats(&sim, o.stats);
	write_stats(&sim, stderr);
	if (o.link)
		unlink(o.link);
	free(sim.out);
	return 0;
}
