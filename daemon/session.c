/*
 * session.c — the machine session (see session.h).
 *
 * The mill driver is a non-blocking state machine (drivers/mill.h): the
 * session puts its descriptor on the loop as an io source and its next
 * deadline as a timer, calls mill_dispatch() when either fires, and
 * re-arms both after every call into the driver. Driver events become job
 * states:
 *
 *   PROGRESS      pits whose completing line has executed are journaled
 *                 (pits.log, fsync'd) — executed, never merely accepted
 *   STATE         Hold -> held, Run -> running; "machine" events
 *   DONE          completed; the next job may start (autostart, not paused)
 *   CANCELLED     cancelled (or failed, after a rejected line)
 *   ALARM, RESET, STALLED, DISCONNECTED
 *                 stopped, with the reason; the queue pauses; a lost port
 *                 is reopened every few seconds; after an alarm or a stall
 *                 the machine is cancelled (hold, soft reset), so nothing
 *                 more is streamed
 *
 * A stopped job resumes through the recovery sequence (below, "the
 * recovery sequence"): home or unlock a controller that lost its position,
 * restore the job's work offset, then stream from the first unconfirmed
 * pit. When the controller connects, a stopped job learns whether it kept
 * its position (a daemon restart) or not (a power loss, a reset), and with
 * [machine] auto_resume a job stopped by a lost port resumes by itself if
 * it did. The open port is kept in systemd's fd store (daemon/fdstore.h).
 *
 * Starting a job never happens inside a driver callback: the scheduler's
 * request is deferred to the loop (the `kick` source), so the driver is
 * never re-entered from its own dispatch.
 *
 * With [spindle] driver = modbus the session also owns the VFD
 * (drivers/spindle.h; its eventfd is one more io source). The program then
 * carries no M3/M5 and the session sequences the spindle around the stream:
 * a job (new, or a stopped one restarted) starts the spindle at the
 * program's speed and streams nothing until AT_SPEED; a resume from a hold
 * in which the spindle stopped waits for AT_SPEED again before it lets the
 * feed go. Every path by which a job leaves the machine stops the spindle.
 * A spindle that cannot be trusted (FAULT, COMM_LOST, BROKEN_BIT, JAM, or
 * AT_SPEED_TIMEOUT) holds the feed first — a bit that stops turning in the
 * plate while the feed goes on breaks — then stops the spindle; the job is
 * held with the reason and the queue pauses.
 *
 * The load monitor is told when a plunge is in progress from the driver's
 * executed-line count: in the GRBL dialect every `G1 Z` line is a plunge
 * (or a peck) and nothing else is, so "the line executing now is a G1 Z" is
 * exact up to the driver's progress resolution. The canned-cycle dialects
 * put the hop and the plunge on one line, which executed-line counts cannot
 * split; there the monitor is never told of a plunge and so never judges.
 */
#include "daemon/session.h"
#include "daemon/fdstore.h"
#include "daemon/hooks.h"
#include "daemon/program.h"
#include "daemon/spool.h"
#include "common/fileio.h"
#include "common/log.h"
#include "common/macro.h"
#include "common/parse.h"
#include "drivers/mill.h"
#include "drivers/spindle.h"
#include "drivers/usb.h"

#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <sys/stat.h>
#include <poll.h>
#include <string.h>

#define RECONNECT_USEC (3 * 1000000ull)
#define SHUTDOWN_HOLD_USEC (15 * 1000000ull)
#define STATE_SAVE_USEC 1000000ull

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
	size_t next_pit;            /* the first pit not journaled yet */
	int journal_fd;
	off_t journal_len;            /* bytes of whole lines in it */
	uint64_t state_saved_usec;
	bool cancelling;
	char fail_reason[256];      /* a cancel that is really a failure */
	bool shutting_down;

	spindle_t *spindle;         /* [spindle] driver = modbus, else NULL */
	char spindle_map[16];       /* the map it was opened with */
	sd_event_source *spindle_io;
	bool streaming;             /* the job's program is on the mill (mill_start done) */
	enum spin_wait {
		SPIN_WAIT_NONE,
		SPIN_WAIT_START,    /* AT_SPEED starts the stream */
		SPIN_WAIT_RESUME,   /* AT_SPEED releases the feed hold */
	} spin_wait;
	bool cutting;               /* last told to spindle_set_cutting */
	bool spindle_link_lost;     /* COMM_LOST without COMM_RESTORED yet: no job starts */

	bool reconfigure_pending;   /* a reload came while a job was on the machine */
	unsigned operator_job;      /* a planned job resumed before the machine was ready, or 0 */

	/* device = usb:VID:PID[:SERIAL]: resolved to its tty at every open; a
	 * hotplug monitor reconnects the moment it is plugged in again. */
	bool via_usb;
	usb_match_t usb;
	char usb_tty[64];
	usb_monitor_t *usb_monitor;
	sd_event_source *usb_io;

	/* [machine] keys that are pitmilld's own, not the driver's */
	bool auto_resume;
	uint64_t homing_timeout_usec;

	/* The recovery sequence of a resume, before the job streams again. */
	job_t *rec_job;
	enum recover_step {
		RECOVER_NONE,
		RECOVER_HOMING,     /* $H sent: its `ok` comes when homing is done */
		RECOVER_UNLOCK,     /* $X sent */
		RECOVER_OFFSET,     /* G10 L2 P1 sent: the job's work offset */
		RECOVER_IDLE,       /* waiting for a report of Idle, then the job starts */
	} rec_step;
	sd_event_source *homing_timer;
};

static session_t *session_of(daemon_t *d) { return d->session; }

static uint64_t now_usec(session_t *s)
{
	uint64_t now;
	sd_event_now(s->d->event, CLOCK_MONOTONIC, &now);
	return now;
}

/* ---------------------------------------------------------------- driver on the loop */

static void rearm(session_t *s);

static int on_io(sd_event_source *src, int fd, uint32_t revents, void *userdata)
{
	session_t *s = userdata;
	if (s->mill)
		mill_dispatch(s->mill, now_usec(s));
	rearm(s);
	return 0;
}

static int on_timer(sd_event_source *src, uint64_t usec, void *userdata)
{
	return on_io(src, -1, 0, userdata);
}

static void rearm(session_t *s)
{
	int fd = s->mill ? mill_fd(s->mill) : -1;
	if (fd != s->io_fd) {
		s->io = sd_event_source_disable_unref(s->io);
		s->io_fd = -1;
		if (fd >= 0 && sd_event_add_io(s->d->event, &s->io, fd, EPOLLIN, on_io, s) >= 0)
			s->io_fd = fd;
	}
	if (s->io) {
		short ev = mill_poll_events(s->mill);
		sd_event_source_set_io_events(s->io, (ev & POLLIN ? EPOLLIN : 0) | (ev & POLLOUT ? EPOLLOUT : 0));
	}
	uint64_t deadline = s->mill ? mill_next_deadline(s->mill) : UINT64_MAX;
	if (deadline == UINT64_MAX) {
		sd_event_source_set_enabled(s->timer, SD_EVENT_OFF);
	} else {
		sd_event_source_set_time(s->timer, deadline);
		sd_event_source_set_enabled(s->timer, SD_EVENT_ONESHOT);
	}
}

/* ---------------------------------------------------------------- the job on the machine */

static void release_program(session_t *s)
{
	gcode_program_free(&s->prog);
	s->prog = (gcode_program_t){ 0 };
	free(s->lines_text);
	free(s->lines);
	s->lines_text = NULL;
	s->lines = NULL;
	if (s->journal_fd >= 0)
		close(s->journal_fd);
	s->journal_fd = -1;
}

/* Every way a job leaves the machine goes through here: the spindle stops. */
static void spindle_off(session_t *s)
{
	s->streaming = false;
	s->spin_wait = SPIN_WAIT_NONE;
	s->cutting = false;
	if (s->spindle)
		spindle_stop(s->spindle);
}

