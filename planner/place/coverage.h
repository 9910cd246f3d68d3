/*
 * coverage.h — which part of which pixel each power cell covers.
 *
 * The prediction of the plate is piecewise constant: cell i shows albedo
 * a_i. On a raster that is P = M^T a (+ the bare surface where no cell
 * reaches), with M(i, p) the fraction of pixel p's area inside cell i.
 * This sparse matrix, built once from the clipped power cells, is what the
 * cell-mean depth (area-weighted mean of the target over a cell), the fit
 * depth (its adjoint) and the metrics (the predicted image) all use.
 */
#ifndef PITMILL_PLANNER_COVERAGE_H
#define PITMILL_PLANNER_COVERAGE_H

#include "planner/place/power.h"
#include "planner/image/raster.h"

#include <stdint.h>

typedef struct coverage {
	size_t n_cells, n_pixels;
	size_t *start;      /* n_cells + 1: cell i's entries are [start[i], start[i+1]) */
	uint32_t *pixel;    /* pixel index j * width + i */
	float *fraction;    /* of the pixel's area, (0, 1] */
	float *uncovered;   /* per pixel: 1 - its fractions, the part no cell reaches */
} coverage_t;

/* Exact polygon-pixel overlap (pixels wholly inside a cell take 1 without
 * clipping). Returns 0, -EINVAL (raster over 2^32 pixels) or -ENOMEM. */
int coverage_build(const power_diagram_t *cells, const raster_t *raster, coverage_t *out);
void coverage_free(coverage_t *c);

/* out[i] = area-weighted mean of v over cell i; cells covering no pixel
 * centre get v sampled at their centroid. */
void coverage_cell_mean(const coverage_t *c, const power_diagram_t *cells, const raster_t *raster, const float *v,
			double *out);
/* P = M^T a + (1 - sum_i M(i, p)) background, for every pixel. */
void coverage_predict(const coverage_t *c, const double *a, double background, float *P);
/* g = M r (the adjoint of coverage_predict without the background). */
void coverage_adjoint(const coverage_t *c, const float *r, double *g);

#endif
