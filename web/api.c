/*
 * api.c — what each /api/ route does (docs/web.md lists them).
 *
 * Nearly every route is one protocol command on a connection of its own
 * (web/daemon_link.h) and the daemon's reply passed back as it came: the
 * daemon checks every argument and names what was wrong, so pitmill-web
 * repeats none of those checks; it checks only what is its own business —
 * who the web user is and what their role lets them ask (server.h).
 *
 * The pit positions for the plate canvas come from the daemon's `plan`
 * command and are flattened here into the few numbers the page draws.
 * (The watcher reads the running job's journal below --spool: see
 * web/journal.h.)
 */
#include "web/server.h"
#include "web/daemon_link.h"
#include "common/fileio.h"
#include "common/macro.h"
#include "planner/output/gcode.h" /* GCODE_MIN_DEPTH: a header constant, nothing linked */
#include "planner/plan_options.h"
#include "protocol/base64.h"

#include <limits.h>
#include <malloc.h>
#include <string.h>


/* A job id from the URL ("/api/jobs/7..."): the number, or 0. */
static json_int_t job_id_of(const char *tail, const char **rest)
{
	char *end;
	unsigned long long id = strtoull(tail, &end, 10);
	if (end == tail || id == 0 || id > UINT32_MAX || (*end && *end != '/'))
		return 0;
	*rest = end;
	return (json_int_t)id;
}

static enum MHD_Result bad_job_url(web_request_t *req)
{
	return reply_error(req, 404, "not_found", "%.100s names no job: expected /api/jobs/ID with ID a job number",
			   req->url);
}

/* One command with the request body's object as its arguments. */
static int body_object(web_request_t *req, json_t **ret)
{
	*ret = NULL;
	if (!req->body_len) {
		*ret = json_object();
		return 0;
	}
	json_error_t e;
	json_t *o = json_loadb(req->body, req->body_len, 0, &e);
	if (!json_is_object(o)) {
		json_decref(o);
		return -EINVAL;
	}
	*ret = o;
	return 0;
}

/* ---------------------------------------------------------------- session */

static enum MHD_Result get_session(web_request_t *req)
{
	web_server_t *srv = req->srv;
	if (!req->session.id[0]) {
		if (accounts_new_session(&srv->accounts, &req->session) < 0)
			return reply_error(req, 500, "internal", "cannot make a session (no randomness?)");
		req->set_cookie = true;
	}
	daemon_link_t l;
	json_t *daemon_roles = json_null();
	int r = daemon_link_open(&l, srv->cfg->socket_path);
	if (r == 0) {
		daemon_roles = json_incref(json_object_get(l.hello, "roles"));
		daemon_link_close(&l);
	}
	return reply_json(req, 200, json_pack("{s:b,s:s?,s:s,s:s,s:b,s:b,s:o}", "ok", 1, "user",
					     req->session.user[0] ? req->session.user : NULL, "role",
					     web_role_name(req->session.role), "csrf", req->session.csrf, "accounts",
					     srv->accounts.required, "tls", srv->tls, "daemon_roles", daemon_roles));
}

static enum MHD_Result post_login(web_request_t *req)
{
	json_t *body;
	if (body_object(req, &body) < 0)
		return reply_error(req, 400, "bad_request", "the login body must be a JSON object {\"user\",\"password\"}");
	const char *user = json_string_value(json_object_get(body, "user"));
	const char *password = json_string_value(json_object_get(body, "password"));
	if (!req->srv->accounts.required) {
		json_decref(body);
		return reply_error(req, 400, "no_accounts", "this console has no accounts (no --users file): nothing to log in to");
	}
	if (!user || !password) {
		json_decref(body);
		return reply_error(req, 400, "bad_request", "the login needs \"user\" and \"password\" strings");
	}
	web_session_t fresh;
	int wait;
	int r = accounts_login(&req->srv->accounts, req->session.id, req->addr, user, password, &fresh, &wait);
	char who[96];
	snprintf(who, sizeof who, "login as %.63s", user);
	json_decref(body);
	if (r == -EAGAIN) {
		log_action(req, who, "refused: too many failed logins");
		return reply_error(req, 429, "too_many_logins", "too many failed logins from %s or for this user; try again "
				   "in %d s", req->addr, wait);
	}
	if (r < 0) {
		log_action(req, who, "refused: wrong user name or password");
		return reply_error(req, 401, "bad_login", "wrong user name or password");
	}
	req->session = fresh;
	req->set_cookie = true;
	log_action(req, who, "logged in");
	return reply_json(req, 200, json_pack("{s:b,s:s,s:s,s:s}", "ok", 1, "user", fresh.user, "role",
					     web_role_name(fresh.role), "csrf", fresh.csrf));
}

