/*
 * grbl.c — the GRBL 1.1 streaming driver.
 *
 * One serial link, one state machine, no blocking. The caller's loop feeds
 * it readiness and time (drivers/mill.h); everything the controller says
 * comes back as events.
 *
 * Connecting. Opening the port may have reset the board (DTR), whose boot
 * banner `Grbl 1.1x ['$' for help]` then arrives. If none arrives within the
 * connect timeout, the board did not reset — and may still be running the
 * moves it had buffered when its port was lost — so `?` asks first: Idle or
 * Alarm is read as it is; Run, Jog or Hold:1 gets `!` and, once Hold:0, a
 * soft reset (0x18), which from a standstill clears the old program and
 * keeps the position; only a board that answers nothing is reset blind.
 * Every connect query has the connect timeout too: a held board with a full
 * planner parses no line (an adopted port whose old program was held), so
 * an unanswered query is followed by `?` and a reset from the standstill,
 * and a second one ends the connection with a message. Then, one command at a
 * time (the window is not known yet): `$I`, whose [OPT:...,blocks,rxbytes]
 * gives the planner size and the receive-buffer size — GRBL builds differ,
 * so 128 is never assumed: without that field the driver falls back to
 * send-response — and `$$`, whose settings (rates, accelerations, travel,
 * soft limits, homing) go to mill_info_t, and `$#`, whose G54 line is the
 * work offset a job is started with. If `$10` does not ask for buffer
 * state in status reports, `$10` is rewritten (an EEPROM write, sent alone):
 * progress needs Bf.
 *
 * Streaming. Character counting: GRBL's receive buffer holds rx_buffer
 * bytes; the driver keeps the lengths (+1 for the newline) of lines sent but
 * not answered and sends the next line while that sum stays below the buffer
 * size. Each `ok` or `error:N` answers the oldest line. This keeps the
 * buffer, and through it the 15-block planner, full; send-response (one line
 * in flight) leaves the planner empty during every round trip, which on
 * short pit moves means the machine waits for the wire. Lines that write
 * EEPROM are sent with nothing else in flight: GRBL stops its serial
 * interrupt while writing EEPROM, so bytes arriving then are lost.
 *
 * Real-time bytes (`?`, `!`, `~`, 0x18) bypass the line queue: they are
 * written at once, between any two bytes of a line, and GRBL acts on them
 * on arrival. Status is polled at status_hz (at most 5 Hz).
 *
 * Hold, resume, cancel. `!` decelerates to a stop (Hold:1 → Hold:0) keeping
 * the planner; `~` resumes, and only from Hold:0. Cancel is the safe stop:
 * `!`, wait for Hold:0 (position still valid), then 0x18 (clears the RX
 * buffer and planner without losing position, because nothing moves), then
 * a status report to confirm Idle. Right after a `~` the last report is
 * history (GRBL reports before it acts on a cycle start), so a cancel then
 * holds first. Each step waits at most stall_timeout for its answer; a
 * controller that gives none ends the cancel saying so, without a blind
 * reset that could hit a moving machine.
 *
 * Never silent. With lines unanswered, two situations raise STALLED (the
 * caller holds the job): the controller sends nothing at all for
 * stall_timeout (hung, unplugged without EIO), or it reports Idle with empty
 * buffers for stall_timeout while lines are still unanswered (an `ok` was
 * lost or garbled on the wire: waiting longer would wait forever). `$H` is
 * exempt, and a `G4 P` at the head gets its dwell on top: GRBL answers both
 * only when they are done.
 *
 * Check mode. `$C`, the program, `$C` again; leaving check mode resets
 * GRBL, which clears G92 and the modal state, so `$G` and `$#` are read
 * before and what they said is set again before the first cut.
 *
 * Resets. A banner nobody asked for means the controller rebooted or was
 * reset: its buffers and planner are gone, so everything in flight is
 * forgotten and RESET is reported. A banner that arrives by itself as the
 * port opens (before any soft reset of ours) says the board just booted —
 * power-up, or the DTR pulse of the opening — so its machine position
 * starts from zero: mill_info_t.reset_on_open tells the caller.
 */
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
	ORIGIN_USER,             /* mill_command(), mill_home(), mill_unlock() */
};

enum phase {
	PHASE_WAIT_BANNER,
	PHASE_PROBE,             /* `?` sent: what is the board doing before anything is reset? */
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
};

struct command {
	char *text;
	enum origin origin;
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
	bool probe_after_init;   /* the probe follows unanswered connect queries: the board needs a reset */
	bool probe_hold_sent;    /* the probe found it moving: `!` sent, waiting for Hold:0 */
	bool connected_reported;
	uint64_t now;
	uint64_t phase_deadline; /* connecting: the banner, a probe answer or a connect query is late */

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

	uint64_t next_poll;
	uint64_t status_sent_at;  /* 0: no reply pending */
	uint64_t last_rx;
	uint64_t idle_unanswered_since;
	bool stall_reported;
	bool idle_confirmed;      /* a report after the last line sent showed Idle, buffers empty */
} grbl_t;

static grbl_t *G(const mill_t *m) { return m->priv; }

/* ---------------------------------------------------------------- output */

static int out_append(grbl_t *g, const char *s, size_t n)
{
	if (g->out_len + n > g->out_cap) {
		size_t cap = MAX(g->out_cap * 2, g->out_len + n + 256);
		char *p = realloc(g->out, cap);
		if (!p)
			return -ENOMEM;
		g->out = p;
		g->out_cap = cap;
	}
	memcpy(g->out + g->out_len, s, n);
	g->out_len += n;
	return 0;
}

static void disconnect(mill_t *m, const char *why);

/* Writes pending real-time bytes first (they may go between the bytes of a
 * half-written line), then queued line bytes. */
static void flush_output(mill_t *m)
{
	grbl_t *g = G(m);
	while (g->fd >= 0 && (g->rt_len || g->out_len)) {
		char *buf = g->rt_len ? g->rt : g->out;
		size_t *len = g->rt_len ? &g->rt_len : &g->out_len;
		ssize_t w = write(g->fd, buf, *len);
		if (w < 0) {
			if (errno == EAGAIN || errno == EINTR)
				return;
			char why[128];
			snprintf(why, sizeof why, "write to %s failed: %s", m->device, strerror(errno));
			disconnect(m, why);
			return;
		}
		memmove(buf, buf + w, *len - (size_t)w);
		*len -= (size_t)w;
	}
}

/* Real-time bytes go out in one write, so "!?" reaches GRBL as one burst and
 * the status report describes the moment of the hold. */
static void send_realtime(mill_t *m, const char *bytes)
{
	grbl_t *g = G(m);
	if (g->fd < 0)
		return;
	for (const char *c = bytes; *c && g->rt_len < sizeof g->rt; c++) {
		g->rt[g->rt_len++] = *c;
		if (*c == GRBL_RT_STATUS)
			g->status_sent_at = g->now ? g->now : 1;
	}
	flush_output(m);
}

