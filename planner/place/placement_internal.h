/*
 * placement_internal.h — what the placement files share and nothing else
 * sees: the domain, the Newton solve of the power weights, the spacing
 * relaxation, and the two iterative methods. Public names are in
 * placement.h.
 */
#ifndef PITMILL_PLANNER_PLACEMENT_INTERNAL_H
#define PITMILL_PLANNER_PLACEMENT_INTERNAL_H

#include "planner/place/placement.h"

#include <stdbool.h>

typedef struct place_domain {
	double x0, y0, x1, y1;      /* the rectangle the cells tile */
	double cx0, cy0, cx1, cy1;  /* where pit centres may lie: the rectangle inset by diameter/2 */
	double spacing;             /* diameter + wall: the least centre distance */
} place_domain_t;

static inline double place_domain_area(const place_domain_t *d) { return (d->x1 - d->x0) * (d->y1 - d->y0); }

/* The diagram over the domain; `near` (may be NULL) is an earlier diagram of
 * nearby sites whose insertion order is reused. */
static inline int place_build(const double *x, const double *y, const double *w, size_t n,
			      const place_domain_t *d, const power_diagram_t *near, power_diagram_t *out)
{
	const size_t *order = near && near->n_sites == n ? near->order : NULL;
	return power_diagram_build_in_order(x, y, w, n, d->x0, d->y0, d->x1, d->y1, order, out);
}

/* max_i |A_i n / A - 1| over a diagram of n cells tiling area A. */
double capacity_error(const power_diagram_t *pd, double domain_area);

/* The Jacobian dA/dw of the cell areas by the weights, in CSR with the
 * diagonal first in each row: the graph Laplacian of the diagram with
 * edge weights l_ij / (2 |p_i - p_j|). Arrays are allocated here. */
int capacity_jacobian(const power_diagram_t *pd, const double *x, const double *y, size_t **ret_start,
		      size_t **ret_col, double **ret_val);

/* One Newton direction: solves J delta = (A/n) - A_i with the Laplacian's
 * null space removed (one weight pinned). With `inexact` > 0 it first tries
 * conjugate gradient to that relative residual (enough inside a Lloyd step,
 * where the sites move next anyway), falling back to the sparse Cholesky
 * solve, which is what inexact = 0 uses. */
int capacity_newton_direction(const power_diagram_t *pd, const double *x, const double *y, double domain_area,
			      double inexact, double *delta);

/* Damped Newton on the weights of fixed sites until capacity_error <= tol
 * or max_iter steps. `pd` holds the diagram of (x, y, w) on entry (every
 * cell non-empty) and of the final weights on return. The line search
 * halves the step until every cell keeps at least half of the smallest
 * area so far and the residual falls by (1 - t/2); with `inexact` > 0 (a
 * Lloyd step) a full step that lowers it at all is kept too. `inexact` as
 * for capacity_newton_direction(). Writes the steps taken. */
int capacity_solve(const double *x, const double *y, double *w, size_t n, const place_domain_t *d, double tol,
		   double inexact, unsigned max_iter, power_diagram_t *pd, unsigned *ret_steps);

/* A diagram of (x, y, w) in which every cell is non-empty; when the given
 * weights hide a cell they are reset to 0 (the Voronoi diagram, in which
 * distinct sites inside the domain all own their own point). `near` as for
 * place_build(). */
int place_build_nonempty(const double *x, const double *y, double *w, size_t n, const place_domain_t *d,
			 const power_diagram_t *near, power_diagram_t *out);

/* Clamps into the centre box and pushes apart pairs closer than the
 * spacing, for at most max_sweeps Gauss–Seidel sweeps. Returns the number
 * of pairs still too close (0: clean) or -ENOMEM; `moved` (may be NULL)
 * marks every point it moved. */
int spacing_relax(double *x, double *y, size_t n, const place_domain_t *d, unsigned max_sweeps, bool *moved);

/* Whether n pits are packed so close to the hexagonal limit (diameter +
 * wall above 0.9 of the hex spacing) that no irregular set fits: dart-
 * throwing starts relaxed cleanly up to 0.93 (361 pits on 19 x 19 mm) and
 * not at 0.97 (390, where the repair then dropped 238 pits). Such a plate
 * starts from its jittered grid and keeps only moves it can keep clean. */
static inline bool place_dense(size_t n, const place_domain_t *d)
{
	return d->spacing > 0.9 * place_hex_spacing(n, place_domain_area(d));
}

/* The starting layout of the iterative methods: exactly n points by dart
 * throwing (an irregular, well-spaced set, no lattice), from a seeded
 * generator, then projected onto the spacing; on a dense plate the hex
 * grid of n points jittered within its slack, which keeps the spacing. */
int place_initial_layout(size_t n, const place_domain_t *d, uint64_t seed, double *x, double *y);

/* Lloyd loops. They fill out->x, y, w, n (allocated by the caller for n
 * pits) and iterations_run; the caller repairs, solves the areas, checks. */
int place_ccpd(const place_params_t *p, const place_domain_t *d, place_result_t *out);
int place_paper(const place_params_t *p, const place_domain_t *d, place_result_t *out);

/* The worker threads to use: params.threads, or one per online CPU. */
unsigned place_threads(const place_params_t *p);

/* Splits [0, n) into one contiguous range per thread and runs fn on each,
 * in the caller and up to threads-1 pthreads. */
int place_parallel(size_t n, unsigned threads, void (*fn)(void *ctx, size_t begin, size_t end), void *ctx);

#endif
