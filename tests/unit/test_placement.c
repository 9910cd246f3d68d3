/*
 * test_placement.c — pit placement (planner/placement.h): equal areas by
 * Newton, pits leaving a synthetic edge as λ grows, the spacing invariant
 * over random configurations, the "too many pits" error, the hex grid,
 * determinism, and the Newton Jacobian against finite differences.
 *
 * The error map is built here: a vertical step edge in a binary image, E
 * computed by eq. 3–4 (the standard deviation of the image over a disc).
 */
#include "planner/place/pattern.h"
#include "planner/place/placement.h"
#include "planner/place/placement_internal.h"
#include "common/macro.h"
#include "tests/harness.h"

#include <stdint.h>
#include <stdlib.h>

enum { PLATE_W = 40, PLATE_H = 30 };
static const double EDGE_X = 20.3, PX = 0.25, E_RADIUS = 1.0;

/* E of a binary image 0 | 1 split at x = EDGE_X: over the pixels of a disc
 * of radius E_RADIUS, with p the bright fraction, the std-dev is
 * sqrt(p (1 - p)). */
static void step_edge_error_map(raster_t *e)
{
	const size_t w = (size_t)(PLATE_W / PX), h = (size_t)(PLATE_H / PX);
	raster_alloc(e, w, h);
	e->x0 = 0;
	e->y1 = PLATE_H;
	e->sx = e->sy = PX;
	const int r = (int)(E_RADIUS / PX);
	for (size_t i = 0; i < w; i++) {
		double n = 0, bright = 0;
		for (int dj = -r; dj <= r; dj++)
			for (int di = -r; di <= r; di++) {
				if (di * di + dj * dj > r * r)
					continue;
				double cx = ((double)i + di + 0.5) * PX;
				n++;
				bright += cx >= EDGE_X;
			}
		double p = bright / n, sd = sqrt(p * (1 - p));
		for (size_t j = 0; j < h; j++)
			e->v[j * w + i] = (float)sd;
	}
}

static void base_params(place_params_t *p, size_t n)
{
	place_params_init(p);
	p->width = PLATE_W;
	p->height = PLATE_H;
	p->margin = 1;
	p->diameter = 0.8;
	p->wall = 0.2;
	p->n_pits = n;
}

/* The invariant, checked here independently of the planner's own check. */
static void expect_manufacturable(const place_params_t *p, const place_result_t *r)
{
	const double lo = p->margin + p->diameter / 2, s = p->diameter + p->wall;
	size_t outside = 0, close = 0;
	for (size_t i = 0; i < r->n; i++) {
		outside += r->x[i] < lo - 1e-9 || r->x[i] > p->width - lo + 1e-9 || r->y[i] < lo - 1e-9 ||
			   r->y[i] > p->height - lo + 1e-9;
		for (size_t j = i + 1; j < r->n; j++)
			close += hypot(r->x[i] - r->x[j], r->y[i] - r->y[j]) < s - 1e-9;
	}
	EXPECT_INT_EQ(outside, 0);
	EXPECT_INT_EQ(close, 0);
}

static double mean_error_at_pits(const raster_t *e, const place_result_t *r)
{
	double s = 0;
	for (size_t i = 0; i < r->n; i++)
		s += raster_sample(e, r->x[i], r->y[i]);
	return s / (double)r->n;
}

TEST(placement_method_names)
{
	place_method_t m;
	EXPECT_OK(place_method_from_name("hex", &m));
	EXPECT_INT_EQ(m, PLACE_HEX);
	EXPECT_OK(place_method_from_name("paper", &m));
	EXPECT_INT_EQ(m, PLACE_PAPER);
	EXPECT_OK(place_method_from_name("ccpd", &m));
	EXPECT_INT_EQ(m, PLACE_CCPD);
	EXPECT_INT_EQ(place_method_from_name("voronoi", &m), -EINVAL);
	EXPECT_STR_EQ(place_method_name(PLACE_PAPER), "paper");
}

