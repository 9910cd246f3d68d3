/*
 * metrics.c — RMSE, eye-filtered RMSE and SSIM of a prediction against its
 * target, and the placement measures (metrics.h).
 *
 * SSIM (Wang et al. 2004) is computed on the eye-filtered images, with the
 * local means, variances and covariance taken under a Gaussian window of
 * 1.5 pitches (the window is in pitches, not pixels, so the number does
 * not depend on the raster's resolution), C1 = (0.01 L)^2, C2 = (0.03 L)^2
 * with L the target's albedo range, and the map averaged over the raster.
 */
#include "planner/depth/metrics.h"
#include "planner/image/blur.h"
#include "common/macro.h"

#include <jansson.h>
#include <math.h>
#include <string.h>

static double rmse(const float *a, const float *b, size_t n)
{
	double s = 0;
	for (size_t i = 0; i < n; i++)
		s += ((double)a[i] - b[i]) * ((double)a[i] - b[i]);
	return sqrt(s / (double)n);
}

static int ssim(const raster_t *g, const float *x, const float *y, double window_mm, double range, double *out)
{
	const size_t n = g->width * g->height;
	_cleanup_free_ float *mx = malloc(n * sizeof *mx), *my = malloc(n * sizeof *my);
	_cleanup_free_ float *xx = malloc(n * sizeof *xx), *yy = malloc(n * sizeof *yy), *xy = malloc(n * sizeof *xy);
	if (!mx || !my || !xx || !yy || !xy)
		return -ENOMEM;
	for (size_t i = 0; i < n; i++) {
		xx[i] = x[i] * x[i];
		yy[i] = y[i] * y[i];
		xy[i] = x[i] * y[i];
	}
	int r;
	if ((r = blur_gaussian(g, x, mx, window_mm)) < 0 || (r = blur_gaussian(g, y, my, window_mm)) < 0 ||
	    (r = blur_gaussian(g, xx, xx, window_mm)) < 0 || (r = blur_gaussian(g, yy, yy, window_mm)) < 0 ||
	    (r = blur_gaussian(g, xy, xy, window_mm)) < 0)
		return r;
	const double c1 = (0.01 * range) * (0.01 * range), c2 = (0.03 * range) * (0.03 * range);
	double s = 0;
	for (size_t i = 0; i < n; i++) {
		double ux = mx[i], uy = my[i];
		double vx = MAX(xx[i] - ux * ux, 0.0), vy = MAX(yy[i] - uy * uy, 0.0), cxy = xy[i] - ux * uy;
		s += ((2 * ux * uy + c1) * (2 * cxy + c2)) / ((ux * ux + uy * uy + c1) * (vx + vy + c2));
	}
	*out = s / (double)n;
	return 0;
}

int metrics_images(const raster_t *target, const float *prediction, double pitch, double albedo_range, metrics_t *m)
{
	const size_t n = target->width * target->height;
	_cleanup_free_ float *gt = malloc(n * sizeof *gt), *gp = malloc(n * sizeof *gp);
	if (!gt || !gp)
		return -ENOMEM;
	m->pitch = pitch;
	m->rmse = rmse(target->v, prediction, n);
	const double sigmas[2] = { 0.5 * pitch, 1.0 * pitch };
	double *rm[2] = { &m->rmse_eye_half, &m->rmse_eye_one }, *ss[2] = { &m->ssim_eye_half, &m->ssim_eye_one };
	for (int k = 0; k < 2; k++) {
		int r;
		if ((r = blur_gaussian(target, target->v, gt, sigmas[k])) < 0 ||
		    (r = blur_gaussian(target, prediction, gp, sigmas[k])) < 0)
			return r;
		*rm[k] = rmse(gt, gp, n);
		if ((r = ssim(target, gp, gt, 1.5 * pitch, albedo_range, ss[k])) < 0)
			return r;
	}
	return 0;
}

double metrics_capacity_error(const double *areas, size_t n, double total_area)
{
	double worst = 0;
	for (size_t i = 0; i < n; i++)
		worst = MAX(worst, fabs(areas[i] * (double)n / total_area - 1));
	return worst;
}

double metrics_mean_at(const raster_t *E, const double *x, const double *y, size_t n)
{
	double s = 0;
	for (size_t i = 0; i < n; i++)
		s += raster_sample(E, x[i], y[i]);
	return n ? s / (double)n : 0;
}

int metrics_to_json(const metrics_t *m, char **json)
{
	json_t *o = json_pack("{sIsIsfsfsfsfsfsfsfsfsfsfsfsi}", "pits", (json_int_t)m->pits, "clamped",
			      (json_int_t)m->clamped, "pitch", m->pitch, "rmse", m->rmse, "rmse_eye_0.5", m->rmse_eye_half,
			      "rmse_eye_1", m->rmse_eye_one, "ssim_eye_0.5", m->ssim_eye_half, "ssim_eye_1", m->ssim_eye_one,
			      "capacity_error", m->capacity_error, "delta_x", m->delta_x, "mean_error_at_pits",
			      m->mean_error_at_pits, "fit_start_error", m->fit_start_error, "fit_end_error", m->fit_end_error,
			      "fit_iterations", m->fit_iterations);
	if (!o)
		return -ENOMEM;
	*json = json_dumps(o, JSON_COMPACT | JSON_REAL_PRECISION(8));
	json_decref(o);
	return *json ? 0 : -ENOMEM;
}
