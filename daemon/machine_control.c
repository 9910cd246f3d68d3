/*
 * machine_control.c — what an operator does at the mill between jobs,
 * through pitmilld: it owns the controller's port exclusively, so no other
 * sender can.
 *
 * An operation (session.h, machine_request_t) is one or a few requests to
 * the driver — $X, $H, a jog, a G0 move, the work zero, the touch-off,
 * M3 or the spindle stop (drivers/mill.h) — answered once the controller
 * has confirmed the last (MILL_EVENT_COMMAND_DONE, MILL_EVENT_PROBE). A move ends with G4 P0, which GRBL answers
 * only once the motion before it has finished, so "done" means the machine
 * is there. The answer carries the machine's status, and a status report
 * read before the `ok` would show where the machine was: the answer waits
 * for two of the driver's status polls after it, so the position, state
 * and spindle it shows are the controller's after the request (and the next
 * request is checked against them). An error, an alarm, a lost port answers it with the
 * controller's reason. One operation at a time; none while a job runs or
 * is being brought back (a stopped job may wait, and the recovery sequence
 * restores its work offset).
 *
 * A move in XY from below the safe height first rises to it: the tool
 * never crosses the plate below the clearance plane. A jog is bounded by
 * the machine's envelope (the driver clips it to GRBL's travel); a
 * continuous jog is a jog over the profile's whole travel that ends with a
 * jog cancel (0x85) when its client sends jog_stop or goes away. Setting
 * work zero re-reads the offsets ($#), so the work offset a job records
 * when it starts is the one the operator set.
 *
 * The Z touch-off probes down onto a touch plate of [machine]
 * probe_thickness (G38.2 within probe_travel at probe_feed, then up by
 * probe_retract), and sets Z's work zero so that the contact point reads
 * the plate's thickness: Z 0 is then the surface the touch plate lay on.
 * The position after the retract is read from a fresh status report, not
 * assumed, so a retract the driver clipped cannot shift the zero.
 */
#include "daemon/session_internal.h"
#include "daemon/program.h"
#include "common/log.h"
#include "common/macro.h"

#include <string.h>

#define MAX_LINES 6

static const char *const action_names[_MACHINE_ACTION_MAX] = {
	[MACHINE_UNLOCK] = "unlock", [MACHINE_HOME] = "home",	[MACHINE_JOG] = "jog",
	[MACHINE_JOG_STOP] = "jog_stop", [MACHINE_GOTO] = "goto", [MACHINE_ZERO] = "zero",
	[MACHINE_PROBE] = "probe",   [MACHINE_SPINDLE] = "spindle",
};

const char *machine_action_name(machine_action_t a)
{
	return a < _MACHINE_ACTION_MAX ? action_names[a] : "?";
}

int machine_action_from_name(const char *name, machine_action_t *ret)
{
	for (int a = 0; a < _MACHINE_ACTION_MAX; a++)
		if (action_names[a] && !strcmp(name, action_names[a])) {
			*ret = (machine_action_t)a;
			return 0;
		}
	return -EINVAL;
}

static void answer(session_t *s, int r, const char *text)
{
	struct machine_op *op = &s->op;
	machine_answer_fn fn = op->answer;
	void *owner = op->owner;
	json_t *id = op->id;
	machine_action_t action = op->action;
	sd_event_source_disable_unref(op->settle);
	*op = (struct machine_op){ 0 };
	if (r < 0)
		log_warning(r, "machine: %s failed: %s", machine_action_name(action), text);
	else
		log_notice("machine: %s done", machine_action_name(action));
	if (fn && owner)
		fn(s->d, owner, id, r, text);
	json_decref(id);
}

bool machine_control_busy(const session_t *s)
{
	return s->op.answer != NULL;
}

static void set_probe_zero(session_t *s);

static int on_settled(sd_event_source *src, uint64_t usec, void *userdata)
{
	session_t *s = userdata;
	s->op.settle = sd_event_source_disable_unref(s->op.settle);
	if (s->op.await_probe)
		set_probe_zero(s);
	else
		answer(s, 0, NULL);
	return 0;
}

