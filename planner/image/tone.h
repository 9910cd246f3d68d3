/*
 * tone.h — fitting an image's luminance into the albedo range a material
 * can show.
 *
 * A pitted plate cannot be brighter than its bare surface nor darker than
 * its deepest allowed pit: wood spans roughly 0.25-0.50, one stop, where a
 * photograph spans many. Tone mapping decides how the image's range is
 * squeezed into [a_min, a_max]:
 *
 *  - TONE_LINEAR maps the image's minimum and maximum onto the ends of the
 *    range, an affine map of linear luminance (ratios are not kept, order
 *    and flat regions are);
 *  - TONE_LOCAL is a detail-preserving operator: in the log domain the
 *    image is split into a base layer (an edge-preserving guided filter of
 *    itself) and detail (the rest); the base is compressed as much as the
 *    range demands, detail far less, and the sum is mapped onto the range.
 *    See docs/design.md, "Tone mapping", for why this and not Mantiuk's
 *    contrast-domain operator the paper used.
 *
 * A flat image (one luminance everywhere: a blank page, a 1 x 1 pixel) has
 * no range to stretch; either operator then shows its own tone, linear
 * luminance Y in [0, 1] at a_min + Y (a_max - a_min): white leaves the
 * plate bare, black drills every pit to the deepest.
 */
#ifndef PITMILL_PLANNER_TONE_H
#define PITMILL_PLANNER_TONE_H

#include "planner/image/raster.h"

typedef enum tone_operator { TONE_LINEAR, TONE_LOCAL } tone_operator_t;

/* In place; every output value lies in [a_min, a_max]. Returns 0, -EINVAL
 * (a_min >= a_max or outside (0, 1]) or -ENOMEM. */
int tone_map(raster_t *image, tone_operator_t op, double a_min, double a_max);

/* The part of [a_min, a_max] a tone-mapped image uses: the span of its
 * 1st to 99th percentiles over a_max - a_min, in [0, 1]. */
double tone_range_used(const raster_t *image, double a_min, double a_max);

/* The value at fraction q in [0, 1] of the sorted values of v[0..n) (from a
 * strided subsample of at most 65536 values when n is larger). */
double tone_quantile(const float *v, size_t n, double q);

#endif
