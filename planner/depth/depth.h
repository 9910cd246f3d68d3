/*
 * depth.h — from a pit's cell to the albedo it should show, and from that
 * albedo to how deep to drill.
 *
 * Two ways to choose the albedos (DEPTH_CELL_MEAN, the paper's; DEPTH_FIT,
 * the default) and one way to turn an albedo into a depth: the inverse of
 * the material's monotone albedo(depth) curve, corrected for the cell's
 * area. The correction model (docs/design.md, "Depth"): a cell of area A
 * with a pit of cross-section a shows
 *
 *     alpha_A(z) = a0 - (a / A) (A_c / a_c) (a0 - alpha_c(z))
 *
 * where alpha_c is the table measured on calibration cells of area A_c with
 * pits of cross-section a_c and a0 = alpha_c(0) is the bare surface: the
 * darkening a pit adds is its own (depth-dependent) light deficit, spread
 * over its cell, so it scales with pit area over cell area. A cell larger
 * than the calibration's therefore cannot get as dark.
 */
#ifndef PITMILL_PLANNER_DEPTH_H
#define PITMILL_PLANNER_DEPTH_H

#include "planner/place/coverage.h"
#include "planner/material.h"
#include "planner/image/raster.h"

#include <stdbool.h>

typedef enum depth_method { DEPTH_FIT, DEPTH_CELL_MEAN } depth_method_t;

/* The area correction of one cell: how a pit's darkening scales there. */
typedef struct depth_cell_model {
	const material_t *material;
	double pit_diameter;  /* mm, as drilled */
} depth_cell_model_t;

/* The albedos reachable in a cell of `cell_area`: [alpha_A(max_depth), a0]. */
void depth_albedo_range(const depth_cell_model_t *dm, double cell_area, double *lo, double *hi);
/* alpha_A(depth). */
double depth_albedo_of(const depth_cell_model_t *dm, double cell_area, double depth);
/* The shallowest depth showing `albedo` in a cell of `cell_area`, in
 * [0, max_depth]; *clamped is set when the albedo was out of reach. */
double depth_for_albedo(const depth_cell_model_t *dm, double cell_area, double albedo, bool *clamped);

typedef struct depth_fit_options {
	double view_sigma_mm;  /* the eye's Gaussian, mm */
	int max_iterations;    /* 0: 100 */
	double tolerance;      /* stop when 5 iterations improve the RMS by less than this fraction; 0: 1e-3 */
} depth_fit_options_t;

typedef struct depth_fit_report {
	int iterations;
	double start_error, end_error;  /* RMS of the eye-filtered difference, before and after */
} depth_fit_report_t;

/* Per cell, the area-weighted mean of `target` over the cell. */
void depth_cell_mean(const coverage_t *cov, const power_diagram_t *cells, const raster_t *target, double *albedo);

/* Chooses all albedos at once: minimises || G (M^T albedo + background) -
 * G target ||^2 subject to lo[i] <= albedo[i] <= hi[i], starting from the
 * albedos passed in (clamped), by accelerated projected gradient. */
int depth_fit(const coverage_t *cov, const raster_t *target, double background, const double *lo, const double *hi,
	      const depth_fit_options_t *opt, double *albedo, depth_fit_report_t *report);

#endif
