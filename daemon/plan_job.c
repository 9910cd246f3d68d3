/*
 * plan_job.c — see plan_job.h.
 */
#include "daemon/plan_job.h"
#include "daemon/spool.h"
#include "common/macro.h"

#include <string.h>

int plan_job_prepare(daemon_t *d, const job_t *job, plan_job_ctx_t *ctx, char *err, size_t errsz)
{
	*ctx = (plan_job_ctx_t){ .params = job->params };
	int r = spool_path(d->cfg.spool_dir, job->id, NULL, ctx->dir, sizeof ctx->dir);
	if (r < 0) {
		snprintf(err, errsz, "the spool path is too long");
		return -EINVAL;
	}
	for (size_t i = 0; i < d->cfg.machine.n; i++) {
		const config_pair_t *p = &d->cfg.machine.pairs[i];
		if (!strcmp(p->key, "profile"))
			snprintf(ctx->machine_profile, sizeof ctx->machine_profile, "%s", p->value);
		else if (!strcmp(p->key, "dialect"))
			snprintf(ctx->dialect, sizeof ctx->dialect, "%s", p->value);
	}
	return 0;
}

int plan_job_run(void *userdata, int report_fd, char *err, size_t errsz)
{
	snprintf(err, errsz, "this build of pitmilld has no planner yet (planner/planner.h is not built)");
	return -ENOSYS;
}

int plan_job_collect(daemon_t *d, job_t *job, char *err, size_t errsz)
{
	snprintf(err, errsz, "no plan");
	return -ENOENT;
}
