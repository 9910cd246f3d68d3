/*
 * session.h — the machine session: the one mill pitmilld drives, and the
 * one job it serves.
 *
 * The session owns the mill driver (drivers/mill.h) on the daemon's loop,
 * streams a planned job's program, turns driver events into job states
 * (running, held, completed, failed, stopped) and journals every pit the
 * machine has executed into the job's pits.log. It starts a job only when
 * the scheduler asks (session_start_next) and the machine is idle — and,
 * with the plate cycle, once an operator has confirmed a fresh plate after
 * the last job (session_plate_ready). The files it is made of are listed
 * in session_internal.h.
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
/* The plate cycle ([job] plate_cycle): an operator confirms that a fresh
 * plate is on the machine, and the next job may start. -EBUSY while a job
 * is on the machine (its plate is still in use). */
int session_plate_ready(daemon_t *d, char *err, size_t errsz);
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
/* One sentence: what the operator may do next (status "next"). */
void session_next_step(daemon_t *d, char *buf, size_t bufsz);
/* [spindle] driver = modbus: the session starts and stops the VFD, so
 * programs carry no M3/M5. */
bool session_drives_spindle(daemon_t *d);
/* The VFD: commanded and actual rpm, at speed, fault, link ({driver:none}
 * without one). */
json_t *session_spindle_json(daemon_t *d);

/* Machine control between jobs (machine_control.c): operator requests
 * answered once the controller has confirmed them. */
typedef enum machine_action {
	MACHINE_UNLOCK,     /* $X */
	MACHINE_HOME,       /* $H */
	MACHINE_JOG,        /* $J=: to a work position, by a distance, or on until jog_stop */
	MACHINE_JOG_STOP,   /* jog cancel: answered once the machine is Idle */
	MACHINE_GOTO,       /* G0 to a work position (safe height first) */
	MACHINE_ZERO,       /* G10 L20 P1: the current position becomes the given work coordinates */
	MACHINE_PROBE,      /* Z touch-off onto the touch plate, then Z work zero on the plate's surface */
	MACHINE_SPINDLE,    /* on at rpm, or off: a check */
	_MACHINE_ACTION_MAX,
} machine_action_t;

typedef struct machine_request {
	machine_action_t action;
	unsigned axes;          /* bit 0 X, bit 1 Y, bit 2 Z: which of target[] are given */
	double target[3];       /* goto, jog: work position (or distance, or direction); zero: the work
				 * coordinates here (usually 0) */
	bool relative;          /* jog: target is a distance */
	bool continuous;        /* jog: target's signs are the direction; on until jog_stop or disconnect */
	double feed;            /* jog: mm/min, 0 for [machine] jog_feed */
	bool spindle_on;
	double rpm;
} machine_request_t;

const char *machine_action_name(machine_action_t a);
int machine_action_from_name(const char *name, machine_action_t *ret);
/* The answer to a request: r = 0, or a negative errno with `text` saying
 * why (the controller's reason). `owner` and `id` are the caller's. */
typedef void (*machine_answer_fn)(daemon_t *d, void *owner, json_t *id, int r, const char *text);
/* Sends the request; `fn` answers it later (or at once when nothing is
 * awaited). A negative errno with `err` when it cannot even start: no
 * machine, a job on it, another request pending, alarm or door. */
int session_machine(daemon_t *d, const machine_request_t *req, machine_answer_fn fn, void *owner, const json_t *id,
		    char *err, size_t errsz);
/* The owner (a client) is gone: its request finishes unheard. */
void session_machine_forget(daemon_t *d, void *owner);

#endif
