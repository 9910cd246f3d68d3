/*
 * power.h — power diagrams clipped to the plate: the C face of
 * planner/power_cgal.cpp, the one translation unit that includes CGAL.
 *
 * The power distance of a point x to site i is |x - p_i|^2 - w_i. A site's
 * cell is where its power distance is smallest; a site whose weight is too
 * small for any point to prefer it is "hidden" and has an empty cell (area
 * 0, no vertices). Cells are clipped to the rectangle [x0, x1] x [y0, y1],
 * so the areas of all cells add up to the rectangle's area.
 */
#ifndef PITMILL_PLANNER_POWER_H
#define PITMILL_PLANNER_POWER_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct power_diagram {
	size_t n_sites;
	/* cell i is the convex polygon vx/vy[cell_start[i] .. cell_start[i+1]),
	 * counter-clockwise; cell_start has n_sites + 1 entries */
	size_t *cell_start;
	double *vx, *vy;
	double *area;              /* per site, mm^2 */
	double *cx, *cy;           /* unweighted centroid per site (the site itself if hidden) */
	/* adjacency in CSR form: the neighbours of i are nbr[nbr_start[i] .. nbr_start[i+1]),
	 * each with the length of the edge the two cells share inside the rectangle */
	size_t *nbr_start;
	size_t *nbr;
	double *nbr_edge;
	size_t n_hidden;
	/* the order the sites were inserted in (along a Hilbert curve): a
	 * permutation of 0 .. n_sites-1 that a build of nearby sites can reuse */
	size_t *order;
} power_diagram_t;

int power_diagram_build(const double *x, const double *y, const double *w, size_t n,
			double x0, double y0, double x1, double y1, power_diagram_t *out);
/* As power_diagram_build(), but inserting the sites in `order` (a
 * permutation of 0 .. n-1, usually an earlier diagram's `order` for sites
 * that have moved a little) instead of sorting them first. The cells are
 * the same for any order; a spatially coherent one is what keeps the
 * insertion fast. NULL sorts. -EINVAL also when order is no permutation. */
int power_diagram_build_in_order(const double *x, const double *y, const double *w, size_t n, double x0, double y0,
				 double x1, double y1, const size_t *order, power_diagram_t *out);
void power_diagram_free(power_diagram_t *pd);
static inline void power_diagram_freep(power_diagram_t *pd) { power_diagram_free(pd); }
#define _cleanup_power_diagram_ __attribute__((cleanup(power_diagram_freep)))

#ifdef __cplusplus
}
#endif

#endif
