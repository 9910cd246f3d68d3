/*
 * daemon.c — the daemon's core: start-up, the scheduler, job state changes,
 * progress pacing, status, reload and the cleanup of finished jobs.
 *
 * The scheduler is deliberately small. Planning and cutting are independent
 * lanes: one job plans in the worker while another cuts, so the machine
 * never waits for planning it could have done earlier. The planning lane
 * takes the first queued job in queue order; the machine lane belongs to
 * the session (session.c), which takes the first planned job when the
 * machine is free, autostart is on and the queue is not paused.
 */
#include "daemon/daemon.h"
#include "daemon/plan_job.h"
#include "daemon/server.h"
#include "daemon/session.h"
#include "daemon/spool.h"
#include "common/log.h"
#include "common/macro.h"

#include <stdarg.h>
#include <string.h>
#include <systemd/sd-daemon.h>
#include <time.h>

#define PROGRESS_INTERVAL_USEC 500000 /* events at <= 2 Hz */

static uint64_t realtime_usec(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_REALTIME, &ts);
	return (uint64_t)ts.tv_sec * 1000000 + (uint64_t)ts.tv_nsec / 1000;
}

void daemon_emit(daemon_t *d, const char *event, json_t *fields)
{
	_cleanup_free_ char *line = proto_encode_event(event, fields);
	if (line && d->server)
		server_broadcast(d->server, line);
}

void daemon_save_queue(daemon_t *d)
{
	int r = queue_save(&d->queue, d->cfg.spool_dir);
	if (r < 0)
		log_error(r, "cannot save the queue order: %s", strerror(-r));
}

void daemon_pause_queue(daemon_t *d, const char *reason)
{
	if (!d->queue.paused)
		log_notice("queue: paused: %s", reason);
	d->queue.paused = true;
	snprintf(d->queue.pause_reason, sizeof d->queue.pause_reason, "%s", reason);
	daemon_save_queue(d);
	daemon_emit(d, "queue", json_pack("{s:b,s:s}", "paused", 1, "reason", reason));
}

/* The job's time on the machine, kept in the spool: when it first ran,
 * and how long it has run (a run segment ends when it leaves running). */
static void account_run_time(daemon_t *d, job_t *job, job_state_t was, job_state_t state)
{
	if (state == JOB_RUNNING && !job->started_usec)
		job->started_usec = realtime_usec();
	if (was == JOB_RUNNING && state != JOB_RUNNING && job->run_started_usec) {
		uint64_t now;
		sd_event_now(d->event, CLOCK_MONOTONIC, &now);
		job->run_seconds += (double)(now - MIN(now, job->run_started_usec)) / 1e6;
		job->run_started_usec = 0;
	}
}

void daemon_set_state(daemon_t *d, job_t *job, job_state_t state, const char *reason_fmt, ...)
{
	job_state_t was = job->state;
	account_run_time(d, job, was, state);
	job->state = state;
	job->reason[0] = 0;
	if (reason_fmt) {
		va_list ap;
		va_start(ap, reason_fmt);
		vsnprintf(job->reason, sizeof job->reason, reason_fmt, ap);
		va_end(ap);
	}
	job->updated_usec = realtime_usec();
	if (job_state_finished(state))
		job->finished_usec = job->updated_usec;
	int r = spool_save_state(d->cfg.spool_dir, job);
	if (r < 0)
		log_error(r, "job %u: cannot save its state: %s", job->id, strerror(-r));
	log_notice("job %u: %s -> %s%s%s", job->id, job_state_name(was), job_state_name(state),
		   job->reason[0] ? ": " : "", job->reason);
	daemon_emit(d, "job", json_pack("{s:o,s:s,s:o}", "job", job_to_json(job), "from", job_state_name(was),
					"progress", daemon_job_progress(d, job)));
	if (state != was)  /* a new reason alone (stopped -> stopped) is no new event */
		hooks_job_changed(d->event, &d->cfg.hooks, job);
	daemon_notify_status(d);
	daemon_schedule(d);
}

