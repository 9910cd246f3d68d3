/*
 * daemon_load.c — pitmilld under many clients: resident memory, and what
 * one client that floods without reading costs the others.
 *
 * Starts build/pitmilld ($PITMILL_BUILD) in a scratch directory with
 * max_clients = 2000 and no machine, then prints
 *   - `pitmill status` as a whole process (fork, exec, connect, hello,
 *     status, exit): median and p99 of 40 runs;
 *   - pitmilld's RSS at start;
 *   - 50 clients × 40 status requests (50 threads at once) alone, then
 *     again while one client floods status requests and never reads:
 *     median, p99, worst per request;
 *   - RSS after that, with 1,000 more idle connections and the flooder
 *     still connected, and after they all closed.
 * Runs in a few seconds; the figures are in BENCHMARKS.md.
 */
#include "bench/bench.h"
#include "client/daemon_conn.h"
#include "common/macro.h"

#include <errno.h>
#include <fcntl.h>
#include <pthread.h>
#include <stdint.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/un.h>

#define CLIENTS 50
#define REQUESTS 40
#define IDLE 1000

static bench_daemon_t daemon_under_test;
static double latencies[CLIENTS * REQUESTS];

static void *status_client(void *arg)
{
	size_t slot = (size_t)(uintptr_t)arg;
	daemon_conn_t c;
	if (daemon_conn_open(&c, daemon_under_test.sock) != 0)
		return NULL;
	for (size_t i = 0; i < REQUESTS; i++) {
		json_t *reply = NULL;
		double t0 = bench_now_ms();
		if (daemon_conn_call(&c, "status", NULL, -1, &reply) < 0)
			break;
		latencies[slot * REQUESTS + i] = bench_now_ms() - t0;
		json_decref(reply);
	}
	daemon_conn_close(&c);
	return NULL;
}

static void fifty_clients(const char *what)
{
	pthread_t threads[CLIENTS];
	memset(latencies, 0, sizeof latencies);
	for (size_t i = 0; i < CLIENTS; i++)
		pthread_create(&threads[i], NULL, status_client, (void *)(uintptr_t)i);
	for (size_t i = 0; i < CLIENTS; i++)
		pthread_join(threads[i], NULL);
	bench_report(what, latencies, ARRAY_SIZE(latencies));
}

static int connect_raw(const char *path)
{
	int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
	struct sockaddr_un sa = { .sun_family = AF_UNIX };
	snprintf(sa.sun_path, sizeof sa.sun_path, "%.*s", (int)sizeof sa.sun_path - 1, path);
	if (fd >= 0 && connect(fd, (struct sockaddr *)&sa, sizeof sa) < 0) {
		close(fd);
		return -1;
	}
	return fd;
}

/* Sends status requests until the daemon stops taking them; returns how
 * many bytes went. */
static size_t flood(int fd)
{
	static const char line[] = "{\"id\":1,\"cmd\":\"status\"}\n";
	char burst[sizeof line * 512];
	for (size_t i = 0; i < 512; i++)
		memcpy(burst + i * (sizeof line - 1), line, sizeof line - 1);
	size_t sent = 0;
	for (;;) {
		ssize_t n = send(fd, burst, 512 * (sizeof line - 1), MSG_DONTWAIT | MSG_NOSIGNAL);
		if (n <= 0)
			break;
		sent += (size_t)n;
	}
	return sent;
}

int main(void)
{
	struct rlimit rl;
	if (getrlimit(RLIMIT_NOFILE, &rl) == 0) {
		rl.rlim_cur = rl.rlim_max;
		setrlimit(RLIMIT_NOFILE, &rl);
	}
	if (bench_daemon_start(&daemon_under_test, "max_clients = 2000\n") != 0) {
		printf("pitmilld did not start\n");
		return 1;
	}
	bench_sleep_ms(300);
	long rss_start = bench_rss_kib(daemon_under_test.pid);

	double runs[40];
	const char *const status_args[] = { "status", NULL };
	for (size_t i = 0; i < ARRAY_SIZE(runs); i++) {
		double t0 = bench_now_ms();
		if (bench_run_pitmill(&daemon_under_test, status_args) != 0)
			printf("pitmill status failed\n");
		runs[i] = bench_now_ms() - t0;
	}
	bench_report("`pitmill status`, whole process", runs, ARRAY_SIZE(runs));

	fifty_clients("50 clients x 40 status, alone");
	int flooder = connect_raw(daemon_under_test.sock);
	size_t flooded = flooder >= 0 ? flood(flooder) : 0;
	fifty_clients("50 clients x 40 status, one client flooding");
	flooded += flood(flooder);

	static int idle[IDLE];
	size_t n_idle = 0;
	for (; n_idle < IDLE && (idle[n_idle] = connect_raw(daemon_under_test.sock)) >= 0; n_idle++)
		;
	bench_sleep_ms(500);
	long rss_loaded = bench_rss_kib(daemon_under_test.pid);
	for (size_t i = 0; i < n_idle; i++)
		close(idle[i]);
	close(flooder);
	bench_sleep_ms(500);
	long rss_after = bench_rss_kib(daemon_under_test.pid);
	printf("pitmilld RSS: %ld KiB at start; %ld KiB with %zu idle connections and a flooder (%zu bytes sent, "
	       "never read) after the runs above; %ld KiB once they closed\n",
	       rss_start, rss_loaded, n_idle, flooded, rss_after);
	bench_daemon_stop(&daemon_under_test);
	return 0;
}