/* Confirmed: the answer (or the touch-off's next step) waits for two of the
 * driver's status polls, so the status it reads is the controller's since. */
static void settle(session_t *s)
{
	uint64_t poll_usec = 1000000ull / MAX(s->cfg.status_hz, 1u);
	if (sd_event_add_time_relative(s->d->event, &s->op.settle, CLOCK_MONOTONIC, 2 * poll_usec + 20000, 0,
				       on_settled, s) < 0)
		on_settled(NULL, 0, s);
}

/* The contact is known and the status fresh: Z's work zero so that the
 * contact point reads the touch plate's thickness. */
static void set_probe_zero(session_t *s)
{
	s->op.await_probe = false;
	double here = mill_status(s->mill)->mpos[2];
	const double value[3] = { 0, 0, s->probe.thickness + (here - s->op.contact[2]) };
	log_notice("machine: touch-off at machine Z%.3f; Z here is %.3f above the plate, work Z set to %.3f",
		   s->op.contact[2], here - s->op.contact[2], value[2]);
	int r = mill_set_work_zero(s->mill, 4, value);
	session_rearm(s);
	if (r < 0) {
		answer(s, r, "cannot set the work zero after the touch-off");
		return;
	}
	s->op.commands_left = 1;
}

void machine_control_probe_done(session_t *s, const mill_event_t *ev)
{
	if (!machine_control_busy(s) || !s->op.await_probe)
		return;
	if (ev->code) {
		char text[384];
		snprintf(text, sizeof text, "the touch-off found no contact: %s%s", ev->text ? ev->text : "",
			 ev->code == -ENOENT ? "; the controller is in alarm: `pitmill machine unlock`, check the touch "
					       "plate and its clip, then probe again" : "");
		answer(s, ev->code < 0 ? ev->code : -EIO, text);
		return;
	}
	memcpy(s->op.contact, ev->probe, sizeof s->op.contact);
	settle(s);
}

void machine_control_state(session_t *s, mill_state_t state)
{
	if (state == MILL_JOG)
		return;
	s->jog_owner = NULL;  /* no jog runs any more */
	if (machine_control_busy(s) && s->op.await_idle && state == MILL_IDLE) {
		s->op.await_idle = false;
		settle(s);
	}
}

void machine_control_command_done(session_t *s, const mill_event_t *ev)
{
	if (!machine_control_busy(s))
		return;
	if (ev->code) {
		char text[384];
		snprintf(text, sizeof text, "the controller refused it: %s", ev->text ? ev->text : "an error");
		answer(s, -EIO, text);
		return;
	}
	if (--s->op.commands_left == 0)
		settle(s);
}

void machine_control_abort(session_t *s, const char *why)
{
	if (machine_control_busy(s))
		answer(s, -EIO, why);
}

void session_machine_forget(daemon_t *d, void *owner)
{
	session_t *s = d->session;
	if (!s)
		return;
	if (s->op.owner == owner)
		s->op.owner = NULL;  /* the operation finishes; nobody hears of it */
	if (s->jog_owner == owner && s->mill) {
		/* Nobody holds the jog key any more: the jog stops. */
		log_notice("machine: the client jogging went away; jog cancel");
		s->jog_owner = NULL;
		mill_jog_cancel(s->mill);
		session_rearm(s);
	}
}

/* Why the controller cannot take a command now, or NULL. */
static const char *controller_refuses(const session_t *s, machine_action_t action, char *buf, size_t bufsz)
{
	const mill_status_t *st = mill_status(s->mill);
	switch (st->state) {
	case MILL_ALARM:
		if (action == MACHINE_UNLOCK || action == MACHINE_HOME)
			return NULL;
		snprintf(buf, bufsz, "the machine is in alarm%s: home it (`pitmill machine home`), or unlock it "
			 "(`pitmill machine unlock`) if it was not moved since it last knew its position",
			 st->alarm == 1 || st->alarm == 2 ? " after a limit (its position is lost)" : "");
		return buf;
	case MILL_DOOR:
		snprintf(buf, bufsz, "the safety door is open: close it, then try again");
		return buf;
	case MILL_IDLE:
		return NULL;
	case MILL_JOG:
		if (action == MACHINE_JOG || action == MACHINE_JOG_STOP)
			return NULL;
		snprintf(buf, bufsz, "the machine is jogging: stop the jog first (`pitmill machine jog stop`)");
		return buf;
	default:
		if (action == MACHINE_JOG_STOP)
			return NULL;
		snprintf(buf, bufsz, "the machine is %s, not idle: wait for it (see `pitmill status`)",
			 mill_state_name(st->state));
		return buf;
	}
}

