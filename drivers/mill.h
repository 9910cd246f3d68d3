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
	MILL_EVENT_COMMAND_DONE,  /* a mill_command/home/unlock was answered: code 0 (ok) or its error */
} mill_event_kind_t;

typedef struct mill_event {
	mill_event_kind_t kind;
	mill_status_t status;     /* the latest status at the time of the event */
	size_t lines_executed;    /* of the current program */
	size_t line;              /* LINE_ERROR: the 0-based program line */
	int code;                 /* error or alarm code, error count for CHECK_DONE */
	const char *text;         /* human-readable explanation (valid during the callback) */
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
int mill_home(mill_t *m);      /* $H */
int mill_unlock(mill_t *m);    /* $X */
/* A single command outside a program (e.g. "G0 Z5"), queued like a line. */
int mill_command(mill_t *m, const char *line);

#endif