TEST(placement_equal_areas_for_every_lambda_and_pits_leave_the_edge)
{
	_cleanup_raster_ raster_t e;
	step_edge_error_map(&e);
	static const double lambdas[] = { 0, 1, 4, 16 };
	double mean_e[4];
	for (size_t k = 0; k < 4; k++) {
		place_params_t p;
		base_params(&p, 600);
		p.lambda = lambdas[k];
		p.error_map = &e;
		_cleanup_place_result_ place_result_t r;
		char err[256] = "";
		int rc = place_pits(&p, &r, err, sizeof err);
		EXPECT_MSG(rc == 0, "lambda %g: %s", lambdas[k], err);
		ASSERT(rc == 0);
		EXPECT_INT_EQ(r.n, 600);
		EXPECT_LE(r.capacity_error, 1e-6);
		/* the areas really are the diagram's and tile the domain */
		double sum = 0;
		for (size_t i = 0; i < r.n; i++) {
			EXPECT_NEAR(r.area[i], r.cells.area[i], 0);
			sum += r.area[i];
		}
		EXPECT_NEAR(sum, 38.0 * 28.0, 1e-9 * 38 * 28);
		EXPECT_INT_EQ(r.cells.n_hidden, 0);
		expect_manufacturable(&p, &r);
		mean_e[k] = mean_error_at_pits(&e, &r);
	}
	/* pits move off the edge as λ grows */
	EXPECT_LE(mean_e[2], mean_e[0] * 0.95);
	EXPECT_LE(mean_e[3], mean_e[2] * 0.95);
	EXPECT_LE(mean_e[1], mean_e[0]);
}

/* One pit owns the whole domain, so one Lloyd step puts it at the domain's
 * exp(-λE)-weighted centroid, which for E = 0.5 on the left half and 0 on
 * the right is known in closed form. One sample per fan triangle (the
 * paper's rule) misses it by far more than the tolerance. */
TEST(placement_ccpd_centroid_integrates_the_density)
{
	_cleanup_raster_ raster_t e;
	ASSERT_OK(raster_alloc(&e, 200, 200));
	e.x0 = 0;
	e.y1 = 10;
	e.sx = e.sy = 0.05;
	for (size_t j = 0; j < 200; j++)
		for (size_t i = 0; i < 200; i++)
			e.v[j * 200 + i] = i < 100 ? 0.5f : 0.0f;
	place_params_t p;
	base_params(&p, 1);
	p.width = p.height = 10;
	p.margin = 0;
	p.diameter = 0.1;
	p.lambda = 2;
	p.error_map = &e;
	p.iterations = 1;
	_cleanup_place_result_ place_result_t r;
	char err[256] = "";
	ASSERT_OK(place_pits(&p, &r, err, sizeof err));
	const double left = exp(-1.0) * 50, right = 50;
	const double expect = (left * 2.5 + right * 7.5) / (left + right);
	EXPECT_NEAR(r.x[0], expect, 0.01);
	EXPECT_NEAR(r.y[0], 5, 0.01);
	EXPECT(r.min_spacing_norm == 0); /* finite, for the metrics JSON: no pair to measure */
}