/* ---------------------------------------------------------------- planning lane */

static void on_plan_progress(void *userdata, const char *stage, double fraction)
{
	daemon_t *d = userdata;
	job_t *job = d->planning_job;
	if (!job)
		return;
	snprintf(job->plan_stage, sizeof job->plan_stage, "%s", stage);
	job->plan_fraction = fraction;
	daemon_progress_changed(d);
}

static void on_plan_done(void *userdata, int status, const char *reason)
{
	daemon_t *d = userdata;
	job_t *job = d->planning_job;
	worker_free(d->worker);
	d->worker = NULL;
	d->planning_job = NULL;
	if (!job)
		return;
	if (status == -ECANCELED) {
		if (!d->stopping)
			daemon_set_state(d, job, JOB_CANCELLED, "cancelled while planning");
		return;
	}
	if (status < 0) {
		daemon_set_state(d, job, JOB_FAILED, "planning failed: %s", reason);
		return;
	}
	char err[512];
	if (plan_job_collect(d, job, err, sizeof err) < 0) {
		daemon_set_state(d, job, JOB_FAILED, "planning produced no usable result: %s", err);
		return;
	}
	if (d->cfg.approval_required && !job->approved)
		daemon_set_state(d, job, JOB_AWAITING_APPROVAL, NULL);
	else
		daemon_set_state(d, job, JOB_PLANNED, NULL);
}

static void start_planning(daemon_t *d)
{
	if (d->worker || d->stopping)
		return;
	job_t *job = queue_first_in(&d->queue, JOB_QUEUED);
	if (!job)
		return;
	worker_limits_t limits = { .address_space = d->cfg.planner_address_space,
				   .cpu_seconds = d->cfg.planner_cpu_seconds,
				   .timeout_usec = d->cfg.planner_timeout_usec };
	/* large (its paths and arguments): static, as only one job plans at a time */
	static plan_job_ctx_t ctx;
	char err[512];
	int r = plan_job_prepare(d, job, &ctx, err, sizeof err);
	if (r < 0) {
		daemon_set_state(d, job, JOB_FAILED, "cannot start planning: %s", err);
		return;
	}
	r = worker_start(d->event, &limits, plan_job_run, &ctx, on_plan_progress, on_plan_done, d, &d->worker);
	if (r < 0) {
		daemon_set_state(d, job, JOB_FAILED, "cannot start planning: %s", strerror(-r));
		return;
	}
	d->planning_job = job;
	job->plan_stage[0] = 0;
	job->plan_fraction = 0;
	daemon_set_state(d, job, JOB_PLANNING, NULL);
}

/* Every state change schedules, and scheduling changes states: a call made
 * while the scheduler runs only asks it to go round once more. Without
 * that, a run of jobs that each fail to start would recurse once per job,
 * and a few thousand of them would overflow the stack. */
void daemon_schedule(daemon_t *d)
{
	if (d->stopping)
		return;
	if (d->scheduling) {
		d->schedule_again = true;
		return;
	}
	d->scheduling = true;
	do {
		d->schedule_again = false;
		start_planning(d);
		session_start_next(d, NULL, false);
	} while (d->schedule_again && !d->stopping);
	d->scheduling = false;
}

int daemon_cancel_job(daemon_t *d, job_t *job, char *err, size_t errsz)
{
	switch (job->state) {
	case JOB_PLANNING:
		worker_cancel(d->worker); /* cancelled once the worker is reaped */
		return 0;
	case JOB_RUNNING:
	case JOB_HELD:
		return session_cancel(d, err, errsz);
	case JOB_STOPPED:
	case JOB_QUEUED:
	case JOB_PLANNED:
	case JOB_AWAITING_APPROVAL:
		daemon_set_state(d, job, JOB_CANCELLED, NULL);
		return 0;
	default:
		snprintf(err, errsz, "job %u is already %s", job->id, job_state_name(job->state));
		return -EINVAL;
	}
}

