/*
 * grbl_internal.h — the state the GRBL driver's files share, private to
 * drivers/grbl*.c.
 *
 * grbl_t is one connection: the phase of connecting, the program and its
 * progress, the cancel in progress, the bytes in and out, and the lines in
 * flight. Each file of the driver (see drivers/grbl.c) owns a part of it and
 * offers the functions below to the others; all are named grbl_*.
 */
#ifndef PITMILL_DRIVERS_GRBL_INTERNAL_H
#define PITMILL_DRIVERS_GRBL_INTERNAL_H

#include "drivers/mill_driver.h"
#include "drivers/gcode_line.h"
#include "drivers/grbl.h"
#include "drivers/grbl_progress.h"
#include "drivers/serial.h"

#include "common/log.h"

#include <errno.h>
#include <poll.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#define LINE_MAX_BYTES 256      /* room to compact a line into; GRBL takes GRBL_LINE_BUFFER_SIZE */
#define SENT_RING 512
#define STATUS_REPLY_LOST_USEC 2000000u

#define RT_STATUS "?"
#define RT_RESET "\x18"
#define RT_HOLD_AND_STATUS "!?"
#define RT_RESUME_AND_STATUS "~?"
#define RT_JOG_CANCEL_AND_STATUS "\x85?"
#define RT_SPINDLE_STOP_AND_STATUS "\x9e?"

enum origin {
	ORIGIN_PROGRAM,          /* a program line while cutting */
	ORIGIN_CHECK,            /* a program line in check mode */
	ORIGIN_CHECK_ENTER,      /* $C into check mode */
	ORIGIN_CHECK_LEAVE,      /* $C out of check mode (GRBL resets after it) */
	ORIGIN_MODAL,            /* $G before check mode */
	ORIGIN_RESTORE,          /* G92 / modal words set again after check mode */
	ORIGIN_INFO,             /* $I */
	ORIGIN_SETTINGS,         /* $$ */
	ORIGIN_OFFSETS,          /* $# */
	ORIGIN_REPORT_MASK,      /* $10=... */
	ORIGIN_USER,             /* machine control (grbl_machine.c): a request's lines */
};

/* What the answer to a machine-control line does (grbl_machine.c). */
enum action {
	ACT_FINISH,              /* answers the request */
	ACT_STEP,                /* one step of it; a later line answers it */
	ACT_PROBE,               /* the G38.2: on contact, the retract and the modal state follow */
	ACT_ZERO,                /* the G10 L20 P1: `$G` and `$#` are read again, then it is answered */
	ACT_REREAD_DONE,         /* the `$#` of a re-read: the work offset is set from it */
};
#define REQUEST_NONE (-1)        /* a line of the driver's own, answering no request */

enum spindle_stop {
	SPINDLE_STOP_NONE,
	SPINDLE_STOP_WATCHING,   /* each status report takes the next step, until FS shows 0 */
	SPINDLE_STOP_RESETTING,  /* in Alarm with the spindle on: 0x18 sent, waiting for the banner */
};

enum phase {
	PHASE_WAIT_BANNER,
	PHASE_QUERY,             /* `?` sent: what is the board doing before anything is reset? */
	PHASE_INIT,              /* $I, $$, $#, $10 */
	PHASE_WAIT_STATUS,       /* first status report, then CONNECTED */
	PHASE_READY,
	PHASE_OFFLINE,
};

enum job {
	JOB_NONE,
	JOB_CHECK_ENTER,         /* $C sent */
	JOB_CHECKING,            /* streaming in check mode */
	JOB_CHECK_LEAVE,         /* $C sent again, waiting for the reset banner */
	JOB_CUTTING,
	JOB_PAUSED,              /* a line was rejected: held, streaming stopped until resume */
	JOB_STOPPED,             /* alarm / reset / stall: the caller decides */
};

enum cancel {
	CANCEL_NONE,
	CANCEL_HOLDING,          /* `!` sent, waiting for Hold:0 */
	CANCEL_RESETTING,        /* 0x18 sent, waiting for the banner */
	CANCEL_CONFIRMING,       /* `?` sent, waiting for Idle */
};

struct program_line {
	char *text;
	unsigned short len;
	bool noop;               /* nothing left after compaction: never sent */
	bool eeprom;
	bool adds_block;
};

