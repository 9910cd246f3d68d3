/*
 * errmsg.c — see errmsg.h.
 */
#include "planner/errmsg.h"

#include <stdarg.h>
#include <stdio.h>

int errmsg(char *err, size_t errsz, int r, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	if (err && errsz)
		vsnprintf(err, errsz, fmt, ap);
	va_end(ap);
	return r;
}

const char *errmsg_quote(char *buf, size_t bufsz, const char *s, size_t len)
{
	size_t k = 0;
	for (size_t i = 0; i < len && s[i] && k + 5 < bufsz; i++) {
		unsigned char c = (unsigned char)s[i];
		if (c >= 0x20 && c < 0x7f)
			buf[k++] = (char)c;
		else
			k += (size_t)snprintf(buf + k, bufsz - k, "\\x%02x", c);
	}
	if (bufsz)
		buf[MIN(k, bufsz - 1)] = 0;
	return buf;
}
