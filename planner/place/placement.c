/*
 * placement.c — the placement interface: parameters, the pit count, the
 * hexagonal grid, and the finish every method shares.
 *
 * place_pits() checks the parameters, fixes the pit count (asked for, or
 * the count of a hex grid of the given pitch), refuses a count that no hex
 * packing at diameter + wall can hold (naming the largest that can), runs
 * the method, and then finishes the same way for all three:
 *   1. spacing repair (placement_spacing.c): relax what still conflicts,
 *      drop what cannot be freed;
 *   2. the final power diagram of exactly the returned sites: the paper's
 *      own weights for paper, and for ccpd and hex the weights solved by
 *      Newton (placement_capacity.c) to equal areas. A hex grid's interior
 *      cells stay its regular hexagons (equal weights); only the cells
 *      along the border change, which the grid alone leaves up to 1.5 x
 *      the mean area, so that the baseline is compared on the same terms;
 *   3. plan_check_manufacturable() on the result, the invariant every
 *      consumer of a plan re-checks.
 * The iterative methods live in placement_ccpd.c and placement_paper.c.
 */
#include "planner/errmsg.h"
#include "planner/place/placement_internal.h"
#include "planner/plan.h"
#include "common/macro.h"

#include <math.h>
#include <pthread.h>
#include <string.h>

/* ~1.6 kB a pit at peak (166 MB at 100,000): 2 million stay near 3 GB */
#define PLACE_MAX_PITS ((size_t)2000000)
#define PLACE_MAX_ITERATIONS 100000u

static const char *const method_names[] = { [PLACE_HEX] = "hex", [PLACE_PAPER] = "paper", [PLACE_CCPD] = "ccpd" };

int place_method_from_name(const char *name, place_method_t *out)
{
	for (size_t i = 0; i < ARRAY_SIZE(method_names); i++)
		if (name && strcmp(name, method_names[i]) == 0) {
			*out = (place_method_t)i;
			return 0;
		}
	return -EINVAL;
}

const char *place_method_name(place_method_t method)
{
	return (size_t)method < ARRAY_SIZE(method_names) ? method_names[method] : "unknown";
}

void place_params_init(place_params_t *p)
{
	memset(p, 0, sizeof *p);
	p->method = PLACE_CCPD;
	p->seed = 1;
}

void place_result_free(place_result_t *r)
{
	free(r->x);
	free(r->y);
	free(r->w);
	free(r->area);
	power_diagram_free(&r->cells);
	memset(r, 0, sizeof *r);
}

/* ---------------------------------------------------------------- hex grid */

double place_hex_spacing(size_t n, double area)
{
	return n ? sqrt(2 * area / (sqrt(3.0) * (double)n)) : INFINITY;
}

/* A hexagonal grid of centre distance h in the box, rows along x, odd rows
 * shifted by h/2, centred; at most `max` points (row by row from the
 * bottom) are written to x, y when they are not NULL. Returns the count the
 * box holds, capped at SIZE_MAX/2. */
static size_t hex_lattice(double bx0, double by0, double bx1, double by1, double h, size_t max, double *x,
			  double *y)
{
	const double W = bx1 - bx0, H = by1 - by0;
	if (!(W >= 0 && H >= 0 && h > 0))
		return 0;
	double v = h * sqrt(3.0) / 2, shift = h / 2;
	double rows = floor(H / v) + 1, cols = floor((W - shift) / h) + 1;
	if (W < shift || rows == 1) { /* no room for the shift, or no second row to shift */
		shift = 0;
		cols = floor(W / h) + 1;
		if (W < h / 2) { /* a single column: rows must then be a full h apart */
			v = h;
			rows = floor(H / h) + 1;
		}
	}
	if (rows * cols > (double)(SIZE_MAX / 2))
		return SIZE_MAX / 2;
	const double ox = bx0 + (W - ((cols - 1) * h + shift)) / 2, oy = by0 + (H - (rows - 1) * v) / 2;
	size_t k = 0;
	if (x && y)
		for (size_t r = 0; r < (size_t)rows && k < max; r++) {
			/* a last row that is only partly filled uses lattice places
			 * spread evenly along it, not its left end */
			const size_t in_row = MIN((size_t)cols, max - k);
			for (size_t j = 0; j < in_row; j++, k++) {
				const size_t c = (size_t)(((double)j + 0.5) * cols / (double)in_row);
				x[k] = ox + (double)c * h + (r % 2 ? shift : 0);
				y[k] = oy + (double)r * v;
			}
		}
	return (size_t)(rows * cols);
}

