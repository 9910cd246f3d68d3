/*
 * blur.h — the eye: a normalised Gaussian filter over a raster, and its
 * adjoint.
 *
 * Looked at from a distance the pits and cell walls blur together; the
 * planner models that as a Gaussian of standard deviation sigma (mm, given
 * in pits' pitches by the caller). It is applied separably; near the edges
 * of the raster it is normalised by the kernel mass that lies inside, so a
 * flat image stays flat up to its border (zero padding would darken it).
 * The normalised filter is not symmetric as a matrix, so the depth fit,
 * which needs G^T, gets blur_adjoint().
 */
#ifndef PITMILL_PLANNER_BLUR_H
#define PITMILL_PLANNER_BLUR_H

#include "planner/image/raster.h"

/* dst = G src, for a raster of r->width x r->height with pixel size sx, sy
 * mm and a Gaussian of `sigma_mm`; dst may equal src. Returns 0 or -ENOMEM. */
int blur_gaussian(const raster_t *geometry, const float *src, float *dst, double sigma_mm);
/* dst = G^T src (same geometry and sigma). */
int blur_adjoint(const raster_t *geometry, const float *src, float *dst, double sigma_mm);

#endif