static enum MHD_Result post_logout(web_request_t *req)
{
	log_action(req, "logout", "ok");
	accounts_end_session(&req->srv->accounts, req->session.id);
	return reply_json(req, 200, json_pack("{s:b}", "ok", 1));
}

/* ---------------------------------------------------------------- reading */

static enum MHD_Result get_plan_options(web_request_t *req)
{
	json_t *list = json_array();
	for (size_t i = 0; i < PLAN_OPT__COUNT; i++) {
		const plan_option_spec_t *o = &plan_option_specs[i];
		json_t *words = json_null();
		if (o->kind == PLAN_OPT_WORD) {
			words = json_array();
			for (size_t w = 0; o->words[w]; w++)
				json_array_append_new(words, json_string(o->words[w]));
		}
		json_array_append_new(list, json_pack("{s:s,s:s,s:s,s:f,s:f,s:o,s:s,s:s}", "name", o->json_name, "flag",
						      o->name, "kind", o->kind == PLAN_OPT_REAL ? "real" : o->kind == PLAN_OPT_WHOLE ? "whole" : "word",
						      "lo", o->lo, "hi", o->hi, "words", words, "what", o->what, "help", o->help));
	}
	return reply_json(req, 200, json_pack("{s:b,s:o}", "ok", 1, "options", list));
}

static enum MHD_Result daemon_command(web_request_t *req, const char *cmd, json_t *args)
{
	json_t *reply;
	int r = daemon_link_once(req->srv->cfg->socket_path, cmd, args, -1, &reply);
	return reply_daemon(req, r, reply);
}

static enum MHD_Result get_status(web_request_t *req)
{
	return daemon_command(req, "status", NULL);
}

static enum MHD_Result get_jobs(web_request_t *req)
{
	return daemon_command(req, "jobs", NULL);
}

static enum MHD_Result get_events(web_request_t *req)
{
	return reply_events(req);
}

/* The job's plan as the plate canvas needs it: plate size, pit diameter and
 * [x, y, depth] of every pit in drilling order (a job's pits_done counts
 * pits from the start of that order), flat, in mm; and the albedo range
 * the pits span (the contrast the plan uses) and the deepest pit. Pits
 * shallower than min_depth get no plunge in the program (they count in
 * pits_done all the same): the canvas shows them as never cut. */
static int pits_json(json_t *plan, char **ret, size_t *ret_len)
{
	json_t *pits = json_object_get(plan, "pits"), *plate = json_object_get(plan, "plate");
	if (!json_is_array(pits) || !json_is_object(plate))
		return -EBADMSG;
	/* Each number is printed with %.3f of a value the plan checked to lie
	 * on the plate (and so below 1e6 mm): at most 11 characters and a comma. */
	size_t n = json_array_size(pits), cap = 512 + n * 3 * 13, used = 0;
	char *out = malloc(cap);
	if (!out)
		return -ENOMEM;
	used += (size_t)snprintf(out, cap, "{\"ok\":true,\"pits\":[");
	double albedo_min = 1, albedo_max = 0, depth_max = 0;
	for (size_t i = 0; i < n && cap - used > 64; i++) {
		json_t *p = json_array_get(pits, i);
		double albedo = json_number_value(json_object_get(p, "albedo")), depth = json_number_value(json_object_get(p, "depth"));
		albedo_min = MIN(albedo_min, albedo);
		albedo_max = MAX(albedo_max, albedo);
		depth_max = MAX(depth_max, depth);
		used += (size_t)snprintf(out + used, cap - used, "%s%.3f,%.3f,%.3f", i ? "," : "",
					 json_number_value(json_object_get(p, "x")), json_number_value(json_object_get(p, "y")), depth);
	}
	used += (size_t)snprintf(out + used, cap - used,
				 "],\"width\":%.3f,\"height\":%.3f,\"diameter\":%.3f,\"albedo_min\":%.4f,\"albedo_max\":%.4f,"
				 "\"depth_max\":%.4f,\"min_depth\":%.4f}",
				 json_number_value(json_object_get(plate, "width")),
				 json_number_value(json_object_get(plate, "height")),
				 json_number_value(json_object_get(json_object_get(plan, "pit"), "diameter")),
				 n ? albedo_min : 0, n ? albedo_max : 0, depth_max, GCODE_MIN_DEPTH);
	*ret = out;
	*ret_len = MIN(used, cap - 1);
	return 0;
}

