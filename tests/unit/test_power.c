/*
 * test_power.c — power cells clipped to a rectangle (planner/power.h):
 * they tile it, each one is exactly the set of points nearest its site in
 * power distance, hidden sites get empty cells, and the adjacency is
 * symmetric with the shared edge's length.
 */
#include "planner/place/power.h"
#include "tests/harness.h"

#include <stdint.h>
#include <stdlib.h>

static uint64_t rng_state;
static double rnd(void)
{
	rng_state = rng_state * 6364136223846793005ULL + 1442695040888963407ULL;
	return (double)(rng_state >> 11) * 0x1.0p-53;
}

static double sum_areas(const power_diagram_t *pd)
{
	double s = 0;
	for (size_t i = 0; i < pd->n_sites; i++)
		s += pd->area[i];
	return s;
}

/* Point-in-convex-polygon for cell i (counter-clockwise), with slack. */
static bool in_cell(const power_diagram_t *pd, size_t i, double x, double y, double slack)
{
	size_t a = pd->cell_start[i], b = pd->cell_start[i + 1];
	if (b - a < 3)
		return false;
	for (size_t k = a; k < b; k++) {
		size_t k1 = k + 1 < b ? k + 1 : a;
		double ex = pd->vx[k1] - pd->vx[k], ey = pd->vy[k1] - pd->vy[k];
		double cross = ex * (y - pd->vy[k]) - ey * (x - pd->vx[k]);
		if (cross < -slack * hypot(ex, ey))
			return false;
	}
	return true;
}

static void random_sites(size_t n, double *x, double *y, double *w, double x0, double y0, double x1, double y1,
			 double wmax)
{
	for (size_t i = 0; i < n; i++) {
		x[i] = x0 + (x1 - x0) * rnd();
		y[i] = y0 + (y1 - y0) * rnd();
		w[i] = wmax * rnd();
	}
}

TEST(power_cells_tile_the_rectangle)
{
	enum { N = 2000 };
	static double x[N], y[N], w[N];
	rng_state = 7;
	for (int trial = 0; trial < 3; trial++) {
		/* trial 2 has weights far larger than the spacing: many hidden sites */
		random_sites(N, x, y, w, 3, 5, 53, 45, trial == 0 ? 0 : trial == 1 ? 0.5 : 20);
		power_diagram_t pd;
		ASSERT_OK(power_diagram_build(x, y, w, N, 3, 5, 53, 45, &pd));
		const double area = 50.0 * 40.0;
		EXPECT_NEAR(sum_areas(&pd), area, 1e-9 * area);
		size_t empty = 0;
		for (size_t i = 0; i < N; i++) {
			empty += pd.area[i] == 0;
			for (size_t k = pd.cell_start[i]; k < pd.cell_start[i + 1]; k++)
				EXPECT(pd.vx[k] >= 3 - 1e-9 && pd.vx[k] <= 53 + 1e-9 && pd.vy[k] >= 5 - 1e-9 &&
				       pd.vy[k] <= 45 + 1e-9);
		}
		EXPECT_INT_EQ(pd.n_hidden, empty);
		if (trial == 2)
			EXPECT_MSG(pd.n_hidden > 0, "large random weights should hide some sites");
		if (trial == 0) /* Voronoi: every site owns the points around it */
			EXPECT_INT_EQ(pd.n_hidden, 0);
		power_diagram_free(&pd);
	}
}

/* Weights of the spacing's scale, far larger ones (many sites hidden), and
 * a steep ramp (a far heavy site cuts deep into a light one's cell): the
 * cells must be exactly the points nearest in power distance, whichever
 * sites the builder decided it could skip. */
