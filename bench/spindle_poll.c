/*
 * spindle_poll.c — what talking to a VFD costs, against the pymodbus drive
 * of tests/peers/vfd_server.py (GS2 map):
 *
 * 1. the round trip of one feedback poll (the GS2 status block, FC 3 of
 *    five registers) over TCP on 127.0.0.1 and over RTU on a socat pty
 *    pair, which bounds a sensible poll_hz;
 * 2. how long the caller's spindle_start() / spindle_status() take while
 *    the worker thread is stuck in Modbus timeouts (the drive killed): the
 *    daemon's loop must not notice.
 *
 * Figures go to BENCHMARKS.md with the machine they were measured on.
 */
#include "drivers/spindle.h"
#include "tests/peers/vfd_rig.h"

#include <math.h>
#include <sys/stat.h>
#include <time.h>

#define ROUND_TRIPS 300

static double now_ms(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec * 1e3 + ts.tv_nsec / 1e6;
}

static int compare_doubles(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

/* A fresh directory per stage: a killed socat leaves its links behind. */
static const char *stage_dir(const char *dir, const char *stage)
{
	static char path[256];
	snprintf(path, sizeof path, "%s/%s", dir, stage);
	mkdir(path, 0700);
	return path;
}

static int round_trips(const char *dir, bool rtu)
{
	_cleanup_(rig_stop) rig_t r;
	if (!rig_start(&r, stage_dir(dir, rtu ? "rtu" : "tcp"), "gs2", rtu, "1000")) {
		fprintf(stderr, "spindle_poll: the pymodbus drive does not answer (%s)\n", rtu ? "rtu" : "tcp");
		return -EIO;
	}
	modbus_t *mb = rtu ? modbus_new_rtu(r.link_b, 38400, 'N', 8, 1) : modbus_new_tcp("127.0.0.1", (int)r.port);
	if (!mb || modbus_set_slave(mb, 1) < 0 || modbus_connect(mb) < 0) {
		if (mb)
			modbus_free(mb);
		return -EIO;
	}
	static double ms[ROUND_TRIPS];
	uint16_t regs[5];
	int failed = 0;
	for (int i = 0; i < ROUND_TRIPS; i++) {
		double t0 = now_ms();
		failed += modbus_read_registers(mb, 0x2100, 5, regs) != 5;
		ms[i] = now_ms() - t0;
	}
	modbus_close(mb);
	modbus_free(mb);
	qsort(ms, ROUND_TRIPS, sizeof ms[0], compare_doubles);
	double sum = 0;
	for (int i = 0; i < ROUND_TRIPS; i++)
		sum += ms[i];
	printf("poll round trip %s: mean %.2f ms, median %.2f ms, p99 %.2f ms over %d reads (%d failed)"
	       " -> at most ~%.0f polls/s\n",
	       rtu ? "rtu (pty)" : "tcp (loopback)", sum / ROUND_TRIPS, ms[ROUND_TRIPS / 2],
	       ms[ROUND_TRIPS * 99 / 100], ROUND_TRIPS, failed, 1000.0 / (sum / ROUND_TRIPS));
	return 0;
}

static void ignore_event(void *userdata, const spindle_event_t *ev) {}

/* The worker blocks for timeout_ms per try on a silent RTU link; the
 * caller's calls must still return at once. */
static int caller_cost_while_blocked(const char *dir)
{
	_cleanup_(rig_stop) rig_t r;
	if (!rig_start(&r, stage_dir(dir, "blocked"), "gs2", true, "1000"))
		return -EIO;
	spindle_config_t cfg;
	char err[256];
	spindle_config_defaults(&cfg);
	const char *settings[][2] = { { "driver", "modbus" }, { "map", "gs2" }, { "device", r.link_b },
				      { "parity", "none" }, { "rpm_per_hz", "60" }, { "max_hz", "400" },
				      { "timeout_ms", "250" }, { "poll_hz", "20" } };
	for (size_t i = 0; i < ARRAY_SIZE(settings); i++)
		if (spindle_config_set(&cfg, settings[i][0], settings[i][1], err, sizeof err) < 0) {
			fprintf(stderr, "spindle_poll: %s\n", err);
			return -EINVAL;
		}
	_cleanup_spindle_ spindle_t *sp = NULL;
	int ret = spindle_open(&cfg, ignore_event, NULL, &sp);
	if (ret < 0)
		return ret;
	sleep_ms(300);
	kill_process(&r.server); /* from here every transaction times out */
	double worst = 0, sum = 0;
	int calls = 0;
	for (double end = now_ms() + 1500; now_ms() < end; calls++) {
		double t0 = now_ms();
		spindle_start(sp, 6000);
		spindle_status_t st = spindle_status(sp);
		(void)st;
		double dt = now_ms() - t0;
		worst = fmax(worst, dt);
		sum += dt;
		sleep_ms(1);
	}
	printf("caller while the worker waits out 250 ms Modbus timeouts: spindle_start + spindle_status "
	       "mean %.4f ms, worst %.3f ms over %d calls\n", sum / calls, worst, calls);
	return 0;
}

int main(void)
{
	char dir[] = "/tmp/pitmill-bench-spindle-XXXXXX";
	if (!mkdtemp(dir))
		return 1;
	int r = round_trips(dir, false);
	if (r == 0)
		r = round_trips(dir, true);
	if (r == 0)
		r = caller_cost_while_blocked(dir);
	char cmd[64];
	snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
	if (system(cmd) != 0)
		fprintf(stderr, "spindle_poll: could not remove %s\n", dir);
	return r < 0 ? 1 : 0;
}
