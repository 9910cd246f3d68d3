/*
 * session.c — the machine session (see session.h): the mill driver on the
 * daemon's loop, and what its events mean for the job on the machine.
 *
 * The mill driver is a non-blocking state machine (drivers/mill.h): the
 * session puts its descriptor on the loop as an io source and its next
 * deadline as a timer, calls mill_dispatch() when either fires, and
 * re-arms both after every call into the driver. Driver events become job
 * states, through the files that own each concern (session_internal.h):
 *
 *   PROGRESS      pits whose completing line has executed are journaled
 *                 (journal.c) — executed, never merely accepted
 *   STATE         Hold -> held, Run -> running; "machine" events; Idle
 *                 moves the recovery sequence on (recovery.c)
 *   DONE          completed; the next job may start (autostart, not paused)
 *   CANCELLED     cancelled (or failed, after a rejected line)
 *   ALARM, RESET, STALLED, DISCONNECTED
 *                 stopped, with the reason; the queue pauses; a lost port
 *                 is reopened every few seconds; after an alarm or a stall
 *                 the machine is cancelled (hold, soft reset), so nothing
 *                 more is streamed
 *   COMMAND_DONE  the recovery sequence's next step
 *
 * Every end goes through job_run.c's run_end(). The open port is kept in
 * systemd's fd store (daemon/fdstore.h).
 *
 * Starting a job never happens inside a driver callback: the scheduler's
 * request is deferred to the loop (the `kick` source), so the driver is
 * never re-entered from its own dispatch.
 */
#include "daemon/session_internal.h"
#include "daemon/fdstore.h"
#include "daemon/hooks.h"
#include "common/log.h"
#include "common/macro.h"

#include <limits.h>
#include <poll.h>
#include <string.h>
#include <sys/stat.h>

uint64_t session_now(session_t *s)
{
	uint64_t now;
	sd_event_now(s->d->event, CLOCK_MONOTONIC, &now);
	return now;
}

void session_kick(session_t *s)
{
	sd_event_source_set_enabled(s->kick, SD_EVENT_ONESHOT);
}

/* ---------------------------------------------------------------- driver on the loop */

static int on_io(sd_event_source *src, int fd, uint32_t revents, void *userdata)
{
	session_t *s = userdata;
	if (s->mill)
		mill_dispatch(s->mill, session_now(s));
	session_rearm(s);
	return 0;
}

static int on_timer(sd_event_source *src, uint64_t usec, void *userdata)
{
	return on_io(src, -1, 0, userdata);
}

void session_rearm(session_t *s)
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

/* ---------------------------------------------------------------- scheduling */

bool session_machine_ready(const session_t *s)
{
	return s->enabled && s->mill && s->connected && !s->job && !s->shutting_down &&
	       mill_status(s->mill)->state == MILL_IDLE;
}

bool session_plate_cycle(const session_t *s)
{
	return s->d->cfg.plate_cycle && s->enabled && s->cfg.driver && strcmp(s->cfg.driver, "file") != 0;
}

int session_can_start(daemon_t *d, char *why, size_t whysz)
{
	session_t *s = d->session;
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
	if (d->queue.plate_used_by && session_plate_cycle(s)) {
		snprintf(why, whysz, "job %u finished the plate on the machine: load a fresh plate and confirm with "
			 "`pitmill ready`", d->queue.plate_used_by);
		return -EAGAIN;
	}
	if (!s->mill || !s->connected)
		snprintf(why, whysz, "it starts once the machine is connected");
	else if (s->spindle_link_lost)
		snprintf(why, whysz, "it starts once the spindle drive answers");
	else if (!session_machine_ready(s))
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
	if (run_start(s, job, 0, err, sizeof err) < 0) {
		daemon_pause_queue(d, err);
		daemon_set_state(d, job, JOB_FAILED, "cannot start: %s", err);
	}
	return 0;
}

void session_start_next(daemon_t *d, job_t *job, bool operator)
{
	session_t *s = d->session;
	if (!s || !s->enabled)
		return;
	char why[256];
	/* Everything on_kick asks, the spindle drive's link included: a job
	 * started while the drive does not answer would fail, not wait. */
	if (operator && job && job->state == JOB_PLANNED && session_can_start(d, why, sizeof why) == 0) {
		char err[512];
		if (run_start(s, job, 0, err, sizeof err) < 0)
			daemon_set_state(d, job, JOB_FAILED, "cannot start: %s", err);
		return;
	}
	if (operator && job && job->state == JOB_PLANNED)
		s->operator_job = job->id; /* on_kick starts it once the machine is ready */
	session_kick(s);
}