/* ---------------------------------------------------------------- progress */

json_t *daemon_job_progress(daemon_t *d, const job_t *job)
{
	if (job->state == JOB_PLANNING)
		return json_pack("{s:s,s:f}", "stage", job->plan_stage[0] ? job->plan_stage : "starting", "fraction",
				 job->plan_fraction);
	json_t *o = json_pack("{s:I,s:I}", "pits_done", (json_int_t)job->pits_done, "pits_total",
			      (json_int_t)job->pits_total);
	size_t left = job->pits_total - MIN(job->pits_done, job->pits_total);
	if (job->state == JOB_RUNNING && job->run_started_usec) {
		uint64_t now;
		sd_event_now(d->event, CLOCK_MONOTONIC, &now);
		double secs = (double)(now - job->run_started_usec) / 1e6;
		size_t done = job->pits_done - MIN(job->pits_done, job->run_started_pits);
		if (secs > 0.5 && done > 0) {
			double rate = (double)done / secs;
			json_object_set_new(o, "pits_per_second", json_real(rate));
			json_object_set_new(o, "eta_seconds", json_real((double)left / rate));
		} else if (job->estimate_seconds > 0 && job->pits_total > 0)
			/* No rate measured yet: the plan's estimate for the pits left. */
			json_object_set_new(o, "eta_seconds",
					    json_real(job->estimate_seconds * (double)left / (double)job->pits_total));
	}
	return o;
}

static void emit_progress(daemon_t *d)
{
	d->progress_dirty = false;
	sd_event_now(d->event, CLOCK_MONOTONIC, &d->progress_last_usec);
	job_t *jobs[2] = { d->planning_job, queue_on_machine(&d->queue) };
	for (size_t i = 0; i < ARRAY_SIZE(jobs); i++)
		if (jobs[i])
			daemon_emit(d, "progress", json_pack("{s:i,s:s,s:o}", "job", (json_int_t)jobs[i]->id, "state",
							     job_state_name(jobs[i]->state), "progress",
							     daemon_job_progress(d, jobs[i])));
}

static int on_progress_timer(sd_event_source *s, uint64_t usec, void *userdata)
{
	daemon_t *d = userdata;
	if (d->progress_dirty)
		emit_progress(d);
	return 0;
}

void daemon_progress_changed(daemon_t *d)
{
	uint64_t now;
	sd_event_now(d->event, CLOCK_MONOTONIC, &now);
	if (now >= d->progress_last_usec + PROGRESS_INTERVAL_USEC) {
		emit_progress(d);
		return;
	}
	if (d->progress_dirty)
		return; /* the timer is armed already */
	d->progress_dirty = true;
	sd_event_source_set_time(d->progress_timer, d->progress_last_usec + PROGRESS_INTERVAL_USEC);
	sd_event_source_set_enabled(d->progress_timer, SD_EVENT_ONESHOT);
}

/* ---------------------------------------------------------------- status */

json_t *daemon_status(daemon_t *d)
{
	job_t *current = queue_on_machine(&d->queue);
	size_t waiting = 0;
	for (size_t i = 0; i < d->queue.n; i++)
		waiting += d->queue.jobs[i]->state == JOB_QUEUED || d->queue.jobs[i]->state == JOB_PLANNED ||
			   d->queue.jobs[i]->state == JOB_AWAITING_APPROVAL;
	char next[512];
	session_next_step(d, next, sizeof next);
	json_t *o = json_pack("{s:o,s:{s:b,s:s,s:I,s:b,s:b,s:b,s:I},s:s}", "machine", session_status_json(d), "queue",
			      "paused", d->queue.paused, "reason", d->queue.pause_reason, "waiting", (json_int_t)waiting,
			      "autostart", d->cfg.autostart, "approval_required", d->cfg.approval_required, "plate_cycle",
			      d->cfg.plate_cycle, "plate_used_by", (json_int_t)d->queue.plate_used_by, "next", next);
	if (!o)
		return NULL;
	json_object_set_new(o, "spindle", session_spindle_json(d));
	if (current) {
		json_t *cur = json_pack("{s:i,s:s,s:s,s:s,s:o}", "id", (json_int_t)current->id, "name", current->name,
					"state", job_state_name(current->state), "reason", current->reason,
					"progress", daemon_job_progress(d, current));
		json_object_set_new(o, "job", cur);
	} else {
		json_object_set_new(o, "job", json_null());
	}
	json_object_set_new(o, "planning", d->planning_job ? json_integer(d->planning_job->id) : json_null());
	json_object_set_new(o, "clients", json_integer((json_int_t)server_count_clients(d->server)));
	return o;
}

