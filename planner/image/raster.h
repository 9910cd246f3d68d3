/*
 * raster.h — a single-channel float image laid over the plate.
 *
 * The planner works in plate millimetres but the image arrives in pixels;
 * a raster carries both. Pixel (i, j) — column i, row j, row 0 at the top
 * as images are stored — covers the plate rectangle
 *   x in [x0 + i*sx, x0 + (i+1)*sx],  y in [y1 - (j+1)*sy, y1 - j*sy]
 * so the image's top row lies at the top of the plate (y up). Tone-mapped
 * targets, the error map E and simulated predictions are all rasters.
 */
#ifndef PITMILL_PLANNER_RASTER_H
#define PITMILL_PLANNER_RASTER_H

#include <stddef.h>

typedef struct raster {
	size_t width, height;  /* pixels */
	float *v;              /* width * height values, row-major, row 0 at the top */
	double x0, y1;         /* plate position of the image's top-left corner, mm */
	double sx, sy;         /* pixel size, mm */
} raster_t;

int raster_alloc(raster_t *r, size_t width, size_t height);
void raster_free(raster_t *r);
static inline void raster_freep(raster_t *r) { raster_free(r); }
#define _cleanup_raster_ __attribute__((cleanup(raster_freep)))

static inline float raster_at(const raster_t *r, size_t i, size_t j) { return r->v[j * r->width + i]; }

/* Bilinear interpolation between pixel centres at plate point (x, y);
 * outside the raster the nearest edge value is used (clamped). */
double raster_sample(const raster_t *r, double x, double y);

/* The plate point at the centre of pixel (i, j), and back. */
void raster_pixel_centre(const raster_t *r, size_t i, size_t j, double *x, double *y);

#endif
