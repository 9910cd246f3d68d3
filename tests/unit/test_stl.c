/*
 * test_stl.c — the plate mesh is a closed, consistently oriented solid
 * (every edge in exactly two triangles, once in each direction) whose volume
 * is the plate minus its pits, and the file is well-formed binary STL.
 */
#include "common/fileio.h"
#include "common/macro.h"
#include "planner/output/stl.h"
#include "tests/harness.h"
#include "tests/synth.h"

#include <stdlib.h>

struct edge { float a[3], b[3]; };

static int cmp_vertex(const float *a, const float *b)
{
	for (int k = 0; k < 3; k++)
		if (a[k] != b[k])
			return a[k] < b[k] ? -1 : 1;
	return 0;
}

static int cmp_edge(const void *x, const void *y)
{
	const struct edge *e = x, *f = y;
	int c = cmp_vertex(e->a, f->a);
	return c ? c : cmp_vertex(e->b, f->b);
}

/* Every directed edge once, and its reverse once: closed and oriented. */
static void expect_closed_and_oriented(const stl_mesh_t *m)
{
	size_t n = 3 * m->n_tri;
	_cleanup_free_ struct edge *e = malloc(n * sizeof *e);
	ASSERT(e);
	for (size_t t = 0; t < m->n_tri; t++)
		for (int k = 0; k < 3; k++) {
			memcpy(e[3 * t + k].a, m->tri[t][k], sizeof e->a);
			memcpy(e[3 * t + k].b, m->tri[t][(k + 1) % 3], sizeof e->b);
		}
	qsort(e, n, sizeof *e, cmp_edge);
	size_t bad = 0;
	for (size_t i = 0; i < n && bad < 5; i++) {
		bool dup = (i > 0 && !cmp_edge(&e[i], &e[i - 1]));
		struct edge rev;
		memcpy(rev.a, e[i].b, sizeof rev.a);
		memcpy(rev.b, e[i].a, sizeof rev.b);
		bool has_rev = bsearch(&rev, e, n, sizeof *e, cmp_edge) != NULL;
		if (dup || !has_rev) {
			bad++;
			harness_fail(__FILE__, __LINE__, "edge (%g,%g,%g)-(%g,%g,%g): %s", e[i].a[0], e[i].a[1], e[i].a[2],
				     e[i].b[0], e[i].b[1], e[i].b[2], dup ? "used twice in one direction" : "has no twin");
		}
	}
}

/* Divergence theorem: the sum of signed tetrahedra from the origin. */
static double mesh_volume(const stl_mesh_t *m)
{
	double v = 0;
	for (size_t t = 0; t < m->n_tri; t++) {
		const float (*p)[3] = m->tri[t];
		v += (p[0][0] * ((double)p[1][1] * p[2][2] - (double)p[1][2] * p[2][1]) -
		      p[0][1] * ((double)p[1][0] * p[2][2] - (double)p[1][2] * p[2][0]) +
		      p[0][2] * ((double)p[1][0] * p[2][1] - (double)p[1][1] * p[2][0])) / 6.0;
	}
	return v;
}

static double expected_volume(const plan_t *plan, double thickness)
{
	double v = plan->width * plan->height * thickness, r = plan->diameter / 2;
	for (size_t i = 0; i < plan->n_pits; i++)
		v -= M_PI * r * r * plan->pits[i].depth;
	return v;
}

TEST(stl_blue_noise_plate_is_closed_oriented_and_has_the_right_volume)
{
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_blue_noise(&plan, 40, 35, 5) == 0);
	plan.pits[3].depth = 0; /* no pit: the top stays flat there */
	stl_mesh_t m = { 0 };
	char err[512] = "";
	int r = stl_build(&plan, 3.0, 16, &m, err, sizeof err);
	EXPECT_MSG(r == 0, "%s", err);
	ASSERT(r == 0);
	EXPECT_INT_EQ(m.n_holes, plan.n_pits - 1);
	expect_closed_and_oriented(&m);
	double v = mesh_volume(&m), want = expected_volume(&plan, 3.0);
	EXPECT_MSG(fabs(v - want) <= 0.005 * want, "volume %.3f, plate minus pits %.3f", v, want);
	/* the pits themselves are there: the plate alone would be far off */
	EXPECT(fabs(v - plan.width * plan.height * 3.0) > 0.01 * want);

	char path[512];
	snprintf(path, sizeof path, "%s/plate.stl", harness_tmpdir());
	ASSERT_OK(stl_write(&m, path));
	_cleanup_free_ char *data = NULL;
	size_t len = 0;
	ASSERT_OK(read_file_full(path, 1u << 30, &data, &len));
	ASSERT(len >= 84);
	uint32_t count = (uint32_t)(unsigned char)data[80] | (uint32_t)(unsigned char)data[81] << 8 |
			 (uint32_t)(unsigned char)data[82] << 16 | (uint32_t)(unsigned char)data[83] << 24;
	EXPECT_INT_EQ(count, m.n_tri);
	EXPECT_INT_EQ(len, 84 + 50 * (size_t)count);
	EXPECT(strncmp(data, "solid", 5) != 0); /* a binary STL must not look like ASCII */
	stl_mesh_free(&m);
}

