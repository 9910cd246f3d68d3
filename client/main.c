/*
 * main.c — `pitmill`, the client of pitmilld and the offline tool.
 *
 * The planner commands (plan, compare, order, gcode, estimate, stl,
 * calibrate) execute pitmill-planner, the one program that links the image
 * stack and CGAL, with the same arguments: its messages and exit status are
 * theirs. `send` and `devices` run the drivers in this process; the others
 * talk to pitmilld over its Unix socket. So `pitmill hold` loads a handful of
 * libraries, not hundreds, and reaches the mill in milliseconds. This file
 * only dispatches.
 */
#include "client/commands.h"
#include "common/log.h"
#include "common/planner_program.h"

#include <errno.h>
#include <limits.h>
#include <unistd.h>

#include <stdio.h>
#include <string.h>

struct command {
	const char *name;
	int (*fn)(int argc, char **argv);   /* NULL: run by pitmill-planner */
	const char *summary;
};

static const struct command commands[] = {
	{ "plan", NULL, "IMAGE -o PLAN.json   place pits for an image" },
	{ "compare", NULL, "IMAGE              compare placement and depth methods" },
	{ "order", NULL, "PLAN.json -o PLAN.json   reorder the pits for a short drilling path" },
	{ "gcode", NULL, "PLAN.json -o OUT.nc   write RS274 G-code" },
	{ "estimate", NULL, "PLAN.json|OUT.nc   estimate machine time" },
	{ "probe", NULL, "PLAN.json -o probe.nc --grid G.json   a program that probes the plate's surface" },
	{ "stl", NULL, "PLAN.json -o plate.stl   write the plate as a binary STL" },
	{ "send", cmd_send, "PROGRAM.nc --device TTY   stream a program to a controller" },
	{ "surface", cmd_surface, "GRID.json --device TTY -o MAP.json   probe the plate at every node of a grid" },
	{ "devices", cmd_devices, "                   list USB controllers and their ttys" },
	{ "calibrate", NULL, "pattern|measure ...   make a material table" },
	{ "submit", cmd_submit, "IMAGE [--wait]      submit a job to pitmilld" },
	{ "jobs", cmd_jobs, "                   list jobs" },
	{ "job", cmd_job, "ID                  show one job" },
	{ "status", cmd_status, "                   machine and current job" },
	{ "watch", cmd_watch, "                   follow events" },
	{ "hold", cmd_hold, "                   feed-hold the running job" },
	{ "resume", cmd_resume, "                   resume the held or stopped job" },
	{ "cancel", cmd_cancel, "ID                 cancel a job" },
	{ "approve", cmd_approve, "ID                approve a planned job" },
	{ "move", cmd_move, "ID POSITION         reorder the queue" },
	{ "preview", cmd_preview, "ID -o P.png       fetch a job's preview" },
	{ "ready", cmd_ready, "                   a fresh plate is loaded: the next job may start" },
	{ "machine", cmd_machine, "unlock|home|goto|zero|spindle   set the machine up between jobs" },
};

static void usage(FILE *f)
{
	fprintf(f, "usage: pitmill COMMAND [ARGS...]   (pitmill COMMAND --help for its options)\n\ncommands:\n");
	for (size_t i = 0; i < ARRAY_SIZE(commands); i++)
		fprintf(f, "  %-10s %s\n", commands[i].name, commands[i].summary);
}

/* `pitmill plan ...` becomes `pitmill-planner plan ...` in this process. */
static int run_planner(char **argv)
{
	char path[PATH_MAX];
	int r = planner_program_path(path, sizeof path);
	if (r < 0) {
		fprintf(stderr, "pitmill: '%s' needs pitmill-planner, which is not installed: looked for %s\n", argv[0],
			r == -ENOENT ? path : "a path that is too long");
		return EXIT_FAILED;
	}
	argv[-1] = (char *)PLANNER_PROGRAM_NAME;
	execv(path, argv - 1);
	fprintf(stderr, "pitmill: cannot run %s: %s\n", path, strerror(errno));
	return EXIT_FAILED;
}

int main(int argc, char **argv)
{
	log_set_ident("pitmill");
	if (argc < 2) {
		usage(stderr);
		return EXIT_USAGE;
	}
	if (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h") || !strcmp(argv[1], "help")) {
		usage(stdout);
		return EXIT_OK;
	}
	for (size_t i = 0; i < ARRAY_SIZE(commands); i++) {
		if (strcmp(argv[1], commands[i].name))
			continue;
		return commands[i].fn ? commands[i].fn(argc - 1, argv + 1) : run_planner(argv + 1);
	}
	fprintf(stderr, "pitmill: unknown command '%s'\n", argv[1]);
	usage(stderr);
	return EXIT_USAGE;
}
