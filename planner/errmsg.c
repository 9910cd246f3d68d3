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
