/*
 * main.c — `pitmill-planner`, the program behind `pitmill plan`, `compare`,
 * `order`, `gcode`, `estimate`, `stl` and `calibrate`, and behind pitmilld's
 * planning of each job.
 *
 * It is the only program that links OpenImageIO (with the hundreds of
 * libraries Debian's build of it pulls in) and CGAL. Keeping them here keeps
 * the programs an operator leans on light: `pitmill hold` must reach the
 * mill in milliseconds, and pitmilld should not carry an image stack it
 * never calls. `pitmill` executes this program with the command line it was
 * given, so messages and exit statuses are the same as if it ran the
 * command itself; installed, it lives in PITMILL_LIBEXECDIR.
 */
#include "planner/cli/commands.h"
#include "common/log.h"
#include "common/macro.h"

#include <stdio.h>
#include <string.h>

static const struct {
	const char *name;
	int (*fn)(int argc, char **argv);
} commands[] = {
	{ "plan", cmd_plan },         { "compare", cmd_compare }, { "order", cmd_order },
	{ "gcode", cmd_gcode },       { "estimate", cmd_estimate }, { "stl", cmd_stl },
	{ "calibrate", cmd_calibrate }, { "probe", cmd_probe },     { "job", cmd_plan_job },
};

int main(int argc, char **argv)
{
	log_set_ident("pitmill");
	for (size_t i = 0; argc >= 2 && i < ARRAY_SIZE(commands); i++)
		if (!strcmp(argv[1], commands[i].name))
			return commands[i].fn(argc - 1, argv + 1);
	fprintf(stderr, "usage: pitmill-planner plan|compare|order|gcode|estimate|stl|probe|calibrate|job ARGS...\n"
			"(pitmill-planner is run by `pitmill` and pitmilld; `pitmill --help` lists the commands)\n");
	return EXIT_USAGE;
}
