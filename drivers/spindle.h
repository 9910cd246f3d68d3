/*
 * spindle.h — the spindle's variable-frequency drive, driven over Modbus
 * (libmodbus, RTU or TCP), as an object pitmilld can put on its event loop.
 *
 * Drilling unattended means the daemon owns the spindle: it starts it,
 * waits until it is at speed before the first plunge, stops it on every
 * stop path and notices when something is wrong — a drive trip, a lost
 * link, a broken bit or a jam. libmodbus calls block (up to their response
 * timeout), so a worker thread owns the Modbus context and does all the
 * talking; the caller never blocks. It polls spindle_fd() (an eventfd that
 * becomes readable when events are pending) and calls spindle_dispatch(),
 * which delivers the events in the caller's own thread. Commands
 * (spindle_start, spindle_stop, ...) only record what is wanted and wake
 * the worker.
 *
 * What each event means and what the worker does by itself:
 * - AT_SPEED: after spindle_start the output frequency has stayed within
 *   at_speed_tolerance of the command for settle_ms. No plunge before it.
 * - AT_SPEED_TIMEOUT: at_speed_timeout_ms passed without that.
 * - FAULT: the drive tripped (code and text). The worker clears the run
 *   command at once, so a fault reset can never restart the motor.
 * - COMM_LOST: a transaction failed `retries` times in a row (with
 *   backoff). The worker keeps reconnecting with backoff; the spindle is
 *   considered stopped from here on.
 * - COMM_RESTORED: the drive answers again. The worker's first write on the
 *   new link is a stop: a lost link always ends with the spindle stopped,
 *   and the daemon restarts it (and waits for AT_SPEED) when it resumes.
 * - BROKEN_BIT / JAM: the load monitor's verdict (drivers/spindle_load.h);
 *   reported only, since a jam needs the feed held before the spindle stops.
 * - STOPPED: after spindle_stop the output frequency has come down to zero.
 *
 * All calls return 0 or a negative errno.
 */
#ifndef PITMILL_DRIVERS_SPINDLE_H
#define PITMILL_DRIVERS_SPINDLE_H

#include "common/macro.h"
#include "drivers/spindle_load.h"
#include "drivers/vfd_map.h"

#include <stdbool.h>
#include <stddef.h>

typedef enum spindle_driver {
	SPINDLE_DRIVER_NONE,   /* the G-code's M3/M5 drive the spindle, if anything */
	SPINDLE_DRIVER_MODBUS,
} spindle_driver_t;

typedef enum spindle_transport {
	SPINDLE_TRANSPORT_RTU,
	SPINDLE_TRANSPORT_TCP,
} spindle_transport_t;

typedef struct spindle_config {
	spindle_driver_t driver;
	char map_name[16];            /* gs2 | wj200 | vfs11 | hy-gt | generic */
	vfd_map_t generic;            /* the map described by the generic keys */
	spindle_transport_t transport;
	char device[256];             /* RTU: tty path */
	unsigned baud;                /* 0: the map's default */
	char parity;                  /* 0: the map's default */
	unsigned data_bits;
	unsigned stop_bits;           /* 0: the map's default */
	unsigned slave;               /* 1..247 */
	char host[256];               /* TCP */
	unsigned port;
	double rpm_per_hz;            /* 0: max_rpm / max_hz */
	double max_rpm, max_hz;       /* 0: unset */
	double rated_current;         /* A, for maps that report current in % of rated */
	double at_speed_tolerance;    /* percent of the commanded frequency */
	unsigned settle_ms;
	unsigned at_speed_timeout_ms;
	double poll_hz;
	unsigned retries;             /* failed transactions in a row before COMM_LOST */
	unsigned timeout_ms;          /* Modbus response timeout */
	spindle_load_config_t load;
	const char *generic_key_set;  /* first generic-map key set (for the check), or NULL */
} spindle_config_t;

void spindle_config_defaults(spindle_config_t *cfg);
/* Sets one [spindle] key from its text. On a bad key or value returns
 * -EINVAL and writes into err a message naming the key, the value and what
 * is allowed. */
int spindle_config_set(spindle_config_t *cfg, const char *key, const char *value, char *err, size_t errsz);
/* Cross-key consistency (a device for RTU, a host for TCP, a speed scale,
 * generic keys only with map = generic, a complete generic map, ...). */
int spindle_config_check(const spindle_config_t *cfg, char *err, size_t errsz);
/* The map the configuration selects (built-in or the generic one). */
const vfd_map_t *spindle_config_map(const spindle_config_t *cfg);
/* rpm per Hz and the maximum frequency, from whichever keys were given
 * (0 when unknown). */
double spindle_config_rpm_per_hz(const spindle_config_t *cfg);
double spindle_config_max_hz(const spindle_config_t *cfg);

typedef enum spindle_event_kind {
	SPINDLE_EVENT_AT_SPEED,
	SPINDLE_EVENT_AT_SPEED_TIMEOUT,
	SPINDLE_EVENT_FAULT,
	SPINDLE_EVENT_COMM_LOST,
	SPINDLE_EVENT_COMM_RESTORED,
	SPINDLE_EVENT_BROKEN_BIT,
	SPINDLE_EVENT_JAM,
	SPINDLE_EVENT_STOPPED,
} spindle_event_kind_t;

const char *spindle_event_name(spindle_event_kind_t kind);

typedef struct spindle_status {
	bool running;                 /* a run command is in force */
	double commanded_hz, commanded_rpm;
	double output_hz, output_rpm; /* last feedback */
	double current_a;             /* last feedback, 0 if the map has none */
	int fault_code;               /* 0: no fault */
	bool at_speed;
	bool comm_ok;                 /* the last transaction succeeded */
	spindle_load_state_t load;    /* what the load monitor has learned */
} spindle_status_t;

typedef struct spindle_event {
	spindle_event_kind_t kind;
	int code;                     /* FAULT: the drive's code; COMM_*: the errno */
	char text[160];               /* the reason, for a person */
	spindle_status_t status;      /* at the time of the event */
} spindle_event_t;

typedef void (*spindle_event_fn)(void *userdata, const spindle_event_t *ev);

typedef struct spindle spindle_t;

/* Checks the configuration (spindle_config_check) and starts the worker;
 * connecting happens on the worker, so a drive that is off is a COMM_LOST
 * event, not an error here. -EINVAL for a bad configuration, which is
 * logged. */
int spindle_open(const spindle_config_t *cfg, spindle_event_fn on_event, void *userdata, spindle_t **ret);
/* Stops the spindle (waiting up to one response timeout per retry), then
 * ends the worker. NULL is fine. */
void spindle_close(spindle_t *sp);

int spindle_fd(const spindle_t *sp);
/* Delivers pending events to on_event; returns how many. */
int spindle_dispatch(spindle_t *sp);

/* Runs forward at `rpm`: -EINVAL if rpm is not positive or above max_rpm,
 * -ENOTCONN while the link is lost. */
int spindle_start(spindle_t *sp, double rpm);
int spindle_stop(spindle_t *sp);
int spindle_reset_fault(spindle_t *sp);
/* The daemon says when a plunge is in progress (for the load monitor). */
int spindle_set_cutting(spindle_t *sp, bool cutting);
spindle_status_t spindle_status(spindle_t *sp);

void spindle_closep(spindle_t **sp);
#define _cleanup_spindle_ _cleanup_(spindle_closep)

#endif