/* The job leaves the machine in `state`. */
static void finish_job(session_t *s, job_state_t state, const char *reason)
{
	job_t *job = s->job;
	if (!job)
		return;
	s->job = NULL;
	s->cancelling = false;
	s->fail_reason[0] = 0;
	release_program(s);
	spindle_off(s);
	if (state != JOB_COMPLETED)
		daemon_pause_queue(s->d, reason && reason[0] ? reason : job_state_name(state));
	daemon_set_state(s->d, job, state, reason && reason[0] ? "%s" : NULL, reason);
}

/* The line executing now is the first one not executed yet; in the GRBL
 * dialect a G1 Z line is a plunge or a peck (see the top of the file). */
static void tell_cutting(session_t *s, size_t lines_executed)
{
	bool cutting = s->spindle && lines_executed < s->prog.n_lines &&
		       !strncmp(s->lines[lines_executed], "G1 Z", 4);
	if (cutting != s->cutting) {
		s->cutting = cutting;
		spindle_set_cutting(s->spindle, cutting);
	}
}

static void hold_job(session_t *s, const char *reason);

/* Whole lines or nothing: a write that fails part way (a full disk takes
 * what fits) is cut back to the last whole line, so the lines written again
 * later are never doubled or glued to a torn one — the journal's line count
 * is where a resume starts. (A torn last line after a crash reads as a pit
 * not drilled: repeated, never skipped.) */
static int journal_append(session_t *s, const char *buf, size_t len)
{
	size_t done = 0;
	int r = 0;
	while (done < len && r == 0) {
		ssize_t n = write(s->journal_fd, buf + done, len - done);
		if (n < 0 && errno != EINTR)
			r = negative_errno();
		else if (n > 0)
			done += (size_t)n;
	}
	if (r == 0 && fdatasync(s->journal_fd) < 0)
		r = negative_errno();
	if (r < 0) {
		(void)!ftruncate(s->journal_fd, s->journal_len);
		return r;
	}
	s->journal_len += (off_t)len;
	return 0;
}

/* Pits whose completing line the machine has executed go into the journal.
 * If the journal cannot take them (a full spool, a file size limit, a disk
 * error) the job is held: cutting on would drill pits a crash could not
 * account for. The pits not written are written again on the next call. */
static void journal_progress(session_t *s, size_t lines_executed)
{
	job_t *job = s->job;
	char buf[4096];
	size_t len = 0, unwritten = s->next_pit;
	int r = 0;
	while (s->next_pit < s->prog.n_pits && r == 0) {
		size_t line = s->prog.pit_line[s->next_pit];
		if (line != GCODE_NO_LINE && line >= lines_executed)
			break;
		if (line != GCODE_NO_LINE || s->next_pit >= s->prog.first_pit) {
			int n = snprintf(buf + len, sizeof buf - len, "%zu\n", s->next_pit);
			len += (size_t)n;
		}
		s->next_pit++;
		if (len > sizeof buf - 32) {
			r = journal_append(s, buf, len);
			len = 0;
			if (r == 0)
				unwritten = s->next_pit;
		}
	}
	if (len && r == 0)
		r = journal_append(s, buf, len);
	if (r < 0) {
		s->next_pit = unwritten;
		char reason[256];
		snprintf(reason, sizeof reason, "cannot write the journal (pits.log): %s; held so that no drilled pit goes "
			 "unrecorded: make room in the spool, then resume", strerror(-r));
		if (job->state != JOB_HELD) {
			log_error(r, "job %u: %s", job->id, reason);
			hold_job(s, reason);
		}
		return;
	}
	tell_cutting(s, lines_executed);
	if (job->pits_done != s->next_pit) {
		job->pits_done = s->next_pit;
		uint64_t now = now_usec(s);
		if (now >= s->state_saved_usec + STATE_SAVE_USEC) {
			spool_save_state(s->d->cfg.spool_dir, job);
			s->state_saved_usec = now;
		}
		daemon_progress_changed(s->d);
	}
}

/* Starts the spindle at the program's speed; `then` is what AT_SPEED does. */
static int spin_up(session_t *s, enum spin_wait then, char *err, size_t errsz)
{
	double rpm = s->prog.spindle_rpm;
	if (!(rpm > 0)) {
		snprintf(err, errsz, "the plan gives no spindle speed, and [spindle] driver = modbus needs one: "
				     "set the material's speed in the plan");
		return -EINVAL;
	}
	if (spindle_status(s->spindle).fault_code)
		spindle_reset_fault(s->spindle);
	int r = spindle_start(s->spindle, rpm);
	if (r == -ENOTCONN)
		snprintf(err, errsz, "the spindle drive is not answering (see `status`); check its link and resume");
	else if (r < 0)
		snprintf(err, errsz, "the spindle refused %.0f rpm: %s (see [spindle] max_rpm)", rpm, strerror(-r));
	else
		s->spin_wait = then;
	return r;
}

static int start_job(session_t *s, job_t *job, size_t first_pit, char *err, size_t errsz)
{
	int r = job_program_build(s->d, job, first_pit, &s->prog, err, errsz);
	if (r < 0)
		return r;
	s->lines_text = malloc(s->prog.len + 1);
	s->lines = calloc(s->prog.n_lines + 1, sizeof *s->lines);
	if (!s->lines_text || !s->lines) {
		release_program(s);
		snprintf(err, errsz, "out of memory");
		return -ENOMEM;
	}
	memcpy(s->lines_text, s->prog.text, s->prog.len);
	for (size_t i = 0; i < s->prog.n_lines; i++) {
		size_t end = s->prog.line_start[i + 1];
		if (end > s->prog.line_start[i] && s->lines_text[end - 1] == '\n')
			s->lines_text[end - 1] = 0;
		s->lines[i] = s->lines_text + s->prog.line_start[i];
	}
	char path[PATH_MAX];
	r = spool_path(s->d->cfg.spool_dir, job->id, SPOOL_PITLOG, path, sizeof path);
	if (r >= 0) {
		s->journal_fd = open(path, O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC | (first_pit ? 0 : O_TRUNC), 0640);
		s->journal_len = s->journal_fd < 0 ? -1 : lseek(s->journal_fd, 0, SEEK_END);
		r = s->journal_len < 0 ? negative_errno() : fsync_parent_dir(path);
	}
	if (r < 0) {
		release_program(s);
		snprintf(err, errsz, "cannot open the journal %s: %s; a job does not start without one", path, strerror(-r));
		return r;
	}
	if (s->spindle) {
		r = spin_up(s, SPIN_WAIT_START, err, errsz);
		if (r < 0) {
			release_program(s);
			return r;
		}
	} else {
		r = mill_start(s->mill, s->lines, s->prog.n_lines);
		if (r < 0) {
			release_program(s);
			snprintf(err, errsz, "the mill driver refused the program: %s", strerror(-r));
			return r;
		}
		s->streaming = true;
	}
	s->job = job;
	s->next_pit = first_pit;
	job->pits_done = first_pit;
	/* The offset the job is cut in; a resume after a power loss restores it. */
	const mill_info_t *in = mill_info(s->mill);
	if (!job->has_work_offset && in->have_g54) {
		memcpy(job->work_offset, in->g54, sizeof job->work_offset);
		job->has_work_offset = true;
	}
	job->position_lost = false;
	job->stop_cause = JOB_STOP_FAULT;
	job->run_started_usec = now_usec(s);
	job->run_started_pits = first_pit;
	log_notice("job %u: %s %zu lines to %s from pit %zu of %zu", job->id,
		   s->streaming ? "streaming" : "spindle starting, then", s->prog.n_lines,
		   s->cfg.device ? s->cfg.device : s->cfg.device_buf, first_pit, s->prog.n_pits);
	if (s->streaming)
		daemon_set_state(s->d, job, JOB_RUNNING, first_pit ? "resumed at pit %zu" : NULL, first_pit);
	else
		daemon_set_state(s->d, job, JOB_RUNNING, "waiting for the spindle to reach %.0f rpm%s", s->prog.spindle_rpm,
				 first_pit ? " to resume" : "");
	rearm(s);
	return 0;
}

