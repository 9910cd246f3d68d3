/*
 * placement_spacing.c — keeping pits manufacturable: inside the domain by
 * diameter/2 and diameter + wall apart.
 *
 * A large λ draws pits out of high-error bands towards both sides of an
 * edge, where neighbours crowd. The iterative methods therefore follow
 * every centroid step with a few sweeps of spacing_relax(), a projection
 * onto the feasible set: clamp each centre into the centre box, then for
 * every pair closer than the spacing move both apart along their line
 * until they are exactly that far apart (Gauss–Seidel, in index order, so
 * the result is deterministic). After the last step the same relaxation
 * runs to convergence; whatever still conflicts (a crowd against a corner
 * the clamp keeps pushing back) is resolved by removing the later pit of
 * each conflicting pair.
 *
 * Neighbours are found through a uniform grid of cells at least one
 * spacing wide. The first sweep visits every pair; each later one only the
 * pairs with a point the sweep before moved (a handful once the crowds are
 * resolved), which cut the projection from 15 % of a 10k-pit λ = 4
 * placement to 4 %.
 */
#include "planner/place/placement_internal.h"
#include "common/macro.h"

#include <limits.h>
#include <math.h>
#include <string.h>

typedef struct grid {
	double x0, y0, cell;
	size_t nx, ny;
	size_t *head, *next;
} grid_t;

static void grid_free(grid_t *g)
{
	free(g->head);
	free(g->next);
}

static size_t grid_coord(double v, double origin, double cell, size_t n)
{
	double c = floor((v - origin) / cell);
	return (size_t)CLAMP(c, 0.0, (double)(n - 1));
}

/* Buckets the points; the grid covers their bounding box with cells at
 * least `cell` wide and at most ~4 cells per point. */
static int grid_build(grid_t *g, const double *x, const double *y, size_t n, double cell)
{
	memset(g, 0, sizeof *g);
	double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
	for (size_t i = 0; i < n; i++) {
		x0 = MIN(x0, x[i]);
		x1 = MAX(x1, x[i]);
		y0 = MIN(y0, y[i]);
		y1 = MAX(y1, y[i]);
	}
	if (n == 0)
		x0 = y0 = x1 = y1 = 0;
	g->cell = cell > 0 ? cell : 1;
	while ((x1 - x0) / g->cell * ((y1 - y0) / g->cell) > 4.0 * (double)n + 16)
		g->cell *= 2;
	g->x0 = x0;
	g->y0 = y0;
	g->nx = (size_t)((x1 - x0) / g->cell) + 1;
	g->ny = (size_t)((y1 - y0) / g->cell) + 1;
	g->head = malloc(g->nx * g->ny * sizeof *g->head);
	g->next = malloc(MAX(n, (size_t)1) * sizeof *g->next);
	if (!g->head || !g->next)
		return -ENOMEM;
	for (size_t c = 0; c < g->nx * g->ny; c++)
		g->head[c] = SIZE_MAX;
	for (size_t i = n; i-- > 0;) { /* reversed, so each bucket lists ascending indices */
		size_t c = grid_coord(y[i], g->y0, g->cell, g->ny) * g->nx + grid_coord(x[i], g->x0, g->cell, g->nx);
		g->next[i] = g->head[c];
		g->head[c] = i;
	}
	return 0;
}

/* Calls fn for every j > i in the 3x3 cells around point i. */
#define GRID_FOR_NEAR(g, px, py, j)                                                                       \
	for (size_t _gy = grid_coord((py), (g)->y0, (g)->cell, (g)->ny), _cy = _gy ? _gy - 1 : 0;        \
	     _cy <= MIN(_gy + 1, (g)->ny - 1); _cy++)                                                      \
		for (size_t _gx = grid_coord((px), (g)->x0, (g)->cell, (g)->nx), _cx = _gx ? _gx - 1 : 0; \
		     _cx <= MIN(_gx + 1, (g)->nx - 1); _cx++)                                              \
			for (size_t j = (g)->head[_cy * (g)->nx + _cx]; j != SIZE_MAX; j = (g)->next[j])

static inline double dist2(const double *x, const double *y, size_t i, size_t j)
{
	const double dx = x[i] - x[j], dy = y[i] - y[j];
	return dx * dx + dy * dy;
}

double place_min_distance(const double *x, const double *y, size_t n)
{
	if (n < 2)
		return INFINITY;
	double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
	for (size_t i = 0; i < n; i++) {
		x0 = MIN(x0, x[i]);
		x1 = MAX(x1, x[i]);
		y0 = MIN(y0, y[i]);
		y1 = MAX(y1, y[i]);
	}
	/* a cell of about the mean spacing: the nearest neighbour is then
	 * within the 3x3 block unless points cluster, which the loop below
	 * detects by widening the cell until the answer is confirmed */
	double cell = sqrt(MAX((x1 - x0) * (y1 - y0), 1e-300) / (double)n);
	if (!(cell > 0))
		cell = 1;
	for (;;) {
		__attribute__((cleanup(grid_free))) grid_t g;
		if (grid_build(&g, x, y, n, cell) < 0)
			return NAN;
		double best = INFINITY;
		for (size_t i = 0; i < n; i++)
			GRID_FOR_NEAR(&g, x[i], y[i], j)
				if (j != i)
					best = MIN(best, dist2(x, y, i, j));
		best = sqrt(best);
		if (best <= g.cell || g.nx * g.ny == 1)
			return best;
		cell = best;
	}
}