struct sent {
	unsigned short len;      /* bytes on the wire, newline included */
	unsigned char origin;
	bool eeprom;
	bool homing;
	bool sets_offset;        /* G10 L2/L20: `$#` is read again after its `ok` */
	uint32_t dwell_ms;       /* G4 P: GRBL answers it only when the dwell is over */
	size_t index;            /* program line, for ORIGIN_PROGRAM / ORIGIN_CHECK */
	char setting[24];        /* a "$N=value" or "$RST=" line: applied to mill_info_t on `ok` */
	signed char request;     /* ORIGIN_USER: the mill_request_t it serves, or REQUEST_NONE */
	unsigned char action;    /* ORIGIN_USER: enum action */
	char note[96];           /* ORIGIN_USER: the text its answer carries (e.g. a jog's clipping) */
};

struct command {
	char *text;
	enum origin origin;
	signed char request;
	unsigned char action;
	char note[96];
};

typedef struct grbl {
	int fd;
	enum phase phase;
	enum job job;
	enum cancel cancel;
	int cancel_idle_reports;
	int reports_before_fresh; /* status reports that may predate the last `~` */
	uint64_t cancel_deadline; /* a cancel step unanswered by then: the controller is not answering */
	bool reset_sent;         /* our soft reset of this connect is out (its banner is no boot) */
	bool query_after_init;   /* the query follows unanswered connect queries: the board needs a reset */
	bool query_hold_sent;    /* the query found it moving: `!` sent, waiting for Hold:0 */
	bool connected_reported;
	bool cancel_when_connected; /* mill_cancel() while connecting: CANCELLED once connected */
	uint64_t now;
	uint64_t phase_deadline; /* connecting: the banner, a query answer or a connect query is late */

	char in[1024];
	size_t in_len;
	char *out;
	size_t out_len, out_cap;
	char rt[16];             /* real-time bytes not yet written (EAGAIN) */
	size_t rt_len;

	struct sent sent[SENT_RING];
	size_t sent_head, sent_count, sent_bytes;

	struct command *commands;
	size_t n_commands, cap_commands;

	struct program_line *prog;
	size_t n_prog, next_line, acked;
	block_ring_t blocks;
	size_t check_errors;

	int report_mask;
	bool have_bf;
	bool use_counting;
	double wco[3];
	bool have_wco;
	bool report_inches;      /* $13: reports (and `$#`) in inches */

	/* Leaving check mode resets GRBL, which clears G92 and the modal state:
	 * what they were before `$C`, to be set again before cutting. */
	char modal_before[40];   /* e.g. "G55G17G20G91G94", from `$G` */
	double g92[3];           /* the last `$#`'s [G92:] */
	double wpos_before[3];

	/* What `$#` and `$G` said, for the work offset of the active coordinate
	 * system (grbl_machine.c) without waiting for GRBL's next WCO field. */
	double coord[6][3];      /* G54..G59 */
	double tlo;              /* [TLO:] */
	int modal_cs;            /* 0..5 for G54..G59 from the last [GC:], -1 unknown */
	bool wco_stale;          /* an offset changed (a G10's `ok`); no WCO field or `$#` since */

	/* machine control (grbl_machine.c) */
	double jog_end[3];       /* machine position where the jogs sent so far end */
	bool jog_end_valid;
	unsigned jog_recancel;   /* jog lines unanswered at the last jog cancel: cancel again after each */
	bool probe_active;
	bool probe_contact;      /* [PRB:...:1] arrived */
	double probe_pos[3];     /* machine coordinates of the contact */
	double probe_retract;
	bool zero_active;
	enum spindle_stop spindle_stop;
	bool spindle_hold_sent;  /* the spindle stop held a moving machine */
	bool spindle_stop_sent;  /* the one M5 (Idle) or soft reset (Alarm) is out */
	bool spindle_override_on;/* 0x9E sent in this hold: another would turn the spindle back on */
	uint64_t spindle_deadline;

	uint64_t next_poll;
	uint64_t status_sent_at;  /* 0: no reply pending */
	uint64_t last_rx;
	uint64_t idle_unanswered_since;
	bool stall_reported;
	bool idle_confirmed;      /* a report after the last line sent showed Idle, buffers empty */
} grbl_t;

static inline grbl_t *G(const mill_t *m) { return m->priv; }

