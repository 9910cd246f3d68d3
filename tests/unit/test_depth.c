/*
 * test_depth.c — depth from albedo (inversion, area correction, clamping),
 * the coverage matrix, and the fit against the paper's cell means.
 *
 * The cells are built by hand: rectangles of uneven widths on a grid, with
 * boundaries that fall inside pixels, so coverage has real fractions.
 */
#include "common/macro.h"
#include "planner/image/blur.h"
#include "planner/place/coverage.h"
#include "planner/depth/depth.h"
#include "planner/depth/metrics.h"
#include "tests/harness.h"

#include <math.h>
#include <stdlib.h>

static material_t wood_like(void)
{
	static const char text[] = "name = w\ncell_area = 1\npit_diameter = 0.8\nmax_depth = 2\nplunge_feed = 100\n"
				   "spindle_rpm = 1\nsample = 0 0.5\nsample = 0.5 0.36\nsample = 1 0.3\nsample = 2 0.25\n";
	material_t m;
	char err[256];
	if (material_parse(&m, text, strlen(text), "w", err, sizeof err) < 0)
		abort();
	return m;
}

/* nx x ny rectangular cells over [0, W] x [0, H]; column and row edges are
 * jittered so cells differ in size and cut through pixels. */
static void grid_cells(power_diagram_t *pd, size_t nx, size_t ny, double W, double H, double jitter)
{
	double xs[nx + 1], ys[ny + 1];
	for (size_t i = 0; i <= nx; i++)
		xs[i] = W * (double)i / (double)nx + (i > 0 && i < nx ? jitter * sin(7.1 * (double)i) * W / (double)nx : 0);
	for (size_t j = 0; j <= ny; j++)
		ys[j] = H * (double)j / (double)ny + (j > 0 && j < ny ? jitter * cos(5.3 * (double)j) * H / (double)ny : 0);
	size_t n = nx * ny;
	memset(pd, 0, sizeof *pd); /* no adjacency: power_diagram_free() frees NULL for it */
	pd->n_sites = n;
	pd->cell_start = malloc((n + 1) * sizeof *pd->cell_start);
	pd->vx = malloc(4 * n * sizeof *pd->vx);
	pd->vy = malloc(4 * n * sizeof *pd->vy);
	pd->area = malloc(n * sizeof *pd->area);
	pd->cx = malloc(n * sizeof *pd->cx);
	pd->cy = malloc(n * sizeof *pd->cy);
	for (size_t j = 0; j < ny; j++)
		for (size_t i = 0; i < nx; i++) {
			size_t c = j * nx + i, k = 4 * c;
			pd->cell_start[c] = k;
			double x0 = xs[i], x1 = xs[i + 1], y0 = ys[j], y1 = ys[j + 1];
			double vx[4] = { x0, x1, x1, x0 }, vy[4] = { y0, y0, y1, y1 }; /* counter-clockwise */
			memcpy(pd->vx + k, vx, sizeof vx);
			memcpy(pd->vy + k, vy, sizeof vy);
			pd->area[c] = (x1 - x0) * (y1 - y0);
			pd->cx[c] = (x0 + x1) / 2;
			pd->cy[c] = (y0 + y1) / 2;
		}
	pd->cell_start[n] = 4 * n;
}

static void plate_raster(raster_t *r, size_t w, size_t h, double W, double H)
{
	raster_alloc(r, w, h);
	r->x0 = 0;
	r->y1 = H;
	r->sx = W / (double)w;
	r->sy = H / (double)h;
}

TEST(depth_inversion_round_trips_for_any_cell_area)
{
	material_t m = wood_like();
	depth_cell_model_t dm = { &m, 0.8 };
	const double areas[] = { 1.0, 0.8, 1.3 };
	for (size_t k = 0; k < ARRAY_SIZE(areas); k++)
		for (int i = 0; i <= 200; i++) {
			double d = 2.0 * i / 200, a = depth_albedo_of(&dm, areas[k], d);
			bool clamped;
			EXPECT_NEAR(depth_for_albedo(&dm, areas[k], a, &clamped), d, 1e-9);
			EXPECT(!clamped);
		}
}