/* The dwell of a `G4 P<seconds>` line in ms, 0 for any other line. */
static uint32_t dwell_ms(const char *compact)
{
	const char *p = compact;
	char letter;
	double v, seconds = 0;
	bool dwell = false;
	while (gcode_next_word(&p, &letter, &v) > 0) {
		if (letter == 'G' && v == 4)
			dwell = true;
		else if (letter == 'P')
			seconds = v;
	}
	return dwell && seconds > 0 ? (uint32_t)MIN(seconds * 1000 + 0.5, 4e9) : 0;
}

static int send_line(mill_t *m, const char *text, size_t len, enum origin origin, size_t index, bool eeprom)
{
	grbl_t *g = G(m);
	if (g->sent_count == SENT_RING)
		return -ENOBUFS;
	int r = out_append(g, text, len);
	if (r < 0)
		return r;
	r = out_append(g, "\n", 1);
	if (r < 0)
		return r;
	struct sent *s = &g->sent[(g->sent_head + g->sent_count) % SENT_RING];
	*s = (struct sent){ .len = (unsigned short)(len + 1), .origin = (unsigned char)origin,
			    .eeprom = eeprom, .homing = !strcmp(text, "$H"), .index = index,
			    .sets_offset = origin == ORIGIN_USER && !strncmp(text, "G10L", 4), .dwell_ms = dwell_ms(text) };
	if (text[0] == '$' && ((text[1] >= '0' && text[1] <= '9') || !strncmp(text, "$RST=", 5)) && len < sizeof s->setting)
		memcpy(s->setting, text, len + 1);
	if (g->sent_count == 0)
		g->idle_unanswered_since = 0;
	g->idle_confirmed = false;
	g->sent_count++;
	g->sent_bytes += len + 1;
	return 0;
}

static struct sent *oldest_sent(grbl_t *g) { return g->sent_count ? &g->sent[g->sent_head] : NULL; }

static void retire_oldest(grbl_t *g)
{
	g->sent_bytes -= g->sent[g->sent_head].len;
	g->sent_head = (g->sent_head + 1) % SENT_RING;
	g->sent_count--;
}

static void forget_in_flight(grbl_t *g)
{
	g->sent_head = g->sent_count = g->sent_bytes = 0;
	g->out_len = 0;
	g->idle_unanswered_since = 0;
	g->stall_reported = false;
}

/* Whether a line of `len` bytes (newline included) may go out now. A `$`
 * setting also waits for a status report that shows the machine idle with
 * nothing in flight: GRBL refuses `$x=` while it moves (error:8). */
static bool window_allows(const mill_t *m, const char *text, size_t len, bool eeprom)
{
	const grbl_t *g = G(m);
	if (g->sent_count && (eeprom || g->sent[(g->sent_head + g->sent_count - 1) % SENT_RING].eeprom))
		return false;
	if (eeprom && text[0] == '$' && !g->idle_confirmed && g->phase == PHASE_READY)
		return false;
	if (!g->use_counting)
		return g->sent_count == 0;
	return g->sent_bytes + len < (size_t)m->info.rx_buffer;
}

/* ---------------------------------------------------------------- queue */

static int queue_command(mill_t *m, const char *text, enum origin origin)
{
	grbl_t *g = G(m);
	if (g->n_commands == g->cap_commands) {
		size_t cap = MAX(8u, g->cap_commands * 2);
		struct command *p = realloc(g->commands, cap * sizeof *p);
		if (!p)
			return -ENOMEM;
		g->commands = p;
		g->cap_commands = cap;
	}
	char *t = strdup(text);
	if (!t)
		return -ENOMEM;
	g->commands[g->n_commands++] = (struct command){ t, origin };
	return 0;
}

static void drop_commands(grbl_t *g)
{
	for (size_t i = 0; i < g->n_commands; i++)
		free(g->commands[i].text);
	g->n_commands = 0;
}

static void free_program(grbl_t *g)
{
	for (size_t i = 0; i < g->n_prog; i++)
		free(g->prog[i].text);
	free(g->prog);
	g->prog = NULL;
	g->n_prog = g->next_line = g->acked = 0;
}

/* Lines [0, acked) are answered; noop lines the sender skipped count too. */
static void advance_acked(grbl_t *g)
{
	while (g->acked < g->next_line && g->prog[g->acked].noop)
		g->acked++;
}

/* Every program line answered in check mode: leave it (GRBL resets then). */
static void finish_check(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->job == JOB_CHECKING && g->next_line >= g->n_prog && g->acked >= g->n_prog) {
		g->job = JOB_CHECK_LEAVE;
		send_line(m, "$C", 2, ORIGIN_CHECK_LEAVE, SIZE_MAX, false);
	}
}

static bool streaming_program(const grbl_t *g)
{
	return g->job == JOB_CHECKING || g->job == JOB_CUTTING;
}

/* Moves queued commands, then program lines, into the output while the
 * window allows; writing them is flush_output's. */
static void queue_window(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->fd < 0 || g->cancel != CANCEL_NONE || g->phase < PHASE_INIT)
		return;
	while (g->n_commands) {
		struct command *c = &g->commands[0];
		size_t len = strlen(c->text);
		bool eeprom = gcode_writes_eeprom(c->text);
		if (!window_allows(m, c->text, len + 1, eeprom) || send_line(m, c->text, len, c->origin, SIZE_MAX, eeprom) < 0)
			break;
		free(c->text);
		memmove(g->commands, g->commands + 1, --g->n_commands * sizeof *g->commands);
	}
	if (g->phase != PHASE_READY || !streaming_program(g) || g->n_commands)
		return;
	while (g->next_line < g->n_prog) {
		struct program_line *l = &g->prog[g->next_line];
		if (l->noop) {
			g->next_line++;
			advance_acked(g);
			continue;
		}
		if (!window_allows(m, l->text, l->len + 1u, l->eeprom))
			break;
		if (send_line(m, l->text, l->len, g->job == JOB_CHECKING ? ORIGIN_CHECK : ORIGIN_PROGRAM,
			      g->next_line, l->eeprom) < 0)
			break;
		g->next_line++;
	}
	finish_check(m);
}

static void fill_window(mill_t *m)
{
	queue_window(m);
	flush_output(m);
}

/* ---------------------------------------------------------------- events */

static void set_state(mill_t *m, mill_state_t state, bool hold_complete)
{
	if (m->status.state == state && m->status.hold_complete == hold_complete)
		return;
	m->status.state = state;
	m->status.hold_complete = hold_complete;
	mill_emit(m, MILL_EVENT_STATE, 0, 0, NULL);
}

/* Each step of a cancel waits at most stall_timeout for its answer (a
 * report during the hold, the banner after the reset, the confirming
 * report); every answer restarts the wait. */
static void cancel_step(mill_t *m, enum cancel step, const char *realtime)
{
	grbl_t *g = G(m);
	g->cancel = step;
	g->cancel_deadline = g->now + (uint64_t)m->cfg.stall_timeout_ms * 1000u;
	if (realtime)
		send_realtime(m, realtime);
}