TEST(power_each_point_lies_in_the_cell_of_its_nearest_site)
{
	enum { N = 300, PROBES = 4000 };
	static double x[N], y[N], w[N];
	for (int trial = 0; trial < 3; trial++) {
		rng_state = 11;
		random_sites(N, x, y, w, 0, 0, 20, 10, trial == 1 ? 20.0 : 1.0);
		for (size_t i = 0; trial == 2 && i < N; i++)
			w[i] += 6 * x[i];
		power_diagram_t pd;
		ASSERT_OK(power_diagram_build(x, y, w, N, 0, 0, 20, 10, &pd));
		size_t wrong = 0;
		for (int k = 0; k < PROBES; k++) {
			double px = 20 * rnd(), py = 10 * rnd();
			size_t best = 0;
			double bd = INFINITY;
			for (size_t i = 0; i < N; i++) {
				double d = (px - x[i]) * (px - x[i]) + (py - y[i]) * (py - y[i]) - w[i];
				if (d < bd)
					bd = d, best = i;
			}
			wrong += !in_cell(&pd, best, px, py, 1e-9);
		}
		EXPECT_MSG(wrong == 0, "trial %d: %zu of %d probes outside their site's cell", trial, wrong, PROBES);
		EXPECT_NEAR(sum_areas(&pd), 200, 1e-9 * 200);
		if (trial > 0)
			EXPECT_MSG(pd.n_hidden > 0, "trial %d should hide some sites", trial);
		/* centroids are the polygons' centroids: inside their own cells */
		for (size_t i = 0; i < N; i++)
			if (pd.area[i] > 0)
				EXPECT(in_cell(&pd, i, pd.cx[i], pd.cy[i], 1e-9));
		power_diagram_free(&pd);
	}
}

TEST(power_hidden_site_has_an_empty_cell)
{
	/* site 1 sits between two heavy sites whose power circles cover it */
	double x[] = { 2, 5, 8, 5 }, y[] = { 5, 5, 5, 9 }, w[] = { 10, 0, 10, 0 };
	power_diagram_t pd;
	ASSERT_OK(power_diagram_build(x, y, w, 4, 0, 0, 10, 10, &pd));
	EXPECT_INT_EQ(pd.n_hidden, 1);
	EXPECT(pd.area[1] == 0);
	EXPECT_INT_EQ(pd.cell_start[2] - pd.cell_start[1], 0);
	EXPECT_INT_EQ(pd.nbr_start[2] - pd.nbr_start[1], 0);
	EXPECT_NEAR(pd.cx[1], 5, 0);
	EXPECT_NEAR(pd.cy[1], 5, 0);
	EXPECT_NEAR(sum_areas(&pd), 100, 1e-9);
	for (size_t e = 0; e < pd.nbr_start[4]; e++)
		EXPECT(pd.nbr[e] != 1);
	power_diagram_free(&pd);

	/* duplicates: one of the two owns the cell, the other is hidden */
	double dx[] = { 3, 3, 7 }, dy[] = { 3, 3, 7 }, dw[] = { 0, 0, 0 };
	ASSERT_OK(power_diagram_build(dx, dy, dw, 3, 0, 0, 10, 10, &pd));
	EXPECT_INT_EQ(pd.n_hidden, 1);
	EXPECT_NEAR(sum_areas(&pd), 100, 1e-9);
	power_diagram_free(&pd);
}

TEST(power_adjacency_is_symmetric_with_edge_lengths)
{
	/* a 4x3 grid of unit cells: interior edges have length 1 */
	double x[12], y[12], w[12] = { 0 };
	for (int j = 0; j < 3; j++)
		for (int i = 0; i < 4; i++)
			x[j * 4 + i] = i + 0.5, y[j * 4 + i] = j + 0.5;
	power_diagram_t pd;
	ASSERT_OK(power_diagram_build(x, y, w, 12, 0, 0, 4, 3, &pd));
	for (size_t i = 0; i < 12; i++) {
		EXPECT_NEAR(pd.area[i], 1, 1e-12);
		EXPECT_NEAR(pd.cx[i], x[i], 1e-12);
		size_t expected = (i % 4 > 0) + (i % 4 < 3) + (i / 4 > 0) + (i / 4 < 2);
		size_t unit = 0;
		for (size_t e = pd.nbr_start[i]; e < pd.nbr_start[i + 1]; e++)
			unit += fabs(pd.nbr_edge[e] - 1) < 1e-12;
		/* diagonal neighbours meet in a point, which is no edge */
		EXPECT_INT_EQ(unit, expected);
	}
	power_diagram_free(&pd);

	enum { N = 500 };
	static double rx[N], ry[N], rw[N];
	rng_state = 3;
	random_sites(N, rx, ry, rw, 0, 0, 30, 30, 2);
	ASSERT_OK(power_diagram_build(rx, ry, rw, N, 0, 0, 30, 30, &pd));
	size_t asymmetric = 0;
	for (size_t i = 0; i < N; i++)
		for (size_t e = pd.nbr_start[i]; e < pd.nbr_start[i + 1]; e++) {
			size_t j = pd.nbr[e];
			bool found = false;
			for (size_t f = pd.nbr_start[j]; f < pd.nbr_start[j + 1]; f++)
				if (pd.nbr[f] == i && pd.nbr_edge[f] == pd.nbr_edge[e])
					found = true;
			asymmetric += !found;
		}
	EXPECT_INT_EQ(asymmetric, 0);
	power_diagram_free(&pd);
}

