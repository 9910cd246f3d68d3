/*
 * config.h — pitmilld's configuration, /etc/pitmill/pitmill.conf (INI).
 *
 *   [daemon]   socket, spool, submit_group, operator_group, limits
 *   [machine]  handed to the mill driver key by key (mill_config_set)
 *   [spindle]  handed to the spindle driver key by key
 *   [job]      defaults for submitted jobs, approval and autostart
 *   [hooks]    programs run on job and machine events (daemon/hooks.h)
 *
 * Loading validates everything and fails on the first bad value with a
 * message naming the file, line, key, value and what is allowed; a reload
 * (SIGHUP) that fails keeps the running configuration. The sections the
 * daemon forwards are kept as ordered key/value lists so the driver that
 * owns them does the checking; [spindle] is checked at load already.
 */
#ifndef PITMILL_DAEMON_CONFIG_H
#define PITMILL_DAEMON_CONFIG_H

#include "daemon/hooks.h"
#include "daemon/params.h"
#include "drivers/spindle.h"

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <sys/types.h>

#define PITMILL_DEFAULT_CONFIG PITMILL_SYSCONFDIR "/pitmill.conf"
#define PITMILL_DEFAULT_SOCKET "/run/pitmill/pitmill.sock"
#define PITMILL_DEFAULT_SPOOL "/var/lib/pitmill"

typedef struct config_pair {
	char *key, *value;
	unsigned line;
} config_pair_t;

typedef struct config_section {
	config_pair_t *pairs;
	size_t n;
} config_section_t;

typedef struct daemon_config {
	char *socket_path;
	char *spool_dir;
	char *submit_group, *operator_group;   /* "" = nobody but root and the daemon's user */
	gid_t submit_gid, operator_gid;
	bool has_submit_gid, has_operator_gid;

	unsigned max_clients;
	uint64_t max_line, max_inline_line;    /* bytes per request line */
	uint64_t max_output;                   /* bytes buffered for one client before it is dropped */
	uint64_t max_image;                    /* bytes of a source image */
	uint64_t max_queued;                   /* jobs not yet finished */
	uint64_t planner_address_space;        /* RLIMIT_AS of the planner child, bytes */
	uint64_t planner_cpu_seconds;          /* RLIMIT_CPU */
	uint64_t planner_timeout_usec;         /* wall clock */
	uint64_t keep_finished_usec;           /* finished jobs are removed after this */

	job_params_t job;                      /* [job] plan defaults */
	bool approval_required, autostart;

	config_section_t machine, spindle;
	spindle_config_t spindle_cfg;          /* [spindle], checked at load */
	hooks_config_t hooks;                  /* [hooks] */
} daemon_config_t;

void config_init(daemon_config_t *cfg);
void config_free(daemon_config_t *cfg);
/* Loads `path`. A missing file is an error only when `must_exist`. */
int config_load(daemon_config_t *cfg, const char *path, bool must_exist, char *err, size_t errsz);

#endif
