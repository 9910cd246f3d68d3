/*
 * daemon_conn.h — the client side of the protocol: connect to pitmilld,
 * send a request (with a passed descriptor if any), and read replies and
 * events. Blocking, one connection per command: the client has nothing
 * else to do while it waits.
 *
 * The socket is --socket, else $PITMILL_SOCKET, else the default path.
 */
#ifndef PITMILL_CLIENT_DAEMON_CONN_H
#define PITMILL_CLIENT_DAEMON_CONN_H

#include "protocol/frame.h"

#include <jansson.h>
#include <stdbool.h>

typedef struct daemon_conn {
	int fd;
	frame_reader_t in;
	json_int_t next_id;
	json_t *hello;
	json_t *pending_events;   /* events read while waiting for a reply */
} daemon_conn_t;

/* Returns 0, or an exit status (EXIT_NO_DAEMON) after printing why. */
int daemon_conn_open(daemon_conn_t *c, const char *socket_path);
void daemon_conn_close(daemon_conn_t *c);

/* Sends cmd with args (stolen, may be NULL) and waits for its reply. Events
 * that arrive first are kept for daemon_conn_next_event(). Returns 0 with
 * the reply (ok or not), or a negative errno (*reply NULL) if the
 * connection failed, the reply was not JSON (-EBADMSG) or did not come
 * within a minute (-ETIMEDOUT). */
int daemon_conn_call(daemon_conn_t *c, const char *cmd, json_t *args, int pass_fd, json_t **reply);
/* The next event: -ETIMEDOUT after timeout_ms (-1 = wait forever), -EINTR
 * when interrupted by a signal, -ECONNRESET when the daemon went away. */
int daemon_conn_next_event(daemon_conn_t *c, int timeout_ms, json_t **event);

/* For a failed call (a negative errno from the calls above): prints why
 * and returns the exit status (EXIT_NO_DAEMON for a lost connection). */
int daemon_conn_report_lost(int error, const char *cmd);
/* For a failed reply: prints "pitmill: CODE: message" and returns the exit
 * status (EXIT_DENIED for permission_denied, else EXIT_FAILED). */
int daemon_conn_report_error(const json_t *reply);

#endif
