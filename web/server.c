/*
 * server.c — see server.h: the listener, the checks every request passes,
 * the static files, the event stream and the reply helpers. What each API
 * route does is web/api.c.
 */
#include "web/server.h"
#include "web/daemon_link.h"
#include "common/fileio.h"
#include "common/log.h"
#include "common/macro.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <stdarg.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>

#define COOKIE_NAME "pitmill_session"
#define MAX_BODY (64u << 10)
#define STREAM_KEEPALIVE_MS 15000

/* ---------------------------------------------------------------- replies */

static void add_common_headers(struct MHD_Response *resp)
{
	/* The page loads only its own files; nothing may frame it. */
	MHD_add_response_header(resp, "Content-Security-Policy",
				"default-src 'self'; img-src 'self' blob: data:; object-src 'none'; frame-ancestors 'none'");
	MHD_add_response_header(resp, "X-Content-Type-Options", "nosniff");
	MHD_add_response_header(resp, "X-Frame-Options", "DENY");
	MHD_add_response_header(resp, "Referrer-Policy", "no-referrer");
}

static enum MHD_Result queue(web_request_t *req, unsigned status, struct MHD_Response *resp, const char *content_type,
			     const char *cache)
{
	if (!resp)
		return MHD_NO;
	add_common_headers(resp);
	MHD_add_response_header(resp, "Content-Type", content_type);
	MHD_add_response_header(resp, "Cache-Control", cache);
	if (req->set_cookie && req->session.id[0]) {
		char cookie[256];
		snprintf(cookie, sizeof cookie, COOKIE_NAME "=%s; Path=/; HttpOnly; SameSite=Strict%s", req->session.id,
			 req->srv->tls ? "; Secure" : "");
		MHD_add_response_header(resp, "Set-Cookie", cookie);
	}
	enum MHD_Result r = MHD_queue_response(req->conn, status, resp);
	MHD_destroy_response(resp);
	return r;
}

enum MHD_Result reply_bytes(web_request_t *req, unsigned status, const char *content_type, void *data, size_t len)
{
	struct MHD_Response *resp = MHD_create_response_from_buffer(len, data, MHD_RESPMEM_MUST_FREE);
	if (!resp)
		free(data);
	return queue(req, status, resp, content_type, "no-store");
}

enum MHD_Result reply_json(web_request_t *req, unsigned status, json_t *body)
{
	char *text = body ? json_dumps(body, JSON_COMPACT) : NULL;
	json_decref(body);
	if (!text)
		return MHD_NO;
	return reply_bytes(req, status, "application/json", text, strlen(text));
}

enum MHD_Result reply_error(web_request_t *req, unsigned status, const char *code, const char *fmt, ...)
{
	char message[512];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(message, sizeof message, fmt, ap);
	va_end(ap);
	return reply_json(req, status, json_pack("{s:b,s:{s:s,s:s}}", "ok", 0, "error", "code", code, "message", message));
}

static unsigned status_of_daemon_error(const char *code)
{
	static const struct { const char *code; unsigned status; } map[] = {
		{ "bad_json", 400 },        { "bad_request", 400 }, { "invalid_argument", 400 },
		{ "line_too_long", 413 },   { "no_such_job", 404 }, { "bad_state", 409 },
		{ "permission_denied", 403 }, { "busy", 503 },      { "unknown_command", 501 },
	};
	for (size_t i = 0; i < ARRAY_SIZE(map); i++)
		if (!strcmp(code, map[i].code))
			return map[i].status;
	return 500;
}

enum MHD_Result reply_daemon(web_request_t *req, int r, json_t *reply)
{
	if (r < 0) {
		json_decref(reply);
		const char *socket_path = req->srv->cfg->socket_path;
		if (r == -ETIMEDOUT)
			return reply_error(req, 504, "daemon_timeout", "pitmilld at %s did not answer in time; it may be "
					   "wedged (journalctl -u pitmilld)", socket_path);
		if (r == -EBUSY)
			return reply_error(req, 503, "busy", "pitmilld at %s has as many clients as it allows (max_clients); "
					   "try again", socket_path);
		return reply_error(req, 502, "no_daemon", "cannot reach pitmilld at %s: %s (is it running? see "
				   "pitmill-web --socket)", socket_path, strerror(-r));
	}
	const char *code = daemon_reply_error_code(reply);
	json_object_del(reply, "id"); /* the id of pitmill-web's own request: nothing to the page */
	return reply_json(req, code ? status_of_daemon_error(code) : 200, reply);
}