/* AT_SPEED for a job that waited: its program goes to the mill. */
static void begin_stream(session_t *s)
{
	job_t *job = s->job;
	int r = mill_start(s->mill, s->lines, s->prog.n_lines);
	if (r < 0) {
		char reason[256];
		snprintf(reason, sizeof reason, "the mill driver refused the program: %s", strerror(-r));
		finish_job(s, JOB_FAILED, reason);
		return;
	}
	s->streaming = true;
	log_notice("job %u: the spindle is at speed; streaming", job->id);
	daemon_set_state(s->d, job, JOB_RUNNING, job->run_started_pits ? "resumed at pit %zu" : NULL,
			 job->run_started_pits);
	rearm(s);
}

static bool machine_ready(const session_t *s)
{
	return s->enabled && s->mill && s->connected && !s->job && !s->shutting_down &&
	       mill_status(s->mill)->state == MILL_IDLE;
}

int session_can_start(daemon_t *d, char *why, size_t whysz)
{
	session_t *s = session_of(d);
	const job_t *on = queue_on_machine(&d->queue);
	if (!s || !s->enabled) {
		snprintf(why, whysz, "no machine is configured ([machine] driver in %s)", d->config_path);
		return -ENODEV;
	}
	if (on) {
		snprintf(why, whysz, "job %u is %s on the machine; it must finish or be cancelled first", on->id,
			 job_state_name(on->state));
		return -EBUSY;
	}
	if (!s->mill || !s->connected)
		snprintf(why, whysz, "it starts once the machine is connected");
	else if (s->spindle_link_lost)
		snprintf(why, whysz, "it starts once the spindle drive answers");
	else if (!machine_ready(s))
		snprintf(why, whysz, "it starts once the machine is idle (now %s)",
			 mill_state_name(mill_status(s->mill)->state));
	else
		return 0;
	return 1;
}

static int on_kick(sd_event_source *src, void *userdata)
{
	session_t *s = userdata;
	daemon_t *d = s->d;
	if (s->reconfigure_pending && !s->job && !s->rec_job && !d->stopping) {
		log_info("reload: applying [machine] and [spindle] now that the machine is free");
		session_reconfigure(d);
		return 0;
	}
	char why[256];
	if (d->stopping || session_can_start(d, why, sizeof why) != 0)
		return 0;
	/* A job an operator resumed while the machine was not ready goes first,
	 * autostart or not: the operator asked for it. */
	job_t *job = s->operator_job ? queue_find(&d->queue, s->operator_job) : NULL;
	s->operator_job = 0;
	if (!job || job->state != JOB_PLANNED) {
		if (!d->cfg.autostart || d->queue.paused)
			return 0;
		job = queue_first_in(&d->queue, JOB_PLANNED);
	}
	if (!job)
		return 0;
	char err[512];
	if (start_job(s, job, 0, err, sizeof err) < 0) {
		daemon_pause_queue(d, err);
		daemon_set_state(d, job, JOB_FAILED, "cannot start: %s", err);
	}
	return 0;
}

void session_start_next(daemon_t *d, job_t *job, bool operator)
{
	session_t *s = session_of(d);
	if (!s || !s->enabled)
		return;
	if (operator && job && job->state == JOB_PLANNED && machine_ready(s) && !queue_on_machine(&d->queue)) {
		char err[512];
		if (start_job(s, job, 0, err, sizeof err) < 0)
			daemon_set_state(d, job, JOB_FAILED, "cannot start: %s", err);
		return;
	}
	if (operator && job && job->state == JOB_PLANNED)
		s->operator_job = job->id; /* on_kick starts it once the machine is ready */
	sd_event_source_set_enabled(s->kick, SD_EVENT_ONESHOT);
}

/* ---------------------------------------------------------------- driver events */

static int on_reconnect(sd_event_source *src, uint64_t usec, void *userdata);

static void schedule_reconnect(session_t *s)
{
	sd_event_source_set_time(s->reconnect, now_usec(s) + RECONNECT_USEC);
	sd_event_source_set_enabled(s->reconnect, SD_EVENT_ONESHOT);
}

static void end_recovery(session_t *s)
{
	s->rec_job = NULL;
	s->rec_step = RECOVER_NONE;
	s->homing_timer = sd_event_source_disable_unref(s->homing_timer);
}

/* The job on the machine, or the one being brought back, stops with
 * `reason` and where it will go on; the queue pauses. */
static void stop_with_reason(session_t *s, job_stop_cause_t cause, const char *reason)
{
	job_t *job = s->job ? s->job : s->rec_job;
	if (!job) {
		spindle_off(s);
		daemon_pause_queue(s->d, reason);
		return;
	}
	char text[sizeof job->reason], at[64];
	job_resume_point(job, at, sizeof at);
	snprintf(text, sizeof text, "%s; resume continues at %s", reason, at);
	job->stop_cause = cause;
	if (s->job) {
		finish_job(s, JOB_STOPPED, text);
		return;
	}
	end_recovery(s);
	spindle_off(s);
	daemon_pause_queue(s->d, reason);
	daemon_set_state(s->d, job, JOB_STOPPED, "%s", text);
}

static void stop_job(session_t *s, job_stop_cause_t cause, const char *fmt, const char *text, int code)
{
	char reason[384];
	snprintf(reason, sizeof reason, fmt, code, text ? text : "");
	stop_with_reason(s, cause, reason);
}

static void finish_shutdown(session_t *s)
{
	if (s->job) {
		char reason[256];
		char at[64];
		job_resume_point(s->job, at, sizeof at);
		snprintf(reason, sizeof reason, "pitmilld stopped; the job was held, resume continues at %s", at);
		job_t *job = s->job;
		s->job = NULL;
		release_program(s);
		spindle_off(s);
		job->state = JOB_STOPPED;
		job->stop_cause = JOB_STOP_SHUTDOWN;
		snprintf(job->reason, sizeof job->reason, "%s", reason);
		spool_save_state(s->d->cfg.spool_dir, job);
		hooks_job_changed(s->d->event, &s->d->cfg.hooks, job);
		s->d->queue.paused = true;
		snprintf(s->d->queue.pause_reason, sizeof s->d->queue.pause_reason, "job %u was stopped by a shutdown",
			 job->id);
		daemon_save_queue(s->d);
		log_notice("job %u: %s", job->id, reason);
	}
	daemon_exit(s->d);
}

/* ---------------------------------------------------------------- the recovery sequence */

/*
 * A stopped job resumes in a fixed order: bring the machine back (home it
 * with $H when homing is enabled and the controller lost its position, or
 * clear its alarm with $X once the operator has confirmed the machine was
 * not moved), restore the work offset the job was started with (G10 L2 P1,
 * only if the controller's differs), wait for a report of Idle, and only
 * then start the program from the first unconfirmed pit. That program
 * rises to the safe height first and starts the spindle (M3, or the VFD
 * with its wait for speed) before its first plunge. Each step waits for
 * the controller's answer to the last (MILL_EVENT_COMMAND_DONE); an
 * error, an alarm (a homing failure is ALARM:8/9), a reset, a stall or a
 * lost port stops the job with the reason, and homing that takes longer
 * than [machine] homing_timeout is aborted with a soft reset.
 */

static bool offset_differs(const double a[3], const double b[3])
{
	for (int i = 0; i < 3; i++)
		if (fabs(a[i] - b[i]) > 0.0005)
			return true;
	return false;
}

