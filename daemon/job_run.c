/*
 * job_run.c — a job on the machine, from its start to the one path by
 * which it leaves.
 *
 * run_start() builds the job's program from its plan (program.c), opens its
 * journal (journal.c) and streams it — or, with a VFD (spindle_seq.c),
 * starts the spindle and streams once it is at speed. While it runs, the
 * executed-line count from the driver goes to the journal (run_progress).
 * An operator's hold or a spindle that cannot be trusted holds it
 * (run_hold): feed hold, then the spindle stops; it stays on the machine.
 *
 * Every way a job leaves the machine — it completed, failed, was cancelled,
 * or stopped on a fault, a lost controller or a shutdown — goes through
 * run_end(), whose transitions are the table `ends` below: the state it
 * leaves in, why it stopped (the cause decides how it may resume), and
 * whether the queue pauses so that a person looks before the next job cuts.
 * run_end() stops the spindle on every one of them.
 *
 * Shutdown (SIGTERM, SIGINT): a streaming job is held first (a stop that
 * does not decelerate loses the position), recorded stopped, then the
 * spindle is stopped — the VFD by its driver; a spindle the program drives
 * (M3) by mill_spindle_stop(), which in a completed hold uses GRBL's
 * spindle-stop override (GRBL executes no M5 during a feed hold) and
 * answers once a status report shows it stopped. The held program is then
 * flushed by a soft reset (from the standstill of a hold it keeps the
 * position), so the board waits Idle and a resume after the restart starts
 * on a clean planner. pitmilld leaves once the controller has confirmed it.
 */
#include "daemon/session_internal.h"
#include "daemon/program.h"
#include "daemon/spool.h"
#include "common/log.h"
#include "common/macro.h"

#include <stdarg.h>
#include <string.h>

#define SHUTDOWN_HOLD_USEC (15 * 1000000ull)
#define STATE_SAVE_USEC 1000000ull

static const struct job_end_rule {
	job_state_t state;
	job_stop_cause_t cause;
	bool pause_queue;           /* a person looks before the next job cuts */
	bool resumable;             /* the reason says where a resume continues */
	bool plate_done;            /* the plate is finished with: the plate cycle asks for a fresh one */
} ends[_END_MAX] = {
	[END_COMPLETED] = { JOB_COMPLETED, JOB_STOP_NONE, false, false, true },
	[END_FAILED] = { JOB_FAILED, JOB_STOP_NONE, true, false, true },
	[END_CANCELLED] = { JOB_CANCELLED, JOB_STOP_NONE, true, false, true },
	[END_STOPPED_FAULT] = { JOB_STOPPED, JOB_STOP_FAULT, true, true, false },
	[END_STOPPED_DISCONNECT] = { JOB_STOPPED, JOB_STOP_DISCONNECT, true, true, false },
	[END_STOPPED_SHUTDOWN] = { JOB_STOPPED, JOB_STOP_SHUTDOWN, true, true, false },
};

/* The plate cycle: a job that drilled the plate leaves it used, and no
 * job starts until an operator confirms a fresh one (`ready`). A stopped
 * job is not finished with its plate: it resumes on it. */
static void plate_finished(session_t *s, const job_t *job)
{
	daemon_t *d = s->d;
	if (!session_plate_cycle(s) || job->pits_done == 0)
		return;
	d->queue.plate_used_by = job->id;
	daemon_save_queue(d);
	log_notice("job %u: the plate is finished; the next job waits for a fresh plate (`pitmill ready`)", job->id);
	daemon_emit(d, "queue", json_pack("{s:b,s:i}", "paused", d->queue.paused, "plate_used_by", (json_int_t)job->id));
}

int session_plate_ready(daemon_t *d, char *err, size_t errsz)
{
	const job_t *on = queue_on_machine(&d->queue);
	if (on) {
		snprintf(err, errsz, "job %u is %s on the machine's plate: it must finish or be cancelled before a fresh "
			 "plate is loaded", on->id, job_state_name(on->state));
		return -EBUSY;
	}
	if (!d->queue.plate_used_by)
		return 0;
	log_notice("plate: a fresh plate is loaded (job %u's is off the machine)", d->queue.plate_used_by);
	d->queue.plate_used_by = 0;
	daemon_save_queue(d);
	daemon_emit(d, "queue", json_pack("{s:b,s:i}", "paused", d->queue.paused, "plate_used_by", 0));
	daemon_schedule(d);
	return 0;
}

