/*
 * mill.h — the interface every mill driver implements (GRBL serial, file,
 * later LinuxCNC), and that both `pitmill send` and pitmilld drive.
 *
 * A driver is a non-blocking state machine. It never sleeps and never owns
 * a loop: the caller polls mill_fd() for mill_poll_events(), calls
 * mill_dispatch() when the fd is ready or the deadline from
 * mill_next_deadline() has passed, and receives everything that happens as
 * mill_event_t callbacks. That lets pitmilld put a driver on its sd-event
 * loop (an io source plus a timer) and `pitmill send` on a plain poll(),
 * with the same code underneath.
 *
 * Progress is what the machine has *executed*, never what it has merely
 * accepted: GRBL's `ok` means parsed and planned, so a driver derives
 * executed lines from status reports and planner fill (see docs/design.md,
 * "Progress"). `lines_executed` only grows within one program.
 *
 * All calls return 0 or a negative errno.
 */
#ifndef PITMILL_DRIVERS_MILL_H
#define PITMILL_DRIVERS_MILL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef enum mill_state {
	MILL_OFFLINE,     /* not connected */
	MILL_CONNECTING,  /* port open, waiting for banner / settings */
	MILL_IDLE,
	MILL_RUN,
	MILL_HOLD,        /* feed hold; see mill_status_t.hold_complete */
	MILL_ALARM,
	MILL_HOMING,
	MILL_CHECK,       /* check (dry-run) mode */
	MILL_DOOR,
	MILL_JOG,
	MILL_SLEEP,
} mill_state_t;

const char *mill_state_name(mill_state_t s);

typedef struct mill_status {
	mill_state_t state;
	bool hold_complete;      /* in MILL_HOLD: motion has stopped (GRBL Hold:0) */
	double mpos[3];          /* machine position, mm */
	double wpos[3];          /* work position, mm (mpos - work offset) */
	int planner_blocks_free; /* -1 when unknown */
	int rx_bytes_free;       /* -1 when unknown */
	double feed, spindle;    /* current feed (mm/min) and spindle speed (rpm) */
	int alarm;               /* last ALARM:N code, 0 if none */
} mill_status_t;

typedef enum mill_event_kind {
	MILL_EVENT_CONNECTED,     /* banner seen and settings read: ready */
	MILL_EVENT_STATE,         /* status.state (or hold phase) changed */
	MILL_EVENT_PROGRESS,      /* lines_executed grew */
	MILL_EVENT_DONE,          /* the program ran to its end and the machine is idle */
	MILL_EVENT_LINE_ERROR,    /* the controller rejected a line: line, code, text */
	MILL_EVENT_ALARM,         /* ALARM:N: code, text */
	MILL_EVENT_RESET,         /* the controller reset unexpectedly: everything in flight is lost */
	MILL_EVENT_STALLED,       /* no answer within the stall timeout while lines are outstanding */
	MILL_EVENT_DISCONNECTED,  /* EOF/EIO on the port, or the device went away */
	MILL_EVENT_CHECK_DONE,    /* a check-mode dry run finished: code = number of errors */
	MILL_EVENT_CANCELLED,     /* cancel finished: machine idle, position kept */
	MILL_EVENT_MESSAGE,       /* informational text from the controller ([MSG:...]) */
	MILL_EVENT_COMMAND_DONE,  /* a machine-control request finished (see mill_event_t.request):
				   * code 0, a GRBL error:N (> 0) or a negative errno; text says what */
	MILL_EVENT_PROBE,         /* mill_probe() finished: code 0 and probe[] on contact (after the
				   * retract), else a negative errno (see mill_probe) */
} mill_event_kind_t;

/* Which request a COMMAND_DONE (or PROBE) answers: requests are answered in
 * the order they were made, except a spindle stop, which acts through
 * real-time bytes and may overtake queued lines. */
typedef enum mill_request {
	MILL_REQUEST_COMMAND,     /* mill_command() */
	MILL_REQUEST_HOME,        /* mill_home(): $H */
	MILL_REQUEST_UNLOCK,      /* mill_unlock(): $X */
	MILL_REQUEST_JOG,         /* mill_jog(): answered when GRBL accepted the jog, not when it ends */
	MILL_REQUEST_WORK_ZERO,   /* mill_set_work_zero(): answered once `$#` was read again */
	MILL_REQUEST_SPINDLE_STOP,/* mill_spindle_stop() */
	MILL_REQUEST_PROBE,       /* mill_probe(): only in MILL_EVENT_PROBE */
} mill_request_t;

typedef struct mill_event {
	mill_event_kind_t kind;
	mill_status_t status;     /* the latest status at the time of the event */
	size_t lines_executed;    /* of the current program */
	size_t line;              /* LINE_ERROR: the 0-based program line */
	int code;                 /* error or alarm code, error count for CHECK_DONE */
	const char *text;         /* human-readable explanation (valid during the callback); for
				   * ALARM GRBL's text alone, without "ALARM:N" (code has it) */
	mill_request_t request;   /* COMMAND_DONE, PROBE: which request this answers */
	double probe[3];          /* PROBE with code 0: the contact point, machine coordinates, mm */
} mill_event_t;