TEST(power_degenerate_inputs)
{
	power_diagram_t pd;
	double x[] = { 1, 2, 3, 4 }, y[] = { 1, 2, 3, 4 }, w[] = { 0, 0, 0, 0 };
	/* one site owns the rectangle */
	ASSERT_OK(power_diagram_build(x, y, w, 1, 0, 0, 5, 6, &pd));
	EXPECT_NEAR(pd.area[0], 30, 1e-12);
	EXPECT_NEAR(pd.cx[0], 2.5, 1e-12);
	EXPECT_NEAR(pd.cy[0], 3, 1e-12);
	power_diagram_free(&pd);
	/* collinear sites: the triangulation is a line */
	ASSERT_OK(power_diagram_build(x, y, w, 4, 0, 0, 5, 5, &pd));
	EXPECT_NEAR(sum_areas(&pd), 25, 1e-9);
	EXPECT_INT_EQ(pd.n_hidden, 0);
	power_diagram_free(&pd);
	/* no sites */
	ASSERT_OK(power_diagram_build(x, y, w, 0, 0, 0, 5, 5, &pd));
	EXPECT_INT_EQ(pd.n_sites, 0);
	power_diagram_free(&pd);
	/* bad input is refused, not crashed on */
	double bad[] = { 1, NAN };
	EXPECT_INT_EQ(power_diagram_build(x, bad, w, 2, 0, 0, 5, 5, &pd), -EINVAL);
	EXPECT_INT_EQ(power_diagram_build(x, y, w, 2, 5, 0, 5, 5, &pd), -EINVAL);
}

/* A build that reuses an insertion order (an earlier diagram's, or any
 * other permutation) has the same cells; an order that is no permutation is
 * refused. */
TEST(power_build_in_a_given_order_has_the_same_cells)
{
	enum { N = 1500 };
	static double x[N], y[N], w[N];
	static size_t reversed[N];
	rng_state = 5;
	random_sites(N, x, y, w, 0, 0, 40, 30, 2.0);
	power_diagram_t sorted, again, backwards;
	ASSERT_OK(power_diagram_build(x, y, w, N, 0, 0, 40, 30, &sorted));
	ASSERT(sorted.order != NULL);
	for (size_t i = 0; i < N; i++) /* the sites move a little, as in a Lloyd step */
		x[i] += 0.01 * (rnd() - 0.5);
	power_diagram_t fresh;
	ASSERT_OK(power_diagram_build(x, y, w, N, 0, 0, 40, 30, &fresh));
	ASSERT_OK(power_diagram_build_in_order(x, y, w, N, 0, 0, 40, 30, sorted.order, &again));
	for (size_t k = 0; k < N; k++)
		reversed[k] = N - 1 - k;
	ASSERT_OK(power_diagram_build_in_order(x, y, w, N, 0, 0, 40, 30, reversed, &backwards));
	EXPECT_INT_EQ(again.n_hidden, fresh.n_hidden);
	EXPECT_INT_EQ(backwards.n_hidden, fresh.n_hidden);
	EXPECT(fresh.n_hidden > 0);
	size_t differ = 0;
	for (size_t i = 0; i < N; i++)
		differ += fabs(again.area[i] - fresh.area[i]) > 1e-9 || fabs(backwards.area[i] - fresh.area[i]) > 1e-9 ||
			  again.nbr_start[i + 1] - again.nbr_start[i] != fresh.nbr_start[i + 1] - fresh.nbr_start[i];
	EXPECT_INT_EQ(differ, 0);
	power_diagram_free(&sorted);
	power_diagram_free(&fresh);
	power_diagram_free(&again);
	power_diagram_free(&backwards);

	reversed[7] = reversed[8]; /* a site twice, another never */
	EXPECT_INT_EQ(power_diagram_build_in_order(x, y, w, N, 0, 0, 40, 30, reversed, &again), -EINVAL);
	reversed[7] = N;
	EXPECT_INT_EQ(power_diagram_build_in_order(x, y, w, N, 0, 0, 40, 30, reversed, &again), -EINVAL);
}
