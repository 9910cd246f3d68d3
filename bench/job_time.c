/*
 * job_time.c — how long one plate takes on a machine, with and without a
 * probed surface (issue: job time toward the floor).
 *
 *   build/bench/job_time [PLAN.json]
 *
 * For each machine profile (desktop-mill, grbl-default): the paper-style
 * program (serpentine, safe height between pits), pitmill's over a surface
 * hoped flat (R plane 0.5 mm), pitmill's over a probed surface (0.15 mm
 * over the surface each hop crosses) plus the probing itself on a 20 mm
 * grid, and the floor (each pit's depth at the plunge feed). The surface is
 * a board bowed 0.3 mm along X and twisted 0.1 mm — a plate as it comes
 * off the saw. Without an argument the plan is a 10,000-pit blue-noise
 * wood plate of 130 x 130 mm (tests/synth.h). All times are the
 * GRBL-semantics estimate (planner/output/estimate.h).
 */
#include "common/macro.h"
#include "planner/machine.h"
#include "planner/order/order.h"
#include "planner/output/gcode.h"
#include "planner/output/probe.h"
#include "tests/synth.h"

#include <stdio.h>

static int run(const plan_t *plan, const char *machine_name)
{
	machine_t m;
	char err[1024];
	if (machine_load(&m, machine_name, err, sizeof err) < 0) {
		fprintf(stderr, "%s\n", err);
		return 1;
	}
	gcode_options_t o;
	gcode_options_init(&o);
	order_options_t oo;
	order_options_init(&oo);
	oo.budget_s = 0;
	oo.max_kicks = 50000;
	gcode_comparison_t c;
	if (gcode_compare(plan, &m, &o, &oo, &c, err, sizeof err) < 0) {
		fprintf(stderr, "%s\n", err);
		return 1;
	}
	_cleanup_heightmap_ heightmap_t map = { 0 };
	if (probe_grid_for_plan(&map, plan, 20) < 0)
		return 1;
	synth_warped_board(&map, 0.3, 0.1, -0.15);
	probe_options_t po;
	probe_options_init(&po);
	_cleanup_free_ char *probe_text = NULL;
	size_t probe_len;
	estimate_t probing;
	_cleanup_plan_ plan_t ordered;
	plan_init(&ordered);
	if (plan_copy(&ordered, plan) < 0 || probe_program(&map, &m, &po, &probe_text, &probe_len, &probing, err, sizeof err) < 0)
		return 1;
	order_options_for_machine(&oo, &m);
	oo.method = ORDER_TSP;
	_cleanup_gcode_program_ gcode_program_t probed = { 0 };
	o.surface = &map;
	if (order_plan(&ordered, &oo, NULL, err, sizeof err) < 0 || gcode_generate(&ordered, &m, &o, &probed, err, sizeof err) < 0) {
		fprintf(stderr, "%s\n", err);
		return 1;
	}
	double paper = c.paper.total_s, with_map = probed.estimate.total_s + probing.total_s;
	printf("%-13s paper-style %6.0f s | flat %6.0f s (%.3f) | probed %6.0f s + probing %4.0f s = %6.0f s (%.3f) "
	       "| floor %5.0f s\n", m.name, paper, c.pitmill.total_s, c.pitmill.total_s / paper, probed.estimate.total_s,
	       probing.total_s, with_map, with_map / paper, c.floor.total_s);
	printf("%-13s   probed: cutting %.0f s, retract %.0f s, travel %.0f s; flat: cutting %.0f s, retract %.0f s, "
	       "travel %.0f s; %zu x %zu probe nodes\n", "", probed.estimate.cutting_s, probed.estimate.retract_s,
	       probed.estimate.travel_s, c.pitmill.cutting_s, c.pitmill.retract_s, c.pitmill.travel_s, map.nx, map.ny);
	return 0;
}

int main(int argc, char **argv)
{
	_cleanup_plan_ plan_t plan;
	plan_init(&plan);
	char err[512];
	int r = argc > 1 ? plan_load(&plan, argv[1], err, sizeof err) : synth_blue_noise(&plan, 130, 130, 3);
	if (r < 0) {
		fprintf(stderr, "job_time: %s\n", argc > 1 ? err : "cannot make the plan");
		return 1;
	}
	printf("%zu pits, %.0f x %.0f mm, %s\n", plan.n_pits, plan.width, plan.height, plan.material);
	return run(&plan, "desktop-mill") || run(&plan, "grbl-default");
}
