/*
 * metrics.h — how well a plan reproduces its target (paper §6.1).
 *
 * All image measures compare the predicted plate (piecewise-constant
 * cells, planner/coverage.h) with the tone-mapped target on the planner's
 * working raster, in albedo units:
 *   rmse              unfiltered, pixel by pixel
 *   rmse_eye_half/one after the eye's Gaussian of 0.5 / 1 pitch on both
 *   ssim_eye_half/one SSIM of those filtered images (Gaussian window of
 *                     1.5 pitches, constants from the target's albedo range)
 * and the placement measures:
 *   capacity_error    max |A_i N / A - 1| over the cells
 *   delta_x           the normalised minimum spacing δ_X (from placement)
 *   mean_error_at_pits  mean E(x, y) at the pit centres (lower: pits off edges)
 *   clamped           pits whose albedo was out of reach and were clamped
 * `pitch` is sqrt(working area / N), the side of a square of one cell's area.
 */
#ifndef PITMILL_PLANNER_METRICS_H
#define PITMILL_PLANNER_METRICS_H

#include "planner/image/raster.h"

#include <stddef.h>

typedef struct metrics {
	size_t pits, clamped;
	double pitch;
	double rmse, rmse_eye_half, rmse_eye_one, ssim_eye_half, ssim_eye_one;
	double capacity_error, delta_x, mean_error_at_pits;
	double fit_start_error, fit_end_error;  /* the depth fit's own objective (RMS), 0 if not fitted */
	int fit_iterations;
} metrics_t;

/* The image measures: `prediction` has target's geometry; `albedo_range`
 * is a_max - a_min of the target (SSIM's dynamic range). */
int metrics_images(const raster_t *target, const float *prediction, double pitch, double albedo_range, metrics_t *m);
/* max |A_i N / A - 1| for n cell areas summing to `total_area`. */
double metrics_capacity_error(const double *areas, size_t n, double total_area);
/* The mean of E sampled (bilinearly) at the n points. */
double metrics_mean_at(const raster_t *E, const double *x, const double *y, size_t n);
/* A JSON object (malloc'd text) of every field. */
int metrics_to_json(const metrics_t *m, char **json);

#endif