/* grbl_wire.c: the bytes */
void grbl_flush_output(mill_t *m);
void grbl_send_realtime(mill_t *m, const char *bytes);
int grbl_send_line(mill_t *m, const char *text, size_t len, enum origin origin, size_t index, bool eeprom);
struct sent *grbl_oldest_sent(grbl_t *g);
struct sent *grbl_newest_sent(grbl_t *g);
void grbl_retire_oldest(grbl_t *g);
void grbl_forget_in_flight(grbl_t *g);
bool grbl_window_allows(const mill_t *m, const char *text, size_t len, bool eeprom);
void grbl_disconnect(mill_t *m, const char *why);
void grbl_read_input(mill_t *m);

/* grbl_connect.c: the handshake */
void grbl_connect_deadline_from_now(mill_t *m);
void grbl_enter_init(mill_t *m);
void grbl_query_answered(mill_t *m, mill_state_t state, bool hold_complete);
void grbl_connect_timed_out(mill_t *m);
void grbl_banner_received(mill_t *m, const char *line);
void grbl_parse_setting(mill_t *m, const char *line);
void grbl_parse_version(mill_t *m, const char *version);
void grbl_parse_options(mill_t *m, const char *line);
bool grbl_ask_for_buffer_reports(mill_t *m);
void grbl_setting_acknowledged(mill_t *m, const char *setting);
void grbl_init_answered(mill_t *m, enum origin origin, bool ok);

/* grbl_report.c: received lines */
void grbl_set_state(mill_t *m, mill_state_t state, bool hold_complete);
void grbl_line_received(mill_t *m, char *line);

/* grbl_stream.c: programs and the command queue */
int grbl_queue_command(mill_t *m, const char *text, enum origin origin);
int grbl_queue_request(mill_t *m, const char *text, int request, enum action action, const char *note);
void grbl_drop_request(grbl_t *g, int request);
bool grbl_streaming(const grbl_t *g);
void grbl_drop_commands(grbl_t *g);
void grbl_free_program(grbl_t *g);
void grbl_queue_window(mill_t *m);
void grbl_fill_window(mill_t *m);
void grbl_stop_job(mill_t *m);
void grbl_start_cutting(mill_t *m);
void grbl_check_done(mill_t *m);
void grbl_parse_modal(grbl_t *g, char *words);
void grbl_restore_after_check(mill_t *m);
void grbl_answer_received(mill_t *m, int code);
uint64_t grbl_stall_limit_usec(const mill_t *m);
void grbl_check_stall(mill_t *m);
size_t grbl_line_chars_max(const mill_t *m);
int grbl_start(mill_t *m, const char *const *lines, size_t n_lines);

/* grbl_hold.c: hold, resume, cancel */
void grbl_cancel_step(mill_t *m, enum cancel step, const char *realtime);
void grbl_cancel_timed_out(mill_t *m);
int grbl_hold(mill_t *m);
int grbl_resume(mill_t *m);
int grbl_cancel(mill_t *m);
void grbl_cancel_status(mill_t *m, mill_state_t state, bool hold_complete, bool stale);

/* grbl_machine.c: machine control */
int grbl_command(mill_t *m, const char *line, mill_request_t request);
int grbl_jog(mill_t *m, const double target[3], unsigned axes_mask, bool relative, double feed_mm_min);
int grbl_jog_cancel(mill_t *m);
int grbl_probe(mill_t *m, double max_travel_mm, double feed_mm_min, double retract_mm);
int grbl_set_work_zero(mill_t *m, unsigned axes_mask, const double value[3]);
int grbl_spindle_stop(mill_t *m);
void grbl_command_answered(mill_t *m, const struct sent *line, int code);
void grbl_probe_reported(mill_t *m, const char *prb);
void grbl_offsets_line(mill_t *m, const char *line);
void grbl_machine_status(mill_t *m, mill_state_t state, bool hold_complete);
void grbl_machine_alarm(mill_t *m, int code, const char *text);
bool grbl_machine_reset_expected(mill_t *m);
void grbl_machine_abort(mill_t *m, int error, const char *why);
void grbl_machine_timers(mill_t *m);
uint64_t grbl_machine_deadline(const mill_t *m);

/* grbl.c */
grbl_t *grbl_connected(mill_t *m);

#endif
