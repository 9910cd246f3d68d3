/*
 * test_heightmap.c — the probed surface (planner/output/heightmap.h), the
 * program that probes it (probe.h), and what it buys: a program drilled
 * over a probed surface is faster than one over a surface hoped flat.
 * rs274 checks the programs themselves (test_rs274.c).
 */
#include "common/macro.h"
#include "planner/machine.h"
#include "planner/output/gcode.h"
#include "planner/output/heightmap.h"
#include "planner/output/probe.h"
#include "tests/harness.h"
#include "tests/synth.h"

#include <stdlib.h>

TEST(heightmap_interpolates_and_bounds_every_segment)
{
	_cleanup_heightmap_ heightmap_t h = { 0 };
	ASSERT_OK(heightmap_init_grid(&h, 10, 20, 50, 40, 5, 3));
	synth_warped_board(&h, 0.4, 0.12, 0);
	/* at the nodes it is the nodes, between them it is in their range */
	EXPECT(fabs(heightmap_at(&h, 10, 20) - h.z[0]) < 1e-12);
	EXPECT(fabs(heightmap_at(&h, 50, 40) - h.z[h.nx * h.ny - 1]) < 1e-12);
	EXPECT(fabs(heightmap_at(&h, 20, 30) - h.z[1 * h.nx + 1]) < 1e-12);
	EXPECT(heightmap_covers(&h, 50, 40) && !heightmap_covers(&h, 50.01, 30) && !heightmap_covers(&h, 30, 19.9));
	uint64_t rng = 5;
	for (int k = 0; k < 2000; k++) {
		double ax = 10 + 40 * synth_uniform(&rng), ay = 20 + 20 * synth_uniform(&rng);
		double bx = CLAMP(ax + 6 * synth_uniform(&rng) - 3, 10.0, 50.0);
		double by = CLAMP(ay + 6 * synth_uniform(&rng) - 3, 20.0, 40.0);
		double bound = heightmap_max_over(&h, ax, ay, bx, by);
		for (int s = 0; s <= 50; s++) {
			double t = s / 50.0, z = heightmap_at(&h, ax + t * (bx - ax), ay + t * (by - ay));
			if (z > bound + 1e-12) {
				harness_fail(__FILE__, __LINE__, "surface %.6f above the bound %.6f on (%g,%g)-(%g,%g)", z,
					     bound, ax, ay, bx, by);
				return;
			}
		}
	}
}

TEST(heightmap_file_round_trips_and_refuses_what_is_no_surface)
{
	_cleanup_heightmap_ heightmap_t h = { 0 }, back = { 0 };
	ASSERT_OK(heightmap_init_grid(&h, 5.25, 5.5, 124.5, 120.125, 7, 6));
	synth_warped_board(&h, 0.3, 0.09, 0);
	char path[512], err[512] = "";
	snprintf(path, sizeof path, "%s/map.json", harness_tmpdir());
	ASSERT_OK(heightmap_save(&h, path));
	ASSERT_OK(heightmap_load(&back, path, err, sizeof err));
	EXPECT(back.nx == 7 && back.ny == 6);
	/* the far edge survives exactly: a pit on it is still covered */
	EXPECT(heightmap_covers(&back, 124.5, 120.125));
	for (size_t k = 0; k < h.nx * h.ny; k++)
		EXPECT(back.z[k] == h.z[k]);
	static const struct { const char *text, *word; } bad[] = {
		{ "{\"version\":2,\"origin\":[0,0],\"step\":[1,1],\"size\":[2,2],\"z\":[0,0,0,0]}", "version" },
		{ "{\"version\":1,\"origin\":[0,0],\"step\":[1,1],\"size\":[2,2],\"z\":[0,0,0]}", "must hold 2 x 2" },
		{ "{\"version\":1,\"origin\":[0,0],\"step\":[0,1],\"size\":[2,2],\"z\":[0,0,0,0]}", "positive steps" },
		{ "{\"version\":1,\"origin\":[0,0],\"step\":[1,1],\"size\":[1,2],\"z\":[0,0]}", "at least 2 x 2" },
		{ "{\"version\":1,\"origin\":[0,0],\"step\":[1,1],\"size\":[2,2],\"z\":[0,0,0,12]}", "within 5 mm" },
		{ "{\"version\":1,\"origin\":[0],\"step\":[1,1],\"size\":[2,2],\"z\":[0,0,0,0]}", "two numbers" },
		{ "not json", "not JSON" },
	};
	for (size_t i = 0; i < ARRAY_SIZE(bad); i++) {
		heightmap_t x;
		err[0] = 0;
		EXPECT_MSG(heightmap_parse(&x, bad[i].text, strlen(bad[i].text), "m.json", err, sizeof err) == -EINVAL &&
				   strstr(err, bad[i].word) && strstr(err, "m.json"),
			   "case %zu: %s", i, err);
	}
}