/* A Laplacian with the wrong factor (l/d instead of l/2d) fails here. */
TEST(placement_newton_jacobian_matches_finite_differences)
{
	enum { N = 60 };
	double x[N], y[N], w[N];
	uint64_t s = 5;
	for (size_t i = 0; i < N; i++) {
		s = s * 6364136223846793005ULL + 1442695040888963407ULL;
		double u = (double)(s >> 11) * 0x1.0p-53;
		s = s * 6364136223846793005ULL + 1442695040888963407ULL;
		double v = (double)(s >> 11) * 0x1.0p-53;
		x[i] = 0.5 + (double)(i % 10) + 0.3 * (u - 0.5);
		y[i] = 0.5 + (double)(i / 10) + 0.3 * (v - 0.5);
		w[i] = 0.05 * (u - v);
	}
	const double x0 = 0, y0 = 0, x1 = 10, y1 = 6, h = 1e-6;
	power_diagram_t pd;
	ASSERT_OK(power_diagram_build(x, y, w, N, x0, y0, x1, y1, &pd));
	ASSERT(pd.n_hidden == 0);
	size_t *start, *col;
	double *val;
	ASSERT_OK(capacity_jacobian(&pd, x, y, &start, &col, &val));
	double worst = 0, largest = 0;
	for (size_t j = 0; j < N; j += 7) {
		power_diagram_t up, down;
		w[j] += h;
		ASSERT_OK(power_diagram_build(x, y, w, N, x0, y0, x1, y1, &up));
		w[j] -= 2 * h;
		ASSERT_OK(power_diagram_build(x, y, w, N, x0, y0, x1, y1, &down));
		w[j] += h;
		for (size_t i = 0; i < N; i++) {
			double fd = (up.area[i] - down.area[i]) / (2 * h), analytic = 0;
			for (size_t k = start[i]; k < start[i + 1]; k++)
				if (col[k] == j)
					analytic += val[k];
			worst = MAX(worst, fabs(fd - analytic));
			largest = MAX(largest, fabs(analytic));
		}
		power_diagram_free(&up);
		power_diagram_free(&down);
	}
	EXPECT_LE(worst, 1e-6 * largest);
	EXPECT(largest > 0.1);
	free(start);
	free(col);
	free(val);

	/* and the Newton direction it gives converges quadratically: three
	 * full steps from 20 % off reach 1e-6 (with a Jacobian off by a factor
	 * of two each step would only halve the error) */
	const double area = (x1 - x0) * (y1 - y0), before = capacity_error(&pd, area);
	EXPECT(before > 0.1);
	for (int step = 0; step < 3; step++) {
		double delta[N];
		ASSERT_OK(capacity_newton_direction(&pd, x, y, area, 0, delta));
		for (size_t i = 0; i < N; i++)
			w[i] += delta[i];
		power_diagram_free(&pd);
		ASSERT_OK(power_diagram_build(x, y, w, N, x0, y0, x1, y1, &pd));
	}
	EXPECT_LE(capacity_error(&pd, area), 1e-6);
	power_diagram_free(&pd);
}

