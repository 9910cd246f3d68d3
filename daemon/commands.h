/*
 * commands.h — the protocol's commands, one handler each (commands.c).
 *
 * The table in commands.c says which role a command needs; dispatch checks
 * it against the client's credentials before the handler runs, logs every
 * command with the caller's uid, and answers exactly once.
 */
#ifndef PITMILL_DAEMON_COMMANDS_H
#define PITMILL_DAEMON_COMMANDS_H

#include "daemon/server.h"

void commands_dispatch(daemon_t *d, client_t *c, const proto_request_t *req);

#endif