static void disconnect(mill_t *m, const char *why)
{
	grbl_t *g = G(m);
	if (g->fd < 0)
		return;
	close(g->fd);
	g->fd = -1;
	g->phase = PHASE_OFFLINE;
	if (g->job != JOB_NONE)
		g->job = JOB_STOPPED;
	g->cancel = CANCEL_NONE;
	forget_in_flight(g);
	drop_commands(g);
	g->rt_len = 0;
	log_warning(-EIO, "%s: %s", m->device, why);
	set_state(m, MILL_OFFLINE, false);
	mill_emit(m, MILL_EVENT_DISCONNECTED, 0, 0, why);
}

static void stop_job(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->job != JOB_NONE)
		g->job = JOB_STOPPED;
}

static void start_cutting(mill_t *m)
{
	grbl_t *g = G(m);
	g->job = JOB_CUTTING;
	g->next_line = g->acked = 0;
	g->blocks.count = 0;
	m->lines_executed = 0;
}

/* ---------------------------------------------------------------- connecting */

static void connect_deadline_from_now(mill_t *m)
{
	grbl_t *g = G(m);
	g->phase_deadline = g->now + (uint64_t)m->cfg.connect_timeout_ms * 1000u;
}

/* What connecting reads: buffer sizes, settings, work offsets. */
static void enter_init(mill_t *m)
{
	grbl_t *g = G(m);
	g->phase = PHASE_INIT;
	connect_deadline_from_now(m);
	drop_commands(g);
	queue_command(m, "$I", ORIGIN_INFO);
	queue_command(m, "$$", ORIGIN_SETTINGS);
	queue_command(m, "$#", ORIGIN_OFFSETS);
}

/* A soft reset clears GRBL's buffers and planner and keeps its position —
 * if nothing moves when it arrives: callers have seen Idle, Hold:0, Alarm or
 * Check, or nothing answers at all. The banner it brings is no boot. */
static void reset_to_reconnect(mill_t *m, const char *why)
{
	grbl_t *g = G(m);
	if (!m->cfg.soft_reset_on_connect) {
		char text[192];
		snprintf(text, sizeof text, "%s, and soft_reset_on_connect is off: reset the controller by hand", why);
		disconnect(m, text);
		return;
	}
	log_info("%s: %s; sending a soft reset", m->device, why);
	g->reset_sent = true;
	g->phase = PHASE_WAIT_BANNER;
	connect_deadline_from_now(m);
	forget_in_flight(g);
	drop_commands(g);
	send_realtime(m, RT_RESET);
}

/* No banner, or connect queries unanswered: before anything is reset, ask
 * what the board is doing. A board that kept running while its port was
 * gone (its own power supply, a replugged cable) still executes the moves
 * it had buffered, and a reset now would abort them mid-motion (ALARM:3)
 * and lose the position. */
static void start_probe(mill_t *m, bool after_init)
{
	grbl_t *g = G(m);
	g->phase = PHASE_PROBE;
	g->probe_after_init = after_init;
	g->probe_hold_sent = false;
	connect_deadline_from_now(m);
	forget_in_flight(g);
	drop_commands(g);
	send_realtime(m, RT_STATUS);
}

/* A status report answered the probe. Idle or Alarm after a missing banner:
 * a board that simply did not reset as the port opened, read it as it is.
 * Moving: `!` first and wait for Hold:0. Held, in check mode, or not
 * answering the connect queries (a held board with a full planner parses
 * no line, so `$I` waits behind the old program forever): soft reset, which
 * from a standstill keeps the position, and read it after the banner. */
static void probe_answered(mill_t *m, mill_state_t state, bool hold_complete)
{
	grbl_t *g = G(m);
	connect_deadline_from_now(m);
	if (state == MILL_RUN || state == MILL_JOG || (state == MILL_HOLD && !hold_complete)) {
		if (!g->probe_hold_sent) {
			log_info("%s: the controller is still moving (%s); holding it before a reset", m->device,
				 mill_state_name(state));
			g->probe_hold_sent = true;
			send_realtime(m, RT_HOLD_AND_STATUS);
		}
		return;
	}
	if ((state == MILL_IDLE || state == MILL_ALARM || state == MILL_SLEEP) && !g->probe_after_init &&
	    !g->probe_hold_sent) {
		enter_init(m);
		return;
	}
	char why[128];
	snprintf(why, sizeof why, "%s (%s%s)",
		 g->probe_after_init ? "the controller does not answer the connect queries" : "the controller is busy",
		 mill_state_name(state), state == MILL_HOLD ? ", stopped" : "");
	reset_to_reconnect(m, why);
}

/* The banner, a probe answer or a connect query is overdue. */
static void connect_timed_out(mill_t *m)
{
	grbl_t *g = G(m);
	char why[192];
	switch (g->phase) {
	case PHASE_WAIT_BANNER:
		if (!g->reset_sent) {
			log_info("%s: no banner within %u ms; asking for its state", m->device, m->cfg.connect_timeout_ms);
			start_probe(m, false);
			return;
		}
		snprintf(why, sizeof why, "no GRBL banner from %s within %u ms after a soft reset: is a GRBL controller connected at %u baud?",
			 m->device, m->cfg.connect_timeout_ms, m->cfg.baud);
		break;
	case PHASE_PROBE:
		if (!g->reset_sent && !g->probe_hold_sent) {
			reset_to_reconnect(m, "no answer to a status query");
			return;
		}
		snprintf(why, sizeof why, "no status report from %s within %u ms%s: is a GRBL controller connected at %u baud?",
			 m->device, m->cfg.connect_timeout_ms, g->probe_hold_sent ? " after a feed hold" : "", m->cfg.baud);
		break;
	case PHASE_INIT:
		if (!g->reset_sent) {
			log_info("%s: a connect query went unanswered for %u ms; asking for its state", m->device,
				 m->cfg.connect_timeout_ms);
			start_probe(m, true);
			return;
		}
		snprintf(why, sizeof why, "%s answers no connect query ($I, $$, $#) within %u ms, even after a soft reset",
			 m->device, m->cfg.connect_timeout_ms);
		break;
	default:
		return;
	}
	disconnect(m, why);
}

/* ---------------------------------------------------------------- replies */

static void parse_triplet(const char *s, double v[3])
{
	sscanf(s, "%lf,%lf,%lf", &v[0], &v[1], &v[2]);
}

static mill_state_t parse_state(const char *s, bool *hold_complete)
{
	static const struct { const char *name; mill_state_t state; } states[] = {
		{ "Idle", MILL_IDLE }, { "Run", MILL_RUN }, { "Hold", MILL_HOLD }, { "Jog", MILL_JOG },
		{ "Alarm", MILL_ALARM }, { "Door", MILL_DOOR }, { "Check", MILL_CHECK },
		{ "Home", MILL_HOMING }, { "Sleep", MILL_SLEEP },
	};
	*hold_complete = false;
	for (size_t i = 0; i < ARRAY_SIZE(states); i++) {
		size_t n = strlen(states[i].name);
		if (strncmp(s, states[i].name, n) || (s[n] && s[n] != ':'))
			continue;
		if (states[i].state == MILL_HOLD)
			*hold_complete = !strcmp(s + n, ":0");
		return states[i].state;
	}
	return MILL_OFFLINE;
}