TEST(placement_spacing_invariant_over_random_configurations)
{
	_cleanup_raster_ raster_t e;
	step_edge_error_map(&e);
	static const double lambdas[] = { 0, 4, 16, 64 };
	size_t repaired_runs = 0, full_runs = 0;
	uint64_t s = 99;
	for (int c = 0; c < 100; c++) {
		s = s * 6364136223846793005ULL + 1442695040888963407ULL;
		double u = (double)(s >> 11) * 0x1.0p-53;
		place_params_t p;
		base_params(&p, 0);
		p.width = 16 + 4 * u;
		p.height = 12;
		p.method = c % 3 == 0 ? PLACE_PAPER : PLACE_CCPD;
		p.lambda = lambdas[c % 4];
		p.error_map = &e;
		p.iterations = 12;
		p.seed = (uint64_t)c;
		const size_t fit = place_hex_capacity(1.4, 1.4, p.width - 1.4, p.height - 1.4, 1.0);
		p.n_pits = (size_t)((0.3 + 0.69 * u) * (double)fit);
		_cleanup_place_result_ place_result_t r;
		char err[256] = "";
		int rc = place_pits(&p, &r, err, sizeof err);
		EXPECT_MSG(rc == 0, "configuration %d (%zu pits): %s", c, p.n_pits, err);
		if (rc < 0)
			continue;
		EXPECT_INT_EQ(r.n + r.dropped, p.n_pits);
		expect_manufacturable(&p, &r);
		repaired_runs += r.repaired > 0 || r.dropped > 0;
		full_runs += r.dropped == 0;
	}
	EXPECT_MSG(repaired_runs > 0, "no configuration needed repair: the test exercises nothing");
	EXPECT_MSG(full_runs > 50, "only %zu of 100 placements kept every pit", full_runs);

	/* the repair itself, on crowds that cannot all stay */
	for (int c = 0; c < 20; c++) {
		enum { N = 200 };
		double x[N], y[N];
		for (size_t i = 0; i < N; i++) {
			s = s * 6364136223846793005ULL + 1442695040888963407ULL;
			x[i] = 5 + (c % 2 ? 3.0 : 30.0) * (double)(s >> 40) * 0x1.0p-24;
			s = s * 6364136223846793005ULL + 1442695040888963407ULL;
			y[i] = 5 + 3.0 * (double)(s >> 40) * 0x1.0p-24;
		}
		x[1] = x[0], y[1] = y[0]; /* and a coincident pair */
		size_t n = N, moved = 0, removed = 0;
		ASSERT_OK(place_enforce_spacing(x, y, NULL, &n, 2, 2, 18, 18, 1.0, &moved, &removed));
		EXPECT_INT_EQ(n + removed, N);
		EXPECT(moved > 0);
		EXPECT(place_min_distance(x, y, n) >= 1.0 - 1e-9);
		for (size_t i = 0; i < n; i++)
			EXPECT(x[i] >= 2 && x[i] <= 18 && y[i] >= 2 && y[i] <= 18);
	}
}

TEST(placement_too_many_pits_names_the_largest_count)
{
	place_params_t p;
	base_params(&p, 0);
	const size_t fit = place_hex_capacity(1.4, 1.4, PLATE_W - 1.4, PLATE_H - 1.4, 1.0);
	p.n_pits = fit + 1;
	_cleanup_place_result_ place_result_t r;
	char err[512] = "", expect[32];
	EXPECT_INT_EQ(place_pits(&p, &r, err, sizeof err), -ENOSPC);
	snprintf(expect, sizeof expect, "at most %zu pits", fit);
	EXPECT_MSG(strstr(err, expect), "error \"%s\" does not say \"%s\"", err, expect);
	/* and that count does fit */
	p.n_pits = fit;
	p.method = PLACE_HEX;
	EXPECT_OK(place_pits(&p, &r, err, sizeof err));
	EXPECT_INT_EQ(r.n, fit);
	expect_manufacturable(&p, &r);
}

TEST(placement_hex_grid_has_the_pitch)
{
	place_params_t p;
	base_params(&p, 0);
	p.method = PLACE_HEX;
	p.pitch = 1.5;
	_cleanup_place_result_ place_result_t r;
	char err[256] = "";
	ASSERT_OK(place_pits(&p, &r, err, sizeof err));
	ASSERT(r.n > 300);
	/* every pit's nearest neighbour is exactly one pitch away */
	for (size_t i = 0; i < r.n; i++) {
		double nearest = INFINITY;
		for (size_t j = 0; j < r.n; j++)
			if (j != i)
				nearest = MIN(nearest, hypot(r.x[i] - r.x[j], r.y[i] - r.y[j]));
		EXPECT_NEAR(nearest, 1.5, 1e-9);
	}
	EXPECT_NEAR(r.min_spacing_norm * place_hex_spacing(r.n, 38.0 * 28.0), 1.5, 1e-9);
	EXPECT_INT_EQ(r.repaired, 0);
	/* a pitch below diameter + wall is refused by name */
	place_result_free(&r);
	p.pitch = 0.9;
	EXPECT_INT_EQ(place_pits(&p, &r, err, sizeof err), -EINVAL);
	EXPECT(strstr(err, "pitch"));
}

