/*
 * linuxcnc.c — the LinuxCNC mill driver: a running LinuxCNC, driven through
 * linuxcncrsh (its TCP text protocol) on the same machine.
 *
 * The program is not streamed: LinuxCNC's task reads it from a file through
 * its own interpreter, which checks every line before it moves anything.
 * mill_start() writes the lines to a fresh file (in $RUNTIME_DIRECTORY,
 * else $TMPDIR or /tmp, mode 0644 so LinuxCNC's user can read it), then
 * asks for `set mode auto`, `set abort` (which closes a file the
 * interpreter still holds), `set open FILE`, checks `get program` names it,
 * reads `get program_line`, and `set run`. The file holds exactly the caller's lines, so LinuxCNC's
 * 1-based program line L is the caller's 0-based line L-1.
 *
 * Progress: `get program_line` is the line of the motion being executed
 * (the trajectory planner's, not the interpreter's read-ahead), so every
 * line before it has been executed: lines_executed = L - 1. A canned-cycle
 * line is one pit, so a pit counts once the motion of the next line has
 * begun. The previous program's last line, which program_line shows
 * until the new program's first motion, is read before `set run` and never
 * counted, and neither is an idle report's line (the interpreter's, read
 * ahead of the motion). When the program goes idle the driver checks that no line after L
 * moves the machine before it calls the program DONE: a program aborted
 * from another LinuxCNC screen stops with lines still to run, and is an
 * alarm, never a finished plate.
 *
 * Status comes from a batch of gets sent together every 1/status_hz
 * (estop, machine, mode, program_status, program_line, joint_homed,
 * abs_act_pos, rel_act_pos, joint_limit, joint_fault, error). linuxcncrsh
 * answers requests in order, one line each with `set verbose on`, so the
 * driver keeps a FIFO of the replies it expects and pipelines freely. The
 * state it reports: e-stop, machine off, a hard limit, a joint fault or any
 * joint not homed is MILL_ALARM (with mill_status_t.alarm saying which,
 * LINUXCNC_ALARM_*), a running program RUN, a paused one HOLD (complete
 * once two reports show the same position), else IDLE. Entering e-stop,
 * machine off, a limit or a fault raises MILL_EVENT_ALARM with LinuxCNC's
 * own error text (e.g. "joint 0 following error"); an interpreter error
 * that stops the program is a LINE_ERROR.
 *
 * Machine control: hold is `set pause`, resume `set resume` (once the
 * pause has stopped the motion), cancel `set abort` and `set spindle off`.
 * mill_unlock ("$X" through mill_command) resets the e-stop and turns the
 * machine on; mill_home ("$H") does that and homes all joints (`set home
 * -1`) unless every joint already is: LinuxCNC keeps its homes through an
 * e-stop, and re-homing a machine without home switches would move its
 * zero. Any other mill_command line is MDI. mill_spindle_stop aborts a
 * program on the machine (LinuxCNC takes no spindle command in auto mode,
 * and its pause keeps the spindle on), then `set spindle off`. A job does not start unless
 * every joint is homed (-EPERM, with the reason in the log).
 *
 * linuxcncrsh obeys one session at a time, the last to `set enable`: an
 * operator's client may take it, so every sequence of sets takes it back
 * first. A program a pitmilld that died left running (one of our files)
 * is aborted at connect, so the job resumes from its journal.
 */
#include "drivers/linuxcnc.h"
#include "drivers/mill_driver.h"

#include "common/fileio.h"
#include "common/log.h"
#include "common/macro.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

enum {
	LINUXCNC_ALARM_ESTOP = 1,
	LINUXCNC_ALARM_MACHINE_OFF = 2,
	LINUXCNC_ALARM_LIMIT = 3,
	LINUXCNC_ALARM_FAULT = 4,
	LINUXCNC_ALARM_NOT_HOMED = 5,
	LINUXCNC_ALARM_STOPPED = 6,   /* the program stopped short without an error */
	LINUXCNC_ALARM_REFUSED = 7,   /* a command of the start sequence was refused */
};

/* What a reply we wait for is, and what to do with it. */
typedef enum expect {
	EX_HELLO, EX_VERBOSE, EX_ENABLE, EX_DRAIN_ERROR,
	EX_ESTOP, EX_MACHINE, EX_MODE, EX_STATUS, EX_LINE, EX_HOMED, EX_ABS, EX_REL, EX_LIMIT, EX_FAULT, EX_ERROR,
	EX_SET,          /* a set in no sequence: only a NAK matters (logged) */
	EX_START_SET,    /* a set of the start sequence */
	EX_START_PROGRAM,/* get program: must name our file */
	EX_START_LINE,   /* get program_line before the run: the old program's, stale */
	EX_RUN,          /* set run */
	EX_START_ERROR,  /* get error after a refusal: ends the start with an alarm */
	EX_COMMAND_SET,  /* a set of a home/unlock/MDI command */
	EX_COMMAND_ERROR,/* get error after a refused command: ends it */
	EX_SPINDLE_OFF,  /* set spindle off of mill_spindle_stop: answers it */
} expect_t;

typedef struct pending {
	expect_t what;
	uint64_t sent;
	char cmd[48];       /* the request, for messages */
} pending_t;

#define ECHO_OFF "set echo off"
#define PROGRAM_PREFIX "pitmill-linuxcnc-"

typedef enum command_kind { CMD_NONE, CMD_UNLOCK, CMD_HOME, CMD_MDI } command_kind_t;

/* One batch of status gets, as answered. */
typedef struct report {
	bool estop, machine_on;
	char mode[16], program_status[16];
	size_t line;
	int homed;              /* joints homed, of `joints` */
	double abs[3], rel[3];
	bool hard_limit, fault;
	char limit_joint[48];
	char error[256];        /* LinuxCNC's error text, "" for none */
} report_t;

