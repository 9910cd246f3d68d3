/*
 * bench.h — what the daemon benchmarks share: a clock, a percentile
 * report, a pitmilld in a scratch directory, and its resident memory.
 *
 * Header-only (each bench program is one .c file, see the Makefile); the
 * figures the programs print are recorded in BENCHMARKS.md.
 */
#ifndef PITMILL_BENCH_BENCH_H
#define PITMILL_BENCH_BENCH_H

#include "common/fileio.h"

#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

static inline double bench_now_ms(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec / 1e6;
}

static inline void bench_sleep_ms(double ms)
{
	struct timespec t = { (time_t)(ms / 1e3), (long)((ms - (double)(time_t)(ms / 1e3) * 1e3) * 1e6) };
	nanosleep(&t, NULL);
}

static int bench_cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

/* Sorts `ms` and prints its median, p99 and worst. */
static inline void bench_report(const char *what, double *ms, size_t n)
{
	if (n == 0) {
		printf("%-52s no samples\n", what);
		return;
	}
	qsort(ms, n, sizeof *ms, bench_cmp_double);
	printf("%-52s n=%5zu  median %8.3f ms  p99 %8.3f ms  worst %8.3f ms\n", what, n, ms[n / 2],
	       ms[(size_t)(0.99 * (double)(n - 1))], ms[n - 1]);
}

typedef struct bench_daemon {
	char dir[64], conf[128], sock[128], log[128];
	pid_t pid;
} bench_daemon_t;

/* pitmilld ($PITMILL_BUILD, default build/) with its own socket and spool
 * in a scratch directory, and `extra` appended to its config. */
static inline int bench_daemon_start(bench_daemon_t *b, const char *extra)
{
	const char *build = getenv("PITMILL_BUILD") ? getenv("PITMILL_BUILD") : "build";
	snprintf(b->dir, sizeof b->dir, "/tmp/pitmill-bench-XXXXXX");
	if (!mkdtemp(b->dir))
		return -1;
	snprintf(b->conf, sizeof b->conf, "%s/pitmill.conf", b->dir);
	snprintf(b->sock, sizeof b->sock, "%s/pitmill.sock", b->dir);
	snprintf(b->log, sizeof b->log, "%s/pitmilld.log", b->dir);
	char text[4096], daemon[512];
	snprintf(text, sizeof text, "[daemon]\nsocket = %s\nspool = %s/spool\nsubmit_group =\noperator_group =\n%s",
		 b->sock, b->dir, extra);
	write_file_atomic(b->conf, text, strlen(text), 0644);
	snprintf(daemon, sizeof daemon, "%s/pitmilld", build);
	b->pid = fork();
	if (b->pid == 0) {
		if (!freopen(b->log, "w", stderr))
			_exit(126);
		execl(daemon, "pitmilld", "--config", b->conf, "--foreground", (char *)NULL);
		_exit(127);
	}
	for (int i = 0; i < 500 && access(b->sock, F_OK) < 0; i++)
		bench_sleep_ms(20);
	return access(b->sock, F_OK);
}

static inline void bench_daemon_stop(bench_daemon_t *b)
{
	kill(b->pid, SIGTERM);
	waitpid(b->pid, NULL, 0);
	char cmd[128];
	snprintf(cmd, sizeof cmd, "rm -rf %s", b->dir);
	(void)!system(cmd);
}

/* VmRSS of a process in KiB, or -1. */
static inline long bench_rss_kib(pid_t pid)
{
	char path[64], line[256];
	snprintf(path, sizeof path, "/proc/%d/status", (int)pid);
	FILE *f = fopen(path, "r");
	long kib = -1;
	while (f && fgets(line, sizeof line, f))
		if (sscanf(line, "VmRSS: %ld", &kib) == 1)
			break;
	if (f)
		fclose(f);
	return kib;
}

/* Runs PITMILL_BUILD/pitmill ARGS against the daemon, output discarded;
 * returns its exit status. */
static inline int bench_run_pitmill(const bench_daemon_t *b, const char *const *args)
{
	const char *build = getenv("PITMILL_BUILD") ? getenv("PITMILL_BUILD") : "build";
	char prog[512];
	snprintf(prog, sizeof prog, "%s/pitmill", build);
	pid_t pid = fork();
	if (pid == 0) {
		setenv("PITMILL_SOCKET", b->sock, 1);
		if (!freopen("/dev/null", "w", stdout))
			_exit(126);
		char *argv[16] = { "pitmill" };
		for (int i = 0; args[i] && i < 14; i++)
			argv[i + 1] = (char *)args[i];
		execv(prog, argv);
		_exit(127);
	}
	int status;
	waitpid(pid, &status, 0);
	return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

#endif
