/*
 * server.h — the Unix stream socket and its clients.
 *
 * The listening socket comes from systemd (socket activation, sd_listen_fds)
 * or is created here with mode 0660 and the submit group. Each client is
 * an io source on the loop with a line reader and a buffered writer
 * (protocol/frame.h): requests are read as they arrive, replies and events
 * are queued and written when the socket can take them, so a client that
 * stops reading only fills its own buffer — and is dropped when that buffer
 * passes max_output. Credentials come from SO_PEERCRED and SO_PEERGROUPS at
 * accept time and decide each client's roles.
 */
#ifndef PITMILL_DAEMON_SERVER_H
#define PITMILL_DAEMON_SERVER_H

#include "common/log.h"
#include "daemon/daemon.h"
#include "protocol/frame.h"
#include "protocol/message.h"

#include <stdbool.h>
#include <sys/types.h>

typedef struct client {
	server_t *server;
	unsigned serial;              /* for the log */
	int fd;
	sd_event_source *io;
	sd_event_source *backlog_source; /* a turn for lines read but not served yet */
	frame_reader_t in;
	frame_writer_t out;
	uid_t uid;
	gid_t gid;
	pid_t pid;
	gid_t *groups;                /* supplementary groups */
	size_t n_groups;
	bool watching;
	bool backlog;                 /* complete lines wait in `in` for the next turn */
	unsigned replies_awaiting_disk; /* client_reply_durable's, not sent yet */
	bool closing;                 /* close once the output is written */
	bool dead;                    /* dropped: freed by the server's reaper */
	struct client *next;
} client_t;

int server_new(daemon_t *d, server_t **ret);
void server_free(server_t *s);
/* Applies changed limits (reload). */
void server_reconfigure(server_t *s);
size_t server_count_clients(const server_t *s);

/* Queue a line (stolen, may be NULL = out of memory) for one client. */
void client_send(client_t *c, char *line);
void client_reply(client_t *c, const json_t *id, json_t *fields);
/* A reply that acknowledges a change: sent once every state write queued
 * so far is on disk (durable.h), and the client's next request waits for
 * it. At once when nothing is queued. */
void client_reply_durable(client_t *c, const json_t *id, json_t *fields);
void client_error(client_t *c, const json_t *id, const char *code, const char *fmt, ...) _printf_(4, 5);
/* Logs what a client did wrong, "client N (uid U): ...", through a limiter
 * the whole server shares (common/log.h): a client that repeats a bad
 * request cannot flood the journal. */
void client_log_refusal(client_t *c, enum log_level level, const char *fmt, ...) _printf_(3, 4);
/* Sends a line to every watching client. */
void server_broadcast(server_t *s, const char *line);
/* A passed descriptor from this client, or -1. */
int client_take_fd(client_t *c);
/* How many descriptors came with the request being handled. */
size_t client_line_fds(const client_t *c);
/* The members of the hello: version, server, limits, uid, roles. */
json_t *client_hello_fields(client_t *c);

/* Roles: operators may also submit and watch. */
bool client_may_operate(const client_t *c, const daemon_config_t *cfg);
bool client_may_submit(const client_t *c, const daemon_config_t *cfg);

#endif