static void check_done(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->job != JOB_CUTTING || g->acked < g->n_prog || g->sent_count)
		return;
	if (m->status.state != MILL_IDLE || (g->have_bf && m->status.planner_blocks_free < m->info.planner_blocks))
		return;
	g->job = JOB_NONE;
	mill_set_executed(m, g->n_prog);
	mill_emit(m, MILL_EVENT_DONE, 0, 0, "program finished");
}

static void status_received(mill_t *m, char *body)
{
	grbl_t *g = G(m);
	bool hold_complete = false, have_mpos = false, have_wpos = false;
	double pos[3] = { 0, 0, 0 };
	char *save = NULL;
	mill_state_t state = MILL_OFFLINE;
	g->status_sent_at = 0;
	bool stale = g->reports_before_fresh > 0;
	if (stale)
		g->reports_before_fresh--;
	/* each report says for itself whether it carries Bf: after a `$10=`
	 * without it, an old planner fill would pass for a current one */
	g->have_bf = false;
	m->status.planner_blocks_free = m->status.rx_bytes_free = -1;
	for (char *f = strtok_r(body, "|", &save); f; f = strtok_r(NULL, "|", &save)) {
		if (state == MILL_OFFLINE) {
			state = parse_state(f, &hold_complete);
			if (state == MILL_OFFLINE) {
				log_warning(-EBADMSG, "%s: status report with an unknown state '%s'", m->device, f);
				return;
			}
		} else if (!strncmp(f, "MPos:", 5)) {
			parse_triplet(f + 5, pos);
			have_mpos = true;
		} else if (!strncmp(f, "WPos:", 5)) {
			parse_triplet(f + 5, pos);
			have_wpos = true;
		} else if (!strncmp(f, "WCO:", 4)) {
			parse_triplet(f + 4, g->wco);
			g->have_wco = true;
		} else if (!strncmp(f, "Bf:", 3)) {
			int blocks, bytes;
			if (sscanf(f + 3, "%d,%d", &blocks, &bytes) == 2) {
				m->status.planner_blocks_free = blocks;
				m->status.rx_bytes_free = bytes;
				g->have_bf = true;
			}
		} else if (!strncmp(f, "FS:", 3)) {
			sscanf(f + 3, "%lf,%lf", &m->status.feed, &m->status.spindle);
		} else if (!strncmp(f, "F:", 2)) {
			sscanf(f + 2, "%lf", &m->status.feed);
		}
	}
	for (int i = 0; i < 3; i++) {
		if (have_mpos) {
			m->status.mpos[i] = pos[i];
			m->status.wpos[i] = pos[i] - g->wco[i];
		} else if (have_wpos) {
			m->status.wpos[i] = pos[i];
			m->status.mpos[i] = pos[i] + g->wco[i];
		}
	}
	if (g->phase == PHASE_PROBE) {
		probe_answered(m, state, hold_complete);
		return;
	}
	if (state != MILL_ALARM)
		m->status.alarm = 0;
	set_state(m, state, hold_complete);

	/* a lost answer: idle, buffers empty, yet lines unanswered */
	bool empty = !g->have_bf || (m->status.rx_bytes_free >= m->info.rx_buffer &&
				     m->status.planner_blocks_free >= m->info.planner_blocks);
	g->idle_confirmed = (state == MILL_IDLE || state == MILL_ALARM) && empty && !g->sent_count;
	struct sent *head = oldest_sent(g);
	if (head && !head->homing && (state == MILL_IDLE || state == MILL_CHECK) && empty) {
		if (!g->idle_unanswered_since)
			g->idle_unanswered_since = g->now;
	} else
		g->idle_unanswered_since = 0;

	if (g->phase == PHASE_WAIT_STATUS) {
		g->phase = PHASE_READY;
		if (!g->connected_reported) {
			g->connected_reported = true;
			mill_emit(m, MILL_EVENT_CONNECTED, 0, 0, m->info.firmware);
		}
	}
	if (g->job == JOB_CUTTING || g->job == JOB_PAUSED) {
		int in_use = g->have_bf ? m->info.planner_blocks - m->status.planner_blocks_free : -1;
		if (in_use >= 0 || state == MILL_IDLE)
			mill_set_executed(m, progress_executed(&g->blocks, MAX(in_use, 0), g->acked, m->lines_executed));
		check_done(m);
	}
	switch (g->cancel) {
	case CANCEL_HOLDING:
		/* Idle must be seen twice: the first report may have left GRBL
		 * before our '!' arrived, while the machine was about to move. */
		if (stale) {
			cancel_step(m, CANCEL_HOLDING, NULL);
			break;
		}
		if (state == MILL_IDLE)
			g->cancel_idle_reports++;
		if ((state == MILL_HOLD && hold_complete) || g->cancel_idle_reports >= 2 || state == MILL_ALARM ||
		    state == MILL_CHECK)
			cancel_step(m, CANCEL_RESETTING, RT_RESET);
		else
			cancel_step(m, CANCEL_HOLDING, NULL);
		break;
	case CANCEL_CONFIRMING:
		g->cancel = CANCEL_NONE;
		g->job = JOB_NONE;
		mill_emit(m, MILL_EVENT_CANCELLED, 0, 0,
			  state == MILL_IDLE ? "cancelled: machine idle, position kept"
					     : "cancelled, but the controller is not idle (position may be lost)");
		break;
	default:
		break;
	}
}

/* [GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]: the words a reset sets back —
 * coordinate system, plane, units, distance and feed mode — as one line. */
static void parse_modal(grbl_t *g, char *words)
{
	size_t n = 0;
	char *save = NULL;
	g->modal_before[0] = 0;
	for (char *w = strtok_r(words, " ]", &save); w; w = strtok_r(NULL, " ]", &save)) {
		int code;
		if (w[0] != 'G' || strchr(w, '.') || sscanf(w + 1, "%d", &code) != 1)
			continue;  /* G59.1, G91.1: not set back by a reset, or not ours to touch */
		if ((code < 54 || code > 59) && (code < 17 || code > 21) && code != 90 && code != 91 && code != 93 &&
		    code != 94)
			continue;
		int r = snprintf(g->modal_before + n, sizeof g->modal_before - n, "G%d", code);
		if (r > 0 && (size_t)r < sizeof g->modal_before - n)
			n += (size_t)r;
	}
}

/* Leaving check mode reset GRBL: G92 is zero again and the modal state is
 * the power-on one (G54 G17 G21 G90 G94), so a job set up in G55, in inches
 * or on a G92 origin would be cut somewhere else. What `$G` and `$#` said
 * before `$C` is set again ahead of the first program line: G92 by the work
 * position the machine stood at (it has not moved since; G92 X makes the
 * current point X), in the coordinate system it was taken in, then the
 * modal words. */
