/*
 * log.h — levelled logging to stderr.
 *
 * Under systemd stderr goes to the journal, which understands the "<N>"
 * syslog prefix; on a terminal the prefix is a word instead, after the
 * local time when the program asks for timestamps (pitmilld does). Every program
 * (daemon, client, simulator) logs through here so the format is one thing.
 */
#ifndef PITMILL_COMMON_LOG_H
#define PITMILL_COMMON_LOG_H

#include "common/macro.h"

#include <stdbool.h>

enum log_level { LOG_LEVEL_ERR = 3, LOG_LEVEL_WARNING = 4, LOG_LEVEL_NOTICE = 5,
                 LOG_LEVEL_INFO = 6, LOG_LEVEL_DEBUG = 7 };

void log_set_max_level(enum log_level level);
void log_set_ident(const char *ident);
/* Whether stderr is the journal: JOURNAL_STREAM names stderr's device and
 * inode (systemd sets it for a service whose stderr goes to the journal). */
bool log_stderr_is_journal(void);
/* Prefix every line with the local time ("2026-12-20 11:55:02.123"):
 * for a daemon whose stderr is a file or a terminal, not the journal. */
void log_set_timestamps(bool on);
/* Logs and returns `error` (a negative errno) so callers can `return log_error(r, ...)`. */
int log_at(enum log_level level, int error, const char *fmt, ...) _printf_(3, 4);

/* A limiter for messages a peer can cause at will (a client's bad
 * requests): at most LOG_RATELIMIT_BURST of them pass per
 * LOG_RATELIMIT_INTERVAL_USEC; the first to pass after a quiet spell says
 * how many were left out. Zero-initialised, it is ready. */
#define LOG_RATELIMIT_BURST 20
#define LOG_RATELIMIT_INTERVAL_USEC (10 * 1000000ull)
typedef struct log_ratelimit {
	unsigned long long window_start_usec;
	unsigned passed, suppressed;
} log_ratelimit_t;
void log_ratelimited(log_ratelimit_t *rl, enum log_level level, const char *fmt, ...) _printf_(3, 4);

#define log_error(r, ...)   log_at(LOG_LEVEL_ERR, (r), __VA_ARGS__)
#define log_warning(r, ...) log_at(LOG_LEVEL_WARNING, (r), __VA_ARGS__)
#define log_notice(...)     log_at(LOG_LEVEL_NOTICE, 0, __VA_ARGS__)
#define log_info(...)       log_at(LOG_LEVEL_INFO, 0, __VA_ARGS__)
#define log_debug(...)      log_at(LOG_LEVEL_DEBUG, 0, __VA_ARGS__)

#endif
