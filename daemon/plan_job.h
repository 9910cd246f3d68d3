/*
 * plan_job.h — planning one job: image -> plan -> order -> G-code,
 * preview, pit map and metrics, into the job's spool directory.
 *
 * plan_job_prepare() runs in the daemon and gathers what the child needs
 * (paths the daemon built, the job's parameters) into a context that
 * fork() copies; plan_job_run() is the worker function and runs in the
 * child under its resource limits and writes plan.json, metrics.json and
 * the preview and pit-map PNGs; plan_job_collect() runs in the daemon after
 * a clean exit, checks the plan and makes the program from it (program.h).
 */
#ifndef PITMILL_DAEMON_PLAN_JOB_H
#define PITMILL_DAEMON_PLAN_JOB_H

#include "daemon/daemon.h"
#include "planner/machine.h"

#include <limits.h>

typedef struct plan_job_ctx {
	char dir[PATH_MAX];          /* the job's spool directory */
	job_params_t params;
	machine_t machine;           /* [machine] profile: the drilling order's cost model */
} plan_job_ctx_t;

int plan_job_prepare(daemon_t *d, const job_t *job, plan_job_ctx_t *ctx, char *err, size_t errsz);
int plan_job_run(void *ctx, int report_fd, char *err, size_t errsz);
int plan_job_collect(daemon_t *d, job_t *job, char *err, size_t errsz);

#endif
