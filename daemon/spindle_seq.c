/*
 * spindle_seq.c — the Modbus VFD ([spindle] driver = modbus) sequenced
 * around the job's stream.
 *
 * With a VFD the program carries no M3/M5 and the session drives the
 * spindle (drivers/spindle.h; its eventfd is one more io source on the
 * loop): a job (new, or a stopped one restarted) starts the spindle at the
 * program's speed and streams nothing until AT_SPEED; a resume from a hold
 * in which the spindle stopped waits for AT_SPEED again before it lets the
 * feed go. Every path by which a job leaves the machine stops the spindle
 * (spindle_off, from run_end). A spindle that cannot be trusted (FAULT,
 * COMM_LOST, BROKEN_BIT, JAM, or AT_SPEED_TIMEOUT) holds the feed first — a
 * bit that stops turning in the plate while the feed goes on breaks — then
 * stops the spindle; the job is held with the reason and the queue pauses.
 *
 * The load monitor is told when a plunge is in progress from the driver's
 * executed-line count: in the GRBL dialect every `G1 Z` line is a plunge
 * (or a peck) and nothing else is, so "the line executing now is a G1 Z" is
 * exact up to the driver's progress resolution. The canned-cycle dialects
 * put the hop and the plunge on one line, which executed-line counts cannot
 * split; there the monitor is never told of a plunge and so never judges.
 */
#include "daemon/session_internal.h"
#include "common/log.h"
#include "common/macro.h"

#include <string.h>

void spindle_off(session_t *s)
{
	s->streaming = false;
	s->spin_wait = SPIN_WAIT_NONE;
	s->cutting = false;
	if (s->spindle)
		spindle_stop(s->spindle);
}

/* The line executing now is the first one not executed yet. */
void spindle_tell_cutting(session_t *s, size_t lines_executed)
{
	bool cutting = s->spindle && lines_executed < s->prog.n_lines &&
		       !strncmp(s->lines[lines_executed], "G1 Z", 4);
	if (cutting != s->cutting) {
		s->cutting = cutting;
		spindle_set_cutting(s->spindle, cutting);
	}
}

int spin_up(session_t *s, enum spin_wait then, char *err, size_t errsz)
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
 * the job is held. */
static void spindle_trouble(session_t *s, const char *reason)
{
	log_warning(0, "spindle: %s", reason);
	if (!s->job || !s->streaming)
		run_end(s, END_STOPPED_FAULT, reason);
	else
		run_hold(s, reason);
}

static void on_spindle_event(void *userdata, const spindle_event_t *ev)
{
	session_t *s = userdata;
	char reason[256];
	snprintf(reason, sizeof reason, "spindle %s: %s", spindle_event_name(ev->kind), ev->text);
	daemon_emit(s->d, "spindle", json_pack("{s:s,s:s,s:o}", "kind", spindle_event_name(ev->kind), "text",
					      ev->text, "spindle", spindle_json(&ev->status)));
	enum spin_wait waited = s->spin_wait;
	switch (ev->kind) {
	case SPINDLE_EVENT_AT_SPEED:
		log_info("spindle: %s", ev->text);
		s->spin_wait = SPIN_WAIT_NONE;
		if (s->job && waited == SPIN_WAIT_START) {
			run_begin_stream(s);
		} else if (s->job && waited == SPIN_WAIT_RESUME) {
			int r = mill_resume(s->mill);
			session_rearm(s);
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
		session_kick(s);
		break;
	case SPINDLE_EVENT_STOPPED:
		log_info("spindle: %s", ev->text);
		break;
	}
	if (s->shutting_down && !session_shutdown_waits(s))
		daemon_exit(s->d);
}

static int on_spindle_io(sd_event_source *src, int fd, uint32_t revents, void *userdata)
{
	session_t *s = userdata;
	spindle_dispatch(s->spindle);
	return 0;
}

int spindle_seq_open(session_t *s)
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

void spindle_seq_close(session_t *s)
{
	s->spindle_io = sd_event_source_disable_unref(s->spindle_io);
	spindle_close(s->spindle);
	s->spindle = NULL;
	s->spindle_link_lost = false;
}

bool session_drives_spindle(daemon_t *d)
{
	session_t *s = d->session;
	return s && s->spindle;
}

json_t *session_spindle_json(daemon_t *d)
{
	session_t *s = d->session;
	if (!s || !s->spindle)
		return json_pack("{s:s,s:s}", "driver", "none", "state", "driven by the G-code (M3/M5)");
	spindle_status_t st = spindle_status(s->spindle);
	json_t *o = spindle_json(&st);
	json_object_set_new(o, "driver", json_string("modbus"));
	json_object_set_new(o, "map", json_string(s->spindle_map));
	return o;
}