size_t place_hex_capacity(double x0, double y0, double x1, double y1, double spacing)
{
	return hex_lattice(x0, y0, x1, y1, spacing, 0, NULL, NULL);
}

/* The hex grid of the `hex` method at pitch h: inset so that the border
 * rows sit half a cell from the domain's edge (a hexagonal tiling of the
 * domain), or only diameter/2 when that leaves too little room. */
static size_t hex_layout(const place_domain_t *d, double h, bool tiling, size_t max, double *x, double *y)
{
	const double ax = tiling ? MAX(d->cx0 - d->x0, h / 2) : d->cx0 - d->x0;
	const double ay = tiling ? MAX(d->cy0 - d->y0, h * sqrt(3.0) / 4) : d->cy0 - d->y0;
	return hex_lattice(d->x0 + ax, d->y0 + ay, d->x1 - ax, d->y1 - ay, h, max, x, y);
}

/* The hex grid of exactly pitch h (as a tiling when there is room). */
static size_t hex_pitch_grid(const place_domain_t *d, double h, size_t max, double *x, double *y)
{
	return hex_layout(d, h, hex_layout(d, h, true, 0, NULL, NULL) > 0, max, x, y);
}

/* Whether the grid for n points can be a tiling (inset half a cell), and
 * the largest pitch at which it holds n (lo) with one just above that
 * holds fewer (hi). */
static bool hex_pitch_holding(size_t n, const place_domain_t *d, double *ret_lo, double *ret_hi)
{
	const bool tiling = hex_layout(d, d->spacing, true, 0, NULL, NULL) >= n;
	double lo = d->spacing, hi = 2 * place_hex_spacing(n, place_domain_area(d)) + d->spacing;
	for (int it = 0; it < 60; it++) {
		double mid = (lo + hi) / 2;
		if (hex_layout(d, mid, tiling, 0, NULL, NULL) >= n)
			lo = mid;
		else
			hi = mid;
	}
	*ret_lo = lo;
	*ret_hi = hi;
	return tiling;
}

/* The `hex` baseline for a requested count: a lattice of whole rows, all
 * of the same length, whose pitch is chosen so that its count comes
 * nearest n (a partial last row would leave a band of cells up to 1.9 x
 * the mean area along one edge, holding every clamped pit, and make the
 * baseline look worse than it is). Writes the pitch; returns the count. */
static size_t hex_whole_rows(size_t n, const place_domain_t *d, bool *ret_tiling, double *ret_pitch)
{
	double lo, hi;
	const bool tiling = hex_pitch_holding(n, d, &lo, &hi);
	/* lo holds at least n, hi fewer: the nearer of the two counts */
	const size_t above = hex_layout(d, lo, tiling, 0, NULL, NULL), below = hex_layout(d, hi, tiling, 0, NULL, NULL);
	const bool fewer = below > 0 && n - below < above - n;
	*ret_tiling = tiling;
	*ret_pitch = fewer ? hi : lo;
	return fewer ? below : above;
}

static uint64_t splitmix64(uint64_t *state)
{
	uint64_t z = (*state += 0x9e3779b97f4a7c15ULL);
	z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
	z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
	return z ^ (z >> 31);
}

static double uniform(uint64_t *state) { return (double)(splitmix64(state) >> 11) * 0x1.0p-53; }


/* Dart throwing: uniform candidates in the centre box, each kept when no
 * kept point lies within `radius` (a grid of cells radius/√2 wide holds at
 * most one point each, so a 5x5 block of cells is every point that can be
 * that close). Stops at n points or after `trials` candidates; returns how
 * many it has, the ones already in x, y counted. */
