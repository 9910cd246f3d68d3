/*
 * durable_writes.c — what a state save costs the event loop: written on
 * the loop thread (write_file_atomic: temp, fsync, rename, fsync of the
 * directory, as pitmilld did) against queued to the writer thread
 * (daemon/durable.c, group commit).
 *
 * Saves a 700-byte state.json for 20 jobs in a scratch directory under
 * /var/tmp (a disk, not tmpfs), 400 times, in bursts of 4 saves per loop
 * turn as a job's state changes come. For each way prints the time the
 * calling thread spends per save (what a hold arriving meanwhile waits)
 * and the time until all 400 are on disk; for the writer also how many
 * batches and file writes it took. Then the journal of pits the same way:
 * 400 appended lines, each fdatasync'd on the loop thread, against each
 * appended on the loop and synced by the writer. The figures are in
 * BENCHMARKS.md.
 */
#include "bench/bench.h"
#include "common/macro.h"
#include "daemon/durable.h"

#include <fcntl.h>
#include <sys/stat.h>

#define JOBS 20
#define SAVES 400
#define BURST 4

static char text[700];

static void path_of(const char *dir, size_t i, char *buf, size_t size)
{
	snprintf(buf, size, "%s/jobs/%zu/state.json", dir, i % JOBS);
}

static void on_all_written(void *userdata, int result)
{
	sd_event_exit(userdata, result);
}

int main(void)
{
	char dir[] = "/var/tmp/pitmill-bench-XXXXXX";
	if (!mkdtemp(dir))
		return 1;
	char path[256];
	snprintf(path, sizeof path, "%s/jobs", dir);
	mkdir(path, 0750);
	for (size_t i = 0; i < JOBS; i++) {
		snprintf(path, sizeof path, "%s/jobs/%zu", dir, i);
		mkdir(path, 0750);
	}
	memset(text, 'x', sizeof text - 1);

	static double on_loop[SAVES];
	double t0 = bench_now_ms();
	for (size_t i = 0; i < SAVES; i++) {
		path_of(dir, i, path, sizeof path);
		double t = bench_now_ms();
		write_file_atomic(path, text, strlen(text), 0640);
		on_loop[i] = bench_now_ms() - t;
	}
	double total_old = bench_now_ms() - t0;
	bench_report("on the loop thread: loop time per save", on_loop, SAVES);
	printf("%-52s %.1f ms for %d saves\n", "on the loop thread: all on disk after", total_old, SAVES);

	sd_event *e = NULL;
	durable_t *w = NULL;
	if (sd_event_new(&e) < 0 || durable_new(e, &w) < 0)
		return 1;
	t0 = bench_now_ms();
	for (size_t i = 0; i < SAVES; i += BURST) {
		for (size_t k = i; k < i + BURST; k++) {
			path_of(dir, k, path, sizeof path);
			double t = bench_now_ms();
			durable_write_file(w, path, text, strlen(text), 0640, NULL, NULL);
			on_loop[k] = bench_now_ms() - t;
		}
		sd_event_run(e, 0); /* a loop turn: completions come back here */
		bench_sleep_ms(0.2);
	}
	durable_barrier(w, on_all_written, e);
	sd_event_loop(e);
	double total_new = bench_now_ms() - t0;
	durable_stats_t st;
	durable_get_stats(w, &st);
	bench_report("writer thread: loop time per save", on_loop, SAVES);
	printf("%-52s %.1f ms for %d saves: %llu batches, %llu files written, %llu superseded\n",
	       "writer thread: all on disk after", total_new, SAVES, st.batches, st.files_written, st.superseded);

	snprintf(path, sizeof path, "%s/jobs/0/pits.log", dir);
	int fd = open(path, O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0640);
	for (size_t i = 0; i < SAVES; i++) {
		char line[32];
		int n = snprintf(line, sizeof line, "%zu\n", i);
		double t = bench_now_ms();
		(void)!write(fd, line, (size_t)n);
		fdatasync(fd);
		on_loop[i] = bench_now_ms() - t;
		bench_sleep_ms(0.2);
	}
	bench_report("journal, fdatasync on the loop: loop time per pit", on_loop, SAVES);
	for (size_t i = 0; i < SAVES; i++) {
		char line[32];
		int n = snprintf(line, sizeof line, "%zu\n", i);
		double t = bench_now_ms();
		(void)!write(fd, line, (size_t)n);
		durable_sync_fd(w, fd, NULL, NULL);
		on_loop[i] = bench_now_ms() - t;
		sd_event_run(e, 0);
		bench_sleep_ms(0.2);
	}
	durable_barrier(w, on_all_written, e);
	sd_event_loop(e);
	bench_report("journal, synced by the writer: loop time per pit", on_loop, SAVES);
	close(fd);
	durable_free(w);
	sd_event_unref(e);
	char cmd[128];
	snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
	return system(cmd) == 0 ? 0 : 1;
}
