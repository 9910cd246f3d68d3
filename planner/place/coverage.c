/*
 * coverage.c — the sparse cell x pixel overlap matrix (coverage.h).
 *
 * Each cell is a convex polygon. Over its bounding box of pixels, a pixel
 * whose four corners are all inside (every edge's half-plane) is covered
 * wholly; any other is clipped against the polygon by Sutherland-Hodgman
 * on the pixel's four sides and the area of what remains is its share.
 * Built in two sweeps: count, then fill, so the CSR arrays are exact.
 */
#include "planner/place/coverage.h"
#include "common/macro.h"

#include <math.h>
#include <stdbool.h>
#include <string.h>

#define MAX_POLY 64

typedef struct poly {
	int n;
	double x[MAX_POLY], y[MAX_POLY];
} poly_t;

static double poly_area(const poly_t *p)
{
	double a = 0;
	for (int i = 0; i < p->n; i++) {
		int j = (i + 1) % p->n;
		a += p->x[i] * p->y[j] - p->x[j] * p->y[i];
	}
	return 0.5 * a;
}

/* Keeps the part of `in` where s * (coord - c) >= 0 on axis 0 (x) or 1 (y). */
static void clip_axis(const poly_t *in, poly_t *out, int axis, double c, double s)
{
	out->n = 0;
	for (int i = 0; i < in->n && out->n < MAX_POLY - 1; i++) {
		int j = (i + 1) % in->n;
		double pi = s * ((axis ? in->y[i] : in->x[i]) - c), pj = s * ((axis ? in->y[j] : in->x[j]) - c);
		if (pi >= 0) {
			out->x[out->n] = in->x[i];
			out->y[out->n++] = in->y[i];
		}
		if ((pi >= 0) != (pj >= 0)) {
			double t = pi / (pi - pj);
			out->x[out->n] = in->x[i] + t * (in->x[j] - in->x[i]);
			out->y[out->n++] = in->y[i] + t * (in->y[j] - in->y[i]);
		}
	}
}

static double clipped_area(const poly_t *cell, double x0, double y0, double x1, double y1)
{
	poly_t a, b;
	clip_axis(cell, &a, 0, x0, 1);
	clip_axis(&a, &b, 0, x1, -1);
	clip_axis(&b, &a, 1, y0, 1);
	clip_axis(&a, &b, 1, y1, -1);
	return b.n >= 3 ? fabs(poly_area(&b)) : 0;
}

static bool inside(const poly_t *cell, double x, double y)
{
	for (int i = 0; i < cell->n; i++) {
		int j = (i + 1) % cell->n;
		double cross = (cell->x[j] - cell->x[i]) * (y - cell->y[i]) - (cell->y[j] - cell->y[i]) * (x - cell->x[i]);
		if (cross < 0)
			return false;
	}
	return true;
}

static bool cell_poly(const power_diagram_t *pd, size_t c, poly_t *p)
{
	size_t a = pd->cell_start[c], b = pd->cell_start[c + 1];
	if (b - a < 3 || b - a > MAX_POLY / 2)
		return false;
	p->n = (int)(b - a);
	for (size_t k = a; k < b; k++) {
		p->x[k - a] = pd->vx[k];
		p->y[k - a] = pd->vy[k];
	}
	return true;
}

/* The (pixel, fraction) entries of cell c, written to pix/frac unless they
 * are NULL; returns how many there are. */