void daemon_notify_status(daemon_t *d)
{
	job_t *current = queue_on_machine(&d->queue);
	char status[256];
	if (current)
		snprintf(status, sizeof status, "STATUS=job %u %s: %zu/%zu pits%s", current->id,
			 job_state_name(current->state), current->pits_done, current->pits_total,
			 d->planning_job ? "; planning another" : "");
	else if (d->planning_job)
		snprintf(status, sizeof status, "STATUS=planning job %u", d->planning_job->id);
	else
		snprintf(status, sizeof status, "STATUS=idle, %zu jobs waiting%s", queue_count_unfinished(&d->queue),
			 d->queue.paused ? ", queue paused" : "");
	sd_notify(0, status);
}

/* ---------------------------------------------------------------- housekeeping */

static int on_cleanup(sd_event_source *s, uint64_t usec, void *userdata)
{
	daemon_t *d = userdata;
	uint64_t now = realtime_usec();
	bool changed = false;
	for (size_t i = 0; i < d->queue.n;) {
		job_t *job = d->queue.jobs[i];
		if (job_state_finished(job->state) && job->finished_usec + d->cfg.keep_finished_usec <= now) {
			log_info("job %u: removed, finished longer than keep_finished ago", job->id);
			spool_remove_job(d->cfg.spool_dir, job->id);
			queue_remove(&d->queue, job);
			free(job);
			changed = true;
			continue;
		}
		i++;
	}
	if (changed)
		daemon_save_queue(d);
	uint64_t mono;
	sd_event_now(d->event, CLOCK_MONOTONIC, &mono);
	sd_event_source_set_time(s, mono + 60 * 1000000ull);
	return 0;
}

static int check_machine_config(const daemon_config_t *cfg, const char *path, char *err, size_t errsz)
{
	char why[768];
	int r = session_check_config(cfg, why, sizeof why);
	if (r < 0)
		snprintf(err, errsz, "%s: %s", path, why);
	return r;
}

int daemon_reload(daemon_t *d)
{
	daemon_config_t fresh;
	config_init(&fresh);
	char err[1024];
	int r = config_load(&fresh, d->config_path, false, err, sizeof err);
	if (r >= 0)
		r = check_machine_config(&fresh, d->config_path, err, sizeof err);
	if (r < 0) {
		log_error(r, "reload: %s; keeping the running configuration", err);
		config_free(&fresh);
		return r;
	}
	if (strcmp(fresh.socket_path, d->cfg.socket_path) || strcmp(fresh.spool_dir, d->cfg.spool_dir))
		log_warning(0, "reload: [daemon] socket and spool take effect only after a restart");
	/* The socket and spool in use stay what they are. */
	char *socket_path = d->cfg.socket_path, *spool_dir = d->cfg.spool_dir;
	d->cfg.socket_path = d->cfg.spool_dir = NULL;
	config_free(&d->cfg);
	free(fresh.socket_path);
	free(fresh.spool_dir);
	fresh.socket_path = socket_path;
	fresh.spool_dir = spool_dir;
	d->cfg = fresh;
	server_reconfigure(d->server);
	session_reconfigure(d);
	log_notice("configuration reloaded from %s", d->config_path);
	daemon_schedule(d);
	return 0;
}