void web_job_dir(const web_config_t *cfg, unsigned job, char *buf, size_t bufsz)
{
	snprintf(buf, bufsz, "%s/jobs/%u", cfg->spool_dir, job);
}

void log_action(const web_request_t *req, const char *what, const char *outcome)
{
	log_notice("web user %s (%s) from %s: %s: %s", req->session.user[0] ? req->session.user : "-",
		   web_role_name(req->session.role), req->addr, what, outcome);
}

/* ---------------------------------------------------------------- the event stream */

typedef struct event_stream {
	web_server_t *srv;
	uint64_t seq;
	char *pending;
	size_t offset;
} event_stream_t;

static ssize_t event_stream_read(void *cls, uint64_t pos, char *buf, size_t max)
{
	event_stream_t *st = cls;
	if (!st->pending) {
		int r = watcher_next(&st->srv->watcher, &st->seq, STREAM_KEEPALIVE_MS, &st->pending);
		if (r < 0)
			return MHD_CONTENT_READER_END_OF_STREAM;
		if (r == 0 && !(st->pending = strdup(": keep-alive\n\n")))
			return MHD_CONTENT_READER_END_WITH_ERROR;
		st->offset = 0;
	}
	size_t len = strlen(st->pending + st->offset), n = MIN(len, max);
	memcpy(buf, st->pending + st->offset, n);
	st->offset += n;
	if (n == len) {
		free(st->pending);
		st->pending = NULL;
	}
	return (ssize_t)n;
}

static void event_stream_free(void *cls)
{
	event_stream_t *st = cls;
	free(st->pending);
	free(st);
}

enum MHD_Result reply_events(web_request_t *req)
{
	event_stream_t *st = calloc(1, sizeof *st);
	if (!st)
		return MHD_NO;
	st->srv = req->srv;
	/* The browser's EventSource reconnects after this long if the stream breaks. */
	st->pending = strdup("retry: 1000\n\n");
	struct MHD_Response *resp = MHD_create_response_from_callback(MHD_SIZE_UNKNOWN, 16384, event_stream_read, st,
									event_stream_free);
	if (!resp) {
		event_stream_free(st);
		return MHD_NO;
	}
	MHD_add_response_header(resp, "X-Accel-Buffering", "no");
	return queue(req, 200, resp, "text/event-stream", "no-store");
}

/* ---------------------------------------------------------------- static files */

static const char *content_type_of(const char *path)
{
	static const struct { const char *ext, *type; } types[] = {
		{ ".html", "text/html; charset=utf-8" }, { ".css", "text/css; charset=utf-8" },
		{ ".js", "text/javascript; charset=utf-8" }, { ".png", "image/png" },
		{ ".svg", "image/svg+xml" }, { ".ico", "image/x-icon" }, { ".json", "application/json" },
	};
	const char *dot = strrchr(path, '.');
	for (size_t i = 0; dot && i < ARRAY_SIZE(types); i++)
		if (!strcmp(dot, types[i].ext))
			return types[i].type;
	return "application/octet-stream";
}

/* Only plain names below the static directory: no "..", no hidden files. */
static bool static_path_ok(const char *url)
{
	if (url[0] != '/' || strlen(url) > 200)
		return false;
	for (const char *p = url; *p; p++)
		if (!(*p == '/' || *p == '.' || *p == '-' || *p == '_' || (*p >= '0' && *p <= '9') ||
		      (*p >= 'a' && *p <= 'z') || (*p >= 'A' && *p <= 'Z')))
			return false;
	return !strstr(url, "/.");
}

