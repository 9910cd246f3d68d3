/*
 * parse.c — numbers from text, refused unless the whole string is one
 * number inside the caller's bounds (see parse.h).
 *
 * strtod and strtoull alone accept too much: an empty string is 0, "12abc"
 * is 12, "0x10" is 16, "-1" is a huge unsigned value, and overflow is only
 * told through errno. These wrappers close those holes once. A yes/no switch is here
 * too, so every configuration file spells a boolean the same way.
 */
#include "common/parse.h"

#include <ctype.h>
#include <float.h>
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

/* strtod also reads hexadecimal ("0x10" is 16), which no one writing a
 * decimal setting means; and it flags a number too small for a double
 * (1e-320) with ERANGE like an overflow, though it is only a number close to
 * 0, which the bounds then judge. */
int parse_real(const char *s, double lo, double hi, double *ret)
{
	char *end;
	if (strpbrk(s, "xX"))
		return -EINVAL;
	errno = 0;
	double v = strtod(s, &end);
	if (end == s || *end)
		return -EINVAL;
	bool underflow = errno == ERANGE && fabs(v) <= DBL_MIN;
	if ((errno && !underflow) || !isfinite(v) || v < lo || v > hi)
		return -ERANGE;
	*ret = v;
	return 0;
}

int parse_unsigned(const char *s, int base, uint64_t lo, uint64_t hi, uint64_t *ret)
{
	/* strtoull skips spaces and takes a sign, negating "-1" into 2^64 - 1 */
	if (!isdigit((unsigned char)*s))
		return -EINVAL;
	char *end;
	errno = 0;
	unsigned long long v = strtoull(s, &end, base);
	if (*end)
		return -EINVAL;
	if (errno || v < lo || v > hi)
		return -ERANGE;
	*ret = v;
	return 0;
}

int parse_boolean(const char *s, bool *ret)
{
	static const char *const yes[] = { "yes", "true", "on", "1" }, *const no[] = { "no", "false", "off", "0" };
	for (size_t i = 0; i < sizeof yes / sizeof yes[0]; i++) {
		if (!strcasecmp(s, yes[i]))
			return *ret = true, 0;
		if (!strcasecmp(s, no[i]))
			return *ret = false, 0;
	}
	return -EINVAL;
}
