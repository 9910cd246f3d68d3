/*
 * fit.h — laying an image onto the plate.
 *
 * The pits cover the plate minus its margin, the working rectangle; the
 * image is scaled onto it in one of three ways:
 *   contain  the whole image, as large as fits, centred; the rest of the
 *            rectangle shows the `fill` value (the planner uses the bare
 *            surface's albedo, so uncovered pits stay shallow)
 *   cover    the rectangle filled, the image as small as fills it, centred,
 *            its overhang cropped
 *   stretch  the image scaled independently in x and y onto the rectangle
 * The result is a new raster over exactly the rectangle, each pixel the
 * area-weighted mean of the image pixels (and fill) it overlaps: a box
 * filter when the image is reduced, pixel replication when it is enlarged.
 */
#ifndef PITMILL_PLANNER_FIT_H
#define PITMILL_PLANNER_FIT_H

#include "planner/image/raster.h"

typedef enum fit_mode { FIT_CONTAIN, FIT_COVER, FIT_STRETCH } fit_mode_t;

/* Resamples `image` (its own geometry is ignored: only its pixels matter)
 * onto [x0, x1] x [y0, y1] mm. The target's pixel size is the image's
 * pixel size after scaling, kept within [finest_mm, coarsest_mm] (no detail finer than the pits can
 * show, no pixel so coarse that a cell covers only a few) and coarsened
 * further if more than `max_pixels` would result. Returns 0, -EINVAL or
 * -ENOMEM. */
int fit_image(const raster_t *image, fit_mode_t mode, double x0, double y0, double x1, double y1, double fill,
	      double finest_mm, double coarsest_mm, size_t max_pixels, raster_t *out);

#endif
