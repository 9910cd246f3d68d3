/*
 * test_worker.c — the planner child machinery (daemon/worker.c) with real
 * forked children: progress over the pipe, a clean exit, the child's own
 * error, a crash, the CPU limit, the address-space limit, the wall-clock
 * timeout and cancellation, each reported with its reason.
 */
#include "tests/harness.h"
#include "daemon/worker.h"

#include <signal.h>
#include <stdlib.h>
#include <unistd.h>

struct outcome {
	sd_event *e;
	int status;
	char reason[600];
	int progress_reports;
	double last_fraction;
	bool done;
};

static void on_progress(void *userdata, const char *stage, double fraction)
{
	struct outcome *o = userdata;
	o->progress_reports++;
	o->last_fraction = fraction;
}

static void on_done(void *userdata, int status, const char *reason)
{
	struct outcome *o = userdata;
	o->status = status;
	snprintf(o->reason, sizeof o->reason, "%s", reason);
	o->done = true;
	sd_event_exit(o->e, 0);
}

static int work_ok(void *ctx, int fd, char *err, size_t errsz)
{
	for (int i = 1; i <= 4; i++)
		worker_report_progress(fd, "placing", i / 4.0);
	return 0;
}

static int work_fail(void *ctx, int fd, char *err, size_t errsz)
{
	snprintf(err, errsz, "the image is 0x0 pixels");
	return -EINVAL;
}

static int work_crash(void *ctx, int fd, char *err, size_t errsz)
{
	raise(SIGSEGV);
	return 0;
}

static int work_spin(void *ctx, int fd, char *err, size_t errsz)
{
	for (volatile unsigned long i = 0;; i++)
		;
	return 0;
}

static int work_hog(void *ctx, int fd, char *err, size_t errsz)
{
	/* 1 GiB under a 256 MiB address-space limit. */
	void *p = malloc(1u << 30);
	if (!p) {
		snprintf(err, errsz, "out of memory");
		return -ENOMEM;
	}
	free(p);
	return 0;
}

static int work_sleep(void *ctx, int fd, char *err, size_t errsz)
{
	sleep(30);
	return 0;
}

static struct outcome run(worker_fn fn, worker_limits_t limits, bool cancel)
{
	struct outcome o = { 0 };
	sigset_t mask;
	sigemptyset(&mask);
	sigaddset(&mask, SIGCHLD);
	sigprocmask(SIG_BLOCK, &mask, NULL);
	sd_event_new(&o.e);
	worker_t *w = NULL;
	if (worker_start(o.e, &limits, fn, NULL, on_progress, on_done, &o, &w) < 0) {
		snprintf(o.reason, sizeof o.reason, "worker_start failed");
		sd_event_unref(o.e);
		return o;
	}
	if (cancel)
		worker_cancel(w);
	sd_event_loop(o.e);
	worker_free(w);
	sd_event_unref(o.e);
	return o;
}

TEST(clean_exit_with_progress)
{
	struct outcome o = run(work_ok, (worker_limits_t){ 0 }, false);
	EXPECT(o.done);
	EXPECT_INT_EQ(o.status, 0);
	EXPECT_INT_EQ(o.progress_reports, 4);
	EXPECT_NEAR(o.last_fraction, 1.0, 1e-9);
}

TEST(the_childs_error_is_the_reason)
{
	struct outcome o = run(work_fail, (worker_limits_t){ 0 }, false);
	EXPECT(o.status < 0);
	EXPECT_STR_EQ(o.reason, "the image is 0x0 pixels");
}

TEST(a_crash_is_reported_with_its_signal)
{
	struct outcome o = run(work_crash, (worker_limits_t){ 0 }, false);
	EXPECT(o.status < 0);
	EXPECT_MSG(strstr(o.reason, "crashed (signal 11") != NULL, "reason: %s", o.reason);
}

TEST(the_cpu_limit_kills_a_spinning_child)
{
	struct outcome o = run(work_spin, (worker_limits_t){ .cpu_seconds = 1, .timeout_usec = 20000000 }, false);
	EXPECT_INT_EQ(o.status, -ETIME);
	EXPECT_MSG(strstr(o.reason, "CPU time limit") != NULL, "reason: %s", o.reason);
}

TEST(the_address_space_limit_stops_a_hog)
{
#if defined(__SANITIZE_ADDRESS__)
	SKIP("AddressSanitizer maps terabytes of shadow memory, so RLIMIT_AS cannot be tested under it");
#endif
	struct outcome o = run(work_hog, (worker_limits_t){ .address_space = 256u << 20 }, false);
	EXPECT_INT_EQ(o.status, -ENOMEM);
	EXPECT_MSG(strstr(o.reason, "out of memory") != NULL, "reason: %s", o.reason);
}

TEST(the_wall_clock_timeout_ends_a_stuck_child)
{
	struct outcome o = run(work_sleep, (worker_limits_t){ .timeout_usec = 300000 }, false);
	EXPECT_INT_EQ(o.status, -ETIMEDOUT);
	EXPECT_MSG(strstr(o.reason, "timed out") != NULL, "reason: %s", o.reason);
}

TEST(cancel_kills_the_child)
{
	struct outcome o = run(work_sleep, (worker_limits_t){ 0 }, true);
	EXPECT_INT_EQ(o.status, -ECANCELED);
	EXPECT_STR_EQ(o.reason, "cancelled");
}
