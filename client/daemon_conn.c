/*
 * daemon_conn.c — see daemon_conn.h.
 */
#include "client/daemon_conn.h"
#include "client/commands.h"
#include "common/macro.h"
#include "daemon/config.h"
#include "protocol/message.h"

#include <poll.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>

int daemon_conn_open(daemon_conn_t *c, const char *socket_path)
{
	*c = (daemon_conn_t){ .fd = -1, .next_id = 1 };
	if (!socket_path)
		socket_path = getenv("PITMILL_SOCKET");
	if (!socket_path || !*socket_path)
		socket_path = PITMILL_DEFAULT_SOCKET;
	struct sockaddr_un sa = { .sun_family = AF_UNIX };
	if (strlen(socket_path) >= sizeof sa.sun_path) {
		fprintf(stderr, "pitmill: socket path %s is too long\n", socket_path);
		return EXIT_USAGE;
	}
	strcpy(sa.sun_path, socket_path);
	c->fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
	if (c->fd < 0 || connect(c->fd, (struct sockaddr *)&sa, sizeof sa) < 0) {
		fprintf(stderr, "pitmill: cannot reach pitmilld at %s: %s%s\n", socket_path, strerror(errno),
			errno == EACCES ? " (are you in the pitmill group?)"
					: errno == ENOENT || errno == ECONNREFUSED ? " (is pitmilld running? see --socket)"
										   : "");
		return EXIT_NO_DAEMON;
	}
	/* The client's own reads are unbounded in practice: previews are large. */
	frame_reader_init(&c->in, 1u << 30, 1u << 30);
	c->pending_events = json_array();
	json_t *hello = NULL;
	int r = daemon_conn_next_event(c, 10000, &hello);
	if (r < 0 || !json_is_string(json_object_get(hello, "class")) ||
	    strcmp(json_string_value(json_object_get(hello, "class")), "hello")) {
		json_t *err = json_object_get(hello, "error");
		fprintf(stderr, "pitmill: pitmilld at %s did not greet: %s\n", socket_path,
			err ? json_string_value(json_object_get(err, "message")) : r < 0 ? strerror(-r) : "unexpected message");
		json_decref(hello);
		return EXIT_NO_DAEMON;
	}
	c->hello = hello;
	return 0;
}

void daemon_conn_close(daemon_conn_t *c)
{
	if (c->fd >= 0)
		close(c->fd);
	frame_reader_free(&c->in);
	json_decref(c->hello);
	json_decref(c->pending_events);
	*c = (daemon_conn_t){ .fd = -1 };
}

/* The next message of any kind (hello, reply, event). */
static int next_message(daemon_conn_t *c, int timeout_ms, json_t **ret)
{
	for (;;) {
		char *line;
		size_t len;
		int r = frame_next_line(&c->in, &line, &len);
		if (r < 0)
			return r;
		if (r == 1) {
			if (len == 0)
				continue;
			*ret = json_loadb(line, len, 0, NULL);
			if (!*ret)
				return -EBADMSG;
			return 0;
		}
		struct pollfd p = { .fd = c->fd, .events = POLLIN };
		r = poll(&p, 1, timeout_ms);
		if (r < 0)
			return negative_errno();
		if (r == 0)
			return -ETIMEDOUT;
		r = frame_read(&c->in, c->fd);
		if (r == -EAGAIN)
			continue;
		if (r < 0)
			return r;
		if (r == 0)
			return -ECONNRESET;
	}
}

/* pitmilld answers from one event loop that never blocks: a reply that
 * takes this long means a wedged daemon, not a busy one. */
#define REPLY_TIMEOUT_MS 60000

int daemon_conn_call(daemon_conn_t *c, const char *cmd, json_t *args, int pass_fd, json_t **reply)
{
	*reply = NULL;
	json_int_t id = c->next_id++;
	_cleanup_free_ char *line = proto_encode_request(id, cmd, args);
	if (!line)
		return -ENOMEM;
	int r = frame_send_fds(c->fd, line, strlen(line), &pass_fd, pass_fd >= 0 ? 1 : 0);
	if (r < 0)
		return r;
	for (;;) {
		json_t *msg;
		r = next_message(c, REPLY_TIMEOUT_MS, &msg);
		if (r == -EINTR)
			continue;
		if (r < 0)
			return r;
		json_t *mid = json_object_get(msg, "id");
		if (json_is_integer(mid) && json_integer_value(mid) == id) {
			*reply = msg;
			return 0;
		}
		if (json_object_get(msg, "ok") && !json_is_integer(mid)) {
			/* An error the daemon could not tie to a request (id null):
			 * ours, since we have one request outstanding. */
			*reply = msg;
			return 0;
		}
		json_array_append_new(c->pending_events, msg);
	}
}

int daemon_conn_next_event(daemon_conn_t *c, int timeout_ms, json_t **event)
{
	if (json_array_size(c->pending_events) > 0) {
		*event = json_incref(json_array_get(c->pending_events, 0));
		json_array_remove(c->pending_events, 0);
		return 0;
	}
	return next_message(c, timeout_ms, event);
}

int daemon_conn_report_lost(int error, const char *cmd)
{
	if (error == -ETIMEDOUT) {
		fprintf(stderr, "pitmill: pitmilld did not answer %s within %d s; it may be wedged (see journalctl -u "
			"pitmilld)\n", cmd, REPLY_TIMEOUT_MS / 1000);
		return EXIT_FAILED;
	}
	if (error == -EBADMSG) {
		fprintf(stderr, "pitmill: pitmilld sent a message that is not JSON (in reply to %s); is that really "
			"pitmilld on the socket?\n", cmd);
		return EXIT_FAILED;
	}
	fprintf(stderr, "pitmill: lost the connection to pitmilld: %s\n", strerror(-error));
	return EXIT_NO_DAEMON;
}

int daemon_conn_report_error(const json_t *reply)
{
	json_t *e = json_object_get(reply, "error");
	const char *code = json_string_value(json_object_get(e, "code"));
	const char *msg = json_string_value(json_object_get(e, "message"));
	fprintf(stderr, "pitmill: %s: %s\n", code ? code : "error", msg ? msg : "(no message)");
	return code && !strcmp(code, "permission_denied") ? EXIT_DENIED : EXIT_FAILED;
}