static void restore_after_check(mill_t *m)
{
	grbl_t *g = G(m);
	char line[128];
	if (g->g92[0] || g->g92[1] || g->g92[2]) {
		const char *cs = strstr(g->modal_before, "G5");
		snprintf(line, sizeof line, "%.3sG%dG92X%.4fY%.4fZ%.4f", cs ? cs : "", g->report_inches ? 20 : 21,
			 g->wpos_before[0], g->wpos_before[1], g->wpos_before[2]);
		queue_command(m, line, ORIGIN_RESTORE);
	}
	if (g->modal_before[0])
		queue_command(m, g->modal_before, ORIGIN_RESTORE);
}

static void banner_received(mill_t *m, const char *line)
{
	grbl_t *g = G(m);
	const char *help = strstr(line, " [");
	snprintf(m->info.firmware, sizeof m->info.firmware, "%.*s", (int)(help - line), line);
	bool lost = g->sent_count || (g->job != JOB_NONE && g->job != JOB_STOPPED);
	forget_in_flight(g);
	m->status.planner_blocks_free = m->info.planner_blocks;
	if (g->phase == PHASE_WAIT_BANNER || g->phase == PHASE_PROBE) {
		/* A banner before our soft reset: the board booted as the port
		 * opened, and GRBL starts its machine position from zero. */
		m->info.reset_on_open = !g->reset_sent;
		enter_init(m);
		return;
	}
	if (g->phase == PHASE_INIT) {
		/* reset again while reading settings: start the reading over */
		enter_init(m);
		return;
	}
	if (g->cancel == CANCEL_RESETTING) {
		drop_commands(g);
		cancel_step(m, CANCEL_CONFIRMING, RT_STATUS);
		return;
	}
	if (g->job == JOB_CHECK_LEAVE) {
		char text[96];
		snprintf(text, sizeof text, "check mode found %zu error%s", g->check_errors, g->check_errors == 1 ? "" : "s");
		if (g->check_errors) {
			g->job = JOB_NONE;
			mill_emit(m, MILL_EVENT_CHECK_DONE, 0, (int)g->check_errors, text);
		} else {
			start_cutting(m);
			restore_after_check(m);
			mill_emit(m, MILL_EVENT_CHECK_DONE, 0, 0, text);
		}
		send_realtime(m, RT_STATUS);
		return;
	}
	/* nobody asked for this reset */
	drop_commands(g);
	stop_job(m);
	send_realtime(m, RT_STATUS);
	mill_emit(m, MILL_EVENT_RESET, 0, 0,
		  lost ? "the controller reset: every line in flight is lost"
		       : "the controller reset");
}

static void parse_setting(mill_t *m, const char *line)
{
	int id;
	double v;
	if (sscanf(line, "$%d=%lf", &id, &v) != 2)
		return;
	mill_info_t *in = &m->info;
	switch (id) {
	case 10: G(m)->report_mask = (int)v; break;
	case 13: G(m)->report_inches = v != 0; break;
	case 11: in->junction_deviation = v; break;
	case 20: in->soft_limits = v != 0; break;
	case 22: in->homing_enabled = v != 0; break;
	case 110: case 111: case 112: in->max_rate[id - 110] = v; break;
	case 120: case 121: case 122: in->accel[id - 120] = v; break;
	case 130: case 131: case 132: in->travel[id - 130] = v; break;
	case 100: case 101: case 102: in->steps_per_mm[id - 100] = v; break;
	default: break;
	}
}

/* [VER:1.1h.20190825:]: the firmware's name when no banner gave it (a board
 * connected without a reset). */
static void parse_version(mill_t *m, const char *version)
{
	const char *date = strchr(version, ':');
	size_t n = date ? (size_t)(date - version) : strlen(version);
	const char *dot = memrchr(version, '.', n);
	if (dot && dot > version && memchr(version, '.', (size_t)(dot - version)))
		n = (size_t)(dot - version);  /* the build date is not part of the version */
	snprintf(m->info.firmware, sizeof m->info.firmware, GRBL_BANNER_PREFIX "%.*s", (int)n, version);
}

static void parse_options(mill_t *m, const char *line)
{
	/* [OPT:VL,15,128]: the last two fields are planner blocks and RX bytes */
	const char *c2 = strrchr(line, ',');
	if (!c2)
		return;
	const char *c1 = c2;
	while (c1 > line && *--c1 != ',')
		;
	int blocks, rx;
	if (*c1 != ',' || sscanf(c1 + 1, "%d,%d", &blocks, &rx) != 2 || blocks < 1 || rx < 16)
		return;
	m->info.planner_blocks = blocks;
	m->info.rx_buffer = rx;
}

/* Progress needs Bf in status reports: if `$10` (as `$$` reported it, or
 * as a line set it) leaves it out, `$10` is set again with it. True if
 * that was queued. */
static bool ask_for_buffer_reports(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->report_mask & GRBL_REPORT_BUFFER)
		return false;
	char cmd[32];
	snprintf(cmd, sizeof cmd, "$10=%d", g->report_mask | GRBL_REPORT_BUFFER);
	log_info("%s: setting %s so status reports carry the planner fill", m->device, cmd);
	queue_command(m, cmd, ORIGIN_REPORT_MASK);
	return true;
}

/* The controller took a setting line (a command's or a program's):
 * mill_info_t follows it. `$RST=` restores defaults nobody can know here, so
 * `$$` is read again; either way a `$10` without Bf is put right. */
static void setting_acknowledged(mill_t *m, const char *setting)
{
	if (!strncmp(setting, "$RST=", 5)) {
		queue_command(m, "$$", ORIGIN_SETTINGS);
		return;
	}
	parse_setting(m, setting);
	if (!strncmp(setting, "$10=", 4))
		ask_for_buffer_reports(m);
}

static void init_answered(mill_t *m, enum origin origin, bool ok)
{
	grbl_t *g = G(m);
	connect_deadline_from_now(m);
	if (origin == ORIGIN_INFO) {
		if (m->info.rx_buffer <= 0) {
			log_warning(-EPROTO, "%s: $I did not report the buffer sizes ([OPT:...,blocks,rx]); streaming with send-response", m->device);
			m->info.planner_blocks = 15;
			m->info.rx_buffer = 0;
		}
		g->use_counting = m->cfg.protocol == MILL_STREAM_COUNTING && m->info.rx_buffer > 0;
		return;
	}
	if (origin == ORIGIN_SETTINGS && ok && ask_for_buffer_reports(m))
		return;
	if (g->n_commands == 0 && g->sent_count == 0) {
		g->phase = PHASE_WAIT_STATUS;
		send_realtime(m, RT_STATUS);
	}
}

