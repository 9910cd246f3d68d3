/*
 * worker.h — a function run in a forked child under resource limits, with
 * progress reported back over a pipe. pitmilld plans every job this way:
 * planning decodes an untrusted image and may take minutes, so it must
 * neither crash the daemon nor stop it answering clients.
 *
 * The child gets RLIMIT_AS and RLIMIT_CPU from the configuration, closes
 * every descriptor but its pipe, and runs `fn`; `fn` reports with
 * worker_report_progress() and returns 0 or a negative errno with a
 * message. The parent watches the pipe and the child's exit on its sd-event
 * loop and enforces a wall-clock timeout. Exactly one `done` callback comes
 * for every started worker (unless it is freed first), with a reason a
 * person can read: the child's own error, "killed by the CPU time limit",
 * "ran out of memory", "crashed (signal 11)", "timed out after N s", or
 * "cancelled".
 */
#ifndef PITMILL_DAEMON_WORKER_H
#define PITMILL_DAEMON_WORKER_H

#include <stddef.h>
#include <stdint.h>
#include <sys/types.h>
#include <systemd/sd-event.h>

typedef struct worker worker_t;

typedef struct worker_limits {
	uint64_t address_space;   /* bytes, 0 = unlimited */
	uint64_t cpu_seconds;     /* 0 = unlimited */
	uint64_t timeout_usec;    /* wall clock, 0 = none */
} worker_limits_t;

/* Runs in the child. `report_fd` is what worker_report_progress() takes. */
typedef int (*worker_fn)(void *ctx, int report_fd, char *err, size_t errsz);
typedef void (*worker_progress_fn)(void *userdata, const char *stage, double fraction);
/* status: 0 success, else negative errno; reason is "" on success. */
typedef void (*worker_done_fn)(void *userdata, int status, const char *reason);

int worker_start(sd_event *e, const worker_limits_t *limits, worker_fn fn, void *ctx,
		 worker_progress_fn on_progress, worker_done_fn on_done, void *userdata, worker_t **ret);
/* Kills the child; `done` follows with "cancelled" once it is reaped. */
void worker_cancel(worker_t *w);
/* Frees a worker (killing and reaping a child that still runs, without a callback). */
void worker_free(worker_t *w);

/* pipe2 (close-on-exec) and fork, stdio flushed first: the pid (0 in the
 * child), fds[0] the read and fds[1] the write end; or a negative errno
 * with nothing left open. Shared with hooks.c. */
pid_t fork_with_pipe(int fds[2]);

/* In the child: report a stage and a fraction 0..1 (rate-limiting is the
 * parent's business). */
void worker_report_progress(int report_fd, const char *stage, double fraction);

#endif
