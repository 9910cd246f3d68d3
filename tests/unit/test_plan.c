/*
 * test_plan.c — PLAN.json round trip, field validation, the
 * manufacturability check, and atomic file writes.
 */
#include "common/fileio.h"
#include "planner/plan.h"
#include "tests/harness.h"

#include <stdlib.h>

static void make_grid_plan(plan_t *plan, int nx, int ny, double pitch)
{
	static const double depth[] = { 0, 1, 2 }, albedo[] = { 0.5, 0.35, 0.25 };
	plan_init(plan);
	plan->width = nx * pitch + 2;
	plan->height = ny * pitch + 2;
	plan->margin = 1;
	plan->diameter = 0.8;
	plan->wall = 0.2;
	strcpy(plan->material, "wood");
	plan->cell_area = 1.0;
	plan->max_depth = 2;
	plan_set_table(plan, depth, albedo, 3);
	plan->n_pits = (size_t)(nx * ny);
	plan->pits = calloc(plan->n_pits, sizeof *plan->pits);
	for (int j = 0; j < ny; j++)
		for (int i = 0; i < nx; i++) {
			pit_t *p = &plan->pits[j * nx + i];
			p->x = 1 + pitch * (i + 0.5);
			p->y = 1 + pitch * (j + 0.5);
			p->depth = 0.1 * ((i + j) % 20);
			p->albedo = 0.3;
			p->area = pitch * pitch;
		}
}

TEST(plan_json_round_trip)
{
	_cleanup_plan_ plan_t a, b;
	make_grid_plan(&a, 7, 5, 1.25);
	a.metrics_json = strdup("{\"rmse\": 0.5}");
	char *text = NULL, err[256];
	ASSERT_OK(plan_to_json(&a, &text));
	int r = plan_from_json(&b, text, strlen(text), err, sizeof err);
	free(text);
	EXPECT_MSG(r == 0, "parse failed: %s", err);
	ASSERT(r == 0);
	EXPECT_INT_EQ(b.n_pits, a.n_pits);
	EXPECT_INT_EQ(b.n_table, 3);
	EXPECT_STR_EQ(b.material, "wood");
	for (size_t i = 0; i < a.n_pits; i++) {
		EXPECT_NEAR(b.pits[i].x, a.pits[i].x, 1e-9);
		EXPECT_NEAR(b.pits[i].depth, a.pits[i].depth, 1e-9);
	}
	EXPECT(b.metrics_json && strstr(b.metrics_json, "rmse"));
}

TEST(plan_json_rejects_bad_fields_by_name)
{
	static const struct { const char *json, *needle; } cases[] = {
		{ "[1]", "top level" },
		{ "{\"version\": 2}", "version" },
		{ "{\"version\":1,\"plate\":{\"width\":-5,\"height\":10,\"margin\":1},\"pit\":{\"diameter\":1,\"wall\":0},"
		  "\"material\":{\"name\":\"w\",\"table\":[[0,0.5],[1,0.3]],\"cell_area\":1,\"max_depth\":1},"
		  "\"method\":\"hex\",\"pits\":[]}", "plate.width" },
		{ "{\"version\":1,\"plate\":{\"width\":5,\"height\":10,\"margin\":1},\"pit\":{\"diameter\":1,\"wall\":0},"
		  "\"material\":{\"name\":\"w\",\"table\":[[0,0.5],[1,0.3]],\"cell_area\":1,\"max_depth\":1},"
		  "\"method\":\"hex\",\"pits\":[{\"x\":1,\"y\":\"a\",\"depth\":0}]}", "pits[0].y" },
		{ "{\"version\":1,\"plate\":{\"width\":5,\"height\":10,\"margin\":1},\"pit\":{\"diameter\":1,\"wall\":0},"
		  "\"material\":{\"name\":\"w\",\"table\":[[1,0.5],[0.5,0.3]],\"cell_area\":1,\"max_depth\":1},"
		  "\"method\":\"hex\",\"pits\":[]}", "depths must increase" },
		{ "{not json", "not valid JSON" },
	};
	for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
		plan_t p;
		char err[256] = "";
		int r = plan_from_json(&p, cases[i].json, strlen(cases[i].json), err, sizeof err);
		EXPECT_MSG(r == -EINVAL, "case %zu: expected -EINVAL, got %d", i, r);
		EXPECT_MSG(strstr(err, cases[i].needle), "case %zu: error \"%s\" does not name \"%s\"", i, err,
			   cases[i].needle);
	}
}