/* ---------------------------------------------------------------- driver events */

static int on_reconnect(sd_event_source *src, uint64_t usec, void *userdata);

void session_schedule_reconnect(session_t *s)
{
	sd_event_source_set_time(s->reconnect, session_now(s) + SESSION_RECONNECT_USEC);
	sd_event_source_set_enabled(s->reconnect, SD_EVENT_ONESHOT);
}

/* GRBL's words for an alarm without the "ALARM:N: " the driver puts first:
 * the job's reason says "alarm N: ..." once. */
static const char *alarm_words(const char *text)
{
	const char *colon = !strncmp(text, "ALARM:", 6) ? strstr(text + 6, ": ") : NULL;
	return colon ? colon + 2 : text;
}

static void emit_machine(session_t *s)
{
	daemon_emit(s->d, "machine", json_pack("{s:o}", "machine", session_status_json(s->d)));
}

static void on_state(session_t *s, const mill_event_t *ev)
{
	daemon_t *d = s->d;
	emit_machine(s);
	if (s->shutting_down && s->job && ev->status.state == MILL_HOLD && ev->status.hold_complete) {
		run_finish_shutdown(s);
		return;
	}
	if (s->job && s->job->state == JOB_RUNNING && ev->status.state == MILL_HOLD)
		daemon_set_state(d, s->job, JOB_HELD, "feed hold");
	else if (s->job && s->job->state == JOB_HELD && ev->status.state == MILL_RUN) {
		s->job->run_started_usec = session_now(s);
		s->job->run_started_pits = s->job->pits_done;
		daemon_set_state(d, s->job, JOB_RUNNING, NULL);
	}
	machine_control_state(s, ev->status.state);
	if (ev->status.state == MILL_IDLE) {
		recovery_idle(s);
		session_kick(s);
	}
}

