/*
 * placement.h — where the pits go: one interface, three methods.
 *
 *   hex    the hexagonal grid, the paper's baseline: for a requested count,
 *          whole rows of equal length at the pitch whose count comes
 *          nearest (the result's n says how many); cells are equal-area
 *          power cells of the grid (regular hexagons inside, the border
 *          cells adjusted to the same area).
 *   paper  the paper's Lloyd-type algorithm exactly as its MOVE pseudo-code
 *          states (§5.4): a triangle-fan centroid weighted by exp(-λE) and
 *          the ±dA² weight rule. Kept for comparison; its areas never
 *          converge.
 *   ccpd   (default) an equal-area centroidal power diagram: from a
 *          dart-throwing start (irregular, no lattice), every Lloyd step
 *          moves each pit towards the exp(-λE)-weighted centroid of its
 *          cell and solves the power weights by damped Newton so that all
 *          cells have the same area; few enough steps that it stays
 *          irregular (planner/place/pattern.h measures how much).
 *
 * Every method ends the same way: pits are kept at least diameter/2 inside
 * the domain and diameter + wall apart (spacing is enforced during the
 * optimisation and repaired afterwards), the result is checked against the
 * manufacturability invariant, and `cells` is the power diagram of exactly
 * the returned sites and weights over the domain.
 *
 * The domain the cells tile is the plate minus its margin,
 * [margin, width - margin] x [margin, height - margin], in plate mm.
 */
#ifndef PITMILL_PLANNER_PLACEMENT_H
#define PITMILL_PLANNER_PLACEMENT_H

#include "planner/place/power.h"
#include "planner/image/raster.h"

#include <stddef.h>
#include <stdint.h>

typedef enum place_method { PLACE_HEX, PLACE_PAPER, PLACE_CCPD } place_method_t;

/* "hex", "paper", "ccpd" -> method; -EINVAL for anything else. */
int place_method_from_name(const char *name, place_method_t *out);
const char *place_method_name(place_method_t method);

typedef struct place_params {
	place_method_t method;
	double width, height, margin;  /* plate, mm; cells tile [margin, width-margin] x [margin, height-margin] */
	double diameter, wall;         /* pit diameter, minimum wall between pits, mm */
	size_t n_pits;                 /* requested count, or 0 to derive it from pitch */
	double pitch;                  /* mm, used when n_pits == 0: the count of a hex grid of this pitch */
	double lambda;                 /* weight of the image term exp(-lambda E), E in the map's own units (the
	                                  planner passes its λ over the image's mean E); 0 = image independent */
	unsigned iterations;           /* Lloyd steps; 0 = the method's default */
	uint64_t seed;                 /* the random start; same seed, same result */
	unsigned threads;              /* worker threads; 0 = one per online CPU */
	const raster_t *error_map;     /* E over the plate (planner/raster.h), NULL = no image term */
	void (*progress)(void *ud, unsigned iteration, unsigned total, double capacity_error);
	void *progress_ud;
} place_params_t;

/* Defaults: ccpd, lambda 0, the method's default iterations, seed 1, all CPUs. */
void place_params_init(place_params_t *p);

typedef struct place_result {
	size_t n;
	double *x, *y, *w, *area;      /* per pit; w = power weight of |x-p|^2 - w (mm^2), area in mm^2 */
	power_diagram_t cells;         /* the final diagram of exactly these sites, over the domain */
	double capacity_error;         /* max |A_i N / A - 1| */
	double min_spacing_norm;       /* δ_X: min centre distance / the hex spacing for this N and domain;
	                                  0 for fewer than two pits */
	size_t repaired, dropped;      /* pits the final spacing repair moved / had to remove */
	unsigned iterations_run;
} place_result_t;

/* Places the pits. Returns 0, or a negative errno with a message in err:
 * -EINVAL for bad parameters (naming the parameter), -ENOSPC when the
 * requested count cannot fit (naming the largest count that can), -ENOMEM. */
int place_pits(const place_params_t *p, place_result_t *out, char *err, size_t errsz);
void place_result_free(place_result_t *r);
static inline void place_result_freep(place_result_t *r) { place_result_free(r); }
#define _cleanup_place_result_ __attribute__((cleanup(place_result_freep)))

/* The largest number of pit centres a hexagonal packing at centre distance
 * `spacing` puts in the box [x0, x1] x [y0, y1] (centres, not cells). */
size_t place_hex_capacity(double x0, double y0, double x1, double y1, double spacing);

/* The centre distance of a hexagonal grid of n cells tiling area `area`:
 * sqrt(2 area / (sqrt(3) n)). δ_X divides by it. */
double place_hex_spacing(size_t n, double area);

/* The smallest distance between any two of the n points (grid, O(n));
 * INFINITY for n < 2. */
double place_min_distance(const double *x, const double *y, size_t n);

/* Spacing repair: clamps every point into the box [x0, x1] x [y0, y1] and
 * relaxes pairs closer than `spacing` apart, moving both; points the
 * relaxation cannot free are removed (x, y and w, which may be NULL, are
 * compacted and *n shrinks). Writes how many points were moved and
 * removed. Returns 0 or -ENOMEM. */
int place_enforce_spacing(double *x, double *y, double *w, size_t *n, double x0, double y0, double x1, double y1,
			  double spacing, size_t *moved, size_t *removed);

#endif
