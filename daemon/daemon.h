/*
 * daemon.h — the state of one pitmilld process and the operations the
 * parts of the daemon call on each other.
 *
 * Everything runs on one sd-event loop in one thread: the socket server
 * (server.c) reads requests and hands them to commands.c; commands change
 * jobs through daemon_set_state(), which persists the job, tells watchers,
 * and lets the scheduler (daemon.c) start the next piece of work: planning
 * in a forked worker (plan_job.c) and cutting on the machine session
 * (session.c). Nothing on the loop blocks for long: the slow work is in the
 * worker, the mill driver is non-blocking, clients are buffered, and the
 * state files are synced to disk by a writer thread (durable.h).
 */
#ifndef PITMILL_DAEMON_DAEMON_H
#define PITMILL_DAEMON_DAEMON_H

#include "common/macro.h"
#include "daemon/config.h"
#include "daemon/durable.h"
#include "daemon/fdstore.h"
#include "daemon/queue.h"
#include "daemon/worker.h"

#include <jansson.h>
#include <stdbool.h>
#include <systemd/sd-event.h>

typedef struct server server_t;
typedef struct session session_t;

typedef struct daemon {
	sd_event *event;
	char *config_path;
	daemon_config_t cfg;
	queue_t queue;
	server_t *server;
	session_t *session;
	durable_t *durable;             /* the writer thread for state.json and queue.json */
	listen_fds_t listen;            /* what systemd passed: the socket, the kept serial port */
	int spool_lock_fd;              /* held while we run: one daemon per spool */

	job_t *planning_job;            /* the job the worker plans, or NULL */
	worker_t *worker;

	sd_event_source *progress_timer; /* paces progress events to <= 2 Hz */
	uint64_t progress_last_usec;
	bool progress_dirty;
	sd_event_source *cleanup_timer;  /* removes finished jobs after keep_finished */
	sd_event_source *exit_poll;      /* exiting waits for running hooks */

	bool stopping;
	bool scheduling, schedule_again; /* daemon_schedule is running / was asked again meanwhile */
} daemon_t;

int daemon_init(daemon_t *d, const char *config_path, bool config_must_exist);
int daemon_run(daemon_t *d);
void daemon_done(daemon_t *d);
/* SIGHUP: reloads the config; a bad file keeps the old one. */
int daemon_reload(daemon_t *d);

/* Moves a job to `state` (reason may be NULL), persists it, emits a "job"
 * event and runs the scheduler. */
void daemon_set_state(daemon_t *d, job_t *job, job_state_t state, const char *reason_fmt, ...) _printf_(4, 5);
/* Saves the queue order and pause flag. */
void daemon_save_queue(daemon_t *d);
void daemon_pause_queue(daemon_t *d, const char *reason);
/* An operator's resume (or an automatic one) releases a paused queue;
 * `why` goes to the log. */
void daemon_unpause_queue(daemon_t *d, const char *why);
/* Leaves the loop, once the hooks still running have finished. */
void daemon_exit(daemon_t *d);
/* Starts planning and cutting when there is something to do. */
void daemon_schedule(daemon_t *d);
/* Job progress changed (planning or cutting): an event follows at <= 2 Hz. */
void daemon_progress_changed(daemon_t *d);
/* Sends an event to every watching client (fields stolen). */
void daemon_emit(daemon_t *d, const char *event, json_t *fields);
/* The job's progress as JSON: pits, rate, ETA. */
json_t *daemon_job_progress(daemon_t *d, const job_t *job);
/* The status reply and status events: machine, current job, queue. */
json_t *daemon_status(daemon_t *d);
/* Tells systemd what the daemon is doing (STATUS=). */
void daemon_notify_status(daemon_t *d);

/* Cancels a job in any unfinished state. */
int daemon_cancel_job(daemon_t *d, job_t *job, char *err, size_t errsz);

#endif