/* G0 to a work position: up to the safe height first when XY moves from
 * below it (it stays there unless Z is given), then XY, then Z; G4 P0
 * answers once the machine is there. */
static size_t goto_lines(session_t *s, const machine_request_t *req, double safe, char lines[][96])
{
	bool xy = req->axes & 3;
	size_t n = 0;
	if (xy && mill_status(s->mill)->wpos[2] < safe - 1e-6)
		snprintf(lines[n++], 96, "G90 G0 Z%.4f", safe);
	if (xy) {
		char *p = lines[n++];
		int len = snprintf(p, 96, "G90 G0");
		for (int a = 0; a < 2; a++)
			if (req->axes & (1u << a))
				len += snprintf(p + len, 96 - (size_t)len, " %c%.4f", "XY"[a], req->target[a]);
	}
	if (req->axes & 4)
		snprintf(lines[n++], 96, "G90 G0 Z%.4f", req->target[2]);
	snprintf(lines[n++], 96, "G4 P0");
	return n;
}

/* A jog's target for the driver: a continuous one runs over the
 * profile's whole travel in the direction asked (the driver clips it to
 * the envelope) and ends with jog_stop. */
static int jog_request(session_t *s, const machine_request_t *req, double target[3], bool *relative, double *feed,
		       char *err, size_t errsz)
{
	machine_t profile;
	int r = daemon_machine_profile(&s->d->cfg, &profile, err, errsz);
	if (r < 0)
		return r;
	*relative = req->relative || req->continuous;
	*feed = req->feed > 0 ? req->feed : s->jog_feed;
	for (int a = 0; a < 3; a++) {
		target[a] = req->target[a];
		if (req->continuous)
			target[a] = req->target[a] > 0 ? profile.travel[a] : req->target[a] < 0 ? -profile.travel[a] : 0;
		if (req->axes & (1u << a) && profile.max_rate[a] > 0)
			*feed = MIN(*feed, profile.max_rate[a]);
	}
	return 0;
}

static int spindle_lines(session_t *s, const machine_request_t *req, char lines[][96], size_t *n, char *err,
			 size_t errsz)
{
	machine_t profile;
	if (req->spindle_on) {
		int r = daemon_machine_profile(&s->d->cfg, &profile, err, errsz);
		if (r < 0)
			return r;
		if (!(req->rpm > 0) || req->rpm < profile.spindle_min || req->rpm > profile.spindle_max) {
			snprintf(err, errsz, "%.0f rpm is outside machine '%s''s spindle range %.0f-%.0f rpm", req->rpm,
				 profile.name, profile.spindle_min, profile.spindle_max);
			return -EINVAL;
		}
	}
	if (s->spindle) {
		int r = req->spindle_on ? spindle_start(s->spindle, req->rpm) : spindle_stop(s->spindle);
		if (r < 0)
			snprintf(err, errsz, "the spindle drive refused it: %s", strerror(-r));
		*n = 0;
		return r;
	}
	if (!req->spindle_on) {
		*n = 0;  /* mill_spindle_stop, below */
		return 0;
	}
	snprintf(lines[0], 96, "M3 S%.0f", req->rpm);
	snprintf(lines[1], 96, "G4 P0");
	*n = 2;
	return 0;
}

