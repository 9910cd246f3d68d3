/*
 * daemon_status.c — how long pitmilld takes to answer `status` while it
 * plans a 10,000-pit job in its child process, and while idle.
 *
 * Starts build/pitmilld ($PITMILL_BUILD) with a scratch config and spool,
 * submits examples/images/landscape.png inline with pits = 10000 on a
 * 130 x 130 mm plate, and times status requests (send to reply) on a second
 * connection for as long as the job plans; then the same number idle.
 * Prints mean, median, p99 and worst. The figures are in BENCHMARKS.md.
 */
#include "client/daemon_conn.h"
#include "common/fileio.h"
#include "common/macro.h"
#include "protocol/base64.h"

#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>

static double now_ms(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec / 1e6;
}

static int cmp(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

static void report(const char *what, double *ms, size_t n)
{
	if (n == 0)
		return;
	qsort(ms, n, sizeof *ms, cmp);
	double sum = 0;
	for (size_t i = 0; i < n; i++)
		sum += ms[i];
	printf("%-34s n=%4zu  mean %.3f ms  median %.3f ms  p99 %.3f ms  worst %.3f ms\n", what, n, sum / n,
	       ms[n / 2], ms[(size_t)(0.99 * (n - 1))], ms[n - 1]);
}

/* Times status calls until `job` leaves planning (or n calls when job is 0). */
static size_t time_status(daemon_conn_t *c, json_int_t job, size_t max, double *ms)
{
	size_t n = 0;
	while (n < max) {
		json_t *reply;
		double t0 = now_ms();
		if (daemon_conn_call(c, "status", NULL, -1, &reply) < 0)
			break;
		ms[n++] = now_ms() - t0;
		json_t *planning = json_object_get(reply, "planning");
		bool still = json_is_integer(planning) && json_integer_value(planning) == job;
		json_decref(reply);
		if (job && !still && n > 1)
			break;
		struct timespec pause = { 0, 5 * 1000000 };
		nanosleep(&pause, NULL);
	}
	return n;
}

int main(void)
{
	const char *build = getenv("PITMILL_BUILD") ? getenv("PITMILL_BUILD") : "build";
	char dir[] = "/tmp/pitmill-bench-XXXXXX", conf[256], sock[256], daemon[512];
	if (!mkdtemp(dir))
		return 1;
	snprintf(conf, sizeof conf, "%s/pitmill.conf", dir);
	snprintf(sock, sizeof sock, "%s/pitmill.sock", dir);
	snprintf(daemon, sizeof daemon, "%s/pitmilld", build);
	char text[1024];
	snprintf(text, sizeof text,
		 "[daemon]\nsocket = %s\nspool = %s/spool\nsubmit_group =\noperator_group =\n"
		 "[machine]\nprofile = desktop-mill\n[job]\nmaterial = wood\n",
		 sock, dir);
	write_file_atomic(conf, text, strlen(text), 0644);
	pid_t pid = fork();
	if (pid == 0) {
		freopen("/dev/null", "w", stderr);
		execl(daemon, "pitmilld", "--config", conf, (char *)NULL);
		_exit(127);
	}
	daemon_conn_t sub, probe;
	for (int i = 0; i < 250 && access(sock, F_OK) < 0; i++) {
		struct timespec pause = { 0, 20 * 1000000 };
		nanosleep(&pause, NULL);
	}
	if (daemon_conn_open(&sub, sock) != 0 || daemon_conn_open(&probe, sock) != 0) {
		printf("pitmilld did not start\n");
		kill(pid, SIGTERM);
		return 1;
	}
	_cleanup_free_ char *png = NULL, *b64 = NULL;
	size_t len;
	if (read_file_full("examples/images/landscape.png", 64 << 20, &png, &len) < 0 ||
	    base64_encode(png, len, &b64, NULL) < 0) {
		printf("cannot read examples/images/landscape.png (run from the source tree)\n");
		kill(pid, SIGTERM);
		return 1;
	}
	static double idle[4000], busy[4000];
	size_t n_idle = time_status(&probe, 0, 300, idle);
	json_t *reply;
	double t0 = now_ms();
	daemon_conn_call(&sub, "submit",
			 json_pack("{s:s,s:i,s:s}", "image_base64", b64, "pits", 10000, "size", "130x130"), -1, &reply);
	json_int_t job = json_integer_value(json_object_get(reply, "job"));
	json_decref(reply);
	size_t n_busy = time_status(&probe, job, ARRAY_SIZE(busy), busy);
	double planned = now_ms() - t0;
	printf("pitmilld status latency (10,000-pit job planned in %.1f s)\n", planned / 1e3);
	report("status, idle", idle, n_idle);
	report("status, while the child plans", busy, n_busy);
	daemon_conn_close(&sub);
	daemon_conn_close(&probe);
	kill(pid, SIGTERM);
	waitpid(pid, NULL, 0);
	char cmd[300];
	snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
	return system(cmd) == 0 ? 0 : 1;
}