typedef void (*mill_event_fn)(void *userdata, const mill_event_t *ev);

typedef enum mill_stream_protocol {
	MILL_STREAM_COUNTING,     /* character counting against the controller's RX buffer */
	MILL_STREAM_RESPONSE,     /* send one line, wait for its answer */
} mill_stream_protocol_t;

typedef enum mill_dtr {
	MILL_DTR_KEEP,            /* leave DTR as the port opens it (resets many boards) */
	MILL_DTR_LOW,             /* drop DTR/RTS right after opening and keep them low */
} mill_dtr_t;

typedef struct mill_config {
	const char *driver;       /* "grbl", "file" */
	const char *device;       /* tty path (grbl) or output path (file) */
	int fd;                   /* >= 0: an already open port to adopt (fd store), else -1 */
	unsigned baud;            /* 115200 */
	mill_dtr_t dtr;
	mill_stream_protocol_t protocol;
	bool check_first;         /* dry-run the program in check mode before cutting */
	unsigned status_hz;       /* status poll rate, <= 5 */
	unsigned stall_timeout_ms;/* no reply for this long with lines outstanding -> STALLED */
	unsigned connect_timeout_ms;
	bool soft_reset_on_connect; /* send 0x18 if no banner arrives */
	char device_buf[256];     /* where mill_config_set() keeps "device"; used when device is NULL */
} mill_config_t;

void mill_config_defaults(mill_config_t *cfg);
/* Sets one [machine] key from its text form (driver, device, baud, dtr,
 * protocol, check, status_hz, stall_timeout). -EINVAL with a message in
 * `err` naming the key, the value and what is allowed; -ENOENT for a key
 * that is not a mill key. */
int mill_config_set(mill_config_t *cfg, const char *key, const char *value, char *err, size_t errsz);

/* What the controller reported about itself once connected. */
typedef struct mill_info {
	char firmware[64];        /* e.g. "Grbl 1.1h" */
	int planner_blocks;       /* from $I [OPT:...,blocks,rx] */
	int rx_buffer;            /* bytes */
	double max_rate[3];       /* $110-$112, mm/min */
	double accel[3];          /* $120-$122, mm/s^2 */
	double travel[3];         /* $130-$132, mm */
	double junction_deviation;/* $11, mm */
	bool soft_limits;         /* $20 */
	bool homing_enabled;      /* $22 */
	double steps_per_mm[3];   /* $100-$102 */
	double g54[3];            /* the G54 work offset from `$#`, mm */
	bool have_g54;
	bool reset_on_open;       /* the board's banner came unasked as the port opened: it (re)booted
				   * (power-up, a DTR pulse), so its machine position starts from zero */
} mill_info_t;

typedef struct mill mill_t;

int mill_open(const mill_config_t *cfg, mill_event_fn on_event, void *userdata, mill_t **ret);
void mill_close(mill_t *m);

int mill_fd(const mill_t *m);               /* -1 when the driver has nothing to poll */
short mill_poll_events(const mill_t *m);    /* POLLIN, plus POLLOUT while it has bytes to write */
uint64_t mill_next_deadline(const mill_t *m); /* CLOCK_MONOTONIC usec, UINT64_MAX if none */
int mill_dispatch(mill_t *m, uint64_t now_usec);

/* One turn of a plain poll() loop, for callers without an event loop of
 * their own (`pitmill send`, tests, benchmarks): waits at most timeout_ms for
 * the port, `extra_fd` (if >= 0) or the driver's deadline, then dispatches.
 * Returns extra_fd's revents (0 if it is not ready) or a negative errno. */
int mill_poll_once(mill_t *m, int extra_fd, int timeout_ms);

const mill_status_t *mill_status(const mill_t *m);
const mill_info_t *mill_info(const mill_t *m);

/* Streams `n_lines` lines (copied; real-time characters are stripped). With
 * check_first the program is first run through check mode; cutting starts
 * only if that reports no error. */
int mill_start(mill_t *m, const char *const *lines, size_t n_lines);
int mill_hold(mill_t *m);      /* feed hold, sent at once */
int mill_resume(mill_t *m);    /* cycle start; -EAGAIN until the hold has completed */
int mill_cancel(mill_t *m);    /* hold -> wait for stop -> soft reset -> idle, position kept */

/*
 * Machine control. Each request is refused at once with a negative errno
 * (and a log line saying why) when no controller is connected (-ENOTCONN),
 * while a program streams or is being checked (-EBUSY), or when the
 * arguments are wrong (-EINVAL); mill_hold(), mill_cancel(), mill_jog_cancel()
 * and mill_spindle_stop() are never refused while connected. Otherwise it is
 * answered by one MILL_EVENT_COMMAND_DONE (PROBE for mill_probe) once the
 * controller confirms: code 0, or GRBL's error:N (code N, text GRBL's
 * message), or a negative errno. A rejected request is no LINE_ERROR: that
 * event is for program lines.
 *
 * GRBL accepts $X and $H in Alarm (and everywhere else only in Idle): they
 * are sent whatever the state, and GRBL's answer is the answer.
 */