TEST(stl_hex_grid_at_minimum_wall_and_few_segments)
{
	/* pits exactly diameter + wall apart with a hexagonal grid's cocircular
	 * neighbours: the degenerate case for the triangulation */
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_hex(&plan, 20, 20, 1.0, 2) == 0);
	for (int k = 3; k <= 40; k += 37) {
		stl_mesh_t m = { 0 };
		char err[512] = "";
		int r = stl_build(&plan, 2.5, k, &m, err, sizeof err);
		EXPECT_MSG(r == 0, "K=%d: %s", k, err);
		if (r)
			continue;
		expect_closed_and_oriented(&m);
		double v = mesh_volume(&m), r2 = plan.diameter / 2 * plan.diameter / 2, poly = 0.5 * k * sin(2 * M_PI / k) * r2;
		double want = plan.width * plan.height * 2.5;
		for (size_t i = 0; i < plan.n_pits; i++)
			want -= poly * plan.pits[i].depth;
		/* with K-gon pits the volume is exact up to float rounding */
		EXPECT_MSG(fabs(v - want) <= 1e-4 * want, "K=%d: volume %.4f, expected %.4f", k, v, want);
		stl_mesh_free(&m);
	}
}

TEST(stl_segments_limited_by_the_pit_size_on_the_grid)
{
	/* a 0.8 mm pit: r (1 - cos(2 pi / K)) > sqrt(2) um up to K = 74 */
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_blue_noise(&plan, 15, 15, 3) == 0);
	stl_mesh_t m = { 0 };
	char err[512] = "";
	for (int k = 75; k <= 96; k += 21) {
		EXPECT_INT_EQ(stl_build(&plan, 3.0, k, &m, err, sizeof err), -EINVAL);
		EXPECT_MSG(strstr(err, "--segments 74 or fewer") && !strstr(err, "walls"), "K=%d: %s", k, err);
	}
	int r = stl_build(&plan, 3.0, 74, &m, err, sizeof err);
	EXPECT_MSG(r == 0, "K=74: %s", err);
	if (r == 0)
		expect_closed_and_oriented(&m);
	stl_mesh_free(&m);
	/* the bound scales with the pit: a 5 mm pit takes many more sides */
	_cleanup_plan_ plan_t big;
	synth_plate(&big, 30, 30);
	big.diameter = 5;
	size_t cap = 0;
	for (int i = 0; i < 4; i++)
		for (int j = 0; j < 4; j++)
			ASSERT(synth_add(&big, &cap, 5 + 6.5 * i, 5 + 6.5 * j, 1) == 0);
	r = stl_build(&big, 3.0, 180, &m, err, sizeof err);
	EXPECT_MSG(r == 0, "5 mm pits, K=180: %s", err);
	stl_mesh_free(&m);
	big.diameter = 0.0015; /* 1.5 um across: not even a triangle */
	EXPECT_INT_EQ(stl_build(&big, 3.0, 3, &m, err, sizeof err), -EINVAL);
	EXPECT_MSG(strstr(err, "too small"), "error: %s", err);
}

TEST(stl_refuses_bad_parameters)
{
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_hex(&plan, 10, 10, 1.3, 2) == 0);
	stl_mesh_t m = { 0 };
	char err[512] = "";
	EXPECT(stl_build(&plan, 1.0, 16, &m, err, sizeof err) == -EDOM && strstr(err, "--thickness"));
	EXPECT(stl_build(&plan, 3.0, 2, &m, err, sizeof err) == -EINVAL && strstr(err, "segments"));
	/* a pit on the plate's edge (margin 0) whose hexagon has a corner on it */
	plan.margin = 0;
	plan.pits[0].y = plan.diameter / 2;
	EXPECT(stl_build(&plan, 3.0, 6, &m, err, sizeof err) == -EDOM && strstr(err, "edge"));
	plan.pits[0].x = plan.pits[1].x - 0.3; /* too close */
	plan.pits[0].y = plan.pits[1].y;
	EXPECT(stl_build(&plan, 3.0, 16, &m, err, sizeof err) == -EDOM && strstr(err, "manufacturable"));
}
