/*
 * depth.c — albedo per pit, and depth per albedo (depth.h).
 *
 * The fit. The eye sees G P, the prediction P = M^T a + u b (u: the part of
 * each pixel no cell reaches, b: the bare surface) blurred by the eye's
 * Gaussian G; the target is seen as G T. The albedos minimise
 *
 *     f(a) = 1/2 || G (M^T a + u b) - G T ||^2,   lo <= a <= hi,
 *
 * a convex quadratic with box bounds; grad f = M G^T (G P - G T). It is
 * solved by FISTA (accelerated projected gradient, Beck and Teboulle) with
 * the step 1/L, L the largest eigenvalue of M G^T G M^T found by a few
 * power iterations, and O'Donoghue and Candes' gradient restart, which
 * keeps the momentum from overshooting when bounds become active. Each
 * iteration costs two separable blurs and two sweeps of the sparse M. At
 * the default eye (sigma = half a pitch) the problem is well conditioned
 * (a checkerboard of pits keeps ~half its contrast through G): the error
 * is within 0.2 % of its floor after ~20 iterations, and the fit stops
 * when five iterations have improved it by less than `tolerance` (0.1 %)
 * of itself. A wider eye converges more slowly and the cap stops it. Warm-started from the cell means, every iterate
 * stays inside the bounds by construction.
 */
#include "planner/depth/depth.h"
#include "planner/image/blur.h"
#include "common/macro.h"

#include <math.h>
#include <string.h>

#define DEPTH_FIT_WINDOW 5

/* (a / A) (A_c / a_c): how much of a calibration pit's darkening a pit of
 * this diameter in a cell of this area shows. */
static double darkening_scale(const depth_cell_model_t *dm, double cell_area)
{
	const material_t *m = dm->material;
	double a = dm->pit_diameter * dm->pit_diameter, a_c = m->pit_diameter * m->pit_diameter;
	return (a / a_c) * (m->cell_area / cell_area);
}

double depth_albedo_of(const depth_cell_model_t *dm, double cell_area, double depth)
{
	const double a0 = dm->material->albedo[0];
	return a0 - darkening_scale(dm, cell_area) * (a0 - material_albedo_at(dm->material, depth));
}

void depth_albedo_range(const depth_cell_model_t *dm, double cell_area, double *lo, double *hi)
{
	*hi = dm->material->albedo[0];
	*lo = MAX(depth_albedo_of(dm, cell_area, dm->material->max_depth), 0.0);
}

double depth_for_albedo(const depth_cell_model_t *dm, double cell_area, double albedo, bool *clamped)
{
	const double a0 = dm->material->albedo[0];
	/* the calibration-cell albedo with the same darkening */
	double alpha_c = a0 - (a0 - albedo) / darkening_scale(dm, cell_area);
	return material_depth_for(dm->material, alpha_c, clamped);
}

void depth_cell_mean(const coverage_t *cov, const power_diagram_t *cells, const raster_t *target, double *albedo)
{
	coverage_cell_mean(cov, cells, target, target->v, albedo);
}

/* The eye-filtered residual G P - G T for albedos a, and its RMS. */
static int residual(const coverage_t *cov, const raster_t *g, const float *GT, double background, const double *a,
		    double sigma, float *P, double *rms)
{
	coverage_predict(cov, a, background, P);
	int r = blur_gaussian(g, P, P, sigma);
	if (r < 0)
		return r;
	double s = 0;
	for (size_t p = 0; p < cov->n_pixels; p++) {
		P[p] -= GT[p];
		s += (double)P[p] * P[p];
	}
	*rms = sqrt(s / (double)cov->n_pixels);
	return 0;
}

/* grad = M G^T R (R is overwritten). */
static int gradient(const coverage_t *cov, const raster_t *g, float *R, double sigma, double *grad)
{
	int r = blur_adjoint(g, R, R, sigma);
	if (r < 0)
		return r;
	coverage_adjoint(cov, R, grad);
	return 0;
}

/* The largest eigenvalue of H = M G^T G M^T, from above (power iteration
 * on a deterministic start, with 20 % margin: a step of 1/L must not be
 * longer than 1/lambda_max). */