typedef struct lcnc {
	mill_request_t request;     /* what the command in flight answers (COMMAND_DONE) */
	linuxcnc_address_t addr;
	int fd;
	bool tcp_connecting, connected;
	uint64_t connect_deadline;
	char rbuf[8192];
	size_t rlen;
	char *wbuf;
	size_t wlen, wcap;
	pending_t *pend;
	size_t pend_head, pend_n, pend_cap;
	bool stalled;
	int joints;

	uint64_t next_poll;
	bool poll_out;          /* a status batch is in flight */
	report_t cur, prev;
	bool have_prev;
	char errors[512];       /* the error texts gathered since the last report */

	/* the program */
	char path[PATH_MAX];
	unsigned path_serial;
	size_t n_lines, last_motion_line; /* 1-based LinuxCNC line of the last moving line */
	size_t prev_motion_line;          /* and of the moving line before it */
	size_t max_active_line;           /* the furthest line a running report showed */
	bool starting, running, seen_running, cancelling, hold_requested;
	size_t stale_line;      /* program_line as the run began: the previous program's last */
	bool line_fresh;        /* program_line has moved off stale_line: it is this program's */
	unsigned idle_polls_after_run;
	char refused[96];
	char found_program[PATH_MAX]; /* the file LinuxCNC had open as we connected */

	/* a home, unlock or MDI command in progress */
	command_kind_t command;
	bool command_acked, command_refused;
	unsigned command_polls;

	int last_alarm;
	mill_state_t reported_state;
	bool reported_hold_complete;
} lcnc_t;

static lcnc_t *L(const mill_t *m) { return m->priv; }

/* Copies src into dst, cut to fit: replies and errors are for people. */
static void set_text(char *dst, size_t dstsz, const char *src)
{
	size_t n = strnlen(src, dstsz - 1);
	memcpy(dst, src, n);
	dst[n] = 0;
}

/* ---------------------------------------------------------------- the wire */

static int append_write(lcnc_t *l, const char *line, size_t n)
{
	if (l->wlen + n > l->wcap) {
		size_t cap = MAX(l->wcap * 2, l->wlen + n + 1024);
		char *w = realloc(l->wbuf, cap);
		if (!w)
			return -ENOMEM;
		l->wbuf = w, l->wcap = cap;
	}
	memcpy(l->wbuf + l->wlen, line, n);
	l->wlen += n;
	return 0;
}

static int queue_request(lcnc_t *l, expect_t what, const char *fmt, ...) _printf_(3, 4);
static int queue_request(lcnc_t *l, expect_t what, const char *fmt, ...)
{
	char line[PATH_MAX + 64];
	va_list ap;
	va_start(ap, fmt);
	int n = vsnprintf(line, sizeof line - 2, fmt, ap);
	va_end(ap);
	if (n < 0 || (size_t)n >= sizeof line - 2)
		return -ENAMETOOLONG;
	if (l->pend_n == l->pend_cap) {
		size_t cap = MAX(l->pend_cap * 2, (size_t)32);
		pending_t *p = malloc(cap * sizeof *p);
		if (!p)
			return -ENOMEM;
		for (size_t i = 0; i < l->pend_n; i++)
			p[i] = l->pend[(l->pend_head + i) % l->pend_cap];
		free(l->pend);
		l->pend = p, l->pend_cap = cap, l->pend_head = 0;
	}
	pending_t *p = &l->pend[(l->pend_head + l->pend_n) % l->pend_cap];
	*p = (pending_t){ .what = what, .sent = mill_now_usec() };
	set_text(p->cmd, sizeof p->cmd, line);
	memcpy(line + n, "\r\n", 2);
	int r = append_write(l, line, (size_t)n + 2);
	if (r < 0)
		return r;
	l->pend_n++;
	return 0;
}

static int flush_writes(mill_t *m)
{
	lcnc_t *l = L(m);
	while (l->wlen) {
		ssize_t n = send(l->fd, l->wbuf, l->wlen, MSG_NOSIGNAL | MSG_DONTWAIT);
		if (n < 0) {
			if (errno == EAGAIN || errno == EINTR)
				return 0;
			return negative_errno();
		}
		memmove(l->wbuf, l->wbuf + n, l->wlen - (size_t)n);
		l->wlen -= (size_t)n;
	}
	return 0;
}

static void disconnect(mill_t *m, const char *why)
{
	lcnc_t *l = L(m);
	if (l->fd >= 0)
		close(l->fd);
	l->fd = -1;
	l->connected = l->tcp_connecting = false;
	l->pend_n = 0;
	l->wlen = 0;
	l->running = l->starting = false;
	m->status.state = MILL_OFFLINE;
	mill_emit(m, MILL_EVENT_DISCONNECTED, 0, 0, why);
}

/* ---------------------------------------------------------------- opening */

