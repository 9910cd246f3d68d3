/*
 * session_internal.h — what the files of the machine session share.
 *
 * The session (session.h) is one object, split by concern into files that
 * each own one part of it, the way drivers/grbl*.c keep one machine concern
 * per file:
 *
 *   session.c          the driver on the loop, driver events mapped to the
 *                      other files, open/close/reconfigure, status
 *   session_config.c   [machine] parsed into the driver's and pitmilld's keys
 *   job_run.c          a job on the machine: start, stream, hold, the one
 *                      end-of-job path (its transitions in one table),
 *                      the operator's hold/resume/cancel, shutdown
 *   journal.c          pits.log: executed pits, fsync'd, whole lines only
 *   recovery.c         bringing a stopped job back ($H/$X, work offset, Idle)
 *                      and what a controller that (re)connects tells it
 *   spindle_seq.c      the Modbus VFD sequenced around the stream
 *   usb_hotplug.c      device = usb:VID:PID: the tty found again at every open
 *   machine_control.c  the operator's requests between jobs (unlock, home, ...)
 *
 * Only these files include this header; the rest of the daemon sees
 * session.h.
 */
#ifndef PITMILL_DAEMON_SESSION_INTERNAL_H
#define PITMILL_DAEMON_SESSION_INTERNAL_H

#include "daemon/session.h"
#include "drivers/mill.h"
#include "drivers/spindle.h"
#include "drivers/usb.h"
#include "planner/output/gcode.h"

#include <sys/types.h>

/* A lost port is reopened this often. */
#define SESSION_RECONNECT_USEC (3 * 1000000ull)

/* pits.log of the job on the machine (journal.c). */
typedef struct journal {
	int fd;
	off_t len;                  /* bytes of whole lines in it */
	size_t next_pit;            /* the first pit not journaled yet */
	unsigned generation;        /* one per open: a sync that reports after a close is ignored */
	int sync_error;             /* an fdatasync on the writer thread failed (journal_progress tells) */
} journal_t;

/* Z touch-off onto a touch plate (machine_control.c): [machine] probe_*. */
typedef struct touch_off {
	double thickness;           /* the touch plate, mm; 0: not configured, no probe */
	double feed, travel, retract;
} touch_off_t;

/* The [machine] keys that are pitmilld's, not the driver's (session_config.c). */
typedef struct machine_policy {
	bool auto_resume;
	uint64_t homing_timeout_usec;
	touch_off_t probe;
	double jog_feed;             /* mm/min, when a jog names none */
	bool via_usb;                /* device = usb:VID:PID[:SERIAL] */
	usb_match_t usb;
} machine_policy_t;

enum spin_wait {
	SPIN_WAIT_NONE,
	SPIN_WAIT_START,    /* AT_SPEED starts the stream */
	SPIN_WAIT_RESUME,   /* AT_SPEED releases the feed hold */
};

enum recover_step {
	RECOVER_NONE,
	RECOVER_HOMING,     /* $H sent: its `ok` comes when homing is done */
	RECOVER_UNLOCK,     /* $X sent */
	RECOVER_OFFSET,     /* G10 L2 P1 sent: the job's work offset */
	RECOVER_IDLE,       /* waiting for a report of Idle, then the job starts */
};

/* Every way a job leaves the machine (job_run.c, run_end). */
typedef enum job_end {
	END_COMPLETED,
	END_FAILED,
	END_CANCELLED,
	END_STOPPED_FAULT,         /* alarm, reset, stall, spindle, a failed resume */
	END_STOPPED_DISCONNECT,    /* the controller's port went away */
	END_STOPPED_SHUTDOWN,      /* SIGTERM/SIGINT held it */
	_END_MAX,
} job_end_t;

/* The operator's request the controller is working on (machine_control.c). */
struct machine_op {
	machine_action_t action;
	unsigned commands_left;     /* COMMAND_DONE still awaited */
	bool await_idle;            /* jog_stop: answered once the controller reports Idle */
	bool await_probe;           /* probe: MILL_EVENT_PROBE, then the work zero */
	double contact[3];          /* probe: where it touched, machine coordinates */
	machine_answer_fn answer;   /* NULL: none pending */
	void *owner;                /* NULL once the client is gone */
	json_t *id;
	sd_event_source *settle;    /* confirmed: waiting for fresh status reports */
};

struct session {
	daemon_t *d;
	mill_config_t cfg;
	bool enabled;
	mill_t *mill;
	bool connected;
	int io_fd;
	sd_event_source *io, *timer, *kick, *reconnect, *shutdown_timer;

	job_t *job;                 /* the job being streamed */
	gcode_program_t prog;
	char *lines_text;           /* prog.text with NULs for newlines */
	const char **lines;
	journal_t journal;
	uint64_t state_saved_usec;
	bool cancelling;
	char fail_reason[256];      /* a cancel that is really a failure */
	bool shutting_down;
	bool shutdown_spindle;      /* shutting down: the reset that stops the spindle is awaited */