static int on_homing_timeout(sd_event_source *src, uint64_t usec, void *userdata)
{
	session_t *s = userdata;
	char reason[256];
	snprintf(reason, sizeof reason, "homing ($H) did not finish within %llu s; check the limit switches and "
		 "$22-$27, then resume", (unsigned long long)(s->homing_timeout_usec / 1000000));
	mill_cancel(s->mill);  /* a soft reset aborts the homing cycle */
	rearm(s);
	s->rec_job->position_lost = true;
	stop_with_reason(s, JOB_STOP_FAULT, reason);
	return 0;
}

/* A step's command could not even be queued. */
static void recovery_failed(session_t *s, const char *what, int r)
{
	char reason[256];
	snprintf(reason, sizeof reason, "resume failed: cannot send %s: %s", what, strerror(-r));
	stop_with_reason(s, JOB_STOP_FAULT, reason);
}

static bool restore_work_offset_needed(session_t *s, const job_t *job)
{
	const mill_info_t *in = mill_info(s->mill);
	return job->has_work_offset && (!in->have_g54 || offset_differs(in->g54, job->work_offset));
}

/* G10 L2 P1 with the job's work offset if the controller's differs: 1 when
 * sent, 0 when nothing needs restoring, or a negative errno. */
static int restore_work_offset(session_t *s, job_t *job)
{
	if (!restore_work_offset_needed(s, job))
		return 0;
	char line[128];
	snprintf(line, sizeof line, "G10 L2 P1 X%.4f Y%.4f Z%.4f", job->work_offset[0], job->work_offset[1],
		 job->work_offset[2]);
	log_notice("job %u: restoring the work offset it was started with: %s", job->id, line);
	int r = mill_command(s->mill, line);
	rearm(s);
	return r < 0 ? r : 1;
}

static void recovery_advance(session_t *s)
{
	job_t *job = s->rec_job;
	int r;
	switch (s->rec_step) {
	case RECOVER_HOMING:
	case RECOVER_UNLOCK:
		s->homing_timer = sd_event_source_disable_unref(s->homing_timer);
		r = restore_work_offset(s, job);
		if (r < 0) {
			recovery_failed(s, "G10 L2 P1", r);
			return;
		}
		if (r > 0) {
			s->rec_step = RECOVER_OFFSET;
			return;
		}
		/* fall through */
	case RECOVER_OFFSET:
		s->rec_step = RECOVER_IDLE;
		/* fall through */
	case RECOVER_IDLE:
		if (mill_status(s->mill)->state != MILL_IDLE)
			return;  /* the next report of Idle comes back here */
		break;
	case RECOVER_NONE:
		return;
	}
	end_recovery(s);
	char err[512];
	r = start_job(s, job, job->pits_done, err, sizeof err);
	if (r < 0)
		stop_with_reason(s, JOB_STOP_FAULT, err);
}

/* Starts the sequence for `job`: $H, $X, or (RECOVER_OFFSET) straight to
 * the work offset. */
static int begin_recovery(session_t *s, job_t *job, enum recover_step first, char *err, size_t errsz)
{
	int r = first == RECOVER_HOMING ? mill_home(s->mill)
		: first == RECOVER_UNLOCK ? mill_unlock(s->mill)
					  : restore_work_offset(s, job);
	rearm(s);
	if (r < 0) {
		snprintf(err, errsz, "cannot send %s: %s", first == RECOVER_HOMING ? "$H" : first == RECOVER_UNLOCK ? "$X"
			 : "G10 L2 P1", strerror(-r));
		return r;
	}
	s->rec_job = job;
	s->rec_step = first;
	job->pits_done = spool_journaled_pits(s->d->cfg.spool_dir, job->id);
	if (first == RECOVER_HOMING)
		sd_event_add_time_relative(s->d->event, &s->homing_timer, CLOCK_MONOTONIC, s->homing_timeout_usec, 0,
					   on_homing_timeout, s);
	daemon_set_state(s->d, job, JOB_RUNNING, "resuming: %s", first == RECOVER_HOMING ? "homing the machine ($H)"
				 : first == RECOVER_UNLOCK ? "clearing the alarm ($X)" : "restoring the work offset");
	return 0;
}

/* The controller connected (at start, or after a lost port). A stopped job
 * learns whether the controller kept its position: a board that booted as
 * the port opened, or that is in Alarm, did not (a power loss, a reset);
 * one that did may resume by itself after a lost port ([machine]
 * auto_resume). */
static void controller_came_back(session_t *s)
{
	daemon_t *d = s->d;
	job_t *job = queue_on_machine(&d->queue);
	if (!job || job->state != JOB_STOPPED)
		return;
	const mill_info_t *in = mill_info(s->mill);
	bool alarm = mill_status(s->mill)->state == MILL_ALARM;
	bool lost = in->reset_on_open || alarm;
	char at[64];
	job_resume_point(job, at, sizeof at);
	if (lost)
		job->position_lost = true;
	if (job->stop_cause == JOB_STOP_FAULT) {
		spool_save_state(d->cfg.spool_dir, job);
		return;  /* its reason (an alarm, a reset) stays what the operator reads */
	}
	const char *why = job->stop_cause == JOB_STOP_DISCONNECT ? "the machine was disconnected"
			: job->stop_cause == JOB_STOP_SHUTDOWN	 ? "pitmilld was stopped"
								 : "pitmilld stopped while the job ran";
	bool disconnect = job->stop_cause == JOB_STOP_DISCONNECT;
	if (lost) {
		char todo[256];
		if (in->homing_enabled)
			snprintf(todo, sizeof todo, "resume homes it ($H), restores the job's work offset and continues at %s",
				 at);
		else
			snprintf(todo, sizeof todo, "homing is off ($22=0): make sure the machine was not moved, then "
				 "resume with machine_unmoved (pitmill resume --machine-unmoved); it continues at %s", at);
		daemon_set_state(d, job, JOB_STOPPED, "%s, and the controller came back without its position (%s: a "
				 "power loss or reset); %s%s", why, alarm ? "in alarm" : "it rebooted", todo,
				 s->auto_resume && disconnect ? "; not resumed automatically" : "");
	} else if (disconnect && s->auto_resume) {
		log_notice("job %u: the controller is back with its position; resuming by itself ([machine] auto_resume)",
			   job->id);
		daemon_unpause_queue(d, "[machine] auto_resume");
		char err[512];
		if (session_restart(d, job, false, err, sizeof err) < 0)
			daemon_set_state(d, job, JOB_STOPPED, "the automatic resume failed: %s; resume continues at %s", err,
					 at);
	} else {
		daemon_set_state(d, job, JOB_STOPPED, "%s; the controller is back with its position kept (no reset)%s; "
				 "resume continues at %s", why, disconnect ? "" : ": it was not a power loss", at);
	}
}

