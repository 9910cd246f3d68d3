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
 *   error_scale       the image's mean E, the unit λ counts in
 *   albedo_range_used the part of the material's albedo range the
 *                     tone-mapped image spans (1st-99th percentile)
 *   clamped           pits whose albedo was out of reach and were clamped
 * and where the error is:
 *   rmse_eye_interior, rmse_eye_border  rmse_eye_half over the pixels at
 *                     least 2 pitches inside the working rectangle, and over
 *                     the band within 2 pitches of its edge
 *   pattern_visibility (metrics_pattern_visibility(), which `compare` asks for)  how much a repeating pattern stands out of the
 *                     residual P - target in the image's flat regions (E
 *                     below half its mean): the largest value of its power
 *                     spectrum at 0.3-1.5 cycles a pitch over the mean there.
 *                     White noise gives ~10-20 (the largest of a few thousand
 *                     exponential samples), a grating hundreds; real plates
 *                     20-300 (docs/compare.md)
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
	double capacity_error, delta_x, mean_error_at_pits, error_scale, albedo_range_used;
	double rmse_eye_interior, rmse_eye_border, pattern_visibility;
	double fit_start_error, fit_end_error;  /* the depth fit's own objective (RMS), 0 if not fitted */
	int fit_iterations;
} metrics_t;

/* The image measures: `prediction` has target's geometry; `albedo_range`
 * is a_max - a_min of the target (SSIM's dynamic range). */
int metrics_images(const raster_t *target, const float *prediction, double pitch, double albedo_range, metrics_t *m);
/* pattern_visibility; E is the error map on the target's raster and
 * error_scale its mean (0: the whole image counts as flat). About 0.1 s at
 * 10k pits, so `plan` leaves it at 0. */
int metrics_pattern_visibility(const raster_t *target, const float *prediction, const raster_t *E, double error_scale,
			       double pitch, metrics_t *m);
/* max |A_i N / A - 1| for n cell areas summing to `total_area`. */
double metrics_capacity_error(const double *areas, size_t n, double total_area);
/* The mean of E sampled (bilinearly) at the n points. */
double metrics_mean_at(const raster_t *E, const double *x, const double *y, size_t n);
/* A JSON object (malloc'd text) of every field. */
int metrics_to_json(const metrics_t *m, char **json);

#endif