static int on_sighup(sd_event_source *s, const struct signalfd_siginfo *si, void *userdata)
{
	daemon_t *d = userdata;
	sd_notify(0, "RELOADING=1");
	daemon_reload(d);
	sd_notify(0, "READY=1");
	daemon_notify_status(d);
	return 0;
}

/* SIGTERM/SIGINT: a planning job goes back to queued (planned again on the
 * next start); a job on the machine is brought to a safe hold and kept
 * stopped. The loop exits once that is done. */
static int on_sigterm(sd_event_source *s, const struct signalfd_siginfo *si, void *userdata)
{
	daemon_t *d = userdata;
	if (d->stopping)
		return 0;
	d->stopping = true;
	log_notice("stopping (signal %u)", si->ssi_signo);
	sd_notify(0, "STOPPING=1\nSTATUS=stopping");
	if (d->planning_job) {
		job_t *job = d->planning_job;
		worker_free(d->worker);
		d->worker = NULL;
		d->planning_job = NULL;
		job->state = JOB_QUEUED;
		spool_save_state(d->cfg.spool_dir, job);
	}
	daemon_save_queue(d);
	if (session_shutdown(d))
		daemon_exit(d);
	return 0;
}

/* A job that was running when pitmilld died: nobody has heard of it yet. */
static void came_back_stopped(void *userdata, job_t *job)
{
	daemon_t *d = userdata;
	hooks_job_changed(d->event, &d->cfg.hooks, job);
}

static int on_exit_poll(sd_event_source *src, uint64_t usec, void *userdata)
{
	daemon_t *d = userdata;
	if (hooks_running())
		return sd_event_source_set_time_relative(src, 50000);
	return sd_event_exit(d->event, 0);
}

void daemon_exit(daemon_t *d)
{
	if (!hooks_running()) {
		sd_event_exit(d->event, 0);
		return;
	}
	/* A hook that reports the stop (each is killed at its timeout) runs
	 * to its end: under systemd, exiting would kill it with the unit. */
	log_info("waiting for %u hook%s before exiting", hooks_running(), hooks_running() == 1 ? "" : "s");
	if (!d->exit_poll && sd_event_add_time_relative(d->event, &d->exit_poll, CLOCK_MONOTONIC, 50000, 0,
							on_exit_poll, d) >= 0)
		sd_event_source_set_enabled(d->exit_poll, SD_EVENT_ON);
	else if (!d->exit_poll)
		sd_event_exit(d->event, 0);
}

void daemon_unpause_queue(daemon_t *d, const char *why)
{
	if (!d->queue.paused)
		return;
	log_notice("queue: resumed (%s)", why);
	d->queue.paused = false;
	d->queue.pause_reason[0] = 0;
	daemon_save_queue(d);
	daemon_emit(d, "queue", json_pack("{s:b}", "paused", 0));
}