static size_t dart_throw(size_t have, size_t n, const place_domain_t *d, double radius, size_t trials,
			 uint64_t *state, double *x, double *y, size_t *cells)
{
	const double W = d->cx1 - d->cx0, H = d->cy1 - d->cy0, cell = radius / sqrt(2.0);
	const size_t gx = (size_t)(W / cell) + 1, gy = (size_t)(H / cell) + 1;
	for (size_t c = 0; c < gx * gy; c++)
		cells[c] = SIZE_MAX;
	for (size_t i = 0; i < have; i++)
		cells[MIN((size_t)((y[i] - d->cy0) / cell), gy - 1) * gx + MIN((size_t)((x[i] - d->cx0) / cell), gx - 1)] = i;
	for (size_t t = 0; t < trials && have < n; t++) {
		const double px = d->cx0 + W * uniform(state), py = d->cy0 + H * uniform(state);
		const size_t ci = MIN((size_t)((px - d->cx0) / cell), gx - 1), cj = MIN((size_t)((py - d->cy0) / cell), gy - 1);
		bool free_spot = cells[cj * gx + ci] == SIZE_MAX;
		for (size_t j = cj > 2 ? cj - 2 : 0; free_spot && j <= MIN(cj + 2, gy - 1); j++)
			for (size_t i = ci > 2 ? ci - 2 : 0; free_spot && i <= MIN(ci + 2, gx - 1); i++) {
				const size_t k = cells[j * gx + i];
				free_spot = k == SIZE_MAX || hypot(x[k] - px, y[k] - py) >= radius;
			}
		if (free_spot) {
			x[have] = px;
			y[have] = py;
			cells[cj * gx + ci] = have++;
		}
	}
	return have;
}

int place_initial_layout(size_t n, const place_domain_t *d, uint64_t seed, double *x, double *y)
{
	/* Dart throwing at 0.7 of the hex spacing: a saturated set at that
	 * radius holds about 1.2 n points, so n are reached in a few trials a
	 * point, and the start has no lattice for the Lloyd steps to relax
	 * back into (a jittered hex grid did: ψ6 0.99 after 40 steps). When a
	 * box too small or narrow for that density runs out of trials, the
	 * radius shrinks and the throwing goes on from the points it has. */
	uint64_t state = seed;
	if (place_dense(n, d)) {
		/* Too dense for an irregular set: no random arrangement relaxes
		 * to a packing that close to the hexagonal one (measured: 390 pits
		 * at 0.97 h on 19 x 19 mm kept conflicts through every step, and
		 * the repair dropped 238 of them). Start from the grid of exactly
		 * n points, jittered within its slack; at that density it is
		 * nearly a lattice whatever the start. */
		double lo, hi;
		const bool tiling = hex_pitch_holding(n, d, &lo, &hi);
		hex_layout(d, lo, tiling, n, x, y);
		/* each point moves at most (lo - spacing) / 2: the start is clean */
		const double amp = (lo - d->spacing) / (2 * sqrt(2.0));
		for (size_t i = 0; i < n; i++) {
			x[i] += amp * (2 * uniform(&state) - 1);
			y[i] += amp * (2 * uniform(&state) - 1);
		}
		int r = spacing_relax(x, y, n, d, 4, NULL);
		return r < 0 ? r : 0;
	}
	const double box = MAX((d->cx1 - d->cx0) * (d->cy1 - d->cy0), 1e-12);
	double radius = 0.7 * place_hex_spacing(n, box);
	size_t have = 0;
	while (have < n) {
		const double cell = radius / sqrt(2.0);
		const double cells = ((d->cx1 - d->cx0) / cell + 1) * ((d->cy1 - d->cy0) / cell + 1);
		if (cells > 64.0 * (double)n + 64) { /* a radius this small no longer needs a grid to be fast */
			radius = 0;
			for (; have < n; have++) {
				x[have] = d->cx0 + (d->cx1 - d->cx0) * uniform(&state);
				y[have] = d->cy0 + (d->cy1 - d->cy0) * uniform(&state);
			}
			break;
		}
		_cleanup_free_ size_t *grid = malloc((size_t)cells * sizeof *grid);
		if (!grid)
			return -ENOMEM;
		have = dart_throw(have, n, d, radius, 30 * n + 100, &state, x, y, grid);
		radius *= 0.9;
	}
	int r = spacing_relax(x, y, n, d, 4, NULL);
	return r < 0 ? r : 0;
}

/* ---------------------------------------------------------------- threads */

struct parallel_job {
	void (*fn)(void *ctx, size_t begin, size_t end);
	void *ctx;
	size_t begin, end;
};

static void *parallel_main(void *arg)
{
	struct parallel_job *job = arg;
	job->fn(job->ctx, job->begin, job->end);
	return NULL;
}