static void on_mill_event(void *userdata, const mill_event_t *ev)
{
	session_t *s = userdata;
	daemon_t *d = s->d;
	const char *text = ev->text ? ev->text : "";
	switch (ev->kind) {
	case MILL_EVENT_CONNECTED:
		s->connected = true;
		log_notice("machine: connected (%s)%s", mill_info(s->mill)->firmware,
			   mill_info(s->mill)->reset_on_open ? "; it booted as the port opened" : "");
		emit_machine(s);
		recovery_controller_came_back(s);
		session_kick(s);
		break;
	case MILL_EVENT_STATE:
		on_state(s, ev);
		break;
	case MILL_EVENT_COMMAND_DONE:
		if (s->shutdown_spindle && ev->request == MILL_REQUEST_SPINDLE_STOP)
			run_shutdown_spindle_stopped(s, ev);
		else if (s->rec_job)
			recovery_command_done(s, ev);
		else
			machine_control_command_done(s, ev);
		break;
	case MILL_EVENT_PROBE:
		machine_control_probe_done(s, ev);
		break;
	case MILL_EVENT_PROGRESS:
		if (s->job)
			run_progress(s, ev->lines_executed);
		break;
	case MILL_EVENT_DONE:
		if (s->job) {
			run_progress(s, SIZE_MAX);
			run_end(s, END_COMPLETED, NULL);
		}
		break;
	case MILL_EVENT_CANCELLED:
		if (s->job && s->fail_reason[0]) {
			char reason[sizeof s->fail_reason];
			snprintf(reason, sizeof reason, "%s", s->fail_reason);
			run_end(s, END_FAILED, reason);
		} else if (s->job)
			run_end(s, END_CANCELLED, "cancelled on the machine");
		if (s->shutdown_spindle) {
			s->shutdown_spindle = false;
			log_notice("machine: %s", text);
		}
		break;
	case MILL_EVENT_LINE_ERROR:
		log_warning(0, "machine: line %zu rejected: error:%d %s", ev->line + 1, ev->code, text);
		if (s->job && !s->cancelling) {
			snprintf(s->fail_reason, sizeof s->fail_reason, "the controller rejected line %zu: error:%d %s",
				 ev->line + 1, ev->code, text);
			s->cancelling = true;
			mill_cancel(s->mill);
		}
		break;
	case MILL_EVENT_ALARM:
		log_warning(0, "machine: ALARM:%d: %s", ev->code, alarm_words(text));
		daemon_emit(d, "alarm", json_pack("{s:o,s:i,s:s}", "job", s->job ? json_integer(s->job->id) : json_null(),
						  "code", ev->code, "text", alarm_words(text)));
		hooks_run(d->event, &d->cfg.hooks, HOOK_ALARM, s->job ? s->job->id : 0,
			  s->job ? "stopped" : "alarm", text);
		run_stop(s, END_STOPPED_FAULT, "alarm %d: %s", ev->code, alarm_words(text));
		machine_control_abort(s, text);
		/* GRBL takes nothing after a limit alarm until a soft reset; the
		 * reset moves nothing, and leaves the machine locked for `resume`. */
		mill_cancel(s->mill);
		break;
	case MILL_EVENT_RESET:
		/* GRBL starts its machine position from zero after a reboot, and
		 * a reset while moving loses it: either way, home or confirm. */
		if (s->job || s->rec_job)
			(s->job ? s->job : s->rec_job)->position_lost = true;
		run_stop(s, END_STOPPED_FAULT, "the controller reset unexpectedly: %s", text);
		machine_control_abort(s, "the controller reset");
		break;
	case MILL_EVENT_STALLED:
		/* The driver would go on streaming once the controller answers
		 * again: hold, then reset, so a stopped job cuts nothing more. */
		mill_cancel(s->mill);
		run_stop(s, END_STOPPED_FAULT, "the controller stopped answering: %s", text);
		machine_control_abort(s, text);
		break;
	case MILL_EVENT_DISCONNECTED:
		s->connected = false;
		fdstore_forget_serial();
		log_warning(0, "machine: disconnected: %s", text);
		hooks_run(d->event, &d->cfg.hooks, HOOK_DISCONNECTED, s->job ? s->job->id : 0,
			  s->job ? "stopped" : "offline", ev->text);
		run_stop(s, END_STOPPED_DISCONNECT, "the machine was disconnected: %s", text);
		machine_control_abort(s, "the machine was disconnected");
		emit_machine(s);
		session_schedule_reconnect(s);
		break;
	case MILL_EVENT_CHECK_DONE:
		log_info("machine: check-mode run found %d errors", ev->code);
		break;
	case MILL_EVENT_MESSAGE:
		log_info("machine: %s", text);
		break;
	}
	if (s->shutting_down && !session_shutdown_waits(s))
		daemon_exit(d);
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

static int open_mill(session_t *s)
{
	if (usb_resolve_device(s) < 0) {
		session_schedule_reconnect(s);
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
		session_schedule_reconnect(s);
		return r;
	}
	session_rearm(s);
	return 0;
}

static int on_reconnect(sd_event_source *src, uint64_t usec, void *userdata)
{
	session_t *s = userdata;
	if (s->mill) {
		mill_close(s->mill);
		s->mill = NULL;
		session_rearm(s);
	}
	open_mill(s);
	return 0;
}

int session_new(daemon_t *d, session_t **ret)
{
	session_t *s = calloc(1, sizeof *s);
	if (!s)
		return -ENOMEM;
	s->d = d;
	s->io_fd = -1;
	s->journal.fd = -1;
	char err[512];
	machine_policy_t pol;
	int r = machine_config(&d->cfg, &s->cfg, &s->enabled, &pol, err, sizeof err);
	if (r < 0) {
		free(s);
		return log_error(r, "%s: %s", d->config_path, err);
	}
	s->auto_resume = pol.auto_resume;
	s->homing_timeout_usec = pol.homing_timeout_usec;
	s->probe = pol.probe;
	s->jog_feed = pol.jog_feed;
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
	r = spindle_seq_open(s);
	if (r < 0)
		return r;
	if (s->enabled) {
		usb_hotplug_open(s);
		open_mill(s);
	} else
		log_info("machine: none configured ([machine] driver); jobs are planned and wait");
	return 0;
}

void session_free(session_t *s)
{
	if (!s)
		return;
	run_release_program(s);
	json_decref(s->op.id);
	sd_event_source_disable_unref(s->op.settle);
	if (s->mill)
		mill_close(s->mill);
	spindle_seq_close(s);
	usb_hotplug_close(s);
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
	session_t *s = d->session;
	mill_config_t mc;
	bool enabled;
	machine_policy_t pol;
	char err[512];
	if (machine_config(&d->cfg, &mc, &enabled, &pol, err, sizeof err) < 0) {
		log_error(-EINVAL, "reload: %s; the machine keeps its settings", err);
		return;
	}
	s->auto_resume = pol.auto_resume;
	s->homing_timeout_usec = pol.homing_timeout_usec;
	s->probe = pol.probe;
	s->jog_feed = pol.jog_feed;
	/* The port and the drive are not swapped under a job: on_kick applies
	 * the new settings once it has left the machine. */
	if (s->job || s->rec_job) {
		log_warning(0, "reload: [machine] and [spindle] apply once job %u leaves the machine",
			    (s->job ? s->job : s->rec_job)->id);
		s->reconfigure_pending = true;
		return;
	}
	s->reconfigure_pending = false;
	spindle_seq_close(s);
	/* A drive configured but not driven must not let a job plunge with a
	 * program that leaves the spindle to M3: no job starts until a reload
	 * opens it. */
	if (spindle_seq_open(s) < 0) {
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
		session_rearm(s);
	}
	usb_hotplug_close(s);
	if (enabled) {
		usb_hotplug_open(s);
		open_mill(s);
	}
}

/* ---------------------------------------------------------------- operator commands */

int session_need_machine(session_t *s, char *err, size_t errsz)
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

/* What the operator may do next, in the order it matters. */
void session_next_step(daemon_t *d, char *buf, size_t bufsz)
{
	session_t *s = d->session;
	const job_t *on = queue_on_machine(&d->queue);
	const job_t *planned = queue_first_in(&d->queue, JOB_PLANNED);
	if (!s || !s->enabled)
		snprintf(buf, bufsz, "no machine is configured: set [machine] driver and device in %s", d->config_path);
	else if (!s->mill || !s->connected)
		snprintf(buf, bufsz, "connect the controller (pitmilld looks for it every %llu s)",
			 (unsigned long long)(SESSION_RECONNECT_USEC / 1000000));
	else if (on && on->state == JOB_STOPPED)
		snprintf(buf, bufsz, "`pitmill resume %u` continues job %u (see its reason), `pitmill cancel %u` ends it",
			 on->id, on->id, on->id);
	else if (on && on->state == JOB_HELD)
		snprintf(buf, bufsz, "`pitmill resume` continues job %u, `pitmill cancel %u` ends it", on->id, on->id);
	else if (on)
		snprintf(buf, bufsz, "job %u is cutting: `pitmill hold` pauses it, `pitmill cancel %u` ends it", on->id,
			 on->id);
	else if (mill_status(s->mill)->state == MILL_ALARM)
		snprintf(buf, bufsz, "clear the alarm: `pitmill machine home`, or `pitmill machine unlock` if the machine "
			 "was not moved");
	else if (d->queue.plate_used_by && session_plate_cycle(s))
		snprintf(buf, bufsz, "load a fresh plate and confirm with `pitmill ready` (job %u finished the last one)",
			 d->queue.plate_used_by);
	else if (d->queue.paused)
		snprintf(buf, bufsz, "`pitmill resume` releases the paused queue (%s)", d->queue.pause_reason);
	else if (planned && !d->cfg.autostart)
		snprintf(buf, bufsz, "`pitmill resume %u` starts job %u (autostart is off)", planned->id, planned->id);
	else if (planned)
		snprintf(buf, bufsz, "job %u starts once the machine is idle", planned->id);
	else
		snprintf(buf, bufsz, "`pitmill submit IMAGE` queues a job; `pitmill machine home|zero|goto|spindle` sets "
			 "the machine up");
}

json_t *session_status_json(daemon_t *d)
{
	session_t *s = d->session;
	if (!s || !s->enabled)
		return json_pack("{s:s,s:s,s:b}", "state", "offline", "driver", "none", "connected", 0);
	const char *device = s->cfg.device ? s->cfg.device : s->cfg.device_buf;
	if (!s->mill)
		return json_pack("{s:s,s:s,s:s,s:b}", "state", "offline", "driver", s->cfg.driver ? s->cfg.driver : "",
				 "device", device, "connected", 0);
	const mill_status_t *st = mill_status(s->mill);
	return json_pack("{s:s,s:s,s:s,s:b,s:b,s:[f,f,f],s:[f,f,f],s:f,s:f,s:i,s:s,s:b,s:s?}", "state",
			 mill_state_name(st->state), "driver", s->cfg.driver ? s->cfg.driver : "", "device", device,
			 "connected", s->connected, "hold_complete", st->hold_complete, "wpos", st->wpos[0], st->wpos[1],
			 st->wpos[2], "mpos", st->mpos[0], st->mpos[1], st->mpos[2], "feed", st->feed, "spindle",
			 st->spindle, "alarm", st->alarm, "firmware", mill_info(s->mill)->firmware, "homing",
			 mill_info(s->mill)->homing_enabled, "request",
			 machine_control_busy(s) ? machine_action_name(s->op.action) : NULL);
}
