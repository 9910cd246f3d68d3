/*
 * log.c — see log.h. The journal detection is the JOURNAL_STREAM variable
 * systemd sets for services whose stderr is connected to the journal.
 */
#include "common/log.h"

#include <stdarg.h>
#include <string.h>
#include <time.h>

static enum log_level max_level = LOG_LEVEL_INFO;
static const char *ident = "pitmill";

void log_set_max_level(enum log_level level) { max_level = level; }
void log_set_ident(const char *name) { ident = name; }

static void log_line(enum log_level level, const char *msg)
{
	static const char *const words[] = { [LOG_LEVEL_ERR] = "error", [LOG_LEVEL_WARNING] = "warning",
		[LOG_LEVEL_NOTICE] = "notice", [LOG_LEVEL_INFO] = "info", [LOG_LEVEL_DEBUG] = "debug" };
	if (getenv("JOURNAL_STREAM"))
		fprintf(stderr, "<%d>%s\n", (int)level, msg);
	else
		fprintf(stderr, "%s: %s: %s\n", ident, words[level], msg);
}

int log_at(enum log_level level, int error, const char *fmt, ...)
{
	if (level > max_level)
		return error;
	int saved = errno;
	char msg[2048];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(msg, sizeof msg, fmt, ap);
	va_end(ap);
	log_line(level, msg);
	errno = saved;
	return error;
}

void log_ratelimited(log_ratelimit_t *rl, enum log_level level, const char *fmt, ...)
{
	if (level > max_level)
		return;
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	unsigned long long now = (unsigned long long)ts.tv_sec * 1000000 + (unsigned long long)ts.tv_nsec / 1000;
	if (now - rl->window_start_usec >= LOG_RATELIMIT_INTERVAL_USEC) {
		rl->window_start_usec = now;
		rl->passed = 0;
	}
	if (rl->passed >= LOG_RATELIMIT_BURST) {
		rl->suppressed++;
		return;
	}
	rl->passed++;
	int saved = errno;
	char msg[2048];
	va_list ap;
	va_start(ap, fmt);
	int n = vsnprintf(msg, sizeof msg, fmt, ap);
	va_end(ap);
	if (rl->suppressed > 0 && n >= 0 && (size_t)n < sizeof msg)
		snprintf(msg + n, sizeof msg - (size_t)n, " (%u similar messages suppressed before this one)",
			 rl->suppressed);
	rl->suppressed = 0;
	log_line(level, msg);
	errno = saved;
}