TEST(area_correction_scales_darkening_with_pit_over_cell_area)
{
	material_t m = wood_like();
	depth_cell_model_t dm = { &m, 0.8 };
	/* a cell twice the calibration's shows half the darkening */
	for (double d = 0; d <= 2; d += 0.25)
		EXPECT_NEAR(0.5 - depth_albedo_of(&dm, 2.0, d), (0.5 - material_albedo_at(&m, d)) / 2, 1e-12);
	/* a pit of 1.6x the diameter has 2.56x the cross-section */
	depth_cell_model_t big = { &m, 0.8 * 1.6 };
	EXPECT_NEAR(0.5 - depth_albedo_of(&big, 2.56, 1.0), 0.5 - material_albedo_at(&m, 1.0), 1e-12);
	double lo, hi;
	depth_albedo_range(&dm, 2.0, &lo, &hi);
	EXPECT_NEAR(hi, 0.5, 0);
	EXPECT_NEAR(lo, 0.5 - 0.25 / 2, 1e-12);
	/* out of reach: clamped, never deeper than max_depth */
	bool clamped;
	EXPECT_NEAR(depth_for_albedo(&dm, 2.0, 0.2, &clamped), 2.0, 0);
	EXPECT(clamped);
	EXPECT_NEAR(depth_for_albedo(&dm, 2.0, 0.55, &clamped), 0.0, 0);
	EXPECT(clamped);
}

TEST(coverage_tiles_every_pixel_and_gives_exact_cell_areas)
{
	power_diagram_t pd;
	raster_t r;
	grid_cells(&pd, 7, 5, 10, 8, 0.3);
	plate_raster(&r, 33, 27, 10, 8);
	coverage_t cov;
	ASSERT_OK(coverage_build(&pd, &r, &cov));
	double *sum = calloc(cov.n_pixels, sizeof *sum);
	for (size_t c = 0; c < pd.n_sites; c++) {
		double area = 0;
		for (size_t k = cov.start[c]; k < cov.start[c + 1]; k++) {
			area += cov.fraction[k] * r.sx * r.sy;
			sum[cov.pixel[k]] += cov.fraction[k];
		}
		EXPECT_NEAR(area, pd.area[c], 1e-5);
	}
	for (size_t p = 0; p < cov.n_pixels; p++) {
		EXPECT_NEAR(sum[p], 1.0, 1e-5);
		EXPECT_NEAR(cov.uncovered[p], 0.0, 1e-5);
	}
	/* the cell mean of a pixel field is its integral over the cell / area:
	 * compare with a 200 x 200 midpoint rule inside each cell */
	for (size_t p = 0; p < cov.n_pixels; p++)
		r.v[p] = (float)(0.5 + 0.5 * sin(1.7 * (double)p * (double)p));
	double *a = malloc(pd.n_sites * sizeof *a), *mean = malloc(pd.n_sites * sizeof *mean);
	depth_cell_mean(&cov, &pd, &r, mean);
	for (size_t c = 0; c < pd.n_sites; c++) {
		const double *vx = pd.vx + 4 * c, *vy = pd.vy + 4 * c;
		double s = 0;
		for (int u = 0; u < 200; u++)
			for (int v = 0; v < 200; v++) {
				double x = vx[0] + (vx[1] - vx[0]) * (u + 0.5) / 200, y = vy[0] + (vy[2] - vy[0]) * (v + 0.5) / 200;
				size_t i = (size_t)(x / r.sx), j = (size_t)((r.y1 - y) / r.sy);
				s += raster_at(&r, i, j);
			}
		EXPECT_NEAR(mean[c], s / 40000, 3e-3);
	}
	/* predicting constant albedos and taking cell means gives them back where
	 * a cell owns whole pixels only; in general it mixes neighbours, but the
	 * prediction integrates to sum_i a_i A_i exactly */
	for (size_t c = 0; c < pd.n_sites; c++)
		a[c] = 0.25 + 0.01 * (double)c;
	coverage_predict(&cov, a, 0.5, r.v);
	double integral = 0, expected = 0;
	for (size_t p = 0; p < cov.n_pixels; p++)
		integral += r.v[p] * r.sx * r.sy;
	for (size_t c = 0; c < pd.n_sites; c++)
		expected += a[c] * pd.area[c];
	EXPECT_NEAR(integral, expected, 1e-3);
	free(sum);
	free(a);
	free(mean);
	coverage_free(&cov);
	raster_free(&r);
	power_diagram_free(&pd);
}