void run_release_program(session_t *s)
{
	gcode_program_free(&s->prog);
	s->prog = (gcode_program_t){ 0 };
	free(s->lines_text);
	free(s->lines);
	s->lines_text = NULL;
	s->lines = NULL;
	journal_close(&s->journal);
}

void run_end(session_t *s, job_end_t how, const char *reason)
{
	const struct job_end_rule *rule = &ends[how];
	job_t *job = s->job ? s->job : s->rec_job;
	const char *why = reason && reason[0] ? reason : job_state_name(rule->state);
	spindle_off(s);
	if (!job) {
		if (rule->pause_queue)
			daemon_pause_queue(s->d, why);
		return;
	}
	char text[sizeof job->reason];
	if (rule->resumable) {
		char at[64];
		job_resume_point(job, at, sizeof at);
		snprintf(text, sizeof text, "%s; resume continues at %s", why, at);
	} else
		snprintf(text, sizeof text, "%s", why);
	if (s->job) {
		s->job = NULL;
		s->cancelling = false;
		s->fail_reason[0] = 0;
		run_release_program(s);
	} else
		recovery_end(s);
	job->stop_cause = rule->cause;
	if (rule->plate_done)
		plate_finished(s, job);
	if (rule->pause_queue)
		daemon_pause_queue(s->d, text);
	daemon_set_state(s->d, job, rule->state, reason && reason[0] ? "%s" : NULL, text);
}

void run_stop(session_t *s, job_end_t how, const char *fmt, ...)
{
	char reason[384];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(reason, sizeof reason, fmt, ap);
	va_end(ap);
	run_end(s, how, reason);
}

void run_hold(session_t *s, const char *reason)
{
	mill_hold(s->mill);
	session_rearm(s);
	s->spin_wait = SPIN_WAIT_NONE;
	if (s->spindle)
		spindle_stop(s->spindle);
	daemon_pause_queue(s->d, reason);
	daemon_set_state(s->d, s->job, JOB_HELD, "%s", reason);
}

/* If the journal cannot take the pits (a full spool, a file size limit, a
 * disk error) the job is held: cutting on would drill pits a crash could
 * not account for. */
void run_progress(session_t *s, size_t lines_executed)
{
	job_t *job = s->job;
	int r = journal_progress(&s->journal, &s->prog, lines_executed);
	if (r < 0) {
		char reason[256];
		snprintf(reason, sizeof reason, "cannot write the journal (pits.log): %s; held so that no drilled pit goes "
			 "unrecorded: make room in the spool, then resume", strerror(-r));
		if (job->state != JOB_HELD) {
			log_error(r, "job %u: %s", job->id, reason);
			run_hold(s, reason);
		}
		return;
	}
	spindle_tell_cutting(s, lines_executed);
	if (job->pits_done != s->journal.next_pit) {
		job->pits_done = s->journal.next_pit;
		uint64_t now = session_now(s);
		if (now >= s->state_saved_usec + STATE_SAVE_USEC) {
			spool_save_state(s->d->cfg.spool_dir, job);
			s->state_saved_usec = now;
		}
		daemon_progress_changed(s->d);
	}
}

/* The program as an array of NUL-terminated lines, as mill_start takes it. */
static int split_lines(session_t *s)
{
	s->lines_text = malloc(s->prog.len + 1);
	s->lines = calloc(s->prog.n_lines + 1, sizeof *s->lines);
	if (!s->lines_text || !s->lines)
		return -ENOMEM;
	memcpy(s->lines_text, s->prog.text, s->prog.len);
	for (size_t i = 0; i < s->prog.n_lines; i++) {
		size_t end = s->prog.line_start[i + 1];
		if (end > s->prog.line_start[i] && s->lines_text[end - 1] == '\n')
			s->lines_text[end - 1] = 0;
		s->lines[i] = s->lines_text + s->prog.line_start[i];
	}
	return 0;
}

