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

/* A quotation of input for a message: the first `len` bytes of `s` (up to a
 * NUL) with control bytes, DEL and bytes >= 0x80 written as \xNN, so a
 * message never carries a terminal escape or a raw byte of a binary file.
 * Cut to fit `buf`; returns buf. */
const char *errmsg_quote(char *buf, size_t bufsz, const char *s, size_t len);

#endif
