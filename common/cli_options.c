/*
 * cli_options.c — checking command-line values and refusing bad ones in one
 * voice (see cli_options.h).
 *
 * The wording is fixed here rather than in each command so that every
 * subcommand names the option, the value and the allowed range the same
 * way, and the range printed is always the range enforced: the bounds are
 * passed once and used for both.
 */
#include "common/cli_options.h"
#include "client/commands.h"
#include "common/parse.h"

#include <inttypes.h>
#include <stdarg.h>
#include <string.h>

int cli_error(const char *command, int status, const char *fmt, ...)
{
	va_list ap;
	fprintf(stderr, "pitmill %s: ", command);
	va_start(ap, fmt);
	vfprintf(stderr, fmt, ap);
	va_end(ap);
	fputc('\n', stderr);
	if (status == EXIT_USAGE)
		fprintf(stderr, "(pitmill %s --help lists the options)\n", command);
	return status;
}

int cli_real(const char *command, const char *option, const char *value, double lo, double hi, const char *what,
	     double *ret)
{
	if (parse_real(value, lo, hi, ret) < 0) {
		cli_error(command, EXIT_USAGE, "%s: '%s' is not %s from %.10g to %.10g", option, value, what, lo, hi);
		return -EINVAL;
	}
	return 0;
}

int cli_count(const char *command, const char *option, const char *value, uint64_t lo, uint64_t hi, const char *what,
	      uint64_t *ret)
{
	if (parse_unsigned(value, 10, lo, hi, ret) < 0) {
		cli_error(command, EXIT_USAGE, "%s: '%s' is not %s from %" PRIu64 " to %" PRIu64, option, value, what,
			  lo, hi);
		return -EINVAL;
	}
	return 0;
}

int cli_word(const char *command, const char *option, const char *value, const char *const *words, size_t n)
{
	for (size_t i = 0; i < n; i++)
		if (!strcmp(value, words[i]))
			return (int)i;
	char allowed[256] = "";
	for (size_t i = 0; i < n; i++)
		snprintf(allowed + strlen(allowed), sizeof allowed - strlen(allowed), "%s%s", i ? ", " : "", words[i]);
	cli_error(command, EXIT_USAGE, "%s: '%s' is not one of %s", option, value, allowed);
	return -EINVAL;
}
