/*
 * plan_job.c — see plan_job.h.
 *
 * In the child: `pitmill-planner job` (image -> plan with preview and
 * pit-map PNGs, the drilling order for the daemon's machine, plan.json and
 * metrics.json). In the daemon afterwards: the program is generated from
 * the checked plan (program.c), so what reaches the mill never comes from
 * the child.
 */
#include "daemon/plan_job.h"
#include "daemon/program.h"
#include "daemon/spool.h"
#include "common/fileio.h"
#include "common/log.h"
#include "common/macro.h"
#include "common/planner_program.h"

#include <stdarg.h>
#include <string.h>
#include <unistd.h>

/* One argument, formatted into the context: 0 or -E2BIG. */
_printf_(2, 3) static int add_arg(plan_job_ctx_t *ctx, const char *fmt, ...)
{
	if (ctx->argc >= PLAN_JOB_MAX_ARGS)
		return -E2BIG;
	va_list ap;
	va_start(ap, fmt);
	int n = vsnprintf(ctx->text + ctx->used, sizeof ctx->text - ctx->used, fmt, ap);
	va_end(ap);
	if (n < 0 || (size_t)n >= sizeof ctx->text - ctx->used)
		return -E2BIG;
	ctx->argv[ctx->argc++] = ctx->text + ctx->used;
	ctx->argv[ctx->argc] = NULL;
	ctx->used += (size_t)n + 1;
	return 0;
}

static int add_option(plan_job_ctx_t *ctx, const char *dir, const char *option, const char *file)
{
	int r = add_arg(ctx, "%s", option);
	return r < 0 ? r : add_arg(ctx, "%s/%s", dir, file);
}

/* The planner descriptor the child reports on: worker.c gives it fd 3. */
#define PLAN_JOB_REPORT_FD "3"

int plan_job_prepare(daemon_t *d, const job_t *job, plan_job_ctx_t *ctx, char *err, size_t errsz)
{
	*ctx = (plan_job_ctx_t){ .argc = 0 };
	int r = planner_program_path(ctx->planner, sizeof ctx->planner);
	if (r < 0) {
		/* the reason reaches clients, which are told no server path */
		log_error(r, "pitmill-planner is not installed: looked for %s", ctx->planner);
		snprintf(err, errsz, "pitmill-planner is not installed (pitmilld's log says where it looked)");
		return r;
	}
	char dir[PATH_MAX];
	if (spool_path(d->cfg.spool_dir, job->id, NULL, dir, sizeof dir) < 0) {
		snprintf(err, errsz, "the spool path is too long");
		return -EINVAL;
	}
	const job_params_t *p = &job->params;
	r = add_arg(ctx, "%s", PLANNER_PROGRAM_NAME);
	r = r < 0 ? r : add_arg(ctx, "job");
	r = r < 0 ? r : add_arg(ctx, "--report-fd=" PLAN_JOB_REPORT_FD);
	r = r < 0 ? r : add_arg(ctx, "--material=%s", p->material);
	r = r < 0 ? r : add_arg(ctx, "--size=%.17gx%.17g", p->width, p->height);
	r = r < 0 || !p->pits ? r : add_arg(ctx, "--pits=%u", p->pits);
	r = r < 0 ? r : add_arg(ctx, "--lambda=%.17g", p->lambda);
	r = r < 0 || !p->method[0] ? r : add_arg(ctx, "--method=%s", p->method);
	r = r < 0 ? r : add_arg(ctx, "--seed=%llu", (unsigned long long)p->seed);
	for (size_t i = 0; i < PLAN_OPT__COUNT && r >= 0; i++) {
		const plan_option_spec_t *o = &plan_option_specs[i];
		char value[64];
		if (!(p->options.set & (1u << o->id)))
			continue;
		plan_option_format(o, p->options.value[o->id], value, sizeof value);
		r = add_arg(ctx, "--%s=%s", o->name, value);
	}
	const char *profile = daemon_machine_profile_name(&d->cfg);
	r = r < 0 || !profile ? r : add_arg(ctx, "--machine=%s", profile);
	r = r < 0 ? r : add_option(ctx, dir, "--preview", SPOOL_PREVIEW);
	r = r < 0 ? r : add_option(ctx, dir, "--pitmap", SPOOL_PITMAP_PNG);
	r = r < 0 ? r : add_option(ctx, dir, "--metrics", SPOOL_METRICS);
	r = r < 0 ? r : add_option(ctx, dir, "-o", SPOOL_PLAN);
	r = r < 0 ? r : add_arg(ctx, "%s/%s", dir, SPOOL_IMAGE);
	if (r < 0)
		snprintf(err, errsz, "the planner's command line is too long (spool path or [machine] profile)");
	return r;
}

