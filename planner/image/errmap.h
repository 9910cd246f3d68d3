/*
 * errmap.h — the error map E(x, y) of the paper's eq. 3-4.
 *
 * A pit shows one albedo for its whole cell, so a pit centred where the
 * image varies a lot within a cell's reach loses that variation. E(x, y)
 * is the standard deviation of the image over the disc of radius r around
 * (x, y) (pixels whose centres lie within r, clipped to the raster), with
 * r the radius of a disc of one cell's area; placement weights centroids by
 * exp(-lambda E) to move pits off edges. It is computed once per plan and
 * looked up with raster_sample() (bilinear).
 */
#ifndef PITMILL_PLANNER_ERRMAP_H
#define PITMILL_PLANNER_ERRMAP_H

#include "planner/image/raster.h"

/* `out` gets the geometry of `image` and E at each pixel centre. Per-row
 * prefix sums of I and I^2 make each disc a sum of spans: O(W H r / s).
 * Returns 0, -EINVAL (radius not positive and finite) or -ENOMEM. */
int errmap_compute(const raster_t *image, double radius_mm, raster_t *out);

/* The unit λ is counted in: the mean of E over the map. Placement weights
 * by exp(-λ E / errmap_scale(E)), so that λ means the same on a
 * low-contrast photo and a high-contrast one, after any tone map and at any
 * raster resolution (E is an albedo difference: its raw size follows the
 * material's albedo range and the image's contrast, not how much of the
 * image is edge). 0 for a flat map, where there is nothing to avoid. */
double errmap_scale(const raster_t *e);

#endif