TEST(manufacturable_accepts_grid_and_catches_each_violation)
{
	_cleanup_plan_ plan_t p;
	char err[256];
	make_grid_plan(&p, 30, 20, 1.0);
	EXPECT_INT_EQ(plan_check_manufacturable(&p, err, sizeof err), 0);

	p.pits[37].x = p.pits[36].x + 0.99; /* closer than diameter + wall = 1.0 */
	EXPECT_INT_EQ(plan_check_manufacturable(&p, err, sizeof err), -EDOM);
	EXPECT(strstr(err, "apart"));
	p.pits[37].x = p.pits[36].x + 1.0;

	p.pits[0].x = 1.3; /* disc reaches into the margin: centre must be >= 1.4 */
	EXPECT_INT_EQ(plan_check_manufacturable(&p, err, sizeof err), -EDOM);
	EXPECT(strstr(err, "outside"));
	p.pits[0].x = 1.5;

	p.pits[5].depth = 2.01;
	EXPECT_INT_EQ(plan_check_manufacturable(&p, err, sizeof err), -EDOM);
	EXPECT(strstr(err, "deep"));
}

TEST(plan_save_is_atomic_and_loads_back)
{
	_cleanup_plan_ plan_t a, b;
	char path[512], err[256];
	make_grid_plan(&a, 3, 3, 2);
	snprintf(path, sizeof path, "%s/plan.json", harness_tmpdir());
	ASSERT_OK(plan_save(&a, path));
	ASSERT_OK(plan_load(&b, path, err, sizeof err));
	EXPECT_INT_EQ(b.n_pits, 9);
	/* a failed load names the file */
	EXPECT(plan_load(&b, "/nonexistent/plan.json", err, sizeof err) == -ENOENT);
	EXPECT(strstr(err, "/nonexistent/plan.json"));
}

TEST(read_file_full_enforces_its_cap)
{
	char path[512], *buf = NULL;
	size_t len;
	snprintf(path, sizeof path, "%s/f", harness_tmpdir());
	ASSERT_OK(write_file_atomic(path, "0123456789", 10, 0600));
	EXPECT_INT_EQ(read_file_full(path, 9, &buf, &len), -EFBIG);
	ASSERT_OK(read_file_full(path, 10, &buf, &len));
	EXPECT_INT_EQ(len, 10);
	EXPECT_STR_EQ(buf, "0123456789");
	free(buf);
}

/* The grid check against the definition: every pair compared, on many small
 * random sets whose pairs sit just inside and just outside diameter + wall,
 * on plates from one to a dozen spacings wide (where a grid whose cells are
 * narrower than the spacing misses pairs two cells apart). */
static bool brute_force_too_close(const plan_t *p)
{
	const double spacing = p->diameter + p->wall;
	for (size_t i = 0; i < p->n_pits; i++)
		for (size_t j = i + 1; j < p->n_pits; j++)
			if (hypot(p->pits[i].x - p->pits[j].x, p->pits[i].y - p->pits[j].y) < spacing - 1e-9)
				return true;
	return false;
}

