/*
 * metrics.c — RMSE, eye-filtered RMSE and SSIM of a prediction against its
 * target, and the placement measures (metrics.h).
 *
 * SSIM (Wang et al. 2004) is computed on the eye-filtered images, with the
 * local means, variances and covariance taken under a Gaussian window of
 * 1.5 pitches (the window is in pitches, not pixels, so the number does
 * not depend on the raster's resolution), C1 = (0.01 L)^2, C2 = (0.03 L)^2
 * with L the target's albedo range, and the map averaged over the raster.
 *
 * The pattern visibility is a discrete Fourier transform of the masked
 * residual, separable (rows, then columns), at the raster's own frequency
 * bins up to 1.5 cycles a pitch only: a full FFT would compute every
 * frequency up to the pixel Nyquist, of which the pit pattern occupies a
 * small square. The residual is first box-reduced to pixels of about a
 * quarter pitch, which still resolves 1.5 cycles a pitch (2 at Nyquist).
 */
#include "planner/depth/metrics.h"
#include "planner/image/blur.h"
#include "common/macro.h"

#include <jansson.h>
#include <math.h>
#include <stdbool.h>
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

/* RMS of a - b over the pixels inside (interior) or outside (border) a
 * band of `band` mm along the raster's edges. */
static double rmse_region(const raster_t *g, const float *a, const float *b, double band, bool interior)
{
	const double bi = band / g->sx, bj = band / g->sy;
	double s = 0;
	size_t n = 0;
	for (size_t j = 0; j < g->height; j++)
		for (size_t i = 0; i < g->width; i++) {
			const double ci = (double)i + 0.5, cj = (double)j + 0.5;
			const bool inside = ci >= bi && ci <= (double)g->width - bi && cj >= bj && cj <= (double)g->height - bj;
			if (inside != interior)
				continue;
			const size_t k = j * g->width + i;
			s += ((double)a[k] - b[k]) * ((double)a[k] - b[k]);
			n++;
		}
	return n ? sqrt(s / (double)n) : 0;
}

