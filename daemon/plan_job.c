/*
 * plan_job.c — see plan_job.h.
 *
 * In the child: planner_run (image -> plan, with preview and pit-map PNGs),
 * order_plan (the drilling order), plan.json and metrics.json. In the
 * daemon afterwards: the program is generated from the checked plan
 * (program.c), so what reaches the mill never comes from the child.
 */
#include "daemon/plan_job.h"
#include "daemon/program.h"
#include "daemon/spool.h"
#include "common/fileio.h"
#include "common/macro.h"
#include "planner/order.h"
#include "planner/planner.h"

#include <string.h>

int plan_job_prepare(daemon_t *d, const job_t *job, plan_job_ctx_t *ctx, char *err, size_t errsz)
{
	*ctx = (plan_job_ctx_t){ .params = job->params };
	if (spool_path(d->cfg.spool_dir, job->id, NULL, ctx->dir, sizeof ctx->dir) < 0) {
		snprintf(err, errsz, "the spool path is too long");
		return -EINVAL;
	}
	return daemon_machine_profile(&d->cfg, &ctx->machine, err, errsz) < 0 ? -EINVAL : 0;
}

/* Overall fraction of the planning from the planner's stages; placement
 * is most of the work. */
static void on_progress(void *ud, const char *stage, unsigned step, unsigned total, double capacity_error)
{
	static const struct { const char *stage; double from, to; } stages[] = {
		{ "load", 0.00, 0.05 },  { "tone", 0.05, 0.08 },    { "errmap", 0.08, 0.12 },
		{ "place", 0.12, 0.85 }, { "depth", 0.85, 0.88 },   { "metrics", 0.88, 0.90 },
		{ "preview", 0.90, 0.93 },
	};
	int fd = *(int *)ud;
	for (size_t i = 0; i < ARRAY_SIZE(stages); i++)
		if (!strcmp(stage, stages[i].stage)) {
			double within = total ? (double)step / total : 0;
			worker_report_progress(fd, stage, stages[i].from + within * (stages[i].to - stages[i].from));
			return;
		}
}

static int child_path(const plan_job_ctx_t *ctx, const char *name, char *buf, size_t bufsz)
{
	return (size_t)snprintf(buf, bufsz, "%s/%s", ctx->dir, name) >= bufsz ? -ENAMETOOLONG : 0;
}

int plan_job_run(void *userdata, int report_fd, char *err, size_t errsz)
{
	const plan_job_ctx_t *ctx = userdata;
	char image[PATH_MAX], preview[PATH_MAX], pitmap[PATH_MAX], plan_path[PATH_MAX], metrics[PATH_MAX];
	if (child_path(ctx, SPOOL_IMAGE, image, sizeof image) < 0 ||
	    child_path(ctx, SPOOL_PREVIEW, preview, sizeof preview) < 0 ||
	    child_path(ctx, SPOOL_PITMAP_PNG, pitmap, sizeof pitmap) < 0 ||
	    child_path(ctx, SPOOL_PLAN, plan_path, sizeof plan_path) < 0 ||
	    child_path(ctx, SPOOL_METRICS, metrics, sizeof metrics) < 0)
		return -ENAMETOOLONG;

	planner_options_t o;
	planner_options_init(&o);
	o.material = ctx->params.material;
	o.width = ctx->params.width;
	o.height = ctx->params.height;
	o.n_pits = ctx->params.pits;
	o.lambda = ctx->params.lambda;
	o.seed = ctx->params.seed;
	if (place_method_from_name(ctx->params.method, &o.method) < 0) {
		snprintf(err, errsz, "unknown placement method \"%s\"", ctx->params.method);
		return -EINVAL;
	}
	o.preview_path = preview;
	o.pitmap_path = pitmap;
	image_source_t src = { .path = image, .fd = -1, .name = "the submitted image" };
	planner_progress_t progress = { .fn = on_progress, .ud = &report_fd };
	_cleanup_plan_ plan_t plan;
	plan_init(&plan);
	int r = planner_run(&o, &src, &progress, &plan, err, errsz);
	if (r < 0)
		return r;

	worker_report_progress(report_fd, "order", 0.93);
	order_options_t oo;
	order_options_init(&oo);
	oo.method = ORDER_TSP;
	oo.machine = &ctx->machine;
	oo.seed = ctx->params.seed;
	order_report_t rep;
	r = order_plan(&plan, &oo, &rep, err, errsz);
	if (r < 0)
		return r;
	worker_report_progress(report_fd, "save", 0.98);
	r = plan_save(&plan, plan_path);
	if (r < 0) {
		snprintf(err, errsz, "cannot write %s: %s", plan_path, strerror(-r));
		return r;
	}
	json_t *m = json_pack("{s:o*,s:{s:f,s:f,s:f,s:f}}", "planner",
			      plan.metrics_json ? json_loads(plan.metrics_json, 0, NULL) : NULL, "order", "length_mm",
			      rep.length_mm, "bound_mm", rep.bound_mm, "ratio", rep.ratio, "travel_s", rep.travel_s);
	_cleanup_free_ char *text = m ? json_dumps(m, JSON_INDENT(2) | JSON_SORT_KEYS) : NULL;
	json_decref(m);
	if (!text)
		return -ENOMEM;
	return write_file_atomic(metrics, text, strlen(text), 0640);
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
