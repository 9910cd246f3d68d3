/*
 * commands_machine.c — the protocol's commands for the machine between
 * jobs: `ready` (the plate cycle: a fresh plate is loaded) and `machine`
 * (unlock, home, jog, jog_stop, goto, zero, probe, spindle:
 * machine_control.c).
 *
 * They are the operator's (the operator group, or root). `machine`
 * answers when the controller has confirmed the request, which may be
 * seconds later (homing): the reply is sent then, to the client that asked,
 * with the machine's status; a client that disconnects first gets nothing
 * and the request finishes anyway. commands.c hands every request here
 * first (commands_machine_dispatch) and handles it only if this file does
 * not know its name.
 */
#include "daemon/commands_machine.h"
#include "daemon/session.h"
#include "common/log.h"
#include "common/macro.h"

#include <string.h>

/* Every member must be one the command knows. */
static int check_members(const json_t *args, const char *const *known, char *err, size_t errsz)
{
	const char *key;
	json_t *v;
	json_object_foreach((json_t *)args, key, v) {
		bool ok = !strcmp(key, "id") || !strcmp(key, "cmd");
		for (const char *const *k = known; *k && !ok; k++)
			ok = !strcmp(key, *k);
		if (!ok) {
			snprintf(err, errsz, "unknown member \"%s\" for this command", key);
			return -EINVAL;
		}
	}
	return 0;
}

static void send_answer(daemon_t *d, void *owner, json_t *id, int r, const char *text)
{
	client_t *c = owner;
	if (r < 0) {
		client_error(c, id, PROTO_E_BAD_STATE, "%s", text ? text : strerror(-r));
		return;
	}
	client_reply(c, id, json_pack("{s:o}", "machine", session_status_json(d)));
}

static int cmd_ready(daemon_t *d, client_t *c, const proto_request_t *req, const char **code, char *err, size_t errsz)
{
	static const char *const known[] = { NULL };
	if (check_members(req->root, known, err, errsz) < 0) {
		*code = PROTO_E_BAD_REQUEST;
		return -EINVAL;
	}
	unsigned used_by = d->queue.plate_used_by;
	int r = session_plate_ready(d, err, errsz);
	if (r < 0) {
		*code = PROTO_E_BAD_STATE;
		return r;
	}
	json_t *reply = json_pack("{s:b}", "plate_was_used", used_by != 0);
	char why[512];
	if (queue_first_in(&d->queue, JOB_PLANNED) && session_can_start(d, why, sizeof why) != 0)
		json_object_set_new(reply, "waiting", json_string(why));
	else if (d->queue.paused)
		json_object_set_new(reply, "waiting", json_pack("s", "the queue is paused: run `pitmill resume`"));
	client_reply(c, req->id, reply);
	return 0;
}

/* "x", "y", "z" members into target[] and the axes mask; -ENOENT if none. */
static int get_axes(const json_t *args, machine_request_t *m, double fallback, char *err, size_t errsz)
{
	static const char *const names[3] = { "x", "y", "z" };
	for (int a = 0; a < 3; a++) {
		int r = proto_get_number(args, names[a], false, -1e4, 1e4, &m->target[a], err, errsz);
		if (r < 0)
			return r;
		if (r == 0)
			m->axes |= 1u << a;
		else
			m->target[a] = fallback;
	}
	return m->axes ? 0 : -ENOENT;
}

/* "axes": "xyz" or any of them, for zero without values. */
static int get_axes_letters(const json_t *args, machine_request_t *m, char *err, size_t errsz)
{
	const char *axes;
	int r = proto_get_string(args, "axes", false, &axes, err, errsz);
	if (r < 0 || r > 0)
		return r < 0 ? r : -ENOENT;
	for (const char *p = axes; *p; p++) {
		const char *at = strchr("xyzXYZ", *p);
		if (!at) {
			snprintf(err, errsz, "\"axes\" = \"%s\": '%c' is not an axis; allowed: any of x, y, z", axes, *p);
			return -ERANGE;
		}
		m->axes |= 1u << ((at - "xyzXYZ") % 3);
	}
	return m->axes ? 0 : -ENOENT;
}

