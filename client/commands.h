/*
 * commands.h — the subcommands of `pitmill`.
 *
 * Each group lives in its own file (cmd_daemon.c, cmd_send.c, ...) and
 * defines the functions below; client/main.c only dispatches. The planner
 * commands are not here: `pitmill` executes pitmill-planner for them
 * (planner/cli/commands.h).
 *
 * Every command returns the process exit status (common/exit_status.h).
 */
#ifndef PITMILL_CLIENT_COMMANDS_H
#define PITMILL_CLIENT_COMMANDS_H

#include "common/exit_status.h"

#define PITMILL_COMMAND(name) int name(int argc, char **argv)

/* mill: client/cmd_send.c */
PITMILL_COMMAND(cmd_send);
/* surface probing: client/cmd_surface.c */
PITMILL_COMMAND(cmd_surface);
/* usb: client/cmd_devices.c */
PITMILL_COMMAND(cmd_devices);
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
