/*
 * commands.h — the subcommands of `pitmill`.
 *
 * Each group lives in its own file (cmd_plan.c, cmd_toolpath.c, ...) and
 * defines the functions below; client/main.c only dispatches. A command is
 * declared weak so that `pitmill` still builds while a group is being
 * written; main.c then says plainly that the command is not available.
 *
 * Every command returns the process exit status (docs/man/pitmill.1):
 */
#ifndef PITMILL_CLIENT_COMMANDS_H
#define PITMILL_CLIENT_COMMANDS_H

enum {
	EXIT_OK = 0,          /* done */
	EXIT_FAILED = 1,      /* the operation failed (message on stderr) */
	EXIT_USAGE = 2,       /* bad command line */
	EXIT_NO_DAEMON = 3,   /* cannot reach pitmilld */
	EXIT_DENIED = 4,      /* pitmilld refused: not permitted */
	EXIT_JOB_FAILED = 5,  /* with --wait: the job failed or was cancelled */
	EXIT_INTERRUPTED = 6, /* stopped by the user (Ctrl-C), machine left safe */
};

#define PITMILL_COMMAND(name) int name(int argc, char **argv) __attribute__((weak))

/* planner: client/cmd_plan.c */
PITMILL_COMMAND(cmd_plan);
PITMILL_COMMAND(cmd_compare);
/* toolpath: client/cmd_toolpath.c */
PITMILL_COMMAND(cmd_order);
PITMILL_COMMAND(cmd_gcode);
PITMILL_COMMAND(cmd_estimate);
PITMILL_COMMAND(cmd_stl);
/* mill: client/cmd_send.c */
PITMILL_COMMAND(cmd_send);
/* usb: client/cmd_devices.c */
PITMILL_COMMAND(cmd_devices);
/* calibration: client/cmd_calibrate.c */
PITMILL_COMMAND(cmd_calibrate);
/* daemon: client/cmd_daemon.c */
PITMILL_COMMAND(cmd_submit);
PITMILL_COMMAND(cmd_jobs);
PITMILL_COMMAND(cmd_job);
PITMILL_COMMAND(cmd_status);
PITMILL_COMMAND(cmd_watch);
PITMILL_COMMAND(cmd_hold);
PITMILL_COMMAND(cmd_resume);
PITMILL_COMMAND(cmd_cancel);
PITMILL_COMMAND(cmd_approve);
PITMILL_COMMAND(cmd_move);
PITMILL_COMMAND(cmd_preview);
PITMILL_COMMAND(cmd_ready);
PITMILL_COMMAND(cmd_machine);

#endif
