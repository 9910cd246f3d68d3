/*
 * planner.c — image -> plan_t, the stages of planner.h.
 *
 * Where the numbers come from:
 *  - the pit count: --pits, else the hex grid of --pitch, else the hex grid
 *    of pitch 1.25 (diameter + wall): an irregular placement keeps its
 *    closest pair at about 0.8 of the hex spacing (δ_X ~ 0.8), so this is
 *    about as dense as one can be without fighting the spacing invariant;
 *  - the albedo range: [alpha_A(max_depth), a0] at the nominal cell area
 *    A = working area / N (depth.h's area correction): larger cells cannot
 *    get as dark, and tone mapping must aim at what the cells can show;
 *  - the working raster: the image after the plate fit, with pixels between
 *    an eighth and a quarter of the pitch (finer detail no pit can show;
 *    coarser and a cell would cover too few pixels), at most 4 Mpixel; the
 *    decoder box-reduces anything larger than 4 Mpixel as it reads;
 *  - E's radius: that of a disc of one cell's area, the region a pit's one
 *    albedo stands for;
 *  - uncovered plate (contain) is the bare surface a0: those pits stay at
 *    depth 0.
 */
#include "planner/planner.h"
#include "planner/place/coverage.h"
#include "planner/image/errmap.h"
#include "planner/depth/simulate.h"
#include "common/macro.h"

#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <string.h>

#define WORKING_MAX_PIXELS (4u << 20)

static int fail(char *err, size_t errsz, int code, const char *fmt, ...) _printf_(4, 5);
static int fail(char *err, size_t errsz, int code, const char *fmt, ...)
{
	if (err && errsz) {
		va_list ap;
		va_start(ap, fmt);
		vsnprintf(err, errsz, fmt, ap);
		va_end(ap);
	}
	return code;
}

static void report(const planner_progress_t *p, const char *stage, unsigned step, unsigned total, double cap)
{
	if (p && p->fn)
		p->fn(p->ud, stage, step, total, cap);
}

/* A huge image decodes for a while: its rows are the load stage's steps. */
static void report_load(void *userdata, uint64_t rows_done, uint64_t rows)
{
	report(userdata, "load", (unsigned)MIN(rows_done, (uint64_t)UINT_MAX), (unsigned)MIN(rows, (uint64_t)UINT_MAX), 0);
}

void planner_options_init(planner_options_t *o)
{
	memset(o, 0, sizeof *o);
	o->material = "wood";
	o->width = o->height = 130;
	o->margin = 5;
	o->wall = 0.2;
	o->fit = FIT_CONTAIN;
	o->method = PLACE_CCPD;
	o->lambda = 4;
	o->seed = 1;
	o->tone = TONE_LOCAL;
	o->depth = DEPTH_FIT;
	o->view_sigma = 0.5;
}

void planner_target_free(planner_target_t *t)
{
	raster_free(&t->target);
	raster_free(&t->errmap);
}

static int check_options(const planner_options_t *o, char *err, size_t errsz)
{
	if (!(o->width > 0) || !(o->height > 0) || !isfinite(o->width) || !isfinite(o->height))
		return fail(err, errsz, -EINVAL, "plate size %g x %g mm: both must be positive", o->width, o->height);
	if (!(o->margin >= 0) || 2 * o->margin >= MIN(o->width, o->height))
		return fail(err, errsz, -EINVAL, "margin %g mm leaves no room on a %g x %g mm plate", o->margin, o->width,
			    o->height);
	if (!(o->diameter >= 0) || !(o->wall >= 0) || !(o->pitch >= 0) || !(o->lambda >= 0) || !(o->view_sigma > 0))
		return fail(err, errsz, -EINVAL, "diameter, wall, pitch and lambda must be >= 0 and view sigma > 0");
	return 0;
}

static const char *plural(size_t n) { return n == 1 ? "" : "s"; }

