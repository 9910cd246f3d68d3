/*
 * hold_latency.c — a feed hold as an operator meets it: from starting
 * `pitmill hold` to the `!` byte arriving at the controller, while a job
 * streams and its journal is written.
 *
 * Starts build/pitmill-sim (real time, --rt-log: the arrival time of every
 * real-time byte, CLOCK_MONOTONIC) and build/pitmilld driving it over the
 * simulator's pty, submits examples/images/landscape.png (150 pits on a
 * 40 x 40 mm plate) and waits until the job runs. Then, 15 times: the time
 * before fork+exec of `pitmill hold`, and `pitmill resume` a little later.
 * The same again over an open connection (request -> `!`), the daemon's
 * own part. After the sim exits its log gives each hold's `!`: prints
 * median, p99 and worst. Run from the source tree; well under a minute.
 */
#include "bench/bench.h"
#include "client/daemon_conn.h"
#include "common/macro.h"
#include "protocol/base64.h"

#define HOLDS 15

static unsigned long long now_us(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (unsigned long long)ts.tv_sec * 1000000ull + (unsigned long long)ts.tv_nsec / 1000;
}

static pid_t start_sim(const char *dir, char *tty, size_t ttysz, char *rtlog, size_t rtsz)
{
	const char *build = getenv("PITMILL_BUILD") ? getenv("PITMILL_BUILD") : "build";
	snprintf(tty, ttysz, "%s/ttySIM", dir);
	snprintf(rtlog, rtsz, "%s/rt.log", dir);
	char sim[512];
	snprintf(sim, sizeof sim, "%s/pitmill-sim", build);
	pid_t pid = fork();
	if (pid == 0) {
		if (!freopen("/dev/null", "w", stdout) || !freopen("/dev/null", "w", stderr))
			_exit(126);
		execl(sim, "pitmill-sim", "--link", tty, "--rt-log", rtlog, (char *)NULL);
		_exit(127);
	}
	for (int i = 0; i < 250 && access(tty, F_OK) < 0; i++)
		bench_sleep_ms(20);
	return pid;
}

/* The [machine] of the integration tests: GRBL's defaults with a spindle
 * fast enough for wood. */
static int write_profile(const char *path)
{
	_cleanup_free_ char *text = NULL;
	size_t len;
	if (read_file_full("etc/machines/grbl-default.machine", 1 << 20, &text, &len) < 0)
		return -1;
	char *at = strstr(text, "spindle_max = 1000");
	char out[1 << 16];
	if (at)
		snprintf(out, sizeof out, "%.*sspindle_max = 24000%s", (int)(at - text), text,
			 at + strlen("spindle_max = 1000"));
	else
		snprintf(out, sizeof out, "%s", text);
	return write_file_atomic(path, out, strlen(out), 0644);
}

static const char *job_state(daemon_conn_t *c, json_int_t job, char *buf, size_t size)
{
	json_t *reply = NULL;
	buf[0] = 0;
	if (daemon_conn_call(c, "job", json_pack("{s:I}", "job", job), -1, &reply) >= 0)
		snprintf(buf, size, "%s", json_string_value(json_object_get(json_object_get(reply, "job"), "state")) ?: "");
	json_decref(reply);
	return buf;
}

/* A hold decelerates along the path before the controller reports it
 * complete; only then does a resume go through. */
static void wait_hold_complete(daemon_conn_t *c)
{
	double t0 = bench_now_ms();
	while (bench_now_ms() - t0 < 10e3) {
		json_t *reply = NULL;
		bool done = daemon_conn_call(c, "status", NULL, -1, &reply) >= 0 &&
			    json_is_true(json_object_get(json_object_get(reply, "machine"), "hold_complete"));
		json_decref(reply);
		if (done)
			return;
		bench_sleep_ms(20);
	}
}

static bool wait_running(daemon_conn_t *c, json_int_t job)
{
	char state[32];
	double t0 = bench_now_ms();
	while (strcmp(job_state(c, job, state, sizeof state), "running") && bench_now_ms() - t0 < 10e3)
		bench_sleep_ms(20);
	return !strcmp(state, "running");
}

/* Each hold's latency: its start to the first `!` the sim logged after it. */
static size_t match_holds(const char *rtlog, const unsigned long long *starts, size_t n, double *ms)
{
	FILE *f = fopen(rtlog, "r");
	unsigned long long us;
	unsigned byte;
	size_t k = 0;
	while (f && k < n && fscanf(f, "%llu %x", &us, &byte) == 2)
		if (byte == '!' && us >= starts[k]) {
			ms[k] = (double)(us - starts[k]) / 1e3;
			k++;
		}
	if (f)
		fclose(f);
	return k;
}