	spindle_t *spindle;         /* [spindle] driver = modbus, else NULL */
	char spindle_map[16];       /* the map it was opened with */
	sd_event_source *spindle_io;
	bool streaming;             /* the job's program is on the mill (mill_start done) */
	enum spin_wait spin_wait;
	bool cutting;               /* last told to spindle_set_cutting */
	bool spindle_link_lost;     /* COMM_LOST without COMM_RESTORED yet: no job starts */

	bool reconfigure_pending;   /* a reload came while a job was on the machine */
	unsigned operator_job;      /* a planned job resumed before the machine was ready, or 0 */

	/* device = usb:VID:PID[:SERIAL] (usb_hotplug.c) */
	bool via_usb;
	usb_match_t usb;
	char usb_tty[64];
	usb_monitor_t *usb_monitor;
	sd_event_source *usb_io;

	bool auto_resume;
	uint64_t homing_timeout_usec;
	touch_off_t probe;
	double jog_feed;
	void *jog_owner;            /* the client whose continuous jog runs, or NULL */

	/* The recovery sequence of a resume, before the job streams again. */
	job_t *rec_job;
	enum recover_step rec_step;
	sd_event_source *homing_timer;

	struct machine_op op;
};

/* session.c */
uint64_t session_now(session_t *s);
/* Re-arms the driver's io source and timer: after every call into it. */
void session_rearm(session_t *s);
/* Lets the scheduler look again, from the loop (never inside a driver callback). */
void session_kick(session_t *s);
void session_schedule_reconnect(session_t *s);
int session_need_machine(session_t *s, char *err, size_t errsz);
bool session_machine_ready(const session_t *s);
/* [job] plate_cycle applies: on, and a machine that cuts plates (not the file driver). */
bool session_plate_cycle(const session_t *s);

/* session_config.c: [machine] into a mill config and the policy. */
int machine_config(const daemon_config_t *cfg, mill_config_t *mc, bool *enabled, machine_policy_t *pol, char *err,
		   size_t errsz);

/* job_run.c */
int run_start(session_t *s, job_t *job, size_t first_pit, char *err, size_t errsz);
/* AT_SPEED for a job that waited: its program goes to the mill. */
void run_begin_stream(session_t *s);
/* Executed lines: journaled, progress told. */
void run_progress(session_t *s, size_t lines_executed);
/* Feed hold, then the spindle stops; the queue waits for an operator. */
void run_hold(session_t *s, const char *reason);
/* The job on the machine (or the one being brought back) leaves it. */
void run_end(session_t *s, job_end_t how, const char *reason);
/* run_end for a stop whose reason is formatted. */
void run_stop(session_t *s, job_end_t how, const char *fmt, ...) _printf_(3, 4);
/* SIGTERM's hold completed (or timed out): the job is stopped, the spindle
 * stopped, and the daemon leaves. */
void run_finish_shutdown(session_t *s);
void run_release_program(session_t *s);
/* Shutting down: the spindle stop answered. */
void run_shutdown_spindle_stopped(session_t *s, const mill_event_t *ev);
/* Shutting down and still waiting: a job to hold, or the spindle to stop. */
bool session_shutdown_waits(const session_t *s);

/* journal.c */
int journal_open(journal_t *j, const char *spool, unsigned job_id, size_t first_pit, char *err, size_t errsz);
void journal_close(journal_t *j);
/* Appends the pits of `prog` whose completing line has executed; a pit not
 * written is tried again on the next call. */
int journal_progress(journal_t *j, const gcode_program_t *prog, size_t lines_executed);

/* recovery.c */
void recovery_end(session_t *s);
/* The controller answered a recovery step's command. */
void recovery_command_done(session_t *s, const mill_event_t *ev);
/* The controller reports Idle. */
void recovery_idle(session_t *s);
/* A hold or cancel while the machine is being brought back. */
void recovery_interrupt(session_t *s, job_state_t state, const char *reason);
/* The controller connected: a stopped job learns what that means for it. */
void recovery_controller_came_back(session_t *s);

/* spindle_seq.c */
int spindle_seq_open(session_t *s);
void spindle_seq_close(session_t *s);
/* Starts the spindle at the program's speed; `then` is what AT_SPEED does. */
int spin_up(session_t *s, enum spin_wait then, char *err, size_t errsz);
/* The job leaves the machine: the VFD stops and the sequencing forgets it. */
void spindle_off(session_t *s);
/* The executing line is a plunge or not: told to the load monitor. */
void spindle_tell_cutting(session_t *s, size_t lines_executed);

/* machine_control.c */
bool machine_control_busy(const session_t *s);
/* The controller answered one of the request's commands. */
void machine_control_command_done(session_t *s, const mill_event_t *ev);
/* An alarm, a reset, a lost port: the pending request fails with `why`. */
void machine_control_abort(session_t *s, const char *why);
/* MILL_EVENT_PROBE: the touch-off's contact, or why there was none. */
void machine_control_probe_done(session_t *s, const mill_event_t *ev);
/* The controller reports `state`: a jog that ended, a jog stop answered. */
void machine_control_state(session_t *s, mill_state_t state);

/* usb_hotplug.c */
int usb_resolve_device(session_t *s);
void usb_hotplug_open(session_t *s);
void usb_hotplug_close(session_t *s);

#endif
