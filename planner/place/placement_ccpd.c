/*
 * placement_ccpd.c — the default method: an equal-area centroidal power
 * diagram, with centroids drawn away from high-error image regions.
 *
 * Each Lloyd step:
 *   1. equal areas: when the diagram of the current sites and weights is
 *      more than 2 % off equal areas, one damped Newton step on the
 *      weights (placement_capacity.c, its system solved loosely by CG),
 *      whose line-search diagram becomes the step's diagram. Reusing the
 *      previous step's weights, a Newton step brings the areas to ~0.1 %
 *      and a move takes them 1-3 % off again, so about every other step
 *      needs one. A tighter bound buys nothing the final solve does not:
 *      at 0.5 % (a step nearly every time), 10k pits at λ = 4 took 43
 *      builds in Newton steps instead of 31, for the same δ_X and mean E
 *      (also at 100k, and at λ = 0);
 *   2. each cell's centroid under the density rho = exp(-λ E), integrated
 *      over the cell polygon: the cell is fanned into triangles and each
 *      triangle cut into m^2 congruent sub-triangles of at most one pixel
 *      of the error map each, rho sampled (bilinearly) at each
 *      sub-triangle's centroid. That is the midpoint rule at pixel
 *      resolution, not one sample per triangle;
 *   3. the sites move to those centroids, then spacing_relax() projects them
 *      back onto the manufacturable set (inside the centre box, diameter +
 *      wall apart), so that large λ cannot pile pits up along an edge. A
 *      few dozen pairs may stay too close after the step's sweeps; the
 *      next steps and the final repair free them (10k pits on a photo:
 *      about 120 pits moved by the repair, none dropped). On a plate packed
 *      close to the hexagonal limit (place_dense()) they would not be
 *      freed, so there a move that leaves conflicts is not taken and the
 *      loop ends on the last clean layout (without that, 380 pits on
 *      19 x 19 mm at λ = 4 kept conflicts to the end and the repair dropped
 *      130 of them);
 *   4. the diagram of the moved sites with the same weights (if that hides
 *      a cell, from zero weights: the Voronoi diagram, where no distinct
 *      interior site has an empty cell).
 * That is one or two diagram builds per step. The loop stops after the
 * requested steps, or once no site moves by 1e-4 of the pitch; place_pits()
 * then solves the areas of the final sites to 1e-10.
 *
 * Irregularity. Lloyd's iteration drifts towards the hexagonal lattice,
 * the minimum of its energy; started from a jittered lattice it relaxes
 * straight back into it (ψ6 0.99 over a 10k-pit plate, pattern.h). Here it
 * starts from dart throwing (place_initial_layout()), which has no lattice
 * to return to, and runs only CCPD_DEFAULT_ITERATIONS steps: the equal-area
 * constraint holds the set in one of the many irregular local minima of
 * the capacity-constrained energy (Balzer's CCVT, de Goes et al.'s BNOT),
 * but each further step still grows hexagonal grains a little. Measured on
 * photos at 10k pits, λ = 0: 10 steps ψ6 local 0.55, 16 steps 0.60, 40
 * steps 0.70 (global 0.01-0.04 throughout); δ_X is 0.776 from 10 steps on,
 * and mean E at the pits stops falling after 10 at λ = 4. The border band
 * gets the same treatment as the interior, so it looks the same: its
 * nearest-neighbour distance is within 1 % of the interior's at λ = 0.
 *
 * Moving sites and solving weights together in one build per step (the
 * Newton step computed before the move, applied after it) was tried: the
 * areas then drift 20-60 % off and the loop does not settle.
 *
 * The centroid integration is independent per cell and is split across
 * threads; every cell's result depends only on its own polygon, so the
 * placement is the same for a seed whatever the thread count.
 */
#include "planner/place/placement_internal.h"
#include "common/macro.h"

#include <math.h>
#include <string.h>
#include <unistd.h>

#define CCPD_DEFAULT_ITERATIONS 12
/* the areas each Lloyd step works with: equal to 2 % */
#define STEP_TOLERANCE 2e-2
/* and the relative residual its Newton systems are solved to */
#define STEP_SOLVE 0.05
/* projection sweeps after each centroid move (they stop once clean) */
#define STEP_SWEEPS 50
/* the least centre distance the steps keep, in hex spacings, when it is
 * more than diameter + wall: a large λ crowds pits against both sides of
 * an edge, and this keeps them a well-spaced set (δ_X) there too */
#define STEP_SPREAD 0.77

unsigned place_threads(const place_params_t *p)
{
	if (p->threads)
		return p->threads;
	long n = sysconf(_SC_NPROCESSORS_ONLN);
	return n > 0 ? (unsigned)MIN(n, 64L) : 1;
}

/* rho = exp(-λ (E - min E)) at every pixel; the shift cancels in a
 * centroid and keeps rho from underflowing. */
static int density_raster(const raster_t *error_map, double lambda, raster_t *rho)
{
	int r = raster_alloc(rho, error_map->width, error_map->height);
	if (r < 0)
		return r;
	rho->x0 = error_map->x0;
	rho->y1 = error_map->y1;
	rho->sx = error_map->sx;
	rho->sy = error_map->sy;
	const size_t count = error_map->width * error_map->height;
	float lo = INFINITY;
	for (size_t k = 0; k < count; k++)
		lo = MIN(lo, error_map->v[k]);
	for (size_t k = 0; k < count; k++)
		rho->v[k] = (float)exp(-lambda * (double)(error_map->v[k] - lo));
	return 0;
}

