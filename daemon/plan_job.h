/*
 * plan_job.h — planning one job: image -> plan -> order -> G-code,
 * preview, pit map and metrics, into the job's spool directory.
 *
 * plan_job_prepare() runs in the daemon and builds, from the job's
 * parameters and the spool paths, the command line of `pitmill-planner job`
 * (planner/cli/cmd_plan.c) into a context that fork() copies;
 * plan_job_run() is the worker function: in the child, under its resource
 * limits and with no descriptor but the report pipe, it executes the
 * planner, which writes plan.json, metrics.json and the preview and pit-map
 * PNGs. pitmilld itself links neither OpenImageIO nor CGAL: the untrusted
 * image is decoded in a fresh process image that shares nothing with it.
 * plan_job_collect() runs in the daemon after a clean exit, checks the plan
 * and makes the program from it (program.h).
 */
#ifndef PITMILL_DAEMON_PLAN_JOB_H
#define PITMILL_DAEMON_PLAN_JOB_H

#include "daemon/daemon.h"

#include <limits.h>

#define PLAN_JOB_MAX_ARGS 48

typedef struct plan_job_ctx {
	char planner[PATH_MAX];            /* pitmill-planner */
	char *argv[PLAN_JOB_MAX_ARGS + 1]; /* into `text`, NULL-terminated */
	char text[6 * PATH_MAX];           /* the arguments, one after another */
	size_t used;
	size_t argc;
} plan_job_ctx_t;

int plan_job_prepare(daemon_t *d, const job_t *job, plan_job_ctx_t *ctx, char *err, size_t errsz);
int plan_job_run(void *ctx, int report_fd, char *err, size_t errsz);
int plan_job_collect(daemon_t *d, job_t *job, char *err, size_t errsz);

#endif