int place_parallel(size_t n, unsigned threads, void (*fn)(void *ctx, size_t begin, size_t end), void *ctx)
{
	threads = CLAMP(threads, 1u, 64u);
	if (n < 2 * (size_t)threads)
		threads = 1;
	struct parallel_job jobs[64];
	pthread_t tid[64];
	const size_t chunk = (n + threads - 1) / threads;
	unsigned started = 0;
	size_t done = MIN(n, chunk);
	for (unsigned t = 1; t < threads; t++) {
		jobs[t] = (struct parallel_job){ fn, ctx, MIN(n, t * chunk), MIN(n, (t + 1) * chunk) };
		if (pthread_create(&tid[t], NULL, parallel_main, &jobs[t]) != 0)
			break; /* fewer threads: the caller does the rest */
		started = t;
		done = jobs[t].end;
	}
	fn(ctx, 0, MIN(n, chunk));
	fn(ctx, done, n);
	for (unsigned t = 1; t <= started; t++)
		pthread_join(tid[t], NULL);
	return 0;
}

/* ---------------------------------------------------------------- interface */

static int check_params(const place_params_t *p, char *err, size_t errsz)
{
	if ((size_t)p->method >= ARRAY_SIZE(method_names))
		return errmsg(err, errsz, -EINVAL, "placement method %d is not one of hex, paper, ccpd", (int)p->method);
	if (!(p->width > 0 && p->height > 0 && isfinite(p->width) && isfinite(p->height)))
		return errmsg(err, errsz, -EINVAL, "plate size %gx%g mm: width and height must be positive", p->width,
			      p->height);
	if (!(p->margin >= 0) || 2 * p->margin >= MIN(p->width, p->height))
		return errmsg(err, errsz, -EINVAL, "margin %g mm leaves no room on a %gx%g mm plate", p->margin, p->width,
			    p->height);
	if (!(p->diameter > 0) || !(p->wall >= 0) || !isfinite(p->diameter + p->wall))
		return errmsg(err, errsz, -EINVAL, "pit diameter %g mm and wall %g mm: the diameter must be positive, the "
			    "wall not negative", p->diameter, p->wall);
	if (p->diameter > MIN(p->width, p->height) - 2 * p->margin)
		return errmsg(err, errsz, -EINVAL, "a pit of diameter %g mm does not fit inside the plate minus its margin",
			    p->diameter);
	if (p->n_pits == 0 && !(p->pitch > 0 && isfinite(p->pitch)))
		return errmsg(err, errsz, -EINVAL, "give a pit count or a positive pitch (pitch %g mm)", p->pitch);
	if (p->n_pits == 0 && p->pitch < p->diameter + p->wall)
		return errmsg(err, errsz, -EINVAL, "pitch %g mm is less than diameter + wall = %g mm", p->pitch,
			    p->diameter + p->wall);
	if (p->iterations > PLACE_MAX_ITERATIONS)
		return errmsg(err, errsz, -EINVAL, "%u iterations is more than %u; Lloyd steps past a few hundred "
			      "change nothing a mill can resolve", p->iterations, PLACE_MAX_ITERATIONS);
	if (!(p->lambda >= 0 && isfinite(p->lambda)))
		return errmsg(err, errsz, -EINVAL, "lambda %g must be a finite number >= 0", p->lambda);
	if (p->lambda > 0 && p->error_map && (!p->error_map->v || !p->error_map->width || !p->error_map->height ||
					      !(p->error_map->sx > 0) || !(p->error_map->sy > 0)))
		return errmsg(err, errsz, -EINVAL, "the error map is empty or has no pixel size");
	for (size_t k = 0; p->lambda > 0 && p->error_map && k < p->error_map->width * p->error_map->height; k++)
		if (!isfinite(p->error_map->v[k]))
			return errmsg(err, errsz, -EINVAL, "the error map has a non-finite value at pixel (%zu, %zu)",
				      k % p->error_map->width, k / p->error_map->width);
	return 0;
}

/* The final diagram, areas and figures of the placed sites. */
static int finish(const place_params_t *p, const place_domain_t *d, place_result_t *out)
{
	size_t removed = 0;
	int r = place_enforce_spacing(out->x, out->y, out->w, &out->n, d->cx0, d->cy0, d->cx1, d->cy1, d->spacing,
				      &out->repaired, &removed);
	if (r < 0)
		return r;
	out->dropped += removed;
	if (p->method == PLACE_HEX)
		memset(out->w, 0, out->n * sizeof *out->w);
	if (p->method != PLACE_PAPER) { /* the paper's method keeps its own weights */
		r = place_build_nonempty(out->x, out->y, out->w, out->n, d, NULL, &out->cells);
		if (r >= 0)
			r = capacity_solve(out->x, out->y, out->w, out->n, d, 1e-10, 0, 50, &out->cells, NULL);
	} else
		r = place_build(out->x, out->y, out->w, out->n, d, NULL, &out->cells);
	if (r < 0)
		return r;
	memcpy(out->area, out->cells.area, out->n * sizeof *out->area);
	out->capacity_error = capacity_error(&out->cells, place_domain_area(d));
	out->min_spacing_norm = out->n < 2 ? 0 : /* no pair to measure */
				place_min_distance(out->x, out->y, out->n) / place_hex_spacing(out->n, place_domain_area(d));
	return 0;
}

