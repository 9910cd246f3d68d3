/*
 * fit.c — contain / cover / stretch resampling onto the working rectangle.
 *
 * The image occupies [ox, ox + w s_x] x [oy, oy + h s_y] in plate mm (its
 * top row at the top). Each target pixel's value is the exact area average
 * of what lies under it: image pixels where the image is, `fill` where it
 * is not. Box weights are separable, so a 1-D weight list per target
 * column and per target row does the 2-D job in two passes; a target
 * column covered by the image over a fraction cx and a row over cy take
 * (1 - cx cy) of fill.
 */
#include "planner/image/fit.h"
#include "common/macro.h"

#include <math.h>
#include <string.h>

/* For target cells of size `step` from `start`, the source pixels (size
 * `src_step` from `src_start`, `n_src` of them) each overlaps. CSR lists. */
typedef struct weights {
	size_t *start, *index;
	float *w;
	double *covered; /* per target cell: fraction covered by the source */
} weights_t;

static void weights_free(weights_t *wt)
{
	free(wt->start);
	free(wt->index);
	free(wt->w);
	free(wt->covered);
}

static int weights_make(weights_t *wt, size_t n_dst, double start, double step, size_t n_src, double src_start,
			double src_step)
{
	memset(wt, 0, sizeof *wt);
	/* each target cell overlaps at most step/src_step + 2 source pixels */
	size_t per = (size_t)ceil(step / src_step) + 2, cap = n_dst * per;
	wt->start = malloc((n_dst + 1) * sizeof *wt->start);
	wt->index = malloc(cap * sizeof *wt->index);
	wt->w = malloc(cap * sizeof *wt->w);
	wt->covered = malloc(n_dst * sizeof *wt->covered);
	if (!wt->start || !wt->index || !wt->w || !wt->covered) {
		weights_free(wt);
		return -ENOMEM;
	}
	size_t k = 0;
	for (size_t d = 0; d < n_dst; d++) {
		wt->start[d] = k;
		double a = start + (double)d * step, b = a + step, cov = 0;
		long s0 = (long)floor((a - src_start) / src_step), s1 = (long)ceil((b - src_start) / src_step);
		for (long s = MAX(s0, 0L); s < MIN(s1, (long)n_src) && k < cap; s++) {
			double p0 = src_start + (double)s * src_step, p1 = p0 + src_step;
			double overlap = MIN(b, p1) - MAX(a, p0);
			if (overlap <= 0)
				continue;
			wt->index[k] = (size_t)s;
			wt->w[k++] = (float)(overlap / step);
			cov += overlap / step;
		}
		wt->covered[d] = MIN(cov, 1.0);
	}
	wt->start[n_dst] = k;
	return 0;
}

int fit_image(const raster_t *image, fit_mode_t mode, double x0, double y0, double x1, double y1, double fill,
	      double finest_mm, double coarsest_mm, size_t max_pixels, raster_t *out)
{
	const double W = x1 - x0, H = y1 - y0, w = (double)image->width, h = (double)image->height;
	if (!(W > 0) || !(H > 0) || !image->v || !(finest_mm > 0) || !(coarsest_mm >= finest_mm) || max_pixels < 1)
		return -EINVAL;
	double sx = W / w, sy = H / h; /* stretch */
	if (mode == FIT_CONTAIN)
		sx = sy = MIN(W / w, H / h);
	else if (mode == FIT_COVER)
		sx = sy = MAX(W / w, H / h);
	/* image placement: centred */
	const double ix0 = x0 + (W - w * sx) / 2, iy1 = y1 - (H - h * sy) / 2;

	/* target pixel size: the image's, kept within [finest, coarsest], then the pixel budget */
	double px = CLAMP(MIN(sx, sy), finest_mm, coarsest_mm);
	if (W / px * (H / px) > (double)max_pixels)
		px = sqrt(W * H / (double)max_pixels);
	size_t nx = (size_t)MAX(1.0, round(W / px)), ny = (size_t)MAX(1.0, round(H / px));
	while (nx * ny > max_pixels && (nx > 1 || ny > 1)) {
		nx = MAX(nx - nx / 64 - 1, (size_t)1);
		ny = MAX(ny - ny / 64 - 1, (size_t)1);
	}
	int r = raster_alloc(out, nx, ny);
	if (r < 0)
		return r;
	out->x0 = x0;
	out->y1 = y1;
	out->sx = W / (double)nx;
	out->sy = H / (double)ny;

	/* columns run left to right from x0; rows top to bottom from y1, so in
	 * "distance below the top" coordinates both are increasing */
	weights_t wx, wy;
	if ((r = weights_make(&wx, nx, x0, out->sx, image->width, ix0, sx)) < 0) {
		raster_free(out);
		return r;
	}
	if ((r = weights_make(&wy, ny, 0, out->sy, image->height, y1 - iy1, sy)) < 0) {
		weights_free(&wx);
		raster_free(out);
		return r;
	}
	_cleanup_free_ double *tmp = malloc(nx * image->height * sizeof *tmp);
	if (!tmp) {
		weights_free(&wx);
		weights_free(&wy);
		raster_free(out);
		return -ENOMEM;
	}
	for (size_t j = 0; j < image->height; j++)
		for (size_t d = 0; d < nx; d++) {
			double s = 0;
			for (size_t k = wx.start[d]; k < wx.start[d + 1]; k++)
				s += wx.w[k] * raster_at(image, wx.index[k], j);
			tmp[j * nx + d] = s;
		}
	for (size_t e = 0; e < ny; e++)
		for (size_t d = 0; d < nx; d++) {
			double s = 0;
			for (size_t k = wy.start[e]; k < wy.start[e + 1]; k++)
				s += wy.w[k] * tmp[wy.index[k] * nx + d];
			out->v[e * nx + d] = (float)(s + (1 - wx.covered[d] * wy.covered[e]) * fill);
		}
	weights_free(&wx);
	weights_free(&wy);
	return 0;
}