/* A line of the job was rejected: hold, and stream no more until resumed. */
static void pause_cutting(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->job != JOB_CUTTING)
		return;
	g->job = JOB_PAUSED;
	send_realtime(m, RT_HOLD_AND_STATUS);
}

/* An `ok` (code 0) or `error:N` answers the oldest line in flight. */
static void answer_received(mill_t *m, int code)
{
	grbl_t *g = G(m);
	struct sent *s = oldest_sent(g);
	if (!s) {
		log_debug("%s: an answer with nothing in flight (ignored)", m->device);
		return;
	}
	struct sent line = *s;
	retire_oldest(g);
	g->idle_unanswered_since = 0;
	g->stall_reported = false;
	char text[256];
	switch ((enum origin)line.origin) {
	case ORIGIN_PROGRAM:
		if (line.index >= g->n_prog)
			break;
		g->acked = line.index + 1;
		advance_acked(g);
		if (code == 0) {
			if (g->prog[line.index].adds_block)
				block_ring_push(&g->blocks, line.index);
			if (line.setting[0])
				setting_acknowledged(m, line.setting);
			break;
		}
		/* Lines in flight behind a rejected one are answered too, and each
		 * rejection is reported: none may be lost to a later DONE. */
		if (g->job != JOB_CUTTING && g->job != JOB_PAUSED)
			break;
		snprintf(text, sizeof text, "line %zu '%s': error:%d: %s", line.index + 1, g->prog[line.index].text,
			 code, grbl_error_text(code));
		pause_cutting(m);
		mill_emit(m, MILL_EVENT_LINE_ERROR, line.index, code, text);
		break;
	case ORIGIN_CHECK:
		if (line.index >= g->n_prog)
			break;
		g->acked = line.index + 1;
		advance_acked(g);
		if (code == 0)
			break;
		g->check_errors++;
		snprintf(text, sizeof text, "line %zu '%s': error:%d: %s", line.index + 1, g->prog[line.index].text,
			 code, grbl_error_text(code));
		mill_emit(m, MILL_EVENT_LINE_ERROR, line.index, code, text);
		break;
	case ORIGIN_CHECK_ENTER:
		if (g->job != JOB_CHECK_ENTER)
			break;
		if (code) {
			snprintf(text, sizeof text, "cannot enter check mode: error:%d: %s", code, grbl_error_text(code));
			g->job = JOB_NONE;
			mill_emit(m, MILL_EVENT_CHECK_DONE, SIZE_MAX, -1, text);
		} else
			g->job = JOB_CHECKING;
		break;
	case ORIGIN_CHECK_LEAVE:
	case ORIGIN_MODAL:
		break;
	case ORIGIN_RESTORE:
		if (!code)
			break;
		snprintf(text, sizeof text, "after check mode, the work offset or modal state could not be set again: "
			 "error:%d: %s", code, grbl_error_text(code));
		pause_cutting(m);
		mill_emit(m, MILL_EVENT_LINE_ERROR, SIZE_MAX, code, text);
		break;
	case ORIGIN_OFFSETS:
		if (g->phase != PHASE_INIT)
			break;
		/* fall through */
	case ORIGIN_INFO:
	case ORIGIN_SETTINGS:
	case ORIGIN_REPORT_MASK:
		if (line.origin == ORIGIN_REPORT_MASK && code == 0)
			parse_setting(m, line.setting);
		else if (line.origin == ORIGIN_REPORT_MASK)
			log_warning(-EPROTO, "%s: the controller refused $10; progress is only known when it is idle", m->device);
		if (g->phase == PHASE_INIT)
			init_answered(m, (enum origin)line.origin, code == 0);
		else if (line.origin == ORIGIN_SETTINGS && code == 0)
			ask_for_buffer_reports(m);  /* `$$` read again after a `$RST=` */
		break;
	case ORIGIN_USER:
		if (code == 0 && line.setting[0])
			setting_acknowledged(m, line.setting);
		if (code == 0 && line.sets_offset)
			queue_command(m, "$#", ORIGIN_OFFSETS);  /* mill_info_t follows the new offset */
		if (code) {
			snprintf(text, sizeof text, "command rejected: error:%d: %s", code, grbl_error_text(code));
			mill_emit(m, MILL_EVENT_LINE_ERROR, SIZE_MAX, code, text);
		}
		mill_emit(m, MILL_EVENT_COMMAND_DONE, SIZE_MAX, code, code ? text : "ok");
		break;
	}
	finish_check(m);
}

static void alarm_received(mill_t *m, int code)
{
	char text[256];
	snprintf(text, sizeof text, "ALARM:%d: %s", code, grbl_alarm_text(code));
	m->status.alarm = code;
	stop_job(m);
	drop_commands(G(m));
	set_state(m, MILL_ALARM, false);
	mill_emit(m, MILL_EVENT_ALARM, 0, code, text);
}

static void line_received(mill_t *m, char *line)
{
	grbl_t *g = G(m);
	int code;
	if (!line[0])
		return;
	if (!strcmp(line, "ok"))
		answer_received(m, 0);
	else if (sscanf(line, "error:%d", &code) == 1)
		answer_received(m, code > 0 ? code : 1);
	else if (line[0] == '<') {
		char *end = strrchr(line, '>');
		if (end) {
			*end = 0;
			status_received(m, line + 1);
		}
	} else if (sscanf(line, "ALARM:%d", &code) == 1)
		alarm_received(m, code);
	else if (!strncmp(line, GRBL_BANNER_PREFIX, strlen(GRBL_BANNER_PREFIX)) && strstr(line, "['$' for help]"))
		banner_received(m, line);
	else if (line[0] == '$' && oldest_sent(g) && oldest_sent(g)->origin == ORIGIN_SETTINGS)
		parse_setting(m, line);  /* `$$` output */
	else if (!strncmp(line, "[OPT:", 5))
		parse_options(m, line);
	else if (!strncmp(line, "[VER:", 5) && !m->info.firmware[0])
		parse_version(m, line + 5);
	else if (!strncmp(line, "[G54:", 5)) {
		parse_triplet(line + 5, m->info.g54);
		m->info.have_g54 = true;
	} else if (!strncmp(line, "[G92:", 5))
		parse_triplet(line + 5, g->g92);
	else if (!strncmp(line, "[GC:", 4) && oldest_sent(g) && oldest_sent(g)->origin == ORIGIN_MODAL)
		parse_modal(g, line + 4);
	else if (!strncmp(line, "[MSG:", 5)) {
		line[strcspn(line, "]")] = 0;
		mill_emit(m, MILL_EVENT_MESSAGE, 0, 0, line + 5);
	} else if (line[0] != '[' && line[0] != '$' && line[0] != '>')
		log_warning(-EBADMSG, "%s: unrecognised reply '%s' (a garbled answer?)", m->device, line);
}

