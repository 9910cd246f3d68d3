/*
 * simulate.h — pictures of a plan before it is drilled (paper §6.1).
 *
 * The preview is the plate as the eye would see it, rendered by
 * image-based compositing: the bare surface everywhere, and at each pit a
 * sprite — a small picture of one pit at that depth. With the material's
 * measured sprites (material.h) the two nearest in depth are blended;
 * without them a procedural sprite is used: a disc of the pit's diameter
 * whose uniform albedo makes the cell's mean exactly the pit's albedo
 * (clamped to [0, a0]), so the preview averages to the piecewise-constant
 * prediction the metrics use. The pit map shows every pit as a disc of its
 * true diameter, darker the deeper it is, on white.
 */
#ifndef PITMILL_PLANNER_SIMULATE_H
#define PITMILL_PLANNER_SIMULATE_H

#include "planner/material.h"
#include "planner/plan.h"
#include "planner/image/raster.h"

/* Renders the plan's plate at `mm_per_pixel` (0: an eighth of the pit
 * diameter, coarsened so the picture stays within 16 Mpixel). */
int simulate_preview(const plan_t *plan, const material_t *material, double mm_per_pixel, raster_t *out, char *err,
		     size_t errsz);
int simulate_pitmap(const plan_t *plan, double mm_per_pixel, raster_t *out);
/* Either, straight to a PNG. */
int simulate_write_preview(const plan_t *plan, const material_t *material, const char *path, char *err, size_t errsz);
int simulate_write_pitmap(const plan_t *plan, const char *path, char *err, size_t errsz);

#endif
