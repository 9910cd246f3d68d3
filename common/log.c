/*
 * log.c — see log.h. The journal detection is the JOURNAL_STREAM variable
 * systemd sets for services whose stderr is connected to the journal.
 */
#include "common/log.h"

#include <stdarg.h>
#include <string.h>

static enum log_level max_level = LOG_LEVEL_INFO;
static const char *ident = "pitmill";

void log_set_max_level(enum log_level level) { max_level = level; }
void log_set_ident(const char *name) { ident = name; }

int log_at(enum log_level level, int error, const char *fmt, ...)
{
	static const char *const words[] = { [LOG_LEVEL_ERR] = "error", [LOG_LEVEL_WARNING] = "warning",
		[LOG_LEVEL_NOTICE] = "notice", [LOG_LEVEL_INFO] = "info", [LOG_LEVEL_DEBUG] = "debug" };
	if (level > max_level)
		return error;
	int saved = errno;
	char msg[2048];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(msg, sizeof msg, fmt, ap);
	va_end(ap);
	if (getenv("JOURNAL_STREAM"))
		fprintf(stderr, "<%d>%s\n", (int)level, msg);
	else
		fprintf(stderr, "%s: %s: %s\n", ident, words[level], msg);
	errno = saved;
	return error;
}