static enum MHD_Result get_job_pits(web_request_t *req, json_int_t id)
{
	json_t *reply;
	/* The plan comes over the socket: the daemon names no path of its spool. */
	int r = daemon_link_once(req->srv->cfg->socket_path, "plan", json_pack("{s:I}", "job", id), -1, &reply);
	if (r < 0 || daemon_reply_error_code(reply))
		return reply_daemon(req, r, reply);
	char *text = NULL;
	size_t len = 0;
	r = pits_json(json_object_get(reply, "plan"), &text, &len);
	json_decref(reply);
	/* The parsed plan was large; give its memory back now, not at exit. */
	malloc_trim(0);
	if (r < 0)
		return reply_error(req, 500, "internal", "job %lld's plan cannot be shown: %s", (long long)id, strerror(-r));
	return reply_bytes(req, 200, "application/json", text, len);
}

static enum MHD_Result get_job_preview(web_request_t *req, json_int_t id)
{
	json_t *reply;
	int r = daemon_link_once(req->srv->cfg->socket_path, "preview", json_pack("{s:I}", "job", id), -1, &reply);
	if (r < 0 || daemon_reply_error_code(reply))
		return reply_daemon(req, r, reply);
	const char *b64 = json_string_value(json_object_get(reply, "png_base64"));
	void *png = NULL;
	size_t len = 0, bad_at;
	r = b64 ? base64_decode(b64, strlen(b64), &png, &len, &bad_at) : -EBADMSG;
	json_decref(reply);
	if (r < 0)
		return reply_error(req, 502, "bad_reply", "pitmilld's preview of job %lld is not base64", (long long)id);
	return reply_bytes(req, 200, "image/png", png, len);
}

static enum MHD_Result get_job(web_request_t *req)
{
	const char *rest;
	json_int_t id = job_id_of(req->tail, &rest);
	if (!id)
		return bad_job_url(req);
	if (!*rest)
		return daemon_command(req, "job", json_pack("{s:I}", "job", id));
	if (!strcmp(rest, "/pits"))
		return get_job_pits(req, id);
	if (!strcmp(rest, "/preview.png"))
		return get_job_preview(req, id);
	return bad_job_url(req);
}

/* ---------------------------------------------------------------- changing */

/* Members of a submit a browser may set; the image comes as the body. */
static const char *const submit_members[] = { "name", "material", "size", "pits", "lambda", "method", "seed", "options" };

static enum MHD_Result post_submit(web_request_t *req)
{
	if (req->upload_fd < 0 || req->upload_len == 0)
		return reply_error(req, 400, "no_image", "the request body must be the image file (nothing came)");
	const char *text = MHD_lookup_connection_value(req->conn, MHD_GET_ARGUMENT_KIND, "params");
	json_t *params = text ? json_loads(text, 0, NULL) : json_object();
	if (!json_is_object(params)) {
		json_decref(params);
		return reply_error(req, 400, "bad_request", "?params= must be a JSON object of submit arguments");
	}
	const char *key;
	json_t *value;
	json_object_foreach(params, key, value) {
		bool known = false;
		for (size_t i = 0; i < ARRAY_SIZE(submit_members); i++)
			known |= !strcmp(key, submit_members[i]);
		if (!known) {
			enum MHD_Result res = reply_error(req, 400, "bad_request", "'%.64s' is not a submit argument (name, "
							  "material, size, pits, lambda, method, seed, options)", key);
			json_decref(params);
			return res;
		}
	}
	json_object_set_new(params, "image_fd", json_true());
	char what[160];
	snprintf(what, sizeof what, "submit %.80s (%zu bytes)",
		 json_string_value(json_object_get(params, "name")) ?: "image", req->upload_len);
	json_t *reply;
	int r = daemon_link_once(req->srv->cfg->socket_path, "submit", params, req->upload_fd, &reply);
	char outcome[160];
	if (r < 0)
		snprintf(outcome, sizeof outcome, "daemon unreachable: %s", strerror(-r));
	else if (daemon_reply_error_code(reply))
		snprintf(outcome, sizeof outcome, "refused: %s", daemon_reply_error_code(reply));
	else
		snprintf(outcome, sizeof outcome, "job %lld", (long long)json_integer_value(json_object_get(reply, "job")));
	log_action(req, what, outcome);
	return reply_daemon(req, r, reply);
}

/* The protocol commands a page may send as POST /api/cmd/NAME with a JSON
 * object body of the command's arguments, and the web role each needs. */