TEST(probe_program_visits_every_node_from_its_probe_height)
{
	machine_t m;
	char err[512] = "";
	ASSERT_OK(machine_load(&m, "desktop-mill", err, sizeof err));
	_cleanup_heightmap_ heightmap_t grid = { 0 };
	ASSERT_OK(probe_grid_for_area(&grid, 5, 5, 125, 95, 20));
	EXPECT(grid.nx == 7 && grid.ny == 6);
	probe_options_t po;
	probe_options_init(&po);
	_cleanup_free_ char *text = NULL;
	size_t len;
	estimate_t e;
	ASSERT_OK(probe_program(&grid, &m, &po, &text, &len, &e, err, sizeof err));
	size_t probes = 0, at_height = 0;
	double z = INFINITY;
	for (char *line = strtok(text, "\n"); line; line = strtok(NULL, "\n")) {
		if (!strncmp(line, "G38.2 Z", 7)) {
			probes++;
			EXPECT_MSG(strtod(line + 7, NULL) == -po.probe_depth, "%s", line);
			at_height += fabs(z - po.probe_height) < 1e-9 || fabs(z - po.safe_height) < 1e-9;
		} else if (!strncmp(line, "G0 Z", 4)) {
			z = strtod(line + 4, NULL);
		} else if (!strncmp(line, "G0 X", 4)) {
			EXPECT_MSG(z >= po.probe_height - 1e-9, "an XY move at Z%.3f, below the probing height", z);
		}
	}
	EXPECT(probes == grid.nx * grid.ny && at_height == probes);
	/* each probe costs at least its travel at the probe feed */
	EXPECT(e.total_s > (double)probes * (po.probe_height + po.probe_depth) / (po.probe_feed / 60) * 0.99);
}

TEST(a_probed_surface_shortens_the_job)
{
	machine_t m;
	char err[512] = "";
	ASSERT_OK(machine_load(&m, "desktop-mill", err, sizeof err));
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_blue_noise(&plan, 40, 30, 3) == 0);
	_cleanup_heightmap_ heightmap_t map = { 0 };
	ASSERT_OK(heightmap_init_grid(&map, 0, 0, plan.width, plan.height, 3, 3));
	synth_warped_board(&map, 0.2, 0.06, 0);
	gcode_options_t o;
	gcode_options_init(&o);
	_cleanup_gcode_program_ gcode_program_t flat = { 0 }, probed = { 0 };
	ASSERT_OK(gcode_generate(&plan, &m, &o, &flat, err, sizeof err));
	o.surface = &map;
	ASSERT_OK(gcode_generate(&plan, &m, &o, &probed, err, sizeof err));
	EXPECT_MSG(probed.estimate.cutting_s < 0.9 * flat.estimate.cutting_s,
		   "cutting %.1f s probed vs %.1f s flat", probed.estimate.cutting_s, flat.estimate.cutting_s);
	EXPECT_MSG(probed.estimate.total_s < flat.estimate.total_s, "total %.1f s probed vs %.1f s flat",
		   probed.estimate.total_s, flat.estimate.total_s);
	/* the line map still points each pit at its retract */
	for (size_t i = 0; i < plan.n_pits; i++)
		if (probed.pit_line[i] != GCODE_NO_LINE) {
			size_t n;
			const char *l = gcode_program_line(&probed, probed.pit_line[i], &n);
			EXPECT_MSG(!strncmp(l, "G0 Z", 4), "pit %zu's line is %.*s", i, (int)n, l);
		}
}