static void on_mill_event(void *userdata, const mill_event_t *ev)
{
	session_t *s = userdata;
	daemon_t *d = s->d;
	switch (ev->kind) {
	case MILL_EVENT_CONNECTED:
		s->connected = true;
		log_notice("machine: connected (%s)%s", mill_info(s->mill)->firmware,
			   mill_info(s->mill)->reset_on_open ? "; it booted as the port opened" : "");
		daemon_emit(d, "machine", json_pack("{s:o}", "machine", session_status_json(d)));
		controller_came_back(s);
		sd_event_source_set_enabled(s->kick, SD_EVENT_ONESHOT);
		break;
	case MILL_EVENT_STATE:
		daemon_emit(d, "machine", json_pack("{s:o}", "machine", session_status_json(d)));
		if (s->shutting_down && ev->status.state == MILL_HOLD && ev->status.hold_complete) {
			finish_shutdown(s);
			break;
		}
		if (s->job && s->job->state == JOB_RUNNING && ev->status.state == MILL_HOLD)
			daemon_set_state(d, s->job, JOB_HELD, "feed hold");
		else if (s->job && s->job->state == JOB_HELD && ev->status.state == MILL_RUN) {
			s->job->run_started_usec = now_usec(s);
			s->job->run_started_pits = s->job->pits_done;
			daemon_set_state(d, s->job, JOB_RUNNING, NULL);
		}
		if (ev->status.state == MILL_IDLE && s->rec_step == RECOVER_IDLE)
			recovery_advance(s);
		if (ev->status.state == MILL_IDLE)
			sd_event_source_set_enabled(s->kick, SD_EVENT_ONESHOT);
		break;
	case MILL_EVENT_COMMAND_DONE:
		if (!s->rec_job || s->rec_step == RECOVER_IDLE)
			break;
		if (ev->code) {
			char reason[384];
			snprintf(reason, sizeof reason, "resume failed: %s %s", s->rec_step == RECOVER_HOMING ? "homing ($H)"
				 : s->rec_step == RECOVER_UNLOCK ? "unlocking ($X)" : "restoring the work offset (G10 L2)",
				 ev->text ? ev->text : "");
			stop_with_reason(s, JOB_STOP_FAULT, reason);
		} else
			recovery_advance(s);
		break;
	case MILL_EVENT_PROGRESS:
		if (s->job)
			journal_progress(s, ev->lines_executed);
		break;
	case MILL_EVENT_DONE:
		if (s->job) {
			journal_progress(s, SIZE_MAX);
			finish_job(s, JOB_COMPLETED, NULL);
		}
		break;
	case MILL_EVENT_CANCELLED:
		if (s->job) {
			char reason[256];
			snprintf(reason, sizeof reason, "%s", s->fail_reason);
			finish_job(s, reason[0] ? JOB_FAILED : JOB_CANCELLED,
				   reason[0] ? reason : "cancelled on the machine");
		}
		break;
	case MILL_EVENT_LINE_ERROR:
		log_warning(0, "machine: line %zu rejected: error:%d %s", ev->line + 1, ev->code, ev->text ? ev->text : "");
		if (s->job && !s->cancelling) {
			snprintf(s->fail_reason, sizeof s->fail_reason, "the controller rejected line %zu: error:%d %s",
				 ev->line + 1, ev->code, ev->text ? ev->text : "");
			s->cancelling = true;
			mill_cancel(s->mill);
		}
		break;
	case MILL_EVENT_ALARM:
		log_warning(0, "machine: ALARM:%d %s", ev->code, ev->text ? ev->text : "");
		daemon_emit(d, "alarm", json_pack("{s:o,s:i,s:s}", "job", s->job ? json_integer(s->job->id) : json_null(),
						  "code", ev->code, "text", ev->text ? ev->text : ""));
		hooks_run(d->event, &d->cfg.hooks, HOOK_ALARM, s->job ? s->job->id : 0,
			  s->job ? "stopped" : "alarm", ev->text);
		stop_job(s, JOB_STOP_FAULT, "alarm %d: %s", ev->text, ev->code);
		/* GRBL takes nothing after a limit alarm until a soft reset; the
		 * reset moves nothing, and leaves the machine locked for `resume`. */
		mill_cancel(s->mill);
		break;
	case MILL_EVENT_RESET:
		/* GRBL starts its machine position from zero after a reboot, and
		 * a reset while moving loses it: either way, home or confirm. */
		if (s->job || s->rec_job)
			(s->job ? s->job : s->rec_job)->position_lost = true;
		stop_job(s, JOB_STOP_FAULT, "the controller reset unexpectedly (%d) %s", ev->text, ev->code);
		break;
	case MILL_EVENT_STALLED:
		/* The driver would go on streaming once the controller answers
		 * again: hold, then reset, so a stopped job cuts nothing more. */
		mill_cancel(s->mill);
		stop_job(s, JOB_STOP_FAULT, "the controller stopped answering (%d) %s", ev->text, ev->code);
		break;
	case MILL_EVENT_DISCONNECTED:
		s->connected = false;
		fdstore_forget_serial();
		log_warning(0, "machine: disconnected: %s", ev->text ? ev->text : "");
		hooks_run(d->event, &d->cfg.hooks, HOOK_DISCONNECTED, s->job ? s->job->id : 0,
			  s->job ? "stopped" : "offline", ev->text);
		stop_job(s, JOB_STOP_DISCONNECT, "the machine was disconnected (%d) %s", ev->text, ev->code);
		daemon_emit(d, "machine", json_pack("{s:o}", "machine", session_status_json(d)));
		schedule_reconnect(s);
		break;
	case MILL_EVENT_CHECK_DONE:
		log_info("machine: check-mode run found %d errors", ev->code);
		break;
	case MILL_EVENT_MESSAGE:
		log_info("machine: %s", ev->text ? ev->text : "");
		break;
	case MILL_EVENT_PROBE:  /* machine control (issue 14) comes with the operator's commands */
		break;
	}
	if (s->shutting_down && !s->job)
		daemon_exit(d);
}

/* ---------------------------------------------------------------- the spindle */

/* The drive's status, with `state` the line `pitmill status` shows. */
static json_t *spindle_json(const spindle_status_t *st)
{
	char state[96];
	if (!st->comm_ok)
		snprintf(state, sizeof state, "no link to the drive");
	else if (st->fault_code)
		snprintf(state, sizeof state, "tripped, fault code %d", st->fault_code);
	else if (st->running)
		snprintf(state, sizeof state, "%s, %.0f rpm (commanded %.0f)", st->at_speed ? "at speed" : "starting",
			 st->output_rpm, st->commanded_rpm);
	else
		snprintf(state, sizeof state, "stopped, %.0f rpm", st->output_rpm);
	return json_pack("{s:s,s:b,s:f,s:f,s:f,s:b,s:i,s:b,s:i}", "state", state, "running", st->running,
			 "commanded_rpm", st->commanded_rpm, "rpm", st->output_rpm, "current", st->current_a, "at_speed",
			 st->at_speed, "fault", st->fault_code, "comm", st->comm_ok, "plunges_learned",
			 (int)st->load.plunges_learned);
}

/* The spindle cannot be trusted. Without a job on the machine the queue
 * pauses (an operator looks before the next job resets the drive). Before
 * the first plunge nothing is in the plate: the job stops. Once streaming,
 * the feed holds first (a bit that stops turning in the plate while the
 * feed goes on breaks), then the spindle stops; the job is held with the
 * reason. */
static void spindle_trouble(session_t *s, const char *reason)
{
	job_t *job = s->job;
	log_warning(0, "spindle: %s", reason);
	if (!job || !s->streaming) {
		stop_with_reason(s, JOB_STOP_FAULT, reason);
		return;
	}
	hold_job(s, reason);
}

/* Feed hold, then the spindle stops; the queue waits for an operator. */
static void hold_job(session_t *s, const char *reason)
{
	mill_hold(s->mill);
	rearm(s);
	s->spin_wait = SPIN_WAIT_NONE;
	if (s->spindle)
		spindle_stop(s->spindle);
	daemon_pause_queue(s->d, reason);
	daemon_set_state(s->d, s->job, JOB_HELD, "%s", reason);
}

