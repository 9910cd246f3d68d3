/*
 * errmsg.h — the planner's one way to fail with a message for a person.
 *
 * Planner functions return a negative errno and, for errors a person must
 * act on, write what was wrong into the caller's `char *err, size_t errsz`
 * (docs/design.md, Conventions). errmsg() does both in one return statement.
 */
#ifndef PITMILL_PLANNER_ERRMSG_H
#define PITMILL_PLANNER_ERRMSG_H

#include "common/macro.h"

#include <stddef.h>

/* Formats into err (if given) and returns r. */
int errmsg(char *err, size_t errsz, int r, const char *fmt, ...) _printf_(4, 5);

#endif
