/*
 * commands_machine.h — the protocol's commands for the machine between
 * jobs (`ready`, `machine`), in their own file beside commands.c.
 */
#ifndef PITMILL_DAEMON_COMMANDS_MACHINE_H
#define PITMILL_DAEMON_COMMANDS_MACHINE_H

#include "daemon/server.h"

/* Handles the request if it is one of these commands (true), else false. */
bool commands_machine_dispatch(daemon_t *d, client_t *c, const proto_request_t *req);
/* The client is being freed: a request it made finishes unheard. */
void commands_machine_client_gone(daemon_t *d, client_t *c);

#endif
