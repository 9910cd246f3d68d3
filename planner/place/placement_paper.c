/*
 * placement_paper.c — the paper's Lloyd-type algorithm (§5.4), as its MOVE
 * pseudo-code states, kept so that ccpd can be compared with it.
 *
 * For every cell, each step:
 *   1. translate the mean of the cell's vertices to the origin;
 *   2-9. fan the cell into triangles (origin, v_i, v_i+1), each with area
 *      a_i = (x_i y_i+1 - x_i+1 y_i)/2 and centroid c_i = (v_i + v_i+1)/3,
 *      weighted by omega_i = exp(-λ E(c_i)) — one sample per triangle;
 *   10. the new centre is sum(omega_i a_i c_i) / sum(omega_i a_i);
 *   11-15. dA = 1/N - A_p/A (areas as fractions of the domain) and the
 *      weight moves by dA^2 towards equal areas.
 * Coordinates are the paper's: the weight is measured in units of the
 * domain's area. Under eq. 2's distance |p - x|^2 - w a cell grows with w,
 * so "towards equal areas" means w += dA^2 when the cell is too small; the
 * pseudo-code's literal sign would shrink it further. The rule's steps are
 * blind to the neighbours' weights, which is why its areas do not converge
 * (measured: still several percent off after thousands of steps); ccpd
 * replaces it with Newton's method.
 *
 * The paper keeps nothing apart during the iteration; place_pits() repairs
 * the spacing of the result and reports how many pits that moved.
 */
#include "planner/place/placement_internal.h"
#include "common/macro.h"

#include <math.h>
#include <string.h>

#define PAPER_DEFAULT_ITERATIONS 100

struct move_job {
	const power_diagram_t *pd;
	const raster_t *error_map; /* NULL: omega = 1 */
	double lambda, inv_area, inv_n;
	double *x, *y, *w;         /* centres and weights (domain-area units), updated in place */
};

static void move_range(void *ctx, size_t begin, size_t end)
{
	const struct move_job *job = ctx;
	const power_diagram_t *pd = job->pd;
	for (size_t p = begin; p < end; p++) {
		const size_t v0 = pd->cell_start[p], m = pd->cell_start[p + 1] - v0;
		double area = 0;
		if (m >= 3) {
			double ox = 0, oy = 0;
			for (size_t i = 0; i < m; i++) {
				ox += pd->vx[v0 + i] / (double)m;
				oy += pd->vy[v0 + i] / (double)m;
			}
			double pcx = 0, pcy = 0, omega = 0;
			for (size_t i = 0; i < m; i++) {
				const size_t k = v0 + i, k1 = v0 + (i + 1) % m;
				const double xi = pd->vx[k] - ox, yi = pd->vy[k] - oy;
				const double xj = pd->vx[k1] - ox, yj = pd->vy[k1] - oy;
				const double a = (xi * yj - xj * yi) / 2;
				const double cx = (xi + xj) / 3, cy = (yi + yj) / 3;
				const double om = job->error_map ?
					exp(-job->lambda * raster_sample(job->error_map, cx + ox, cy + oy)) : 1;
				pcx += om * a * cx;
				pcy += om * a * cy;
				area += a;
				omega += om * a;
			}
			if (omega > 0) {
				job->x[p] = pcx / omega + ox;
				job->y[p] = pcy / omega + oy;
			}
		}
		const double dA = job->inv_n - area * job->inv_area;
		job->w[p] += dA > 0 ? dA * dA : -dA * dA;
	}
}

int place_paper(const place_params_t *p, const place_domain_t *d, place_result_t *out)
{
	const size_t n = out->n;
	const unsigned total = p->iterations ? p->iterations : PAPER_DEFAULT_ITERATIONS;
	const double area = place_domain_area(d);
	_cleanup_free_ double *w = calloc(n, sizeof *w); /* domain-area units */
	if (!w)
		return -ENOMEM;
	int r = place_initial_layout(n, d, p->seed, out->x, out->y);
	if (r < 0)
		return r;
	struct move_job job = { .error_map = p->lambda > 0 ? p->error_map : NULL, .lambda = p->lambda,
				.inv_area = 1 / area, .inv_n = 1 / (double)n, .x = out->x, .y = out->y, .w = w };
	_cleanup_power_diagram_ power_diagram_t pd = { 0 };
	for (unsigned k = 0; k < total; k++) {
		for (size_t i = 0; i < n; i++)
			out->w[i] = w[i] * area;
		power_diagram_t next;
		r = place_build(out->x, out->y, out->w, n, d, &pd, &next);
		if (r < 0)
			return r;
		power_diagram_free(&pd);
		pd = next;
		const double cap = capacity_error(&pd, area);
		job.pd = &pd;
		place_parallel(n, place_threads(p), move_range, &job);
		out->iterations_run = k + 1;
		if (p->progress)
			p->progress(p->progress_ud, k + 1, total, cap);
	}
	for (size_t i = 0; i < n; i++)
		out->w[i] = w[i] * area;
	return 0;
}
