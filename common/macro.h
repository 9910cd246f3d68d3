/*
 * macro.h — the small vocabulary every pitmill file shares.
 *
 * Functions in pitmill return 0 (or a non-negative count) on success and a
 * negative errno on failure, in the style of systemd's src/basic. Resources
 * are released by `_cleanup_` attributes so every return path frees what it
 * holds; the helpers below give those attributes their free functions.
 */
#ifndef PITMILL_COMMON_MACRO_H
#define PITMILL_COMMON_MACRO_H

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

#define _cleanup_(f) __attribute__((cleanup(f)))
#define _unused_ __attribute__((unused))
#define _printf_(a, b) __attribute__((format(printf, a, b)))
#define _noreturn_ __attribute__((noreturn))

#define ARRAY_SIZE(a) (sizeof(a) / sizeof((a)[0]))
#define MIN(a, b) ((a) < (b) ? (a) : (b))
#define MAX(a, b) ((a) > (b) ? (a) : (b))
#define CLAMP(x, lo, hi) ((x) < (lo) ? (lo) : (x) > (hi) ? (hi) : (x))

static inline void freep(void *p) { free(*(void **)p); }
static inline void closep(int *fd) { if (*fd >= 0) close(*fd); }
static inline void fclosep(FILE **f) { if (*f) fclose(*f); }

#define _cleanup_free_ _cleanup_(freep)
#define _cleanup_close_ _cleanup_(closep)
#define _cleanup_fclose_ _cleanup_(fclosep)

/* Hand ownership out of a _cleanup_ variable: returns it and clears it. */
#define TAKE_PTR(p) ({ __typeof__(p) _t = (p); (p) = NULL; _t; })
#define TAKE_FD(fd) ({ int _t = (fd); (fd) = -1; _t; })

/* errno as a negative return value, never 0 even if errno was not set. */
static inline int negative_errno(void) { return errno > 0 ? -errno : -EIO; }

#endif