static void on_spindle_event(void *userdata, const spindle_event_t *ev)
{
	session_t *s = userdata;
	char reason[256];
	snprintf(reason, sizeof reason, "spindle %s: %s", spindle_event_name(ev->kind), ev->text);
	daemon_emit(s->d, "spindle", json_pack("{s:s,s:s,s:o}", "event", spindle_event_name(ev->kind), "text",
					      ev->text, "spindle", spindle_json(&ev->status)));
	enum spin_wait waited = s->spin_wait;
	switch (ev->kind) {
	case SPINDLE_EVENT_AT_SPEED:
		log_info("spindle: %s", ev->text);
		s->spin_wait = SPIN_WAIT_NONE;
		if (s->job && waited == SPIN_WAIT_START) {
			begin_stream(s);
		} else if (s->job && waited == SPIN_WAIT_RESUME) {
			int r = mill_resume(s->mill);
			rearm(s);
			if (r < 0)
				log_warning(r, "job %u: the spindle is at speed but the resume failed: %s; resume again",
					    s->job->id, strerror(-r));
		}
		break;
	case SPINDLE_EVENT_AT_SPEED_TIMEOUT:
		if (s->job && waited != SPIN_WAIT_NONE)
			spindle_trouble(s, reason);
		break;
	case SPINDLE_EVENT_COMM_LOST:
		s->spindle_link_lost = true;
		spindle_trouble(s, reason);
		break;
	case SPINDLE_EVENT_FAULT:
	case SPINDLE_EVENT_BROKEN_BIT:
	case SPINDLE_EVENT_JAM:
		spindle_trouble(s, reason);
		break;
	case SPINDLE_EVENT_COMM_RESTORED:
		s->spindle_link_lost = false;
		log_info("spindle: %s", ev->text);
		sd_event_source_set_enabled(s->kick, SD_EVENT_ONESHOT);
		break;
	case SPINDLE_EVENT_STOPPED:
		log_info("spindle: %s", ev->text);
		break;
	}
	if (s->shutting_down && !s->job)
		daemon_exit(s->d);
}

static int on_spindle_io(sd_event_source *src, int fd, uint32_t revents, void *userdata)
{
	session_t *s = userdata;
	spindle_dispatch(s->spindle);
	return 0;
}

static int open_spindle(session_t *s)
{
	const spindle_config_t *cfg = &s->d->cfg.spindle_cfg;
	if (cfg->driver != SPINDLE_DRIVER_MODBUS)
		return 0;
	int r = spindle_open(cfg, on_spindle_event, s, &s->spindle);
	if (r < 0)
		return log_error(r, "%s: [spindle]: cannot start the driver: %s", s->d->config_path, strerror(-r));
	r = sd_event_add_io(s->d->event, &s->spindle_io, spindle_fd(s->spindle), EPOLLIN, on_spindle_io, s);
	if (r < 0)
		return log_error(r, "spindle: cannot watch the driver: %s", strerror(-r));
	snprintf(s->spindle_map, sizeof s->spindle_map, "%s", cfg->map_name);
	log_info("spindle: Modbus VFD (%s map); the daemon starts and stops it around every job", cfg->map_name);
	return 0;
}

static void close_spindle(session_t *s)
{
	s->spindle_io = sd_event_source_disable_unref(s->spindle_io);
	spindle_close(s->spindle);
	s->spindle = NULL;
	s->spindle_link_lost = false;
}

bool session_drives_spindle(daemon_t *d)
{
	session_t *s = session_of(d);
	return s && s->spindle;
}

json_t *session_spindle_json(daemon_t *d)
{
	session_t *s = session_of(d);
	if (!s || !s->spindle)
		return json_pack("{s:s,s:s}", "driver", "none", "state", "driven by the G-code (M3/M5)");
	spindle_status_t st = spindle_status(s->spindle);
	json_t *o = spindle_json(&st);
	json_object_set_new(o, "driver", json_string("modbus"));
	json_object_set_new(o, "map", json_string(s->spindle_map));
	return o;
}

/* ---------------------------------------------------------------- open, close, configure */

/* The port systemd kept across our restart (daemon/fdstore.h), if it is
 * the configured device: adopted once, never reopened, so the board sees
 * no DTR edge. Any later open (a lost port, a reload) opens the device. */
static int adopt_kept_port(session_t *s)
{
	int fd = TAKE_FD(s->d->listen.serial);
	const char *device = s->cfg.device ? s->cfg.device : s->cfg.device_buf;
	struct stat kept, dev;
	if (fd < 0)
		return -1;
	if (fstat(fd, &kept) == 0 && stat(device, &dev) == 0 && kept.st_rdev == dev.st_rdev)
		return fd;
	log_warning(0, "machine: the port systemd kept is not %s ([machine] device changed?); opening the device",
		    device);
	close(fd);
	return -1;
}

/* The controller's tty, found again on every open: after a replug the
 * kernel may give it another ttyUSB number. */
static int resolve_usb_device(session_t *s)
{
	if (!s->via_usb)
		return 0;
	char err[256];
	int r = usb_find_tty(NULL, false, &s->usb, s->usb_tty, sizeof s->usb_tty, err, sizeof err);
	if (r < 0)
		return log_warning(r, "machine: %s ([machine] device = %s); retrying", err, s->cfg.device_buf);
	s->cfg.device = s->usb_tty;
	return 0;
}

static void on_usb_event(void *userdata, const usb_event_t *ev)
{
	session_t *s = userdata;
	const usb_device_info_t *d = &ev->device;
	log_info("machine: USB %04x:%04x %s (%s) %s", d->vid, d->pid, d->product, d->sysname,
		 ev->kind == USB_EVENT_ARRIVED ? "plugged in" : "unplugged");
	/* Only while waiting to retry (no port, or one that went away): a port
	 * still connecting is not opened twice, which would reset the board
	 * twice. */
	if (ev->kind == USB_EVENT_ARRIVED && s->enabled && !s->connected &&
	    (!s->mill || mill_status(s->mill)->state == MILL_OFFLINE)) {
		sd_event_source_set_time(s->reconnect, now_usec(s));
		sd_event_source_set_enabled(s->reconnect, SD_EVENT_ONESHOT);
	}
}

static int on_usb_io(sd_event_source *src, int fd, uint32_t revents, void *userdata)
{
	session_t *s = userdata;
	usb_monitor_dispatch(s->usb_monitor);
	return 0;
}

static void close_usb_monitor(session_t *s)
{
	s->usb_io = sd_event_source_disable_unref(s->usb_io);
	if (s->usb_monitor)
		usb_monitor_close(s->usb_monitor);
	s->usb_monitor = NULL;
}

/* Without hotplug (no USB here, or libusb without it) the reconnect timer
 * alone finds the controller again. */
static void open_usb_monitor(session_t *s)
{
	if (!s->via_usb || !s->enabled)
		return;
	int r = usb_monitor_open(NULL, &s->usb, on_usb_event, s, &s->usb_monitor);
	if (r >= 0)
		r = sd_event_add_io(s->d->event, &s->usb_io, usb_monitor_fd(s->usb_monitor), EPOLLIN, on_usb_io, s);
	if (r < 0) {
		log_info("machine: no USB hotplug events (%s); the controller is looked for every %llu s", strerror(-r),
			 (unsigned long long)(RECONNECT_USEC / 1000000));
		close_usb_monitor(s);
	}
}

static int open_mill(session_t *s)
{
	if (resolve_usb_device(s) < 0) {
		schedule_reconnect(s);
		return -ENODEV;
	}
	s->cfg.fd = adopt_kept_port(s);
	int r = mill_open(&s->cfg, on_mill_event, s, &s->mill);
	if (s->cfg.fd >= 0 && r < 0)
		close(s->cfg.fd);
	s->cfg.fd = -1;
	if (r >= 0)
		fdstore_keep_serial(mill_fd(s->mill));
	if (r < 0) {
		log_warning(r, "machine: cannot open %s: %s; retrying", s->cfg.device ? s->cfg.device : s->cfg.device_buf,
			    strerror(-r));
		s->mill = NULL;
		schedule_reconnect(s);
		return r;
	}
	rearm(s);
	return 0;
}

static int on_reconnect(sd_event_source *src, uint64_t usec, void *userdata)
{
	session_t *s = userdata;
	if (s->mill) {
		mill_close(s->mill);
		s->mill = NULL;
		rearm(s);
	}
	open_mill(s);
	return 0;
}

