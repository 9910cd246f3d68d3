/*
 * server.h — pitmill-web's HTTP side: the listener, the routes, and what a
 * request handler gets to work with.
 *
 * libmicrohttpd runs one thread per browser connection, so a handler may
 * block: on the daemon (web/daemon_link.h, one connection per request), or,
 * for the event stream, on the watcher's condition variable. Every request
 * is checked in the same order before its handler runs, on the first call
 * for it, so a refused upload is refused before its body is read:
 *
 *   1. the session cookie (accounts.h); none or an unknown one: anonymous
 *      on a listener without accounts, else 401 not_logged_in
 *   2. the route's role against the session's role: 403 permission_denied
 *   3. for every method but GET: X-CSRF-Token must be the session's: 403
 *      csrf_token
 *
 * Replies are JSON: the daemon's own reply for the commands it answers
 * (with the HTTP status its error code maps to), and the same shape,
 * {"ok":false,"error":{"code","message"}}, for pitmill-web's own refusals.
 */
#ifndef PITMILL_WEB_SERVER_H
#define PITMILL_WEB_SERVER_H

#include "web/accounts.h"
#include "web/jog.h"
#include "web/watcher.h"

#include <jansson.h>
#include <microhttpd.h>
#include <stdbool.h>
#include <stddef.h>

typedef struct web_config {
	char *listen;             /* HOST:PORT or [V6]:PORT */
	char *socket_path;        /* pitmilld's socket */
	char *spool_dir;          /* pitmilld's spool, where journals are followed (SPOOL/jobs/ID/pits.log) */
	char *static_dir;         /* the page, stylesheet and scripts */
	char *users_file;         /* NULL: no accounts (loopback only) */
	enum web_role anonymous_role;
	char *tls_cert, *tls_key; /* PEM files; both or neither */
	size_t max_upload;        /* bytes of one submitted image */
} web_config_t;

typedef struct web_server {
	const web_config_t *cfg;
	accounts_t accounts;
	watcher_t watcher;
	jog_holder_t jog;
	struct MHD_Daemon *mhd;
	bool tls;
	char *tls_cert_pem, *tls_key_pem; /* kept while the listener runs */
} web_server_t;

/* What a handler knows about its request. */
typedef struct web_request {
	web_server_t *srv;
	struct MHD_Connection *conn;
	const char *method, *url;
	web_session_t session;
	bool set_cookie;          /* the session is new: send its cookie */
	char addr[64];            /* the browser's address, for the log */
	char *body;               /* the request body (not for uploads) */
	size_t body_len;
	int upload_fd;            /* a memfd holding an uploaded image, or -1 */
	size_t upload_len;
	bool upload_too_large;
	const struct web_route *route;
	const char *tail;         /* the URL past the route's prefix */
} web_request_t;

typedef enum MHD_Result (*web_handler_t)(web_request_t *req);

typedef struct web_route {
	const char *method;
	const char *prefix;       /* the whole path, or a prefix ending in '/' */
	enum web_role role;       /* ROLE_NONE: anyone, even before logging in */
	bool upload;              /* the body is an image: spooled to a memfd */
	web_handler_t handler;
} web_route_t;

/* The API's routes (web/api.c). */
extern const web_route_t api_routes[];

int web_server_start(web_server_t *srv, const web_config_t *cfg);
void web_server_stop(web_server_t *srv);

/* Reply helpers: they queue the response and return MHD's result. */
enum MHD_Result reply_json(web_request_t *req, unsigned status, json_t *body /* stolen */);
enum MHD_Result reply_error(web_request_t *req, unsigned status, const char *code, const char *fmt, ...)
	__attribute__((format(printf, 4, 5)));
/* The daemon's reply as is, with the HTTP status its error code maps to;
 * a lost daemon (r < 0) is 502/503/504 with what happened. */
enum MHD_Result reply_daemon(web_request_t *req, int r, json_t *reply /* stolen */);
enum MHD_Result reply_bytes(web_request_t *req, unsigned status, const char *content_type, void *data /* stolen, malloc'd */,
			    size_t len);
enum MHD_Result reply_events(web_request_t *req);

/* SPOOL/jobs/ID: where pitmilld keeps a job's files (daemon/spool.h). */
void web_job_dir(const web_config_t *cfg, unsigned job, char *buf, size_t bufsz);

/* Logs one action with the web user and address (every state change is). */
void log_action(const web_request_t *req, const char *what, const char *outcome);

#endif