/* Why the pits asked for (by count or by pitch) do not fit, and what helps. */
static int pits_do_not_fit(const planner_options_t *opt, const planner_target_t *t, size_t room, char *err,
			   size_t errsz)
{
	const double w = t->x1 - t->x0, h = t->y1 - t->y0;
	if (room == 0)
		return fail(err, errsz, -ENOSPC, "a pit of %g mm is larger than the %g x %g mm the plate leaves inside its "
			    "%g mm margin: use a smaller --diameter or --margin, or a larger --size", t->diameter, w, h,
			    opt->margin);
	char asked[160], remedy[96];
	if (opt->n_pits > 0)
		snprintf(asked, sizeof asked, "%zu pit%s do not fit", t->n_nominal, plural(t->n_nominal));
	else if (opt->pitch > 0)
		snprintf(asked, sizeof asked, "--pitch %g asks for %zu pit%s, which do not fit", opt->pitch, t->n_nominal,
			 plural(t->n_nominal));
	else
		snprintf(asked, sizeof asked, "the default pitch of %g mm asks for %zu pit%s, which do not fit",
			 1.25 * (t->diameter + opt->wall), t->n_nominal, plural(t->n_nominal));
	if (opt->pitch > 0)
		snprintf(remedy, sizeof remedy, "use a larger --pitch");
	else
		snprintf(remedy, sizeof remedy, "ask for --pits %zu or fewer", room);
	return fail(err, errsz, -ENOSPC, "%s: at most %zu pit%s of %g mm with a %g mm wall fit in %g x %g mm; %s, or use "
		    "a smaller --diameter or --wall", asked, room, plural(room), t->diameter, opt->wall, w, h, remedy);
}

int planner_prepare(const planner_options_t *opt, const image_source_t *src, const planner_progress_t *progress,
		    planner_target_t *t, char *err, size_t errsz)
{
	memset(t, 0, sizeof *t);
	int r = check_options(opt, err, errsz);
	if (r < 0 || (r = material_find(&t->material, opt->material ? opt->material : "wood", err, errsz)) < 0)
		return r;
	const material_t *m = &t->material;
	t->diameter = opt->diameter > 0 ? opt->diameter : m->pit_diameter;
	t->model = (depth_cell_model_t){ m, t->diameter };
	t->x0 = t->y0 = opt->margin;
	t->x1 = opt->width - opt->margin;
	t->y1 = opt->height - opt->margin;
	const double area = (t->x1 - t->x0) * (t->y1 - t->y0);
	if (opt->n_pits > 0)
		t->n_nominal = opt->n_pits;
	else {
		double pitch = opt->pitch > 0 ? opt->pitch : 1.25 * (t->diameter + opt->wall);
		t->n_nominal = (size_t)MAX(1.0, round(area / (sqrt(3) / 2 * pitch * pitch)));
	}
	const double r_pit = t->diameter / 2;
	size_t room = place_hex_capacity(t->x0 + r_pit, t->y0 + r_pit, t->x1 - r_pit, t->y1 - r_pit, t->diameter + opt->wall);
	if (t->n_nominal > room)
		return pits_do_not_fit(opt, t, room, err, errsz);
	t->cell_area = area / (double)t->n_nominal;
	t->pitch = sqrt(t->cell_area);
	depth_albedo_range(&t->model, t->cell_area, &t->albedo_lo, &t->albedo_hi);
	if (!(t->albedo_lo < t->albedo_hi - 1e-3))
		return fail(err, errsz, -EINVAL, "%s: cells of %.3g mm^2 with %g mm pits leave no albedo range to show an "
			    "image; use more pits or a larger diameter", m->name, t->cell_area, t->diameter);

	report(progress, "load", 0, 1, 0);
	_cleanup_raster_ raster_t img = { 0 };
	image_limits_t lim = { .max_pixels = opt->max_pixels, .max_out_pixels = WORKING_MAX_PIXELS,
			       .raise_hint = opt->max_pixels_hint, .progress = report_load, .progress_userdata = (void *)progress };
	if ((r = image_load_luminance(src, &lim, &img, &t->image, err, errsz)) < 0)
		return r;
	report(progress, "tone", 0, 1, 0);
	if ((r = tone_map(&img, opt->tone, t->albedo_lo, t->albedo_hi)) < 0)
		return fail(err, errsz, r, "tone mapping failed: %s", strerror(-r));
	t->range_used = tone_range_used(&img, t->albedo_lo, t->albedo_hi);
	if ((r = fit_image(&img, opt->fit, t->x0, t->y0, t->x1, t->y1, t->albedo_hi, t->pitch / 8, t->pitch / 4,
			   WORKING_MAX_PIXELS, &t->target)) < 0)
		return fail(err, errsz, r, "fitting the image onto the plate failed: %s", strerror(-r));
	report(progress, "errmap", 0, 1, 0);
	if ((r = errmap_compute(&t->target, sqrt(t->cell_area / M_PI), &t->errmap)) < 0) {
		planner_target_free(t);
		return fail(err, errsz, r, "error map failed: %s", strerror(-r));
	}
	t->error_scale = errmap_scale(&t->errmap);
	return 0;
}

