/*
 * pattern.c — ψ6 bond order and the radially averaged power spectrum of a
 * point set (pattern.h).
 *
 * The Delaunay neighbours are the Voronoi diagram's adjacency, taken from
 * power_diagram_build() with all weights 0: the one triangulation pitmill
 * has (CGAL, planner/place/power_cgal.cpp). Pits near the box's edge are
 * left out of ψ6 because their neighbourhoods are cut by it.
 *
 * The spectrum is a direct sum, not an FFT of a binned raster: binning
 * would add its own grid to the positions. Per point, the factors
 * e^{-2πi kx Δ x} and e^{-2πi ky Δ y} come from one sincos each by
 * recurrence (k at most a few hundred: the rounding stays near 1e-13), and
 * the frequency grid is the outer product, accumulated in a table small
 * enough to stay in cache.
 */
#include "planner/place/pattern.h"
#include "planner/place/placement.h"
#include "planner/place/power.h"
#include "common/macro.h"

#include <complex.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

int pattern_bond_order(const double *x, const double *y, size_t n, double x0, double y0, double x1, double y1,
		       double inset, pattern_order_t *out)
{
	memset(out, 0, sizeof *out);
	_cleanup_free_ double *w = calloc(MAX(n, (size_t)1), sizeof *w);
	if (!w)
		return -ENOMEM;
	_cleanup_power_diagram_ power_diagram_t vd = { 0 };
	int r = power_diagram_build(x, y, w, n, x0, y0, x1, y1, &vd);
	if (r < 0)
		return r;
	double complex sum = 0;
	double local = 0, nn_border = 0;
	size_t in_border = 0;
	for (size_t i = 0; i < n; i++) {
		const size_t e0 = vd.nbr_start[i], e1 = vd.nbr_start[i + 1];
		if (e1 == e0)
			continue;
		double nearest = INFINITY; /* the nearest neighbour is always a Delaunay one */
		for (size_t e = e0; e < e1; e++)
			nearest = MIN(nearest, hypot(x[vd.nbr[e]] - x[i], y[vd.nbr[e]] - y[i]));
		if (x[i] < x0 + inset || x[i] > x1 - inset || y[i] < y0 + inset || y[i] > y1 - inset) {
			nn_border += nearest;
			in_border++;
			continue;
		}
		out->nn_interior += nearest;
		double complex psi = 0;
		for (size_t e = e0; e < e1; e++) {
			const size_t j = vd.nbr[e];
			psi += cexp(6 * I * atan2(y[j] - y[i], x[j] - x[i]));
		}
		psi /= (double)(e1 - e0);
		sum += psi;
		local += cabs(psi);
		out->counted++;
	}
	if (!out->counted)
		return -EINVAL;
	out->nn_interior /= (double)out->counted;
	out->nn_border = in_border ? nn_border / (double)in_border : 0;
	out->local = local / (double)out->counted;
	out->global = cabs(sum) / (double)out->counted;
	return 0;
}

int pattern_spectrum(const double *x, const double *y, size_t n, double x0, double y0, double x1, double y1,
		     size_t bins, double bin_width, pattern_spectrum_t *out)
{
	memset(out, 0, sizeof *out);
	const double W = x1 - x0, H = y1 - y0;
	if (n < 2 || !(W > 0 && H > 0) || bins < 1 || bins > PATTERN_SPECTRUM_MAX_BINS || !(bin_width > 0))
		return -EINVAL;
	const size_t K = bins, nx = 2 * K + 1, ny = K + 1;
	const double step = 2 * M_PI * bin_width / place_hex_spacing(n, W * H); /* radians per mm per grid step */
	_cleanup_free_ double *re = calloc(nx * ny, sizeof *re), *im = calloc(nx * ny, sizeof *im);
	_cleanup_free_ double *exr = malloc(nx * sizeof *exr), *exi = malloc(nx * sizeof *exi);
	_cleanup_free_ double *eyr = malloc(ny * sizeof *eyr), *eyi = malloc(ny * sizeof *eyi);
	if (!re || !im || !exr || !exi || !eyr || !eyi)
		return -ENOMEM;
	double taper2 = 0;
	for (size_t j = 0; j < n; j++) {
		const double u = (x[j] - x0) / W, v = (y[j] - y0) / H;
		const double su = sin(M_PI * u), sv = sin(M_PI * v), t = su * su * sv * sv;
		taper2 += t * t;
		const double complex bx = cexp(-I * step * (x[j] - x0)), by = cexp(-I * step * (y[j] - y0));
		double complex ex = 1, ey = 1;
		for (size_t k = 0; k <= K; k++) {
			exr[K + k] = creal(ex);
			exi[K + k] = cimag(ex);
			exr[K - k] = creal(ex); /* e^{-i(-k)φ} is the conjugate */
			exi[K - k] = -cimag(ex);
			eyr[k] = t * creal(ey);
			eyi[k] = t * cimag(ey);
			ex *= bx;
			ey *= by;
		}
		for (size_t a = 0; a < nx; a++) {
			double *rr = re + a * ny, *ii = im + a * ny;
			const double ar = exr[a], ai = exi[a];
			for (size_t b = 0; b < ny; b++) {
				rr[b] += ar * eyr[b] - ai * eyi[b];
				ii[b] += ar * eyi[b] + ai * eyr[b];
			}
		}
	}
	if (!(taper2 > 0))
		return -EINVAL;
	size_t count[PATTERN_SPECTRUM_MAX_BINS] = { 0 };
	out->bins = bins;
	out->bin_width = bin_width;
	for (size_t a = 0; a < nx; a++)
		for (size_t b = 0; b < ny; b++) {
			const double fx = ((double)a - (double)K) * bin_width, fy = (double)b * bin_width;
			const double f = hypot(fx, fy), p = (re[a * ny + b] * re[a * ny + b] + im[a * ny + b] * im[a * ny + b]) / taper2;
			const size_t ring = (size_t)(f / bin_width);
			if (ring < bins) {
				out->power[ring] += p;
				count[ring]++;
			}
			if (f >= 0.5 && f < (double)bins * bin_width && p > out->peak) {
				out->peak = p;
				out->peak_f = f;
			}
		}
	for (size_t k = 0; k < bins; k++)
		out->power[k] = count[k] ? out->power[k] / (double)count[k] : 0;
	return 0;
}