static const struct { const char *cmd; enum web_role role; } commands[] = {
	{ "hold", ROLE_OPERATOR },    { "resume", ROLE_OPERATOR }, { "cancel", ROLE_OPERATOR },
	{ "approve", ROLE_OPERATOR }, { "move", ROLE_OPERATOR },   { "machine", ROLE_OPERATOR },
	{ "ready", ROLE_OPERATOR },
};

/* A continuous jog keeps its connection (web/jog.h); its jog_stop goes on
 * that connection. Returns true when it handled the request. */
static bool jog_command(web_request_t *req, json_t *args, const char *what, enum MHD_Result *res)
{
	const char *action = json_string_value(json_object_get(args, "action"));
	json_t *reply = NULL;
	int r;
	if (action && !strcmp(action, "jog") && json_is_true(json_object_get(args, "continuous"))) {
		char busy[64];
		r = jog_begin(&req->srv->jog, req->session.user, json_incref(args), &reply, busy, sizeof busy);
		if (r == -EBUSY) {
			log_action(req, what, "refused: another continuous jog runs");
			*res = reply_error(req, 409, "bad_state", "%s is jogging the machine; wait until they let go", busy);
			return true;
		}
	} else if (action && !strcmp(action, "jog_stop")) {
		r = jog_end(&req->srv->jog, &reply);
		if (r == -ENOENT)
			return false; /* no jog of ours: the daemon stops whichever runs */
	} else {
		return false;
	}
	const char *code = r < 0 ? "daemon unreachable" : daemon_reply_error_code(reply);
	log_action(req, what, code ? code : "ok");
	*res = reply_daemon(req, r, reply);
	return true;
}

static enum MHD_Result post_jog_alive(web_request_t *req)
{
	if (jog_keep(&req->srv->jog) < 0)
		return reply_error(req, 409, "bad_state", "no continuous jog runs (it ended: released, stopped by the "
				   "machine, or its keep-alive came too late)");
	return reply_json(req, 200, json_pack("{s:b}", "ok", 1));
}

static enum MHD_Result post_command(web_request_t *req)
{
	const char *cmd = req->tail;
	size_t i = 0;
	while (i < ARRAY_SIZE(commands) && strcmp(commands[i].cmd, cmd))
		i++;
	if (i == ARRAY_SIZE(commands))
		return reply_error(req, 404, "unknown_command", "'%.40s' is not a command the console sends (see "
				   "docs/web.md)", cmd);
	if (commands[i].role > req->session.role)
		return reply_error(req, 403, "permission_denied", "%s has the %s role; %s needs %s", req->session.user,
				   web_role_name(req->session.role), cmd, web_role_name(commands[i].role));
	json_t *args;
	if (body_object(req, &args) < 0)
		return reply_error(req, 400, "bad_request", "the body of %s must be a JSON object of its arguments", cmd);
	_cleanup_free_ char *args_text = json_dumps(args, JSON_COMPACT);
	char what[256];
	snprintf(what, sizeof what, "%s %.200s", cmd, args_text ? args_text : "");
	enum MHD_Result res;
	if (!strcmp(cmd, "machine") && jog_command(req, args, what, &res)) {
		json_decref(args);
		return res;
	}
	json_t *reply;
	int r = daemon_link_once(req->srv->cfg->socket_path, cmd, args, -1, &reply);
	const char *code = r < 0 ? "daemon unreachable" : daemon_reply_error_code(reply);
	log_action(req, what, code ? code : "ok");
	return reply_daemon(req, r, reply);
}

const web_route_t api_routes[] = {
	{ "GET", "/api/session", ROLE_NONE, false, get_session },
	{ "POST", "/api/login", ROLE_NONE, false, post_login },
	{ "POST", "/api/logout", ROLE_NONE, false, post_logout },
	{ "GET", "/api/plan-options", ROLE_VIEWER, false, get_plan_options },
	{ "GET", "/api/status", ROLE_VIEWER, false, get_status },
	{ "GET", "/api/jobs", ROLE_VIEWER, false, get_jobs },
	{ "GET", "/api/jobs/", ROLE_VIEWER, false, get_job },
	{ "GET", "/api/events", ROLE_VIEWER, false, get_events },
	{ "POST", "/api/submit", ROLE_SUBMIT, true, post_submit },
	{ "POST", "/api/cmd/", ROLE_VIEWER, false, post_command },
	{ "POST", "/api/jog/alive", ROLE_OPERATOR, false, post_jog_alive },
	{ NULL, NULL, ROLE_NONE, false, NULL },
};