typedef struct place_forward {
	const planner_progress_t *progress;
} place_forward_t;

static void forward_place_progress(void *ud, unsigned iteration, unsigned total, double capacity_error)
{
	const place_forward_t *f = ud;
	report(f->progress, "place", iteration, total, capacity_error);
}

int planner_place(const planner_options_t *opt, const planner_target_t *t, const planner_progress_t *progress,
		  place_result_t *placed, char *err, size_t errsz)
{
	place_params_t p;
	place_params_init(&p);
	p.method = opt->method;
	p.width = opt->width;
	p.height = opt->height;
	p.margin = opt->margin;
	p.diameter = t->diameter;
	p.wall = opt->wall;
	p.n_pits = opt->pitch > 0 && !opt->n_pits ? 0 : t->n_nominal;
	p.pitch = opt->pitch;
	p.lambda = t->error_scale > 0 ? opt->lambda / t->error_scale : 0; /* λ counts in units of mean E */
	p.iterations = opt->iterations;
	p.seed = opt->seed;
	p.error_map = &t->errmap;
	place_forward_t fwd = { progress };
	p.progress = forward_place_progress;
	p.progress_ud = &fwd;
	return place_pits(&p, placed, err, errsz);
}

/* The albedo each pit shows, within what its cell can reach; *clamped
 * counts the pits whose wish was out of reach. */
static int choose_albedos(const planner_options_t *opt, const planner_target_t *t, const place_result_t *pl,
			  depth_method_t method, const coverage_t *cov, double *albedo, double *lo, double *hi,
			  depth_fit_report_t *fit, const planner_progress_t *progress)
{
	depth_cell_mean(cov, &pl->cells, &t->target, albedo);
	for (size_t i = 0; i < pl->n; i++)
		depth_albedo_range(&t->model, pl->area[i] > 0 ? pl->area[i] : t->cell_area, &lo[i], &hi[i]);
	memset(fit, 0, sizeof *fit);
	if (method != DEPTH_FIT)
		return 0;
	report(progress, "depth", 0, 1, 0);
	depth_fit_options_t fo = { .view_sigma_mm = opt->view_sigma * t->pitch };
	return depth_fit(cov, &t->target, t->albedo_hi, lo, hi, &fo, albedo, fit);
}

static int fill_plan(const planner_options_t *opt, const planner_target_t *t, const place_result_t *pl,
		     const double *albedo, const double *lo, const double *hi, plan_t *out, size_t *clamped)
{
	const material_t *m = &t->material;
	plan_init(out);
	out->width = opt->width;
	out->height = opt->height;
	out->margin = opt->margin;
	out->diameter = t->diameter;
	out->wall = opt->wall;
	snprintf(out->material, sizeof out->material, "%s", m->name);
	int r = plan_set_table(out, m->depth, m->albedo, m->n_samples);
	if (r < 0)
		return r;
	out->cell_area = m->cell_area;
	out->max_depth = m->max_depth;
	out->plunge_feed = m->plunge_feed;
	out->spindle_rpm = m->spindle_rpm;
	snprintf(out->method, sizeof out->method, "%s", place_method_name(opt->method));
	out->lambda = opt->lambda;
	out->seed = opt->seed;
	out->pits = calloc(pl->n ? pl->n : 1, sizeof *out->pits);
	if (!out->pits)
		return -ENOMEM;
	out->n_pits = pl->n;
	*clamped = 0;
	for (size_t i = 0; i < pl->n; i++) {
		pit_t *p = &out->pits[i];
		double a = CLAMP(albedo[i], lo[i], hi[i]), cell = pl->area[i] > 0 ? pl->area[i] : t->cell_area;
		bool out_of_reach;
		p->x = pl->x[i];
		p->y = pl->y[i];
		p->weight = pl->w[i];
		p->area = pl->area[i];
		p->albedo = a;
		p->depth = depth_for_albedo(&t->model, cell, a, &out_of_reach);
		*clamped += fabs(a - albedo[i]) > MATERIAL_ALBEDO_TOLERANCE || out_of_reach;
	}
	return 0;
}