int mill_home(mill_t *m);      /* $H; answered when homing is over (GRBL answers it then) */
int mill_unlock(mill_t *m);    /* $X */
/* A single command outside a program (e.g. "G0 Z5"), queued like a line. */
int mill_command(mill_t *m, const char *line);

/*
 * Jogs (GRBL 1.1 `$J=G21 G91|G90 X.. Y.. Z.. F..`) the axes in `axes_mask`
 * (bit 0 X, bit 1 Y, bit 2 Z) to `target` (work coordinates) or, with
 * `relative`, by `target`, at `feed_mm_min`. Only from Idle or Jog (jogs
 * queue behind each other). Before the first WCO report an absolute target
 * goes in machine coordinates (G53) instead, as the work offset is unknown. The jog never leaves the machine's envelope:
 * GRBL's machine coordinates run from -$13x to 0 on each axis (GRBL puts
 * machine zero at the homed end and the travel below it, whatever the homing
 * direction, unless built with HOMING_FORCE_SET_ORIGIN); a target past an
 * end is clipped to it, and the COMMAND_DONE text says so ("clipped to the
 * envelope: ..."); a jog that cannot move at all (every axis already at the
 * end it heads for) is refused with -ERANGE. Relative jogs count from where
 * the jogs already queued end. Until the machine is homed, machine
 * coordinates start wherever it was powered up, and so does the envelope.
 * A continuous jog is a long one that the caller cancels.
 */
int mill_jog(mill_t *m, const double target[3], unsigned axes_mask, bool relative, double feed_mm_min);
/* Jog cancel (real-time 0x85), sent at once: the jog decelerates to a stop,
 * GRBL flushes its jog blocks, and STATE reports the return to Idle. Jogs not
 * yet sent are dropped (no event), and one still in GRBL's receive buffer is
 * cancelled again once GRBL has taken it. Ignored by GRBL when not jogging. */
int mill_jog_cancel(mill_t *m);
/*
 * Touches off Z: G38.2 down by at most `max_travel_mm` (clipped to the
 * envelope) at `feed_mm_min`; on contact ([PRB:x,y,z:1]) Z rises by
 * `retract_mm` (G0, clipped to Z's top), and the modal state GRBL had
 * before (distance mode, units, plane, coordinate system, from `$G`) is set
 * again. The probe and retract targets go as absolute work coordinates
 * (`G21 G90 G38.2 Z..`, not G91 as in a hand-typed touch-off): a failed
 * probe leaves GRBL in Alarm with the modal state the probe line set, and
 * G90 G21 is what pitmill's programs assume, where a G91 left behind would
 * make the next absolute move relative. Only from Idle, and once the work
 * offset is known (-EAGAIN before the first WCO report). MILL_EVENT_PROBE
 * then carries code 0 and the contact point in probe[] (machine
 * coordinates); without contact GRBL raises ALARM:5 (code -ENOENT), with the
 * probe touching before it moved ALARM:4 (-EIO); the PROBE event comes just
 * before that ALARM event, and the controller stays in Alarm ($X to go on).
 * A GRBL error for a probe line is -EINVAL with its text; a reset,
 * disconnect, cancel or another alarm meanwhile is -ECANCELED. The feed (F)
 * stays what the probe set.
 */
int mill_probe(mill_t *m, double max_travel_mm, double feed_mm_min, double retract_mm);
/*
 * Sets the G54 work zero (G10 L20 P1) so that the current position becomes
 * `value` in work coordinates on the axes in `axes_mask`; then `$G` and `$#`
 * are read again, so mill_info()->g54 and the status' wpos are current (not
 * waiting for GRBL's next WCO report) when COMMAND_DONE arrives. Only from
 * Idle.
 */
int mill_set_work_zero(mill_t *m, unsigned axes_mask, const double value[3]);
/*
 * Stops the spindle, whatever the controller is doing, and answers
 * COMMAND_DONE (MILL_REQUEST_SPINDLE_STOP) once a status report shows it
 * stopped (FS: speed 0), or a negative errno if it cannot be:
 *   Idle         M5.
 *   Hold         GRBL takes no M5 while a held program waits (M5 waits for
 *                the planner to run empty), so its spindle-stop override,
 *                real-time 0x9E, which acts only in Hold, once the hold has
 *                completed. It toggles, so it is sent once per hold, and
 *                only while the spindle turns; cycle start (~) restores the
 *                spindle, and GRBL waits for it to spin up before moving.
 *   Run, Jog     a feed hold first (GRBL ignores 0x9E in motion: a jog's
 *                hold ends it, Idle then M5), then as in Hold: the machine
 *                stays held with the spindle stopped.
 *   Alarm        GRBL stops the spindle with every limit alarm and reset; if
 *                a report still shows it turning (a probe alarm keeps it),
 *                a soft reset, which from the standstill of an alarm keeps
 *                the position and leaves the controller in Alarm.
 *   Door, Sleep  GRBL has stopped it: confirmed by the next report.
 * While a program runs, the stop holds it: the caller resumes or cancels.
 */
int mill_spindle_stop(mill_t *m);

#endif