/* The spindle first (a VFD: streaming waits for AT_SPEED), or the program. */
static int begin_cutting(session_t *s, char *err, size_t errsz)
{
	if (s->spindle)
		return spin_up(s, SPIN_WAIT_START, err, errsz);
	int r = mill_start(s->mill, s->lines, s->prog.n_lines);
	if (r < 0) {
		snprintf(err, errsz, "the mill driver refused the program: %s", strerror(-r));
		return r;
	}
	s->streaming = true;
	return 0;
}

int run_start(session_t *s, job_t *job, size_t first_pit, char *err, size_t errsz)
{
	int r = job_program_build(s->d, job, first_pit, &s->prog, err, errsz);
	if (r < 0)
		return r;
	r = split_lines(s);
	if (r < 0)
		snprintf(err, errsz, "out of memory");
	if (r >= 0)
		r = journal_open(&s->journal, s->d->cfg.spool_dir, job->id, first_pit, err, errsz);
	if (r >= 0)
		r = begin_cutting(s, err, errsz);
	if (r < 0) {
		run_release_program(s);
		return r;
	}
	s->job = job;
	job->pits_done = first_pit;
	/* The offset the job is cut in; a resume after a power loss restores it. */
	const mill_info_t *in = mill_info(s->mill);
	if (!job->has_work_offset && in->have_g54) {
		memcpy(job->work_offset, in->g54, sizeof job->work_offset);
		job->has_work_offset = true;
	}
	job->position_lost = false;
	job->stop_cause = JOB_STOP_NONE;
	job->run_started_usec = session_now(s);
	job->run_started_pits = first_pit;
	log_notice("job %u: %s %zu lines to %s from pit %zu of %zu", job->id,
		   s->streaming ? "streaming" : "spindle starting, then", s->prog.n_lines,
		   s->cfg.device ? s->cfg.device : s->cfg.device_buf, first_pit, s->prog.n_pits);
	if (s->streaming)
		daemon_set_state(s->d, job, JOB_RUNNING, first_pit ? "resumed at pit %zu" : NULL, first_pit + 1);
	else
		daemon_set_state(s->d, job, JOB_RUNNING, "waiting for the spindle to reach %.0f rpm%s", s->prog.spindle_rpm,
				 first_pit ? " to resume" : "");
	session_rearm(s);
	return 0;
}

void run_begin_stream(session_t *s)
{
	job_t *job = s->job;
	int r = mill_start(s->mill, s->lines, s->prog.n_lines);
	if (r < 0) {
		run_stop(s, END_FAILED, "the mill driver refused the program: %s", strerror(-r));
		return;
	}
	s->streaming = true;
	log_notice("job %u: the spindle is at speed; streaming", job->id);
	daemon_set_state(s->d, job, JOB_RUNNING, job->run_started_pits ? "resumed at pit %zu" : NULL,
			 job->run_started_pits + 1);
	session_rearm(s);
}

/* ---------------------------------------------------------------- operator commands */

int session_hold(daemon_t *d, char *err, size_t errsz)
{
	session_t *s = d->session;
	int r = session_need_machine(s, err, errsz);
	if (r < 0)
		return r;
	if (s->rec_job) {
		char reason[192], at[64];
		job_resume_point(s->rec_job, at, sizeof at);
		snprintf(reason, sizeof reason, "held while resuming (the machine was reset); resume continues at %s", at);
		recovery_interrupt(s, JOB_STOPPED, reason);
		return 0;
	}
	if (s->job && !s->streaming) {
		spindle_off(s);
		daemon_set_state(d, s->job, JOB_HELD, "held before the first plunge");
		return 0;
	}
	r = mill_hold(s->mill);
	session_rearm(s);
	if (r < 0)
		snprintf(err, errsz, "feed hold failed: %s", strerror(-r));
	return r;
}

int session_resume(daemon_t *d, char *err, size_t errsz)
{
	session_t *s = d->session;
	int r = session_need_machine(s, err, errsz);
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
	session_rearm(s);
	if (r == -EAGAIN)
		snprintf(err, errsz, "the machine is still decelerating into the hold; resume again in a moment");
	else if (r < 0)
		snprintf(err, errsz, "resume failed: %s", strerror(-r));
	return r;
}