static int lcnc_open(mill_t *m)
{
	char err[256];
	linuxcnc_address_t addr;
	int r = linuxcnc_parse_address(m->device, &addr, err, sizeof err);
	if (r < 0)
		return log_error(r, "%s", err);
	struct addrinfo hints = { .ai_family = AF_UNSPEC, .ai_socktype = SOCK_STREAM, .ai_flags = AI_NUMERICSERV };
	struct addrinfo *ai = NULL;
	int g = getaddrinfo(addr.host, addr.port, &hints, &ai);
	if (g != 0)
		return log_error(-EHOSTUNREACH, "linuxcnc: cannot resolve '%s': %s", addr.host, gai_strerror(g));
	_cleanup_close_ int fd = socket(ai->ai_family, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
	if (fd < 0) {
		freeaddrinfo(ai);
		return negative_errno();
	}
	int one = 1;
	setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
	r = connect(fd, ai->ai_addr, ai->ai_addrlen);
	freeaddrinfo(ai);
	if (r < 0 && errno != EINPROGRESS)
		return log_error(negative_errno(), "linuxcnc: cannot connect to linuxcncrsh at %s:%s (is LinuxCNC running "
				 "with DISPLAY = linuxcncrsh, or linuxcncrsh loaded next to its GUI?)", addr.host, addr.port);
	lcnc_t *l = calloc(1, sizeof *l);
	if (!l)
		return -ENOMEM;
	l->addr = addr;
	l->fd = TAKE_FD(fd);
	l->tcp_connecting = true;
	l->joints = 3;
	l->connect_deadline = mill_now_usec() + (uint64_t)m->cfg.connect_timeout_ms * 1000u;
	l->reported_state = MILL_CONNECTING;
	m->priv = l;
	m->status.state = MILL_CONNECTING;
	m->info.homing_enabled = true;
	m->info.soft_limits = true;
	m->info.planner_blocks = -1;
	m->info.rx_buffer = -1;
	snprintf(m->info.firmware, sizeof m->info.firmware, "LinuxCNC");
	return 0;
}

static void remove_program_file(lcnc_t *l)
{
	if (l->path[0])
		unlink(l->path);
	l->path[0] = 0;
}

static void lcnc_close(mill_t *m)
{
	lcnc_t *l = L(m);
	if (!l)
		return;
	if (l->fd >= 0)
		close(l->fd);
	remove_program_file(l);
	free(l->wbuf);
	free(l->pend);
	free(l);
}

static int lcnc_fd(const mill_t *m) { return L(m)->fd; }

static short lcnc_poll_events(const mill_t *m)
{
	const lcnc_t *l = L(m);
	if (l->fd < 0)
		return 0;
	return (short)(l->tcp_connecting ? POLLOUT : POLLIN | (l->wlen ? POLLOUT : 0));
}

static uint64_t lcnc_next_deadline(const mill_t *m)
{
	const lcnc_t *l = L(m);
	if (l->fd < 0)
		return UINT64_MAX;
	if (!l->connected)
		return l->connect_deadline;
	uint64_t d = l->poll_out ? UINT64_MAX : l->next_poll;
	if (l->pend_n && !l->stalled)
		d = MIN(d, l->pend[l->pend_head].sent + (uint64_t)m->cfg.stall_timeout_ms * 1000u);
	return d;
}

/* Reads [KINS] JOINTS from the INI LinuxCNC runs (both on one machine), so
 * the homed check covers every joint of a gantry; 3 if it cannot be read. */
static void learn_joints(lcnc_t *l, const char *ini_path)
{
	_cleanup_free_ char *text = NULL;
	if (read_file_full(ini_path, 1 << 20, &text, NULL) < 0)
		return;
	int n = linuxcnc_ini_joints(text);
	if (n > 0)
		l->joints = n;
}

static int send_hello(mill_t *m)
{
	lcnc_t *l = L(m);
	int r = queue_request(l, EX_HELLO, "hello %s pitmill 1.0", l->addr.connect_pw);
	/* Whether linuxcncrsh echoes this very line depends on how it was read
	 * (it does for a line alone, not for one in a batch): it gets no
	 * place in the reply FIFO, and the reader drops the echo if it comes. */
	if (r >= 0)
		r = append_write(l, ECHO_OFF "\r\n", strlen(ECHO_OFF) + 2);
	if (r >= 0)
		r = queue_request(l, EX_VERBOSE, "set verbose on");
	if (r >= 0)
		r = queue_request(l, EX_ENABLE, "set enable %s", l->addr.enable_pw);
	if (r >= 0)
		r = queue_request(l, EX_SET, "get inifile");
	if (r >= 0)
		r = queue_request(l, EX_SET, "get program");
	/* Errors LinuxCNC logged before we came are not ours: read them away. */
	if (r >= 0)
		r = queue_request(l, EX_DRAIN_ERROR, "get error");
	return r;
}

/* linuxcncrsh lets one session at a time command LinuxCNC: the last to
 * `set enable`. An operator's client may have taken it since, so every
 * sequence of sets takes it back first. */
static int take_control(lcnc_t *l)
{
	return queue_request(l, EX_SET, "set enable %s", l->addr.enable_pw);
}

/* ---------------------------------------------------------------- status */

static int queue_poll(mill_t *m)
{
	lcnc_t *l = L(m);
	static const struct { expect_t what; const char *cmd; } batch[] = {
		{ EX_ESTOP, "get estop" }, { EX_MACHINE, "get machine" }, { EX_MODE, "get mode" },
		{ EX_STATUS, "get program_status" }, { EX_LINE, "get program_line" }, { EX_HOMED, "get joint_homed" },
		{ EX_ABS, "get abs_act_pos" }, { EX_REL, "get rel_act_pos" }, { EX_LIMIT, "get joint_limit" },
		{ EX_FAULT, "get joint_fault" }, { EX_ERROR, "get error" },
	};
	l->cur = (report_t){ 0 };
	for (size_t i = 0; i < ARRAY_SIZE(batch); i++) {
		int r = queue_request(l, batch[i].what, "%s", batch[i].cmd);
		if (r < 0)
			return r;
	}
	l->poll_out = true;
	return 0;
}

static void append_error(lcnc_t *l, const char *text)
{
	size_t n = strlen(l->errors);
	if (n && n < sizeof l->errors - 3)
		strcat(l->errors, "; ");
	n = strlen(l->errors);
	snprintf(l->errors + n, sizeof l->errors - n, "%s", text);
}

static void parse_positions(const linuxcnc_reply_t *rp, double *pos)
{
	for (size_t a = 0; a < 3 && a < rp->n_words; a++)
		pos[a] = strtod(rp->word[a], NULL);
}

static const char *alarm_text(int code)
{
	switch (code) {
	case LINUXCNC_ALARM_ESTOP:
		return "LinuxCNC is in e-stop: release the e-stop, then unlock (or home) the machine";
	case LINUXCNC_ALARM_MACHINE_OFF:
		return "LinuxCNC's machine is off: unlock (or home) to turn it on";
	case LINUXCNC_ALARM_LIMIT:
		return "a joint is on a hard limit";
	case LINUXCNC_ALARM_FAULT:
		return "a joint (amplifier) fault";
	case LINUXCNC_ALARM_NOT_HOMED:
		return "not every joint is homed: home the machine before a job can start";
	default:
		return "";
	}
}

/* The alarm a report shows, 0 for none, most serious first. */
static int report_alarm(const lcnc_t *l, const report_t *rp)
{
	if (rp->estop)
		return LINUXCNC_ALARM_ESTOP;
	if (rp->hard_limit)
		return LINUXCNC_ALARM_LIMIT;
	if (rp->fault)
		return LINUXCNC_ALARM_FAULT;
	if (!rp->machine_on)
		return LINUXCNC_ALARM_MACHINE_OFF;
	if (rp->homed < l->joints)
		return LINUXCNC_ALARM_NOT_HOMED;
	return 0;
}

static void emit_alarm(mill_t *m, int code, const char *lcnc_error)
{
	char text[768];
	snprintf(text, sizeof text, "%s%s%s", alarm_text(code), lcnc_error[0] ? " (LinuxCNC: " : "", lcnc_error);
	if (lcnc_error[0])
		strcat(text, ")");
	mill_emit(m, MILL_EVENT_ALARM, 0, code, text);
}

static void finish_command(mill_t *m, int code, const char *text)
{
	lcnc_t *l = L(m);
	l->command = CMD_NONE;
	mill_event_t ev = { .kind = MILL_EVENT_COMMAND_DONE, .request = l->request, .code = code, .text = text };
	mill_emit_event(m, &ev);
}

/* A home, unlock or MDI command waits for the reports to show it done. */
static void advance_command(mill_t *m, const report_t *rp, int alarm)
{
	lcnc_t *l = L(m);
	if (l->command == CMD_NONE || !l->command_acked)
		return;
	l->command_polls++;
	switch (l->command) {
	case CMD_UNLOCK:
		if (!rp->estop && rp->machine_on)
			finish_command(m, 0, "machine on");
		else if (l->command_polls > 3)
			finish_command(m, -EIO, rp->estop ? "the e-stop is still on: release it on the machine"
							  : "the machine did not turn on");
		break;
	case CMD_HOME:
		if (alarm == 0)
			finish_command(m, 0, "homed");
		else if (alarm != LINUXCNC_ALARM_NOT_HOMED && l->command_polls > 3)
			finish_command(m, -EIO, alarm_text(alarm));
		break;
	case CMD_MDI:
		if (l->command_polls > 1 && strcmp(rp->program_status, "RUNNING"))
			finish_command(m, rp->error[0] ? -EIO : 0, rp->error[0] ? rp->error : "done");
		break;
	case CMD_NONE:
		break;
	}
}

/* The program's progress, its end, or why it stopped. */
static void advance_program(mill_t *m, const report_t *rp, int alarm)
{
	lcnc_t *l = L(m);
	if (!l->running)
		return;
	bool active = !strcmp(rp->program_status, "RUNNING") || !strcmp(rp->program_status, "PAUSED");
	if (active)
		l->seen_running = true;
	/* After a program that ran to its end, program_line keeps its last line
	 * until the next program's first motion: never progress of this one. */
	if (rp->line != l->stale_line)
		l->line_fresh = true;
	size_t line = l->line_fresh ? rp->line : 0;
	/* Only a running or paused program's line is its motion's: once idle
	 * (ended, aborted, e-stopped) LinuxCNC shows the interpreter's line,
	 * which reads ahead of the motion. */
	if (line > 0 && active) {
		l->max_active_line = MAX(l->max_active_line, line);
		mill_set_executed(m, MIN(line - 1, l->n_lines));
	}
	if (l->cancelling && !active) {
		l->running = l->cancelling = false;
		mill_emit(m, MILL_EVENT_CANCELLED, 0, 0, alarm && alarm != LINUXCNC_ALARM_NOT_HOMED
			  ? "the program was already stopped by LinuxCNC's alarm; position kept (LinuxCNC keeps its homes)"
			  : "aborted, spindle off, position kept");
		return;
	}
	if (alarm && alarm != LINUXCNC_ALARM_NOT_HOMED) {
		l->running = false;  /* LinuxCNC aborts a program on e-stop, limits and faults */
		return;              /* the alarm itself is reported by evaluate() */
	}
	if (active)
		return;
	if (!l->seen_running && line == 0 && !rp->error[0] && ++l->idle_polls_after_run < 10)
		return;  /* task has not taken the run yet */
	l->running = false;
	if (rp->error[0]) {
		mill_emit(m, MILL_EVENT_LINE_ERROR, line > 0 ? line - 1 : 0, 0, rp->error);
	} else if (line >= l->last_motion_line && l->max_active_line >= l->prev_motion_line) {
		mill_set_executed(m, l->n_lines);
		m->status.state = MILL_IDLE;
		mill_emit(m, MILL_EVENT_DONE, 0, 0, "program ended");
	} else {
		char text[256];
		snprintf(text, sizeof text, "LinuxCNC stopped the program at line %zu of %zu without an error "
			 "(aborted from another LinuxCNC screen?)", line, l->n_lines);
		mill_emit(m, MILL_EVENT_ALARM, 0, LINUXCNC_ALARM_STOPPED, text);
	}
}

static mill_state_t report_state(const report_t *rp, int alarm)
{
	if (alarm)
		return MILL_ALARM;
	if (!strcmp(rp->program_status, "PAUSED"))
		return MILL_HOLD;
	if (!strcmp(rp->program_status, "RUNNING"))
		return MILL_RUN;
	return MILL_IDLE;
}

/* Is `path` a program file this driver writes (of any pitmilld)? */
static bool ours(const char *path)
{
	const char *base = strrchr(path, '/');
	return !strncmp(base ? base + 1 : path, PROGRAM_PREFIX, strlen(PROGRAM_PREFIX));
}

/* At connect, LinuxCNC still runs (or holds) a program a pitmilld that
 * died left it: like the GRBL driver's hold and reset of a board that
 * kept moving, it is aborted with the position kept, so the job resumes
 * from its journal with a program of its remainder, and nothing it
 * drilled meanwhile is lost (at worst drilled again). A program someone
 * else runs is left alone: the machine is busy until it ends. */
static void abandoned_program(mill_t *m, const report_t *rp)
{
	lcnc_t *l = L(m);
	bool active = !strcmp(rp->program_status, "RUNNING") || !strcmp(rp->program_status, "PAUSED");
	if (!active || !ours(l->found_program))
		return;
	char text[PATH_MAX + 128];
	snprintf(text, sizeof text, "aborting %.*s, left running at line %zu by an earlier pitmilld", PATH_MAX,
		 l->found_program, rp->line);
	log_notice("linuxcnc: %s", text);
	if (take_control(l) >= 0 && queue_request(l, EX_SET, "set abort") >= 0)
		queue_request(l, EX_SET, "set spindle off");
	unlink(l->found_program);
	mill_emit(m, MILL_EVENT_MESSAGE, 0, 0, text);
}

static void evaluate(mill_t *m)
{
	lcnc_t *l = L(m);
	report_t *rp = &l->cur;
	set_text(rp->error, sizeof rp->error, l->errors);
	l->errors[0] = 0;
	int alarm = report_alarm(l, rp);
	mill_state_t state = report_state(rp, alarm);
	bool hold_complete = state == MILL_HOLD && l->have_prev && !strcmp(l->prev.program_status, "PAUSED") &&
			     !memcmp(rp->abs, l->prev.abs, sizeof rp->abs);
	memcpy(m->status.mpos, rp->abs, sizeof rp->abs);
	memcpy(m->status.wpos, rp->rel, sizeof rp->rel);
	m->status.alarm = alarm;
	m->status.state = state;
	m->status.hold_complete = hold_complete;

	bool first = !l->connected;
	if (first) {
		l->connected = true;
		mill_emit(m, MILL_EVENT_CONNECTED, 0, 0, m->info.firmware);
		abandoned_program(m, rp);
		if (alarm)
			mill_emit(m, MILL_EVENT_MESSAGE, 0, alarm, alarm_text(alarm));
	} else if (alarm && alarm != LINUXCNC_ALARM_NOT_HOMED && alarm != l->last_alarm) {
		emit_alarm(m, alarm, rp->error);
	} else if (rp->error[0] && !l->running && l->command == CMD_NONE) {
		mill_emit(m, MILL_EVENT_MESSAGE, 0, 0, rp->error);
	}
	l->last_alarm = alarm;
	if (!first && (state != l->reported_state || hold_complete != l->reported_hold_complete))
		mill_emit(m, MILL_EVENT_STATE, 0, 0, mill_state_name(state));
	l->reported_state = state;
	l->reported_hold_complete = hold_complete;

	advance_program(m, rp, alarm);
	advance_command(m, rp, alarm);
	l->prev = *rp;
	l->have_prev = true;
}

/* ---------------------------------------------------------------- replies */

static void start_refused(mill_t *m, const char *cmd)
{
	lcnc_t *l = L(m);
	if (l->refused[0])
		return;
	set_text(l->refused, sizeof l->refused, cmd);
	queue_request(l, EX_START_ERROR, "get error");
}

static void handle_reply(mill_t *m, const pending_t *p, const char *line)
{
	lcnc_t *l = L(m);
	linuxcnc_reply_t rp;
	if (linuxcnc_parse_reply(line, &rp) < 0)
		return;
	report_t *c = &l->cur;
	char text[512];
	switch (p->what) {
	case EX_HELLO:
		if (strcmp(rp.key, "HELLO") || rp.n_words < 1 || strcmp(rp.word[0], "ACK")) {
			disconnect(m, "linuxcncrsh refused the connect password (hello NAK): give it in [machine] device "
				      "as CONNECTPW:ENABLEPW@HOST:PORT");
			return;
		}
		snprintf(m->info.firmware, sizeof m->info.firmware, "LinuxCNC (linuxcncrsh %.40s)", rp.rest + 4);
		break;
	case EX_VERBOSE:
		break;
	case EX_ENABLE:
		if (rp.nak) {
			disconnect(m, "linuxcncrsh refused the enable password (set enable NAK): give it in [machine] "
				      "device as CONNECTPW:ENABLEPW@HOST:PORT");
			return;
		}
		break;
	case EX_DRAIN_ERROR:
		if (strcmp(rp.key, "ERROR") || !strcmp(rp.rest, "OK")) {
			queue_poll(m);
		} else {
			log_info("linuxcnc: an earlier error, not ours: %s", rp.rest);
			queue_request(l, EX_DRAIN_ERROR, "get error");
		}
		break;
	case EX_ESTOP:
		c->estop = !strcmp(rp.rest, "ON");
		break;
	case EX_MACHINE:
		c->machine_on = !strcmp(rp.rest, "ON");
		break;
	case EX_MODE:
		set_text(c->mode, sizeof c->mode, rp.n_words ? rp.word[0] : "");
		break;
	case EX_STATUS:
		set_text(c->program_status, sizeof c->program_status, rp.n_words ? rp.word[0] : "");
		break;
	case EX_LINE:
		c->line = rp.n_words ? (size_t)strtoul(rp.word[0], NULL, 10) : 0;
		break;
	case EX_HOMED:
		for (int j = 0; j < l->joints && (size_t)j < rp.n_words; j++)
			c->homed += !strcmp(rp.word[j], "YES") || !strcmp(rp.word[j], "HOMED");
		break;
	case EX_ABS:
		parse_positions(&rp, c->abs);
		break;
	case EX_REL:
		parse_positions(&rp, c->rel);
		break;
	case EX_LIMIT:
		for (int j = 0; j < l->joints && (size_t)j < rp.n_words; j++)
			if (strstr(rp.word[j], "HARD"))
				c->hard_limit = true;
		break;
	case EX_FAULT:
		for (int j = 0; j < l->joints && (size_t)j < rp.n_words; j++)
			if (!strcmp(rp.word[j], "FAULT"))
				c->fault = true;
		break;
	case EX_ERROR:
		if (!strcmp(rp.key, "ERROR") && strcmp(rp.rest, "OK"))
			append_error(l, rp.rest);
		l->poll_out = false;
		l->next_poll = mill_now_usec() + 1000000u / m->cfg.status_hz;
		evaluate(m);
		break;
	case EX_SET:
		if (!strcmp(rp.key, "INIFILE"))
			learn_joints(l, rp.rest);
		else if (!strcmp(rp.key, "PROGRAM"))
			set_text(l->found_program, sizeof l->found_program, rp.rest);
		else if (rp.nak)
			log_warning(0, "linuxcnc: '%s' refused", p->cmd);
		break;
	case EX_START_SET:
	case EX_RUN:
		if (rp.nak) {
			start_refused(m, p->cmd);
		} else if (p->what == EX_RUN && !l->refused[0]) {
			l->starting = false;
			l->running = true;
			l->seen_running = false;
			l->idle_polls_after_run = 0;
		}
		break;
	case EX_START_LINE:
		l->stale_line = rp.n_words ? (size_t)strtoul(rp.word[0], NULL, 10) : 0;
		l->line_fresh = l->stale_line == 0;
		break;
	case EX_START_PROGRAM:
		if (strcmp(rp.rest, l->path)) {
			snprintf(text, sizeof text, "get program (LinuxCNC has '%.200s' open, not '%.200s')", rp.rest, l->path);
			start_refused(m, text);
		}
		break;
	case EX_START_ERROR:
		snprintf(text, sizeof text, "LinuxCNC refused '%s'%s%s; the program did not start", l->refused,
			 strcmp(rp.rest, "OK") ? ": " : "", strcmp(rp.rest, "OK") ? rp.rest : "");
		l->starting = false;
		l->refused[0] = 0;
		mill_emit(m, MILL_EVENT_ALARM, 0, LINUXCNC_ALARM_REFUSED, text);
		break;
	case EX_COMMAND_SET:
		if (rp.nak && !l->command_refused) {
			l->command_refused = true;
			set_text(l->refused, sizeof l->refused, p->cmd);
			queue_request(l, EX_COMMAND_ERROR, "get error");
		}
		break;
	case EX_SPINDLE_OFF: {
		mill_event_t ev = { .kind = MILL_EVENT_COMMAND_DONE, .request = MILL_REQUEST_SPINDLE_STOP,
				    .code = rp.nak ? -EIO : 0,
				    .text = rp.nak ? "LinuxCNC refused 'set spindle off'" : "spindle off" };
		mill_emit_event(m, &ev);
		break;
	}
	case EX_COMMAND_ERROR:
		if (strcmp(rp.rest, "OK"))
			snprintf(text, sizeof text, "LinuxCNC refused '%s': %s", l->refused, rp.rest);
		else
			snprintf(text, sizeof text, "LinuxCNC refused '%s'%s%s", l->refused, m->status.alarm ? ": " : "",
				 alarm_text(m->status.alarm));
		l->refused[0] = 0;
		finish_command(m, -EIO, text);
		break;
	}
}

/* The last set of a command is answered: the reports now show its effect. */
static bool command_last_reply(const lcnc_t *l)
{
	for (size_t i = 0; i < l->pend_n; i++)
		if (l->pend[(l->pend_head + i) % l->pend_cap].what == EX_COMMAND_SET)
			return false;
	return true;
}

static int read_replies(mill_t *m)
{
	lcnc_t *l = L(m);
	ssize_t n = recv(l->fd, l->rbuf + l->rlen, sizeof l->rbuf - 1 - l->rlen, MSG_DONTWAIT);
	if (n == 0) {
		disconnect(m, "linuxcncrsh closed the connection (LinuxCNC stopped?)");
		return 0;
	}
	if (n < 0) {
		if (errno == EAGAIN || errno == EINTR)
			return 0;
		char text[128];
		snprintf(text, sizeof text, "linuxcncrsh connection: %s", strerror(errno));
		disconnect(m, text);
		return 0;
	}
	l->rlen += (size_t)n;
	l->rbuf[l->rlen] = 0;
	char *start = l->rbuf;
	for (;;) {
		size_t len = strcspn(start, "\r\n");
		if (!start[len])
			break;
		start[len] = 0;
		char *line = start;
		start += len + 1;
		if (!*line || !strcasecmp(line, ECHO_OFF))
			continue;
		if (!l->pend_n) {
			log_debug("linuxcnc: unasked-for line: %s", line);
			continue;
		}
		pending_t p = l->pend[l->pend_head];
		l->pend_head = (l->pend_head + 1) % l->pend_cap;
		l->pend_n--;
		l->stalled = false;
		handle_reply(m, &p, line);
		if (l->fd < 0)
			return 0;
		if (p.what == EX_COMMAND_SET && l->command != CMD_NONE && command_last_reply(l))
			l->command_acked = true;
	}
	l->rlen = (size_t)(l->rbuf + l->rlen - start);
	memmove(l->rbuf, start, l->rlen);
	if (l->rlen == sizeof l->rbuf - 1) {
		disconnect(m, "linuxcncrsh sent a line longer than 8 KiB");
		return 0;
	}
	return 0;
}

static int lcnc_dispatch(mill_t *m, uint64_t now)
{
	lcnc_t *l = L(m);
	if (l->fd < 0)
		return 0;
	if (l->tcp_connecting) {
		struct pollfd p = { .fd = l->fd, .events = POLLOUT };
		if (poll(&p, 1, 0) > 0) {
			int e = 0;
			socklen_t len = sizeof e;
			getsockopt(l->fd, SOL_SOCKET, SO_ERROR, &e, &len);
			if (e) {
				char text[256];
				snprintf(text, sizeof text, "cannot connect to linuxcncrsh at %s:%s: %s", l->addr.host,
					 l->addr.port, strerror(e));
				disconnect(m, text);
				return 0;
			}
			l->tcp_connecting = false;
			int r = send_hello(m);
			if (r < 0)
				return r;
		}
	}
	if (!l->connected && now >= l->connect_deadline) {
		disconnect(m, "linuxcncrsh did not answer the hello and the first status in time");
		return 0;
	}
	if (!l->tcp_connecting) {
		read_replies(m);
		if (l->fd < 0)
			return 0;
	}
	if (l->connected && !l->poll_out && now >= l->next_poll) {
		int r = queue_poll(m);
		if (r < 0)
			return r;
	}
	if (l->connected && l->pend_n && !l->stalled &&
	    now >= l->pend[l->pend_head].sent + (uint64_t)m->cfg.stall_timeout_ms * 1000u) {
		l->stalled = true;
		char text[128];
		snprintf(text, sizeof text, "linuxcncrsh did not answer '%s'", l->pend[l->pend_head].cmd);
		mill_emit(m, MILL_EVENT_STALLED, 0, 0, text);
	}
	if (!l->tcp_connecting && l->fd >= 0) {
		int r = flush_writes(m);
		if (r < 0) {
			char text[128];
			snprintf(text, sizeof text, "linuxcncrsh connection: %s", strerror(-r));
			disconnect(m, text);
		}
	}
	return 0;
}

/* ---------------------------------------------------------------- the program */

/* Where LinuxCNC can read the program: pitmilld's RuntimeDirectory (its
 * /tmp is private under systemd), else $TMPDIR, else /tmp. */
static void program_dir(char *buf, size_t bufsz)
{
	const char *dir = getenv("RUNTIME_DIRECTORY");
	if (!dir || !*dir)
		dir = getenv("TMPDIR");
	if (!dir || !*dir)
		dir = "/tmp";
	snprintf(buf, bufsz, "%.*s", (int)strcspn(dir, ":"), dir);
}

static int write_program(mill_t *m, const char *const *lines, size_t n_lines)
{
	lcnc_t *l = L(m);
	size_t len = 0;
	for (size_t i = 0; i < n_lines; i++) {
		if (strpbrk(lines[i], "\r\n"))
			return log_error(-EINVAL, "linuxcnc: program line %zu holds a line break", i + 1);
		len += strlen(lines[i]) + 1;
	}
	_cleanup_free_ char *text = malloc(len + 1);
	if (!text)
		return -ENOMEM;
	size_t at = 0;
	l->last_motion_line = l->prev_motion_line = l->max_active_line = 0;
	for (size_t i = 0; i < n_lines; i++) {
		size_t n = strlen(lines[i]);
		memcpy(text + at, lines[i], n);
		at += n;
		text[at++] = '\n';
		if (linuxcnc_line_moves(lines[i])) {
			l->prev_motion_line = l->last_motion_line;
			l->last_motion_line = i + 1;
		}
	}
	remove_program_file(l);
	char dir[PATH_MAX - 64];
	program_dir(dir, sizeof dir);
	/* A new name every time: LinuxCNC must never run an older file left open. */
	snprintf(l->path, sizeof l->path, "%s/" PROGRAM_PREFIX "%d-%u.ngc", dir, (int)getpid(), ++l->path_serial);
	int r = write_file_atomic(l->path, text, at, 0644);
	if (r >= 0 && chmod(l->path, 0644) < 0)
		r = negative_errno();
	if (r < 0) {
		log_error(r, "linuxcnc: cannot write the program to %s", l->path);
		l->path[0] = 0;
		return r;
	}
	l->n_lines = n_lines;
	return 0;
}

static int lcnc_start(mill_t *m, const char *const *lines, size_t n_lines)
{
	lcnc_t *l = L(m);
	if (!l->connected)
		return -ENOTCONN;
	if (l->running || l->starting || l->command != CMD_NONE)
		return -EBUSY;
	if (m->status.state == MILL_ALARM)
		return log_error(-EPERM, "linuxcnc: the program cannot start: %s", alarm_text(m->status.alarm));
	if (m->status.state != MILL_IDLE)
		return log_error(-EBUSY, "linuxcnc: the program cannot start: LinuxCNC is %s, not idle",
				 mill_state_name(m->status.state));
	int r = write_program(m, lines, n_lines);
	if (r < 0)
		return r;
	l->refused[0] = 0;
	l->cancelling = l->hold_requested = false;
	r = take_control(l);
	if (r >= 0)
		r = queue_request(l, EX_START_SET, "set mode auto");
	if (r >= 0)
		r = queue_request(l, EX_START_SET, "set abort");
	if (r >= 0)
		r = queue_request(l, EX_START_SET, "set open %s", l->path);
	if (r >= 0)
		r = queue_request(l, EX_START_PROGRAM, "get program");
	if (r >= 0)
		r = queue_request(l, EX_START_LINE, "get program_line");
	if (r >= 0)
		r = queue_request(l, EX_RUN, "set run");
	if (r < 0)
		return r;
	l->starting = true;
	return 0;
}

static int lcnc_hold(mill_t *m)
{
	lcnc_t *l = L(m);
	if (!l->connected)
		return -ENOTCONN;
	l->hold_requested = true;
	int r = take_control(l);
	return r < 0 ? r : queue_request(l, EX_SET, "set pause");
}

static int lcnc_resume(mill_t *m)
{
	lcnc_t *l = L(m);
	if (!l->connected)
		return -ENOTCONN;
	if (m->status.state != MILL_HOLD || !m->status.hold_complete)
		return -EAGAIN;
	l->hold_requested = false;
	int r = take_control(l);
	return r < 0 ? r : queue_request(l, EX_SET, "set resume");
}

static int lcnc_cancel(mill_t *m)
{
	lcnc_t *l = L(m);
	if (!l->connected)
		return -ENOTCONN;
	int r = take_control(l);
	if (r >= 0)
		r = queue_request(l, EX_SET, "set abort");
	if (r >= 0)
		r = queue_request(l, EX_SET, "set spindle off");
	if (r < 0)
		return r;
	l->starting = false;
	l->cancelling = true;
	if (!l->running) {
		/* Nothing of ours was running (an alarm had stopped it): the
		 * next report confirms LinuxCNC is idle. */
		l->running = true;
		l->seen_running = true;
	}
	return 0;
}

static int lcnc_command(mill_t *m, const char *line, mill_request_t request)
{
	lcnc_t *l = L(m);
	if (!l->connected)
		return -ENOTCONN;
	if (l->command != CMD_NONE || l->running || l->starting)
		return -EBUSY;
	bool home = request == MILL_REQUEST_HOME, unlock = request == MILL_REQUEST_UNLOCK;
	if (!home && !unlock && strpbrk(line, "\r\n"))
		return -EINVAL;
	int r = take_control(l);
	if (home || unlock) {
		int alarm = m->status.alarm;
		if (r >= 0 && (alarm == LINUXCNC_ALARM_ESTOP || alarm == LINUXCNC_ALARM_LIMIT || alarm == LINUXCNC_ALARM_FAULT))
			r = queue_request(l, EX_COMMAND_SET, "set estop off");
		if (r >= 0 && alarm && alarm != LINUXCNC_ALARM_NOT_HOMED)
			r = queue_request(l, EX_COMMAND_SET, "set machine on");
		/* Homing needs manual mode; and with nothing else to do, the
		 * reports after its answer say whether the machine is ready. */
		if (r >= 0 && (home || !alarm))
			r = queue_request(l, EX_COMMAND_SET, "set mode manual");
		if (r >= 0 && home && l->prev.homed < l->joints)
			r = queue_request(l, EX_COMMAND_SET, "set home -1");
	} else if (r >= 0) {
		r = queue_request(l, EX_COMMAND_SET, "set mode mdi");
		if (r >= 0)
			r = queue_request(l, EX_COMMAND_SET, "set mdi %s", line);
	}
	if (r < 0)
		return r;
	l->command = home ? CMD_HOME : unlock ? CMD_UNLOCK : CMD_MDI;
	l->request = request;
	l->command_acked = l->command_refused = false;
	l->command_polls = 0;
	return 0;
}

/* LinuxCNC takes no spindle command while a program runs or is paused
 * (auto mode), and its pause keeps the spindle turning: a program on the
 * machine is aborted (the job resumes from its journal), then the spindle
 * is stopped in manual mode. Answered by the `set spindle off`. */
static int lcnc_spindle_stop(mill_t *m)
{
	lcnc_t *l = L(m);
	if (!l->connected)
		return -ENOTCONN;
	int r = take_control(l);
	if (r >= 0 && (l->running || l->starting)) {
		r = queue_request(l, EX_SET, "set abort");
		l->starting = false;
		l->running = l->cancelling = l->seen_running = true;
	}
	if (r >= 0)
		r = queue_request(l, EX_SET, "set mode manual");
	if (r >= 0)
		r = queue_request(l, EX_SPINDLE_OFF, "set spindle off");
	return r;
}

const struct mill_ops mill_linuxcnc_ops = {
	.name = "linuxcnc",
	.open = lcnc_open,
	.close = lcnc_close,
	.fd = lcnc_fd,
	.poll_events = lcnc_poll_events,
	.next_deadline = lcnc_next_deadline,
	.dispatch = lcnc_dispatch,
	.start = lcnc_start,
	.hold = lcnc_hold,
	.resume = lcnc_resume,
	.cancel = lcnc_cancel,
	.command = lcnc_command,
	.spindle_stop = lcnc_spindle_stop,
	/* jog, jog_cancel, probe and set_work_zero: not mapped yet (-EOPNOTSUPP) */
};