struct centroid_job {
	const power_diagram_t *pd;
	const raster_t *rho;      /* NULL: unweighted, the diagram's own centroids */
	double pixel;             /* the finest sub-triangle edge worth sampling */
	double *cx, *cy;
};

/* ∫rho and ∫rho·x over triangle (a, b, c), midpoint rule on m^2
 * sub-triangles, m chosen so that each has at most a pixel's area (and
 * m >= 2, so never one sample per fan triangle): (i, j) up-triangles have their centroid at barycentric
 * ((3i+1)/3m, (3j+1)/3m), down-triangles at ((3i+2)/3m, (3j+2)/3m). */
static void integrate_triangle(const raster_t *rho, double pixel, double ax, double ay, double bx, double by,
			       double cx, double cy, double *mass, double *mx, double *my)
{
	const double ux = bx - ax, uy = by - ay, vx = cx - ax, vy = cy - ay;
	const double area = fabs(ux * vy - uy * vx) / 2;
	const int m = (int)CLAMP(ceil(sqrt(area) / pixel), 2.0, 256.0);
	double s = 0, sx = 0, sy = 0;
	for (int i = 0; i < m; i++)
		for (int j = 0; i + j < m; j++)
			for (int down = 0; down < 2 && !(down && i + j == m - 1); down++) {
				const double a = (3.0 * i + 1 + down) / (3.0 * m), b = (3.0 * j + 1 + down) / (3.0 * m);
				const double px = ax + a * ux + b * vx, py = ay + a * uy + b * vy;
				const double f = raster_sample(rho, px, py);
				s += f;
				sx += f * px;
				sy += f * py;
			}
	const double cell = area / ((double)m * m);
	*mass += s * cell;
	*mx += sx * cell;
	*my += sy * cell;
}

static void centroid_range(void *ctx, size_t begin, size_t end)
{
	const struct centroid_job *job = ctx;
	const power_diagram_t *pd = job->pd;
	for (size_t i = begin; i < end; i++) {
		job->cx[i] = pd->cx[i];
		job->cy[i] = pd->cy[i];
		const size_t v0 = pd->cell_start[i], v1 = pd->cell_start[i + 1];
		if (!job->rho || v1 - v0 < 3)
			continue;
		double mass = 0, mx = 0, my = 0;
		for (size_t k = v0 + 1; k + 1 < v1; k++)
			integrate_triangle(job->rho, job->pixel, pd->vx[v0], pd->vy[v0], pd->vx[k], pd->vy[k],
					   pd->vx[k + 1], pd->vy[k + 1], &mass, &mx, &my);
		if (mass > 0 && isfinite(mx) && isfinite(my)) {
			job->cx[i] = mx / mass;
			job->cy[i] = my / mass;
		}
	}
}

int place_ccpd(const place_params_t *p, const place_domain_t *d, place_result_t *out)
{
	const size_t n = out->n;
	const unsigned total = p->iterations ? p->iterations : CCPD_DEFAULT_ITERATIONS;
	const double area = place_domain_area(d);
	const double settle = 1e-4 * place_hex_spacing(n, area);
	place_domain_t spread = *d;
	spread.spacing = MAX(d->spacing, STEP_SPREAD * place_hex_spacing(n, area));
	double *x = out->x, *y = out->y, *w = out->w;

	_cleanup_raster_ raster_t rho = { 0 };
	const bool weighted = p->lambda > 0 && p->error_map;
	if (weighted) {
		int r = density_raster(p->error_map, p->lambda, &rho);
		if (r < 0)
			return r;
	}
	_cleanup_free_ double *cx = malloc(n * sizeof *cx), *cy = malloc(n * sizeof *cy);
	if (!cx || !cy)
		return -ENOMEM;

	int r = place_initial_layout(n, d, p->seed, x, y);
	if (r < 0)
		return r;
	/* on a dense plate, whether x, y keep the spacing (no sweep: only counts) */
	const bool dense = place_dense(n, d);
	bool clean = dense && spacing_relax(x, y, n, &spread, 0, NULL) == 0;
	_cleanup_power_diagram_ power_diagram_t pd = { 0 };
	r = place_build_nonempty(x, y, w, n, d, NULL, &pd);
	if (r < 0)
		return r;

	struct centroid_job job = { .pd = &pd, .rho = weighted ? &rho : NULL,
				    .pixel = weighted ? MIN(rho.sx, rho.sy) : 1, .cx = cx, .cy = cy };
	unsigned k = 0;
	while (k < total) {
		r = capacity_solve(x, y, w, n, d, STEP_TOLERANCE, STEP_SOLVE, 1, &pd, NULL);
		if (r < 0)
			return r;
		const double cap = capacity_error(&pd, area);
		place_parallel(n, place_threads(p), centroid_range, &job);
		r = spacing_relax(cx, cy, n, &spread, STEP_SWEEPS, NULL);
		if (r < 0)
			return r;
		if (dense && r > 0 && clean) /* a move the projection cannot free: keep the last clean layout */
			break;
		clean = dense && r == 0;
		double moved = 0;
		for (size_t i = 0; i < n; i++) {
			moved = MAX(moved, hypot(cx[i] - x[i], cy[i] - y[i]));
			x[i] = cx[i];
			y[i] = cy[i];
		}
		power_diagram_t next;
		r = place_build_nonempty(x, y, w, n, d, &pd, &next);
		if (r < 0)
			return r;
		power_diagram_free(&pd);
		pd = next;
		k++;
		if (p->progress)
			p->progress(p->progress_ud, k, total, cap);
		if (moved < settle)
			break;
	}
	out->iterations_run = k;
	return 0;
}