int session_cancel(daemon_t *d, char *err, size_t errsz)
{
	session_t *s = d->session;
	int r = session_need_machine(s, err, errsz);
	if (r < 0)
		return r;
	if (s->rec_job) {
		recovery_interrupt(s, JOB_CANCELLED, "cancelled while resuming");
		return 0;
	}
	if (!s->job) {
		snprintf(err, errsz, "no job is streaming");
		return -EINVAL;
	}
	if (!s->streaming) {
		run_end(s, END_CANCELLED, "cancelled before the first plunge");
		return 0;
	}
	s->cancelling = true;
	r = mill_cancel(s->mill);
	session_rearm(s);
	if (r < 0)
		snprintf(err, errsz, "cancel failed: %s", strerror(-r));
	return r;
}

/* ---------------------------------------------------------------- shutdown */

/* A spindle the program drives may still turn: in a feed hold or
 * commanded on while idle. 1 when the stop was sent and its answer is
 * awaited. */
static int stop_gcode_spindle(session_t *s)
{
	if (s->spindle || !s->mill || !s->connected)
		return 0;
	const mill_status_t *st = mill_status(s->mill);
	if (st->state != MILL_HOLD && !(st->spindle > 0))
		return 0;
	log_notice("machine: stopping the spindle");
	int r = mill_spindle_stop(s->mill);
	session_rearm(s);
	if (r < 0)
		return log_warning(r, "machine: cannot stop the spindle: %s; check the machine", strerror(-r));
	s->shutdown_spindle = true;
	return 1;
}

/* The spindle stop answered: a held program is flushed (soft reset, the
 * position kept), then pitmilld leaves. */
void run_shutdown_spindle_stopped(session_t *s, const mill_event_t *ev)
{
	if (ev->code)
		log_warning(ev->code < 0 ? ev->code : -EIO, "machine: the spindle stop was not confirmed: %s; check the "
			    "machine", ev->text ? ev->text : "");
	else
		log_notice("machine: the spindle is stopped (%.0f rpm reported)", ev->status.spindle);
	if (ev->status.state == MILL_HOLD && mill_cancel(s->mill) >= 0) {
		session_rearm(s);
		return;  /* CANCELLED ends the shutdown */
	}
	s->shutdown_spindle = false;
}

void run_finish_shutdown(session_t *s)
{
	if (s->job)
		run_end(s, END_STOPPED_SHUTDOWN, "pitmilld stopped; the job was held");
	else
		spindle_off(s);
	if (stop_gcode_spindle(s) > 0)
		return;  /* MILL_EVENT_CANCELLED, or the shutdown timer, exits */
	daemon_exit(s->d);
}

static int on_shutdown_timeout(sd_event_source *src, uint64_t usec, void *userdata)
{
	session_t *s = userdata;
	if (s->shutdown_spindle) {
		log_warning(-ETIMEDOUT, "machine: the controller did not confirm the spindle stop; check the machine");
		daemon_exit(s->d);
		return 0;
	}
	log_warning(0, "machine: the feed hold did not complete within %llu s; stopping anyway",
		    (unsigned long long)(SHUTDOWN_HOLD_USEC / 1000000));
	run_finish_shutdown(s);
	return 0;
}

bool session_shutdown(daemon_t *d)
{
	session_t *s = d->session;
	if (!s)
		return true;
	if (s->rec_job) {
		job_t *job = s->rec_job;
		char reason[192], at[64];
		job_resume_point(job, at, sizeof at);
		snprintf(reason, sizeof reason, "pitmilld stopped while the job was resuming; resume continues at %s", at);
		job->stop_cause = JOB_STOP_SHUTDOWN;
		recovery_interrupt(s, JOB_STOPPED, reason);
	}
	s->shutting_down = true;
	sd_event_add_time_relative(d->event, &s->shutdown_timer, CLOCK_MONOTONIC, SHUTDOWN_HOLD_USEC, 0,
				   on_shutdown_timeout, s);
	if (s->job && s->streaming && !(s->job->state == JOB_HELD && mill_status(s->mill)->hold_complete)) {
		mill_hold(s->mill);
		session_rearm(s);
		return false;  /* the completed hold calls run_finish_shutdown */
	}
	run_finish_shutdown(s);
	return false;
}

bool session_shutdown_waits(const session_t *s)
{
	return s->job || s->shutdown_spindle;
}
