/*
 * machine_control.c — what an operator does at the mill between jobs,
 * through pitmilld: it owns the controller's port exclusively, so no other
 * sender can.
 *
 * An operation (session.h, machine_request_t) is a short sequence of lines
 * for the controller — $X, $H, a G0 move, G10 L20 P1, M3/M5 — sent with
 * mill_command() and answered once the controller has confirmed the last
 * (MILL_EVENT_COMMAND_DONE). A move ends with G4 P0, which GRBL answers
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
 * never crosses the plate below the clearance plane. Setting work zero
 * re-reads the offsets ($#), so the work offset a job records when it
 * starts is the one the operator set.
 */
#include "daemon/session_internal.h"
#include "daemon/program.h"
#include "common/log.h"
#include "common/macro.h"

#include <string.h>

#define MAX_LINES 6

static const char *const action_names[_MACHINE_ACTION_MAX] = {
	[MACHINE_UNLOCK] = "unlock", [MACHINE_HOME] = "home", [MACHINE_GOTO] = "goto",
	[MACHINE_ZERO] = "zero",     [MACHINE_SPINDLE] = "spindle",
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

static int on_settled(sd_event_source *src, uint64_t usec, void *userdata)
{
	answer(userdata, 0, NULL);
	return 0;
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
	if (--s->op.commands_left == 0) {
		uint64_t poll_usec = 1000000ull / MAX(s->cfg.status_hz, 1u);
		if (sd_event_add_time_relative(s->d->event, &s->op.settle, CLOCK_MONOTONIC, 2 * poll_usec + 20000, 0,
					       on_settled, s) < 0)
			answer(s, 0, NULL);
	}
}

void machine_control_abort(session_t *s, const char *why)
{
	if (machine_control_busy(s))
		answer(s, -EIO, why);
}

void session_machine_forget(daemon_t *d, void *owner)
{
	session_t *s = d->session;
	if (s && s->op.owner == owner)
		s->op.owner = NULL;  /* the operation finishes; nobody hears of it */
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
	default:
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

/* G10 L20 P1: the current position becomes the given work coordinates;
 * $# then tells the driver the new offset. */
static size_t zero_lines(const machine_request_t *req, char lines[][96])
{
	char *p = lines[0];
	int len = snprintf(p, 96, "G10 L20 P1");
	for (int a = 0; a < 3; a++)
		if (req->axes & (1u << a))
			len += snprintf(p + len, 96 - (size_t)len, " %c%.4f", "XYZ"[a], req->target[a]);
	snprintf(lines[1], 96, "$#");
	return 2;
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
	if (req->spindle_on)
		snprintf(lines[0], 96, "M3 S%.0f", req->rpm);
	else
		snprintf(lines[0], 96, "M5");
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
	size_t n = 0;
	switch (req->action) {
	case MACHINE_UNLOCK:
		r = mill_unlock(s->mill);
		n = 1;
		break;
	case MACHINE_HOME:
		if (!mill_info(s->mill)->homing_enabled) {
			snprintf(err, errsz, "homing is off on the controller ($22=0): set work zero where the machine is "
				 "(`pitmill machine zero`), or enable homing");
			return -EOPNOTSUPP;
		}
		r = mill_home(s->mill);
		n = 1;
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
		n = zero_lines(req, lines);
		break;
	case MACHINE_SPINDLE:
		r = spindle_lines(s, req, lines, &n, err, errsz);
		if (r < 0)
			return r;
		break;
	default:
		snprintf(err, errsz, "unknown machine action");
		return -EINVAL;
	}
	if (req->action != MACHINE_UNLOCK && req->action != MACHINE_HOME)
		for (size_t i = 0; i < n && r >= 0; i++) {
			log_info("machine: %s: %s", machine_action_name(req->action), lines[i]);
			r = mill_command(s->mill, lines[i]);
		}
	session_rearm(s);
	if (r < 0) {
		snprintf(err, errsz, "cannot send it to the controller: %s", strerror(-r));
		return r;
	}
	if (n == 0) {
		fn(d, owner, (json_t *)id, 0, NULL);  /* the VFD: its status is its own, read now */
		return 0;
	}
	s->op = (struct machine_op){ .action = req->action, .commands_left = (unsigned)n, .answer = fn,
				     .owner = owner, .id = json_incref((json_t *)id) };
	return 0;
}
