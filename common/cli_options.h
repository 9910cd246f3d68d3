/*
 * cli_options.h — the command-line values every `pitmill` subcommand checks the
 * same way, and the one shape of message it refuses them with.
 *
 * A refused value is named with its option, the value and what is allowed,
 * on one line after "pitmill COMMAND: ", followed by a pointer to --help:
 *
 *   pitmill plan: --pits: '-3' is not a pit count from 1 to 10000000
 *   (pitmill plan --help lists the options)
 *
 * Each helper prints that and returns -EINVAL, so an option handler is
 * `return cli_real(...)`. The numbers themselves are parsed by
 * common/parse.h, which the drivers' and daemon's configuration keys share.
 */
#ifndef PITMILL_COMMON_CLI_OPTIONS_H
#define PITMILL_COMMON_CLI_OPTIONS_H

#include "common/macro.h"

#include <stddef.h>
#include <stdint.h>

/* "pitmill COMMAND: MESSAGE" on stderr; for EXIT_USAGE also the pointer to
 * `pitmill COMMAND --help`. Returns `status`. */
int cli_error(const char *command, int status, const char *fmt, ...) _printf_(3, 4);

/* `value` of `option` as a real number in [lo, hi]; `what` says what it is
 * ("a pit diameter in mm"). 0, or -EINVAL after the message. */
int cli_real(const char *command, const char *option, const char *value, double lo, double hi, const char *what,
	     double *ret);
/* The same for a whole number (digits only). */
int cli_count(const char *command, const char *option, const char *value, uint64_t lo, uint64_t hi, const char *what,
	      uint64_t *ret);
/* One word out of `words`: its index, or -EINVAL after the message listing
 * them all. */
int cli_word(const char *command, const char *option, const char *value, const char *const *words, size_t n);

#endif