TEST(blur_adjoint_is_the_transpose)
{
	raster_t g;
	plate_raster(&g, 40, 30, 8, 6);
	size_t n = 40 * 30;
	float *x = malloc(n * sizeof *x), *y = malloc(n * sizeof *y), *gx = malloc(n * sizeof *gx), *gty = malloc(n * sizeof *gty);
	for (size_t i = 0; i < n; i++) {
		x[i] = (float)sin(0.37 * (double)i);
		y[i] = (float)cos(0.11 * (double)i * (double)i);
	}
	ASSERT_OK(blur_gaussian(&g, x, gx, 0.7));
	ASSERT_OK(blur_adjoint(&g, y, gty, 0.7));
	double a = 0, b = 0;
	for (size_t i = 0; i < n; i++) {
		a += (double)gx[i] * y[i];
		b += (double)x[i] * gty[i];
	}
	EXPECT_NEAR(a, b, 1e-3);
	/* a flat field stays flat up to the border (normalised, not zero-padded) */
	for (size_t i = 0; i < n; i++)
		x[i] = 0.4f;
	ASSERT_OK(blur_gaussian(&g, x, gx, 1.5));
	for (size_t i = 0; i < n; i++)
		EXPECT_NEAR(gx[i], 0.4, 1e-5);
	free(x);
	free(y);
	free(gx);
	free(gty);
	raster_free(&g);
}

static double eye_rmse(const coverage_t *cov, const raster_t *t, const double *a, double bg, double sigma)
{
	size_t n = cov->n_pixels;
	float *P = malloc(n * sizeof *P), *GT = malloc(n * sizeof *GT);
	coverage_predict(cov, a, bg, P);
	blur_gaussian(t, P, P, sigma);
	blur_gaussian(t, t->v, GT, sigma);
	double s = 0;
	for (size_t p = 0; p < n; p++)
		s += ((double)P[p] - GT[p]) * ((double)P[p] - GT[p]);
	free(P);
	free(GT);
	return sqrt(s / (double)n);
}

TEST(fit_lowers_the_eye_filtered_error_and_stays_in_range)
{
	const size_t nx = 30, ny = 30;
	const double W = 30, H = 30, pitch = 1.0;
	power_diagram_t pd;
	raster_t t;
	grid_cells(&pd, nx, ny, W, H, 0.25);
	plate_raster(&t, 240, 240, W, H);
	/* fine stripes, a disc edge and a ramp: detail at and below the pitch */
	for (size_t j = 0; j < t.height; j++)
		for (size_t i = 0; i < t.width; i++) {
			double x, y;
			raster_pixel_centre(&t, i, j, &x, &y);
			double v = 0.32 + 0.05 * sin(2 * M_PI * x / 2.7) + 0.03 * x / W;
			if (hypot(x - 18, y - 12) < 6.3)
				v += 0.08;
			t.v[j * t.width + i] = (float)CLAMP(v, 0.25, 0.5);
		}
	coverage_t cov;
	ASSERT_OK(coverage_build(&pd, &t, &cov));
	size_t n = pd.n_sites;
	double *mean = malloc(n * sizeof *mean), *fit = malloc(n * sizeof *fit);
	double *lo = malloc(n * sizeof *lo), *hi = malloc(n * sizeof *hi);
	depth_cell_mean(&cov, &pd, &t, mean);
	for (size_t i = 0; i < n; i++) {
		lo[i] = 0.25;
		hi[i] = 0.5;
		fit[i] = mean[i];
	}
	depth_fit_options_t opt = { .view_sigma_mm = 0.5 * pitch };
	depth_fit_report_t rep;
	ASSERT_OK(depth_fit(&cov, &t, 0.5, lo, hi, &opt, fit, &rep));
	double e_mean = eye_rmse(&cov, &t, mean, 0.5, 0.5 * pitch), e_fit = eye_rmse(&cov, &t, fit, 0.5, 0.5 * pitch);
	EXPECT_MSG(e_fit <= 0.6 * e_mean, "fit %.5f vs cell-mean %.5f after %d iterations", e_fit, e_mean, rep.iterations);
	EXPECT_NEAR(rep.end_error, e_fit, 1e-6);
	EXPECT_NEAR(rep.start_error, e_mean, 1e-6);
	for (size_t i = 0; i < n; i++)
		EXPECT(fit[i] >= lo[i] && fit[i] <= hi[i]);

	/* with tight bounds the fit presses against them and never leaves them */
	for (size_t i = 0; i < n; i++) {
		lo[i] = 0.33;
		hi[i] = 0.36;
		fit[i] = mean[i];
	}
	ASSERT_OK(depth_fit(&cov, &t, 0.5, lo, hi, &opt, fit, &rep));
	size_t at_bound = 0;
	for (size_t i = 0; i < n; i++) {
		EXPECT(fit[i] >= 0.33 && fit[i] <= 0.36);
		at_bound += fit[i] == 0.33 || fit[i] == 0.36;
	}
	EXPECT(at_bound > 0);
	free(mean);
	free(fit);
	free(lo);
	free(hi);
	coverage_free(&cov);
	raster_free(&t);
	power_diagram_free(&pd);
}

