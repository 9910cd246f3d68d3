/*
 * job.c — see job.h: names of states and the JSON forms of a job.
 */
#include "daemon/job.h"
#include "common/macro.h"

#include <string.h>

static const char *const state_names[_JOB_STATE_MAX] = {
	[JOB_QUEUED] = "queued",
	[JOB_PLANNING] = "planning",
	[JOB_PLANNED] = "planned",
	[JOB_AWAITING_APPROVAL] = "awaiting_approval",
	[JOB_RUNNING] = "running",
	[JOB_HELD] = "held",
	[JOB_STOPPED] = "stopped",
	[JOB_COMPLETED] = "completed",
	[JOB_FAILED] = "failed",
	[JOB_CANCELLED] = "cancelled",
};

const char *job_state_name(job_state_t s)
{
	return s < _JOB_STATE_MAX ? state_names[s] : "unknown";
}

int job_state_from_name(const char *name, job_state_t *ret)
{
	for (int s = 0; s < _JOB_STATE_MAX; s++)
		if (!strcmp(name, state_names[s]))
			return *ret = (job_state_t)s, 0;
	return -EINVAL;
}

json_t *job_state_to_json(const job_t *job)
{
	return json_pack("{s:i,s:s,s:i,s:s,s:s,s:b,s:I,s:I,s:I,s:I,s:I,s:f,s:I,s:f}", "id", (json_int_t)job->id,
			 "name", job->name, "owner", (json_int_t)job->owner, "state", job_state_name(job->state),
			 "reason", job->reason, "approved", job->approved, "created_usec", (json_int_t)job->created_usec,
			 "updated_usec", (json_int_t)job->updated_usec, "finished_usec",
			 (json_int_t)job->finished_usec, "pits_total", (json_int_t)job->pits_total, "pits_done",
			 (json_int_t)job->pits_done, "estimate_seconds", job->estimate_seconds, "started_usec",
			 (json_int_t)job->started_usec, "run_seconds", job->run_seconds);
}

static const char *const stop_cause_names[_JOB_STOP_CAUSE_MAX] = {
	[JOB_STOP_NONE] = "none", [JOB_STOP_FAULT] = "fault", [JOB_STOP_RESTART] = "restart",
	[JOB_STOP_SHUTDOWN] = "shutdown", [JOB_STOP_DISCONNECT] = "disconnect",
};

/* What only state.json keeps: how to bring the machine back for this job. */
static json_t *recovery_to_json(const job_t *job)
{
	json_t *o = json_pack("{s:s,s:b}", "stop_cause", stop_cause_names[job->stop_cause], "position_lost",
			      job->position_lost);
	if (o && job->has_work_offset)
		json_object_set_new(o, "work_offset", json_pack("[f,f,f]", job->work_offset[0], job->work_offset[1],
								 job->work_offset[2]));
	return o;
}

json_t *job_state_save_json(const job_t *job)
{
	json_t *o = job_state_to_json(job);
	if (o)
		json_object_set_new(o, "recovery", recovery_to_json(job));
	return o;
}

static int recovery_from_json(job_t *job, const json_t *obj, char *err, size_t errsz)
{
	const json_t *rec = json_object_get(obj, "recovery");
	if (!rec)
		return 0;  /* written before pitmilld kept it */
	json_t *offset = NULL;
	const char *cause = stop_cause_names[JOB_STOP_NONE];
	int lost = 0;
	json_error_t jerr;
	if (json_unpack_ex((json_t *)rec, &jerr, 0, "{s?s,s?b,s?o}", "stop_cause", &cause, "position_lost", &lost,
			   "work_offset", &offset) < 0 ||
	    (offset && json_unpack_ex(offset, &jerr, JSON_STRICT, "[FFF]", &job->work_offset[0], &job->work_offset[1],
				      &job->work_offset[2]) < 0)) {
		snprintf(err, errsz, "state.json: recovery: %s", jerr.text);
		return -EINVAL;
	}
	/* A cause this pitmilld does not know is treated as a fault: an
	 * operator looks. */
	job->stop_cause = JOB_STOP_FAULT;
	for (int c = 0; c < _JOB_STOP_CAUSE_MAX; c++)
		if (!strcmp(cause, stop_cause_names[c]))
			job->stop_cause = (job_stop_cause_t)c;
	job->position_lost = lost;
	job->has_work_offset = offset != NULL;
	return 0;
}

void job_resume_point(const job_t *job, char *buf, size_t bufsz)
{
	snprintf(buf, bufsz, "pit %zu of %zu", MIN(job->pits_done + 1, job->pits_total), job->pits_total);
}

int job_state_from_json(job_t *job, const json_t *obj, char *err, size_t errsz)
{
	json_int_t id, owner, created, updated, finished, total, done;
	const char *name, *state, *reason;
	int approved;
	double estimate;
	json_error_t jerr;
	if (json_unpack_ex((json_t *)obj, &jerr, 0, "{s:I,s:s,s:I,s:s,s:s,s:b,s:I,s:I,s:I,s:I,s:I,s:F}", "id", &id,
			   "name", &name, "owner", &owner, "state", &state, "reason", &reason, "approved", &approved,
			   "created_usec", &created, "updated_usec", &updated, "finished_usec", &finished,
			   "pits_total", &total, "pits_done", &done, "estimate_seconds", &estimate) < 0) {
		snprintf(err, errsz, "state.json: %s", jerr.text);
		return -EINVAL;
	}
	if (id <= 0 || id > UINT32_MAX || owner < 0 || total < 0 || done < 0 || done > total) {
		snprintf(err, errsz, "state.json: id, owner or pit counts out of range");
		return -EINVAL;
	}
	if (job_state_from_name(state, &job->state) < 0) {
		snprintf(err, errsz, "state.json: unknown state \"%s\"", state);
		return -EINVAL;
	}
	job->id = (unsigned)id;
	snprintf(job->name, sizeof job->name, "%s", name);
	job->owner = (uid_t)owner;
	snprintf(job->reason, sizeof job->reason, "%s", reason);
	job->approved = approved;
	job->created_usec = (uint64_t)created;
	job->updated_usec = (uint64_t)updated;
	job->finished_usec = (uint64_t)finished;
	job->pits_total = (size_t)total;
	job->pits_done = (size_t)done;
	job->estimate_seconds = estimate;
	/* Written since pitmilld kept them: absent in an older spool. */
	json_int_t started = 0;
	double run = 0;
	if (json_unpack_ex((json_t *)obj, &jerr, 0, "{s?I,s?F}", "started_usec", &started, "run_seconds", &run) < 0 ||
	    started < 0 || run < 0) {
		snprintf(err, errsz, "state.json: started_usec or run_seconds: %s", started < 0 || run < 0 ? "negative" : jerr.text);
		return -EINVAL;
	}
	job->started_usec = (uint64_t)started;
	job->run_seconds = run;
	return recovery_from_json(job, obj, err, errsz);
}

json_t *job_to_json(const job_t *job)
{
	json_t *o = job_state_to_json(job);
	if (!o)
		return NULL;
	json_object_set_new(o, "params", params_to_json(&job->params));
	if (job->state == JOB_PLANNING)
		json_object_set_new(o, "planning", json_pack("{s:s,s:f}", "stage", job->plan_stage, "fraction",
							      job->plan_fraction));
	return o;
}