int session_machine(daemon_t *d, const machine_request_t *req, machine_answer_fn fn, void *owner, const json_t *id,
		    char *err, size_t errsz)
{
	session_t *s = d->session;
	int r = session_need_machine(s, err, errsz);
	if (r < 0)
		return r;
	const job_t *on = s->job ? s->job : s->rec_job;
	if (on) {
		snprintf(err, errsz, "job %u is %s on the machine: only hold, resume and cancel act on it now", on->id,
			 job_state_name(on->state));
		return -EBUSY;
	}
	if (machine_control_busy(s)) {
		snprintf(err, errsz, "the machine is still doing the last request (%s); try again once it answers",
			 machine_action_name(s->op.action));
		return -EBUSY;
	}
	char why[320];
	if (controller_refuses(s, req->action, why, sizeof why)) {
		snprintf(err, errsz, "%s", why);
		return -EBUSY;
	}
	char lines[MAX_LINES][96];
	size_t n = 0;       /* lines for mill_command */
	unsigned requests = 0; /* other driver requests sent, each answered by one COMMAND_DONE */
	bool await_idle = false, await_probe = false;
	switch (req->action) {
	case MACHINE_UNLOCK:
		r = mill_unlock(s->mill);
		requests = 1;
		break;
	case MACHINE_JOG: {
		double target[3], feed;
		bool relative;
		r = jog_request(s, req, target, &relative, &feed, err, errsz);
		if (r < 0)
			return r;
		r = mill_jog(s->mill, target, req->axes, relative, feed);
		if (r == -ERANGE) {
			snprintf(err, errsz, "the jog cannot move: every axis it names is at the end of the travel it heads for");
			return r;
		}
		requests = 1;
		if (r >= 0 && req->continuous)
			s->jog_owner = owner;
		break;
	}
	case MACHINE_JOG_STOP:
		r = mill_jog_cancel(s->mill);
		s->jog_owner = NULL;
		await_idle = mill_status(s->mill)->state != MILL_IDLE;
		break;
	case MACHINE_PROBE:
		if (!(s->probe.thickness > 0)) {
			snprintf(err, errsz, "the touch-off needs the touch plate's thickness: set [machine] probe_thickness "
				 "(mm) in %s, and probe_feed, probe_travel, probe_retract if the defaults do not fit",
				 d->config_path);
			return -EINVAL;
		}
		r = mill_probe(s->mill, s->probe.travel, s->probe.feed, s->probe.retract);
		await_probe = true;
		break;
	case MACHINE_HOME:
		if (!mill_info(s->mill)->homing_enabled) {
			snprintf(err, errsz, "homing is off on the controller ($22=0): set work zero where the machine is "
				 "(`pitmill machine zero`), or enable homing");
			return -EOPNOTSUPP;
		}
		r = mill_home(s->mill);
		requests = 1;
		break;
	case MACHINE_GOTO: {
		gcode_options_t o;
		r = daemon_gcode_options(&d->cfg, &o, err, errsz);
		if (r < 0)
			return r;
		n = goto_lines(s, req, o.safe_height, lines);
		break;
	}
	case MACHINE_ZERO:
		r = mill_set_work_zero(s->mill, req->axes, req->target);
		requests = 1;
		break;
	case MACHINE_SPINDLE:
		r = spindle_lines(s, req, lines, &n, err, errsz);
		if (r < 0)
			return r;
		if (!req->spindle_on && !s->spindle) {
			r = mill_spindle_stop(s->mill);
			requests = 1;
		}
		break;
	default:
		snprintf(err, errsz, "unknown machine action");
		return -EINVAL;
	}
	for (size_t i = 0; i < n && r >= 0; i++) {
		log_info("machine: %s: %s", machine_action_name(req->action), lines[i]);
		r = mill_command(s->mill, lines[i]);
	}
	session_rearm(s);
	if (r < 0) {
		snprintf(err, errsz, "cannot send it to the controller: %s", strerror(-r));
		return r;
	}
	s->op = (struct machine_op){ .action = req->action, .commands_left = (unsigned)n + requests,
				     .await_idle = await_idle, .await_probe = await_probe, .answer = fn, .owner = owner,
				     .id = json_incref((json_t *)id) };
	if (!s->op.commands_left && !await_idle && !await_probe)
		settle(s);  /* nothing for the controller to confirm: a jog cancel from Idle, the VFD */
	return 0;
}