static enum MHD_Result serve_static(web_request_t *req)
{
	const char *url = !strcmp(req->url, "/") ? "/index.html" : req->url;
	if (!static_path_ok(url))
		return reply_error(req, 404, "not_found", "no such page: %.100s", req->url);
	char path[4096];
	snprintf(path, sizeof path, "%s%s", req->srv->cfg->static_dir, url);
	int fd = open(path, O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
	struct stat st;
	if (fd < 0 || fstat(fd, &st) < 0 || !S_ISREG(st.st_mode)) {
		if (fd >= 0)
			close(fd);
		return reply_error(req, 404, "not_found", "no such page: %.100s", req->url);
	}
	struct MHD_Response *resp = MHD_create_response_from_fd((uint64_t)st.st_size, fd);
	if (!resp)
		close(fd);
	/* no-cache: the browser revalidates, so an upgrade shows at once */
	return queue(req, 200, resp, content_type_of(url), "no-cache");
}

/* ---------------------------------------------------------------- requests */

static const web_route_t *find_route(const char *method, const char *url, const char **tail)
{
	for (const web_route_t *r = api_routes; r->prefix; r++) {
		size_t n = strlen(r->prefix);
		if (strcmp(method, r->method))
			continue;
		if (r->prefix[n - 1] == '/' ? !strncmp(url, r->prefix, n) && url[n] : !strcmp(url, r->prefix)) {
			*tail = url + n;
			return r;
		}
	}
	return NULL;
}

static void client_address(struct MHD_Connection *conn, char *buf, size_t bufsz)
{
	const union MHD_ConnectionInfo *ci = MHD_get_connection_info(conn, MHD_CONNECTION_INFO_CLIENT_ADDRESS);
	snprintf(buf, bufsz, "?");
	if (!ci || !ci->client_addr)
		return;
	const struct sockaddr *sa = ci->client_addr;
	if (sa->sa_family == AF_INET)
		inet_ntop(AF_INET, &((const struct sockaddr_in *)sa)->sin_addr, buf, (socklen_t)bufsz);
	else if (sa->sa_family == AF_INET6)
		inet_ntop(AF_INET6, &((const struct sockaddr_in6 *)sa)->sin6_addr, buf, (socklen_t)bufsz);
}

/* The checks of server.h, on the first call for a request. MHD_YES to go
 * on (read the body, then the handler); otherwise a refusal is queued. */
static enum MHD_Result admit(web_request_t *req, bool *refused)
{
	*refused = true;
	web_server_t *srv = req->srv;
	bool is_api = !strncmp(req->url, "/api/", 5);
	bool reads = !strcmp(req->method, "GET") || !strcmp(req->method, "HEAD");
	if (!is_api) {
		if (!reads)
			return reply_error(req, 405, "method_not_allowed", "%s is not allowed on %.100s", req->method, req->url);
		*refused = false;
		return MHD_YES;
	}
	req->route = find_route(req->method, req->url, &req->tail);
	if (!req->route)
		return reply_error(req, 404, "not_found", "no API call %s %.100s (docs/web.md lists them)", req->method,
				   req->url);
	const char *cookie = MHD_lookup_connection_value(req->conn, MHD_COOKIE_KIND, COOKIE_NAME);
	if (!accounts_find_session(&srv->accounts, cookie, &req->session) && !srv->accounts.required) {
		/* No cookie on a listener without accounts: the anonymous user,
		 * who may read; changes need a session's CSRF token (below). */
		req->session = (web_session_t){ .role = srv->accounts.anonymous_role };
		snprintf(req->session.user, sizeof req->session.user, "anonymous");
	}
	if (req->route->role > req->session.role) {
		if (req->session.role == ROLE_NONE)
			return reply_error(req, 401, "not_logged_in", "log in first (this console has accounts)");
		return reply_error(req, 403, "permission_denied", "%s has the %s role; %s %s needs %s",
				   req->session.user, web_role_name(req->session.role), req->method, req->url,
				   web_role_name(req->route->role));
	}
	if (!reads) {
		const char *token = MHD_lookup_connection_value(req->conn, MHD_HEADER_KIND, "X-CSRF-Token");
		if (!token || !req->session.csrf[0] || !token_equal(token, req->session.csrf)) {
			log_action(req, req->url, "refused: no valid CSRF token");
			return reply_error(req, 403, "csrf_token", "this request lacks the session's X-CSRF-Token header; "
					   "reload the page (GET /api/session gives the token)");
		}
	}
	*refused = false;
	return MHD_YES;
}

/* One chunk of the body: an image into its memfd, anything else into memory. */
static void take_body(web_request_t *req, const char *data, size_t len)
{
	if (req->route && req->route->upload) {
		if (req->upload_too_large || req->upload_len + len > req->srv->cfg->max_upload) {
			req->upload_too_large = true;
			return;
		}
		if (req->upload_fd < 0)
			req->upload_fd = memfd_create("pitmill-web-upload", MFD_CLOEXEC);
		if (req->upload_fd < 0 || write(req->upload_fd, data, len) != (ssize_t)len) {
			req->upload_too_large = true;
			return;
		}
		req->upload_len += len;
		return;
	}
	if (req->body_len + len > MAX_BODY) {
		req->upload_too_large = true;
		return;
	}
	char *grown = realloc(req->body, req->body_len + len + 1);
	if (!grown) {
		req->upload_too_large = true;
		return;
	}
	memcpy(grown + req->body_len, data, len);
	req->body = grown;
	req->body_len += len;
	req->body[req->body_len] = 0;
}

typedef struct request_state {
	web_request_t req;
	bool answered;
} request_state_t;

static enum MHD_Result answer(void *cls, struct MHD_Connection *conn, const char *url, const char *method,
			      const char *version, const char *upload_data, size_t *upload_data_size, void **con_cls)
{
	request_state_t *st = *con_cls;
	if (!st) {
		st = calloc(1, sizeof *st);
		if (!st)
			return MHD_NO;
		*con_cls = st;
		st->req = (web_request_t){ .srv = cls, .conn = conn, .method = method, .url = url, .upload_fd = -1 };
		client_address(conn, st->req.addr, sizeof st->req.addr);
		bool refused;
		enum MHD_Result r = admit(&st->req, &refused);
		st->answered = refused;
		return r;
	}
	if (*upload_data_size) {
		if (!st->answered)
			take_body(&st->req, upload_data, *upload_data_size);
		*upload_data_size = 0;
		return MHD_YES;
	}
	if (st->answered)
		return MHD_YES;
	st->answered = true;
	web_request_t *req = &st->req;
	if (req->upload_too_large)
		return reply_error(req, 413, "too_large", "the %s is larger than pitmill-web takes (%zu bytes; see "
				   "--max-upload)", req->route && req->route->upload ? "image" : "request body",
				   req->route && req->route->upload ? req->srv->cfg->max_upload : (size_t)MAX_BODY);
	return req->route ? req->route->handler(req) : serve_static(req);
}

static void request_done(void *cls, struct MHD_Connection *conn, void **con_cls, enum MHD_RequestTerminationCode toe)
{
	request_state_t *st = *con_cls;
	if (!st)
		return;
	if (st->req.upload_fd >= 0)
		close(st->req.upload_fd);
	free(st->req.body);
	free(st);
	*con_cls = NULL;
}

/* ---------------------------------------------------------------- the listener */

/* HOST:PORT or [V6]:PORT into an address; loopback says whether only this
 * machine can reach it. */
static int parse_listen(const char *text, struct sockaddr_storage *ss, bool *loopback)
{
	_cleanup_free_ char *copy = strdup(text);
	if (!copy)
		return -ENOMEM;
	char *colon = strrchr(copy, ':');
	if (!colon || !colon[1])
		return -EINVAL;
	*colon = 0;
	char *host = copy;
	if (host[0] == '[' && host[strlen(host) - 1] == ']') {
		host++;
		host[strlen(host) - 1] = 0;
	}
	struct addrinfo hints = { .ai_socktype = SOCK_STREAM, .ai_flags = AI_PASSIVE | AI_NUMERICSERV }, *ai = NULL;
	if (getaddrinfo(*host ? host : NULL, colon + 1, &hints, &ai) != 0 || !ai)
		return -EINVAL;
	memcpy(ss, ai->ai_addr, ai->ai_addrlen);
	freeaddrinfo(ai);
	if (ss->ss_family == AF_INET)
		*loopback = (ntohl(((struct sockaddr_in *)ss)->sin_addr.s_addr) >> 24) == 127;
	else
		*loopback = IN6_IS_ADDR_LOOPBACK(&((struct sockaddr_in6 *)ss)->sin6_addr);
	return 0;
}

static void mhd_log(void *cls, const char *fmt, va_list ap)
{
	char msg[512];
	vsnprintf(msg, sizeof msg, fmt, ap);
	msg[strcspn(msg, "\n")] = 0;
	log_warning(0, "http: %s", msg);
}

/* What web_server_start made before it failed. */
static int start_failed(web_server_t *srv, int r)
{
	accounts_free(&srv->accounts);
	free(srv->tls_cert_pem);
	free(srv->tls_key_pem);
	return r;
}

int web_server_start(web_server_t *srv, const web_config_t *cfg)
{
	*srv = (web_server_t){ .cfg = cfg };
	struct sockaddr_storage ss;
	bool loopback;
	if (parse_listen(cfg->listen, &ss, &loopback) < 0) {
		fprintf(stderr, "pitmill-web: --listen '%s' is not HOST:PORT (127.0.0.1:8080, [::1]:8080, 0.0.0.0:8443)\n",
			cfg->listen);
		return -EINVAL;
	}
	if (!loopback && !cfg->users_file) {
		fprintf(stderr, "pitmill-web: --listen %s can be reached from other machines: give --users FILE "
			"(accounts are required beyond localhost; see pitmill-web(8))\n", cfg->listen);
		return -EPERM;
	}
	int r = accounts_load(&srv->accounts, cfg->users_file, cfg->anonymous_role);
	if (r < 0)
		return start_failed(srv, r);
	if (cfg->tls_cert) {
		size_t len;
		r = read_file_full(cfg->tls_cert, 1 << 20, &srv->tls_cert_pem, &len);
		if (r == 0)
			r = read_file_full(cfg->tls_key, 1 << 20, &srv->tls_key_pem, &len);
		if (r < 0) {
			fprintf(stderr, "pitmill-web: cannot read the TLS certificate %s or key %s: %s\n", cfg->tls_cert,
				cfg->tls_key, strerror(-r));
			return start_failed(srv, r);
		}
		if (MHD_is_feature_supported(MHD_FEATURE_TLS) != MHD_YES) {
			fprintf(stderr, "pitmill-web: this libmicrohttpd was built without TLS; drop --tls-cert\n");
			return start_failed(srv, -EOPNOTSUPP);
		}
		srv->tls = true;
	}
	r = watcher_start(&srv->watcher, cfg);
	if (r < 0)
		return start_failed(srv, r);
	r = jog_holder_start(&srv->jog, cfg->socket_path);
	if (r < 0) {
		watcher_stop(&srv->watcher);
		watcher_free(&srv->watcher);
		return start_failed(srv, r);
	}
	unsigned flags = MHD_USE_THREAD_PER_CONNECTION | MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_ERROR_LOG |
			 (ss.ss_family == AF_INET6 ? MHD_USE_IPv6 : 0) | (srv->tls ? MHD_USE_TLS : 0);
	struct MHD_OptionItem tls_options[] = {
		{ MHD_OPTION_HTTPS_MEM_CERT, 0, srv->tls_cert_pem }, { MHD_OPTION_HTTPS_MEM_KEY, 0, srv->tls_key_pem }, { MHD_OPTION_END, 0, NULL },
	};
	srv->mhd = MHD_start_daemon(flags, 0, NULL, NULL, answer, srv, MHD_OPTION_EXTERNAL_LOGGER, mhd_log, NULL, MHD_OPTION_SOCK_ADDR, (struct sockaddr *)&ss,
				    MHD_OPTION_NOTIFY_COMPLETED, request_done, NULL, MHD_OPTION_CONNECTION_LIMIT, 64u,
				    MHD_OPTION_CONNECTION_TIMEOUT, 120u, MHD_OPTION_THREAD_STACK_SIZE, (size_t)(512u << 10),
				    MHD_OPTION_ARRAY,
				    srv->tls ? tls_options : &tls_options[2], MHD_OPTION_END);
	if (!srv->mhd) {
		fprintf(stderr, "pitmill-web: cannot listen on %s (in use, or not an address of this machine?)\n",
			cfg->listen);
		jog_holder_stop(&srv->jog);
		watcher_stop(&srv->watcher);
		watcher_free(&srv->watcher);
		return start_failed(srv, -EADDRINUSE);
	}
	log_info("listening on %s://%s (%s; daemon socket %s; page from %s)", srv->tls ? "https" : "http", cfg->listen,
		 srv->accounts.required ? "accounts required" : "no accounts: anonymous", cfg->socket_path,
		 cfg->static_dir);
	return 0;
}

void web_server_stop(web_server_t *srv)
{
	watcher_stop(&srv->watcher);   /* streams end: their threads can be joined */
	MHD_stop_daemon(srv->mhd);
	jog_holder_stop(&srv->jog);    /* a jog still running ends with its connection */
	watcher_free(&srv->watcher);
	accounts_free(&srv->accounts);
	free(srv->tls_cert_pem);
	free(srv->tls_key_pem);
}
