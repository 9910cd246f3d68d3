/*
 * stream.c — how fast the GRBL driver streams over a pty, and how quickly a
 * feed hold reaches the wire while it does.
 *
 * Both figures are taken against a real pitmill-sim process:
 *   1. lines/s: a program of tiny moves (0.01 mm, modal feed) streamed with
 *      character counting to `pitmill-sim --speed 1000`, so the machine is
 *      never what limits the rate; time from mill_start() to DONE.
 *   2. feed-hold latency: while a long program streams (the window full),
 *      mill_hold() is called at random moments; the simulator's --rt-log
 *      records when each '!' arrived (CLOCK_MONOTONIC, shared by both
 *      processes). Latency = arrival − request; after each hold completes
 *      the bench resumes and waits a random while before the next one.
 * Results go to stdout, for BENCHMARKS.md ("Streaming").
 */
#include "drivers/mill.h"

#include "common/macro.h"

#include <fcntl.h>
#include <signal.h>
#include <stdarg.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>

#define TINY_MOVES 20000
#define HOLDS 60

static uint64_t mono_usec(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u;
}

struct bench {
	mill_t *m;
	bool connected, done, holding;
	uint64_t hold_request[HOLDS];
	int holds;
};

static void on_event(void *userdata, const mill_event_t *ev)
{
	struct bench *b = userdata;
	if (ev->kind == MILL_EVENT_CONNECTED)
		b->connected = true;
	else if (ev->kind == MILL_EVENT_DONE)
		b->done = true;
	else if (ev->kind == MILL_EVENT_STATE && b->holding && ev->status.state == MILL_HOLD && ev->status.hold_complete) {
		b->holding = false;
		mill_resume(b->m);
	} else if (ev->kind == MILL_EVENT_ALARM || ev->kind == MILL_EVENT_STALLED || ev->kind == MILL_EVENT_DISCONNECTED ||
		   ev->kind == MILL_EVENT_RESET) {
		fprintf(stderr, "stream: unexpected event: %s\n", ev->text);
		exit(1);
	}
}

static pid_t start_sim(const char *speed, const char *rt_log, char *tty, size_t ttysz)
{
	int p[2];
	if (pipe(p) < 0)
		return -1;
	pid_t pid = fork();
	if (pid == 0) {
		dup2(p[1], STDOUT_FILENO);
		close(p[0]);
		int null = open("/dev/null", O_WRONLY);
		if (null >= 0)
			dup2(null, STDERR_FILENO);  /* its counters are not the figures here */
		execl("build/pitmill-sim", "pitmill-sim", "--speed", speed, "--rt-log", rt_log, (char *)NULL);
		_exit(127);
	}
	close(p[1]);
	FILE *f = fdopen(p[0], "r");
	if (!f || !fgets(tty, (int)ttysz, f)) {
		fprintf(stderr, "stream: pitmill-sim did not start (run from the source tree after make)\n");
		exit(1);
	}
	tty[strcspn(tty, "\n")] = 0;
	fclose(f);
	return pid;
}

static void stop_sim(pid_t pid)
{
	kill(pid, SIGTERM);
	waitpid(pid, NULL, 0);
}

static char **tiny_moves(size_t n)
{
	char **lines = calloc(n + 1, sizeof *lines);
	if (asprintf(&lines[0], "G21 G90 G1 F6000") < 0)
		exit(1);
	for (size_t i = 1; i <= n; i++)
		if (asprintf(&lines[i], "X%.2f", 0.01 * (double)(i % 1000)) < 0)
			exit(1);
	return lines;
}

static void free_lines(char **lines, size_t n)
{
	for (size_t i = 0; i < n; i++)
		free(lines[i]);
	free(lines);
}

static mill_t *connect_driver(struct bench *b, const char *tty)
{
	mill_config_t cfg;
	mill_config_defaults(&cfg);
	cfg.device = tty;
	cfg.check_first = false;
	if (mill_open(&cfg, on_event, b, &b->m) < 0)
		exit(1);
	while (!b->connected)
		mill_poll_once(b->m, -1, 100);
	return b->m;
}

static int cmp_u64(const void *a, const void *b)
{
	uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
	return x < y ? -1 : x > y;
}

int main(void)
{
	char tty[256], rtlog[] = "/tmp/pitmill-bench-rt-XXXXXX";
	int fd = mkstemp(rtlog);
	if (fd < 0)
		return 1;
	close(fd);

	/* 1. sustained lines/s */
	pid_t sim = start_sim("1000", rtlog, tty, sizeof tty);
	struct bench b = { 0 };
	connect_driver(&b, tty);
	char **lines = tiny_moves(TINY_MOVES);
	uint64_t t0 = mono_usec();
	mill_start(b.m, (const char *const *)lines, TINY_MOVES + 1);
	while (!b.done)
		mill_poll_once(b.m, -1, 100);
	double seconds = (double)(mono_usec() - t0) / 1e6;
	mill_close(b.m);
	stop_sim(sim);
	printf("streaming: %d tiny moves in %.2f s = %.0f lines/s (character counting, pitmill-sim --speed 1000)\n",
	       TINY_MOVES, seconds, TINY_MOVES / seconds);

	/* 2. feed-hold latency under a full stream */
	sim = start_sim("20", rtlog, tty, sizeof tty);
	b = (struct bench){ 0 };
	connect_driver(&b, tty);
	mill_start(b.m, (const char *const *)lines, TINY_MOVES + 1);
	srand(1);
	uint64_t next = mono_usec() + 50000;
	while (b.holds < HOLDS && !b.done) {
		mill_poll_once(b.m, -1, 5);
		if (!b.holding && mono_usec() >= next) {
			b.hold_request[b.holds++] = mono_usec();
			b.holding = true;
			mill_hold(b.m);
			next = mono_usec() + 20000 + (uint64_t)(rand() % 30000);
		}
	}
	while (b.holding)
		mill_poll_once(b.m, -1, 5);
	mill_close(b.m);
	stop_sim(sim);
	free_lines(lines, TINY_MOVES + 1);

	uint64_t lat[HOLDS];
	int n = 0;
	FILE *f = fopen(rtlog, "r");
	unsigned long long at;
	unsigned byte;
	while (f && n < b.holds && fscanf(f, "%llu %x", &at, &byte) == 2)
		if (byte == '!') {
			lat[n] = at - b.hold_request[n];
			n++;
		}
	if (f)
		fclose(f);
	unlink(rtlog);
	if (n != b.holds) {
		fprintf(stderr, "stream: %d holds requested, %d '!' seen by the simulator\n", b.holds, n);
		return 1;
	}
	qsort(lat, (size_t)n, sizeof lat[0], cmp_u64);
	printf("feed hold: request -> '!' at the controller over %d holds under a full stream: "
	       "p50 %llu us, p99 %llu us, max %llu us (goal: p99 < 50 ms)\n",
	       n, (unsigned long long)lat[n / 2], (unsigned long long)lat[(n * 99) / 100], (unsigned long long)lat[n - 1]);
	return 0;
}