/* In the forked child: nothing but exec, which is all that is safe after a
 * fork in a process with threads. */
int plan_job_run(void *userdata, int report_fd, char *err, size_t errsz)
{
	plan_job_ctx_t *ctx = userdata;
	execv(ctx->planner, ctx->argv);
	int r = negative_errno();
	snprintf(err, errsz, "cannot run %s: %s", ctx->planner, strerror(-r));
	return r;
}

/* The daemon's part: the program from the checked plan, its pit map, and
 * the estimate into metrics.json. */
int plan_job_collect(daemon_t *d, job_t *job, char *err, size_t errsz)
{
	_cleanup_gcode_program_ gcode_program_t prog = { 0 };
	char why[512];
	int r = job_program_build(d, job, 0, &prog, why, sizeof why);
	if (r < 0) {
		snprintf(err, errsz, "no program for this machine: %s (see [machine] profile in pitmill.conf)", why);
		return r;
	}
	char path[PATH_MAX];
	r = spool_path(d->cfg.spool_dir, job->id, SPOOL_PROGRAM, path, sizeof path);
	if (r >= 0)
		r = gcode_program_write(&prog, path);
	if (r < 0) {
		snprintf(err, errsz, "cannot write the program: %s", strerror(-r));
		return r;
	}
	json_t *lines = json_array();
	for (size_t i = 0; lines && i < prog.n_pits; i++)
		json_array_append_new(lines, prog.pit_line[i] == GCODE_NO_LINE ? json_null()
									: json_integer((json_int_t)prog.pit_line[i]));
	_cleanup_free_ char *text = lines ? json_dumps(lines, JSON_COMPACT) : NULL;
	json_decref(lines);
	if (!text)
		return -ENOMEM;
	r = spool_write(d->cfg.spool_dir, job->id, SPOOL_PITMAP, text, strlen(text));
	if (r < 0) {
		snprintf(err, errsz, "cannot write the pit map: %s", strerror(-r));
		return r;
	}
	job->estimate_seconds = prog.estimate.total_s;
	job->pits_done = 0;
	/* Add the estimate to the child's metrics. */
	_cleanup_free_ char *mtext = NULL;
	size_t mlen;
	json_t *metrics = NULL;
	if (spool_read(d->cfg.spool_dir, job->id, SPOOL_METRICS, 4 << 20, &mtext, &mlen) == 0)
		metrics = json_loadb(mtext, mlen, 0, NULL);
	if (!json_is_object(metrics)) {
		json_decref(metrics);
		metrics = json_object();
	}
	json_object_set_new(metrics, "estimate", json_pack("{s:f,s:f,s:f,s:f,s:I}", "total_s", prog.estimate.total_s,
							    "cutting_s", prog.estimate.cutting_s, "travel_s",
							    prog.estimate.travel_s, "travel_mm", prog.estimate.travel_mm,
							    "program_lines", (json_int_t)prog.n_lines));
	_cleanup_free_ char *out = json_dumps(metrics, JSON_INDENT(2) | JSON_SORT_KEYS);
	json_decref(metrics);
	if (out)
		spool_write(d->cfg.spool_dir, job->id, SPOOL_METRICS, out, strlen(out));
	return 0;
}