static int measure(const planner_options_t *opt, const planner_target_t *t, const place_result_t *pl,
		   const coverage_t *cov, const plan_t *plan, size_t clamped, const depth_fit_report_t *fit, metrics_t *m)
{
	_cleanup_free_ double *albedo = malloc((pl->n ? pl->n : 1) * sizeof *albedo);
	_cleanup_free_ float *P = malloc(cov->n_pixels * sizeof *P);
	if (!albedo || !P)
		return -ENOMEM;
	for (size_t i = 0; i < pl->n; i++)
		albedo[i] = depth_albedo_of(&t->model, pl->area[i] > 0 ? pl->area[i] : t->cell_area, plan->pits[i].depth);
	coverage_predict(cov, albedo, t->albedo_hi, P);
	memset(m, 0, sizeof *m);
	int r = metrics_images(&t->target, P, t->pitch, t->albedo_hi - t->albedo_lo, m);
	if (r < 0 || (opt->pattern_metrics &&
		      (r = metrics_pattern_visibility(&t->target, P, &t->errmap, t->error_scale, t->pitch, m)) < 0))
		return r;
	m->pits = pl->n;
	m->clamped = clamped;
	m->capacity_error = metrics_capacity_error(pl->area, pl->n, (t->x1 - t->x0) * (t->y1 - t->y0));
	m->delta_x = pl->min_spacing_norm;
	m->mean_error_at_pits = metrics_mean_at(&t->errmap, pl->x, pl->y, pl->n);
	m->error_scale = t->error_scale;
	m->albedo_range_used = t->range_used;
	m->fit_start_error = fit->start_error;
	m->fit_end_error = fit->end_error;
	m->fit_iterations = fit->iterations;
	return 0;
}

int planner_finish(const planner_options_t *opt, const planner_target_t *t, const place_result_t *pl,
		   depth_method_t depth, const planner_progress_t *progress, plan_t *out, metrics_t *m_out, char *err,
		   size_t errsz)
{
	const size_t n = pl->n ? pl->n : 1;
	_cleanup_free_ double *albedo = malloc(n * sizeof *albedo);
	_cleanup_free_ double *lo = malloc(n * sizeof *lo);
	_cleanup_free_ double *hi = malloc(n * sizeof *hi);
	coverage_t cov;
	depth_fit_report_t fit;
	metrics_t m;
	size_t clamped = 0;
	plan_init(out);
	if (!albedo || !lo || !hi)
		return -ENOMEM;
	int r = coverage_build(&pl->cells, &t->target, &cov);
	if (r < 0)
		return fail(err, errsz, r, "cell coverage failed: %s", strerror(-r));
	if ((r = choose_albedos(opt, t, pl, depth, &cov, albedo, lo, hi, &fit, progress)) < 0 ||
	    (r = fill_plan(opt, t, pl, albedo, lo, hi, out, &clamped)) < 0) {
		coverage_free(&cov);
		plan_free(out);
		return fail(err, errsz, r, "choosing depths failed: %s", strerror(-r));
	}
	report(progress, "metrics", 0, 1, 0);
	r = measure(opt, t, pl, &cov, out, clamped, &fit, &m);
	coverage_free(&cov);
	if (r < 0 || (r = metrics_to_json(&m, &out->metrics_json)) < 0) {
		plan_free(out);
		return fail(err, errsz, r, "metrics failed: %s", strerror(-r));
	}
	if (m_out)
		*m_out = m;
	char why[512];
	if ((r = plan_check_manufacturable(out, why, sizeof why)) < 0) {
		plan_free(out);
		return fail(err, errsz, r, "the plan is not manufacturable: %s", why);
	}
	if (opt->preview_path || opt->pitmap_path)
		report(progress, "preview", 0, 1, 0);
	if ((opt->preview_path && (r = simulate_write_preview(out, &t->material, opt->preview_path, err, errsz)) < 0) ||
	    (opt->pitmap_path && (r = simulate_write_pitmap(out, opt->pitmap_path, err, errsz)) < 0)) {
		plan_free(out);
		return r;
	}
	return 0;
}

int planner_run(const planner_options_t *opt, const image_source_t *src, const planner_progress_t *progress,
		plan_t *out, char *err, size_t errsz)
{
	planner_target_t t;
	plan_init(out);
	int r = planner_prepare(opt, src, progress, &t, err, errsz);
	if (r < 0)
		return r;
	_cleanup_place_result_ place_result_t placed = { 0 };
	r = planner_place(opt, &t, progress, &placed, err, errsz);
	if (r >= 0)
		r = planner_finish(opt, &t, &placed, opt->depth, progress, out, NULL, err, errsz);
	planner_target_free(&t);
	return r;
}
