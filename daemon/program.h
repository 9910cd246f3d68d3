/*
 * program.h — the G-code a job streams, built by the daemon itself from the
 * job's plan.
 *
 * The planner child writes plan.json, but the child decoded an untrusted
 * image, so nothing it wrote is streamed as it is: the daemon loads the
 * plan, checks it with plan_check_manufacturable(), and generates the
 * program (planner/gcode.h) for the configured machine profile and
 * dialect. The same call with first_pit > 0 makes the program that resumes
 * a stopped job at its first pit not confirmed as drilled.
 */
#ifndef PITMILL_DAEMON_PROGRAM_H
#define PITMILL_DAEMON_PROGRAM_H

#include "daemon/daemon.h"
#include "planner/output/gcode.h"

/* Builds the job's program from pit `first_pit` on; fills the job's pit
 * count. -EDOM when the plan is not manufacturable. */
int job_program_build(daemon_t *d, job_t *job, size_t first_pit, gcode_program_t *ret, char *err, size_t errsz);
/* The program's options from [machine]: gcode_options_init()'s, then
 * dialect and the numeric options (retract, safe_height, long_move, peck,
 * dwell, plunge_feed, spindle_rpm), checked by name, range and safe_height
 * >= retract; the error names the line and key. */
int daemon_gcode_options(const daemon_config_t *cfg, gcode_options_t *o, char *err, size_t errsz);
/* One such key into o: 0, -ENOENT for a key that is not one, -EINVAL with
 * "KEY = ..." in msg. */
int daemon_gcode_key(gcode_options_t *o, const char *key, const char *value, char *msg, size_t msgsz);
/* [machine] profile = NAME|FILE, or NULL (GRBL's defaults). */
const char *daemon_machine_profile_name(const daemon_config_t *cfg);
/* That profile, loaded (default: GRBL's defaults). */
int daemon_machine_profile(const daemon_config_t *cfg, machine_t *ret, char *err, size_t errsz);

#endif