int daemon_init(daemon_t *d, const char *config_path, bool config_must_exist)
{
	*d = (daemon_t){ .spool_lock_fd = -1 };
	/* The descriptors systemd passed are taken before anything here opens
	 * one: a launcher that announces a descriptor it did not pass is then
	 * refused, instead of our taking (and closing) one of our own that got
	 * its number. */
	int r = fdstore_collect(&d->listen);
	if (r < 0)
		return r;
	config_init(&d->cfg);
	d->config_path = strdup(config_path);
	if (!d->config_path)
		return -ENOMEM;
	char err[1024];
	r = config_load(&d->cfg, config_path, config_must_exist, err, sizeof err);
	if (r >= 0)
		r = check_machine_config(&d->cfg, config_path, err, sizeof err);
	if (r < 0)
		return log_error(r, "%s", err);
	r = spool_prepare(d->cfg.spool_dir, err, sizeof err);
	if (r >= 0)
		r = spool_lock(d->cfg.spool_dir, &d->spool_lock_fd, err, sizeof err);
	if (r < 0)
		return log_error(r, "%s", err);

	/* SIGCHLD for the worker's child source; the others for signal sources. */
	sigset_t mask;
	sigemptyset(&mask);
	sigaddset(&mask, SIGCHLD);
	sigaddset(&mask, SIGTERM);
	sigaddset(&mask, SIGINT);
	sigaddset(&mask, SIGHUP);
	sigprocmask(SIG_BLOCK, &mask, NULL);
	signal(SIGPIPE, SIG_IGN);
	signal(SIGXFSZ, SIG_IGN); /* a file size limit is EFBIG from write(), reported, not a kill */

	r = sd_event_default(&d->event);
	if (r < 0)
		return log_error(r, "sd_event_default: %s", strerror(-r));
	/* After the signals are blocked: the writer thread inherits the mask. */
	r = durable_new(d->event, &d->durable);
	if (r < 0)
		return log_error(r, "cannot start the spool's writer thread: %s", strerror(-r));
	spool_set_writer(d->durable);
	r = sd_event_add_signal(d->event, NULL, SIGTERM, on_sigterm, d);
	if (r >= 0)
		r = sd_event_add_signal(d->event, NULL, SIGINT, on_sigterm, d);
	if (r >= 0)
		r = sd_event_add_signal(d->event, NULL, SIGHUP, on_sighup, d);
	if (r >= 0)
		r = sd_event_add_time(d->event, &d->progress_timer, CLOCK_MONOTONIC, 0, 0, on_progress_timer, d);
	if (r >= 0)
		r = sd_event_source_set_enabled(d->progress_timer, SD_EVENT_OFF);
	if (r >= 0)
		r = sd_event_add_time_relative(d->event, &d->cleanup_timer, CLOCK_MONOTONIC, 1000000, 0, on_cleanup, d);
	if (r >= 0)
		r = sd_event_source_set_enabled(d->cleanup_timer, SD_EVENT_ON);
	/* With WatchdogSec= set, sd-event sends WATCHDOG=1 from the loop itself,
	 * so a wedged loop is exactly what stops the pings. */
	if (r >= 0)
		r = sd_event_set_watchdog(d->event, true);
	if (r < 0)
		return log_error(r, "cannot set up the event loop: %s", strerror(-r));
	/* After the loop exists: a job found stopped runs the stopped hook. */
	r = queue_restore(&d->queue, d->cfg.spool_dir, came_back_stopped, d);
	if (r < 0)
		return log_error(r, "cannot load the spool %s: %s", d->cfg.spool_dir, strerror(-r));
	log_info("spool %s: %zu jobs, %zu unfinished%s", d->cfg.spool_dir, d->queue.n,
		 queue_count_unfinished(&d->queue), d->queue.paused ? ", queue paused" : "");
	r = server_new(d, &d->server);
	if (r < 0)
		return r;
	r = session_new(d, &d->session);
	if (r < 0)
		return r;
	return 0;
}

int daemon_run(daemon_t *d)
{
	sd_notify(0, "READY=1");
	daemon_notify_status(d);
	log_notice("pitmilld ready");
	daemon_schedule(d);
	int r = sd_event_loop(d->event);
	if (r < 0)
		return log_error(r, "event loop failed: %s", strerror(-r));
	return 0;
}

void daemon_done(daemon_t *d)
{
	worker_free(d->worker);
	/* The journal's syncs report into the session: all in before it goes. */
	if (d->durable)
		durable_sync(d->durable);
	session_free(d->session);
	d->session = NULL;  /* the clients freed next ask it to forget them */
	/* Every state on disk, and every reply that waited for it sent, before
	 * the clients go. */
	if (d->durable)
		durable_sync(d->durable);
	server_free(d->server);
	spool_set_writer(NULL);
	durable_free(d->durable);
	sd_event_source_disable_unref(d->progress_timer);
	sd_event_source_disable_unref(d->cleanup_timer);
	sd_event_source_disable_unref(d->exit_poll);
	sd_event_unref(d->event);
	queue_free(&d->queue);
	config_free(&d->cfg);
	free(d->config_path);
	if (d->spool_lock_fd >= 0)
		close(d->spool_lock_fd);
}