static int lipschitz(const coverage_t *cov, const raster_t *g, double sigma, double *v, double *hv, float *P,
		     double *L)
{
	const size_t n = cov->n_cells;
	double lambda = 0;
	for (size_t i = 0; i < n; i++)
		v[i] = 1.0 + 0.5 * sin(12.9898 * (double)i);
	for (int it = 0; it < 12; it++) {
		double norm = 0;
		for (size_t i = 0; i < n; i++)
			norm += v[i] * v[i];
		norm = sqrt(norm);
		for (size_t i = 0; i < n; i++)
			v[i] /= norm;
		coverage_predict(cov, v, 0, P);
		int r = blur_gaussian(g, P, P, sigma);
		if (r < 0 || (r = gradient(cov, g, P, sigma, hv)) < 0)
			return r;
		lambda = 0;
		for (size_t i = 0; i < n; i++)
			lambda += v[i] * hv[i];
		memcpy(v, hv, n * sizeof *v);
	}
	*L = 1.2 * lambda;
	return 0;
}

int depth_fit(const coverage_t *cov, const raster_t *target, double background, const double *lo, const double *hi,
	      const depth_fit_options_t *opt, double *a, depth_fit_report_t *report)
{
	const size_t n = cov->n_cells, np = cov->n_pixels;
	const double sigma = opt->view_sigma_mm;
	const int max_it = opt->max_iterations > 0 ? opt->max_iterations : 100;
	const double tol = opt->tolerance > 0 ? opt->tolerance : 1e-3;
	double recent[DEPTH_FIT_WINDOW];
	memset(report, 0, sizeof *report);
	if (n == 0)
		return 0;
	_cleanup_free_ float *GT = malloc(np * sizeof *GT);
	_cleanup_free_ float *P = malloc(np * sizeof *P);
	_cleanup_free_ double *y = malloc(n * sizeof *y);
	_cleanup_free_ double *prev = malloc(n * sizeof *prev);
	_cleanup_free_ double *grad = malloc(n * sizeof *grad);
	if (!GT || !P || !y || !prev || !grad)
		return -ENOMEM;
	int r = blur_gaussian(target, target->v, GT, sigma);
	double L, rms;
	if (r < 0 || (r = lipschitz(cov, target, sigma, y, grad, P, &L)) < 0)
		return r;
	if (!(L > 0))
		return 0;

	for (size_t i = 0; i < n; i++)
		y[i] = prev[i] = a[i] = CLAMP(a[i], lo[i], hi[i]);
	if ((r = residual(cov, target, GT, background, a, sigma, P, &rms)) < 0)
		return r;
	report->start_error = rms;
	double t = 1;
	int it;
	for (it = 0; it < max_it; it++) {
		if ((r = residual(cov, target, GT, background, y, sigma, P, &rms)) < 0 ||
		    (r = gradient(cov, target, P, sigma, grad)) < 0)
			return r;
		/* stop once a window of iterations has bought less than tol of the error */
		if (it >= DEPTH_FIT_WINDOW && recent[it % DEPTH_FIT_WINDOW] - rms < tol * rms)
			break;
		recent[it % DEPTH_FIT_WINDOW] = rms;
		double moved = 0, restart = 0;
		for (size_t i = 0; i < n; i++) {
			prev[i] = a[i];
			a[i] = CLAMP(y[i] - grad[i] / L, lo[i], hi[i]);
			moved = MAX(moved, fabs(a[i] - prev[i]));
			restart += (y[i] - a[i]) * (a[i] - prev[i]);
		}
		if (moved == 0) {
			it++;
			break;
		}
		double t_next = restart > 0 ? 1 : (1 + sqrt(1 + 4 * t * t)) / 2;
		double beta = restart > 0 ? 0 : (t - 1) / t_next;
		for (size_t i = 0; i < n; i++)
			y[i] = CLAMP(a[i] + beta * (a[i] - prev[i]), lo[i], hi[i]);
		t = t_next;
	}
	report->iterations = it;
	if ((r = residual(cov, target, GT, background, a, sigma, P, &rms)) < 0)
		return r;
	report->end_error = rms;
	return 0;
}