/* The [machine] keys that are pitmilld's, not the driver's. */
struct machine_policy {
	bool auto_resume;
	uint64_t homing_timeout_usec;
	bool via_usb;                /* device = usb:VID:PID[:SERIAL] */
	usb_match_t usb;
};

#define HOMING_TIMEOUT_DEFAULT_USEC (120 * 1000000ull)

static int policy_set(struct machine_policy *pol, const char *key, const char *value, char *msg, size_t msgsz)
{
	if (!strcmp(key, "auto_resume")) {
		if (parse_boolean(value, &pol->auto_resume) == 0)
			return 0;
		snprintf(msg, msgsz, "auto_resume = \"%s\" is not valid; allowed: yes (a job stopped by a lost "
			 "controller resumes by itself when it comes back with its position) or no", value);
		return -EINVAL;
	}
	if (!strcmp(key, "homing_timeout")) {
		uint64_t usec;
		if (parse_duration(value, &usec) == 0 && usec >= 1000000 && usec <= 3600 * 1000000ull) {
			pol->homing_timeout_usec = usec;
			return 0;
		}
		snprintf(msg, msgsz, "homing_timeout = \"%s\" is not valid; allowed: a duration 1s..1h (e.g. 120s, 5m)",
			 value);
		return -EINVAL;
	}
	return -ENOENT;
}

/* [machine] into a mill config; profile and the program's keys are
 * pitmilld's own (program.c), and so are auto_resume and homing_timeout. */
static int machine_config(const daemon_config_t *cfg, mill_config_t *mc, bool *enabled, struct machine_policy *pol,
			  char *err, size_t errsz)
{
	mill_config_defaults(mc);
	*enabled = false;
	*pol = (struct machine_policy){ .homing_timeout_usec = HOMING_TIMEOUT_DEFAULT_USEC };
	gcode_options_t program;
	int r = daemon_gcode_options(cfg, &program, err, errsz);
	if (r < 0)
		return r;
	for (size_t i = 0; i < cfg->machine.n; i++) {
		const config_pair_t *p = &cfg->machine.pairs[i];
		char msg[384];
		if (!strcmp(p->key, "profile") || daemon_gcode_key(&program, p->key, p->value, msg, sizeof msg) == 0)
			continue;
		if (!strcmp(p->key, "driver") && !strcmp(p->value, "none")) {
			*enabled = false;
			continue;
		}
		r = policy_set(pol, p->key, p->value, msg, sizeof msg);
		if (r == -ENOENT && (r = mill_config_set(mc, p->key, p->value, msg, sizeof msg)) == -ENOENT)
			snprintf(msg + strlen(msg), sizeof msg - strlen(msg),
				 "; pitmilld's own: profile, dialect, auto_resume, homing_timeout, and the program's "
				 "retract, safe_height, long_move, peck, dwell, plunge_feed, spindle_rpm");
		if (r < 0) {
			snprintf(err, errsz, "line %u: [machine] %s", p->line, msg);
			return -EINVAL;
		}
		if (!strcmp(p->key, "driver"))
			*enabled = true;
	}
	if (!strncmp(mc->device_buf, "usb:", 4)) {
		char why[160];
		if (usb_match_parse(mc->device_buf + 4, &pol->usb, why, sizeof why) < 0) {
			snprintf(err, errsz, "[machine] device = %s: %s; allowed: a tty path or usb:VID:PID[:SERIAL] "
				 "(hex, as `pitmill devices` prints them)", mc->device_buf, why);
			return -EINVAL;
		}
		pol->via_usb = true;
	}
	if (*enabled && !mc->device && !mc->device_buf[0]) {
		snprintf(err, errsz, "[machine] driver = %s needs a device", mc->driver);
		return -EINVAL;
	}
	return 0;
}

int session_check_config(const daemon_config_t *cfg, char *err, size_t errsz)
{
	mill_config_t mc;
	bool enabled;
	struct machine_policy pol;
	machine_t profile;
	int r = machine_config(cfg, &mc, &enabled, &pol, err, errsz);
	return r < 0 ? r : daemon_machine_profile(cfg, &profile, err, errsz);
}

int session_new(daemon_t *d, session_t **ret)
{
	session_t *s = calloc(1, sizeof *s);
	if (!s)
		return -ENOMEM;
	s->d = d;
	s->io_fd = -1;
	s->journal_fd = -1;
	char err[512];
	struct machine_policy pol;
	int r = machine_config(&d->cfg, &s->cfg, &s->enabled, &pol, err, sizeof err);
	if (r < 0) {
		free(s);
		return log_error(r, "%s: %s", d->config_path, err);
	}
	s->auto_resume = pol.auto_resume;
	s->homing_timeout_usec = pol.homing_timeout_usec;
	s->via_usb = pol.via_usb;
	s->usb = pol.usb;
	r = sd_event_add_time(d->event, &s->timer, CLOCK_MONOTONIC, 0, 0, on_timer, s);
	if (r >= 0)
		r = sd_event_source_set_enabled(s->timer, SD_EVENT_OFF);
	if (r >= 0)
		r = sd_event_add_time(d->event, &s->reconnect, CLOCK_MONOTONIC, 0, 0, on_reconnect, s);
	if (r >= 0)
		r = sd_event_source_set_enabled(s->reconnect, SD_EVENT_OFF);
	if (r >= 0)
		r = sd_event_add_defer(d->event, &s->kick, on_kick, s);
	if (r >= 0)
		r = sd_event_source_set_enabled(s->kick, SD_EVENT_OFF);
	*ret = s;
	if (r < 0)
		return log_error(r, "machine session: %s", strerror(-r));
	r = open_spindle(s);
	if (r < 0)
		return r;
	if (s->enabled) {
		open_usb_monitor(s);
		open_mill(s);
	} else
		log_info("machine: none configured ([machine] driver); jobs are planned and wait");
	return 0;
}

void session_free(session_t *s)
{
	if (!s)
		return;
	release_program(s);
	if (s->mill)
		mill_close(s->mill);
	close_spindle(s);
	close_usb_monitor(s);
	sd_event_source_disable_unref(s->io);
	sd_event_source_disable_unref(s->timer);
	sd_event_source_disable_unref(s->kick);
	sd_event_source_disable_unref(s->reconnect);
	sd_event_source_disable_unref(s->shutdown_timer);
	sd_event_source_disable_unref(s->homing_timer);
	free(s);
}

void session_reconfigure(daemon_t *d)
{
	session_t *s = session_of(d);
	mill_config_t mc;
	bool enabled;
	struct machine_policy pol;
	char err[512];
	if (machine_config(&d->cfg, &mc, &enabled, &pol, err, sizeof err) < 0) {
		log_error(-EINVAL, "reload: %s; the machine keeps its settings", err);
		return;
	}
	s->auto_resume = pol.auto_resume;
	s->homing_timeout_usec = pol.homing_timeout_usec;
	/* The port and the drive are not swapped under a job: on_kick applies
	 * the new settings once it has left the machine. */
	if (s->job || s->rec_job) {
		log_warning(0, "reload: [machine] and [spindle] apply once job %u leaves the machine",
			    (s->job ? s->job : s->rec_job)->id);
		s->reconfigure_pending = true;
		return;
	}
	s->reconfigure_pending = false;
	close_spindle(s);
	/* A drive configured but not driven must not let a job plunge with a
	 * program that leaves the spindle to M3: no job starts until a reload
	 * opens it. */
	if (open_spindle(s) < 0) {
		log_error(-EIO, "reload: [spindle] could not be opened; no job starts until a reload opens it");
		s->spindle_link_lost = true;
	}
	s->cfg = mc;
	s->enabled = enabled;
	s->via_usb = pol.via_usb;
	s->usb = pol.usb;
	if (s->mill) {
		fdstore_forget_serial();
		mill_close(s->mill);
		s->mill = NULL;
		s->connected = false;
		rearm(s);
	}
	close_usb_monitor(s);
	if (enabled) {
		open_usb_monitor(s);
		open_mill(s);
	}
}

