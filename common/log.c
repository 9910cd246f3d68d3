/*
 * log.c — see log.h. The journal detection is the JOURNAL_STREAM variable
 * systemd sets for services whose stderr is connected to the journal,
 * checked against stderr itself: a child that inherited the variable but
 * writes to a file is not the journal.
 */
#include "common/log.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

static enum log_level max_level = LOG_LEVEL_INFO;
static const char *ident = "pitmill";
static bool timestamps;

void log_set_timestamps(bool on) { timestamps = on; }

bool log_stderr_is_journal(void)
{
	const char *e = getenv("JOURNAL_STREAM");
	unsigned long long dev, ino;
	struct stat st;
	if (!e || sscanf(e, "%llu:%llu", &dev, &ino) != 2 || fstat(STDERR_FILENO, &st) < 0)
		return false;
	return (unsigned long long)st.st_dev == dev && (unsigned long long)st.st_ino == ino;
}

static void timestamp(char *buf, size_t bufsz)
{
	struct timespec ts;
	struct tm tm;
	clock_gettime(CLOCK_REALTIME, &ts);
	localtime_r(&ts.tv_sec, &tm);
	size_t n = strftime(buf, bufsz, "%Y-%m-%d %H:%M:%S", &tm);
	snprintf(buf + n, bufsz - n, ".%03ld ", ts.tv_nsec / 1000000);
}

void log_set_max_level(enum log_level level) { max_level = level; }
void log_set_ident(const char *name) { ident = name; }

static void log_line(enum log_level level, const char *msg)
{
	static const char *const words[] = { [LOG_LEVEL_ERR] = "error", [LOG_LEVEL_WARNING] = "warning",
		[LOG_LEVEL_NOTICE] = "notice", [LOG_LEVEL_INFO] = "info", [LOG_LEVEL_DEBUG] = "debug" };
	static int to_journal = -1;
	if (to_journal < 0)
		to_journal = log_stderr_is_journal();
	char when[48] = "";
	if (timestamps && !to_journal)
		timestamp(when, sizeof when);
	if (to_journal)
		fprintf(stderr, "<%d>%s\n", (int)level, msg);
	else
		fprintf(stderr, "%s%s: %s: %s\n", when, ident, words[level], msg);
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
