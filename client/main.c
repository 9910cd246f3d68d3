/*
 * main.c — `pitmill`, the client of pitmilld and the offline tool.
 *
 * Offline commands (plan, order, gcode, estimate, stl, send, calibrate,
 * devices) run the planner and driver libraries in this process; the others
 * talk to pitmilld over its Unix socket. This file only dispatches.
 */
#include "client/commands.h"
#include "common/log.h"

#include <stdio.h>
#include <string.h>

struct command {
	const char *name;
	int (*fn)(int argc, char **argv);
	const char *summary;
};

static const struct command commands[] = {
	{ "plan", cmd_plan, "IMAGE -o PLAN.json   place pits for an image" },
	{ "compare", cmd_compare, "IMAGE              compare placement and depth methods" },
	{ "order", cmd_order, "PLAN.json -o PLAN.json   reorder the pits for a short drilling path" },
	{ "gcode", cmd_gcode, "PLAN.json -o OUT.nc   write RS274 G-code" },
	{ "estimate", cmd_estimate, "PLAN.json|OUT.nc   estimate machine time" },
	{ "stl", cmd_stl, "PLAN.json -o plate.stl   write the plate as a binary STL" },
	{ "send", cmd_send, "PROGRAM.nc --device TTY   stream a program to a controller" },
	{ "devices", cmd_devices, "                   list USB controllers and their ttys" },
	{ "calibrate", cmd_calibrate, "pattern|measure ...   make a material table" },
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
		fprintf(f, "  %-10s %s%s\n", commands[i].name, commands[i].summary,
			commands[i].fn ? "" : "   [not available in this build]");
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
		if (!commands[i].fn) {
			fprintf(stderr, "pitmill: '%s' is not available in this build of pitmill yet\n", argv[1]);
			return EXIT_FAILED;
		}
		return commands[i].fn(argc - 1, argv + 1);
	}
	fprintf(stderr, "pitmill: unknown command '%s'\n", argv[1]);
	usage(stderr);
	return EXIT_USAGE;
}