/* ---------------------------------------------------------------- operator commands */

static int need_machine(session_t *s, char *err, size_t errsz)
{
	if (!s || !s->enabled) {
		snprintf(err, errsz, "no machine is configured ([machine] driver)");
		return -ENODEV;
	}
	if (!s->mill || !s->connected) {
		snprintf(err, errsz, "the machine is not connected");
		return -ENOTCONN;
	}
	return 0;
}

/* A hold or cancel while the machine is being brought back: homing cannot
 * be held, so the controller is reset (which aborts it) and the job stops. */
static void interrupt_recovery(session_t *s, job_state_t state, const char *reason)
{
	job_t *job = s->rec_job;
	mill_cancel(s->mill);
	rearm(s);
	job->position_lost = true;
	end_recovery(s);
	daemon_pause_queue(s->d, reason);
	daemon_set_state(s->d, job, state, "%s", reason);
}

int session_hold(daemon_t *d, char *err, size_t errsz)
{
	session_t *s = session_of(d);
	int r = need_machine(s, err, errsz);
	if (r < 0)
		return r;
	if (s->rec_job) {
		char reason[192], at[64];
		job_resume_point(s->rec_job, at, sizeof at);
		snprintf(reason, sizeof reason, "held while resuming (the machine was reset); resume continues at %s", at);
		interrupt_recovery(s, JOB_STOPPED, reason);
		return 0;
	}
	if (s->job && !s->streaming) {
		spindle_off(s);
		daemon_set_state(d, s->job, JOB_HELD, "held before the first plunge");
		return 0;
	}
	r = mill_hold(s->mill);
	rearm(s);
	if (r < 0)
		snprintf(err, errsz, "feed hold failed: %s", strerror(-r));
	return r;
}

int session_resume(daemon_t *d, char *err, size_t errsz)
{
	session_t *s = session_of(d);
	int r = need_machine(s, err, errsz);
	if (r < 0)
		return r;
	if (s->spindle && s->job && (!s->streaming || !spindle_status(s->spindle).at_speed)) {
		if (s->streaming && !mill_status(s->mill)->hold_complete) {
			snprintf(err, errsz, "the machine is still decelerating into the hold; resume again in a moment");
			return -EAGAIN;
		}
		r = spin_up(s, s->streaming ? SPIN_WAIT_RESUME : SPIN_WAIT_START, err, errsz);
		if (r >= 0)
			daemon_set_state(d, s->job, JOB_HELD, "waiting for the spindle to reach %.0f rpm",
					 s->prog.spindle_rpm);
		return r;
	}
	r = mill_resume(s->mill);
	rearm(s);
	if (r == -EAGAIN)
		snprintf(err, errsz, "the machine is still decelerating into the hold; resume again in a moment");
	else if (r < 0)
		snprintf(err, errsz, "resume failed: %s", strerror(-r));
	return r;
}

int session_restart(daemon_t *d, job_t *job, bool machine_unmoved, char *err, size_t errsz)
{
	session_t *s = session_of(d);
	int r = need_machine(s, err, errsz);
	if (r < 0)
		return r;
	if (s->rec_job || s->job) {
		snprintf(err, errsz, "job %u is on the machine (%s)", (s->rec_job ? s->rec_job : s->job)->id,
			 (s->rec_job ? s->rec_job : s->job)->reason);
		return -EBUSY;
	}
	const mill_status_t *st = mill_status(s->mill);
	bool lost = job->position_lost || st->state == MILL_ALARM;
	enum recover_step first = RECOVER_NONE;
	if (lost && mill_info(s->mill)->homing_enabled)
		first = RECOVER_HOMING;
	else if (lost && !machine_unmoved) {
		snprintf(err, errsz, "the controller lost its position since job %u stopped (%s) and homing is off "
			 "($22=0): make sure the machine was not moved, then resume with machine_unmoved "
			 "(pitmill resume --machine-unmoved %u)", job->id,
			 st->state == MILL_ALARM ? "it is in alarm" : "it reset", job->id);
		return -EPERM;
	} else if (st->state == MILL_ALARM)
		first = RECOVER_UNLOCK;
	else if (!machine_ready(s)) {
		snprintf(err, errsz, "the machine is %s, not idle", mill_state_name(st->state));
		return -EBUSY;
	}
	if (first != RECOVER_NONE || restore_work_offset_needed(s, job))
		return begin_recovery(s, job, first == RECOVER_NONE ? RECOVER_OFFSET : first, err, errsz);
	return start_job(s, job, spool_journaled_pits(d->cfg.spool_dir, job->id), err, errsz);
}

int session_cancel(daemon_t *d, char *err, size_t errsz)
{
	session_t *s = session_of(d);
	int r = need_machine(s, err, errsz);
	if (r < 0)
		return r;
	if (s->rec_job) {
		interrupt_recovery(s, JOB_CANCELLED, "cancelled while resuming");
		return 0;
	}
	if (!s->job) {
		snprintf(err, errsz, "no job is streaming");
		return -EINVAL;
	}
	if (!s->streaming) {
		finish_job(s, JOB_CANCELLED, "cancelled before the first plunge");
		return 0;
	}
	s->cancelling = true;
	r = mill_cancel(s->mill);
	rearm(s);
	if (r < 0)
		snprintf(err, errsz, "cancel failed: %s", strerror(-r));
	return r;
}

static int on_shutdown_timeout(sd_event_source *src, uint64_t usec, void *userdata)
{
	session_t *s = userdata;
	log_warning(0, "machine: the feed hold did not complete within %llu s; stopping anyway",
		    (unsigned long long)(SHUTDOWN_HOLD_USEC / 1000000));
	finish_shutdown(s);
	return 0;
}

bool session_shutdown(daemon_t *d)
{
	session_t *s = session_of(d);
	if (s && s->rec_job) {
		job_t *job = s->rec_job;
		char reason[192], at[64];
		job_resume_point(job, at, sizeof at);
		snprintf(reason, sizeof reason, "pitmilld stopped while the job was resuming; resume continues at %s", at);
		job->stop_cause = JOB_STOP_SHUTDOWN;
		interrupt_recovery(s, JOB_STOPPED, reason);
	}
	if (!s || !s->job)
		return true;
	s->shutting_down = true;
	if (!s->streaming || (s->job->state == JOB_HELD && mill_status(s->mill)->hold_complete)) {
		finish_shutdown(s);
		return false;
	}
	mill_hold(s->mill);
	rearm(s);
	sd_event_add_time_relative(d->event, &s->shutdown_timer, CLOCK_MONOTONIC, SHUTDOWN_HOLD_USEC, 0,
				   on_shutdown_timeout, s);
	return false;
}

json_t *session_status_json(daemon_t *d)
{
	session_t *s = session_of(d);
	if (!s || !s->enabled)
		return json_pack("{s:s,s:s,s:b}", "state", "offline", "driver", "none", "connected", 0);
	const char *device = s->cfg.device ? s->cfg.device : s->cfg.device_buf;
	if (!s->mill)
		return json_pack("{s:s,s:s,s:s,s:b}", "state", "offline", "driver", s->cfg.driver ? s->cfg.driver : "",
				 "device", device, "connected", 0);
	const mill_status_t *st = mill_status(s->mill);
	return json_pack("{s:s,s:s,s:s,s:b,s:b,s:[f,f,f],s:f,s:f,s:i,s:s}", "state", mill_state_name(st->state),
			 "driver", s->cfg.driver ? s->cfg.driver : "", "device", device, "connected", s->connected,
			 "hold_complete", st->hold_complete, "wpos", st->wpos[0], st->wpos[1], st->wpos[2], "feed",
			 st->feed, "spindle", st->spindle, "alarm", st->alarm, "firmware", mill_info(s->mill)->firmware);
}
