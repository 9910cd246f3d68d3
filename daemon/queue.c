/*
 * queue.c — see queue.h.
 */
#include "daemon/queue.h"
#include "daemon/spool.h"
#include "common/log.h"
#include "common/macro.h"

#include <string.h>

void queue_free(queue_t *q)
{
	for (size_t i = 0; i < q->n; i++)
		free(q->jobs[i]);
	free(q->jobs);
	*q = (queue_t){ 0 };
}

int queue_append(queue_t *q, job_t *job)
{
	job_t **n = realloc(q->jobs, (q->n + 1) * sizeof *n);
	if (!n)
		return -ENOMEM;
	q->jobs = n;
	q->jobs[q->n++] = job;
	if (job->id >= q->next_id)
		q->next_id = job->id + 1;
	return 0;
}

job_t *queue_find(const queue_t *q, unsigned id)
{
	for (size_t i = 0; i < q->n; i++)
		if (q->jobs[i]->id == id)
			return q->jobs[i];
	return NULL;
}

static size_t index_of(const queue_t *q, const job_t *job)
{
	for (size_t i = 0; i < q->n; i++)
		if (q->jobs[i] == job)
			return i;
	return q->n;
}

void queue_remove(queue_t *q, const job_t *job)
{
	size_t i = index_of(q, job);
	if (i == q->n)
		return;
	memmove(q->jobs + i, q->jobs + i + 1, (q->n - i - 1) * sizeof *q->jobs);
	q->n--;
}

size_t queue_position(const queue_t *q, const job_t *job)
{
	if (job_state_finished(job->state))
		return 0;
	size_t pos = 0;
	for (size_t i = 0; i < q->n; i++) {
		if (!job_state_finished(q->jobs[i]->state))
			pos++;
		if (q->jobs[i] == job)
			return pos;
	}
	return 0;
}

size_t queue_count_unfinished(const queue_t *q)
{
	size_t n = 0;
	for (size_t i = 0; i < q->n; i++)
		n += !job_state_finished(q->jobs[i]->state);
	return n;
}

int queue_move(queue_t *q, job_t *job, size_t position)
{
	if (job_state_finished(job->state) || position == 0)
		return -EINVAL;
	queue_remove(q, job);
	/* Insert before the position-th unfinished job, or at the end. */
	size_t at = q->n, seen = 0;
	for (size_t i = 0; i < q->n; i++) {
		if (job_state_finished(q->jobs[i]->state))
			continue;
		if (++seen == position) {
			at = i;
			break;
		}
	}
	memmove(q->jobs + at + 1, q->jobs + at, (q->n - at) * sizeof *q->jobs);
	q->jobs[at] = job;
	q->n++;
	return 0;
}

job_t *queue_first_in(const queue_t *q, job_state_t state)
{
	for (size_t i = 0; i < q->n; i++)
		if (q->jobs[i]->state == state)
			return q->jobs[i];
	return NULL;
}

job_t *queue_on_machine(const queue_t *q)
{
	for (size_t i = 0; i < q->n; i++)
		if (job_state_on_machine(q->jobs[i]->state))
			return q->jobs[i];
	return NULL;
}

static int by_id(const void *a, const void *b)
{
	unsigned x = (*(job_t *const *)a)->id, y = (*(job_t *const *)b)->id;
	return x < y ? -1 : x > y;
}

int queue_save(const queue_t *q, const char *spool)
{
	_cleanup_free_ unsigned *ids = calloc(q->n + 1, sizeof *ids);
	if (!ids)
		return -ENOMEM;
	for (size_t i = 0; i < q->n; i++)
		ids[i] = q->jobs[i]->id;
	return spool_save_queue(spool, ids, q->n, q->paused, q->pause_reason, q->plate_used_by);
}

int queue_restore(queue_t *q, const char *spool, void (*on_stopped)(void *userdata, job_t *job), void *userdata)
{
	job_t **jobs;
	size_t n;
	unsigned highest_id;
	int r = spool_load_jobs(spool, &jobs, &n, &highest_id);
	if (r < 0)
		return r;
	q->next_id = MAX(q->next_id, highest_id + 1);
	if (n > 1)
		qsort(jobs, n, sizeof *jobs, by_id);
	_cleanup_free_ unsigned *order = NULL;
	size_t n_order;
	r = spool_load_queue(spool, &order, &n_order, &q->paused, q->pause_reason, sizeof q->pause_reason,
			     &q->plate_used_by);
	if (r < 0)
		log_warning(r, "spool: queue.json is unreadable (%s); jobs keep the order of their ids", strerror(-r));
	/* First the jobs queue.json names, in its order; then the rest by id. */
	for (size_t k = 0; k < n_order; k++)
		for (size_t i = 0; i < n; i++)
			if (jobs[i] && jobs[i]->id == order[k]) {
				queue_append(q, jobs[i]);
				jobs[i] = NULL;
			}
	for (size_t i = 0; i < n; i++)
		if (jobs[i])
			queue_append(q, jobs[i]);
	free(jobs);

	for (size_t i = 0; i < q->n; i++) {
		job_t *job = q->jobs[i];
		job_state_t was = job->state;
		if (was == JOB_PLANNING)
			job->state = JOB_QUEUED;
		else if (was == JOB_RUNNING || was == JOB_HELD) {
			/* The journal, not state.json (saved at most once a second),
			 * says where the job goes on. Whether the controller lost
			 * its position too (a power loss) is told once it connects. */
			job->pits_done = MIN(spool_journaled_pits(spool, job->id), job->pits_total);
			job->state = JOB_STOPPED;
			job->stop_cause = JOB_STOP_RESTART;
			char at[64];
			job_resume_point(job, at, sizeof at);
			snprintf(job->reason, sizeof job->reason,
				 "pitmilld stopped while the job was %s (a daemon restart, or a power loss: the "
				 "controller tells which when it connects); resume continues at %s",
				 job_state_name(was), at);
			if (on_stopped)
				on_stopped(userdata, job);
			q->paused = true;
			snprintf(q->pause_reason, sizeof q->pause_reason, "job %u came back stopped", job->id);
		}
		if (job->state != was) {
			log_notice("job %u: %s after the restart (was %s)", job->id, job_state_name(job->state),
				   job_state_name(was));
			spool_save_state(spool, job);
		}
	}
	if (q->next_id == 0)
		q->next_id = 1;
	return queue_save(q, spool);
}