TEST(manufacturable_spacing_agrees_with_all_pairs)
{
	srand(12345);
	size_t disagreements = 0, too_close = 0;
	for (int trial = 0; trial < 20000; trial++) {
		_cleanup_plan_ plan_t p;
		plan_init(&p);
		p.diameter = 0.5 + 3.0 * rand() / RAND_MAX;
		p.wall = 0.5 * rand() / RAND_MAX;
		const double spacing = p.diameter + p.wall, r = p.diameter / 2;
		p.width = spacing * (1.0 + 11.0 * rand() / RAND_MAX);
		p.height = spacing * (1.0 + 11.0 * rand() / RAND_MAX);
		p.max_depth = 1;
		size_t want = 2 + (size_t)(rand() % 12);
		p.pits = calloc(want, sizeof *p.pits);
		ASSERT(p.pits);
		for (int tries = 0; p.n_pits < want && tries < 200; tries++) {
			double x, y;
			if (p.n_pits && rand() % 4) { /* next to an earlier pit, about one spacing away */
				const pit_t *q = &p.pits[rand() % (int)p.n_pits];
				double a = 2 * M_PI * rand() / RAND_MAX, d = spacing * (0.995 + 0.05 * rand() / RAND_MAX);
				x = q->x + d * cos(a), y = q->y + d * sin(a);
			} else {
				x = r + (p.width - 2 * r) * rand() / RAND_MAX;
				y = r + (p.height - 2 * r) * rand() / RAND_MAX;
			}
			if (x < r || x > p.width - r || y < r || y > p.height - r)
				continue;
			p.pits[p.n_pits++] = (pit_t){ .x = x, .y = y };
		}
		char err[256];
		bool close = brute_force_too_close(&p);
		int r_check = plan_check_manufacturable(&p, err, sizeof err);
		too_close += close;
		if ((r_check == -EDOM) != close && disagreements++ < 3)
			harness_fail(__FILE__, __LINE__, "trial %d: %zu pits, spacing %.4f on %.3f x %.3f: all pairs say %s, "
				     "the check returned %d", trial, p.n_pits, spacing, p.width, p.height,
				     close ? "too close" : "fine", r_check);
	}
	EXPECT_INT_EQ(disagreements, 0);
	/* both outcomes were exercised, many times */
	EXPECT_MSG(too_close > 2000 && too_close < 18000, "%zu of 20000 sets too close", too_close);
}

TEST(manufacturable_catches_overlap_two_cells_apart)
{
	/* the review's case: 6 mm plate, spacing 3 mm, centres 2.1 mm apart */
	_cleanup_plan_ plan_t p;
	plan_init(&p);
	p.width = p.height = 6;
	p.diameter = 2.9;
	p.wall = 0.1;
	p.max_depth = 1;
	p.n_pits = 2;
	p.pits = calloc(2, sizeof *p.pits);
	ASSERT(p.pits);
	p.pits[0] = (pit_t){ .x = 1.9, .y = 3 };
	p.pits[1] = (pit_t){ .x = 4.0, .y = 3 };
	char err[256];
	EXPECT_INT_EQ(plan_check_manufacturable(&p, err, sizeof err), -EDOM);
	EXPECT(strstr(err, "2.1000 mm apart"));
}

/* The material block is held to the material format's own ranges, and the
 * version must be the version, not a number that truncates to it. */
TEST(plan_json_holds_the_material_block_to_the_material_format)
{
#define AREA "\"cell_area\": 0.866, "
	static const struct { const char *version, *material, *needle; } cases[] = {
		{ "1", AREA "\"max_depth\": 1000", "material.max_depth = 1000 is outside [0.001, 100]" },
		{ "1", AREA "\"max_depth\": 2, \"spindle_rpm\": 0.4", "material.spindle_rpm = 0.4 must be 0 (not given) or from 1" },
		{ "1", AREA "\"max_depth\": 2, \"plunge_feed\": 0.0001", "material.plunge_feed = 0.0001 must be 0 (not given) or from 0.001" },
		{ "1", "\"cell_area\": 1e-6, \"max_depth\": 2", "material.cell_area = 1e-06 is outside [0.0001, 10000]" },
		{ "1.9", AREA "\"max_depth\": 2", "version 1.9 is not supported" },
		{ "1", AREA "\"max_depth\": 2, \"plunge_feed\": 0, \"spindle_rpm\": 0", NULL }, /* 0: not given */
	};
#undef AREA
	for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
		char json[1024], err[256] = "";
		snprintf(json, sizeof json,
			 "{\"version\": %s, \"plate\": {\"width\": 20, \"height\": 20, \"margin\": 1}, \"pit\": "
			 "{\"diameter\": 0.8, \"wall\": 0.2}, \"material\": {\"name\": \"wood\", \"table\": [[0, 0.5], "
			 "[2, 0.257]], %s}, \"method\": \"ccpd\", \"pits\": []}", cases[i].version, cases[i].material);
		_cleanup_plan_ plan_t p;
		plan_init(&p);
		int r = plan_from_json(&p, json, strlen(json), err, sizeof err);
		if (!cases[i].needle) {
			EXPECT_MSG(r == 0, "case %zu: %s", i, err);
			continue;
		}
		EXPECT_MSG(r == -EINVAL, "case %zu: expected -EINVAL, got %d", i, r);
		EXPECT_MSG(strstr(err, cases[i].needle), "case %zu: error \"%s\" does not name \"%s\"", i, err, cases[i].needle);
	}
}
