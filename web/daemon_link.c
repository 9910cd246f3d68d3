/*
 * daemon_link.c — see daemon_link.h.
 */
#include "web/daemon_link.h"
#include "common/macro.h"
#include "web/clock.h"
#include "protocol/message.h"

#include <poll.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <time.h>

int daemon_link_open(daemon_link_t *l, const char *socket_path)
{
	*l = (daemon_link_t){ .fd = -1, .next_id = 1 };
	struct sockaddr_un sa = { .sun_family = AF_UNIX };
	if (strlen(socket_path) >= sizeof sa.sun_path)
		return -ENAMETOOLONG;
	strcpy(sa.sun_path, socket_path);
	l->fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
	if (l->fd < 0)
		return negative_errno();
	/* Replies carry whole previews (base64 PNGs): no small bound on reads. */
	frame_reader_init(&l->in, 1u << 30, 1u << 30);
	if (connect(l->fd, (struct sockaddr *)&sa, sizeof sa) < 0) {
		int r = negative_errno();
		daemon_link_close(l);
		return r;
	}
	json_t *hello = NULL;
	int r = daemon_link_next(l, DAEMON_LINK_TIMEOUT_MS, &hello);
	const char *class = json_string_value(json_object_get(hello, "class"));
	if (r == 0 && (!class || strcmp(class, "hello"))) {
		/* busy (max_clients) arrives as an error instead of the hello */
		const char *code = daemon_reply_error_code(hello);
		r = code && !strcmp(code, PROTO_E_BUSY) ? -EBUSY : -EBADMSG;
	}
	if (r < 0) {
		json_decref(hello);
		daemon_link_close(l);
		return r;
	}
	l->hello = hello;
	return 0;
}

void daemon_link_close(daemon_link_t *l)
{
	if (l->fd >= 0)
		close(l->fd);
	frame_reader_free(&l->in);
	json_decref(l->hello);
	*l = (daemon_link_t){ .fd = -1 };
}

int daemon_link_next(daemon_link_t *l, int timeout_ms, json_t **msg)
{
	*msg = NULL;
	long long deadline = now_ms() + timeout_ms;
	for (;;) {
		char *line;
		size_t len;
		int r = frame_next_line(&l->in, &line, &len);
		if (r < 0)
			return r;
		if (r == 1 && len > 0) {
			*msg = json_loadb(line, len, 0, NULL);
			return *msg ? 0 : -EBADMSG;
		}
		if (r == 1)
			continue;
		/* timeout 0 still reads what has arrived */
		long long left = MAX(0, deadline - now_ms());
		struct pollfd p = { .fd = l->fd, .events = POLLIN };
		r = poll(&p, 1, (int)left);
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0)
			return negative_errno();
		if (r == 0)
			return -ETIMEDOUT;
		r = frame_read(&l->in, l->fd);
		if (r == 0)
			return -ECONNRESET;
		if (r < 0 && r != -EAGAIN && r != -EINTR)
			return r;
	}
}

int daemon_link_call(daemon_link_t *l, const char *cmd, json_t *args, int pass_fd, void (*on_event)(json_t *event, void *userdata),
		     void *userdata, json_t **reply)
{
	*reply = NULL;
	json_int_t id = l->next_id++;
	_cleanup_free_ char *line = proto_encode_request(id, cmd, args);
	if (!line)
		return -ENOMEM;
	int r = frame_send_fds(l->fd, line, strlen(line), &pass_fd, pass_fd >= 0 ? 1 : 0);
	if (r < 0)
		return r;
	for (;;) {
		json_t *msg;
		r = daemon_link_next(l, DAEMON_LINK_TIMEOUT_MS, &msg);
		if (r < 0)
			return r;
		json_t *mid = json_object_get(msg, "id");
		bool is_event = json_object_get(msg, "class") != NULL;
		/* An error with id null is the daemon's answer to a line it could
		 * not read: ours, since this link has one request outstanding. */
		if (!is_event && (!json_is_integer(mid) || json_integer_value(mid) == id)) {
			*reply = msg;
			return 0;
		}
		if (is_event && on_event)
			on_event(msg, userdata);
		else
			json_decref(msg);
	}
}

int daemon_link_once(const char *socket_path, const char *cmd, json_t *args, int pass_fd, json_t **reply)
{
	daemon_link_t l;
	*reply = NULL;
	int r = daemon_link_open(&l, socket_path);
	if (r < 0) {
		json_decref(args);
		return r;
	}
	r = daemon_link_call(&l, cmd, args, pass_fd, NULL, NULL, reply);
	daemon_link_close(&l);
	return r;
}

const char *daemon_reply_error_code(const json_t *reply)
{
	if (json_is_true(json_object_get(reply, "ok")))
		return NULL;
	const char *code = json_string_value(json_object_get(json_object_get(reply, "error"), "code"));
	return code ? code : "error";
}