static int pattern_visibility(const raster_t *target, const float *prediction, const raster_t *E, double error_scale,
			      double pitch, double *out)
{
	const size_t factor = (size_t)MAX(1.0, floor(pitch / 4 / MAX(target->sx, target->sy)));
	const size_t w = target->width / factor, h = target->height / factor;
	*out = 0;
	if (w < 4 || h < 4)
		return 0;
	_cleanup_free_ double *r = calloc(w * h, sizeof *r);
	if (!r)
		return -ENOMEM;
	double sum = 0;
	size_t flat = 0;
	for (size_t j = 0; j < h * factor; j++)
		for (size_t i = 0; i < w * factor; i++) {
			const size_t k = j * target->width + i;
			if (error_scale > 0 && E->v[k] >= 0.5 * error_scale)
				continue;
			const double d = (double)prediction[k] - target->v[k];
			r[(j / factor) * w + i / factor] += d / (double)(factor * factor);
			sum += d;
			flat++;
		}
	if (flat < 16)
		return 0;
	/* no DC: the mean residual of the flat pixels is a tone offset, not a pattern */
	const double mean = sum / (double)flat;
	for (size_t j = 0; j < h * factor; j++)
		for (size_t i = 0; i < w * factor; i++) {
			const size_t k = j * target->width + i;
			if (!(error_scale > 0 && E->v[k] >= 0.5 * error_scale))
				r[(j / factor) * w + i / factor] -= mean / (double)(factor * factor);
		}
	const double sx = target->sx * (double)factor, sy = target->sy * (double)factor;
	const long kx_max = (long)MIN((double)(w / 2), ceil(1.5 * (double)w * sx / pitch));
	const long ky_max = (long)MIN((double)(h / 2), ceil(1.5 * (double)h * sy / pitch));
	const size_t nkx = (size_t)(2 * kx_max + 1);
	_cleanup_free_ double *cw = malloc(w * sizeof *cw), *sw = malloc(w * sizeof *sw);
	_cleanup_free_ double *ch = malloc(h * sizeof *ch), *sh = malloc(h * sizeof *sh);
	_cleanup_free_ double *rr = calloc(h * nkx, sizeof *rr), *ri = calloc(h * nkx, sizeof *ri);
	if (!cw || !sw || !ch || !sh || !rr || !ri)
		return -ENOMEM;
	for (size_t i = 0; i < w; i++) {
		cw[i] = cos(2 * M_PI * (double)i / (double)w);
		sw[i] = -sin(2 * M_PI * (double)i / (double)w);
	}
	for (size_t j = 0; j < h; j++) {
		ch[j] = cos(2 * M_PI * (double)j / (double)h);
		sh[j] = -sin(2 * M_PI * (double)j / (double)h);
	}
	for (size_t j = 0; j < h; j++) /* rows: R_j(kx) = sum_i r e^{-2πi kx i / w} */
		for (long kx = -kx_max; kx <= kx_max; kx++) {
			const size_t step = (size_t)((kx % (long)w + (long)w) % (long)w);
			double a = 0, b = 0;
			size_t phase = 0;
			for (size_t i = 0; i < w; i++, phase = phase + step >= w ? phase + step - w : phase + step) {
				a += r[j * w + i] * cw[phase];
				b += r[j * w + i] * sw[phase];
			}
			rr[j * nkx + (size_t)(kx + kx_max)] = a;
			ri[j * nkx + (size_t)(kx + kx_max)] = b;
		}
	double peak = 0, total = 0;
	size_t count = 0;
	for (long ky = 0; ky <= ky_max; ky++) /* columns, half plane: the spectrum of a real image is symmetric */
		for (size_t c = 0; c < nkx; c++) {
			const double fx = ((double)c - (double)kx_max) / ((double)w * sx), fy = (double)ky / ((double)h * sy);
			const double f = hypot(fx, fy) * pitch;
			if (f < 0.3 || f > 1.5)
				continue;
			double a = 0, b = 0;
			size_t phase = 0;
			for (size_t j = 0; j < h; j++, phase = phase + (size_t)ky >= h ? phase + (size_t)ky - h : phase + (size_t)ky) {
				a += rr[j * nkx + c] * ch[phase] - ri[j * nkx + c] * sh[phase];
				b += rr[j * nkx + c] * sh[phase] + ri[j * nkx + c] * ch[phase];
			}
			const double p = a * a + b * b;
			peak = MAX(peak, p);
			total += p;
			count++;
		}
	*out = count && total > 0 ? peak / (total / (double)count) : 0;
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
		if (k == 0) {
			m->rmse_eye_interior = rmse_region(target, gt, gp, 2 * pitch, true);
			m->rmse_eye_border = rmse_region(target, gt, gp, 2 * pitch, false);
		}
		if ((r = ssim(target, gp, gt, 1.5 * pitch, albedo_range, ss[k])) < 0)
			return r;
	}
	return 0;
}

int metrics_pattern_visibility(const raster_t *target, const float *prediction, const raster_t *E, double error_scale,
				double pitch, metrics_t *m)
{
	return pattern_visibility(target, prediction, E, error_scale, pitch, &m->pattern_visibility);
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
	json_t *o = json_pack("{sIsIsfsfsfsfsfsfsfsfsfsfsfsfsfsfsfsfsi}", "pits", (json_int_t)m->pits, "clamped",
			      (json_int_t)m->clamped, "pitch", m->pitch, "rmse", m->rmse, "rmse_eye_0.5", m->rmse_eye_half,
			      "rmse_eye_1", m->rmse_eye_one, "ssim_eye_0.5", m->ssim_eye_half, "ssim_eye_1", m->ssim_eye_one,
			      "capacity_error", m->capacity_error, "delta_x", m->delta_x, "mean_error_at_pits",
			      m->mean_error_at_pits, "error_scale", m->error_scale, "albedo_range_used",
			      m->albedo_range_used, "rmse_eye_interior", m->rmse_eye_interior, "rmse_eye_border",
			      m->rmse_eye_border, "pattern_visibility", m->pattern_visibility, "fit_start_error", m->fit_start_error, "fit_end_error", m->fit_end_error,
			      "fit_iterations", m->fit_iterations);
	if (!o)
		return -ENOMEM;
	*json = json_dumps(o, JSON_COMPACT | JSON_REAL_PRECISION(8));
	json_decref(o);
	return *json ? 0 : -ENOMEM;
}
