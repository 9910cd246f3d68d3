/*
 * errmap.c — E(x, y), eq. 3-4: std-dev of the image within radius r.
 *
 *   A(x, y) = sum_{|s - x| <= r} I(s) / n_r,   E = sqrt(sum (A - I(s))^2 / n_r)
 *           = sqrt(mean(I^2) - mean(I)^2)
 *
 * The disc is taken over pixel centres in plate millimetres, so pixels that
 * are not square (a stretched image) still get a round disc. For each row
 * offset dy inside the disc the span of columns is [x - hw(dy), x + hw(dy)],
 * and with a prefix sum per row each span costs two lookups: the whole map
 * is O(W H (2 r / sy + 1)). Sums are in double so mean(I^2) - mean(I)^2
 * does not cancel into noise; a tiny negative difference is clamped to 0.
 */
#include "planner/image/errmap.h"
#include "common/macro.h"

#include <math.h>
#include <string.h>

int errmap_compute(const raster_t *image, double radius_mm, raster_t *out)
{
	if (!(radius_mm > 0) || !isfinite(radius_mm))
		return -EINVAL;
	const size_t w = image->width, h = image->height;
	int r = raster_alloc(out, w, h);
	if (r < 0)
		return r;
	out->x0 = image->x0;
	out->y1 = image->y1;
	out->sx = image->sx;
	out->sy = image->sy;

	/* prefix[j][i] = sum of row j's first i values (w + 1 entries a row) */
	_cleanup_free_ double *p1 = malloc((w + 1) * h * sizeof *p1);
	_cleanup_free_ double *p2 = malloc((w + 1) * h * sizeof *p2);
	const long ry = (long)floor(radius_mm / image->sy);
	_cleanup_free_ long *half = malloc((size_t)(2 * ry + 1) * sizeof *half);
	if (!p1 || !p2 || !half) {
		raster_free(out);
		return -ENOMEM;
	}
	for (size_t j = 0; j < h; j++) {
		double *a = p1 + j * (w + 1), *b = p2 + j * (w + 1);
		a[0] = b[0] = 0;
		for (size_t i = 0; i < w; i++) {
			double v = raster_at(image, i, j);
			a[i + 1] = a[i] + v;
			b[i + 1] = b[i] + v * v;
		}
	}
	/* half-width in columns of the disc at each row offset */
	for (long dy = -ry; dy <= ry; dy++) {
		double yy = (double)dy * image->sy, rem = radius_mm * radius_mm - yy * yy;
		half[dy + ry] = rem >= 0 ? (long)floor(sqrt(rem) / image->sx + 1e-9) : -1;
	}
	for (size_t j = 0; j < h; j++)
		for (size_t i = 0; i < w; i++) {
			double s1 = 0, s2 = 0, n = 0;
			for (long dy = MAX(-ry, -(long)j); dy <= MIN(ry, (long)(h - 1 - j)); dy++) {
				long hw = half[dy + ry];
				if (hw < 0)
					continue;
				long lo = MAX((long)i - hw, 0L), hi = MIN((long)i + hw, (long)w - 1);
				const size_t row = ((size_t)((long)j + dy)) * (w + 1);
				s1 += p1[row + (size_t)hi + 1] - p1[row + (size_t)lo];
				s2 += p2[row + (size_t)hi + 1] - p2[row + (size_t)lo];
				n += (double)(hi - lo + 1);
			}
			double mean = s1 / n, var = s2 / n - mean * mean;
			out->v[j * w + i] = (float)sqrt(MAX(var, 0.0));
		}
	return 0;
}

double errmap_scale(const raster_t *e)
{
	const size_t n = e->width * e->height;
	double sum = 0;
	for (size_t k = 0; k < n; k++)
		sum += e->v[k];
	/* below a millionth of an albedo unit E is rounding noise of a flat image */
	return n && sum / (double)n > 1e-6 ? sum / (double)n : 0;
}
