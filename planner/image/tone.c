/*
 * tone.c — linear and local tone mapping into [a_min, a_max] (tone.h).
 *
 * The local operator, step by step, on L = ln(max(Y, 1e-4 Ymax)):
 *
 *  1. base = guided_filter(L guided by L, radius rho, eps): the filter of
 *     He et al. is a local linear model q = a L + b fitted in every window
 *     with a = var / (var + eps); where the window's log-variance is well
 *     above eps (an edge) a ~ 1 and the edge stays in the base, where it is
 *     below (texture, fine detail) a ~ 0 and the window mean is taken. That
 *     is Durand and Dorsey's base/detail split with the guided filter in
 *     place of the bilateral one: O(N) with box sums and without halos.
 *  2. detail = L - base.
 *  3. The material offers R = ln(a_max / a_min) of log range. The base
 *     (its 1st-99th percentile span B) gets 65 % of it, k_b = min(1, 0.65 R / B);
 *     detail (its 99th-percentile magnitude D, both signs) gets the rest,
 *     k_d = min(1, max(k_b, 0.35 R / (2 D))): never amplified, never
 *     compressed more than the base. That is the "detail-preserving" part.
 *  4. O = k_b base + k_d detail is mapped affinely from its 0.5th-99.5th
 *     percentiles onto [ln a_min, ln a_max], clamped, and exponentiated.
 *
 * rho is 2 % of the image's larger side (at least 2 pixels), eps = 0.1^2:
 * log-contrasts of about 10 % and more count as edges.
 */
#include "planner/image/tone.h"
#include "common/macro.h"

#include <math.h>
#include <stdbool.h>
#include <string.h>

static int cmp_float(const void *a, const void *b)
{
	float x = *(const float *)a, y = *(const float *)b;
	return (x > y) - (x < y);
}

double tone_quantile(const float *v, size_t n, double q)
{
	if (n == 0)
		return 0;
	const size_t cap = 65536, m = MIN(n, cap);
	_cleanup_free_ float *s = malloc(m * sizeof *s);
	if (!s)
		return v[0];
	for (size_t i = 0; i < m; i++)
		s[i] = v[m == n ? i : (size_t)((double)i * (double)n / (double)m)];
	qsort(s, m, sizeof *s, cmp_float);
	double pos = CLAMP(q, 0.0, 1.0) * (double)(m - 1);
	size_t i = (size_t)pos;
	double f = pos - (double)i;
	return i + 1 < m ? s[i] * (1 - f) + s[i + 1] * f : s[m - 1];
}

static void value_range(const raster_t *img, float *ret_lo, float *ret_hi)
{
	float lo = img->v[0], hi = img->v[0];
	for (size_t i = 1; i < img->width * img->height; i++) {
		lo = MIN(lo, img->v[i]);
		hi = MAX(hi, img->v[i]);
	}
	*ret_lo = lo;
	*ret_hi = hi;
}

static void tone_linear(raster_t *img, double a_min, double a_max)
{
	const size_t n = img->width * img->height;
	float lo, hi;
	value_range(img, &lo, &hi);
	for (size_t i = 0; i < n; i++) {
		double t = (img->v[i] - lo) / (double)(hi - lo); /* hi > lo: tone_flat() took the rest */
		img->v[i] = (float)CLAMP(a_min + t * (a_max - a_min), a_min, a_max);
	}
}

/* dst = mean of src over the (2r+1)^2 window clipped to the image, via a
 * summed-area table (double, one extra row and column). */
static void box_mean(const float *src, float *dst, size_t w, size_t h, long r, double *sat)
{
	const size_t W = w + 1;
	for (size_t i = 0; i <= w; i++)
		sat[i] = 0;
	for (size_t j = 0; j < h; j++) {
		double row = 0;
		sat[(j + 1) * W] = 0;
		for (size_t i = 0; i < w; i++) {
			row += src[j * w + i];
			sat[(j + 1) * W + i + 1] = sat[j * W + i + 1] + row;
		}
	}
	for (size_t j = 0; j < h; j++) {
		size_t y0 = (size_t)MAX((long)j - r, 0L), y1 = (size_t)MIN((long)j + r + 1, (long)h);
		for (size_t i = 0; i < w; i++) {
			size_t x0 = (size_t)MAX((long)i - r, 0L), x1 = (size_t)MIN((long)i + r + 1, (long)w);
			double s = sat[y1 * W + x1] - sat[y0 * W + x1] - sat[y1 * W + x0] + sat[y0 * W + x0];
			dst[j * w + i] = (float)(s / (double)((x1 - x0) * (y1 - y0)));
		}
	}
}

