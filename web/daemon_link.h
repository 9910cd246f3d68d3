/*
 * daemon_link.h — pitmill-web's connection to pitmilld's Unix socket.
 *
 * pitmill-web is one more client of the protocol (docs/protocol.md): it
 * decides nothing about jobs or the machine, it forwards. Each HTTP request
 * that needs the daemon opens its own connection, sends one command and
 * closes (a Unix-socket connect and the hello cost well under a
 * millisecond), so no web session ever waits behind another's request and
 * a daemon restart costs nothing but that one request. The event stream
 * has a long-lived connection of its own (web/watcher.h).
 *
 * Every wait has a deadline: a web request must never hang on a wedged
 * daemon. Safe to use from any thread (a link belongs to one thread).
 */
#ifndef PITMILL_WEB_DAEMON_LINK_H
#define PITMILL_WEB_DAEMON_LINK_H

#include "protocol/frame.h"

#include <jansson.h>

typedef struct daemon_link {
	int fd;
	frame_reader_t in;
	json_int_t next_id;
	json_t *hello;   /* the daemon's greeting: version, limits, this connection's roles */
} daemon_link_t;

/* pitmilld answers from one loop that never blocks; this long means wedged. */
#define DAEMON_LINK_TIMEOUT_MS 20000

/* Connects and reads the hello. 0, or a negative errno (-ENOENT,
 * -ECONNREFUSED: no daemon; -EACCES: no permission on the socket;
 * -EBADMSG: the peer did not greet like pitmilld). */
int daemon_link_open(daemon_link_t *l, const char *socket_path);
void daemon_link_close(daemon_link_t *l);

/* Sends one request (args stolen, may be NULL; pass_fd -1 for none) and
 * waits for its reply. Events that arrive meanwhile are handed to
 * on_event (which takes ownership) or dropped if it is NULL. */
int daemon_link_call(daemon_link_t *l, const char *cmd, json_t *args, int pass_fd, void (*on_event)(json_t *event, void *userdata),
		     void *userdata, json_t **reply);
/* The next message of any kind within timeout_ms (-ETIMEDOUT), or
 * -ECONNRESET when the daemon closed the connection. */
int daemon_link_next(daemon_link_t *l, int timeout_ms, json_t **msg);

/* One command on a connection of its own: open, call, close. */
int daemon_link_once(const char *socket_path, const char *cmd, json_t *args, int pass_fd, json_t **reply);

/* A reply's error code, or NULL for an ok reply. */
const char *daemon_reply_error_code(const json_t *reply);

#endif
