/*
 * probe.h — the program that measures a plate's surface before it is cut.
 *
 * GRBL's G38.2 feeds the tool (or a probe pin) down until it touches the
 * work, then reports where: `[PRB:x,y,z:1]`. Done on a grid over the drilled
 * area, that gives the height map (heightmap.h) from which each pit is
 * measured and over which the tool hops. The program visits the grid's
 * nodes row by row, turning at each row's end (serpentine), rises to
 * `probe_height` above the nominal surface between nodes — the surface is
 * not known yet, so that height is the only clearance there is — and probes
 * at most `probe_depth` below the nominal surface: a node that does not touch
 * by then is an alarm on the controller, never a crash into the plate.
 */
#ifndef PITMILL_PLANNER_PROBE_H
#define PITMILL_PLANNER_PROBE_H

#include "planner/machine.h"
#include "planner/output/estimate.h"
#include "planner/output/heightmap.h"
#include "planner/plan.h"

#include <stddef.h>

typedef struct probe_options {
	double probe_height;  /* mm above the nominal surface between nodes */
	double probe_depth;   /* mm below it where a probe gives up */
	double probe_feed;    /* mm/min */
	double safe_height;   /* mm above the nominal surface at start and end */
	int work_offset;      /* 54..59 */
} probe_options_t;

void probe_options_init(probe_options_t *o);

/* The options `pitmill probe` and `pitmill surface` both take, one table:
 * --probe-height, --probe-depth, --probe-feed. The long options to put in a
 * getopt table (values PROBE_OPTION_BASE + 0..2), and the one that parses
 * them: 0, or -EINVAL after cli_error()'s message naming the option, the
 * value and the range. */
#define PROBE_OPTION_BASE 0x200
#define PROBE_LONGOPTS                                                          \
	{ "probe-height", required_argument, NULL, PROBE_OPTION_BASE + 0 },     \
	{ "probe-depth", required_argument, NULL, PROBE_OPTION_BASE + 1 },      \
	{ "probe-feed", required_argument, NULL, PROBE_OPTION_BASE + 2 }
#define PROBE_OPTION(c) ((c) >= PROBE_OPTION_BASE && (c) < PROBE_OPTION_BASE + 3)
int probe_option_set(probe_options_t *o, const char *command, int c, const char *value);

/* A grid of nodes over the drilled area [x0, x1] x [y0, y1] (plate mm),
 * about `step` mm apart (at least 2 x 2 nodes), every height 0. */
int probe_grid_for_area(heightmap_t *ret, double x0, double y0, double x1, double y1, double step);
/* The same over the bounding box of the plan's drilled pits (a single row
 * or column widened to 1 mm), so every pit lies on the map: -ENOENT when no
 * pit is drilled, -EINVAL for more than HEIGHTMAP_MAX_NODES nodes. */
int probe_grid_for_plan(heightmap_t *ret, const plan_t *plan, double step);

/* The probing program for `grid`'s nodes, in plate coordinates with the
 * origin at the plate's corner: '\n'-terminated GRBL lines (malloc'd),
 * and its estimated time on `m` from the machine's start. */
int probe_program(const heightmap_t *grid, const machine_t *m, const probe_options_t *o, char **ret_text,
		  size_t *ret_len, estimate_t *ret_estimate, char *err, size_t errsz);

#endif
