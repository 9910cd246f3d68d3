/*
 * homography.h — the projective map between the plate and a photo of it.
 *
 * A camera looking at a flat plate sees it through a homography: a 3x3
 * matrix H, defined up to scale, taking plate millimetres (x, y, 1) to
 * photo pixels (u w, v w, w). Calibration needs it both ways: plate points
 * (pit centres, cell outlines) into the photo to sample it, and photo
 * points back onto the plate.
 *
 * H is estimated from n >= 4 point pairs by the direct linear transform
 * with Hartley's normalisation: each point set is moved to its centroid
 * and scaled to a mean distance of sqrt 2 before the equations are formed,
 * which keeps the linear system well conditioned whatever the units (mm
 * against thousands of pixels). With h33 fixed to 1 the system has eight
 * unknowns; it is solved in the least-squares sense through its normal
 * equations with pivoting, and a pivot that vanishes (collinear or
 * coincident points) is reported as a degenerate configuration.
 */
#ifndef PITMILL_PLANNER_HOMOGRAPHY_H
#define PITMILL_PLANNER_HOMOGRAPHY_H

#include <stddef.h>

typedef struct homography {
	double h[9];   /* row-major; maps (x, y, 1) to (u w, v w, w) */
} homography_t;

/* Estimates H with to[i] ~ H from[i] for n >= 4 pairs (points as x, y
 * pairs). -EINVAL for n < 4, -EDOM when the points are degenerate. */
int homography_fit(const double (*from)[2], const double (*to)[2], size_t n, homography_t *ret);
/* Applies H to (x, y); -EDOM if the point maps to infinity (w ~ 0). */
int homography_apply(const homography_t *H, double x, double y, double *u, double *v);
/* The inverse map. -EDOM if H is singular. */
int homography_invert(const homography_t *H, homography_t *ret);

#endif
