/*
 * blur.c — separable, edge-normalised Gaussian filtering (see blur.h).
 *
 * One axis at a time: N = D^-1 K, where K is the truncated Gaussian
 * (radius 3 sigma) with zero padding and D the kernel mass that falls
 * inside the raster at each position. Because the 2-D kernel is a product,
 * normalising each axis normalises the whole. The adjoint is K D^-1: divide
 * by the mass first, then convolve. Below a third of a pixel the filter is
 * the identity.
 */
#include "planner/image/blur.h"
#include "common/macro.h"

#include <math.h>
#include <stdbool.h>
#include <string.h>

typedef struct kernel {
	int radius;
	float *k;     /* 2 * radius + 1 taps, k[radius] the centre */
	float *mass;  /* per position along the axis: the taps that land inside */
} kernel_t;

static void kernel_free(kernel_t *kn)
{
	free(kn->k);
	free(kn->mass);
}

static int kernel_make(kernel_t *kn, double sigma_px, size_t n)
{
	memset(kn, 0, sizeof *kn);
	if (!(sigma_px > 1.0 / 3))
		return 0;
	int radius = (int)ceil(3 * sigma_px);
	radius = MIN(radius, (int)n);
	kn->radius = radius;
	kn->k = malloc((size_t)(2 * radius + 1) * sizeof *kn->k);
	kn->mass = malloc(n * sizeof *kn->mass);
	if (!kn->k || !kn->mass) {
		kernel_free(kn);
		return -ENOMEM;
	}
	double sum = 0;
	for (int t = -radius; t <= radius; t++)
		sum += kn->k[t + radius] = (float)exp(-0.5 * t * t / (sigma_px * sigma_px));
	for (int t = 0; t <= 2 * radius; t++)
		kn->k[t] = (float)(kn->k[t] / sum);
	for (size_t i = 0; i < n; i++) {
		double m = 0;
		for (int t = -radius; t <= radius; t++) {
			long j = (long)i + t;
			if (j >= 0 && j < (long)n)
				m += kn->k[t + radius];
		}
		kn->mass[i] = (float)m;
	}
	return 0;
}

/* One axis at a time, both as sums of shifted, scaled copies (out +=
 * k[t] * in shifted by t), so the inner loops run over contiguous memory
 * without a branch and the compiler can vectorise them. `adjoint` divides
 * by the mass before the convolution, otherwise after it. */
static void pass_rows(const kernel_t *kn, const float *in, float *out, size_t w, size_t h, bool adjoint, float *line,
		      float *acc)
{
	const long R = kn->radius, W = (long)w;
	for (size_t j = 0; j < h; j++) {
		const float *src = in + j * w;
		for (size_t i = 0; i < w; i++) {
			line[i] = adjoint ? src[i] / kn->mass[i] : src[i];
			acc[i] = 0;
		}
		for (long t = -R; t <= R; t++) {
			const float k = kn->k[t + R];
			long lo = MAX(0L, -t), hi = MIN(W, W - t); /* i with 0 <= i + t < w */
			const float *shifted = line + t;
			for (long i = lo; i < hi; i++)
				acc[i] += k * shifted[i];
		}
		float *dst = out + j * w;
		for (size_t i = 0; i < w; i++)
			dst[i] = adjoint ? acc[i] : acc[i] / kn->mass[i];
	}
}

static void pass_columns(const kernel_t *kn, const float *in, float *out, size_t w, size_t h, bool adjoint, float *acc)
{
	const long R = kn->radius;
	for (size_t j = 0; j < h; j++) {
		memset(acc, 0, w * sizeof *acc);
		long lo = MAX(-R, -(long)j), hi = MIN(R, (long)(h - 1 - j));
		for (long t = lo; t <= hi; t++) {
			size_t jj = (size_t)((long)j + t);
			const float *src = in + jj * w;
			const float scale = adjoint ? kn->k[t + R] / kn->mass[jj] : kn->k[t + R];
			for (size_t i = 0; i < w; i++)
				acc[i] += scale * src[i];
		}
		float *dst = out + j * w;
		const float norm = adjoint ? 1.0f : 1.0f / kn->mass[j];
		for (size_t i = 0; i < w; i++)
			dst[i] = acc[i] * norm;
	}
}

static int blur(const raster_t *g, const float *src, float *dst, double sigma_mm, bool adjoint)
{
	const size_t w = g->width, h = g->height;
	kernel_t kx, ky;
	int r = kernel_make(&kx, sigma_mm / g->sx, w);
	if (r < 0)
		return r;
	if ((r = kernel_make(&ky, sigma_mm / g->sy, h)) < 0) {
		kernel_free(&kx);
		return r;
	}
	_cleanup_free_ float *tmp = malloc(w * h * sizeof *tmp);
	_cleanup_free_ float *line = malloc(w * sizeof *line);
	_cleanup_free_ float *acc = malloc(w * sizeof *acc);
	if (!tmp || !line || !acc) {
		kernel_free(&kx);
		kernel_free(&ky);
		return -ENOMEM;
	}
	if (kx.k)
		pass_rows(&kx, src, tmp, w, h, adjoint, line, acc);
	else
		memcpy(tmp, src, w * h * sizeof *tmp);
	if (ky.k)
		pass_columns(&ky, tmp, dst, w, h, adjoint, acc);
	else
		memmove(dst, tmp, w * h * sizeof *tmp);
	kernel_free(&kx);
	kernel_free(&ky);
	return 0;
}

int blur_gaussian(const raster_t *g, const float *src, float *dst, double sigma_mm)
{
	return blur(g, src, dst, sigma_mm, false);
}

int blur_adjoint(const raster_t *g, const float *src, float *dst, double sigma_mm)
{
	return blur(g, src, dst, sigma_mm, true);
}