/* Where the error is, and whether it repeats: a residual that is a
 * lattice's (a cosine grating at one cycle a pitch) stands out of its
 * spectrum, noise does not; an error only along the edge shows in the
 * border figure and not in the interior one. */
TEST(metrics_regions_tell_a_pattern_from_noise_and_the_border_from_the_interior)
{
	const size_t w = 240, h = 200;
	const double px = 0.1, pitch = 1.0;
	raster_t target = { 0 }, E = { 0 };
	ASSERT_OK(raster_alloc(&target, w, h));
	ASSERT_OK(raster_alloc(&E, w, h));
	target.sx = target.sy = E.sx = E.sy = px;
	target.y1 = E.y1 = (double)h * px;
	_cleanup_free_ float *pred = malloc(w * h * sizeof *pred);
	ASSERT(pred);
	uint64_t s = 11;
	for (int kind = 0; kind < 3; kind++) {
		for (size_t j = 0; j < h; j++)
			for (size_t i = 0; i < w; i++) {
				const size_t k = j * w + i;
				const double x = ((double)i + 0.5) * px, y = ((double)j + 0.5) * px;
				target.v[k] = 0.4f;
				E.v[k] = 0;
				s = s * 6364136223846793005ULL + 1442695040888963407ULL;
				const double noise = (double)(s >> 11) * 0x1.0p-53 - 0.5;
				const bool edge = x < 1 || y < 1 || x > (double)w * px - 1 || y > (double)h * px - 1;
				const double d = kind == 0 ? 0.01 * cos(2 * M_PI * (x + 0.3 * y) / pitch) :
						 kind == 1 ? 0.01 * noise : edge ? 0.01 : 0;
				pred[k] = (float)(0.4 + d);
			}
		metrics_t m = { 0 };
		ASSERT_OK(metrics_images(&target, pred, pitch, 0.1, &m));
		ASSERT_OK(metrics_pattern_visibility(&target, pred, &E, 0, pitch, &m));
		if (kind == 0)
			EXPECT_MSG(m.pattern_visibility > 100, "grating: %g", m.pattern_visibility);
		else if (kind == 1)
			EXPECT_MSG(m.pattern_visibility < 30, "noise: %g", m.pattern_visibility);
		else {
			EXPECT_MSG(m.rmse_eye_border > 0.002, "border %g", m.rmse_eye_border);
			EXPECT_MSG(m.rmse_eye_interior < 1e-4, "interior %g", m.rmse_eye_interior);
		}
	}
	raster_free(&target);
	raster_free(&E);
}