/* The invariant, through the very check every consumer of a plan runs. */
static int check_manufacturable(const place_params_t *p, const place_result_t *out, char *err, size_t errsz)
{
	_cleanup_plan_ plan_t plan;
	plan_init(&plan);
	plan.width = p->width;
	plan.height = p->height;
	plan.margin = p->margin;
	plan.diameter = p->diameter;
	plan.wall = p->wall;
	plan.n_pits = out->n;
	plan.pits = calloc(MAX(out->n, (size_t)1), sizeof *plan.pits);
	if (!plan.pits)
		return -ENOMEM;
	for (size_t i = 0; i < out->n; i++) {
		plan.pits[i].x = out->x[i];
		plan.pits[i].y = out->y[i];
	}
	char why[256] = "";
	int r = plan_check_manufacturable(&plan, why, sizeof why);
	if (r < 0)
		snprintf(err, errsz, "placement broke the manufacturability invariant: %s", why);
	return r;
}

int place_pits(const place_params_t *p, place_result_t *out, char *err, size_t errsz)
{
	memset(out, 0, sizeof *out);
	int r = check_params(p, err, errsz);
	if (r < 0)
		return r;
	const double r_pit = p->diameter / 2;
	const place_domain_t d = {
		.x0 = p->margin, .y0 = p->margin, .x1 = p->width - p->margin, .y1 = p->height - p->margin,
		.cx0 = p->margin + r_pit, .cy0 = p->margin + r_pit,
		.cx1 = p->width - p->margin - r_pit, .cy1 = p->height - p->margin - r_pit,
		.spacing = p->diameter + p->wall,
	};
	const size_t fit = place_hex_capacity(d.cx0, d.cy0, d.cx1, d.cy1, d.spacing);
	size_t n = p->n_pits;
	bool hex_tiling = false;
	double hex_pitch = p->pitch;
	if (n == 0)
		n = hex_pitch_grid(&d, p->pitch, 0, NULL, NULL);
	else if (p->method == PLACE_HEX)
		n = hex_whole_rows(n, &d, &hex_tiling, &hex_pitch);
	if (n > fit)
		return errmsg(err, errsz, -ENOSPC,
			      "%zu pits do not fit: at most %zu pits of diameter %g mm with a %g mm wall fit in the "
			      "%gx%g mm plate minus its %g mm margin (a hexagonal packing at %g mm); ask for at most "
			      "%zu pits or a smaller diameter or wall",
			      n, fit, p->diameter, p->wall, p->width, p->height, p->margin, d.spacing, fit);
	if (n > PLACE_MAX_PITS)
		return errmsg(err, errsz, -EINVAL, "%zu pits is more than the planner handles (%zu)", n, PLACE_MAX_PITS);

	out->n = n;
	out->x = malloc(n * sizeof *out->x);
	out->y = malloc(n * sizeof *out->y);
	out->w = calloc(n, sizeof *out->w);
	out->area = malloc(n * sizeof *out->area);
	if (!out->x || !out->y || !out->w || !out->area) {
		place_result_free(out);
		return -ENOMEM;
	}
	switch (p->method) {
	case PLACE_HEX:
		if (p->n_pits == 0) /* the grid of exactly the pitch asked for */
			hex_pitch_grid(&d, p->pitch, n, out->x, out->y);
		else
			hex_layout(&d, hex_pitch, hex_tiling, n, out->x, out->y);
		break;
	case PLACE_PAPER:
		r = place_paper(p, &d, out);
		break;
	case PLACE_CCPD:
		r = place_ccpd(p, &d, out);
		break;
	}
	if (r >= 0)
		r = finish(p, &d, out);
	if (r >= 0)
		r = check_manufacturable(p, out, err, errsz);
	else
		snprintf(err, errsz, "placement failed: %s", strerror(-r));
	if (r < 0)
		place_result_free(out);
	return r;
}