TEST(placement_is_deterministic_for_a_seed)
{
	_cleanup_raster_ raster_t e;
	step_edge_error_map(&e);
	place_result_t r[3];
	for (int k = 0; k < 3; k++) {
		place_params_t p;
		base_params(&p, 500);
		p.lambda = 4;
		p.error_map = &e;
		p.iterations = 15;
		p.threads = k == 0 ? 1 : 2;
		p.seed = k == 2 ? 43 : 42;
		char err[256];
		ASSERT_OK(place_pits(&p, &r[k], err, sizeof err));
	}
	ASSERT(r[0].n == r[1].n && r[0].n == r[2].n);
	EXPECT(memcmp(r[0].x, r[1].x, r[0].n * sizeof(double)) == 0);
	EXPECT(memcmp(r[0].y, r[1].y, r[0].n * sizeof(double)) == 0);
	EXPECT(memcmp(r[0].w, r[1].w, r[0].n * sizeof(double)) == 0);
	EXPECT(memcmp(r[0].x, r[2].x, r[0].n * sizeof(double)) != 0);
	for (int k = 0; k < 3; k++)
		place_result_free(&r[k]);
}

TEST(placement_rejects_bad_parameters_by_name)
{
	static const struct { double width, margin, diameter, lambda; size_t n; const char *needle; } cases[] = {
		{ -1, 1, 0.8, 0, 10, "plate size" },
		{ 40, 20, 0.8, 0, 10, "margin" },
		{ 40, 1, 0, 0, 10, "diameter" },
		{ 40, 1, 0.8, NAN, 10, "lambda" },
		{ 40, 1, 0.8, 0, 0, "pitch" },
	};
	for (size_t i = 0; i < ARRAY_SIZE(cases); i++) {
		place_params_t p;
		base_params(&p, cases[i].n);
		p.width = cases[i].width;
		p.margin = cases[i].margin;
		p.diameter = cases[i].diameter;
		p.lambda = cases[i].lambda;
		place_result_t r;
		char err[256] = "";
		EXPECT_INT_EQ(place_pits(&p, &r, err, sizeof err), -EINVAL);
		EXPECT_MSG(strstr(err, cases[i].needle), "case %zu: \"%s\" does not name \"%s\"", i, err,
			   cases[i].needle);
	}
	place_params_t q;
	base_params(&q, 100);
	q.iterations = 1000000;
	place_result_t rq;
	char eq[256] = "";
	EXPECT_INT_EQ(place_pits(&q, &rq, eq, sizeof eq), -EINVAL);
	EXPECT(strstr(eq, "iterations"));
	/* an error map with a hole in it */
	_cleanup_raster_ raster_t e;
	step_edge_error_map(&e);
	e.v[1234] = NAN;
	place_params_t p;
	base_params(&p, 100);
	p.lambda = 4;
	p.error_map = &e;
	place_result_t r;
	char err[256] = "";
	EXPECT_INT_EQ(place_pits(&p, &r, err, sizeof err), -EINVAL);
	EXPECT(strstr(err, "non-finite"));
}

/* The measures themselves: a hexagonal lattice is all order (ψ6 1, a Bragg
 * peak of the order of the pit count), dart throwing has none. */
