/*
 * queue.h — the daemon's jobs in queue order, and the rules for what runs
 * next.
 *
 * All jobs, finished or not, live in one array whose order is the queue
 * order; `move` places a job among the unfinished ones. The queue is
 * *paused* by anything that should make a person look before the next job
 * cuts: an alarm, a fault, a failed or cancelled job on the machine, a job
 * that came back stopped. Only an operator's resume unpauses it. A planned
 * job starts by itself only when autostart is on and the queue is not
 * paused — that is, the previous job on the machine completed cleanly —
 * and, with the plate cycle, once an operator has confirmed a fresh plate.
 */
#ifndef PITMILL_DAEMON_QUEUE_H
#define PITMILL_DAEMON_QUEUE_H

#include "daemon/job.h"

#include <stdbool.h>
#include <stddef.h>

typedef struct queue {
	job_t **jobs;
	size_t n;
	bool paused;
	char pause_reason[256];
	/* The plate cycle ([job] plate_cycle): the job that cut the plate on
	 * the machine, so no job starts until an operator confirms a fresh one
	 * (`ready`); 0 while a fresh plate is loaded. */
	unsigned plate_used_by;
	unsigned next_id;
} queue_t;

void queue_free(queue_t *q);
int queue_append(queue_t *q, job_t *job);
job_t *queue_find(const queue_t *q, unsigned id);
/* Removes the job from the queue (does not free it). */
void queue_remove(queue_t *q, const job_t *job);
/* Moves an unfinished job to `position` (1-based) among the unfinished jobs;
 * a position past the end means last. */
int queue_move(queue_t *q, job_t *job, size_t position);
/* 1-based place among unfinished jobs, 0 for a finished one. */
size_t queue_position(const queue_t *q, const job_t *job);
size_t queue_count_unfinished(const queue_t *q);

/* The first job in `state`, in queue order, or NULL. */
job_t *queue_first_in(const queue_t *q, job_state_t state);
/* The job the machine serves (running, held or stopped), or NULL. */
job_t *queue_on_machine(const queue_t *q);

/* Loads the spool: jobs in the order queue.json gives (any it does not
 * name go last, by id), with the states a restart implies — planning goes
 * back to queued, running or held comes back stopped (on_stopped is called
 * for it) at its first pit not in the journal, and pauses the queue. */
int queue_restore(queue_t *q, const char *spool, void (*on_stopped)(void *userdata, job_t *job), void *userdata);
int queue_save(const queue_t *q, const char *spool);

#endif