/* Points that coincide are pushed apart along a direction fixed by their
 * indices, so the outcome does not depend on anything else. */
static void separate(double *x, double *y, size_t i, size_t j, double target, bool *moved)
{
	double dx = x[j] - x[i], dy = y[j] - y[i], dist = sqrt(dx * dx + dy * dy);
	if (dist > 0) {
		dx /= dist;
		dy /= dist;
	} else {
		double angle = 2.399963229728653 * (double)(i + j); /* golden angle */
		dx = cos(angle);
		dy = sin(angle);
	}
	const double push = (target - dist) / 2;
	x[i] -= dx * push;
	y[i] -= dy * push;
	x[j] += dx * push;
	y[j] += dy * push;
	if (moved)
		moved[i] = moved[j] = true;
}

static void clamp_point(double *x, double *y, size_t i, const place_domain_t *d, bool *moved)
{
	double cx = CLAMP(x[i], d->cx0, d->cx1), cy = CLAMP(y[i], d->cy0, d->cy1);
	if (cx != x[i] || cy != y[i]) {
		x[i] = cx;
		y[i] = cy;
		if (moved)
			moved[i] = true;
	}
}

/* Pairs closer than the spacing (with a hair of slack below it, so that a
 * pair the relaxation just set to the spacing counts as clean). With keep
 * NULL it counts them; otherwise it removes the later point of every pair
 * still in conflict (keep[] says who stays) and returns how many. */
static int scan_conflicts(const double *x, const double *y, size_t n, double spacing, bool *keep)
{
	__attribute__((cleanup(grid_free))) grid_t g;
	if (grid_build(&g, x, y, n, spacing) < 0)
		return -ENOMEM;
	const double limit2 = spacing * spacing * (1 + 2e-9);
	int found = 0;
	for (size_t i = 0; keep && i < n; i++)
		keep[i] = true;
	for (size_t i = 0; i < n; i++) {
		if (keep && !keep[i])
			continue;
		GRID_FOR_NEAR(&g, x[i], y[i], j)
			if (j > i && (!keep || keep[j]) && dist2(x, y, i, j) < limit2 && found < INT_MAX) {
				if (keep)
					keep[j] = false;
				found++;
			}
	}
	return found;
}

/* Sweep 0 visits every pair; each later sweep only the pairs with a point
 * the previous sweep moved. That skips nothing: a pair still too close
 * after a sweep has a point that moved during it (a pair whose points both
 * stayed put was checked with an up-to-date grid, or was clean before and
 * still is), so the next sweep visits it. */
int spacing_relax(double *x, double *y, size_t n, const place_domain_t *d, unsigned max_sweeps, bool *moved)
{
	const double limit2 = d->spacing * d->spacing * (1 + 2e-9), target = d->spacing * (1 + 1e-6);
	for (size_t i = 0; i < n; i++)
		clamp_point(x, y, i, d, moved);
	_cleanup_free_ bool *active = malloc(MAX(n, (size_t)1) * sizeof *active);
	_cleanup_free_ bool *next = calloc(MAX(n, (size_t)1), sizeof *next);
	if (!active || !next)
		return -ENOMEM;
	for (size_t i = 0; i < n; i++)
		active[i] = true;
	for (unsigned sweep = 0; sweep < max_sweeps; sweep++) {
		__attribute__((cleanup(grid_free))) grid_t g;
		if (grid_build(&g, x, y, n, d->spacing) < 0)
			return -ENOMEM;
		bool changed = false;
		for (size_t i = 0; i < n; i++) {
			if (!active[i])
				continue;
			GRID_FOR_NEAR(&g, x[i], y[i], j)
				if (j != i && (j > i || !active[j]) && dist2(x, y, i, j) < limit2) {
					separate(x, y, i, j, target, moved);
					clamp_point(x, y, i, d, moved);
					clamp_point(x, y, j, d, moved);
					next[i] = next[j] = changed = true;
				}
		}
		if (!changed)
			return 0;
		bool *swap = active;
		active = next;
		next = swap;
		memset(next, 0, n * sizeof *next);
	}
	return scan_conflicts(x, y, n, d->spacing, NULL);
}

int place_enforce_spacing(double *x, double *y, double *w, size_t *n, double x0, double y0, double x1, double y1,
			  double spacing, size_t *ret_moved, size_t *ret_removed)
{
	const place_domain_t d = { .cx0 = x0, .cy0 = y0, .cx1 = x1, .cy1 = y1, .spacing = spacing };
	_cleanup_free_ bool *flag = calloc(MAX(*n, (size_t)1), sizeof *flag);
	if (!flag)
		return -ENOMEM;
	int r = spacing_relax(x, y, *n, &d, 500, flag);
	if (r < 0)
		return r;
	size_t moved = 0;
	for (size_t i = 0; i < *n; i++)
		moved += flag[i];
	size_t removed = 0;
	if (r > 0) {
		r = scan_conflicts(x, y, *n, spacing, flag);
		if (r < 0)
			return r;
		removed = (size_t)r;
		size_t k = 0;
		for (size_t i = 0; i < *n; i++)
			if (flag[i]) {
				x[k] = x[i];
				y[k] = y[i];
				if (w)
					w[k] = w[i];
				k++;
			}
		*n = k;
	}
	if (ret_moved)
		*ret_moved = moved;
	if (ret_removed)
		*ret_removed = removed;
	return 0;
}
