/*
 * raster.c — see raster.h.
 */
#include "planner/image/raster.h"
#include "common/macro.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

int raster_alloc(raster_t *r, size_t width, size_t height)
{
	memset(r, 0, sizeof *r);
	if (width == 0 || height == 0 || width > SIZE_MAX / sizeof(float) / height)
		return -EINVAL;
	r->v = calloc(width * height, sizeof(float));
	if (!r->v)
		return -ENOMEM;
	r->width = width;
	r->height = height;
	r->sx = r->sy = 1;
	r->y1 = (double)height;
	return 0;
}

void raster_free(raster_t *r)
{
	free(r->v);
	memset(r, 0, sizeof *r);
}

void raster_pixel_centre(const raster_t *r, size_t i, size_t j, double *x, double *y)
{
	*x = r->x0 + ((double)i + 0.5) * r->sx;
	*y = r->y1 - ((double)j + 0.5) * r->sy;
}

double raster_sample(const raster_t *r, double x, double y)
{
	/* continuous pixel coordinates with integer values at pixel centres */
	double u = (x - r->x0) / r->sx - 0.5, v = (r->y1 - y) / r->sy - 0.5;
	u = CLAMP(u, 0.0, (double)(r->width - 1));
	v = CLAMP(v, 0.0, (double)(r->height - 1));
	size_t i = (size_t)u, j = (size_t)v;
	size_t i1 = MIN(i + 1, r->width - 1), j1 = MIN(j + 1, r->height - 1);
	double fu = u - (double)i, fv = v - (double)j;
	double top = raster_at(r, i, j) * (1 - fu) + raster_at(r, i1, j) * fu;
	double bottom = raster_at(r, i, j1) * (1 - fu) + raster_at(r, i1, j1) * fu;
	return top * (1 - fv) + bottom * fv;
}