static void read_input(mill_t *m)
{
	grbl_t *g = G(m);
	for (;;) {
		if (g->in_len == sizeof g->in) {
			log_warning(-EMSGSIZE, "%s: a reply longer than %zu bytes (discarded)", m->device, sizeof g->in);
			g->in_len = 0;
		}
		ssize_t n = read(g->fd, g->in + g->in_len, sizeof g->in - g->in_len);
		if (n == 0 || (n < 0 && errno == EIO)) {
			disconnect(m, "the controller went away (end of file on the port)");
			return;
		}
		if (n < 0) {
			if (errno != EAGAIN && errno != EINTR) {
				char why[128];
				snprintf(why, sizeof why, "read failed: %s", strerror(errno));
				disconnect(m, why);
			}
			return;
		}
		g->last_rx = g->now;
		g->in_len += (size_t)n;
		char *start = g->in, *nl;
		while (g->fd >= 0 && (nl = memchr(start, '\n', g->in_len - (size_t)(start - g->in)))) {
			*nl = 0;
			if (nl > start && nl[-1] == '\r')
				nl[-1] = 0;
			line_received(m, start);
			start = nl + 1;
		}
		if (g->fd < 0)
			return;
		g->in_len -= (size_t)(start - g->in);
		memmove(g->in, start, g->in_len);
	}
}

/* ---------------------------------------------------------------- timers */

/* How long the oldest line may go unanswered before STALLED: a G4 is
 * answered only when its dwell is over, and the machine sits idle with empty
 * buffers meanwhile — so the dwell is added to the stall timeout. */
static uint64_t stall_limit_usec(const mill_t *m)
{
	const grbl_t *g = G(m);
	uint64_t limit = (uint64_t)m->cfg.stall_timeout_ms * 1000u;
	return g->sent_count ? limit + (uint64_t)g->sent[g->sent_head].dwell_ms * 1000u : limit;
}

static void check_stall(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->stall_reported || g->phase != PHASE_READY)
		return;
	uint64_t limit = stall_limit_usec(m);
	struct sent *head = oldest_sent(g);
	char text[256];
	if (head && !head->homing && g->now - g->last_rx > limit) {
		snprintf(text, sizeof text, "the controller has not answered for %.1f s with %zu line%s unanswered",
			 (double)(g->now - g->last_rx) / 1e6, g->sent_count, g->sent_count == 1 ? "" : "s");
	} else if (head && g->idle_unanswered_since && g->now - g->idle_unanswered_since >= limit) {
		snprintf(text, sizeof text, "no acknowledgement for %zu line%s although the controller has been idle with "
			 "empty buffers for %.1f s (a lost or garbled 'ok')", g->sent_count, g->sent_count == 1 ? "" : "s",
			 (double)(g->now - g->idle_unanswered_since) / 1e6);
	} else
		return;
	g->stall_reported = true;
	log_warning(-ETIMEDOUT, "%s: %s", m->device, text);
	mill_emit(m, MILL_EVENT_STALLED, 0, 0, text);
}

/* A cancel step went unanswered: nothing says the machine stopped, and a
 * reset now could hit it moving. The cancel ends, saying so. */
static void cancel_timed_out(mill_t *m)
{
	grbl_t *g = G(m);
	static const char *const awaited[] = {
		[CANCEL_HOLDING] = "no status report after the feed hold",
		[CANCEL_RESETTING] = "no banner after the soft reset",
		[CANCEL_CONFIRMING] = "no status report after the soft reset",
	};
	char text[256];
	snprintf(text, sizeof text, "cancel: the controller is not answering (%s within %.1f s); "
		 "whether the machine stopped is unknown: check it before going on",
		 awaited[g->cancel], m->cfg.stall_timeout_ms / 1000.0);
	log_warning(-ETIMEDOUT, "%s: %s", m->device, text);
	g->cancel = CANCEL_NONE;
	g->job = JOB_NONE;
	mill_emit(m, MILL_EVENT_CANCELLED, 0, -ETIMEDOUT, text);
}

/* Status is polled once connected, and while a probe waits for a hold. */
static bool polling(const grbl_t *g)
{
	return (g->phase >= PHASE_WAIT_STATUS && g->phase != PHASE_OFFLINE) ||
	       (g->phase == PHASE_PROBE && g->probe_hold_sent);
}

static void run_timers(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->phase <= PHASE_INIT && g->now >= g->phase_deadline) {
		connect_timed_out(m);
		if (g->fd < 0)
			return;
	}
	if (g->cancel != CANCEL_NONE && g->now >= g->cancel_deadline)
		cancel_timed_out(m);
	if (polling(g) && g->now >= g->next_poll) {
		if (!g->status_sent_at || g->now - g->status_sent_at > STATUS_REPLY_LOST_USEC)
			send_realtime(m, RT_STATUS);
		g->next_poll = g->now + 1000000u / m->cfg.status_hz;
	}
	check_stall(m);
}

/* ---------------------------------------------------------------- ops */

static int grbl_open(mill_t *m)
{
	char err[256];
	grbl_t *g = calloc(1, sizeof *g);
	if (!g)
		return -ENOMEM;
	int fd;
	if (m->cfg.fd >= 0) {
		fd = m->cfg.fd;
		int r = serial_configure(fd, m->cfg.baud, m->cfg.dtr, err, sizeof err);
		if (r < 0) {
			free(g);
			return log_error(r, "%s: %s", m->device, err);
		}
	} else {
		fd = serial_open(m->device, m->cfg.baud, m->cfg.dtr, err, sizeof err);
		if (fd < 0) {
			free(g);
			return log_error(fd, "%s", err);
		}
	}
	g->fd = fd;
	g->now = mill_now_usec();
	g->last_rx = g->now;
	/* An adopted descriptor is a link that was already talking: no banner will come. */
	g->phase = m->cfg.fd >= 0 ? PHASE_INIT : PHASE_WAIT_BANNER;
	m->priv = g;
	connect_deadline_from_now(m);
	m->info.planner_blocks = 15;
	if (g->phase == PHASE_INIT) {
		enter_init(m);
		queue_window(m);  /* written once the caller polls: no event can come from here */
	}
	m->status.state = MILL_CONNECTING;
	return 0;
}

static void grbl_close(mill_t *m)
{
	grbl_t *g = G(m);
	if (!g)
		return;
	if (g->fd >= 0)
		close(g->fd);
	drop_commands(g);
	free(g->commands);
	free_program(g);
	free(g->out);
	free(g);
}

static int grbl_fd(const mill_t *m) { return G(m)->fd; }

static short grbl_poll_events(const mill_t *m)
{
	const grbl_t *g = G(m);
	return g->fd < 0 ? 0 : (short)(POLLIN | (g->out_len || g->rt_len ? POLLOUT : 0));
}

static uint64_t grbl_next_deadline(const mill_t *m)
{
	const grbl_t *g = G(m);
	if (g->fd < 0)
		return UINT64_MAX;
	uint64_t d = g->phase <= PHASE_INIT ? g->phase_deadline : UINT64_MAX;
	if (polling(g))
		d = MIN(d, g->next_poll);
	if (g->cancel != CANCEL_NONE)
		d = MIN(d, g->cancel_deadline);
	if (g->phase != PHASE_READY || g->stall_reported)
		return d;  /* stalls are only watched for once connected (check_stall) */
	uint64_t limit = stall_limit_usec(m);
	if (g->sent_count)
		d = MIN(d, g->last_rx + limit);
	if (g->idle_unanswered_since)
		d = MIN(d, g->idle_unanswered_since + limit);
	return d;
}