static size_t sweep_cell(const power_diagram_t *pd, size_t c, const raster_t *r, uint32_t *pix, float *frac)
{
	poly_t p;
	if (!cell_poly(pd, c, &p))
		return 0;
	double bx0 = p.x[0], bx1 = p.x[0], by0 = p.y[0], by1 = p.y[0];
	for (int k = 1; k < p.n; k++) {
		bx0 = MIN(bx0, p.x[k]);
		bx1 = MAX(bx1, p.x[k]);
		by0 = MIN(by0, p.y[k]);
		by1 = MAX(by1, p.y[k]);
	}
	long i0 = (long)floor((bx0 - r->x0) / r->sx), i1 = (long)floor((bx1 - r->x0) / r->sx);
	long j0 = (long)floor((r->y1 - by1) / r->sy), j1 = (long)floor((r->y1 - by0) / r->sy);
	i0 = MAX(i0, 0L);
	j0 = MAX(j0, 0L);
	i1 = MIN(i1, (long)r->width - 1);
	j1 = MIN(j1, (long)r->height - 1);
	const double pixel_area = r->sx * r->sy;
	size_t n = 0;
	for (long j = j0; j <= j1; j++) {
		double y_hi = r->y1 - (double)j * r->sy, y_lo = y_hi - r->sy;
		for (long i = i0; i <= i1; i++) {
			double x_lo = r->x0 + (double)i * r->sx, x_hi = x_lo + r->sx;
			double f;
			if (inside(&p, x_lo, y_lo) && inside(&p, x_hi, y_lo) && inside(&p, x_lo, y_hi) && inside(&p, x_hi, y_hi))
				f = 1;
			else
				f = clipped_area(&p, x_lo, y_lo, x_hi, y_hi) / pixel_area;
			if (f <= 1e-9)
				continue;
			if (pix) {
				pix[n] = (uint32_t)((size_t)j * r->width + (size_t)i);
				frac[n] = (float)MIN(f, 1.0);
			}
			n++;
		}
	}
	return n;
}

void coverage_free(coverage_t *c)
{
	free(c->start);
	free(c->pixel);
	free(c->fraction);
	free(c->uncovered);
	memset(c, 0, sizeof *c);
}

int coverage_build(const power_diagram_t *pd, const raster_t *r, coverage_t *out)
{
	memset(out, 0, sizeof *out);
	if ((uint64_t)r->width * r->height > UINT32_MAX)
		return -EINVAL;
	out->n_cells = pd->n_sites;
	out->n_pixels = r->width * r->height;
	out->start = malloc((pd->n_sites + 1) * sizeof *out->start);
	if (!out->start)
		return -ENOMEM;
	size_t total = 0;
	for (size_t c = 0; c < pd->n_sites; c++) {
		out->start[c] = total;
		total += sweep_cell(pd, c, r, NULL, NULL);
	}
	out->start[pd->n_sites] = total;
	out->pixel = malloc((total ? total : 1) * sizeof *out->pixel);
	out->fraction = malloc((total ? total : 1) * sizeof *out->fraction);
	out->uncovered = malloc(out->n_pixels * sizeof *out->uncovered);
	if (!out->pixel || !out->fraction || !out->uncovered) {
		coverage_free(out);
		return -ENOMEM;
	}
	for (size_t p = 0; p < out->n_pixels; p++)
		out->uncovered[p] = 1;
	for (size_t c = 0; c < pd->n_sites; c++) {
		sweep_cell(pd, c, r, out->pixel + out->start[c], out->fraction + out->start[c]);
		for (size_t k = out->start[c]; k < out->start[c + 1]; k++)
			out->uncovered[out->pixel[k]] -= out->fraction[k];
	}
	for (size_t p = 0; p < out->n_pixels; p++)
		out->uncovered[p] = MAX(out->uncovered[p], 0.0f);
	return 0;
}

void coverage_cell_mean(const coverage_t *c, const power_diagram_t *pd, const raster_t *r, const float *v, double *out)
{
	for (size_t i = 0; i < c->n_cells; i++) {
		double s = 0, w = 0;
		for (size_t k = c->start[i]; k < c->start[i + 1]; k++) {
			s += (double)c->fraction[k] * v[c->pixel[k]];
			w += c->fraction[k];
		}
		if (w > 0) {
			out[i] = s / w;
		} else { /* hidden or degenerate: what lies under its centroid */
			raster_t view = *r;
			view.v = (float *)v;
			out[i] = raster_sample(&view, pd->cx[i], pd->cy[i]);
		}
	}
}

void coverage_predict(const coverage_t *c, const double *a, double background, float *P)
{
	for (size_t p = 0; p < c->n_pixels; p++)
		P[p] = (float)(c->uncovered[p] * background);
	for (size_t i = 0; i < c->n_cells; i++)
		for (size_t k = c->start[i]; k < c->start[i + 1]; k++)
			P[c->pixel[k]] += (float)(c->fraction[k] * a[i]);
}

void coverage_adjoint(const coverage_t *c, const float *r, double *g)
{
	for (size_t i = 0; i < c->n_cells; i++) {
		double s = 0;
		for (size_t k = c->start[i]; k < c->start[i + 1]; k++)
			s += (double)c->fraction[k] * r[c->pixel[k]];
		g[i] = s;
	}
}