TEST(placement_pattern_measures_tell_a_lattice_from_noise)
{
	enum { SIDE = 50 };
	const double h = 1.0, v = h * sqrt(3.0) / 2;
	const size_t cols = SIDE, rows = (size_t)(SIDE / v);
	_cleanup_free_ double *x = malloc(cols * rows * sizeof *x), *y = malloc(cols * rows * sizeof *y);
	ASSERT(x && y);
	size_t n = 0;
	for (size_t r = 0; r < rows; r++)
		for (size_t c = 0; c < cols; c++, n++) {
			x[n] = 0.25 + (double)c * h + (r % 2 ? h / 2 : 0);
			y[n] = 0.5 + (double)r * v;
		}
	pattern_order_t o;
	ASSERT_OK(pattern_bond_order(x, y, n, 0, 0, SIDE, SIDE, 3, &o));
	EXPECT_NEAR(o.local, 1, 1e-9);
	EXPECT_NEAR(o.global, 1, 1e-9);
	EXPECT_NEAR(o.nn_interior, h, 1e-9);
	pattern_spectrum_t sp;
	ASSERT_OK(pattern_spectrum(x, y, n, 0, 0, SIDE, SIDE, 40, 0.05, &sp));
	EXPECT_MSG(sp.peak > 200, "lattice peak %g", sp.peak);
	EXPECT_NEAR(sp.peak_f, 2 / sqrt(3.0), 0.06);
	/* uniform random points: no order, a flat spectrum near 1 */
	uint64_t s = 7;
	for (size_t i = 0; i < n; i++) {
		s = s * 6364136223846793005ULL + 1442695040888963407ULL;
		x[i] = SIDE * (double)(s >> 11) * 0x1.0p-53;
		s = s * 6364136223846793005ULL + 1442695040888963407ULL;
		y[i] = SIDE * (double)(s >> 11) * 0x1.0p-53;
	}
	ASSERT_OK(pattern_bond_order(x, y, n, 0, 0, SIDE, SIDE, 3, &o));
	EXPECT_MSG(o.local < 0.5 && o.global < 0.05, "random: ψ6 local %g global %g", o.local, o.global);
	ASSERT_OK(pattern_spectrum(x, y, n, 0, 0, SIDE, SIDE, 40, 0.05, &sp));
	EXPECT_MSG(sp.peak < 40, "random peak %g", sp.peak);
	EXPECT_NEAR(sp.power[30], 1, 0.3);
}

/* ccpd is irregular as the paper means it: no lattice inside (ψ6), no
 * lattice peak in the spectrum, blue noise (low power at low frequency),
 * a border band spaced like the interior; and it keeps equal areas and
 * δ_X, at λ = 0 and with an image. Started from a jittered hex grid it
 * relaxed into the lattice (ψ6 local 0.99, global 0.99). */
TEST(placement_ccpd_is_irregular_everywhere)
{
	_cleanup_raster_ raster_t e;
	step_edge_error_map(&e);
	for (int weighted = 0; weighted < 2; weighted++) {
		place_params_t p;
		base_params(&p, 900);
		p.seed = 3;
		if (weighted) {
			p.lambda = 4 / 0.2; /* E here is up to 0.5, its mean ≈ 0.2 */
			p.error_map = &e;
		}
		_cleanup_place_result_ place_result_t r;
		char err[256];
		ASSERT_OK(place_pits(&p, &r, err, sizeof err));
		EXPECT_LE(r.capacity_error, 1e-6);
		EXPECT_MSG(r.min_spacing_norm >= 0.75, "δ_X %g", r.min_spacing_norm);
		const double h = place_hex_spacing(r.n, 38.0 * 28.0);
		pattern_order_t o;
		ASSERT_OK(pattern_bond_order(r.x, r.y, r.n, 1, 1, PLATE_W - 1, PLATE_H - 1, 2 * h, &o));
		EXPECT_MSG(o.local <= 0.8 && o.global <= 0.1, "λ %g: ψ6 local %g global %g", p.lambda, o.local,
			   o.global);
		EXPECT_MSG(fabs(o.nn_border / o.nn_interior - 1) < 0.06, "λ %g: border band nearest neighbour %g, "
			   "interior %g", p.lambda, o.nn_border, o.nn_interior);
		pattern_spectrum_t sp;
		ASSERT_OK(pattern_spectrum(r.x, r.y, r.n, 1, 1, PLATE_W - 1, PLATE_H - 1, 40, 0.05, &sp));
		EXPECT_MSG(sp.peak < 40, "λ %g: spectrum peak %g at %g", p.lambda, sp.peak, sp.peak_f);
		if (!weighted) /* blue noise: a quiet low-frequency band, unlike white noise's 1 */
			EXPECT_MSG(sp.power[6] < 0.3, "power at 0.3/h: %g", sp.power[6]);
		expect_manufacturable(&p, &r);
	}
}

