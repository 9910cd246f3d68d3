/*
 * job.h — one job: an image, its plan parameters, and where it is on its
 * way to the mill.
 *
 *   queued ─▶ planning ─▶ planned ─▶ running ⇄ held ─▶ completed
 *                │          │ ▲         │
 *                │          ▼ │         ▼
 *                │   awaiting_approval  stopped (the daemon died, or the
 *                ▼                      machine faulted, while it ran)
 *              failed | cancelled (from any unfinished state)
 *
 * `awaiting_approval` sits between planned and running when approval is
 * required. `stopped` is a running job that lost its machine session (a
 * crash, power loss, alarm or pulled cable): it never restarts by itself;
 * an operator resumes it, and it continues from the first pit not
 * confirmed as drilled. `planning` does not survive a restart: the job goes
 * back to queued and is planned again.
 */
#ifndef PITMILL_DAEMON_JOB_H
#define PITMILL_DAEMON_JOB_H

#include "daemon/params.h"

#include <jansson.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <sys/types.h>

typedef enum job_state {
	JOB_QUEUED,
	JOB_PLANNING,
	JOB_PLANNED,
	JOB_AWAITING_APPROVAL,
	JOB_RUNNING,
	JOB_HELD,
	JOB_STOPPED,
	JOB_COMPLETED,
	JOB_FAILED,
	JOB_CANCELLED,
	_JOB_STATE_MAX,
} job_state_t;

const char *job_state_name(job_state_t s);
int job_state_from_name(const char *name, job_state_t *ret);
static inline bool job_state_finished(job_state_t s)
{
	return s == JOB_COMPLETED || s == JOB_FAILED || s == JOB_CANCELLED;
}
/* On the machine: the one job a machine session serves. */
static inline bool job_state_on_machine(job_state_t s)
{
	return s == JOB_RUNNING || s == JOB_HELD || s == JOB_STOPPED;
}

/* Why a stopped job stopped, as far as it decides how it may resume: only
 * a job stopped by a lost controller may resume by itself ([machine]
 * auto_resume), and the reason of one stopped by a restart is made exact
 * once the controller tells whether it kept its position. */
typedef enum job_stop_cause {
	JOB_STOP_NONE,             /* not stopped: it completed, failed, was cancelled, or runs */
	JOB_STOP_FAULT,            /* alarm, reset, stall, spindle: an operator looks */
	JOB_STOP_RESTART,          /* pitmilld died while the job ran (crash, kill, power loss) */
	JOB_STOP_SHUTDOWN,         /* SIGTERM held the job */
	JOB_STOP_DISCONNECT,       /* the controller's port went away */
	_JOB_STOP_CAUSE_MAX,
} job_stop_cause_t;

typedef struct job {
	unsigned id;
	char name[128];
	uid_t owner;
	job_state_t state;
	char reason[512];          /* why it failed, stopped or was held; "" otherwise */
	job_params_t params;
	bool approved;
	uint64_t created_usec, updated_usec, finished_usec;  /* CLOCK_REALTIME */

	/* planning */
	char plan_stage[32];
	double plan_fraction;      /* 0..1 */
	/* machine */
	size_t pits_total, pits_done;
	double estimate_seconds;   /* whole program, from the planner's estimate; 0 if unknown */
	uint64_t started_usec;     /* CLOCK_REALTIME: when it first ran on the machine; 0 if never */
	double run_seconds;        /* time it has run on the machine, holds and stops not counted */
	uint64_t run_started_usec; /* CLOCK_MONOTONIC, of the current run segment; 0 in none */
	size_t run_started_pits;
	/* recovery (state.json only) */
	job_stop_cause_t stop_cause;
	double work_offset[3];     /* G54 when the job first started, restored on resume */
	bool has_work_offset;
	bool position_lost;        /* the controller reset or came up in Alarm since the job stopped */
} job_t;

/* What changes while the job lives; state.json adds the recovery data
 * (work offset, position lost) that clients do not see. */
json_t *job_state_to_json(const job_t *job);
json_t *job_state_save_json(const job_t *job);
int job_state_from_json(job_t *job, const json_t *obj, char *err, size_t errsz);
/* "pit N of M" (N counted from 1): where a stopped job goes on, from its
 * journaled pits (pits_done). */
void job_resume_point(const job_t *job, char *buf, size_t bufsz);
/* The public view of a job (jobs, job, events). */
json_t *job_to_json(const job_t *job);

#endif
