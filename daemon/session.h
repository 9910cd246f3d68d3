/*
 * session.h — the machine session: the one mill pitmilld drives, and the
 * one job it serves.
 *
 * The session owns the mill driver (drivers/mill.h) on the daemon's loop,
 * streams a planned job's program, turns driver events into job states
 * (running, held, completed, failed, stopped) and journals every pit the
 * machine has executed into the job's pits.log. It starts a job only when
 * the scheduler asks (session_start_next) and the machine is idle.
 */
#ifndef PITMILL_DAEMON_SESSION_H
#define PITMILL_DAEMON_SESSION_H

#include "daemon/daemon.h"

#include <jansson.h>
#include <stdbool.h>

int session_new(daemon_t *d, session_t **ret);
void session_free(session_t *m);
/* [machine] changed (reload): applied when no job is on the machine. */
void session_reconfigure(daemon_t *d);
/* Whether [machine] (driver, device, policy, program options, profile
 * file) is usable: checked before a configuration is taken, at start and
 * on reload, so a bad value never reaches an accepted job. */
int session_check_config(const daemon_config_t *cfg, char *err, size_t errsz);

/* Starts `job` (or the first startable planned job when NULL) if the
 * machine is free. `operator` says a person asked, which overrides
 * autostart (not a paused queue: the caller unpauses first). */
void session_start_next(daemon_t *d, job_t *job, bool operator);
/* Whether a planned job can start on the machine: 0 now; 1 once the
 * machine gets ready by itself (connected, idle: `why` says what it waits
 * for); negative (-ENODEV no machine, -EBUSY another job on it) if never
 * without someone acting first, `why` saying what. */
int session_can_start(daemon_t *d, char *why, size_t whysz);
int session_hold(daemon_t *d, char *err, size_t errsz);
int session_resume(daemon_t *d, char *err, size_t errsz);
/* Continues a stopped job from its first pit not confirmed as drilled,
 * after the recovery sequence: a controller that lost its position is
 * homed ($H) when homing is enabled, or else unlocked only when the
 * operator says the machine was not moved (`machine_unmoved`; -EPERM
 * without it); the job's work offset is restored; then the program (safe
 * height, spindle, pits) starts. */
int session_restart(daemon_t *d, job_t *job, bool machine_unmoved, char *err, size_t errsz);
/* Cancels the job on the machine; the job becomes cancelled once the
 * machine has stopped. */
int session_cancel(daemon_t *d, char *err, size_t errsz);
/* SIGTERM: brings a running job to a safe hold, persisted as stopped.
 * Returns true when the daemon may exit now, false when the hold is
 * still decelerating (the session calls sd_event_exit itself then). */
bool session_shutdown(daemon_t *d);

json_t *session_status_json(daemon_t *d);
/* [spindle] driver = modbus: the session starts and stops the VFD, so
 * programs carry no M3/M5. */
bool session_drives_spindle(daemon_t *d);
/* The VFD: commanded and actual rpm, at speed, fault, link ({driver:none}
 * without one). */
json_t *session_spindle_json(daemon_t *d);

#endif