/* δ_X stays ≥ 0.75 when diameter + wall alone would let a strong λ crowd
 * pits far closer (here to 0.6 of the hex spacing, against an edge). */
TEST(placement_ccpd_keeps_its_spread_under_a_strong_lambda)
{
	_cleanup_raster_ raster_t e;
	step_edge_error_map(&e);
	place_params_t p;
	base_params(&p, 900);
	p.diameter = 0.6;
	p.wall = 0.1;
	p.lambda = 20 / 0.2;
	p.error_map = &e;
	_cleanup_place_result_ place_result_t r;
	char err[256];
	ASSERT_OK(place_pits(&p, &r, err, sizeof err));
	EXPECT_MSG(r.min_spacing_norm >= 0.75, "δ_X %g", r.min_spacing_norm);
	EXPECT_LE(r.capacity_error, 1e-6);
	expect_manufacturable(&p, &r);
}

/* The hex baseline for a count: whole rows of one length (no partial row
 * along an edge), a count within a row of the request, equal areas. The
 * old grid laid full rows and a partial last one, whose cells were up to
 * 1.9 x the mean. */
TEST(placement_hex_for_a_count_lays_whole_rows_of_equal_cells)
{
	const size_t asked[] = { 700, 5000 };
	for (size_t c = 0; c < ARRAY_SIZE(asked); c++) {
		place_params_t p;
		base_params(&p, asked[c]);
		p.method = PLACE_HEX;
		if (asked[c] > 1000)
			p.width = p.height = 95;
		_cleanup_place_result_ place_result_t r;
		char err[256];
		ASSERT_OK(place_pits(&p, &r, err, sizeof err));
		size_t rows = 0, per_row = 0, shortest = SIZE_MAX, longest = 0;
		for (size_t i = 0; i <= r.n; i++) {
			if (i == r.n || (i > 0 && fabs(r.y[i] - r.y[i - 1]) > 1e-9)) {
				rows++;
				shortest = MIN(shortest, per_row);
				longest = MAX(longest, per_row);
				per_row = 0;
			}
			per_row++;
		}
		EXPECT_MSG(shortest == longest, "n %zu: rows of %zu to %zu pits", asked[c], shortest, longest);
		EXPECT_MSG((double)labs((long)r.n - (long)asked[c]) <= (double)longest / 2 + 1, "asked %zu, got %zu in %zu rows",
			   asked[c], r.n, rows);
		EXPECT_LE(r.capacity_error, 1e-6);
		expect_manufacturable(&p, &r);
	}
}

/* A plate packed near the hexagonal limit (diameter + wall at 0.95 of the
 * hex spacing) keeps every pit it asked for, at λ = 0 and under a strong
 * λ: there the dart-throwing start could not be relaxed, the Lloyd moves
 * kept conflicts to the end, and the repair dropped a third of the pits. */
TEST(placement_ccpd_keeps_every_pit_on_a_dense_plate)
{
	_cleanup_raster_ raster_t e;
	step_edge_error_map(&e);
	for (int weighted = 0; weighted < 2; weighted++) {
		place_params_t p;
		base_params(&p, 380);
		p.width = p.height = 20;
		p.margin = 0.5;
		if (weighted) {
			p.lambda = 20;
			p.error_map = &e;
		}
		_cleanup_place_result_ place_result_t r;
		char err[256];
		ASSERT_OK(place_pits(&p, &r, err, sizeof err));
		EXPECT_INT_EQ(r.n, 380);
		EXPECT_INT_EQ(r.dropped, 0);
		EXPECT_LE(r.capacity_error, 1e-6);
		expect_manufacturable(&p, &r);
	}
}
