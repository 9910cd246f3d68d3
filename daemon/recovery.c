/*
 * recovery.c — bringing a stopped job back onto the machine, and what a
 * controller that (re)connects means for it.
 *
 * A stopped job resumes in a fixed order: bring the machine back (home it
 * with $H when homing is enabled and the controller lost its position, or
 * clear its alarm with $X once the operator has confirmed the machine was
 * not moved), restore the work offset the job was started with (G10 L2 P1,
 * only if the controller's differs), wait for a report of Idle, and only
 * then start the program from the first unconfirmed pit (job_run.c). That
 * program rises to the safe height first and starts the spindle (M3, or
 * the VFD with its wait for speed) before its first plunge. Each step waits
 * for the controller's answer to the last (MILL_EVENT_COMMAND_DONE); an
 * error, an alarm (a homing failure is ALARM:8/9), a reset, a stall or a
 * lost port stops the job with the reason, and homing that takes longer
 * than [machine] homing_timeout is aborted with a soft reset.
 *
 * When the controller connects, a stopped job learns whether it kept its
 * position (a daemon restart) or not (a power loss, a reset): the reason
 * the operator reads says which, and what the resume will do. With
 * [machine] auto_resume a job stopped by a lost port resumes by itself if
 * the controller kept its position.
 */
#include "daemon/session_internal.h"
#include "daemon/spool.h"
#include "common/log.h"
#include "common/macro.h"

#include <math.h>
#include <string.h>

static bool offset_differs(const double a[3], const double b[3])
{
	for (int i = 0; i < 3; i++)
		if (fabs(a[i] - b[i]) > 0.0005)
			return true;
	return false;
}

void recovery_end(session_t *s)
{
	s->rec_job = NULL;
	s->rec_step = RECOVER_NONE;
	s->homing_timer = sd_event_source_disable_unref(s->homing_timer);
}

static int on_homing_timeout(sd_event_source *src, uint64_t usec, void *userdata)
{
	session_t *s = userdata;
	mill_cancel(s->mill);  /* a soft reset aborts the homing cycle */
	session_rearm(s);
	s->rec_job->position_lost = true;
	run_stop(s, END_STOPPED_FAULT, "homing ($H) did not finish within %llu s; check the limit switches and "
		 "$22-$27, then resume", (unsigned long long)(s->homing_timeout_usec / 1000000));
	return 0;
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
	session_rearm(s);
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
			run_stop(s, END_STOPPED_FAULT, "resume failed: cannot send G10 L2 P1: %s", strerror(-r));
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
	recovery_end(s);
	char err[512];
	r = run_start(s, job, job->pits_done, err, sizeof err);
	if (r < 0) {
		s->rec_job = job;  /* run_end finds it there */
		run_end(s, END_STOPPED_FAULT, err);
	}
}

void recovery_command_done(session_t *s, const mill_event_t *ev)
{
	if (!s->rec_job || s->rec_step == RECOVER_IDLE)
		return;
	if (!ev->code) {
		recovery_advance(s);
		return;
	}
	run_stop(s, END_STOPPED_FAULT, "resume failed: %s %s", s->rec_step == RECOVER_HOMING ? "homing ($H)"
		 : s->rec_step == RECOVER_UNLOCK ? "unlocking ($X)" : "restoring the work offset (G10 L2)",
		 ev->text ? ev->text : "");
}

void recovery_idle(session_t *s)
{
	if (s->rec_step == RECOVER_IDLE)
		recovery_advance(s);
}

/* Starts the sequence for `job`: $H, $X, or (RECOVER_OFFSET) straight to
 * the work offset. */
static int begin_recovery(session_t *s, job_t *job, enum recover_step first, char *err, size_t errsz)
{
	static const char *const command[] = { [RECOVER_HOMING] = "$H", [RECOVER_UNLOCK] = "$X",
					       [RECOVER_OFFSET] = "G10 L2 P1" };
	static const char *const doing[] = { [RECOVER_HOMING] = "homing the machine ($H)",
					     [RECOVER_UNLOCK] = "clearing the alarm ($X)",
					     [RECOVER_OFFSET] = "restoring the work offset" };
	int r = first == RECOVER_HOMING ? mill_home(s->mill)
		: first == RECOVER_UNLOCK ? mill_unlock(s->mill)
					  : restore_work_offset(s, job);
	session_rearm(s);
	if (r < 0) {
		snprintf(err, errsz, "cannot send %s: %s", command[first], strerror(-r));
		return r;
	}
	s->rec_job = job;
	s->rec_step = first;
	job->run_started_usec = session_now(s);  /* bringing the machine back is time spent on the job */
	job->run_started_pits = job->pits_done;
	job->pits_done = spool_journaled_pits(s->d->cfg.spool_dir, job->id);
	if (first == RECOVER_HOMING)
		sd_event_add_time_relative(s->d->event, &s->homing_timer, CLOCK_MONOTONIC, s->homing_timeout_usec, 0,
					   on_homing_timeout, s);
	daemon_set_state(s->d, job, JOB_RUNNING, "resuming: %s", doing[first]);
	return 0;
}

int session_restart(daemon_t *d, job_t *job, bool machine_unmoved, char *err, size_t errsz)
{
	session_t *s = d->session;
	int r = session_need_machine(s, err, errsz);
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
	else if (!session_machine_ready(s)) {
		snprintf(err, errsz, "the machine is %s, not idle", mill_state_name(st->state));
		return -EBUSY;
	}
	if (first != RECOVER_NONE || restore_work_offset_needed(s, job))
		return begin_recovery(s, job, first == RECOVER_NONE ? RECOVER_OFFSET : first, err, errsz);
	return run_start(s, job, spool_journaled_pits(d->cfg.spool_dir, job->id), err, errsz);
}

/* Homing cannot be held: the controller is reset (which aborts it, and
 * stops the spindle) and the job stops. */
void recovery_interrupt(session_t *s, job_state_t state, const char *reason)
{
	job_t *job = s->rec_job;
	mill_cancel(s->mill);
	session_rearm(s);
	job->position_lost = true;
	recovery_end(s);
	daemon_pause_queue(s->d, reason);
	daemon_set_state(s->d, job, state, "%s", reason);
}

/* A board that booted as the port opened, or that is in Alarm, did not
 * keep its position (a power loss, a reset); nor did one that lost it
 * before a daemon restart (the job's spooled position_lost). */
void recovery_controller_came_back(session_t *s)
{
	daemon_t *d = s->d;
	job_t *job = queue_on_machine(&d->queue);
	if (!job || job->state != JOB_STOPPED)
		return;
	const mill_info_t *in = mill_info(s->mill);
	bool alarm = mill_status(s->mill)->state == MILL_ALARM;
	bool lost_now = in->reset_on_open || alarm;
	bool lost = lost_now || job->position_lost;
	char at[64];
	job_resume_point(job, at, sizeof at);
	job->position_lost = lost;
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
		daemon_set_state(d, job, JOB_STOPPED, "%s, and the controller came back without its position (%s); %s%s",
				 why, alarm ? "in alarm: a power loss or reset" : lost_now ? "it rebooted: a power loss or reset"
				 : "it had lost it before pitmilld restarted", todo,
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
