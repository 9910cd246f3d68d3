/*
 * planner_program.h — where `pitmill-planner` is.
 *
 * `pitmill` and pitmilld never link the image stack: they execute
 * pitmill-planner (planner/cli/main.c). It is looked for, in order:
 *   $PITMILL_PLANNER              an explicit path (tests, odd installs)
 *   beside the running program    the build tree: build/pitmill, build/pitmilld
 *   PITMILL_LIBEXECDIR            the install: PREFIX/libexec/pitmill
 */
#ifndef PITMILL_COMMON_PLANNER_PROGRAM_H
#define PITMILL_COMMON_PLANNER_PROGRAM_H

#include <stddef.h>

#define PLANNER_PROGRAM_NAME "pitmill-planner"

/* The path of an executable pitmill-planner into buf: 0, or -ENOENT with
 * buf naming where it was looked for (for the message), or -ENAMETOOLONG. */
int planner_program_path(char *buf, size_t bufsz);

#endif
