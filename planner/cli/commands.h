/*
 * commands.h — the commands of `pitmill-planner`, the one program that links
 * the image stack (OpenImageIO) and CGAL.
 *
 * `pitmill plan|compare|order|gcode|estimate|stl|calibrate` execute this
 * program with the same arguments (client/main.c), so the light `pitmill`
 * commands — hold, status, submit — start in milliseconds; pitmilld executes
 * its `job` command to plan each submitted image in a fresh, limited
 * process (daemon/plan_job.c). Each returns the process exit status
 * (common/exit_status.h).
 */
#ifndef PITMILL_PLANNER_CLI_COMMANDS_H
#define PITMILL_PLANNER_CLI_COMMANDS_H

#include "common/exit_status.h"

/* planner/cli/cmd_plan.c */
int cmd_plan(int argc, char **argv);
int cmd_compare(int argc, char **argv);
/* planner/cli/cmd_toolpath.c */
int cmd_order(int argc, char **argv);
int cmd_gcode(int argc, char **argv);
int cmd_estimate(int argc, char **argv);
int cmd_stl(int argc, char **argv);
/* planner/cli/cmd_probe.c */
int cmd_probe(int argc, char **argv);
/* planner/cli/cmd_calibrate.c */
int cmd_calibrate(int argc, char **argv);
/* planner/cli/cmd_job.c: pitmilld's planning of one spooled job */
int cmd_plan_job(int argc, char **argv);

#endif