static int grbl_dispatch(mill_t *m, uint64_t now)
{
	grbl_t *g = G(m);
	g->now = now;
	if (g->fd < 0)
		return 0;
	read_input(m);
	if (g->fd < 0)
		return 0;
	run_timers(m);
	fill_window(m);
	return 0;
}

/* The longest line GRBL takes, in characters after compaction: its line
 * buffer (LINE_BUFFER_SIZE, the terminator included) and, when counting,
 * the receive window less the newline. A longer line is refused (error:11)
 * only when GRBL gets to it — in the middle of a cut — so it is refused
 * here, before anything is sent. */
static size_t line_chars_max(const mill_t *m)
{
	size_t n = GRBL_LINE_BUFFER_SIZE - 1;
	if (G(m)->use_counting)
		n = MIN(n, (size_t)m->info.rx_buffer - 2);
	return MIN(n, (size_t)LINE_MAX_BYTES - 1);
}

static int grbl_start(mill_t *m, const char *const *lines, size_t n_lines)
{
	grbl_t *g = G(m);
	g->now = mill_now_usec();
	if (g->phase != PHASE_READY)
		return -ENOTCONN;
	if (g->job != JOB_NONE && g->job != JOB_STOPPED)
		return -EBUSY;
	if (m->status.state != MILL_IDLE)
		return -EBUSY;
	struct program_line *prog = calloc(n_lines ? n_lines : 1, sizeof *prog);
	if (!prog)
		return -ENOMEM;
	gcode_tracker_t tracker;
	gcode_tracker_init(&tracker, m->status.wpos, g->have_wco, m->info.steps_per_mm);
	for (size_t i = 0; i < n_lines; i++) {
		char buf[LINE_MAX_BYTES];
		size_t n = gcode_compact(lines[i], buf, sizeof buf);
		if (n > line_chars_max(m)) {
			log_error(-EMSGSIZE, "program line %zu is %zu characters after removing spaces and comments; "
				  "GRBL takes at most %zu (it would reject the line mid-cut): split it, or shorten its "
				  "numbers", i + 1, n, line_chars_max(m));
			g->prog = prog;
			g->n_prog = i;
			free_program(g);
			return -EMSGSIZE;
		}
		prog[i].text = strdup(buf);
		if (!prog[i].text) {
			g->prog = prog;
			g->n_prog = i;
			free_program(g);
			return -ENOMEM;
		}
		prog[i].len = (unsigned short)n;
		prog[i].noop = n == 0 || !strcmp(buf, "%");
		prog[i].eeprom = gcode_writes_eeprom(buf);
		prog[i].adds_block = !prog[i].noop && gcode_tracker_adds_block(&tracker, buf);
	}
	free_program(g);
	g->prog = prog;
	g->n_prog = n_lines;
	g->check_errors = 0;
	g->blocks.count = 0;
	if (m->cfg.check_first) {
		g->job = JOB_CHECK_ENTER;
		g->next_line = g->acked = 0;
		/* what the reset on leaving check mode will clear */
		g->modal_before[0] = 0;
		memcpy(g->wpos_before, m->status.wpos, sizeof g->wpos_before);
		send_line(m, "$G", 2, ORIGIN_MODAL, SIZE_MAX, false);
		send_line(m, "$#", 2, ORIGIN_OFFSETS, SIZE_MAX, false);
		send_line(m, "$C", 2, ORIGIN_CHECK_ENTER, SIZE_MAX, false);
	} else
		start_cutting(m);
	fill_window(m);
	return 0;
}

/* The driver's state for a request from the user (hold, resume, cancel, a
 * command) with its clock set to now, or NULL while no controller is
 * connected. */
static grbl_t *connected(mill_t *m)
{
	grbl_t *g = G(m);
	g->now = mill_now_usec();
	return g->fd >= 0 ? g : NULL;
}

static int grbl_hold(mill_t *m)
{
	grbl_t *g = connected(m);
	if (!g)
		return -ENOTCONN;
	send_realtime(m, RT_HOLD_AND_STATUS);
	return 0;
}

static int grbl_resume(mill_t *m)
{
	grbl_t *g = connected(m);
	if (!g)
		return -ENOTCONN;
	if (m->status.state != MILL_HOLD || !m->status.hold_complete)
		return -EAGAIN;
	if (g->job == JOB_PAUSED)
		g->job = JOB_CUTTING;
	/* Until a report answers a `?` sent after this `~`, the stored Hold:0
	 * is history: GRBL prints a report before it acts on a cycle start that
	 * arrived in the same pass, and the machine may be accelerating. */
	g->reports_before_fresh = g->status_sent_at ? 2 : 1;
	send_realtime(m, RT_RESUME_AND_STATUS);
	fill_window(m);
	return 0;
}

static int grbl_cancel(mill_t *m)
{
	grbl_t *g = connected(m);
	if (!g)
		return -ENOTCONN;
	if (g->cancel != CANCEL_NONE)
		return 0;
	stop_job(m);
	drop_commands(g);
	g->out_len = 0;  /* unsent line bytes never reach the controller */
	/* Only states in which nothing can start moving skip the hold: the last
	 * report may be old (after a resume it is), and a reset while moving
	 * loses the position. */
	mill_state_t s = m->status.state;
	g->cancel_idle_reports = 0;
	bool still = (s == MILL_HOLD && m->status.hold_complete) || s == MILL_ALARM || s == MILL_CHECK;
	if (still && !g->reports_before_fresh)
		cancel_step(m, CANCEL_RESETTING, RT_RESET);
	else
		cancel_step(m, CANCEL_HOLDING, RT_HOLD_AND_STATUS);
	return 0;
}

static int grbl_command(mill_t *m, const char *line)
{
	grbl_t *g = connected(m);
	if (!g)
		return -ENOTCONN;
	char buf[LINE_MAX_BYTES];
	size_t n = gcode_compact(line, buf, sizeof buf);
	if (n == 0)
		return -EINVAL;
	if (n > line_chars_max(m))
		return -EMSGSIZE;
	int r = queue_command(m, buf, ORIGIN_USER);
	if (r < 0)
		return r;
	fill_window(m);
	return 0;
}

const struct mill_ops mill_grbl_ops = {
	.name = "grbl",
	.open = grbl_open,
	.close = grbl_close,
	.fd = grbl_fd,
	.poll_events = grbl_poll_events,
	.next_deadline = grbl_next_deadline,
	.dispatch = grbl_dispatch,
	.start = grbl_start,
	.hold = grbl_hold,
	.resume = grbl_resume,
	.cancel = grbl_cancel,
	.command = grbl_command,
};