static int machine_args(const json_t *args, machine_request_t *m, char *err, size_t errsz)
{
	static const char *const plain[] = { "action", NULL };
	static const char *const axes[] = { "action", "x", "y", "z", NULL };
	static const char *const zero[] = { "action", "x", "y", "z", "axes", NULL };
	static const char *const spindle[] = { "action", "on", "rpm", NULL };
	static const char *const jog[] = { "action", "x", "y", "z", "relative", "continuous", "feed", NULL };
	const char *action;
	int r = proto_get_string(args, "action", true, &action, err, errsz);
	if (r < 0)
		return r;
	if (machine_action_from_name(action, &m->action) < 0) {
		snprintf(err, errsz, "unknown machine action \"%.32s\"; allowed: unlock, home, jog, jog_stop, goto, zero, "
			 "probe, spindle", action);
		return -ERANGE;
	}
	switch (m->action) {
	case MACHINE_GOTO:
		r = check_members(args, axes, err, errsz);
		if (r >= 0 && (r = get_axes(args, m, 0, err, errsz)) == -ENOENT)
			snprintf(err, errsz, "goto needs a position: one or more of \"x\", \"y\", \"z\" (work coordinates, mm)");
		return r;
	case MACHINE_JOG:
		r = check_members(args, jog, err, errsz);
		if (r >= 0)
			r = proto_get_bool(args, "relative", false, &m->relative, err, errsz);
		if (r >= 0)
			r = proto_get_bool(args, "continuous", false, &m->continuous, err, errsz);
		if (r >= 0)
			r = proto_get_number(args, "feed", false, 1, 50000, &m->feed, err, errsz);
		if (r >= 0 && (r = get_axes(args, m, 0, err, errsz)) == -ENOENT)
			snprintf(err, errsz, "jog needs one or more of \"x\", \"y\", \"z\": a work position, a distance "
				 "(relative) or a direction (continuous: the sign)");
		if (r >= 0 && m->relative && m->continuous) {
			snprintf(err, errsz, "a jog is relative or continuous, not both");
			r = -ERANGE;
		}
		return r < 0 ? r : 0;
	case MACHINE_ZERO:
		r = check_members(args, zero, err, errsz);
		if (r >= 0 && (r = get_axes(args, m, 0, err, errsz)) == -ENOENT)
			r = get_axes_letters(args, m, err, errsz);
		if (r == -ENOENT) {
			m->axes = 7;  /* all three: the tool is at the plate's corner, on its surface */
			r = 0;
		}
		return r;
	case MACHINE_SPINDLE:
		r = check_members(args, spindle, err, errsz);
		if (r >= 0)
			r = proto_get_bool(args, "on", true, &m->spindle_on, err, errsz);
		if (r >= 0 && m->spindle_on)
			r = proto_get_number(args, "rpm", true, 1, 1e6, &m->rpm, err, errsz);
		return r < 0 ? r : 0;
	default:
		return check_members(args, plain, err, errsz);
	}
}

static int cmd_machine(daemon_t *d, client_t *c, const proto_request_t *req, const char **code, char *err,
		       size_t errsz)
{
	machine_request_t m = { 0 };
	int r = machine_args(req->root, &m, err, errsz);
	if (r < 0) {
		/* The protocol's one typing rule: a missing member or a wrong JSON
		 * type is bad_request, a right-typed value not allowed invalid_argument. */
		*code = proto_error_code(r);
		return r;
	}
	r = session_machine(d, &m, send_answer, c, req->id, err, errsz);
	if (r < 0)
		*code = PROTO_E_BAD_STATE;
	return r;
}

typedef int (*machine_command_fn)(daemon_t *d, client_t *c, const proto_request_t *req, const char **code, char *err,
				  size_t errsz);

static const struct {
	const char *name;
	machine_command_fn fn;
} machine_commands[] = {
	{ "ready", cmd_ready },
	{ "machine", cmd_machine },
};

bool commands_machine_dispatch(daemon_t *d, client_t *c, const proto_request_t *req)
{
	machine_command_fn fn = NULL;
	for (size_t i = 0; i < ARRAY_SIZE(machine_commands) && !fn; i++)
		if (!strcmp(req->cmd, machine_commands[i].name))
			fn = machine_commands[i].fn;
	if (!fn)
		return false;
	if (!client_may_operate(c, &d->cfg)) {
		log_notice("uid %u: %s refused (not permitted)", (unsigned)c->uid, req->cmd);
		client_error(c, req->id, PROTO_E_DENIED, "uid %u may not %s: that needs root or membership of group \"%s\"",
			     (unsigned)c->uid, req->cmd, d->cfg.operator_group);
		return true;
	}
	const char *code = PROTO_E_INTERNAL;
	char err[1024];
	if (fn(d, c, req, &code, err, sizeof err) < 0) {
		log_info("uid %u: %s failed: %s", (unsigned)c->uid, req->cmd, err);
		client_error(c, req->id, code, "%s", err);
		return true;
	}
	log_info("uid %u: %s", (unsigned)c->uid, req->cmd);
	return true;
}

void commands_machine_client_gone(daemon_t *d, client_t *c)
{
	session_machine_forget(d, c);
}
