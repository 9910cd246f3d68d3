/*
 * session.c — the machine session (see session.h). This build has no mill
 * driver yet (drivers/mill.c), so the machine is always offline: planned
 * jobs wait, and commands that need the machine say why they cannot run.
 */
#include "daemon/session.h"
#include "common/macro.h"

#include <stdio.h>

int session_new(daemon_t *d, session_t **ret)
{
	*ret = NULL;
	return 0;
}

void session_free(session_t *m) {}
void session_reconfigure(daemon_t *d) {}
void session_start_next(daemon_t *d, job_t *job, bool operator) {}

static int no_machine(char *err, size_t errsz)
{
	snprintf(err, errsz, "this build of pitmilld has no mill driver; the machine is offline");
	return -ENODEV;
}

int session_hold(daemon_t *d, char *err, size_t errsz) { return no_machine(err, errsz); }
int session_resume(daemon_t *d, char *err, size_t errsz) { return no_machine(err, errsz); }
int session_restart(daemon_t *d, job_t *job, char *err, size_t errsz) { return no_machine(err, errsz); }
int session_cancel(daemon_t *d, char *err, size_t errsz) { return no_machine(err, errsz); }
bool session_shutdown(daemon_t *d) { return true; }

json_t *session_status_json(daemon_t *d)
{
	return json_pack("{s:s,s:s}", "state", "offline", "driver", "none");
}
