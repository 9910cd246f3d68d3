/*
 * hooks.h — programs the operator names in pitmill.conf's [hooks] section,
 * run when something happens to a job or the machine overnight: a text
 * message, a light, a log shipped elsewhere.
 *
 *   [hooks]
 *   completed    = /usr/local/bin/pitmill-notify
 *   failed       = ...
 *   stopped      = ...
 *   alarm        = ...
 *   disconnected = ...
 *   timeout      = 30s
 *
 * A hook runs as `PROGRAM JOB STATE EVENT REASON` (JOB is "-" when no job
 * was on the machine), without a shell, in its own process group, with
 * stdin from /dev/null and stdout/stderr into pitmilld's log line by line.
 * It never delays the daemon: it is started and watched on the loop, and
 * the whole process group is killed when it outlives `timeout`.
 */
#ifndef PITMILL_DAEMON_HOOKS_H
#define PITMILL_DAEMON_HOOKS_H

#include "daemon/job.h"

#include <stddef.h>
#include <stdint.h>
#include <systemd/sd-event.h>

typedef enum hook_event {
	HOOK_COMPLETED,
	HOOK_FAILED,
	HOOK_STOPPED,
	HOOK_ALARM,
	HOOK_DISCONNECTED,
	_HOOK_EVENT_MAX,
} hook_event_t;

typedef struct hooks_config {
	char *program[_HOOK_EVENT_MAX];  /* absolute paths; NULL = none */
	uint64_t timeout_usec;
} hooks_config_t;

void hooks_config_init(hooks_config_t *hc);
void hooks_config_free(hooks_config_t *hc);
/* One [hooks] key; a bad one fills msg (key, value, what is allowed). */
int hooks_config_set(hooks_config_t *hc, const char *key, const char *value, char *msg, size_t msgsz);

/* Starts the program configured for `ev`, if any. `job` is 0 for none.
 * Failing to start is logged, never fatal. */
int hooks_run(sd_event *e, const hooks_config_t *hc, hook_event_t ev, unsigned job, const char *state,
	      const char *reason);

/* Hooks started and not finished yet (pitmilld waits for them to exit). */
unsigned hooks_running(void);

/* A job entered its state: runs the completed, failed or stopped hook. */
void hooks_job_changed(sd_event *e, const hooks_config_t *hc, const job_t *job);

#endif
