/*
 * cmd_probe.c — `pitmill probe`: the program that measures a plate's
 * surface before a plan is cut on it, and the grid it measures.
 *
 *   pitmill probe PLAN.json -o probe.nc --grid GRID.json [--step MM]
 *
 * The grid spans the plan's drilled pits (so every pit lies on the map) with
 * nodes about --step apart; GRID.json is that grid with every height 0, the
 * form in which the measured heights are written back (docs/plan-format.md,
 * "Height map"); `pitmill gcode --height-map` and `estimate --height-map`
 * read it. The program is GRBL's: G38.2 at each node (planner/output/probe.h).
 */
#include "planner/cli/commands.h"
#include "common/cli_options.h"
#include "common/fileio.h"
#include "common/macro.h"
#include "planner/machine.h"
#include "planner/output/gcode.h"
#include "planner/output/probe.h"
#include "planner/plan.h"

#include <getopt.h>
#include <stdio.h>
#include <string.h>

static const char usage[] = "pitmill probe PLAN.json -o probe.nc --grid GRID.json [--step MM] [--machine PROFILE]\n"
			    "       [--probe-height MM] [--probe-depth MM] [--probe-feed MM_PER_MIN]";

int cmd_probe(int argc, char **argv)
{
	enum { OPT_STEP = 1000, OPT_GRID, OPT_MACHINE };
	static const struct option longopts[] = {
		{ "step", required_argument, NULL, OPT_STEP },
		{ "grid", required_argument, NULL, OPT_GRID },
		{ "machine", required_argument, NULL, OPT_MACHINE },
		PROBE_LONGOPTS,
		{ "help", no_argument, NULL, 'h' },
		{ 0 },
	};
	const char *output = NULL, *grid_path = NULL, *machine_name = "desktop-mill";
	double step = 20;
	probe_options_t po;
	probe_options_init(&po);
	optind = 0;
	opterr = 0;
	for (int c, idx = -1; (c = getopt_long(argc, argv, ":o:h", longopts, &idx)) != -1; idx = -1) {
		char opt[32];
		snprintf(opt, sizeof opt, "--%s", idx >= 0 ? longopts[idx].name : "");
		int r = probe_option_set(&po, "probe", c, optarg);
		if (r != -ENOENT) {
			if (r < 0)
				return EXIT_USAGE;
			continue;
		}
		r = 0;
		switch (c) {
		case 'o': output = optarg; break;
		case 'h': printf("usage: %s\n", usage); return EXIT_OK;
		case OPT_GRID: grid_path = optarg; break;
		case OPT_MACHINE: machine_name = optarg; break;
		case OPT_STEP: r = cli_real("probe", opt, optarg, 1, 1000, "a node spacing in mm", &step); break;
		case ':': return cli_error("probe", EXIT_USAGE, "option '%s' needs a value", argv[optind - 1]);
		default: return cli_error("probe", EXIT_USAGE, "unknown option '%s'", argv[optind - 1]);
		}
		if (r < 0)
			return EXIT_USAGE;
	}
	if (optind + 1 != argc || !output || !grid_path)
		return cli_error("probe", EXIT_USAGE, "usage: %s", usage);
	const char *input = argv[optind];
	char err[1024];
	_cleanup_plan_ plan_t plan;
	plan_init(&plan);
	machine_t m;
	if (plan_load(&plan, input, err, sizeof err) < 0 || machine_load(&m, machine_name, err, sizeof err) < 0)
		return cli_error("probe", EXIT_FAILED, "%s", err);
	po.safe_height = MAX(po.safe_height, po.probe_height);
	_cleanup_heightmap_ heightmap_t grid = { 0 };
	int r = probe_grid_for_plan(&grid, &plan, step);
	if (r == -ENOENT)
		return cli_error("probe", EXIT_FAILED, "%s: no pit is drilled, so there is no surface to probe", input);
	if (r < 0)
		return cli_error("probe", EXIT_FAILED, "--step %g mm over the drilled %.1f x %.1f mm plate makes more than "
				 "%d nodes: give a larger step", step, plan.width, plan.height, HEIGHTMAP_MAX_NODES);
	_cleanup_free_ char *text = NULL;
	size_t len;
	estimate_t e;
	if (probe_program(&grid, &m, &po, &text, &len, &e, err, sizeof err) < 0)
		return cli_error("probe", EXIT_FAILED, "%s", err);
	if ((r = write_file_atomic(output, text, len, 0644)) < 0)
		return cli_error("probe", EXIT_FAILED, "cannot write %s: %s", output, strerror(-r));
	if ((r = heightmap_save(&grid, grid_path)) < 0)
		return cli_error("probe", EXIT_FAILED, "cannot write %s: %s", grid_path, strerror(-r));
	printf("%s: %zu x %zu nodes %.1f x %.1f mm apart, at most %.0f s on %s; grid in %s\n", output, grid.nx, grid.ny,
	       grid.step[0], grid.step[1], e.total_s, m.name, grid_path);
	return EXIT_OK;
}