int main(void)
{
	bench_daemon_t d;
	char tmp[] = "/tmp/pitmill-bench-sim-XXXXXX", tty[128], rtlog[128], profile[128], extra[512];
	if (!mkdtemp(tmp))
		return 1;
	pid_t sim = start_sim(tmp, tty, sizeof tty, rtlog, sizeof rtlog);
	snprintf(profile, sizeof profile, "%s/test.machine", tmp);
	if (write_profile(profile) < 0) {
		printf("cannot read etc/machines/grbl-default.machine (run from the source tree)\n");
		return 1;
	}
	snprintf(extra, sizeof extra, "[machine]\nprofile = %s\ndriver = grbl\ndevice = %s\n", profile, tty);
	if (bench_daemon_start(&d, extra) != 0) {
		printf("pitmilld did not start\n");
		return 1;
	}
	_cleanup_free_ char *png = NULL, *b64 = NULL;
	size_t len;
	daemon_conn_t c;
	json_t *reply = NULL;
	if (read_file_full("examples/images/landscape.png", 64 << 20, &png, &len) < 0 ||
	    base64_encode(png, len, &b64, NULL) < 0 || daemon_conn_open(&c, d.sock) != 0 ||
	    daemon_conn_call(&c, "submit", json_pack("{s:s,s:i,s:s}", "image_base64", b64, "pits", 150, "size", "40x40"),
			     -1, &reply) < 0) {
		printf("cannot submit examples/images/landscape.png (run from the source tree)\n");
		bench_daemon_stop(&d);
		return 1;
	}
	json_int_t job = json_integer_value(json_object_get(reply, "job"));
	json_decref(reply);
	char state[32];
	double t0 = bench_now_ms();
	while (strcmp(job_state(&c, job, state, sizeof state), "running") && bench_now_ms() - t0 < 90e3 &&
	       strcmp(state, "failed"))
		bench_sleep_ms(100);
	if (strcmp(state, "running")) {
		json_t *why = NULL;
		daemon_conn_call(&c, "job", json_pack("{s:I}", "job", job), -1, &why);
		printf("the job did not start running (%s: %s)\n", state,
		       json_string_value(json_object_get(json_object_get(why, "job"), "reason")) ?: "");
		json_decref(why);
		bench_daemon_stop(&d);
		return 1;
	}
	bench_sleep_ms(1000);

	unsigned long long process_starts[HOLDS], socket_starts[HOLDS];
	const char *const hold[] = { "hold", NULL }, *const resume[] = { "resume", NULL };
	size_t n_process = 0, n_socket = 0;
	for (; n_process < HOLDS && wait_running(&c, job); n_process++) {
		bench_sleep_ms(200);
		process_starts[n_process] = now_us();
		bench_run_pitmill(&d, hold);
		wait_hold_complete(&c);
		bench_run_pitmill(&d, resume);
	}
	for (; n_socket < HOLDS && wait_running(&c, job); n_socket++) {
		bench_sleep_ms(200);
		socket_starts[n_socket] = now_us();
		daemon_conn_call(&c, "hold", NULL, -1, &reply);
		json_decref(reply);
		wait_hold_complete(&c);
		daemon_conn_call(&c, "resume", NULL, -1, &reply);
		json_decref(reply);
	}
	daemon_conn_close(&c);
	bench_daemon_stop(&d);
	kill(sim, SIGTERM);
	waitpid(sim, NULL, 0);

	/* One log, holds in time order: the process holds, then the socket ones. */
	unsigned long long starts[2 * HOLDS];
	double ms[2 * HOLDS];
	memcpy(starts, process_starts, n_process * sizeof *starts);
	memcpy(starts + n_process, socket_starts, n_socket * sizeof *starts);
	size_t found = match_holds(rtlog, starts, n_process + n_socket, ms);
	size_t found_process = MIN(found, n_process);
	bench_report("`pitmill hold` process start -> `!` at the sim", ms, found_process);
	bench_report("hold over an open connection -> `!` at the sim", ms + n_process,
		     found > n_process ? found - n_process : 0);
	char cmd[128];
	snprintf(cmd, sizeof cmd, "rm -rf %s", tmp);
	return system(cmd) == 0 ? 0 : 1;
}