static int tone_local(raster_t *img, double a_min, double a_max)
{
	const size_t w = img->width, h = img->height, n = w * h;
	const long radius = MAX(2L, (long)lround(0.02 * (double)MAX(w, h)));
	const double eps = 0.1 * 0.1;
	_cleanup_free_ float *L = calloc(n, sizeof *L);
	_cleanup_free_ float *mean = calloc(n, sizeof *mean);
	_cleanup_free_ float *sq = calloc(n, sizeof *sq);
	_cleanup_free_ float *a = calloc(n, sizeof *a);
	_cleanup_free_ float *b = calloc(n, sizeof *b);
	_cleanup_free_ double *sat = malloc((w + 1) * (h + 1) * sizeof *sat);
	if (!L || !mean || !sq || !a || !b || !sat)
		return -ENOMEM;

	float ymax = 0;
	for (size_t i = 0; i < n; i++)
		ymax = MAX(ymax, img->v[i]);
	const double floor_y = ymax > 0 ? 1e-4 * ymax : 1e-4;
	for (size_t i = 0; i < n; i++) {
		L[i] = (float)log(MAX((double)img->v[i], floor_y));
		sq[i] = L[i] * L[i];
	}
	/* guided filter of L by itself */
	box_mean(L, mean, w, h, radius, sat);
	box_mean(sq, sq, w, h, radius, sat);
	for (size_t i = 0; i < n; i++) {
		double var = MAX(sq[i] - (double)mean[i] * mean[i], 0.0);
		a[i] = (float)(var / (var + eps));
		b[i] = (float)(mean[i] - a[i] * mean[i]);
	}
	box_mean(a, a, w, h, radius, sat);
	box_mean(b, b, w, h, radius, sat);
	float *base = mean, *detail = sq; /* reuse */
	for (size_t i = 0; i < n; i++) {
		base[i] = a[i] * L[i] + b[i];
		detail[i] = L[i] - base[i];
	}

	const double range = log(a_max / a_min);
	const double B = tone_quantile(base, n, 0.99) - tone_quantile(base, n, 0.01);
	for (size_t i = 0; i < n; i++)
		a[i] = fabsf(detail[i]);
	const double D = tone_quantile(a, n, 0.99);
	const double kb = B > 0 ? MIN(1.0, 0.65 * range / B) : 1.0;
	const double kd = D > 0 ? MIN(1.0, MAX(kb, 0.35 * range / (2 * D))) : 1.0;
	for (size_t i = 0; i < n; i++)
		L[i] = (float)(kb * base[i] + kd * detail[i]);
	const double lo = tone_quantile(L, n, 0.005), hi = tone_quantile(L, n, 0.995);
	const double la = log(a_min), lb = log(a_max);
	for (size_t i = 0; i < n; i++) {
		double t = hi > lo ? (L[i] - lo) / (hi - lo) : 0.5;
		img->v[i] = (float)CLAMP(exp(la + t * (lb - la)), a_min, a_max);
	}
	return 0;
}

/* A flat image shows its own tone (tone.h); true when it was one. Below
 * 1e-5 of linear luminance apart, two values are the same 8-bit or 16-bit
 * code's rounding, not contrast. */
static bool tone_flat(raster_t *img, double a_min, double a_max)
{
	const size_t n = img->width * img->height;
	float lo, hi;
	value_range(img, &lo, &hi);
	if (hi - lo >= 1e-5f)
		return false;
	const double y = CLAMP(((double)lo + hi) / 2, 0.0, 1.0);
	for (size_t i = 0; i < n; i++)
		img->v[i] = (float)(a_min + y * (a_max - a_min));
	return true;
}

double tone_range_used(const raster_t *image, double a_min, double a_max)
{
	const size_t n = image->width * image->height;
	if (!n || !(a_max > a_min))
		return 0;
	const double span = tone_quantile(image->v, n, 0.99) - tone_quantile(image->v, n, 0.01);
	return CLAMP(span / (a_max - a_min), 0.0, 1.0);
}

int tone_map(raster_t *image, tone_operator_t op, double a_min, double a_max)
{
	if (!(a_min > 0) || !(a_max <= 1) || !(a_min < a_max) || !image->v)
		return -EINVAL;
	if (tone_flat(image, a_min, a_max))
		return 0;
	if (op == TONE_LOCAL)
		return tone_local(image, a_min, a_max);
	tone_linear(image, a_min, a_max);
	return 0;
}
