/*
 * message.c — see message.h. All JSON goes through jansson; messages are
 * emitted compact (JSON_COMPACT) so one message is one line by construction:
 * jansson escapes control characters inside strings, including newlines.
 */
#include "protocol/message.h"
#include "common/macro.h"

#include <inttypes.h>
#include <math.h>
#include <string.h>

void proto_request_done(proto_request_t *req)
{
	json_decref(req->root);
	*req = (proto_request_t){ 0 };
}

int proto_decode_request(const char *line, size_t len, size_t max_small_line,
			 proto_request_t *req, const char **code, char *err, size_t errsz)
{
	*req = (proto_request_t){ 0 };
	json_error_t jerr;
	req->root = json_loadb(line, len, JSON_REJECT_DUPLICATES, &jerr);
	if (!req->root) {
		*code = PROTO_E_BAD_JSON;
		snprintf(err, errsz, "not valid JSON: %s (at byte %d)", jerr.text, jerr.position);
		return -EINVAL;
	}
	if (!json_is_object(req->root)) {
		*code = PROTO_E_BAD_JSON;
		snprintf(err, errsz, "a request must be a JSON object");
		return -EINVAL;
	}
	json_t *id = json_object_get(req->root, "id");
	if (id && (json_is_integer(id) || json_is_string(id)))
		req->id = id;
	if (!id) {
		*code = PROTO_E_BAD_REQUEST;
		snprintf(err, errsz, "the request has no \"id\" (an integer or a string the reply will carry)");
		return -EINVAL;
	}
	if (!req->id) {
		*code = PROTO_E_BAD_REQUEST;
		snprintf(err, errsz, "\"id\" must be an integer or a string");
		return -EINVAL;
	}
	json_t *cmd = json_object_get(req->root, "cmd");
	if (!json_is_string(cmd)) {
		*code = PROTO_E_BAD_REQUEST;
		snprintf(err, errsz, cmd ? "\"cmd\" must be a string" : "the request has no \"cmd\"");
		return -EINVAL;
	}
	req->cmd = json_string_value(cmd);
	if (len > max_small_line &&
	    (strcmp(req->cmd, "submit") || !json_is_string(json_object_get(req->root, "image_base64")))) {
		*code = PROTO_E_TOO_LONG;
		snprintf(err, errsz, "a request longer than %zu bytes must be a submit with \"image_base64\"",
			 max_small_line);
		return -EMSGSIZE;
	}
	return 0;
}

static const char *type_name(const json_t *v)
{
	switch (json_typeof(v)) {
	case JSON_OBJECT: return "an object";
	case JSON_ARRAY: return "an array";
	case JSON_STRING: return "a string";
	case JSON_INTEGER: return "an integer";
	case JSON_REAL: return "a number with a fraction";
	case JSON_TRUE:
	case JSON_FALSE: return "a boolean";
	default: return "null";
	}
}

static int wrong_type(const json_t *v, const char *key, const char *want, char *err, size_t errsz)
{
	snprintf(err, errsz, "\"%s\" must be %s, not %s", key, want, type_name(v));
	return -EINVAL;
}

static int member(const json_t *obj, const char *key, bool required, json_t **ret, char *err, size_t errsz)
{
	*ret = json_object_get(obj, key);
	if (*ret && !json_is_null(*ret))
		return 0;
	if (!required)
		return 1;
	snprintf(err, errsz, "missing \"%s\"", key);
	return -EINVAL;
}

int proto_get_string(const json_t *obj, const char *key, bool required, const char **ret, char *err, size_t errsz)
{
	json_t *v;
	int r = member(obj, key, required, &v, err, errsz);
	if (r != 0)
		return r;
	if (!json_is_string(v))
		return wrong_type(v, key, "a string", err, errsz);
	*ret = json_string_value(v);
	return 0;
}

int proto_get_int(const json_t *obj, const char *key, bool required, int64_t min, int64_t max, int64_t *ret,
		  char *err, size_t errsz)
{
	json_t *v;
	int r = member(obj, key, required, &v, err, errsz);
	if (r != 0)
		return r;
	if (!json_is_integer(v))
		return wrong_type(v, key, "an integer", err, errsz);
	json_int_t x = json_integer_value(v);
	if (x < min || x > max) {
		snprintf(err, errsz, "\"%s\" is %" JSON_INTEGER_FORMAT "; allowed %" PRId64 "..%" PRId64, key, x, min, max);
		return -ERANGE;
	}
	*ret = x;
	return 0;
}

int proto_get_uint(const json_t *obj, const char *key, bool required, uint64_t max, uint64_t *ret, char *err,
		   size_t errsz)
{
	int64_t x;
	int r = proto_get_int(obj, key, required, 0, (int64_t)MIN(max, (uint64_t)INT64_MAX), &x, err, errsz);
	if (r == 0)
		*ret = (uint64_t)x;
	return r;
}

int proto_get_number(const json_t *obj, const char *key, bool required, double min, double max, double *ret,
		     char *err, size_t errsz)
{
	json_t *v;
	int r = member(obj, key, required, &v, err, errsz);
	if (r != 0)
		return r;
	if (!json_is_number(v))
		return wrong_type(v, key, "a number", err, errsz);
	double x = json_number_value(v);
	if (!isfinite(x) || x < min || x > max) {
		snprintf(err, errsz, "\"%s\" is %g; allowed %g..%g", key, x, min, max);
		return -ERANGE;
	}
	*ret = x;
	return 0;
}

int proto_get_bool(const json_t *obj, const char *key, bool required, bool *ret, char *err, size_t errsz)
{
	json_t *v;
	int r = member(obj, key, required, &v, err, errsz);
	if (r != 0)
		return r;
	if (!json_is_boolean(v))
		return wrong_type(v, key, "true or false", err, errsz);
	*ret = json_is_true(v);
	return 0;
}

/* Serialises `msg` (stolen) as one line. */
static char *encode_line(json_t *msg)
{
	if (!msg)
		return NULL;
	char *text = json_dumps(msg, JSON_COMPACT);
	json_decref(msg);
	if (!text)
		return NULL;
	size_t n = strlen(text);
	char *line = realloc(text, n + 2);
	if (!line) {
		free(text);
		return NULL;
	}
	line[n] = '\n';
	line[n + 1] = 0;
	return line;
}

/* A message that starts with `head` (stolen) and then has `fields` (stolen). */
static char *encode_with(json_t *head, json_t *fields)
{
	if (head && fields)
		json_object_update_missing(head, fields);
	json_decref(fields);
	return encode_line(head);
}

char *proto_encode_reply(const json_t *id, json_t *fields)
{
	return encode_with(json_pack("{s:O,s:b}", "id", id ? id : json_null(), "ok", 1), fields);
}

char *proto_encode_error(const json_t *id, const char *code, const char *message)
{
	return encode_line(json_pack("{s:O,s:b,s:{s:s,s:s}}", "id", id ? id : json_null(), "ok", 0, "error",
				     "code", code, "message", message));
}

char *proto_encode_event(const char *event, json_t *fields)
{
	return encode_with(json_pack("{s:s,s:s}", "class", "event", "event", event), fields);
}

char *proto_encode_hello(json_t *fields)
{
	return encode_with(json_pack("{s:s}", "class", "hello"), fields);
}

char *proto_encode_request(json_int_t id, const char *cmd, json_t *fields)
{
	return encode_with(json_pack("{s:I,s:s}", "id", id, "cmd", cmd), fields);
}
