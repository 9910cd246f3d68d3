/*
 * message.h — protocol v1 messages: decoding requests, encoding replies,
 * errors, events and the hello (docs/protocol.md is the reference).
 *
 *   hello   {"class":"hello","version":[1,0],"server":"pitmilld",...}
 *   request {"id":ID,"cmd":"NAME",...arguments}
 *   reply   {"id":ID,"ok":true,...results}
 *   error   {"id":ID,"ok":false,"error":{"code":"CODE","message":"..."}}
 *   event   {"class":"event","event":"NAME",...}
 *
 * ID is whatever the client chose (an integer or a string), echoed back.
 * Decoding never trusts the text: every member a command reads goes through
 * the typed getters below, which say which member was wrong and why.
 */
#ifndef PITMILL_PROTOCOL_MESSAGE_H
#define PITMILL_PROTOCOL_MESSAGE_H

#include <errno.h>
#include <jansson.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define PROTOCOL_VERSION_MAJOR 1
#define PROTOCOL_VERSION_MINOR 0

/* Error codes (the "code" of an error reply). */
#define PROTO_E_BAD_JSON       "bad_json"         /* not JSON, or not an object */
#define PROTO_E_BAD_REQUEST    "bad_request"      /* no id / cmd, or a member of the wrong type */
#define PROTO_E_UNKNOWN_CMD    "unknown_command"
#define PROTO_E_TOO_LONG       "line_too_long"    /* the connection closes after this one */
#define PROTO_E_DENIED         "permission_denied"
#define PROTO_E_NO_SUCH_JOB    "no_such_job"
#define PROTO_E_BAD_STATE      "bad_state"        /* the job or machine is not in a state that allows it */
#define PROTO_E_INVALID        "invalid_argument" /* right type, wrong value */
#define PROTO_E_BUSY           "busy"             /* a limit was reached (clients, queue) */
#define PROTO_E_INTERNAL       "internal"
#define PROTO_E_VERSION        "unsupported_version" /* hello: the client speaks a major version this daemon does not */

typedef struct proto_request {
	json_t *root;     /* owned */
	json_t *id;       /* borrowed from root; never NULL after a successful decode */
	const char *cmd;  /* borrowed from root */
} proto_request_t;

void proto_request_done(proto_request_t *req);

/* Decodes one line. On failure returns a negative errno, sets *code to one
 * of the PROTO_E_ codes and writes the reason into err; req->id is then the
 * request's id if one could be read (a borrowed reference into req->root,
 * which the caller frees with proto_request_done in every case). A line
 * longer than `max_small_line` must be a submit with "image_base64". */
int proto_decode_request(const char *line, size_t len, size_t max_small_line,
			 proto_request_t *req, const char **code, char *err, size_t errsz);

/* Typed getters over a request's members, one typing rule for every
 * command. Each returns 0 when present and valid, 1 when absent (or null)
 * and optional (the output is left untouched); otherwise the reason is in
 * err and the return says which error code it is: -EINVAL when the member
 * is missing or of the wrong JSON type (bad_request: "12" for an integer,
 * 12.5 for an integer, 130 for a string), -ERANGE when the type is right and
 * the value out of range (invalid_argument; err names member, value and
 * range). proto_error_code maps the two. */
int proto_get_string(const json_t *obj, const char *key, bool required, const char **ret, char *err, size_t errsz);
int proto_get_uint(const json_t *obj, const char *key, bool required, uint64_t max, uint64_t *ret, char *err, size_t errsz);
int proto_get_int(const json_t *obj, const char *key, bool required, int64_t min, int64_t max, int64_t *ret, char *err, size_t errsz);
int proto_get_number(const json_t *obj, const char *key, bool required, double min, double max, double *ret, char *err, size_t errsz);
int proto_get_bool(const json_t *obj, const char *key, bool required, bool *ret, char *err, size_t errsz);
static inline const char *proto_error_code(int r) { return r == -ERANGE ? PROTO_E_INVALID : PROTO_E_BAD_REQUEST; }

/* Encoders: each returns a malloc'd, newline-terminated line or NULL when out
 * of memory. `fields` is stolen (may be NULL) and merged into the message. */
char *proto_encode_reply(const json_t *id, json_t *fields);
char *proto_encode_error(const json_t *id, const char *code, const char *message);
char *proto_encode_event(const char *event, json_t *fields);
/* {"class":"hello", ...fields}: the server puts version, name and limits in. */
char *proto_encode_hello(json_t *fields);
/* A request (for clients). */
char *proto_encode_request(json_int_t id, const char *cmd, json_t *fields);

#endif
